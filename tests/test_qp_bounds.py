"""The condensed QP over the whole parameter schema, and a failed QP reported as a failure.

A horizon of an hour (``N_p_s = 3600``, the schema's upper bound) used to give a QP of NaN
entries: the Van Loan integral over one 360-s interval came from a cancellation with no correct
digit. Every step then "failed" silently (the previous input held, nothing in the benchmark's
JSON). The integral is now accurate for any interval, the schema's range of ``N_p_s`` is the
one where the QP is finite and well conditioned, and a solver failure is counted in the run's
metadata and printed by the CLI.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.options import RMPC_OPTIONS
from refrig.control.rmpc import RMPC
from refrig.control.van_loan import VAN_LOAN_MAX_RHO_H, van_loan_gramian

#: cond(H) allowed over the schema: DAQP factors H (Cholesky), so a condition number of 1e10
#: still leaves about 6 correct digits of the controls (eps 1e-16 times cond), far below the
#: 1e-3 % or 1e-3 Hz a control value is applied with.
MAX_CONDITION = 1e10


def _doubled_reference(F, W, h, k=14):
    """The Van Loan pair on h / 2^k, doubled back k times (each step a sum of PSD terms)."""
    Phi, G = van_loan_gramian(F, W, h / 2 ** k)
    for _ in range(k):
        G = G + Phi.T @ G @ Phi
        Phi = Phi @ Phi
    return Phi, G


@pytest.mark.parametrize("rho_h", [0.5, 3.0, 10.0, 40.0, 500.0])
def test_van_loan_is_accurate_for_long_intervals(rho_h):
    # a stiff stable system and a cost on its state: the integral of e^(F's) W e^(Fs) over
    # [0, h] against the same on 2^14 short pieces
    F = np.array([[-1.0, 0.3, 0.0], [0.0, -0.2, 1.0], [0.0, 0.0, 0.0]])
    W = np.diag([1.0, 2.0, 0.5])
    h = rho_h / 1.0  # the spectral radius of F is 1
    Phi, G = van_loan_gramian(F, W, h)
    Phi_ref, G_ref = _doubled_reference(F, W, h)
    assert np.all(np.isfinite(G))
    # 1e-9: the reference's own rounding over 14 doublings stays far below it
    assert np.max(np.abs(G - G_ref)) <= 1e-9 * np.max(np.abs(G_ref))
    assert np.max(np.abs(Phi - Phi_ref)) <= 1e-9 * max(1.0, np.max(np.abs(Phi_ref)))


def test_van_loan_short_intervals_take_one_exponential():
    # below the threshold nothing is halved: the paper's problem (1-s intervals) is condensed
    # exactly as before (its records are unchanged)
    F = np.array([[-1.0]])
    Phi, G = van_loan_gramian(F, np.eye(1), 0.99 * VAN_LOAN_MAX_RHO_H)
    assert Phi[0, 0] == pytest.approx(np.exp(-0.99 * VAN_LOAN_MAX_RHO_H), rel=1e-12)
    assert G[0, 0] == pytest.approx((1 - np.exp(-2 * 0.99 * VAN_LOAN_MAX_RHO_H)) / 2, rel=1e-12)


def _schema_corners():
    lo, hi = RMPC_OPTIONS["N_p_s"].low, RMPC_OPTIONS["N_p_s"].high
    nlo, nhi = RMPC_OPTIONS["N_u"].low, RMPC_OPTIONS["N_u"].high
    return [(N, n) for N in (lo, 10.0, 30.0, hi) for n in (nlo, 10, nhi)]


@pytest.mark.parametrize(("N_p_s", "N_u"), _schema_corners())
def test_condensed_qp_is_finite_and_well_conditioned_over_the_schema(N_p_s, N_u):
    H = RMPC(N_p_s=N_p_s, N_u=N_u)._qp.H
    assert np.all(np.isfinite(H))
    eig = np.linalg.eigvalsh(H)
    assert eig.min() > 0
    assert eig.max() / eig.min() < MAX_CONDITION


def test_an_hour_long_horizon_solves_at_every_step():
    scenario = load_scenario("pid2018").head(60.0)
    rmpc = RMPC(N_p_s=RMPC_OPTIONS["N_p_s"].high)
    run = run_closed_loop(rmpc, scenario)
    assert rmpc.n_failures == 0
    assert run.meta["solver_failures"] == {"count": 0, "first_t_s": None, "first_status": None}
    assert np.all(np.isfinite(run.data[["u1", "u2"]].to_numpy()))


def test_a_non_finite_qp_solution_is_a_counted_failure(monkeypatch):
    from refrig.control.ocp import CondensedQP

    class NaNDAQP:
        """DAQP's interface, answering NaN with exit flag 1 (what the hour-long QP gave)."""

        def __init__(self, n):
            self.n = n

        def update(self, f):
            pass

        def solve(self):
            return np.full(self.n, np.nan), np.nan, 1, {"iterations": 1, "lam": np.zeros(self.n)}

    def fake_workspace(qp):
        qp._daqp, qp._daqp_started = NaNDAQP(qp.n_vars), False

    monkeypatch.setattr(CondensedQP, "_new_daqp", fake_workspace)
    scenario = load_scenario("pid2018").head(10.0)
    rmpc = RMPC()
    run = run_closed_loop(rmpc, scenario)
    steps = len(run.data)
    assert rmpc.n_failures == steps
    f = run.meta["solver_failures"]
    assert f["count"] == steps and f["first_t_s"] == 0.0
    assert "non-finite" in f["first_status"]
    # the previous input is held: the scenario's initial one throughout
    assert np.all(run.data[["u1", "u2"]].to_numpy() == scenario.u0)


def test_the_benchmark_reports_solver_failures(tmp_path, capsys, monkeypatch):
    from refrig.cli.main import main
    from refrig.control import ocp

    def nan_daqp(self, x0, r, g, with_cost):
        sol = real(self, x0, r, g, with_cost)
        sol.u[:] = np.nan
        sol.success, sol.status = False, "DAQP returned non-finite values (exit flag 1)"
        return sol

    real = ocp.CondensedQP._solve_daqp
    monkeypatch.setattr(ocp.CondensedQP, "_solve_daqp", nan_daqp)
    out = tmp_path / "b.json"
    assert main(["benchmark", "--controller", "rmpc", "--json", str(out)]) == 0
    steps = load_scenario("pid2018").n_steps + 1
    printed = capsys.readouterr().out
    assert f"rmpc: the solver failed at {steps} of {steps} steps" in printed
    report = json.loads(out.read_text())
    assert report["runs"]["rmpc"]["solver_failures"]["count"] == steps
    assert "solver_failures" not in report["runs"]["c1"]  # a PID counts no solver failures
