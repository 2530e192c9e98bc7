"""The generalized conditional integral: the Grünwald-Letnikov kernel, the paper's law as its
special case, and the threshold that follows a settled error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from refrig.control.conditional_integral import ConditionalIntegral
from refrig.control.integrals import GeneralizedConditionalIntegral, gl_integral, gl_weights


def test_weights_closed_form():
    # w_m = Gamma(m + alpha) / (Gamma(alpha) m!)
    for alpha in (0.3, 0.5, 0.77, 1.0):
        w = gl_weights(alpha, 30)
        exact = [math.gamma(m + alpha) / (math.gamma(alpha) * math.factorial(m))
                 for m in range(30)]
        np.testing.assert_allclose(w, exact, rtol=1e-12)
    np.testing.assert_array_equal(gl_weights(1.0, 50), np.ones(50))


@pytest.mark.parametrize("alpha", [0.25, 0.5, 0.8, 1.0])
def test_fractional_integral_of_step_and_ramp(alpha):
    # I^a 1 = t^a / Gamma(a + 1) and I^a t = t^(a+1) / Gamma(a + 2). The Grünwald-Letnikov
    # sum is first-order accurate: for the step its relative error at t = k h is
    # a (a + 1) / (2 k) + O(1/k^2) (from the exact sum Gamma(k + 1 + a) / (Gamma(1 + a) k!));
    # the test asserts that bound (with 5 % slack) and the halving of the error with h.
    t_end = 2.0
    errors = []
    for h in (2e-3, 1e-3):
        t = np.arange(0.0, t_end + h / 2, h)
        step = gl_integral(np.ones_like(t), alpha, h)
        ramp = gl_integral(t, alpha, h)
        exact_step = t ** alpha / math.gamma(alpha + 1)
        exact_ramp = t ** (alpha + 1) / math.gamma(alpha + 2)
        k = t.size - 1
        bound = 1.05 * alpha * (alpha + 1) / (2 * k) * exact_step[-1]
        assert abs(step[-1] - exact_step[-1]) <= bound
        np.testing.assert_allclose(ramp[1:], exact_ramp[1:], rtol=0,
                                   atol=2 * h * exact_step[-1] * t_end)
        errors.append((abs(step[-1] - exact_step[-1]), abs(ramp[-1] - exact_ramp[-1])))
    (s1, r1), (s2, r2) = errors
    assert 1.9 < s1 / s2 < 2.1
    assert 1.8 < r1 / r2 < 2.2


def test_alpha_one_equals_the_papers_law():
    # the Grünwald-Letnikov path with alpha = 1 and no settled condition against the paper's
    # ConditionalIntegral on a long random sequence around the thresholds
    rng = np.random.default_rng(7)
    paper = ConditionalIntegral()
    gen = GeneralizedConditionalIntegral(alpha=1.0, settle_tol=(0.0, 0.0))
    r = np.array([-22.15, 14.65])
    worst, n_summed = 0.0, 0
    for k in range(1500):
        y = r + rng.normal(0.0, [0.06, 0.35]) + (0.2 if 500 < k < 700 else 0.0)
        a, b = paper.update(r, y), gen.update(r, y)
        gen.note_input([50.0, 40.0], [10.0, 30.0], [100.0, 50.0])
        np.testing.assert_array_equal(paper.last_included, gen.last_included)
        worst = max(worst, float(np.abs(a - b).max()))
        n_summed += int(paper.last_included.sum())
    assert worst <= 1e-12
    assert 300 < n_summed < 2700  # the sequence sums some samples and leaves others out


def test_fractional_sum_by_hand():
    # alpha = 0.5: w = 1, 0.5, 0.375, 0.3125; every sample counted (e_th = inf)
    ci = GeneralizedConditionalIntegral(K_I=(1.0,), e_th=(np.inf,), alpha=0.5)
    errors = [1.0, 2.0, -1.0, 4.0]
    for e in errors:
        ci.update([0.0], [-e])
    expected = 1 * 4.0 + 0.5 * -1.0 + 0.375 * 2.0 + 0.3125 * 1.0
    np.testing.assert_allclose(ci.error_sum, [expected], rtol=0, atol=1e-15)
    # memory 2 keeps the last two samples only
    ci = GeneralizedConditionalIntegral(K_I=(1.0,), e_th=(np.inf,), alpha=0.5, memory=2)
    for e in errors:
        ci.update([0.0], [-e])
    np.testing.assert_allclose(ci.error_sum, [4.0 - 0.5], rtol=0, atol=1e-15)


def test_long_run_grows_its_buffer():
    ci = GeneralizedConditionalIntegral(K_I=(1.0,), e_th=(np.inf,), alpha=0.5)
    for _ in range(600):
        ci.update([0.0], [-1.0])
    # sum of the first 600 weights = Gamma(600 + 1.5) / (Gamma(1.5) 599!)
    exact = math.exp(math.lgamma(600.5) - math.lgamma(1.5) - math.lgamma(600))
    np.testing.assert_allclose(ci.error_sum, [exact], rtol=1e-12)


def _settled_sequence(ci, offset, n, u=(50.0, 40.0)):
    r = np.array([0.0])
    for _ in range(n):
        ci.update(r, r - offset)
        ci.note_input(u[:1], [10.0], [100.0])


def test_settled_error_raises_the_threshold_and_is_summed():
    ci = GeneralizedConditionalIntegral(K_I=(0.1,), e_th=(0.04,), settle_window=5,
                                        settle_tol=(0.01,), settle_margin=1.5)
    # a constant offset of 0.2 (> e_th): the paper's law would never sum it
    _settled_sequence(ci, 0.2, 4)
    assert not ci.last_included[0] and ci.error_sum[0] == 0.0
    _settled_sequence(ci, 0.2, 1)  # 5th sample: window full, settled
    assert ci.last_included[0] and ci.last_settled[0]
    np.testing.assert_allclose(ci.threshold, [0.3])
    # shrinking errors stay counted under the raised threshold
    for e in (0.15, 0.1, 0.06):
        ci.update([0.0], [-e])
        ci.note_input([50.0], [10.0], [100.0])
        assert ci.last_included[0]
    np.testing.assert_allclose(ci.error_sum, [0.2 + 0.15 + 0.1 + 0.06], atol=1e-15)
    # below e_th: back to the paper's regime and threshold
    ci.update([0.0], [-0.01])
    assert ci.last_included[0] and not ci.last_settled[0]
    np.testing.assert_allclose(ci.threshold, [0.04])


def test_new_transient_releases_the_threshold():
    ci = GeneralizedConditionalIntegral(K_I=(0.1,), e_th=(0.04,), settle_window=5,
                                        settle_tol=(0.01,))
    _settled_sequence(ci, 0.2, 5)
    assert ci.threshold[0] > 0.04
    ci.update([0.0], [-1.0])  # a new event
    assert not ci.last_included[0]
    np.testing.assert_allclose(ci.threshold, [0.04])


def test_no_windup_while_an_input_is_at_a_bound():
    ci = GeneralizedConditionalIntegral(K_I=(0.1,), e_th=(0.04,), settle_window=5,
                                        settle_tol=(0.01,))
    # constant error, but the input sits at its upper bound: never counted
    r = np.array([0.0])
    for _ in range(50):
        ci.update(r, r - 0.2)
        ci.note_input([100.0], [10.0], [100.0])
    assert ci.error_sum[0] == 0.0 and not ci.last_included[0]


@pytest.mark.parametrize("kwargs, match", [
    ({"alpha": 0.0}, "alpha"), ({"alpha": 1.5}, "alpha"), ({"settle_window": 1}, "settle_window"),
    ({"settle_tol": (-1.0, 0.0)}, "settle_tol"), ({"memory": 0}, "memory"),
    ({"settle_margin": 1.0}, "settle_margin"), ({"e_th": (0.1,)}, "one entry per output"),
])
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GeneralizedConditionalIntegral(**kwargs)
