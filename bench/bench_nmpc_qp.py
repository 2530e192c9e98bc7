"""The QP of nmpc's real-time iteration: condensed with DAQP against uncondensed with HPIPM.

Usage: ``python bench/bench_nmpc_qp.py [--samples 300] [--repeat 20]``.

nmpc runs the first ``--samples`` samples of pid2018 in closed loop on the plant and keeps
every iteration's linearized problem (sensitivities, shooting gaps, output Jacobians, bounds).
Each is then solved

* condensed: :func:`refrig.control.nmpc.condense` (the states eliminated) and
  :func:`refrig.control.nmpc.solve_box_least_squares` (DAQP on the 20 moves), as nmpc does;
* uncondensed: the states kept as variables (14 per node, the dynamics as equality
  constraints), the stage-wise structure HPIPM's Riccati recursion exploits, through
  ``casadi.conic('hpipm')`` (and FATROP the same way with ``--fatrop``).

Prints the median time per problem (thread CPU time, so that the machine's other load counts
less; the median of ``--repeat`` solves of each) and the largest difference of the first move
between the two. This is the measurement behind nmpc's choice of the condensed form.
"""

from __future__ import annotations

import argparse
import sys
import time

import casadi as ca
import numpy as np

from refrig.benchmark.registry import make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.nmpc import condense, solve_box_least_squares
from refrig.report.performance import machine_load


def record(samples: int) -> tuple[object, list[dict]]:
    """nmpc on the first ``samples`` samples of pid2018; each iteration's problem."""
    ctrl = make_controller("nmpc")
    problems = []
    inner = ctrl._condensed

    def keep(d, r):
        A, b, lb, ub = inner(d, r)
        S, gaps = ctrl._last
        problems.append({"S": S.copy(), "gaps": gaps.copy(), "YJ": ctrl._YJ.copy(), "r": r.copy(),
                         "lb": lb.copy(), "ub": ub.copy()})
        return A, b, lb, ub

    ctrl._condensed = keep
    scenario = load_scenario("pid2018")
    run_closed_loop(ctrl, scenario.head(samples * scenario.Ts_s))
    return ctrl, problems[:samples]


def structured_qp(p: dict, scale: np.ndarray, lm: float) -> dict:
    """The uncondensed QP of one iteration: variables (dx_0, du_0, dx_1, du_1, ..., dx_N),
    ``dx_0 = 0``, the dynamics as equalities; ``{"H", "g", "A", "lba", "uba", "lbx", "ubx"}``."""
    S, gaps, YJ, r = p["S"], p["gaps"], p["YJ"], p["r"]
    N, n, nz = S.shape
    m = nz - n
    nv = N * (n + m) + n
    ix = [j * (n + m) for j in range(N + 1)]  # dx_j
    iu = [j * (n + m) + n for j in range(N)]  # du_j
    H, g = np.zeros((nv, nv)), np.zeros(nv)
    for j in range(N):
        C, W = YJ[j][:, 1:], scale[j].T @ scale[j]
        sl = slice(ix[j + 1], ix[j + 1] + n)
        H[sl, sl] += 2 * C.T @ W @ C
        g[sl] += 2 * C.T @ W @ (YJ[j][:, 0] - r)
        su = slice(iu[j], iu[j] + m)
        H[su, su] += 2 * lm * np.eye(m)
    A, rhs = np.zeros((N * n, nv)), np.zeros(N * n)
    for j in range(N):
        rows = slice(j * n, (j + 1) * n)
        A[rows, ix[j + 1]:ix[j + 1] + n] = np.eye(n)
        A[rows, ix[j]:ix[j] + n] = -S[j][:, :n]
        A[rows, iu[j]:iu[j] + m] = -S[j][:, n:]
        rhs[rows] = gaps[:, j]
    lbx, ubx = np.full(nv, -np.inf), np.full(nv, np.inf)
    lbx[ix[0]:ix[0] + n] = ubx[ix[0]:ix[0] + n] = 0.0
    for j in range(N):
        lbx[iu[j]:iu[j] + m], ubx[iu[j]:iu[j] + m] = p["lb"][m * j:m * j + m], p["ub"][m * j:m * j + m]
    # the structural pattern: every block that can be nonzero (the same for every iteration)
    Hmask, Amask = np.zeros((nv, nv), bool), np.zeros((N * n, nv), bool)
    for j in range(N):
        Hmask[ix[j + 1]:ix[j + 1] + n, ix[j + 1]:ix[j + 1] + n] = True
        Hmask[iu[j]:iu[j] + m, iu[j]:iu[j] + m] = True
        Amask[j * n:(j + 1) * n, ix[j]:ix[j] + n + m] = True  # A_j, B_j
        Amask[j * n:(j + 1) * n, ix[j + 1]:ix[j + 1] + n] = np.eye(n, dtype=bool)  # I
    return {"H": H, "g": g, "A": A, "lba": rhs, "uba": rhs, "lbx": lbx, "ubx": ubx,
            "iu0": slice(iu[0], iu[0] + m), "Hmask": Hmask, "Amask": Amask,
            "dims": {"N": N, "nx": [n] * (N + 1), "nu": [m] * N + [0], "ng": [0] * (N + 1)}}


def _sparse(values: np.ndarray, mask: np.ndarray) -> ca.DM:
    """``values`` on the structural pattern ``mask`` (zeros inside it kept as entries)."""
    rows, cols = np.nonzero(mask)
    sp = ca.Sparsity.triplet(mask.shape[0], mask.shape[1], rows.tolist(), cols.tolist())
    r, c = (np.asarray(a) for a in sp.get_triplet())
    return ca.DM(sp, values[r, c].tolist())


def _timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.thread_time()
        out = fn()
        times.append(time.thread_time() - t0)
    return float(np.median(times)), out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--fatrop", action="store_true", help="also FATROP (casadi.conic)")
    args = parser.parse_args(argv)
    print(machine_load())
    ctrl, problems = record(args.samples)
    scale = ctrl._node_weights[:, None, None] * ctrl._sqrtW
    lm = ctrl.lm
    first = structured_qp(problems[0], scale, lm)
    sp = {"h": _sparse(first["H"], first["Hmask"]).sparsity(),
          "a": _sparse(first["A"], first["Amask"]).sparsity()}
    solvers = {"hpipm": ca.conic("nmpc_hpipm", "hpipm", sp,
                                 {"error_on_fail": False, **first["dims"], "hpipm": {"iter_max": 100,
                                  "res_g_max": 1e-10, "res_b_max": 1e-10, "res_d_max": 1e-10,
                                  "res_m_max": 1e-10}, "print_problem": False})}
    if args.fatrop:
        solvers["fatrop"] = ca.conic("nmpc_fatrop", "fatrop", sp, {"error_on_fail": False,
                                     "print_problem": False, "print_time": False})
    t_dense, t_struct = [], {k: [] for k in solvers}
    worst = {k: 0.0 for k in solvers}
    for p in problems:
        t, (A, b) = _timed(lambda p=p: condense(p["S"], p["gaps"], p["YJ"], scale, p["r"]),
                           args.repeat)
        ts, dU = _timed(lambda A=A, b=b, p=p: solve_box_least_squares(A, b, lm, p["lb"], p["ub"]),
                        args.repeat)
        t_dense.append(t + ts)
        q = structured_qp(p, scale, lm)
        args_qp = {k: ca.DM(q[k]) for k in ("g", "lba", "uba", "lbx", "ubx")}
        args_qp["h"], args_qp["a"] = _sparse(q["H"], q["Hmask"]), _sparse(q["A"], q["Amask"])
        for name, solver in solvers.items():
            ts, sol = _timed(lambda solver=solver, a=args_qp: solver(**a), args.repeat)
            t_struct[name].append(ts)
            u0 = np.asarray(sol["x"]).ravel()[q["iu0"]]
            worst[name] = max(worst[name], float(np.abs(u0 - dU[:2]).max()))
    print(f"{len(problems)} iterations of nmpc on pid2018 (20 moves, 14 states, 10 intervals)")
    print(f"condensed, DAQP (condensing + solve): median {np.median(t_dense) * 1e3:.4f} ms, "
          f"max {np.max(t_dense) * 1e3:.4f} ms")
    for name in solvers:
        print(f"uncondensed, {name} (casadi.conic, data already set up): median "
              f"{np.median(t_struct[name]) * 1e3:.4f} ms, max {np.max(t_struct[name]) * 1e3:.4f} "
              f"ms; max |du0 - DAQP's| {worst[name]:.2e}")
    print(machine_load())
    return 0


if __name__ == "__main__":
    sys.exit(main())
