"""The QP peers of bench/peers.py: the same condensed QP by other QP solvers, and the same MPC
problem in a structured (multiple-shooting) form by HPIPM.

Two groups of the comparison (the third, the NLP tools, is in ``peer_adapters.py``):

* **Condensed QP, like for like.** The QP ``rmpc`` solves at every sample, exactly as refrig
  states it: ``min 1/2 U' H U + g' U`` with ``lb <= U <= ub``, the Hessian ``H`` and the bounds
  of :class:`refrig.control.ocp.CondensedQP` and the linear term ``g = [Gx Gr] [x0; r]`` of the
  recorded problem. :func:`qpsolvers_solver` hands it to a solver through ``qpsolvers.solve_qp``
  (ProxQP, PIQP, OSQP, HiGHS, quadprog, and DAQP too, so that the wrapper's own cost is seen:
  ``qpsolvers`` checks and converts the matrices at every call); :func:`qpoases_solver` to
  qpOASES through ``casadi.conic`` (refrig's own ``CondensedQP(solver='qpoases')``).
* **Structured QP, the same problem in another form.** :func:`hpipm_solver` states the MPC with
  the states kept as variables (``w = [x0 u0 x1 u1 ... xN]``, the dynamics as equalities, the
  initial state fixed by its bounds): a sparse, banded QP with the same optimum, which HPIPM's
  Riccati-based interior-point method exploits (acados's approach), through ``casadi.conic``.

Every solver gets tight tolerances (:data:`QP_PEER_OPTIONS`), is built once and solves the
problems in order; each solve returns the first control move, NaN when the solver reports no
solution (counted as a failure by :func:`timed_safely`).
"""

from __future__ import annotations

__all__ = [
    "HPIPM_COST_SCALE",
    "QPSOLVERS_PEERS",
    "QP_PEER_OPTIONS",
    "SPARSE_INPUT",
    "hpipm_solver",
    "qpoases_solver",
    "qpsolvers_solver",
    "structured_qp",
    "timed_safely",
]

import time

import casadi as ca
import numpy as np

from refrig.control.ocp import CondensedQP
from refrig.extras import require

#: The solvers reached through ``qpsolvers`` (its names) and the distribution behind each.
QPSOLVERS_PEERS = {"daqp": "daqp", "proxqp": "proxsuite", "piqp": "piqp", "osqp": "osqp",
                   "highs": "highspy", "quadprog": "quadprog"}

#: The solvers that take a sparse Hessian (``qpsolvers`` converts a dense one at every call).
SPARSE_INPUT = ("osqp", "highs")

#: Options per solver: tolerances of 1e-9 where the method has one (the controls are of order
#: 1-100, so 1e-9 leaves them exact to far below what the actuators resolve); OSQP polishes
#: its ADMM answer (without it, it stopped 1e-5 from the optimum on these problems, see
#: refrig.control.ocp.QP_SOLVER_OPTIONS). quadprog, DAQP and HiGHS's active-set QP solver
#: finish on an exact active set.
QP_PEER_OPTIONS: dict[str, dict] = {
    "daqp": {"primal_tol": 1e-10},
    # the two proximal interior-point methods at 1e-12: at 1e-9 their first moves were 1e-6
    # (ProxQP) and 2e-3 (PIQP) off, the residual tolerance divided by the Hessian's smallest
    # eigenvalue (about 3e-6 here); at 1e-12 they agree to 1e-8 at about the same cost
    "proxqp": {"eps_abs": 1e-12, "eps_rel": 0.0},
    "piqp": {"eps_abs": 1e-12, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 100_000,
             "verbose": False},
    # HiGHS's QP solver is an active-set method; it adds 1e-7 to the Hessian's diagonal by
    # default (qp_regularization_value), which left its first moves 1e-5 off on these
    # ill-conditioned problems (cond(H) about 4e5); without it they are exact
    "highs": {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10,
              "qp_regularization_value": 0.0},
    "quadprog": {},
    # HPIPM's own names: the largest residuals of stationarity, equalities, inequalities and
    # complementarity. 1e-7: the tightest it reaches here (at 1e-8 the complementarity stalls
    # and it stops at iter_max, its answer as accurate but reported as failed); its first
    # moves are then within about 1e-7 of the exact ones
    "hpipm": {"mode": "robust", "res_g_max": 1e-7, "res_b_max": 1e-7, "res_d_max": 1e-7,
              "res_m_max": 1e-7, "iter_max": 100},
}


#: Factor on HPIPM's cost (the optimum is the same): its complementarity tolerance is absolute,
#: so a cost of order 1, whose bounds' multipliers are small, left the active controls 2e-4
#: from DAQP's; scaled by 1e2, 1e4 and 1e6 the first moves agreed to 6e-6, 8e-8 and 6e-10.
HPIPM_COST_SCALE = 1e6


def timed_safely(solve, problems):
    """As ``peer_adapters.timed``, with a solve that raises or returns NaN counted as failed.

    Returns
    -------
    (times, moves, failures)
        Solve times (s), first moves (NaN where the solve failed) and the number of failures.
    """
    times, moves, failures = [], [], 0
    for x0, r in problems:
        t0 = time.perf_counter()
        try:
            u0 = np.asarray(solve(x0, r), dtype=float).ravel()[:2]
        except (RuntimeError, ValueError, ArithmeticError):
            u0 = np.full(2, np.nan)
        times.append(time.perf_counter() - t0)
        failures += int(not np.all(np.isfinite(u0)))
        moves.append(u0)
    return np.array(times), np.array(moves), failures


def qpsolvers_solver(qp: CondensedQP, solver: str):
    """The condensed QP ``qp`` solved by ``solver`` through ``qpsolvers.solve_qp``."""
    qpsolvers = require("bench", "qpsolvers", "the QP peers of bench/peers.py")
    H, G, lb, ub = qp.H, qp._G, qp.lbU, qp.ubU
    if solver in SPARSE_INPUT:  # given as they take it, not converted at every call
        import scipy.sparse as sps

        H = sps.csc_matrix(H)
    options = QP_PEER_OPTIONS[solver]
    m = qp.lq.n_u
    state = {"U": None}
    warm = solver in ("osqp", "proxqp", "piqp")  # those that take an initial guess

    def solve(x0, r):
        g = G @ np.concatenate([x0, r])
        init = {"initvals": state["U"]} if warm and state["U"] is not None else {}
        U = qpsolvers.solve_qp(H, g, lb=lb, ub=ub, solver=solver, **init, **options)
        if U is None:
            state["U"] = None
            return np.full(m, np.nan)
        state["U"] = U
        return U[:m]

    return solve


def qpoases_solver(ctrl):
    """qpOASES through ``casadi.conic`` on refrig's condensed QP (dense, warm-started)."""
    qp = CondensedQP(ctrl.lq, solver="qpoases")

    def solve(x0, r):
        sol = qp.solve(x0, r, with_cost=False)
        return sol.u[0] if sol.success else np.full(qp.lq.n_u, np.nan)

    return solve


def structured_qp(p: dict) -> dict:
    """The problem of ``peer_adapters.exact_discrete_problem`` as a sparse multiple-shooting QP.

    Variables ``w = [x0 u0 x1 u1 ... x_N-1 u_N-1 x_N]``; constraints ``A w = 0``, the gaps
    ``Ad x_k + Bd u_k - x_k+1``; cost ``1/2 w' H w + (L r)' w`` (plus a constant), from the
    stage forms ``[x; u; r]' Wh [x; u; r]`` and the end cost ``(C x_N - r)' Qf (C x_N - r)``.

    Returns
    -------
    dict
        ``H`` (nw, nw), ``A`` (N n, nw), ``L`` (nw, nz), the slices of ``x0`` and ``u0`` in
        ``w``, and ``nw``.
    """
    n, m, nz, N = p["n"], p["m"], p["nz"], p["N"]
    nw = N * (n + m) + n
    Wh, Qf, C = p["Wh"], p["Qf"], p["C"]
    H = np.zeros((nw, nw))
    L = np.zeros((nw, nz))
    A = np.zeros((N * n, nw))
    for k in range(N):
        i = k * (n + m)
        H[i:i + n + m, i:i + n + m] = 2 * Wh[:n + m, :n + m]
        L[i:i + n + m] = 2 * Wh[:n + m, n + m:]
        A[k * n:(k + 1) * n, i:i + n] = p["Ad"]
        A[k * n:(k + 1) * n, i + n:i + n + m] = p["Bd"]
        A[k * n:(k + 1) * n, i + n + m:i + 2 * n + m] = -np.eye(n)
    iN = N * (n + m)
    H[iN:, iN:] = 2 * C.T @ Qf @ C
    L[iN:] = -2 * C.T @ Qf
    return {"H": H, "A": A, "L": L, "x0": slice(0, n), "u0": slice(n, n + m), "nw": nw}


def hpipm_solver(p: dict, cost_scale: float = HPIPM_COST_SCALE):
    """HPIPM through ``casadi.conic`` on :func:`structured_qp` (its Riccati recursion over the
    stages), the initial state fixed by the bounds of ``x0``, warm-started from the previous
    solution."""
    s = structured_qp(p)
    s["H"], s["L"] = cost_scale * s["H"], cost_scale * s["L"]
    n, m, N = p["n"], p["m"], p["N"]
    H = ca.DM(s["H"])
    A = ca.DM(s["A"])
    H = ca.DM(ca.Sparsity(H.sparsity()), H.nonzeros())  # keep the structural zeros out
    opts = {"N": N, "nx": [n] * (N + 1), "nu": [m] * N + [0], "ng": [0] * (N + 1),
            "hpipm": dict(QP_PEER_OPTIONS["hpipm"]), "error_on_fail": False}
    solver = ca.conic("mpc_hpipm", "hpipm", {"h": ca.sparsify(H).sparsity(),
                                             "a": ca.sparsify(A).sparsity()}, opts)
    lbx = np.full(s["nw"], -np.inf)
    ubx = np.full(s["nw"], np.inf)
    for k in range(N):
        i = k * (n + m) + n
        lbx[i:i + m], ubx[i:i + m] = p["lb"], p["ub"]
    zeros = np.zeros(N * n)
    state = {"w": None}
    Hs, As = ca.sparsify(H), ca.sparsify(A)

    def solve(x0, r):
        lbx[s["x0"]] = x0
        ubx[s["x0"]] = x0
        args = {"h": Hs, "a": As, "g": s["L"] @ r, "lbx": lbx, "ubx": ubx, "lba": zeros,
                "uba": zeros}
        if state["w"] is not None:
            args["x0"] = state["w"]
        res = solver(**args)
        if not solver.stats()["success"]:
            state["w"] = None
            return np.full(m, np.nan)
        w = np.array(res["x"]).ravel()
        state["w"] = w
        return w[s["u0"]]

    return solve
