"""Speed of the paper's controller (rmpc): time per MPC step, and a whole scenario run.

Usage: ``python bench/bench_mpc.py [--qp-solver osqp] [--solver qp] [--repeat 3] [--plant]``.

1. Step time: the RMPC runs the 1400-s scenario's reference schedule in closed loop on its own
   prediction model (sampled exactly), so that only the controller costs time. One step is
   everything :meth:`refrig.control.mpc.RMPC.step` does: observer update, conditional integral, QP (or
   NLP) solve, bookkeeping. Prints the median, 90th percentile and maximum over the run (the
   fastest of ``--repeat`` runs) and the median time inside the solver alone.
2. Scenario run: if the identified model exists (``data/models/identified_4th_order.json``) or
   ``--plant`` is given, the RMPC runs the scenario on the plant re-creation through
   :func:`refrig.benchmark.runner.run_closed_loop`; prints the wall time and the speed factor against
   real time (simulated time over wall time), and how much of the wall time the controller took.

The model is the identified one if it exists, else a synthetic 4th-order 2x2 model (said in the
output). Exits with 1 if the median step exceeds ``--max-median-ms`` (1 ms) or the scenario
run's speed factor is below ``--min-speed`` (200).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from refrig.benchmark.scenario import load_scenario
from refrig.control.lti import LinearModel
from refrig.control.mpc import RMPC, load_default_model
from refrig.control.observer import zoh_discretize
from refrig.plant.signals import U0, Y0


def synthetic_model() -> LinearModel:
    """The stable 4th-order 2x2 test model of tests/test_mpc.py (time constants 8 to 60 s)."""
    A = np.diag([-1 / 15, -1 / 40, -1 / 8, -1 / 60])
    A[0, 1] = 0.01
    B = np.array([[0.02, -0.05], [0.01, 0.03], [-0.04, 0.06], [0.005, 0.01]])
    C = np.array([[1.0, 0.5, 0.2, -0.3], [0.4, -1.0, 0.8, 0.6]])
    return LinearModel(A, B, C, np.zeros((2, 2)), u_op=U0, y_op=Y0, meta={"synthetic": True})


def step_times(ctrl: RMPC, model: LinearModel, references: np.ndarray) -> tuple[float, np.ndarray]:
    """Run ``ctrl`` on ``model`` (exact ZOH) over the references; wall time and step times."""
    Ad, Bd = zoh_discretize(model.A, model.B, ctrl.Ts_s)
    x = ctrl.observer.steady_state(U0)
    start = time.perf_counter()
    ctrl.reset(model.y_op + model.C @ x, U0)
    for k, r in enumerate(references):
        y = model.y_op + model.C @ x
        u = ctrl.step(k * ctrl.Ts_s, y, r)
        x = Ad @ x + Bd @ (u - model.u_op)
    wall = time.perf_counter() - start
    return wall, np.array([h.step_time_s for h in ctrl.history])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver", choices=("qp", "ipopt"), default="qp")
    parser.add_argument("--qp-solver", default="daqp")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--scenario", default="pid2018")
    parser.add_argument("--plant", action="store_true",
                        help="run the scenario on the plant even with the synthetic model")
    parser.add_argument("--max-median-ms", type=float, default=1.0)
    parser.add_argument("--min-speed", type=float, default=200.0)
    args = parser.parse_args(argv)

    try:
        model, origin = load_default_model(), "identified (data/models/identified_4th_order.json)"
    except FileNotFoundError:
        model, origin = synthetic_model(), "synthetic (no identified model yet)"
    print(f"model: {origin}")
    scenario = load_scenario(args.scenario)
    references = scenario.references()
    kwargs = {"model": model, "solver": args.solver, "qp_solver": args.qp_solver}
    ok = True

    best = None
    for i in range(args.repeat):
        ctrl = RMPC(**kwargs)
        wall, t = step_times(ctrl, model, references)
        solve = np.array([h.solve_time_s for h in ctrl.history])
        print(f"run {i + 1}: {len(t)} steps in {wall:.3f} s; step median {np.median(t) * 1e3:.3f} ms, "
              f"90 % {np.percentile(t, 90) * 1e3:.3f} ms, max {t.max() * 1e3:.3f} ms; "
              f"solver median {np.nanmedian(solve) * 1e3:.3f} ms; failures {ctrl.n_failures}")
        if best is None or np.median(t) < np.median(best):
            best = t
    median_ms = float(np.median(best)) * 1e3
    solver = args.solver if args.solver == "ipopt" else f"qp/{args.qp_solver}"
    print(f"MPC step ({solver}): median {median_ms:.3f} ms (target <= {args.max_median_ms:g} ms)")
    ok &= median_ms <= args.max_median_ms

    if args.plant or not model.meta.get("synthetic", False):
        from refrig.benchmark.runner import run_closed_loop
        from refrig.plant.model import PlantSimulator

        sim = PlantSimulator()
        ctrl = RMPC(**kwargs)
        result = run_closed_loop(ctrl, scenario, plant=sim)
        wall = result.meta["wall_s"]
        ctrl_s = float(np.sum([h.step_time_s for h in ctrl.history]))
        speed = result.meta["speed_factor"]
        print(f"scenario {scenario.name!r} on the plant: {wall:.2f} s wall for "
              f"{scenario.duration_s:g} s simulated, speed factor {speed:.0f}x real time "
              f"(target >= {args.min_speed:g}x); controller {ctrl_s:.2f} s of it, "
              f"{ctrl.n_failures} solver failures")
        ok &= speed >= args.min_speed
    else:
        print("scenario run on the plant: skipped (no identified model; --plant forces it)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
