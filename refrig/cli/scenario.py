"""The ``refrig scenario`` command group: random scenarios and the margin rule.

``refrig scenario random --seed S --out FILE.toml [--saturation-episode]`` writes the random
scenario of seed ``S`` (:func:`refrig.benchmark.scenario.random_scenario`): the eight kinds of
event of the benchmark schedule at random times and sizes, every segment held with margin (and,
with ``--saturation-episode``, one r2 step up that no steady state with N <= 50 Hz can follow).

``refrig scenario check NAME_OR_FILE [--plant-params FILE]`` applies the margin rule
(:func:`refrig.benchmark.margin.check_margin`) to a named scenario (``pid2018``,
``capacity-stress``) or a scenario file, prints the table of the segments (the steady-state
inputs and their margins, or why there is none) and exits with :data:`EXIT_RULE_FAILS` (4) when
the rule fails, naming the failing segments (its own code: 1 is an internal error, 2 bad input,
3 a plant that cannot hold the start); with ``--plant-params`` on the plant of that parameter file (a variant).

``refrig scenario validation [--out-dir DIR]`` writes the validation scenarios, seeds
1001 to 1050, into ``data/generated/scenarios/validation`` (or ``DIR``).

Bad input (a negative seed, an unwritable file, a scenario file that does not load) is reported
as one line naming the option or field, with exit code 2, and nothing is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from refrig.cli.run import add_plant_params_argument, declare_inputs, plant_file
from refrig.errors import printable
from refrig.files import CommandFiles

#: Exit code of ``check`` when the scenario breaks the margin rule: an answer, not an error, so
#: not 1 (an internal error), 2 (bad input) or 3 (an unreachable start).
EXIT_RULE_FAILS = 4


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(title="scenario commands", metavar="ACTION", dest="action")
    rnd = sub.add_parser("random", help="write a random scenario that obeys the margin rule",
                         description="Write a random scenario that obeys the margin rule.")
    rnd.add_argument("--seed", type=int, required=True, help="seed, an integer >= 0")
    rnd.add_argument("--out", required=True, metavar="FILE.toml", help="the scenario file")
    rnd.add_argument("--saturation-episode", action="store_true",
                     help="include one r2 step that leaves no steady state with N <= 50 Hz")
    chk = sub.add_parser("check", help="check a scenario against the margin rule",
                         description="Check a scenario against the margin rule; exit 4 if it "
                                     "fails (1 is an internal error, 2 bad input).")
    chk.add_argument("scenario", metavar="NAME_OR_FILE",
                     help="a scenario name in data/input/scenarios or a scenario file")
    add_plant_params_argument(chk)
    val = sub.add_parser("validation", help="write the validation scenarios (seeds 1001-1050)",
                         description="Write the validation scenarios, seeds 1001 to 1050.")
    val.add_argument("--out-dir", default=None, metavar="DIR",
                     help="folder (default data/generated/scenarios/validation)")


def run(args: argparse.Namespace) -> int:
    action = getattr(args, "action", None)
    if action == "random":
        return run_random(args)
    if action == "check":
        return run_check(args)
    if action == "validation":
        return run_validation(args)
    raise ValueError("an action is required: random, check or validation")


def run_random(args: argparse.Namespace) -> int:
    from refrig.benchmark.scenario import random_scenario, write_scenario

    if args.seed < 0:
        raise ValueError(f"--seed = {args.seed}: must be an integer >= 0")
    from refrig.paths import PLANT_PARAMETERS_FILE

    files = CommandFiles()
    files.input(PLANT_PARAMETERS_FILE, "the plant's parameter file")  # the margin rule's plant
    out = files.output(args.out, "--out")
    scenario = random_scenario(args.seed, saturation_episode=args.saturation_episode)
    write_scenario(scenario, out)
    print(f"wrote {args.out} ({len(scenario.events)} events"
          + (f", saturation segment from {scenario.saturation_segments_s[0]:g} s"
             if scenario.saturation_segments_s else "") + ")")
    return 0


def run_check(args: argparse.Namespace) -> int:
    import pandas as pd

    from refrig.benchmark.margin import check_margin
    from refrig.benchmark.runner import check_runnable
    from refrig.benchmark.scenario import load_scenario

    files = CommandFiles()  # no outputs: the inputs are checked (a FIFO would block)
    declare_inputs(files, args)
    scenario = load_scenario(args.scenario)
    plant = plant_file(args)
    # what a run checks before its first step (the sampling period, the start), as simulate
    check_runnable(scenario, None if plant is None else plant.simulator())
    report = check_margin(scenario, None if plant is None else plant.plant)
    name = printable(scenario.name)  # a name from a file: no terminal escapes
    table = report.table.drop(columns=["note"])
    with pd.option_context("display.width", 200, "display.max_columns", None):
        print(f"scenario {name} ({printable(scenario.source)}); margin rule: "
              f"{report.rule.describe()} in every segment not declared a saturation segment"
              + ("" if plant is None else f"; plant {plant.path}"))
        times = {c: "{:g}".format for c in ("from (s)", "to (s)")}
        print(table.to_string(index=False, formatters=times, float_format=lambda x: f"{x:.3f}"))
    for s in report.segments:
        if s.saturation and s.ok:
            print(f"saturation segment {s.label}: {s.reason}")
    if report.ok:
        print(f"{name}: the margin rule holds in all {len(report.segments)} segments")
        return 0
    print(f"{name}: the margin rule fails in {len(report.failures)} place(s):")
    for line in report.failures:
        print(f"  {line}")
    return EXIT_RULE_FAILS


def run_validation(args: argparse.Namespace) -> int:
    from refrig.benchmark.scenario import VALIDATION_SEEDS, validation_dir, write_validation_set

    folder = validation_dir() if args.out_dir is None else Path(args.out_dir)
    paths = write_validation_set(folder, VALIDATION_SEEDS, progress=True)
    print(f"wrote {len(paths)} scenarios to {folder}")
    return 0
