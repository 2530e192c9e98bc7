"""The ``refrig simulate`` and ``refrig benchmark`` subcommands.

``refrig simulate --controller NAME [--scenario pid2018|FILE] [--noise SIGMA --seed S]
--out FILE.csv`` runs one controller over a scenario and writes the record (see
:mod:`refrig.benchmark.runner` for the columns).

``refrig benchmark --controller NAME --against c1 [c2] [--scenario ...] [--json FILE]`` runs the
controller under test and each reference controller on the same plant, scenario and noise, prints
the eight relative entries and J against each reference, and writes them to JSON together with
the raw IAE, ITAE and IAVU of every run.

``--noise`` takes a named level of :data:`refrig.benchmark.noise.NOISE_LEVELS` (``sensor``,
``sensor-4x``: the sensor classes they stand for are in :mod:`refrig.benchmark.noise`) or the
numeric form ``SIGMA`` / ``SIGMA1,SIGMA2`` (°C, K). It needs ``--seed S`` (one run per controller
with that seed) or, for ``refrig benchmark``, ``--noise-seeds N``: the seeds 1 .. N, every
controller run once per seed with the same noise sequence (common random numbers). Under noise
``refrig benchmark`` prints, against each reference, every relative entry and J on the true
outputs (the headline: :mod:`refrig.benchmark.noise` says why) and on the measured outputs beside,
as the mean, standard deviation, minimum and maximum over the seeds; the JSON file gets them in
``noise`` (per seed and summarized), computed by :func:`refrig.benchmark.noise.run_noise_seeds`.
Without ``--noise`` the output is the plain table.

Both take ``--params FILE.toml``: the parameters of the controller under test, read and checked
by :func:`refrig.control.parameters.read_params` (the file ``refrig tune --out`` writes).

Both take ``--plant-params FILE.toml``: the plant simulated is built from that parameter file
(e.g. a variant written by ``refrig plant sample``), and every run starts from its steady state
meeting the scenario's initial references (:mod:`refrig.benchmark.mismatch`); the controllers
keep the nominal model and gains. A plant that cannot hold those references is reported in one
line with exit code :data:`EXIT_UNREACHABLE` (3), nothing run and nothing written.

A controller is a registered name (``open-loop``, ``c1``, ``c2``, ...) or ``module:Class`` for a
user's own (see :mod:`refrig.control.protocol`). Bad input (unknown controller, bad scenario file,
unwritable output, noise without a seed) and a plant leaving its valid region are reported as one
line with exit code 2, and nothing is written: files are written only after every run succeeded,
each atomically.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import re
from pathlib import Path

from refrig.benchmark.noise import NOISE_LEVELS
from refrig.benchmark.sweeps import DEFAULT_PLANT
from refrig.errors import printable
from refrig.files import CommandFiles, check_writable_dir, text_writer, write_all_atomic

#: Exit code when the plant of ``--plant-params`` cannot hold the scenario's initial references
#: (distinct from bad input, 2, and from a bug, 1: a study leaves such a plant out of J).
EXIT_UNREACHABLE = 3

# --- shared options ---------------------------------------------------------------------------


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario", default="pid2018", metavar="pid2018|FILE",
        help="a scenario of data/input/scenarios by name, or a TOML file in the same format "
             "(default: pid2018)",
    )
    parser.add_argument(
        "--noise", default=None, metavar="LEVEL|SIGMA",
        help="Gaussian measurement noise on (y1 °C, y2 K): a named level "
             f"({', '.join(f'{k} = {v.sigma[0]:g},{v.sigma[1]:g}' for k, v in NOISE_LEVELS.items())}"
             "; the sensors they stand for: refrig.benchmark.noise) or its standard deviation, "
             "one number for both or two separated by a comma; needs --seed",
    )
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="seed of the measurement noise generator")
    parser.add_argument(
        "--plant", default=DEFAULT_PLANT, metavar="MODULE:CLASS",
        help=f"plant simulator class, made without arguments (default: {DEFAULT_PLANT})",
    )
    add_plant_params_argument(parser)
    parser.add_argument("--progress", action="store_true", help="show a progress bar per run")
    parser.add_argument(
        "--params", default=None, metavar="FILE.toml",
        help="parameters of the controller (under test) from a TOML file, e.g. the one "
             "`refrig tune --out` writes (see refrig.control.parameters)",
    )


def add_plant_params_argument(parser: argparse.ArgumentParser) -> None:
    """The ``--plant-params FILE`` option (simulate, benchmark, scenario check)."""
    parser.add_argument(
        "--plant-params", default=None, metavar="FILE.toml",
        help="build the plant from this parameter file (format of "
             "data/input/plant/parameters.toml, e.g. from `refrig plant sample`); runs start "
             "from its steady state at the scenario's initial references",
    )


def plant_file(args: argparse.Namespace):
    """The :class:`~refrig.benchmark.mismatch.PlantFile` of ``--plant-params``, or None."""
    from refrig.benchmark.mismatch import PlantFile

    if getattr(args, "plant_params", None) is None:
        return None
    if getattr(args, "plant", DEFAULT_PLANT) != DEFAULT_PLANT:
        raise ValueError("--plant-params builds the project's plant from a parameter file; it "
                         f"cannot be combined with --plant {args.plant}")
    return PlantFile(args.plant_params)


def declare_inputs(files: CommandFiles, args: argparse.Namespace,
                   controllers=()) -> None:
    """Declare the inputs of a run command to ``files`` (:class:`refrig.files.CommandFiles`):
    the scenario file(s) (``--scenario``, one or a list), ``--params``, ``--plant-params`` (one
    or a list) and the module files of a user's plant (``--plant``) and of the controllers
    given, so that no output can be one of them."""
    from refrig.benchmark.scenario import scenario_path

    scenarios = getattr(args, "scenario", None)
    for s in [scenarios] if isinstance(scenarios, str) else scenarios or ():
        files.input(scenario_path(s), "--scenario")
    files.input(getattr(args, "params", None), "--params")
    plants = getattr(args, "plant_params", None)
    files.inputs([plants] if isinstance(plants, str) else plants or (), "--plant-params")
    if getattr(args, "plant", DEFAULT_PLANT) != DEFAULT_PLANT:
        files.module(args.plant, "--plant")
    for spec in controllers:
        files.module(spec, "--controller")


def start_or_report(plant, scenario, command: str):
    """The scenario started on ``plant`` (a PlantFile or None), or None after printing why the
    plant cannot hold its initial references (one line on stderr)."""
    import sys

    from refrig.benchmark.mismatch import UnreachableStart

    if plant is None:
        return scenario
    try:
        return plant.start(scenario)
    except UnreachableStart as exc:
        print(f"refrig {command}: unreachable: {plant.path}: {exc}", file=sys.stderr)
        return None


def _parse_noise(text: str | None, seed: int | None, n_seeds: int | None = None,
                 seeds_option: bool = False):
    from refrig.benchmark.noise import parse_noise
    from refrig.plant.variants import check_seed

    if seed is not None:
        check_seed(seed, "--seed")  # NumPy's generator takes seeds in [0, 2**32 - 1]
    if seed is not None and n_seeds is not None:
        raise ValueError("--seed and --noise-seeds exclude each other: --seed S runs one noise "
                         "seed, --noise-seeds N the seeds 1..N")
    if text is None:
        if seed is not None:
            raise ValueError("--seed is given without --noise (the seed only drives the noise)")
        if n_seeds is not None:
            raise ValueError("--noise-seeds is given without --noise (the seeds only drive "
                             "the noise)")
        return None
    noise = parse_noise(text, "--noise")
    if seed is None and n_seeds is None:
        raise ValueError("--noise needs --seed S" + (" or --noise-seeds N" if seeds_option else "")
                         + ", so that the run can be repeated")
    return noise


def _plant_factory(spec: str, plant=None):
    """A callable making a new, checked plant from ``--plant`` (the import is tried at once), or
    a new simulator of ``plant`` (a PlantFile, from ``--plant-params``)."""
    from refrig.benchmark.runner import make_plant
    from refrig.control.protocol import ControllerError, import_object

    if plant is not None:
        return plant.simulator

    try:
        import_object(spec, role="plant")
    except ControllerError as exc:
        raise ValueError(f"--plant {spec}: {exc}") from exc
    return functools.partial(make_plant, spec)


def _make_controllers(specs, params: dict | None = None) -> dict:
    # All controllers are made before any run, so that a bad name fails at once. ``params``
    # (keyword arguments) go to the first spec only: the controller under test.
    from refrig.benchmark.registry import make_controller

    specs = list(dict.fromkeys(specs))
    return {spec: make_controller(spec, **(params or {}) if i == 0 else {})
            for i, spec in enumerate(specs)}


def _read_params(args: argparse.Namespace) -> dict | None:
    from refrig.benchmark.registry import controller_names, controller_options
    from refrig.control.options import Options
    from refrig.control.parameters import read_params

    if args.params is None:
        return None
    name = args.controller
    options = controller_options(name) if name in controller_names() else Options()
    return read_params(args.params, name, options)


def _run(controller, scenario, plant_factory, noise, seed, progress):
    from refrig.benchmark.runner import run_closed_loop

    return run_closed_loop(controller, scenario, plant=plant_factory(), noise_std=noise,
                           seed=seed, progress=progress)


def _benchmark_seeds(args, scenario, plant_factory, noise, seeds, params, level):
    # ``refrig benchmark --noise-seeds N``: every controller once per seed (the package's
    # run_noise_seeds); the report has the head of a plain one and the noise section
    from refrig.benchmark.noise import run_noise_seeds
    from refrig.benchmark.registry import make_controller

    _check_params(args.controller, args.against, params)
    _make_controllers([args.controller, *args.against], params)  # a bad name fails at once
    result = run_noise_seeds(args.controller, args.against, scenario, noise, seeds,
                             params=params, make=make_controller, plant_factory=plant_factory,
                             progress=args.progress)
    keys = [f"R{k}" for k in result.raw["index"].drop_duplicates()]
    report = {**_report_head(args.controller, args.against, scenario, noise, None, params, keys),
              "noise": noise_report(result, level),
              "runs": {name: [result.meta[(name, s)] for s in seeds]
                       for name in dict.fromkeys([args.controller, *args.against])}}
    return report, {}


# --- simulate ---------------------------------------------------------------------------------


def add_simulate_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig simulate``."""
    parser.add_argument(
        "--controller", required=True, metavar="NAME",
        help="open-loop, c1, c2, another registered name, or module:Class",
    )
    _add_common(parser)
    parser.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write")


def run_simulate(args: argparse.Namespace) -> int:
    """Run ``refrig simulate``; raises ValueError on bad input (exit code 2)."""
    from refrig.benchmark.scenario import load_scenario

    files = CommandFiles()
    out = files.output(args.out, "--out")  # absolute: a controller's os.chdir cannot move it
    declare_inputs(files, args, [args.controller])
    noise = _parse_noise(args.noise, args.seed)
    scenario = load_scenario(args.scenario)
    plant = plant_file(args)
    plant_factory = _plant_factory(args.plant, plant)
    params = _read_params(args)
    controller = _make_controllers([args.controller], params)[args.controller]
    scenario = start_or_report(plant, scenario, "simulate")
    if scenario is None:
        return EXIT_UNREACHABLE
    result = _run(controller, scenario, plant_factory, noise, args.seed, args.progress)
    result.to_csv(out)
    meta = result.meta
    on = "" if plant is None else (f" (plant {plant.path}, from Av = {scenario.u0[0]:.3f} %, "
                                   f"N = {scenario.u0[1]:.3f} Hz)")
    print(
        f"{meta['controller']} on {printable(scenario.name)}{on}: {meta['samples']} samples in "
        f"{meta['wall_s']:.2f} s ({meta['speed_factor']:.0f}x real time) -> {args.out}"
    )
    for line in _solver_failure_lines({meta["controller"]: meta}):
        print(line)
    return 0


# --- benchmark --------------------------------------------------------------------------------


def add_benchmark_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig benchmark``."""
    parser.add_argument(
        "--controller", required=True, metavar="NAME",
        help="the controller under test: a registered name or module:Class",
    )
    parser.add_argument(
        "--against", nargs="+", default=["c1", "c2"], metavar="REF",
        help="reference controller(s) the relative indices divide by (default: c1 c2)",
    )
    _add_common(parser)
    parser.add_argument(
        "--noise-seeds", type=int, default=None, metavar="N",
        help="with --noise, run every controller once per noise seed 1..N, the same noise for "
             "all (common random numbers), and print the mean, std, min and max over the seeds "
             "(instead of --seed)",
    )
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="write the relative and raw indices to this JSON file")
    parser.add_argument("--csv-dir", default=None, metavar="DIR",
                        help="also write every run's record as DIR/<controller>.csv")


def _finite_or_none(x: float):
    # JSON has no inf/nan; a ratio against a zero reference index is written as null.
    return x if math.isfinite(x) else None


def _json_param(value):
    # a parameter as JSON: tuples as lists, an infinite threshold (e_th = inf) as "inf"
    if isinstance(value, tuple | list):
        return [_json_param(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _solver_failure_lines(runs: dict) -> list[str]:
    """One line per run whose controller's solver failed (``meta['solver_failures']``); ``runs``
    maps a name to a run's metadata or to a list of them (one per noise seed)."""
    lines = []
    for name, metas in runs.items():
        for meta in metas if isinstance(metas, list) else [metas]:
            f = meta.get("solver_failures") or {}
            if f.get("count"):
                seed = "" if meta.get("seed") is None else f" (seed {meta['seed']})"
                lines.append(f"{name}{seed}: the solver failed at {f['count']} of "
                             f"{meta['samples']} steps, the previous input held (first at "
                             f"t = {f['first_t_s']:g} s: {f['first_status']})")
    return lines


def _csv_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) + ".csv"


def benchmark(controller: str, against, scenario, plant_factory, noise=None, seed=None,
              progress=False, params: dict | None = None):
    """Run a controller and its references and compute the comparison.

    Parameters
    ----------
    controller : str
        Name or ``module:Class`` of the controller under test.
    against : sequence of str
        Names or ``module:Class`` of the reference controllers.
    scenario : Scenario
    plant_factory : callable
        Makes a new plant for every run.
    noise, seed
        As for :func:`refrig.benchmark.runner.run_closed_loop` (the same noise for every run).
    params : dict, optional
        Keyword arguments of the controller under test (from ``--params``).

    Returns
    -------
    report : dict
        The JSON-ready report (see :func:`run_benchmark`).
    runs : dict
        The :class:`~refrig.benchmark.runner.RunResult` of every controller, by the name given.
    """
    from refrig.benchmark.indices import raw_indices, relative_indices

    # A controller named twice runs once (the runs are deterministic).
    _check_params(controller, against, params)
    controllers = _make_controllers([controller, *against], params)
    runs = {
        spec: _run(ctl, scenario, plant_factory, noise, seed, progress)
        for spec, ctl in controllers.items()
    }
    raw = {spec: raw_indices(run.data, scenario) for spec, run in runs.items()}
    relative = {ref: relative_indices(raw[controller], raw[ref]) for ref in against}
    keys = [k for k in next(iter(relative.values())) if k != "J"] if relative else []
    report = {
        **_report_head(controller, against, scenario, noise, seed, params, keys),
        "relative": {
            ref: {k: _finite_or_none(v) for k, v in rel.items()} for ref, rel in relative.items()
        },
        "raw": raw,
        "runs": {spec: run.meta for spec, run in runs.items()},
    }
    return report, runs


def _check_params(controller: str, against, params: dict | None) -> None:
    if params and controller in against:
        raise ValueError(f"--params: {controller} is also a reference (--against); the "
                         "parameters would apply to one of the two runs only")


def _report_head(controller, against, scenario, noise, seed, params, keys) -> dict:
    # the keys every benchmark report starts with, in their order
    from refrig import __version__
    from refrig.benchmark.indices import weight_of

    return {
        "refrig_version": __version__,
        "controller": controller,
        "against": list(against),
        "scenario": {
            "name": scenario.name,
            "source": scenario.source,
            "duration_s": scenario.duration_s,
            "Ts_s": scenario.Ts_s,
            "ritae_window_s": scenario.ritae_window_s,
            "ritae": [
                {"key": f"R{key}", "output": w.output, "t_c_s": w.t_c_s}
                for key, w in zip(scenario.ritae_keys(), scenario.ritae, strict=True)
            ],
        },
        "noise_std": noise,
        "seed": seed,
        "params": None if not params else {k: _json_param(v) for k, v in params.items()},
        "weights": {k: weight_of(k) for k in keys},
    }


def _values(frame, by: str) -> dict:
    # {by value: {outputs: {index: [value per seed]}}} of a tidy table, JSON-ready
    out: dict = {}
    for (name, outputs, index), group in frame.groupby([by, "outputs", "index"], sort=False):
        out.setdefault(name, {}).setdefault(outputs, {})[index] = [
            _finite_or_none(float(v)) for v in group["value"]]
    return out


def noise_report(result, level: str | None) -> dict:
    """The ``noise`` section of a benchmark report under noise (JSON-ready).

    ``headline_outputs`` (``"true"``), the level name (or None for the numeric form), σ, the
    seeds, ``per_seed[ref][outputs][index]`` (one value per seed, in the order of ``seeds``),
    ``summary[ref][outputs][index]`` (``mean``, ``std``, ``min``, ``max``, ``n``) and
    ``raw[controller][outputs][index]`` (per seed), for ``outputs`` in ``true`` and
    ``measured``; a non-finite value (a ratio against a zero index) is null.
    """
    summary: dict = {}
    for (ref, outputs, index), row in result.summary().iterrows():
        summary.setdefault(ref, {}).setdefault(outputs, {})[index] = {
            k: (int(row[k]) if k == "n" else _finite_or_none(float(row[k])))
            for k in ("mean", "std", "min", "max", "n")}
    return {
        "headline_outputs": "true",
        "level": level,
        "noise_std": list(result.noise_std),
        "seeds": list(result.seeds),
        "common_random_numbers": True,
        "per_seed": _values(result.per_seed, "reference"),
        "summary": summary,
        "raw": _values(result.raw, "controller"),
    }


def format_table(report: dict) -> str:
    """The relative entries and J as a text table, one column per reference controller."""
    refs = report["against"]
    keys = list(report["relative"][refs[0]])
    head = f"{'index':<12}" + "".join(f"{'vs ' + r:>14}" for r in refs)
    title = printable(f"{report['controller']} on {report['scenario']['name']}")
    if report.get("plant_params"):
        title += f" (plant {report['plant_params']['path']})"
    lines = [title, head, "-" * len(head)]
    for key in keys:
        if key == "J":
            lines.append("-" * len(head))
        cells = []
        for r in refs:
            v = report["relative"][r][key]
            cells.append(f"{'inf' if v is None else f'{v:.4f}':>14}")
        lines.append(f"{key:<12}" + "".join(cells))
    return "\n".join(lines)


def _cell(v) -> str:
    return f"{'-' if v is None else f'{v:.4f}':>10}"


def format_noise_table(report: dict) -> str:
    """The ``noise`` section of a report as text: against each reference, every relative entry
    and J on the true outputs (the headline) and on the measured outputs; with several seeds,
    their mean, std, min and max (``-`` for a value that is not finite)."""
    nz = report["noise"]
    seeds = nz["seeds"]
    sigma = ", ".join(f"{v:g} {u}" for v, u in zip(nz["noise_std"], ("°C", "K"), strict=True))
    level = f" ('{nz['level']}')" if nz["level"] else ""
    seed_text = (f"seed {seeds[0]}" if len(seeds) == 1 else
                 f"seeds {seeds[0]}..{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
                 else "seeds " + ",".join(map(str, seeds)))
    lines = [(f"{report['controller']} on {printable(report['scenario']['name'])} under measurement noise "
              f"σ = ({sigma}){level}, {seed_text}, the same noise for every controller"),
             ("indices on the true outputs (y1_true, y2_true), the headline; on the measured "
              "outputs (y1, y2) beside")]
    stats = ("mean",) if len(seeds) == 1 else ("mean", "std", "min", "max")
    for ref in report["against"]:
        block = nz["summary"][ref]
        if len(stats) == 1:
            head = f"{'vs ' + ref:<12}" + "".join(f"{o:>10}" for o in ("true", "measured"))
            lines += ["", head, "-" * len(head)]
        else:
            groups = f"{'':<12}" + "".join(f"{o + ' outputs':>40}" for o in ("true", "measured"))
            head = f"{'vs ' + ref:<12}" + "".join(f"{st:>10}" for _ in range(2) for st in stats)
            lines += ["", groups, head, "-" * len(head)]
        for key in block["true"]:
            if key == "J":
                lines.append("-" * len(head))
            lines.append(f"{key:<12}" + "".join(_cell(block[o][key][st])
                                                for o in ("true", "measured") for st in stats))
    return "\n".join(lines)


def run_benchmark(args: argparse.Namespace) -> int:
    """Run ``refrig benchmark``; raises ValueError on bad input (exit code 2).

    The JSON file holds ``relative[ref][key]`` for every reference and every key (``RIAE1``,
    ``RIAE2``, ``RITAE1``, ``RITAE2_<t_c>`` ..., ``RIAVU1``, ``RIAVU2``, ``J``), ``raw[name]``
    (``IAE1`` ... ``IAVU2``) for every run, the weights, the scenario's windows and every run's
    metadata. Under noise it also holds ``noise`` (:func:`noise_report`); with
    ``--noise-seeds`` it holds ``noise`` instead of ``relative`` and ``raw``, and ``runs[name]``
    is the list of the runs' metadata, one per seed.
    """
    from refrig.benchmark.noise import NOISE_LEVELS, noise_seeds
    from refrig.benchmark.scenario import load_scenario

    files = CommandFiles()
    json_path = files.output(args.json, "--json") if args.json else None
    noise = _parse_noise(args.noise, args.seed, args.noise_seeds, seeds_option=True)
    seeds = None if args.noise_seeds is None else noise_seeds(args.noise_seeds)
    level = args.noise.strip() if args.noise and args.noise.strip() in NOISE_LEVELS else None
    if seeds is not None and args.csv_dir:
        raise ValueError("--csv-dir writes one record per controller: use it with --seed S, "
                         "not with --noise-seeds")
    csv_dir = Path(args.csv_dir).absolute() if args.csv_dir else None
    names = {spec: _csv_name(spec) for spec in dict.fromkeys([args.controller, *args.against])}
    if csv_dir is not None:
        # every file is checked before the runs, so that a folder that cannot be written is
        # found at once rather than after minutes of simulation
        check_writable_dir(csv_dir, "--csv-dir")
        if len(set(names.values())) != len(names):
            raise ValueError(f"--csv-dir: controller names give the same file names {names}")
        for name in names.values():
            files.output(csv_dir / name, "--csv-dir")
    declare_inputs(files, args, [args.controller, *args.against])
    scenario = load_scenario(args.scenario)
    plant = plant_file(args)
    plant_factory = _plant_factory(args.plant, plant)
    params = _read_params(args)
    scenario = start_or_report(plant, scenario, "benchmark")
    if scenario is None:
        return EXIT_UNREACHABLE
    if seeds is not None:
        report, runs = _benchmark_seeds(args, scenario, plant_factory, noise, seeds, params,
                                       level)
    else:
        report, runs = benchmark(args.controller, args.against, scenario, plant_factory, noise,
                                 args.seed, args.progress, params)
    if plant is not None:
        report["plant_params"] = {**plant.describe(),
                                  "initial_inputs": [float(v) for v in scenario.u0]}
    if noise is None:
        print(format_table(report))
    else:
        if seeds is None:  # one seed: the noise section from the runs just made
            from refrig.benchmark.noise import noise_benchmark_from_records

            result = noise_benchmark_from_records(
                {(spec, args.seed): run.data for spec, run in runs.items()}, args.controller,
                args.against, scenario, [args.seed], noise_std=noise)
            report["noise"] = noise_report(result, level)
        print(format_noise_table(report))
    for line in _solver_failure_lines(report["runs"]):
        print(line)
    # every output in one transaction: all of them, or none (a full disk writes nothing)
    outputs = []
    if csv_dir is not None:
        for spec, run in runs.items():
            outputs.append((csv_dir / names[spec],
                            functools.partial(run.data.to_csv, index=False)))
            report["runs"][spec]["csv"] = names[spec]
    if json_path is not None:
        text = json.dumps(report, indent=2, allow_nan=False) + "\n"
        outputs.append((json_path, text_writer(text)))
    write_all_atomic(outputs)
    if json_path is not None:
        print(f"-> {args.json}")
    return 0
