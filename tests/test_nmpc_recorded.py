"""nmpc's real-time iteration against the one it replaced, on recorded subproblems.

``data/nmpc_subproblems.npz`` holds 96 iterations of the nmpc of commit 7243157 on pid2018
(``nmpc`` and ``nmpc-of``, clean and under the sensor noise at seed 1, every 60th sample; how it
was made: ``data/record_nmpc_subproblems.py``): their inputs, the bounded least-squares problem
that version solved with BVLS, and its answers. Two comparisons, each with its own tolerance:

* the QP solver alone (DAQP on the normal equations) on the very problems BVLS solved, against
  ``scipy.optimize.lsq_linear`` run here (an independent solver) and against the recorded moves;
* the whole iteration (sensitivities from per-part Jacobians, condensing, DAQP) from the
  recorded inputs, against the recorded first control.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from refrig.control.nmpc import NonlinearMPC, solve_box_least_squares

RECORDED = Path(__file__).parent / "data" / "nmpc_subproblems.npz"

#: The QP alone. The Hessians of the set have a condition number below 1e4 (checked below), so
#: solving the normal equations loses at most about cond * eps * |dU| ~ 1e4 * 2.2e-16 * 20 ~
#: 5e-11 (% or Hz); DAQP's primal tolerance is 1e-10 and BVLS stops at a relative change of
#: 1e-10. 1e-9 is ten times the sum.
QP_TOL = 1e-9
#: The whole iteration. Its answers differ from the recorded ones by the sensitivities, which
#: now come from two Jacobians per sample instead of one per RK4 stage (second order in the
#: sample; exact when the state is at rest over the sample): on this set the first control
#: moves by at most 0.019 % (valve) and 0.015 Hz (compressor), with medians of 0.007 % and
#: 0.005 Hz (on every 20th sample of the same runs: at most 0.027 % and 0.047 Hz, at the
#: disturbance step of 700 s; with the exact sensitivities, by finite differences, this
#: iteration gives the recorded controls to 1e-5). The tolerance is what the
#: actuators resolve: an electronic expansion valve of 500 steps moves by 0.2 % a step, an
#: inverter sets the frequency to 0.1 Hz; half of that, 0.1 % and 0.05 Hz, is a change no
#: actuator would apply.
U0_TOL = np.array([0.1, 0.05])


@pytest.fixture(scope="module")
def recorded():
    return dict(np.load(RECORDED))


def test_the_set_covers_active_bounds_and_all_four_runs(recorded):
    dU, lb, ub = recorded["dU"], recorded["lb"], recorded["ub"]
    active = np.any((dU <= lb + 1e-9) | (dU >= ub - 1e-9), axis=1)
    assert active.sum() >= 20 and (~active).sum() >= 5
    assert set(recorded["case"]) == {"nmpc/clean", "nmpc/sensor", "nmpc-of/clean",
                                     "nmpc-of/sensor"}


def test_the_qp_solver_gives_the_bvls_moves(recorded):
    lm = NonlinearMPC.lm
    n = recorded["A"].shape[2]
    worst_daqp_vs_scipy = worst_daqp_vs_recorded = 0.0
    for A, b, lb, ub, dU in zip(recorded["A"], recorded["b"], recorded["lb"], recorded["ub"],
                                recorded["dU"]):
        H = A.T @ A + lm * np.eye(n)
        assert np.linalg.cond(H) < 1e4  # the premise of QP_TOL
        z = solve_box_least_squares(A, b, lm, lb, ub)
        ref = lsq_linear(np.vstack([A, np.sqrt(lm) * np.eye(n)]), np.r_[b, np.zeros(n)],
                         bounds=(lb, ub), method="bvls").x
        worst_daqp_vs_scipy = max(worst_daqp_vs_scipy, np.abs(z - ref).max())
        worst_daqp_vs_recorded = max(worst_daqp_vs_recorded, np.abs(z - dU).max())
    assert worst_daqp_vs_scipy <= QP_TOL
    assert worst_daqp_vs_recorded <= QP_TOL


def test_the_iteration_gives_the_recorded_first_controls(recorded):
    c = NonlinearMPC()
    diffs = []
    for i in range(len(recorded["k"])):
        c._x_hat = recorded["x_hat"][i].copy()
        c._Xbar = recorded["Xbar"][i].copy()
        c._Ubar = recorded["Ubar"][i].copy()
        U, _ = c._rti(recorded["d"][i], recorded["r"][i])
        diffs.append(np.abs(U[:, 0] - recorded["u0"][i]))
    diffs = np.array(diffs)
    assert np.all(diffs.max(axis=0) <= U0_TOL), diffs.max(axis=0)
    # and not by accident: most iterations agree to a tenth of the valve's tolerance
    assert np.all(np.median(diffs, axis=0) <= 0.01), np.median(diffs, axis=0)


def test_the_qp_failure_is_an_arithmetic_error():
    A = np.eye(2)
    with pytest.raises(ArithmeticError, match="DAQP"):
        solve_box_least_squares(A, np.zeros(2), 1e-4, np.array([1.0, 0.0]),
                                np.array([0.0, 1.0]))  # lb > ub: infeasible
