"""Speed of the plant's open-loop simulation against real time, its reset, build and accuracy.

Usage: ``python bench/bench_plant.py [--repeat 3] [--seconds 1400] [--seed 0] [--no-error]``.

1. Build: the plant built in this process (from the compiled-plant cache if it is there; the
   first build compiles it, which is not counted).
2. Stepping: ``--seconds`` samples of the plant with the inputs changing every second (a seeded
   random staircase within ±3 % of the nominal valve opening and ±1 Hz of the nominal speed,
   disturbances nominal). Prints, per repeat, the reset to the nominal steady state and the
   stepping time, then the median speed factor (simulated time over stepping time) and the
   median reset. Targets: stepping at least ``--min-speed`` (5000) times real time, a reset
   within ``--max-reset-s`` (0.1 s).
3. Accuracy: the integrator (RK4, 12 substeps per 1-s sample) against a tight reference (RK4,
   96 substeps; it differs from 192 substeps by less than 1e-6 K) over 600 s of the same
   staircase and of a wide one (±10 %, ±5 Hz): the largest output errors, in K.
4. The slowest poles of the linearization at the nominal point and their time constants.

Exits with 1 if a target is missed. The machine's load is printed: on a shared machine the
figures vary from run to run; they are medians of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from refrig.plant.model import default_plant
from refrig.plant.signals import D0, U0
from refrig.report.performance import integrator_error, machine_load, plant_speed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seconds", type=int, default=1400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-speed", type=float, default=5000.0)
    parser.add_argument("--max-reset-s", type=float, default=0.1)
    parser.add_argument("--no-error", action="store_true", help="skip the accuracy check")
    parser.add_argument("--poles", type=int, default=5, help="how many of the slowest poles to print")
    args = parser.parse_args(argv)

    print(machine_load())
    t0 = time.perf_counter()
    plant = default_plant()
    where = "from the cache" if plant.compiled_key and plant._symbolic is None else "built now"
    print(f"plant build: {time.perf_counter() - t0:.3f} s ({where}; compiled artefact "
          f"{plant.compiled_key[:12] if plant.compiled_key else 'none: interpreted'})")

    res = plant_speed(plant, args.seconds, args.seed, args.repeat)
    for i, (r, s) in enumerate(zip(res["reset_s"]["all"], res["steps_s"]["all"])):
        print(f"run {i + 1}: reset {r * 1e3:.2f} ms, {args.seconds} steps {s:.3f} s "
              f"({s / args.seconds * 1e6:.0f} us per 1-s sample): "
              f"{res['simulated_s'] / s:.0f}x real time")
    speed, reset = res["speed"]["median"], res["reset_s"]["median"]
    print(f"stepping: median {speed:.0f}x real time (best {res['speed']['best']:.0f}x; "
          f"target >= {args.min_speed:g}x); with the reset {res['speed_with_reset']['median']:.0f}x; "
          f"on CPU time {res['speed_cpu']['median']:.0f}x")
    print(f"reset to the nominal steady state: median {reset * 1e3:.2f} ms "
          f"(target <= {args.max_reset_s * 1e3:g} ms); final y = {np.round(res['final_y'], 3)}")
    ok = speed >= args.min_speed and reset <= args.max_reset_s

    if not args.no_error:
        for hw in ((3.0, 1.0), (10.0, 5.0)):
            err = integrator_error(plant, seconds=600, seed=args.seed, half_width=hw)
            print(f"integrator RK4 x{err['substeps']} vs RK4 x{err['reference_substeps']} over "
                  f"{err['seconds']} s, inputs +-{hw[0]:g} % / +-{hw[1]:g} Hz every second: "
                  f"max |error| {err['max_abs_K'][0]:.1e} K (Tsec_evap_out), "
                  f"{err['max_abs_K'][1]:.1e} K (TSH)")

    lin = plant.linearize(plant.steady_state(U0, D0))
    poles = lin.poles()
    print(f"linearization at the nominal point: {poles.size} poles (charge-preserving); "
          f"slowest {args.poles}:")
    for p in poles[: args.poles]:
        print(f"  p = {p.real:+.5f} {p.imag:+.5f}j 1/s   tau = -1/Re(p) = {-1.0 / p.real:7.2f} s")
    print(f"  fastest: p = {poles[-1].real:+.3f} 1/s (tau = {-1.0 / poles[-1].real:.3f} s)")
    print(machine_load())
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
