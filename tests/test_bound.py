"""The bound (refrig.benchmark.bound): its cost is J's numerator where the errors are their
typical size (closed form), its preview acts before a scheduled step, and it beats C2."""

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.bound import BoundMPC, j_matched_weights, typical_magnitudes
from refrig.benchmark.indices import WEIGHTS, combined_index, raw_indices, relative_indices
from refrig.benchmark.registry import make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario


@pytest.fixture(scope="module")
def pid2018():
    return load_scenario("pid2018")


def test_the_cost_is_half_of_js_numerator_for_errors_of_their_typical_size(pid2018):
    """With every error and move of constant size and the magnitudes taken from the run itself,
    each parabola touches its absolute value: the quadratic cost is half of J's numerator for
    this run against itself (the tangents' constants are the other half), whatever the sizes."""
    sc = pid2018
    n = sc.n_steps + 1
    sign = np.where(np.arange(n) % 2, 1.0, -1.0)
    r = sc.references()
    a, b, c1, c2 = 0.03, 0.2, 0.7, 0.4
    run = pd.DataFrame({"t": sc.t, "r1": r[:, 0], "r2": r[:, 1],
                        "y1": r[:, 0] - a * sign, "y2": r[:, 1] + b * sign,
                        "u1": 50.0 + c1 * (np.arange(n) % 2), "u2": 40.0 + c2 * (np.arange(n) % 2)})
    raw = raw_indices(run, sc)
    q, rho = j_matched_weights(raw, typical_magnitudes(raw, sc), sc)
    cost = (np.sum(q[:, 0] * a**2) + np.sum(q[:, 1] * b**2)
            + (n - 1) * (rho[0] * c1**2 + rho[1] * c2**2))
    # each entry of J is 1 (the run against itself), weighted
    numerator = 2 * WEIGHTS["RIAE"] + len(sc.ritae) * WEIGHTS["RITAE"] + 2 * WEIGHTS["RIAVU"]
    assert 2 * cost == pytest.approx(numerator, rel=1e-12)


def test_passes_outside_their_range_are_refused():
    with pytest.raises(ValueError, match=r"passes must be an integer in \[1, 10\], got 0"):
        BoundMPC(passes=0)


@pytest.fixture(scope="module")
def head(pid2018):
    return pid2018.head(150.0)  # the first reference step at 100 s and 50 s after it


@pytest.mark.parametrize("preview", [True, False])
def test_with_preview_the_inputs_move_before_the_step_and_not_without(head, preview):
    ctrl = make_controller("bound", passes=1, preview=preview)
    data = run_closed_loop(ctrl, head).data
    before = data[(data["t"] < 100.0)]
    moved = np.abs(before[["u1", "u2"]].to_numpy() - head.u0).max()
    if preview:  # the horizon (30 s) sees the step coming
        assert moved > 0.1
        assert before.loc[before["t"] < 100.0 - ctrl.N_p_s, ["u1", "u2"]].sub(
            head.u0).abs().to_numpy().max() < 1e-6
    else:  # at the steady state with the exact model nothing moves until the step
        assert moved < 1e-6
    assert ctrl.n_failures == 0


def test_the_bound_beats_c2_on_the_first_step(head):
    ref = raw_indices(run_closed_loop(make_controller("c2"), head).data, head)
    ctrl = make_controller("bound", passes=1)
    J = combined_index(relative_indices(raw_indices(run_closed_loop(ctrl, head).data, head), ref))
    assert J < 0.5, J
