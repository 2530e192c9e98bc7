"""The peer comparison's problem statement and solvers (bench/peer_adapters.py)."""

import numpy as np
import pytest

from refrig.control.rmpc import RMPC
from refrig.report.performance import bench_module

peers = bench_module("peer_adapters")
casadi_opti_solver = peers.casadi_opti_solver
exact_discrete_problem = peers.exact_discrete_problem
hard_window = peers.hard_window
python_control_solver = peers.python_control_solver
refrig_solver = peers.refrig_solver


@pytest.fixture(scope="module")
def ctrl():
    return RMPC(keep_predictions=False)


def test_the_discrete_statement_has_refrigs_exact_cost(ctrl):
    """Stage forms and end cost of the peers' statement sum to the condensed QP's cost."""
    p = exact_discrete_problem(ctrl)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x0, r, U = rng.normal(size=4), rng.normal(size=2), rng.normal(size=(10, 2))
        x, cost = x0, 0.0
        for k in range(p["N"]):
            xa = np.concatenate([x, U[k], r])
            cost += xa @ p["Wh"] @ xa
            x = p["Ad"] @ x + p["Bd"] @ U[k]
        z = p["C"] @ x - r
        cost += z @ p["Qf"] @ z
        assert cost == pytest.approx(ctrl._qp.cost(x0, r, U), rel=1e-12)


def test_peer_solvers_give_refrigs_first_move(ctrl):
    """CasADi Opti (IPOPT) agrees with refrig's QP to 1e-6 on problems with active bounds and
    without. python-control, on a small deviation, to 1e-3: the same problem, solved loosely
    (SLSQP's default ftol of 1e-6 on a cost of order 1 left 2e-4 in the first move)."""
    p = exact_discrete_problem(ctrl)
    ours, opti = refrig_solver(ctrl), casadi_opti_solver(p)
    cases = [(np.zeros(4), np.array([0.2, -0.3])), (np.full(4, 30.0), np.array([-3.0, 4.0])),
             (np.full(4, -30.0), np.array([3.0, -4.0]))]
    n_bound = 0
    for x0, r in cases:
        u_ref = ours(x0, r)
        np.testing.assert_allclose(opti(x0, r), u_ref, atol=1e-6)
        n_bound += int(np.any(np.isclose(u_ref, p["lb"]) | np.isclose(u_ref, p["ub"])))
    assert n_bound >= 1, "the cases must include an active bound"
    x0, r = cases[0]
    np.testing.assert_allclose(python_control_solver(p)(x0, r), ours(x0, r), atol=1e-3)


def test_hard_window_starts_at_the_first_reference_change():
    problems = [(np.zeros(4), np.array([0.0, 0.0]))] * 5 + \
        [(np.zeros(4), np.array([1.0, 0.0]))] * 20
    assert hard_window(problems, 10) == slice(5, 15)
    assert hard_window(problems[:8], 10) == slice(0, 10)
    assert hard_window(problems[:5], 3) == slice(0, 3)


def test_bench_module_names_a_missing_script(tmp_path):
    with pytest.raises(FileNotFoundError, match="no-such-script.py"):
        bench_module("no-such-script", tmp_path)


def test_the_structured_qp_has_the_condensed_optimum(ctrl):
    """HPIPM (in CasADi) on the multiple-shooting form gives DAQP's first move on the condensed
    form, with active bounds and without: the same problem, stated with the states as
    variables. 1e-6: HPIPM stops at residuals of 1e-7 (peer_qp.QP_PEER_OPTIONS), on a cost
    scaled so that this leaves the controls within about 1e-9 of the optimum."""
    peer_qp = bench_module("peer_qp")
    p = exact_discrete_problem(ctrl)
    ours, hpipm = refrig_solver(ctrl), peer_qp.hpipm_solver(p)
    cases = [(np.zeros(4), np.array([0.2, -0.3])), (np.full(4, 30.0), np.array([-3.0, 4.0])),
             (np.full(4, -30.0), np.array([3.0, -4.0]))]
    for x0, r in cases:
        np.testing.assert_allclose(hpipm(x0, r), ours(x0, r), atol=1e-6)
    s = peer_qp.structured_qp(p)
    assert s["A"].shape == (p["N"] * p["n"], s["nw"])  # one gap per interval


def test_qpoases_on_the_condensed_qp_and_failures_counted(ctrl):
    peer_qp = bench_module("peer_qp")
    ours, qpoases = refrig_solver(ctrl), peer_qp.qpoases_solver(ctrl)
    x0, r = np.full(4, 30.0), np.array([-3.0, 4.0])
    np.testing.assert_allclose(qpoases(x0, r), ours(x0, r), atol=1e-9)  # both active-set

    def flaky(x0, r):
        if x0[0] > 0:
            raise RuntimeError("no solution")
        return np.zeros(2)

    _, moves, failures = peer_qp.timed_safely(flaky, [(np.ones(4), r), (-np.ones(4), r)])
    assert failures == 1 and np.isnan(moves[0]).all() and np.all(moves[1] == 0)
