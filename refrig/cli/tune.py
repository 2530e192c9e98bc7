"""The ``refrig tune`` subcommand: an Optuna search over a controller's parameters.

``refrig tune --controller rmpc --trials N [--workers W] [--dask [ADDRESS]] [--storage FILE]
[--seed S] --out best.toml`` runs (or resumes) the search of
:mod:`refrig.tuning.search` and writes the best parameters in the format that
``refrig benchmark|simulate --params best.toml`` reads.

Where the trials run: a local process pool of W workers by default; with ``--dask ADDRESS`` on
the Dask scheduler at that address (``Client(ADDRESS).get_executor()``); with ``--dask`` alone on
a ``LocalCluster`` of W worker processes started for the search. The search is the same, and
gives the same trials, on every one of them.

The study is stored in ``--storage`` (default: the ``--out`` file with the suffix ``.journal``);
running the same command again after an interruption resumes it, and ``--trials`` is the total
the study ends with. A progress bar shows the trials done and the best J so far.

``refrig tune-validate --tuned best.toml --guideline guideline.toml --out validation.csv`` runs
the paper's parameters, the guideline procedure's (found and written first if the file does
not exist) and the tuned ones on the validation scenarios, and writes J against C1 and C2 of
every run.

Both take ``--plant-params FILE.toml`` (as ``refrig simulate|benchmark``,
:func:`refrig.cli.run.add_plant_params_argument`): every run, the C1 and C2 references
included, is on the plant built from that parameter file (e.g. a variant of ``refrig plant
sample``), started from its steady state at each scenario's initial references; the controllers
keep the nominal model. The search records the file (path and SHA-256) in its settings, so a
study is resumed only with the same file, and in the best file's provenance. A plant that cannot
hold a training scenario's initial references is reported by ``refrig tune`` in one line with
exit code 3 (:data:`refrig.cli.run.EXIT_UNREACHABLE`) before the study is opened (in the
library, :class:`refrig.tuning.evaluation.Evaluator`, every trial on it would be a failed trial
whose ``fail_reason`` says ``UnreachableStart``); ``refrig tune-validate`` leaves a validation
scenario it cannot hold out of the distribution (its rows have that ``fail_reason``).

``refrig tune`` also judges a trial under noise and on plant variants at once
(:mod:`refrig.tuning.conditions`): ``--noise LEVEL|SIGMA --noise-seeds LIST`` runs every
scenario also under that measurement noise at every seed (the references C1 and C2 with the
same seed), and ``--plant-params`` given twice or more runs every scenario clean on the nominal
plant and on each file (one file keeps the behaviour above); J is the aggregate over all these
conditions, on the true outputs. ``--params FILE.toml`` fixes the options a parameter file sets
(another controller's too, if its options are the searched controller's) and searches the
space's on top: a staged search, e.g. the chosen ``ofmpc-adaptive`` and the integral of
``ofmpc-adaptive-ci`` over it (``--space ofmpc-adaptive-ci-superheat``); ``--out`` holds both,
and the provenance the file (path and SHA-256). A condition a plant file cannot hold is left out
of J and reported. The seeds the judged sets use (the benchmark's 1-1000, the validation family's
1001-1050) are refused. The best file's provenance records the noise, the seeds, the plant
files (path and SHA-256) and the best trial's J in every condition (``per_condition``).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from refrig.benchmark.sweeps import DEFAULT_PLANT
from refrig.cli.executors import add_executor_arguments, executor_from_args
from refrig.cli.run import (
    EXIT_UNREACHABLE,
    add_plant_params_argument,
    declare_inputs,
    plant_file,
    start_or_report,
)
from refrig.errors import printable
from refrig.extras import require
from refrig.files import (
    CommandFiles,
    InputFileError,
    is_stream,
    loads_toml,
    read_input_bytes,
    read_input_text,
    text_writer,
    toml_string,
    write_all_atomic,
    write_text_atomic,
)
from refrig.tuning.evaluation import AGGREGATES
from refrig.tuning.storage import DEFAULT_BATCH_SIZE, OBJECTIVES, SAMPLERS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig tune``."""
    parser.add_argument("--controller", default="rmpc", metavar="NAME",
                        help="the controller whose parameters are searched: rmpc, rmpc-sci "
                             "or another whose options have search ranges (default: rmpc)")
    parser.add_argument("--trials", type=int, required=True, metavar="N",
                        help="number of trials the study ends with (a resumed study counts "
                             "the ones it has)")
    add_executor_arguments(parser)
    parser.add_argument("--storage", default=None, metavar="FILE",
                        help="Optuna storage of the study: a journal file, or SQLite if it "
                             "ends in .db (default: the --out file with suffix .journal)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="seed of the sampler (default 0)")
    parser.add_argument("--sampler", choices=SAMPLERS, default="tpe",
                        help="Optuna sampler: TPE (default) or CMA-ES")
    parser.add_argument("--batch-size", type=int, default=DEFAULT_BATCH_SIZE, metavar="B",
                        help="trials asked, evaluated in parallel and told together (part of "
                             f"the study's settings; default {DEFAULT_BATCH_SIZE})")
    parser.add_argument("--objective", choices=OBJECTIVES, default="J_c2",
                        help="minimized: J against C2 (default) or C1, mean over scenarios")
    parser.add_argument("--space", default="", metavar="NAME",
                        help="the search space: the controller's own (default), or "
                             "rmpc-moves (rmpc's and its two move weights W_du)")
    parser.add_argument("--aggregate", choices=AGGREGATES, default="mean",
                        help="how the training scenarios' J combine: their mean, their worst, "
                             "'balanced' = max(J on the first scenario, mean J on the "
                             "others), or 'guarded' = max(J on the first, median J on the "
                             "others / 1.25) (default: mean)")
    parser.add_argument("--scenario", action="append", default=None, metavar="NAME|FILE",
                        help="a training scenario (repeat for several; default pid2018); "
                             "the validation scenarios are refused")
    parser.add_argument("--plant", default=DEFAULT_PLANT, metavar="MODULE:CLASS",
                        help=f"plant simulator class (default: {DEFAULT_PLANT})")
    parser.add_argument(
        "--plant-params", action="append", default=None, metavar="FILE.toml",
        help="a plant parameter file (e.g. from `refrig plant sample`). Once: every run is on "
             "that plant. Repeated: every scenario runs clean on the nominal plant and on each "
             "file, and a scenario a file's plant cannot hold is left out of J")
    parser.add_argument("--noise", default=None, metavar="LEVEL|SIGMA",
                        help="also run every scenario under this measurement noise at every "
                             "--noise-seeds seed (as refrig benchmark --noise: sensor, "
                             "sensor-4x, SIGMA or SIGMA1,SIGMA2 in °C, K)")
    parser.add_argument("--noise-seeds", default=None, metavar="LIST",
                        help="the noise seeds of --noise: a comma list of integers and ranges "
                             "(e.g. 5001-5005); the judged sets' seeds (1-1000, 1001-1050) "
                             "are refused")
    parser.add_argument("--params", default=None, metavar="FILE.toml",
                        help="fix the options this parameter file sets (it may be another "
                             "controller's, e.g. the chosen ofmpc-adaptive under a search of "
                             "ofmpc-adaptive-ci) and search the space's on top; --out holds "
                             "both")
    parser.add_argument("--no-warm-start", action="store_true",
                        help="do not make trial 0 the paper's parameters")
    parser.add_argument("--no-cache", action="store_true",
                        help="compute every run (the run cache is neither read nor written)")
    parser.add_argument("--cache-dir", default=None, metavar="DIR",
                        help="folder of the run cache (default: refrig.benchmark.sweeps')")
    parser.add_argument("--trials-csv", default=None, metavar="FILE.csv",
                        help="also write every trial (parameters, J, state) as CSV")
    parser.add_argument("--out", required=True, metavar="FILE.toml",
                        help="where the best parameters are written")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run ``refrig tune``; raises ValueError on bad input (exit code 2), and
    :class:`refrig.extras.MissingExtraError` (a ValueError) without Optuna."""
    require("tune", "optuna", "refrig tune")
    from refrig.benchmark.noise import parse_noise
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import params_toml
    from refrig.tuning.conditions import parse_seed_list
    from refrig.tuning.search import best_trial, run_search, trials_table
    from refrig.tuning.space import space_reference, to_params
    from refrig.tuning.storage import SearchSettings

    declared = CommandFiles()
    out = declared.output(args.out, "--out")
    if args.storage is None and is_stream(out):
        raise ValueError(f"--out {args.out}: is a stream; the default --storage (the --out file "
                         "with suffix .journal) needs a file: give --storage")
    storage = declared.output(args.storage or Path(args.out).with_suffix(".journal"),
                              "--storage" if args.storage else "--storage (default: --out "
                              "with suffix .journal)", streams=False)
    csv = declared.output(args.trials_csv, "--trials-csv") if args.trials_csv else None
    cache_dir = declared.folder(args.cache_dir, "--cache-dir")
    if args.params is not None:
        declared.input(args.params, "--params")
    declare_inputs(declared, argparse.Namespace(scenario=args.scenario or ["pid2018"],
                                                plant_params=args.plant_params,
                                                plant=args.plant))
    if args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    files = list(args.plant_params or ())
    # one file: every run on it (plant_params); several: the nominal plant and each file
    single = files[0] if len(files) == 1 else None
    noise = None if args.noise is None else parse_noise(args.noise, "--noise")
    if args.noise_seeds is not None and noise is None:
        raise ValueError("--noise-seeds needs --noise (the σ the seeds draw)")
    if noise is not None and args.noise_seeds is None:
        raise ValueError("--noise needs --noise-seeds (e.g. 5001-5005)")
    seeds = () if args.noise_seeds is None else parse_seed_list(args.noise_seeds)
    settings = SearchSettings(controller=args.controller, sampler=args.sampler, seed=args.seed,
                              batch_size=args.batch_size, objective=args.objective,
                              scenarios=tuple(args.scenario or ("pid2018",)),
                              plant=args.plant, warm_start=not args.no_warm_start,
                              aggregate=args.aggregate, space=args.space,
                              plant_params=single, noise=noise, noise_seeds=seeds,
                              plant_files=tuple(files) if len(files) > 1 else (),
                              base_params=args.params)
    _check_provenance_text(settings, storage)
    plant = plant_file(argparse.Namespace(plant_params=single, plant=args.plant))
    if plant is not None and _unreachable(plant, settings.scenarios, "tune"):
        return EXIT_UNREACHABLE
    executor, close = executor_from_args(args, "refrig tune")
    t0 = time.perf_counter()
    try:
        study = run_search(settings, args.trials, storage=storage, executor=executor,
                           cache_dir=cache_dir, cache=not args.no_cache,
                           progress=not args.no_progress)
    finally:
        close()
    wall_s = time.perf_counter() - t0
    best = best_trial(study, args.trials)
    table = trials_table(study, args.trials)
    failed = int((table["state"] == "FAIL").sum())
    command = "refrig tune " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 2 and sys.argv[1] == "tune" else ""
    provenance = {
        "study": settings.study_name, "storage": storage.name, "trial": best.number,
        "trials": args.trials, "failed_trials": failed, "sampler": settings.sampler,
        "seed": settings.seed, "batch_size": settings.batch_size,
        "objective": settings.objective, "aggregate": settings.aggregate,
        "scenarios": list(settings.scenarios),
        "plant": settings.plant, **_file_provenance(settings),
        settings.objective: best.user_attrs[settings.objective],
        "search_space": space_reference(settings.space),
    }
    per = best.user_attrs.get("per_scenario", [])
    detailed = settings.noise is not None or settings.plant_files
    if detailed:
        provenance.update(_conditions_provenance(settings, per))
    elif len(per) > 1:
        # in the order of `scenarios`
        provenance[f"per_scenario_{settings.objective}"] = [r[settings.objective] for r in per]
    if command:
        provenance["command"] = command
    text = params_toml(args.controller,
                       {**settings.base(), **to_params(best.params, settings.space)},
                       controller_options(args.controller), provenance,
                       comment=f"Best parameters of {args.controller} found by `refrig tune`: "
                               f"trial {best.number} of the study in {storage.name} "
                               f"({settings.study_name}).\nRead by `refrig benchmark "
                               f"--controller {args.controller} --params FILE`.")
    outputs = [(out, text_writer(text))]  # written together: both or neither
    if csv is not None:
        outputs.append((csv, text_writer(table.to_csv(index=False, float_format="%.17g"))))
    write_all_atomic(outputs)
    lost = [r for r in per if r.get("unreachable")]
    if lost:
        print(f"{len(lost)} of {len(per)} conditions left out of J (the plant cannot hold the "
              "scenario's initial references): " + "; ".join(
                  f"{r['scenario']} on {r['plant_file']}" for r in lost), file=sys.stderr)
    print(f"{settings.study_name}: {len(table)} trials ({failed} failed) in {wall_s:.0f} s; "
          f"best trial {best.number}: {settings.objective} = {best.value:.6f} "
          f"-> {args.out}")
    return 0


def _check_provenance_text(settings, storage: Path) -> None:
    """Refuse at once, not after the search, what the provenance of ``--out`` cannot hold: the
    names given on the command line are written into its TOML (a file name whose bytes are not
    UTF-8 is no text TOML can hold; :func:`refrig.files.toml_string`)."""
    given = [("--scenario", s) for s in settings.scenarios]
    given += [("--plant-params", str(f)) for f in (settings.plant_params, *settings.plant_files)
              if f is not None]
    if settings.base_params is not None:
        given.append(("--params", settings.base_params))
    given += [("--plant", settings.plant), ("--storage", storage.name)]
    given += [("the command line", a) for a in sys.argv[2:]]
    for option, text in given:
        try:
            toml_string(text)
        except ValueError as exc:
            raise ValueError(f"{option} {printable(text)}: cannot be written into the parameter "
                             f"file's provenance ({str(exc).partition(': ')[2]}); rename it"
                             ) from None


def _unreachable(plant, scenarios, command: str) -> bool:
    """Whether ``plant`` (a PlantFile) cannot hold one of the scenarios' initial references
    (reported in one line by :func:`refrig.cli.run.start_or_report`)."""
    from refrig.benchmark.scenario import load_scenario

    return any(start_or_report(plant, load_scenario(s), command) is None for s in scenarios)


def _file_provenance(settings) -> dict:
    """``plant_params`` and ``base_params`` as ``{path, sha256}``, each only if the search has
    it: the entries of the study's settings (:meth:`~refrig.tuning.storage.SearchSettings.attrs`)."""
    attrs = settings.attrs()
    return {k: attrs[k] for k in ("plant_params", "base_params") if k in attrs}


def _conditions_provenance(settings, per: list) -> dict:
    """The noise, noise seeds, plant files (path, sha256) of a search with conditions, and the
    best trial's J in each condition (``per_condition``, in the search's order; a key that
    does not apply to a condition is absent, TOML having no null)."""
    out: dict = {}
    if settings.noise is not None:
        out["noise"] = list(settings.noise)
        out["noise_seeds"] = list(settings.noise_seeds)
    if settings.plant_files:
        out["plant_files"] = [{"path": p, "sha256": h} for p, h in
                              zip(settings.plant_files, settings.plant_files_sha256,
                                  strict=True)]
    keys = ("scenario", "noise_seed", "plant_file", settings.objective, "solver_failures",
            "unreachable")
    out["per_condition"] = [{k: r[k] for k in keys if r.get(k) is not None} for r in per]
    return out


# --- refrig tune-validate -------------------------------------------------------------------


def add_validate_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig tune-validate``."""
    parser.add_argument("--tuned", required=True, metavar="FILE.toml",
                        help="the parameters found by `refrig tune` (its --out)")
    parser.add_argument("--guideline", required=True, metavar="FILE.toml",
                        help="the parameters of the paper's guideline procedure: read if the "
                             "file exists, else found by running the procedure on pid2018 "
                             "and written there")
    parser.add_argument("--scenario-dir", default=None, metavar="DIR",
                        help="folder of the validation scenarios seed-XXXX.toml (default "
                             "data/generated/scenarios/validation)")
    add_executor_arguments(parser)
    parser.add_argument("--plant", default=DEFAULT_PLANT, metavar="MODULE:CLASS",
                        help=f"plant simulator class of the validation runs (default: "
                             f"{DEFAULT_PLANT}; the guideline procedure needs the default)")
    add_plant_params_argument(parser)
    parser.add_argument("--cache-dir", default=None, metavar="DIR",
                        help="folder of the run cache (default: refrig.benchmark.sweeps')")
    parser.add_argument("--out", required=True, metavar="FILE.csv",
                        help="J against C1 and C2 of each parameter set on each scenario")


def tuned_controller(path: str | Path) -> str:
    """The controller a parameter file of ``refrig tune`` is for (its ``controller`` key;
    ``rmpc`` if it has none).

    Raises
    ------
    ValueError
        If that controller has no search space.
    """
    import tomllib

    from refrig.control.parameters import ParamsFileError
    from refrig.tuning.space import spaces

    try:
        name = loads_toml(read_input_text(path, f"--tuned {path}")).get("controller", "rmpc")
    except FileNotFoundError:
        raise ParamsFileError(f"--tuned {path}: no such file") from None
    except InputFileError as exc:
        raise ParamsFileError(str(exc)) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParamsFileError(f"--tuned {path}: cannot read it: {exc}") from None
    if name not in {c for c, _ in spaces().values()}:
        raise ParamsFileError(f"--tuned {path}: controller = {name!r}; tune-validate takes the "
                              "parameters of a controller with a search space (rmpc, rmpc-sci)")
    return name


def write_guideline(path: Path, executor=None, cache_dir=None) -> None:
    """Run the paper's guideline procedure on pid2018 and write its parameters to ``path``."""
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import params_toml
    from refrig.tuning.validation import guideline_tuning

    t0 = time.perf_counter()
    res = guideline_tuning(executor=executor, cache_dir=cache_dir, progress=True)
    provenance = {"procedure": "refrig.tuning.validation.guideline_tuning",
                  "settings": "refrig.tuning.guideline.GUIDELINE_SETTINGS",
                  "scenario": "pid2018", "J_c2": res.J["J_c2"], "J_c1": res.J["J_c1"]}
    text = params_toml("rmpc", res.params, controller_options("rmpc"), provenance,
                       comment="Parameters of the paper's guideline procedure on pid2018 "
                               "(written by `refrig tune-validate`).")
    write_text_atomic(text, path)
    print(f"guideline procedure: J_c2 {res.J['J_c2']:.6f}, J_c1 {res.J['J_c1']:.6f} in "
          f"{time.perf_counter() - t0:.0f} s -> {path}")


def run_validate(args: argparse.Namespace) -> int:
    """Run ``refrig tune-validate``; raises ValueError on bad input (exit code 2)."""
    from refrig.benchmark.registry import controller_options
    from refrig.benchmark.scenario import validation_scenarios
    from refrig.control.parameters import read_params
    from refrig.tuning.guideline import PAPER_PARAMS
    from refrig.tuning.search import check_run_inputs
    from refrig.tuning.validation import distribution, evaluate_on

    files = CommandFiles()
    out = files.output(args.out, "--out")
    files.input(args.tuned, "--tuned")
    guideline_file = Path(args.guideline)
    if guideline_file.exists() or guideline_file.is_symlink():
        files.input(guideline_file, "--guideline")
    else:  # found by the procedure and written there
        guideline_file = files.output(guideline_file, "--guideline")
    if args.scenario_dir is not None and Path(args.scenario_dir).is_dir():
        files.inputs(sorted(Path(args.scenario_dir).glob("*.toml")), "--scenario-dir")
    declare_inputs(files, argparse.Namespace(plant_params=args.plant_params, plant=args.plant))
    cache_dir = files.folder(args.cache_dir, "--cache-dir")
    controller = tuned_controller(args.tuned)
    tuned = read_params(args.tuned, controller, controller_options(controller))
    plant = plant_file(args)
    try:
        scenarios = validation_scenarios(args.scenario_dir)
    except FileNotFoundError as exc:
        raise ValueError(f"--scenario-dir: {exc}") from None
    check_run_inputs((), args.plant)  # before any run: one line, not a failed reference
    executor, close = executor_from_args(args, "refrig tune-validate")
    try:
        if not guideline_file.exists():
            if args.plant != DEFAULT_PLANT or plant is not None:
                raise ValueError(f"--guideline {guideline_file}: no such file, and the "
                                 "guideline procedure runs on the default plant only")
            write_guideline(guideline_file, executor, cache_dir)
        guideline = read_params(guideline_file, "rmpc", controller_options("rmpc"))
        sets = {"paper": dict(PAPER_PARAMS), "guideline": guideline}
        controllers = {"tuned": controller}
        if controller != "rmpc":
            sets[f"{controller} default"] = {}
            controllers[f"{controller} default"] = controller
        sets["tuned"] = tuned
        table = evaluate_on(sets, scenarios, plant=args.plant, executor=executor,
                            cache_dir=cache_dir, progress=True, controllers=controllers,
                            plant_params=args.plant_params)
    finally:
        close()
    held = ~table["fail_reason"].str.startswith("UnreachableStart")
    if not held.any():
        print(f"refrig tune-validate: unreachable: {plant.path}: the plant cannot hold the "
              "initial references of any validation scenario; nothing written", file=sys.stderr)
        return EXIT_UNREACHABLE
    write_text_atomic(table.to_csv(index=False, float_format="%.17g"), out)
    print(distribution(table[held]).to_string(float_format=lambda x: f"{x:.4f}"))
    unreachable = table.loc[~held, "scenario"]
    if len(unreachable):
        print(f"{unreachable.nunique()} scenarios the plant {plant.path} cannot hold, left out "
              "of the distribution (in the file with their fail_reason): "
              + ", ".join(sorted(unreachable.unique())))
    print(f"{len(scenarios)} scenarios x {len(sets)} parameter sets -> {args.out}")
    return 0


# --- refrig tune-front ----------------------------------------------------------------------


def add_front_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig tune-front``."""
    parser.add_argument("--trials-csv", required=True, metavar="FILE.csv",
                        help="the trials of a study on one scenario (refrig tune's "
                             "--trials-csv)")
    parser.add_argument("--space", default=None, metavar="NAME",
                        help="the search space of the trials (as refrig tune --space; default: "
                             "the one whose dimensions are the table's parameter columns)")
    parser.add_argument("--max-J", type=float, required=True, metavar="J",
                        help="keep the completed trials with J against C2 at most this")
    parser.add_argument("--scenario", action="append", required=True, metavar="NAME|FILE",
                        help="a scenario to run the kept sets on (repeat it; never a "
                             "validation scenario)")
    add_executor_arguments(parser)
    parser.add_argument("--plant", default=DEFAULT_PLANT, metavar="MODULE:CLASS",
                        help=f"plant simulator class (default: {DEFAULT_PLANT})")
    parser.add_argument("--cache-dir", default=None, metavar="DIR",
                        help="folder of the run cache (default: refrig.benchmark.sweeps')")
    add_plant_params_argument(parser)
    parser.add_argument("--out", required=True, metavar="FILE.csv",
                        help="one row per kept trial: its J, the median and worst elsewhere")


def read_trials_csv(path: str | Path, option: str = "--trials-csv"):
    """A trials table (``refrig tune --trials-csv``) read from ``path`` as a DataFrame.

    Raises
    ------
    ValueError
        If it is missing, not a regular file, too large or not CSV.
    """
    import io

    import pandas as pd

    try:
        data = read_input_bytes(path, f"{option} {path}")
    except FileNotFoundError:
        raise ValueError(f"{option} {path}: no such file") from None
    try:
        return pd.read_csv(io.BytesIO(data))
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise ValueError(f"{option} {path}: not a CSV table: {exc}") from None


def run_front(args: argparse.Namespace) -> int:
    """Run ``refrig tune-front``; raises ValueError on bad input (exit code 2)."""
    import math

    from refrig.tuning.search import check_run_inputs
    from refrig.tuning.space import trials_space
    from refrig.tuning.validation import benchmark_front, check_training_scenarios, front_sets

    files = CommandFiles()
    out = files.output(args.out, "--out")
    files.input(args.trials_csv, "--trials-csv")
    declare_inputs(files, args)
    cache_dir = files.folder(args.cache_dir, "--cache-dir")
    if not (math.isfinite(args.max_J) and args.max_J > 0):
        raise ValueError(f"--max-J must be a positive number, got {args.max_J}")
    trials = read_trials_csv(args.trials_csv)
    try:
        space = trials_space(trials, args.space)
        front_sets(trials, args.max_J, space)  # a table that does not fit is refused here
    except ValueError as exc:
        raise ValueError(f"--trials-csv {args.trials_csv}: {exc}") from None
    check_training_scenarios(args.scenario)  # (also in benchmark_front: refused first)
    check_run_inputs(args.scenario, args.plant)  # before any run: one line
    plant = plant_file(args)
    if plant is not None and _unreachable(plant, args.scenario, "tune-front"):
        return EXIT_UNREACHABLE
    executor, close = executor_from_args(args, "refrig tune-front")
    try:
        table = benchmark_front(trials, args.max_J, args.scenario, plant=args.plant,
                                executor=executor, cache_dir=cache_dir, progress=True,
                                plant_params=args.plant_params, space=space)
    finally:
        close()
    write_text_atomic(table.to_csv(index=False, float_format="%.17g"), out)
    print(f"{len(table)} trials with J_c2 <= {args.max_J:g}: median elsewhere "
          f"{table['median'].min():.4f} to {table['median'].max():.4f}, "
          f"{table['median_over_J'].min():.2f} to {table['median_over_J'].max():.2f} times "
          f"their J -> {args.out}")
    return 0
