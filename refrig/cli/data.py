"""The ``refrig data`` command group: regenerate the files of ``data/`` that a command makes.

``data/README.md`` lists every file of ``data/`` with its kind (input, generated, result), the
command that makes it and what it depends on. The generated files, in their dependency order
(``make data`` runs the first five):

``refrig data properties``
    The CoolProp values the R404A property fits are made of
    (:func:`refrig.plant.properties.sample_coolprop`) into
    ``refrig.paths.PROPERTY_SAMPLES_FILE``, so that the plant is the same whatever CoolProp is
    installed; depends on the fits' settings in :mod:`refrig.plant.properties` and on CoolProp
    (the pinned version).
``refrig data baselines``
    C1 and C2 tuned on the plant and frozen (:func:`refrig.benchmark.baselines.freeze_baselines`)
    into ``refrig.paths.BASELINES_DIR``; depends on the plant's parameters.
``refrig data model [--no-progress]``
    The identified 4th-order model (what ``refrig identify`` does with its defaults) into
    ``refrig.paths.IDENTIFIED_MODEL_FILE``; depends on the plant's parameters.
``refrig data variants``
    The plant variants of the noise-and-mismatch study
    (:func:`refrig.benchmark.uncertainty.write_variant_files`: one parameter file per seed of
    its training, selection and test sets) into ``refrig.paths.PLANT_VARIANTS_DIR``; depends on
    the plant's parameters.
``refrig data scenarios``
    The validation scenarios (seeds 1001-1050, as ``refrig scenario validation``), the
    training scenarios of the tuning searches (seeds 2001-2012, each as ``refrig scenario random
    --seed S``) and the final test scenarios (seeds 3001-3050,
    :mod:`refrig.benchmark.final_test`); depends on ``pid2018`` and the plant (the margin rule).

And the stored study of the chapter "Beyond the paper" (hours; run it in the background):

``refrig data beyond [--workers N] [--seeds N] [--nmpc-seeds N] [--validation-controllers ...] [--plant-params FILE --out DIR]``
    :func:`refrig.report.beyond.run_and_store`; with ``--plant-params`` the same study on a
    plant file (every run from that plant's steady state), written to ``--out`` (the stored
    study is the nominal plant's); ``--sci-candidates`` instead compares
    ``rmpc-sci``'s candidate settled-condition settings on the training scenarios
    (:func:`refrig.report.beyond.store_sci_candidates`).

And the stored study of the chapter "Noise and model mismatch" (an hour):

``refrig data noise [--workers N] [--controllers LABEL ...]``
    :func:`refrig.report.noise_mismatch.run_and_store`.

And the final test of the closing chapter, run once at the end (ten minutes):

``refrig data final [--workers N]``
    :func:`refrig.report.final_test.run_and_store`.

And the sensitivity of the noise-designed controller's chosen parameters (minutes):

``refrig data noise-sensitivity [--workers N]``
    :func:`refrig.report.noise_sensitivity.run_and_store`.

And the comparison of the benchmark chapter's C1 by the open-loop rule with the frozen C1 (minutes):

``refrig data c1-rules [--workers N]``
    :func:`refrig.report.baseline_rules.run_and_store`.

The tuning studies are made by ``refrig tune`` and ``refrig tune-validate`` (``make
tuning-data``), the peer comparison by ``python bench/peers.py --write``. Every file is written
atomically, after its own work succeeded.
"""

from __future__ import annotations

__all__ = ["add_arguments", "run"]

import argparse
import sys
from pathlib import Path

#: The actions, in dependency order, with their one-line help.
ACTIONS = {
    "properties": "sample CoolProp for the R404A property fits (data/generated/properties)",
    "baselines": "tune C1 and C2 on the plant and freeze them (data/generated/baselines)",
    "model": "identify the 4th-order model (as `refrig identify`; data/generated/models)",
    "scenarios": "write the validation (1001-1050) and training (2001-2012) scenarios",
    "variants": "write the plant variants of the noise-and-mismatch study (data/generated/plants)",
    "beyond": "run and store the study of 'Beyond the paper' (hours; data/results/beyond)",
    "noise": "run and store the noise-and-mismatch study's test set (an hour; data/results/noise)",
    "noise-sensitivity": "run and store ofmpc-adaptive's chosen parameters, each halved and "
                         "doubled, on the training set (minutes; data/results/noise)",
    "final": "run and store the final test, once (ten minutes; data/results/final)",
    "c1-rules": "run and store C1 by the open-loop rule against C1 and C2 on pid2018 and "
                "the validation scenarios (minutes; data/results/baselines)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig data``."""
    sub = parser.add_subparsers(title="data commands", metavar="ACTION", dest="action")
    for name, help_ in ACTIONS.items():
        p = sub.add_parser(name, help=help_, description=help_[0].upper() + help_[1:] + ".")
        if name == "model":
            from refrig.cli.identify import add_arguments as add_identify_arguments

            add_identify_arguments(p)
        if name == "beyond":
            _add_beyond_arguments(p)
        if name == "noise":
            _add_noise_arguments(p)
        if name in ("final", "c1-rules", "noise-sensitivity"):
            p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
            p.add_argument("--cache-dir", default=None, help="run cache (default: refrig's)")


def _add_noise_arguments(p: argparse.ArgumentParser) -> None:
    from refrig.report.noise_mismatch import CONTROLLERS

    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.add_argument("--controllers", nargs="+", default=None, metavar="LABEL",
                   help=f"the study's controllers to run (default: all: {', '.join(CONTROLLERS)})")
    p.add_argument("--cache-dir", default=None, help="run cache (default: refrig's)")


def _add_beyond_arguments(p: argparse.ArgumentParser) -> None:
    from refrig.benchmark.scenario import VALIDATION_SEEDS
    from refrig.cli.run import add_plant_params_argument

    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.add_argument("--seeds", type=int, default=len(VALIDATION_SEEDS),
                   help="number of validation seeds from 1001 (default: all 50)")
    p.add_argument("--nmpc-seeds", type=int, default=len(VALIDATION_SEEDS),
                   help="validation seeds on which nmpc runs (default: all)")
    p.add_argument("--validation-controllers", nargs="+", default=None, metavar="NAME",
                   help="controllers of the study run on the validation seeds (default: all; "
                        "C2 always)")
    p.add_argument("--cache-dir", default=None, help="run cache (default: refrig's)")
    add_plant_params_argument(p)
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder the study is written to (default: data/results/beyond, the "
                        "nominal plant's study; required with --plant-params)")
    p.add_argument("--sci-candidates", action="store_true",
                   help="instead: compare rmpc-sci's candidate settled-condition settings on "
                        "the training scenarios and store the table")


def run(args: argparse.Namespace) -> int:
    from refrig.paths import require_source_checkout

    action = getattr(args, "action", None)
    if action is None:
        raise ValueError(f"an action is required: {', '.join(ACTIONS)}")
    require_source_checkout(f"refrig data {action}")  # it regenerates the checkout's data/
    return {"properties": run_properties, "baselines": run_baselines, "model": run_model, "scenarios": run_scenarios,
            "variants": run_variants, "beyond": run_beyond, "noise": run_noise,
            "noise-sensitivity": run_noise_sensitivity, "final": run_final,
            "c1-rules": run_c1_rules}[action](args)


def run_variants(args: argparse.Namespace) -> int:
    from refrig.benchmark.uncertainty import write_variant_files
    from refrig.paths import PLANT_VARIANTS_DIR

    written = write_variant_files()
    print(f"wrote {len(written)} plant variants to {PLANT_VARIANTS_DIR}")
    return 0


def run_noise(args: argparse.Namespace) -> int:
    from refrig.benchmark.uncertainty import check_variant_files
    from refrig.report import noise_mismatch

    if args.workers < 1:
        raise ValueError(f"--workers = {args.workers}: must be >= 1")
    from refrig.files import CommandFiles

    cache_dir = CommandFiles().folder(args.cache_dir, "--cache-dir")  # before the runs
    stale = check_variant_files()
    if stale:
        raise ValueError(f"the plant variants are not those of their seeds ({stale[0]}); "
                         "run `refrig data variants` first")
    given = " ".join(sys.argv[sys.argv.index("noise") + 1:]) if "noise" in sys.argv else ""
    summary = noise_mismatch.run_and_store(args.workers, args.controllers, cache_dir,
                                           command=f"refrig data noise {given}".strip())
    print(summary.round(3).to_string())
    print(f"wrote {noise_mismatch.RUNS_FILE}, {noise_mismatch.VALIDATION_CLEAN_FILE}, "
          f"{noise_mismatch.MECHANISMS_FILE}, {noise_mismatch.VARIANTS_FILE}, "
          f"{noise_mismatch.META_FILE}")
    return 0


def _run_stored_study(args: argparse.Namespace, study, digits: int = 3, check=None) -> int:
    """Run and store one of the studies of :mod:`refrig.report` whose module has
    ``run_and_store(workers, cache_dir)``, ``RUNS_FILE`` and ``META_FILE``; ``check()``, if
    given, runs after the arguments' checks and before any run."""
    from refrig.files import CommandFiles

    if args.workers < 1:
        raise ValueError(f"--workers = {args.workers}: must be >= 1")
    cache_dir = CommandFiles().folder(args.cache_dir, "--cache-dir")  # before the runs
    if check is not None:
        check()
    table = study.run_and_store(args.workers, cache_dir)
    print(table.round(digits).to_string())
    print(f"wrote {study.RUNS_FILE}, {study.META_FILE}")
    return 0


def run_final(args: argparse.Namespace) -> int:
    from refrig.benchmark.final_test import final_test_scenarios
    from refrig.report import final_test

    # every scenario there, before any run
    return _run_stored_study(args, final_test, check=final_test_scenarios)


def run_noise_sensitivity(args: argparse.Namespace) -> int:
    from refrig.report import noise_sensitivity

    # four digits: the changes it is read for are thousandths
    return _run_stored_study(args, noise_sensitivity, digits=4)


def run_c1_rules(args: argparse.Namespace) -> int:
    from refrig.report import baseline_rules

    return _run_stored_study(args, baseline_rules)


def run_properties(args: argparse.Namespace) -> int:
    from refrig.files import CommandFiles, write_bytes_atomic
    from refrig.paths import PROPERTIES_DIR, PROPERTY_SAMPLES_FILE
    from refrig.plant.properties import coolprop_version, sample_coolprop, samples_bytes

    PROPERTIES_DIR.mkdir(parents=True, exist_ok=True)
    out = CommandFiles().output(PROPERTY_SAMPLES_FILE, "the samples file", streams=False)
    write_bytes_atomic(samples_bytes(sample_coolprop()), out)
    print(f"wrote the R404A samples of CoolProp {coolprop_version()} to {out}")
    return 0


def run_baselines(args: argparse.Namespace) -> int:
    from refrig.benchmark.baselines import baselines_dir, freeze_baselines

    frozen = freeze_baselines()
    print(f"froze {', '.join(frozen)} into {baselines_dir()}")
    return 0


def run_model(args: argparse.Namespace) -> int:
    from refrig.cli.identify import run as run_identify

    return run_identify(args)


def run_scenarios(args: argparse.Namespace) -> int:
    from refrig.benchmark.final_test import write_final_test_set
    from refrig.benchmark.scenario import write_training_set, write_validation_set
    from refrig.paths import (
        FINAL_TEST_SCENARIOS_DIR,
        TRAINING_SCENARIOS_DIR,
        VALIDATION_SCENARIOS_DIR,
    )

    for folder in (VALIDATION_SCENARIOS_DIR, TRAINING_SCENARIOS_DIR, FINAL_TEST_SCENARIOS_DIR):
        folder.mkdir(parents=True, exist_ok=True)
    val = write_validation_set(VALIDATION_SCENARIOS_DIR, progress=True)
    train = write_training_set(TRAINING_SCENARIOS_DIR, progress=True)
    final = write_final_test_set(FINAL_TEST_SCENARIOS_DIR, progress=True)
    print(f"wrote {len(val)} validation scenarios to {VALIDATION_SCENARIOS_DIR}, "
          f"{len(train)} training scenarios to {TRAINING_SCENARIOS_DIR} and {len(final)} "
          f"final test scenarios to {FINAL_TEST_SCENARIOS_DIR}")
    return 0


def run_beyond(args: argparse.Namespace) -> int:
    from refrig.files import CommandFiles
    from refrig.report import beyond

    if args.workers < 1:
        raise ValueError(f"--workers = {args.workers}: must be >= 1")
    cache_dir = CommandFiles().folder(args.cache_dir, "--cache-dir")  # before the runs
    if args.sci_candidates:
        if args.plant_params is not None or args.out is not None:
            raise ValueError("--sci-candidates compares on the nominal training scenarios and "
                             "writes its own table: it takes neither --plant-params nor --out")
        table = beyond.store_sci_candidates(args.workers, cache_dir)
        print(beyond.sci_candidate_summary(table).round(4).to_string())
        print(f"chosen by the rule: {beyond.choose_sci_candidate(table)} -> "
              f"{beyond.SCI_CANDIDATES_FILE}")
        return 0
    chosen = (beyond.CONTROLLERS if args.validation_controllers is None
              else args.validation_controllers)
    if args.plant_params is not None and args.out is None:
        raise ValueError(f"--plant-params {args.plant_params}: give --out DIR (the stored "
                         f"study in {beyond.RESULTS_DIR} is the nominal plant's)")
    folder = beyond.RESULTS_DIR if args.out is None else Path(args.out)
    dist = beyond.run_and_store(args.seeds, args.nmpc_seeds, chosen, args.workers,
                                cache_dir, command=_beyond_command(), folder=folder,
                                plant_params=args.plant_params)
    print(dist.round(3).to_string())
    names = (beyond.RUNS_FILE, beyond.INDICES_FILE, beyond.SEGMENTS_FILE, beyond.META_FILE)
    print(f"wrote {', '.join(str(folder / f.name) for f in names)}")
    return 0


def _beyond_command(argv=None) -> str:
    """The command line that regenerates the study (the cache folder does not change it)."""
    given = list(sys.argv[1:] if argv is None else argv)
    if "beyond" in given:
        given = given[given.index("beyond") + 1:]
    if "--cache-dir" in given:
        i = given.index("--cache-dir")
        del given[i:i + 2]
    return " ".join(["refrig data beyond", *given])
