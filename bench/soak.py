"""Soak run: every registered controller on many random scenarios, under sensor noise and on
plant variants.

Usage::

    python bench/soak.py [--runs 100] [--first-seed 5001] [--controllers c1 rmpc ...]
                         [--noise 0.05] [--variants test|none] [--workers 2] [--json FILE]

Run ``i`` (``0 .. runs - 1``) of every controller is the random scenario of seed
``first-seed + i`` (``refrig.benchmark.scenario.random_scenario``; the default seeds 5001-5100
lie outside the validation set 1001-1050 and the tuning seeds 2001+, so no tuning ever saw
them), with Gaussian measurement noise of ``--noise`` on both outputs seeded by the scenario's
seed, on a plant variant: with ``--variants test`` (the default) the study's test-set variant
``i mod 50`` (seeds 1-50 of ``refrig.benchmark.uncertainty.VARIANT_SEEDS['test']``, the stored
``data/generated/plants/variant-NNNN.toml``; refrig tune refuses to train on them), the
scenario started at that variant's steady state; ``--variants none`` runs the nominal plant.
Runs go through a process pool of at most ``--workers`` (<= 2) processes, each building each
plant once.

Every run ends in one of:

* ``ok``: it reached the end;
* ``valid-region exit``: the plant left its valid region (a property of the controller and the
  scenario, reported with its time);
* ``unreachable start``: the variant has no steady state at the scenario's initial references
  with its inputs in their limits (no run is made; a property of the variant and the scenario);
* ``crash``: any other exception (a bug in the controller or the harness), with its one line.

Reported per controller: runs, ok, valid-region exits, unreachable starts, crashes, solver
failures (steps where the controller's solver failed and it held its input, from
``controller.summary()["failures"]`` where it has one), and the worst and median per-run
maximum wall time of one controller step. Exits with 1 if any run crashed, left the valid
region or had a solver failure. Not part of ``make test`` (it takes tens of minutes).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass

import numpy as np

#: Seeds of the soak scenarios: outside the validation set (1001-1050) and the tuning seeds.
FIRST_SEED = 5001
N_SCENARIOS = 100
MAX_WORKERS = 2


@dataclass
class Outcome:
    """The end of one run."""

    controller: str
    seed: int
    status: str  # "ok", "valid-region exit", "unreachable start" or "crash"
    message: str = ""
    t_end_s: float | None = None
    solver_failures: int = 0
    step_max_s: float | None = None
    wall_s: float = 0.0
    variant: int | None = None


_SCENARIOS: dict = {}


def _scenario(seed: int):
    """The random scenario of ``seed``, made once per process (its margin checks take seconds,
    more than a run), a copy for every run (a controller cannot change the next one's)."""
    import copy

    from refrig.benchmark import scenario as sc

    if seed not in _SCENARIOS:
        _SCENARIOS[seed] = sc.random_scenario(seed)
    return copy.deepcopy(_SCENARIOS[seed])


_PLANT = None


def _plant():
    global _PLANT
    if _PLANT is None:
        from refrig.benchmark.runner import new_simulator

        _PLANT = new_simulator()
    return _PLANT


_VARIANTS: dict = {}


def _variant(seed: int):
    """The test-set variant of ``seed`` as a PlantFile, built once per process."""
    if seed not in _VARIANTS:
        from refrig.benchmark.mismatch import PlantFile
        from refrig.benchmark.uncertainty import variant_file

        _VARIANTS[seed] = PlantFile(variant_file(seed))
    return _VARIANTS[seed]


def variant_of_run(i: int, variants: str) -> int | None:
    """The plant variant of run ``i``: the test set's ``i mod 50``-th, or None (nominal)."""
    if variants == "none":
        return None
    from refrig.benchmark.uncertainty import VARIANT_SEEDS

    test = VARIANT_SEEDS["test"]
    return int(test[i % len(test)])


def _init_worker() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C


def run_one(controller: str, seed: int, noise: float, variant: int | None = None) -> Outcome:
    """Run one controller on one scenario (on a variant); never raises (the ending is the
    outcome)."""
    from refrig.benchmark.mismatch import UnreachableStart
    from refrig.benchmark.registry import make_controller
    from refrig.benchmark.runner import PartialRunError, run_closed_loop
    from refrig.errors import ValidRegionError, describe

    start = time.perf_counter()
    ctl = None
    try:
        scenario = _scenario(seed)
        if variant is None:
            plant = _plant()
        else:
            plant_file = _variant(variant)
            scenario = plant_file.start(scenario)
            plant = plant_file.simulator()
        ctl = make_controller(controller)
        result = run_closed_loop(ctl, scenario, plant=plant, noise_std=noise, seed=seed)
        out = Outcome(controller, seed, "ok", t_end_s=float(scenario.duration_s),
                      step_max_s=result.meta.get("controller_step_max_s"))
    except PartialRunError as exc:
        step = exc.partial.meta.get("controller_step_max_s")
        out = Outcome(controller, seed, "valid-region exit", describe(exc), t_end_s=exc.t_s,
                      step_max_s=step)
    except UnreachableStart as exc:
        out = Outcome(controller, seed, "unreachable start", describe(exc))
    except ValidRegionError as exc:  # e.g. no steady state at the scenario's [initial]
        out = Outcome(controller, seed, "valid-region exit", describe(exc))
    except Exception as exc:  # noqa: BLE001 - a crash is what the soak looks for
        out = Outcome(controller, seed, "crash", describe(exc))
    summary = getattr(ctl, "summary", None)
    if callable(summary):
        try:
            out.solver_failures = int(summary().get("failures", 0))
        except Exception as exc:  # noqa: BLE001 - a summary that fails is a crash too
            out.status, out.message = "crash", f"summary(): {describe(exc)}"
    out.wall_s = time.perf_counter() - start
    out.variant = variant
    return out


def report(outcomes: list[Outcome], controllers: list[str]) -> str:
    """The per-controller table."""
    head = (f"{'controller':<16}{'runs':>6}{'ok':>6}{'region':>8}{'unreach':>9}{'crash':>7}"
            f"{'solver':>8}{'step max ms':>13}{'median ms':>11}")
    lines = [head, "-" * len(head)]
    for name in controllers:
        mine = [o for o in outcomes if o.controller == name]
        steps = [o.step_max_s for o in mine if o.step_max_s is not None]
        lines.append(
            f"{name:<16}{len(mine):>6}{sum(o.status == 'ok' for o in mine):>6}"
            f"{sum(o.status == 'valid-region exit' for o in mine):>8}"
            f"{sum(o.status == 'unreachable start' for o in mine):>9}"
            f"{sum(o.status == 'crash' for o in mine):>7}"
            f"{sum(o.solver_failures for o in mine):>8}"
            f"{1e3 * max(steps) if steps else float('nan'):>13.2f}"
            f"{1e3 * float(np.median(steps)) if steps else float('nan'):>11.2f}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    from tqdm.auto import tqdm

    from refrig.benchmark import scenario as sc
    from refrig.benchmark.registry import controller_names

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", "--scenarios", dest="runs", type=int, default=N_SCENARIOS,
                        help=f"runs per controller, one random scenario each (default "
                             f"{N_SCENARIOS})")
    parser.add_argument("--first-seed", type=int, default=FIRST_SEED)
    parser.add_argument("--controllers", nargs="+", default=None,
                        help="default: every registered controller")
    parser.add_argument("--noise", type=float, default=0.05,
                        help="measurement noise standard deviation on both outputs (°C, K)")
    parser.add_argument("--variants", choices=("test", "none"), default="test",
                        help="plant of run i: the study's test-set variant i mod 50 (default) "
                             "or the nominal plant")
    parser.add_argument("--workers", type=int, default=MAX_WORKERS)
    parser.add_argument("--json", default=None, help="also write every outcome to this file")
    args = parser.parse_args(argv)
    if not 1 <= args.workers <= MAX_WORKERS:
        parser.error(f"--workers must be in [1, {MAX_WORKERS}] (the machine is shared)")
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    seeds = list(range(args.first_seed, args.first_seed + args.runs))
    if set(seeds) & set(sc.VALIDATION_SEEDS):
        parser.error("the seeds overlap the validation set 1001-1050")
    controllers = args.controllers or controller_names()
    print(f"soak: {len(controllers)} controllers x {len(seeds)} scenarios (seeds {seeds[0]}-"
          f"{seeds[-1]}, random_scenario), noise {args.noise:g}, plant "
          f"{'test-set variants' if args.variants == 'test' else 'nominal'}, "
          f"{args.workers} workers")
    variant = {s: variant_of_run(i, args.variants) for i, s in enumerate(seeds)}
    tasks = [(c, s) for s in seeds for c in controllers]
    outcomes: list[Outcome] = []
    start = time.perf_counter()
    pool = ProcessPoolExecutor(max_workers=args.workers, initializer=_init_worker,
                               mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = [pool.submit(run_one, c, s, args.noise, variant[s]) for c, s in tasks]
        for fut in tqdm(as_completed(futures), total=len(futures), unit="run"):
            outcomes.append(fut.result())
    except KeyboardInterrupt:
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        print("soak: interrupted (Ctrl-C)", file=sys.stderr)
        return 130
    pool.shutdown()
    outcomes.sort(key=lambda o: (controllers.index(o.controller), o.seed))
    print(report(outcomes, controllers))
    print(f"wall time {time.perf_counter() - start:.0f} s")
    for o in outcomes:
        if o.status != "ok":
            print(f"  {o.controller} seed {o.seed} (variant {o.variant}): {o.status}: "
                  f"{o.message}")
    if args.json:
        from refrig.files import write_text_atomic

        write_text_atomic(json.dumps({"controllers": controllers, "seeds": seeds,
                                      "noise": args.noise, "variants": args.variants,
                                      "wall_s": time.perf_counter() - start,
                                      "scenario_source": "random_scenario",
                                      "outcomes": [asdict(o) for o in outcomes]}, indent=1)
                          + "\n", args.json)
    crashes = sum(o.status == "crash" for o in outcomes)
    exits = sum(o.status == "valid-region exit" for o in outcomes)
    failures = sum(o.solver_failures for o in outcomes)
    print(f"crashes: {crashes}, valid-region exits: {exits}, solver failures: {failures}")
    return 1 if crashes or exits or failures else 0


if __name__ == "__main__":
    sys.exit(main())
