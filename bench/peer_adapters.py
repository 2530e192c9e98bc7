"""The paper's MPC problem solved by refrig and by peer tools, timed side by side.

The problem is the one the ``rmpc`` controller solves at every sample: the identified
4th-order model, the paper's cost (the paper's output weight, from refrig.published, on the integral over the 10-s
horizon and on the end point), ten 1-s intervals of piecewise-constant inputs, the benchmark's
input bounds. :func:`exact_discrete_problem` writes it in the same exact discrete-time form for
every tool: the model sampled with a zero-order hold, and the integral of each interval's cost
as a quadratic form in (state, input, reference) by Van Loan's formula (the matrices of
refrig's condensed QP), so that every tool solves the same problem and their first moves can be
compared. :func:`recorded_problems` takes the problems of a recorded closed-loop run.

Solvers, each built once and called in order (warm-started the way the tool does by default):
:func:`refrig_solver` (:class:`refrig.control.ocp.CondensedQP` with DAQP, what ``rmpc`` calls),
:func:`do_mpc_solver` (``do_mpc.controller.MPC``, IPOPT), :func:`python_control_solver`
(``control.optimal.OptimalControlProblem.compute_trajectory``, what ``solve_ocp`` calls, SciPy's
SLSQP with its default options) and :func:`casadi_opti_solver` (CasADi ``Opti``, IPOPT).
do-mpc is an optional extra (``pip install -e .[bench]``); the others are in the environment.
:func:`compare` runs them and returns the table that ``bench/peers.py`` stores.
"""

from __future__ import annotations

__all__ = ["GROUPS", "IPOPT_TOL", "TOOLS", "casadi_opti_solver", "compare", "do_mpc_solver",
           "exact_discrete_problem", "hard_window", "python_control_solver", "recorded_problems",
           "refrig_solver", "timed"]

import time
import warnings
from importlib.metadata import version

import casadi as ca
import numpy as np
import peer_qp

from refrig.control.lti import zoh_discretize
from refrig.control.ocp import CondensedQP, van_loan_gramian
from refrig.extras import require

IPOPT_TOL = 1e-10


def recorded_problems(stride: int, scenario: str = "pid2018"):
    """The rmpc controller after a closed-loop run on the plant over ``scenario``, and the
    problems (x_hat, r_mpc - y_op) of every ``stride``-th step of that run."""
    from refrig.benchmark.runner import run_closed_loop
    from refrig.benchmark.scenario import load_scenario
    from refrig.control.rmpc import RMPC

    ctrl = RMPC(keep_predictions=False)
    run_closed_loop(ctrl, load_scenario(scenario))
    y_op = ctrl.model.y_op
    return ctrl, [(h.x_hat.copy(), h.r_mpc - y_op) for h in ctrl.history[::stride]]


def exact_discrete_problem(ctrl) -> dict:
    """The problem as x+ = Ad x + Bd u, stage cost [x;u;r]' Wh [x;u;r], end (Cx - r)' Qf (Cx - r)."""
    lq = ctrl.lq
    n, m, nz = lq.n_x, lq.n_u, lq.n_z
    h = (lq.horizon[1] - lq.horizon[0]) / lq.N_u
    Fa = np.zeros((n + m + nz, n + m + nz))
    Fa[:n, :n], Fa[:n, n:n + m] = lq.A, lq.B
    Ma = np.hstack([lq.Cz, lq.Dz, -np.eye(nz)])
    _, Wh = van_loan_gramian(Fa, Ma.T @ lq.Q @ Ma, h)
    Ad, Bd = zoh_discretize(lq.A, lq.B, h)
    if np.any(lq.Dz):
        raise ValueError("the peers' end cost assumes no direct feed-through (D = 0)")
    return {"Ad": Ad, "Bd": Bd, "C": lq.Cz, "Wh": (Wh + Wh.T) / 2, "Qf": lq.Qf, "N": lq.N_u,
            "lb": lq.u_min, "ub": lq.u_max, "n": n, "m": m, "nz": nz}


def timed(solve, problems):
    """Solve every problem in order; the solve times (s) and first moves."""
    times, moves = [], []
    for x0, r in problems:
        t0 = time.perf_counter()
        u0 = solve(x0, r)
        times.append(time.perf_counter() - t0)
        moves.append(np.asarray(u0, dtype=float).ravel()[:2])
    return np.array(times), np.array(moves)


def refrig_solver(ctrl):
    qp = CondensedQP(ctrl.lq, solver="daqp")
    return lambda x0, r: qp.solve(x0, r).u[0]


def casadi_opti_solver(p: dict):
    opti = ca.Opti()
    U = opti.variable(p["m"], p["N"])
    x0 = opti.parameter(p["n"])
    r = opti.parameter(p["nz"])
    x, cost = x0, 0
    for k in range(p["N"]):
        xa = ca.vertcat(x, U[:, k], r)
        cost += ca.bilin(p["Wh"], xa, xa)
        x = p["Ad"] @ x + p["Bd"] @ U[:, k]
    zb = p["C"] @ x - r
    cost += ca.bilin(p["Qf"], zb, zb)
    opti.minimize(cost)
    opti.subject_to(opti.bounded(np.tile(p["lb"][:, None], (1, p["N"])), U,
                                 np.tile(p["ub"][:, None], (1, p["N"]))))
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "sb": "yes", "tol": IPOPT_TOL})
    state = {"U": None}

    def solve(x0v, rv):
        opti.set_value(x0, x0v)
        opti.set_value(r, rv)
        if state["U"] is not None:
            opti.set_initial(U, state["U"])
        sol = opti.solve()
        state["U"] = sol.value(U)
        return np.atleast_2d(state["U"])[:, 0]

    return solve


def do_mpc_solver(p: dict):
    do_mpc = require("bench", "do_mpc", "the do-mpc peer of bench/peers.py")

    model = do_mpc.model.Model("discrete", "SX")
    x = model.set_variable("_x", "x", shape=(p["n"], 1))
    u = model.set_variable("_u", "u", shape=(p["m"], 1))
    r = model.set_variable("_tvp", "r", shape=(p["nz"], 1))
    model.set_rhs("x", ca.mtimes(p["Ad"], x) + ca.mtimes(p["Bd"], u))
    xa = ca.vertcat(x, u, r)
    zb = ca.mtimes(p["C"], x) - r
    model.set_expression("stage", ca.bilin(p["Wh"], xa, xa))
    model.set_expression("terminal", ca.bilin(p["Qf"], zb, zb))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = p["N"]
    mpc.settings.t_step = 1.0
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0,
                                "ipopt.tol": IPOPT_TOL}
    mpc.set_objective(mterm=model.aux["terminal"], lterm=model.aux["stage"])
    mpc.set_rterm(u=0.0)
    mpc.bounds["lower", "_u", "u"] = p["lb"]
    mpc.bounds["upper", "_u", "u"] = p["ub"]
    template = mpc.get_tvp_template()
    current_r = np.zeros(p["nz"])

    def tvp_fun(t_now):
        for k in range(p["N"] + 1):
            template["_tvp", k, "r"] = current_r
        return template

    mpc.set_tvp_fun(tvp_fun)
    mpc.setup()
    started = {"done": False}

    def solve(x0v, rv):
        current_r[:] = rv
        if not started["done"]:
            mpc.x0 = x0v
            mpc.set_initial_guess()
            started["done"] = True
        return mpc.make_step(np.asarray(x0v, dtype=float).reshape(-1, 1))

    return solve


def python_control_solver(p: dict):
    import control as ct
    import control.optimal as opt

    sys_d = ct.ss(p["Ad"], p["Bd"], p["C"], np.zeros((p["nz"], p["m"])), dt=1.0)
    timepts = np.arange(p["N"] + 1, dtype=float)
    r = np.zeros(p["nz"])
    Wh, Qf, C = p["Wh"], p["Qf"], p["C"]

    def stage(x, u):
        xa = np.concatenate([x, u, r])
        return float(xa @ Wh @ xa)

    def terminal(x, u):
        z = C @ x - r
        return float(z @ Qf @ z)

    # SciPy's SLSQP with its default options, as a user of python-control gets it (tighter
    # ftol made it slower, and its moves were still 1e-2 off: see the module docstring)
    ocp = opt.OptimalControlProblem(
        sys_d, timepts, stage, [opt.input_range_constraint(sys_d, p["lb"], p["ub"])],
        terminal_cost=terminal)
    state = {"guess": None}

    def solve(x0v, rv):
        r[:] = rv
        res = ocp.compute_trajectory(x0v, initial_guess=state["guess"], print_summary=False)
        state["guess"] = res.inputs
        if not res.success:
            raise RuntimeError(f"python-control: {res.message}")
        return res.inputs[:, 0]

    return solve


def hard_window(problems, n: int) -> slice:
    """``n`` consecutive problems from the first change of the reference (where the inputs
    move most): the window a slow tool solves instead of all problems."""
    refs = np.array([r for _, r in problems])
    change = np.flatnonzero(np.any(np.abs(np.diff(refs, axis=0)) > 1e-9, axis=1))
    start = int(change[0]) + 1 if change.size else 0
    start = max(0, min(start, len(problems) - n))
    return slice(start, start + n)


#: The groups of the comparison, kept apart: what each solves, and whether its times compare
#: like for like with DAQP's (the same QP handed to another QP solver).
GROUPS = {
    "qp": {"title": "The same condensed QP, other QP solvers",
           "like_for_like": True,
           "what": "the recorded condensed QPs exactly as refrig solves them (dense Hessian, "
                   "box bounds, linear term of the recorded state and reference)"},
    "structured": {"title": "The same MPC problem as a structured (multiple-shooting) QP",
                   "like_for_like": True,
                   "what": "the same optimum from the states-as-variables sparse QP, solved "
                           "by a Riccati-based interior-point method (acados's approach)"},
    "nlp": {"title": "NLP tools: the same problem solved as a nonlinear program",
            "like_for_like": False,
            "what": "general-purpose modelling tools that hand the problem to a nonlinear "
                    "programming solver (IPOPT, SLSQP); not QP solvers, so their times are "
                    "those of a different kind of method"},
}

#: (label, key, group, distribution whose version is recorded)
TOOLS = (
    ("refrig (CondensedQP, DAQP)", "refrig", "qp", "refrig"),
    *((f"{label} via qpsolvers{' (polished)' if name == 'osqp' else ''}", f"qpsolvers-{name}",
       "qp", peer_qp.QPSOLVERS_PEERS[name])
      for name, label in (("daqp", "DAQP"), ("proxqp", "ProxQP"), ("piqp", "PIQP"),
                          ("osqp", "OSQP"), ("highs", "HiGHS"), ("quadprog", "quadprog"))),
    ("qpOASES via CasADi conic", "qpoases", "qp", "casadi"),
    ("HPIPM via CasADi conic (multiple shooting)", "hpipm", "structured", "casadi"),
    ("do-mpc (IPOPT)", "do-mpc", "nlp", "do-mpc"),
    ("python-control (OptimalControlProblem, SLSQP)", "control", "nlp", "control"),
    ("CasADi Opti (IPOPT)", "casadi", "nlp", "casadi"),
)


def _makers(ctrl, p: dict) -> dict:
    qp = CondensedQP(ctrl.lq, solver="daqp")
    makers = {"refrig": lambda: refrig_solver(ctrl), "do-mpc": lambda: do_mpc_solver(p),
              "control": lambda: python_control_solver(p),
              "casadi": lambda: casadi_opti_solver(p),
              "qpoases": lambda: peer_qp.qpoases_solver(ctrl),
              "hpipm": lambda: peer_qp.hpipm_solver(p)}
    for name in peer_qp.QPSOLVERS_PEERS:
        makers[f"qpsolvers-{name}"] = lambda name=name: peer_qp.qpsolvers_solver(qp, name)
    return makers


def compare(stride: int = 5, slow_problems: int = 10,
            tools=tuple(key for _, key, _, _ in TOOLS), report=print) -> dict:
    """Solve the recorded problems with each tool; times and first-move differences.

    refrig (DAQP) comes first: every ratio and difference is to it, measured in the same run.
    python-control (seconds per solve) takes only :func:`hard_window` of ``slow_problems``.
    ``report`` receives one line per tool as it finishes. Each entry carries its ``group``
    (:data:`GROUPS`); a solve that raises or returns no solution is counted in ``failures``
    and left out of the difference.
    """
    ctrl, problems = recorded_problems(stride)
    p = exact_discrete_problem(ctrl)
    makers = _makers(ctrl, p)
    n_all = len(problems)
    results, ref_moves, ref_median = [], None, None
    for name, package, group, distribution in TOOLS:
        if package not in tools:
            continue
        window = hard_window(problems, slow_problems) if package == "control" else slice(0, n_all)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # do-mpc warns about optional features at import
            solve = makers[package]()
            t, moves, failures = peer_qp.timed_safely(solve, problems[window])
        median, p90 = float(np.median(t)) * 1e3, float(np.percentile(t, 90)) * 1e3
        if ref_moves is None:
            if package != "refrig":
                raise ValueError("refrig must be among the tools (the reference of the table)")
            ref_moves, ref_median = moves, median
        diff = np.abs(moves - ref_moves[window])
        du0 = float(np.nanmax(diff)) if np.isfinite(diff).any() else float("nan")
        entry = {"tool": name, "package": package, "group": group,
                 "version": version(distribution),
                 "problems": int(t.size), "first_problem": int(window.start),
                 "median_ms": median, "p90_ms": p90, "ratio_to_refrig": median / ref_median,
                 "max_du0": du0, "failures": failures}
        results.append(entry)
        report(f"[{group:<10s}] {name:<46s} {t.size:4d} problems  median {median:9.4f} ms  "
               f"p90 {p90:9.4f} ms  {median / ref_median:8.1f}x DAQP  max |du0 - DAQP| "
               f"{du0:.1e}  failures {failures}")
    return {"problems": n_all, "stride": stride, "N": p["N"], "ipopt_tol": IPOPT_TOL,
            "groups": GROUPS, "qp_options": peer_qp.QP_PEER_OPTIONS, "tools": results}
