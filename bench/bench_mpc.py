"""Speed of the paper's controller (rmpc): time per MPC step, and a whole scenario run.

Usage: ``python bench/bench_mpc.py [--controller rmpc] [--qp-solver daqp] [--solver qp]
[--repeat 3] [--no-plant]``. ``--controller`` times another linear MPC of the study instead
(``ofmpc``, ``rmpc-sci``, ``rmpc-fci``; the chapter "Beyond the paper") in the same way, and
``--params FILE`` with the parameters of a file (``refrig tune``'s output).
``--controller nmpc`` (or ``nmpc-of``) times the nonlinear MPC instead, in closed loop on the
plant (it predicts with the plant's equations), and prints its median and worst step; target:
median at most ``--max-median-ms`` (2 ms for these two).

1. Step time: the RMPC runs the scenario's reference schedule in closed loop on its own
   identified prediction model (sampled exactly), so that only the controller costs time. One
   step is everything :meth:`refrig.control.rmpc.RMPC.step` does: observer update, conditional
   integral, QP (or NLP) solve, bookkeeping. Prints the median, 90th percentile and maximum
   step times and the median time inside the solver alone, each the median over ``--repeat``
   runs; target: median step at most ``--max-median-ms`` (0.03 ms for ``rmpc`` on its QP with
   DAQP, ten times DAQP's solve: the Python around the solve should cost no more than a few
   solves; 0.1 ms for the others and the other solvers).
2. Scenario run: the RMPC runs the scenario on the plant re-creation inside this process
   (plant built beforehand); prints the wall time and the speed factor against real time
   (median over ``--repeat`` runs) and how much of it the controller took; target: at least
   ``--min-speed`` (2000) times real time.
3. With ``--compare``, the same step timing with OSQP (polished), in the same run, and the
   ratio.

Exits with 1 if a target is missed. The machine's load is printed: on a shared machine the
figures vary from run to run.
"""

from __future__ import annotations

import argparse
import sys

from refrig.report.performance import (
    closed_loop_step_times,
    machine_load,
    mpc_step_times,
    scenario_speed,
)

#: The controllers timed in closed loop on the plant, and their default target median (ms).
NONLINEAR = {"nmpc": 2.0, "nmpc-of": 2.0}


def _print_steps(res: dict) -> None:
    for i, r in enumerate(res["runs"]):
        print(f"run {i + 1}: {r['steps']} steps; step median {r['median_ms']:.4f} ms, 90 % "
              f"{r['p90_ms']:.4f} ms, max {r['max_ms']:.3f} ms; solver median "
              f"{r['solver_median_ms']:.4f} ms; failures {r['failures']}")


def _read_params(args) -> dict:
    """The controller's parameters of ``--params`` (none without it)."""
    if not args.params:
        return {}
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import read_params

    print(f"parameters: {args.params}")
    return read_params(args.params, args.controller, controller_options(args.controller))


def _nonlinear(args) -> int:
    """nmpc or nmpc-of: the step timing in closed loop on the plant."""
    target = NONLINEAR[args.controller] if args.max_median_ms is None else args.max_median_ms
    params = _read_params(args)
    print(f"model: the plant's equations; scenario {args.scenario!r} in closed loop on the plant")
    res = closed_loop_step_times(args.controller, args.scenario, args.repeat, **params)
    for i, r in enumerate(res["runs"]):
        print(f"run {i + 1}: {r['steps']} steps in {r['wall_s']:.2f} s; step median "
              f"{r['median_ms']:.3f} ms, 90 % {r['p90_ms']:.3f} ms, max {r['max_ms']:.2f} ms; "
              f"CPU median {r['cpu_median_ms']:.3f} ms; solver median "
              f"{r['solver_median_ms']:.4f} ms; failures {r['failures']}")
    print(f"{args.controller} step ({res['solver']}): median {res['median_ms']:.3f} ms, 90 % "
          f"{res['p90_ms']:.3f} ms, worst {res['worst_ms']:.2f} ms, CPU median "
          f"{res['cpu_median_ms']:.3f} ms, solver alone {res['solver_median_ms']:.4f} ms "
          f"(target: median <= {target:g} ms)")
    print(machine_load())
    return 0 if res["median_ms"] <= target else 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller",
                        choices=("rmpc", "ofmpc", "rmpc-sci", "rmpc-fci", *NONLINEAR),
                        default="rmpc", help="the MPC to time (default: the paper's)")
    parser.add_argument("--solver", choices=("qp", "ipopt"), default="qp")
    parser.add_argument("--qp-solver", default="daqp")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--scenario", default="pid2018")
    parser.add_argument("--no-plant", action="store_true", help="skip the run on the plant")
    parser.add_argument("--compare", action="store_true",
                        help="also time the OSQP path in the same run")
    parser.add_argument("--params", default=None, metavar="FILE.toml",
                        help="the controller's parameters from a file (e.g. "
                             "data/results/tuning/rmpc-sci_best.toml)")
    parser.add_argument("--max-median-ms", type=float, default=None,
                        help="target median step (default 0.03 ms for rmpc with DAQP, else 0.1 "
                             "ms; 2 ms for nmpc, nmpc-of)")
    parser.add_argument("--min-speed", type=float, default=2000.0)
    args = parser.parse_args(argv)

    print(machine_load())
    if args.controller in NONLINEAR:
        return _nonlinear(args)
    if args.max_median_ms is None:
        fast = args.controller == "rmpc" and args.solver == "qp" and args.qp_solver == "daqp"
        args.max_median_ms = 0.03 if fast else 0.1
    print("model: identified (data/generated/models/identified_4th_order.json)")
    opts = {"qp_solver": args.qp_solver}
    if args.controller != "ofmpc":  # ofmpc has the QP path only
        opts["solver"] = args.solver
    params = _read_params(args)
    opts.update(params)
    res = mpc_step_times(scenario=args.scenario, repeat=args.repeat,
                         controller=args.controller, **opts)
    _print_steps(res)
    median = res["median_ms"]
    print(f"{args.controller} step ({res['solver']}): median {median:.4f} ms, 90 % {res['p90_ms']:.4f} ms, "
          f"solver alone {res['solver_median_ms']:.4f} ms (target: median <= "
          f"{args.max_median_ms:g} ms)")
    ok = median <= args.max_median_ms
    if args.compare:
        other = mpc_step_times(scenario=args.scenario, repeat=args.repeat, solver="qp",
                               qp_solver="osqp")
        print(f"MPC step ({other['solver']}), same run: median {other['median_ms']:.4f} ms, "
              f"solver alone {other['solver_median_ms']:.4f} ms; ratio to {res['solver']}: "
              f"{other['median_ms'] / median:.1f}x")

    if not args.no_plant:
        run = scenario_speed(args.controller, args.scenario, args.repeat, **params)
        speed = run["speed"]["median"]
        ctrl = run["controller_s"]["median"] if run["controller_s"] else float("nan")
        print(f"scenario {run['scenario']!r} on the plant: median {run['wall_s']['median']:.3f} s "
              f"wall for {run['simulated_s']:g} s simulated, {speed:.0f}x real time (best "
              f"{run['speed']['best']:.0f}x; on CPU time {run['speed_cpu']['median']:.0f}x; "
              f"target >= {args.min_speed:g}x); controller {ctrl:.3f} s of it")
        ok &= speed >= args.min_speed
    print(machine_load())
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
