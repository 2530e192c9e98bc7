"""The conditional integral of the paper, on hand-computed sequences."""

from __future__ import annotations

import numpy as np
import pytest

from refrig.control.conditional_integral import ConditionalIntegral
from refrig.plant.signals import Y0


def test_hand_computed_sequence():
    # Values chosen exactly representable in binary (multiples of 1/64) so that the
    # comparisons with the thresholds are not decided by rounding.
    ci = ConditionalIntegral(K_I=(0.5, 0.25), e_th=(0.25, 1.0))
    r = np.array([2.0, 10.0])
    # sample 1: errors (0.125, -2.0): output 1 summed, output 2 above threshold
    out = ci.update(r, [1.875, 12.0])
    np.testing.assert_array_equal(ci.last_included, [True, False])
    np.testing.assert_allclose(out, [2.0 + 0.5 * 0.125, 10.0], rtol=0, atol=1e-15)
    # sample 2: errors (-0.1875, 0.5): both summed (magnitude below threshold, either sign)
    out = ci.update(r, [2.1875, 9.5])
    np.testing.assert_allclose(ci.error_sum, [0.125 - 0.1875, 0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out, [2.0 + 0.5 * -0.0625, 10.0 + 0.25 * 0.5], rtol=0, atol=1e-15)
    # sample 3: a new reference; errors (-1.0, 0.75): output 1 left out
    r = np.array([3.0, 10.0])
    out = ci.update(r, [4.0, 9.25])
    np.testing.assert_allclose(ci.error_sum, [-0.0625, 1.25], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out, [3.0 - 0.03125, 10.3125], rtol=0, atol=1e-15)


def test_threshold_is_strict():
    # |e| == e_th exactly is not summed (the paper: "less than some threshold")
    ci = ConditionalIntegral(K_I=(1.0, 1.0), e_th=(0.5, 0.5))
    out = ci.update([1.0, 1.0], [0.5, 1.5])
    np.testing.assert_array_equal(ci.last_included, [False, False])
    np.testing.assert_array_equal(out, [1.0, 1.0])
    ci.update([1.0, 1.0], [0.515625, 1.484375])
    np.testing.assert_array_equal(ci.last_included, [True, True])


def test_paper_values_on_a_benchmark_like_sequence():
    ci = ConditionalIntegral()  # the paper's K_I and e_th (tests/test_published.py checks them)
    r = Y0.copy()  # at the operating point
    ys = [r + dy for dy in ([0.04, -0.15], [-0.02, 0.35], [-0.01, 0.2], [1.15, 0.05])]
    for y in ys:
        out = ci.update(r, y)
    # by hand: output 1 sums -0.04, 0.02, 0.01 and leaves out -1.15; output 2 sums 0.15,
    # -0.2, -0.05 and leaves out -0.35
    np.testing.assert_allclose(ci.error_sum, [-0.01, -0.1], atol=1e-12)
    np.testing.assert_allclose(out, r - [0.002, 0.025], atol=1e-12)
    np.testing.assert_array_equal(ci.last_included, [False, True])


def test_infinite_threshold_is_a_plain_integral_and_reset_empties():
    ci = ConditionalIntegral(K_I=(0.1, 0.2), e_th=(np.inf, np.inf))
    r = np.array([0.0, 0.0])
    errors = np.array([[1.0, -2.0], [3.0, 4.0], [-10.0, 0.5]])
    for e in errors:
        out = ci.update(r, r - e)
    np.testing.assert_allclose(out, [0.1 * -6.0, 0.2 * 2.5], atol=1e-14)
    ci.reset()
    np.testing.assert_array_equal(ci.error_sum, [0.0, 0.0])
    np.testing.assert_array_equal(ci.update(r, r), r)


def test_diagonal_matrix_gain_accepted():
    ci = ConditionalIntegral(K_I=np.diag([0.5, 0.75]))
    np.testing.assert_array_equal(ci.K_I, [0.5, 0.75])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"K_I": [[0.5, 0.1], [0.0, 0.75]]}, "diagonal"),
        ({"K_I": (0.5,), "e_th": (0.1, 0.4)}, "one entry per output"),
        ({"e_th": (-0.1, 0.3)}, "e_th must be >= 0"),
        ({"e_th": (np.nan, 0.3)}, "e_th must be >= 0"),
        ({"K_I": (np.inf, 0.3)}, "K_I must be finite"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ConditionalIntegral(**kwargs)


def test_bad_signals():
    ci = ConditionalIntegral()
    with pytest.raises(ValueError, match="2 entries"):
        ci.update([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        ci.update([1.0, 2.0], [np.nan, 2.0])
