"""Speed of a C1 run of the pid2018 scenario against real time.

Usage: ``python bench/bench_c1.py [--repeat 3] [--controller c1] [--plant MODULE:CLASS]``.
Prints the wall time of each run (plant reset included) and the speed factor, simulated time
over wall time, of the fastest run; exits with 1 if it is below ``--min-speed`` (500 by default,
the harness's acceptance criterion).
"""

from __future__ import annotations

import argparse
import sys
import time

from refrig.benchmark.registry import make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.protocol import import_object


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--controller", default="c1")
    parser.add_argument("--scenario", default="pid2018")
    parser.add_argument("--plant", default="refrig.plant.model:PlantSimulator")
    parser.add_argument("--min-speed", type=float, default=500.0)
    args = parser.parse_args(argv)

    scenario = load_scenario(args.scenario)
    plant_class = import_object(args.plant)
    walls = []
    for i in range(args.repeat):
        plant = plant_class()  # construction (model build) is not part of a run
        controller = make_controller(args.controller)
        start = time.perf_counter()
        run_closed_loop(controller, scenario, plant=plant)
        walls.append(time.perf_counter() - start)
        print(f"run {i + 1}: {walls[-1]:.3f} s wall for {scenario.duration_s:g} s simulated "
              f"({scenario.duration_s / walls[-1]:.0f}x real time)")
    speed = scenario.duration_s / min(walls)
    print(f"{args.controller} on {scenario.name}: best {min(walls):.3f} s, "
          f"speed factor {speed:.0f}x real time (required: {args.min_speed:g}x)")
    return 0 if speed >= args.min_speed else 1


if __name__ == "__main__":
    sys.exit(main())
