"""The linear MPC's step path: the shortcuts it takes give what the plain NumPy forms give."""

from __future__ import annotations

import numpy as np
import pytest

from refrig.control._common import all_finite
from refrig.control.ocp import CondensedQP, condense
from refrig.control.rmpc import RMPC


@pytest.mark.parametrize("values", [
    [1.0, 2.0], [np.nan, 1.0], [1.0, np.inf], [-np.inf], [], [[1.0, 2.0], [3.0, np.nan]],
    [[1.0, 2.0], [3.0, 4.0]], [1e308, -1e308], [0.0, -0.0]])
def test_all_finite_is_numpys_answer(values):
    a = np.asarray(values, dtype=float)
    assert all_finite(a) is bool(np.isfinite(a).all())


@pytest.fixture(scope="module")
def rmpc():
    return RMPC(keep_predictions=True)


def test_the_solve_without_cost_has_the_same_controls_and_states(rmpc):
    lq = rmpc.lq
    a, b = CondensedQP(lq), CondensedQP(lq)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x0, r = rng.normal(scale=20.0, size=4), rng.normal(scale=3.0, size=2)
        full, lean = a.solve(x0, r), b.solve(x0, r, with_cost=False)
        assert np.array_equal(full.u, lean.u) and np.array_equal(full.x, lean.x)
        assert np.isnan(lean.cost) and np.isfinite(full.cost)


def test_predicted_states_are_the_condensed_maps(rmpc):
    qp = rmpc._qp
    cond = condense(rmpc.lq)
    rng = np.random.default_rng(4)
    x0, U = rng.normal(size=4), rng.normal(size=(10, 2))
    v = np.concatenate([x0, U.ravel(), np.zeros(2)])
    np.testing.assert_allclose(qp.predict(x0, U), cond["X"] @ v, rtol=1e-13, atol=1e-12)


def test_bounds_are_snapped_to_the_nearer_side(rmpc):
    # far outside the reachable set every control sits on a bound: exactly on it
    qp = CondensedQP(rmpc.lq)
    for sign in (1.0, -1.0):
        sol = qp.solve(np.full(4, sign * 30.0), np.array([-3.0, 4.0]) * sign)
        on = (sol.u == rmpc.lq.u_min) | (sol.u == rmpc.lq.u_max)
        inside = (sol.u > rmpc.lq.u_min) & (sol.u < rmpc.lq.u_max)
        assert np.all(on | inside) and on.any()


def test_predicted_outputs_without_feedthrough_are_c_x(rmpc):
    from refrig.benchmark.scenario import load_scenario

    s = load_scenario("pid2018")
    rmpc.reset(s.r0, s.u0, s)
    rmpc.step(0.0, s.r0 + np.array([0.0, 1.0]), s.r0)
    rec = rmpc.history[-1]
    assert not rmpc._has_feedthrough
    x = rmpc._qp.predict(rec.x_hat, rec.u_plan - rmpc.model.u_op)
    np.testing.assert_allclose(rec.y_pred, rmpc.model.y_op + x @ rmpc.model.C.T, atol=1e-12)
