"""Speed of a whole ``refrig simulate`` process, and the plant build in a new process.

Usage: ``python bench/bench_process.py [--controller rmpc] [--scenario pid2018] [--repeat 5]``.

1. ``refrig simulate --controller C --scenario S --out FILE`` run ``--repeat`` times as a new
   process (start, imports, plant built from the compiled-plant cache, run, CSV written), timed
   from outside: the median wall time and the speed factor (simulated time over wall time);
   target at least ``--min-speed`` (500) times real time. The first run also fills the caches
   if they are empty, so it is run once before the timed ones.
2. The plant build in a new process (``Plant()`` timed inside a fresh interpreter); target at
   most ``--max-build-s`` (0.5 s).

Exits with 1 if a target is missed. The machine's load is printed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from refrig.report.performance import machine_load, process_speed

_BUILD = ("import time; t0 = time.perf_counter(); from refrig.plant.model import Plant; "
          "t1 = time.perf_counter(); p = Plant(); t2 = time.perf_counter(); "
          "print(t1 - t0, t2 - t1, p._symbolic is None)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="rmpc")
    parser.add_argument("--scenario", default="pid2018")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--min-speed", type=float, default=500.0)
    parser.add_argument("--max-build-s", type=float, default=0.5)
    args = parser.parse_args(argv)

    print(machine_load())
    process_speed(args.controller, args.scenario, repeat=1)  # fills the caches if empty
    res = process_speed(args.controller, args.scenario, repeat=args.repeat)
    walls = ", ".join(f"{w:.2f}" for w in res["wall_s"]["all"])
    speed = res["speed"]["median"]
    print(f"{res['command']}: wall {walls} s; median {res['wall_s']['median']:.2f} s for "
          f"{res['simulated_s']:g} s simulated: {speed:.0f}x real time (best "
          f"{res['speed']['best']:.0f}x; on CPU time {res['speed_cpu']['median']:.0f}x; "
          f"target >= {args.min_speed:g}x)")
    ok = speed >= args.min_speed

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(__file__).resolve().parent.parent), *filter(None, [os.environ.get("PYTHONPATH")])])}
    imports, builds, cached = [], [], []
    for _ in range(args.repeat):
        out = subprocess.run([sys.executable, "-c", _BUILD], env=env, capture_output=True,
                             text=True, check=True).stdout.split()
        imports.append(float(out[0]))
        builds.append(float(out[1]))
        cached.append(out[2] == "True")
    build = float(np.median(builds))
    print(f"new process: import of refrig.plant.model median {np.median(imports):.3f} s, "
          f"Plant() median {build:.3f} s ({'from the cache' if all(cached) else 'BUILT'}; "
          f"target <= {args.max_build_s:g} s)")
    ok &= build <= args.max_build_s
    print(machine_load())
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
