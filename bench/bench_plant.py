"""Speed of the plant's open-loop simulation against real time, and its time constants.

Usage: ``python bench/bench_plant.py [--repeat 3] [--seconds 1400] [--seed 0]``.

Simulates ``--seconds`` (default: the 1400-s scenario's worth) of the plant with the inputs
changing every second: a seeded random staircase within ±3 % of the nominal valve opening and
±1 Hz of the nominal speed, disturbances nominal. Prints the wall time of each run (from the
nominal steady state on; the plant build is excluded, the ``reset`` to the steady state is
included and also shown alone) and the speed factor, simulated time over wall time, of the
fastest run. Then prints the slowest poles of the linearization at the nominal point and their
time constants -1/Re(p). Exits with 1 if the speed factor is below ``--min-speed`` (1000).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from refrig.plant.model import D_NOMINAL, U_NOMINAL, PlantSimulator, default_plant


def staircase(n: int, seed: int, half_width=(3.0, 1.0)) -> np.ndarray:
    """n inputs (Av %, N Hz), each drawn uniformly within ``half_width`` of the nominal."""
    rng = np.random.default_rng(seed)
    return U_NOMINAL + rng.uniform(-1.0, 1.0, size=(n, 2)) * np.asarray(half_width)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seconds", type=int, default=1400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-speed", type=float, default=1000.0)
    parser.add_argument("--poles", type=int, default=5, help="how many of the slowest poles to print")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    plant = default_plant()
    print(f"plant build: {time.perf_counter() - t0:.2f} s (not counted)")
    u_seq = staircase(args.seconds, args.seed)
    sim = PlantSimulator(plant)
    simulated = args.seconds * sim.Ts_s
    walls, steps = [], []
    for i in range(args.repeat):
        start = time.perf_counter()
        sim.reset(U_NOMINAL, D_NOMINAL)
        after_reset = time.perf_counter()
        for u in u_seq:
            y = sim.step(u, D_NOMINAL)
        end = time.perf_counter()
        walls.append(end - start)
        steps.append(end - after_reset)
        print(f"run {i + 1}: {walls[-1]:.3f} s wall for {simulated:g} s simulated "
              f"(reset {after_reset - start:.3f} s, steps {steps[-1]:.3f} s): "
              f"{simulated / walls[-1]:.0f}x real time; final y = {np.round(y, 3)}")
    speed = simulated / min(walls)
    print(f"open loop, inputs changing every {sim.Ts_s:g} s: best {min(walls):.3f} s, "
          f"speed factor {speed:.0f}x real time (steps alone {simulated / min(steps):.0f}x; "
          f"required: {args.min_speed:g}x)")

    lin = plant.linearize(plant.steady_state(U_NOMINAL, D_NOMINAL))
    poles = lin.poles()
    print(f"linearization at the nominal point: {poles.size} poles (charge-preserving); "
          f"slowest {args.poles}:")
    for p in poles[: args.poles]:
        print(f"  p = {p.real:+.5f} {p.imag:+.5f}j 1/s   tau = -1/Re(p) = {-1.0 / p.real:7.2f} s")
    print(f"  fastest: p = {poles[-1].real:+.3f} 1/s (tau = {-1.0 / poles[-1].real:.3f} s)")
    return 0 if speed >= args.min_speed else 1


if __name__ == "__main__":
    sys.exit(main())
