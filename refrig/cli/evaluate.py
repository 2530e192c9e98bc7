"""The ``refrig evaluate`` subcommand: a controller on the benchmark suite, against C1 and C2.

``refrig evaluate --controller NAME|module:Class [--params FILE] --scenarios SET ... [--noise
LEVEL --noise-seeds N] [--plant-variants V] [--workers W] [--dask [ADDRESS]] [--csv FILE]
[--json FILE] [--plot FILE]`` runs the controller, C1 and C2 in every condition of the suite
(:func:`refrig.benchmark.suite.suite_conditions`: each scenario clean, under the noise at the
seeds 1..N, on the variants 1..V), prints the summary (per kind of condition and reference: the
median J with its 95 % bootstrap interval, the 90th percentile, the worst, the count below 1)
and writes the per-run table, the summary as JSON and a figure of the J distributions. Runs go
through the run cache: an interrupted evaluation, run again, computes only what is missing.

The runs go to a process pool of W workers, or to Dask (``--dask ADDRESS``, or ``--dask`` alone
for a LocalCluster of W processes), as for ``refrig tune`` (:mod:`refrig.cli.executors`); the
table is the same on each.

A user's controller ``module:Class`` is imported from the current folder too (as ``python -m``
would), and runs in the pool's workers under the name ``module.Class`` (on a remote Dask
scheduler, the workers must be able to import the module).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from refrig.files import CommandFiles, text_writer, write_all_atomic

__all__ = ["add_arguments", "run"]

#: Failed runs that are results, not faults: the plant left its valid region, or a variant
#: cannot hold the scenario's start.
_PLANT_ERRORS = r"(ValidRegionError|PartialRunError|UnreachableStart):"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig evaluate``."""
    from refrig.benchmark.suite import MAX_VARIANTS, SCENARIO_SETS
    from refrig.cli.executors import add_executor_arguments

    parser.add_argument("--controller", required=True, metavar="NAME|module:Class",
                        help="a registered controller or a class of yours")
    parser.add_argument("--params", default=None, metavar="FILE.toml",
                        help="its parameters (a registered controller's options)")
    parser.add_argument("--scenarios", nargs="+", default=["pid2018"], metavar="SET",
                        help=f"scenario sets ({', '.join(SCENARIO_SETS)}) or scenario files "
                             "(default: pid2018)")
    parser.add_argument("--noise", default=None, metavar="LEVEL|SIGMA",
                        help="also run every scenario under this measurement noise (sensor, "
                             "sensor-4x, or σ on (y1 °C, y2 K)); needs --noise-seeds")
    parser.add_argument("--noise-seeds", type=int, default=0, metavar="N",
                        help="the noise seeds 1..N (common random numbers for all controllers)")
    parser.add_argument("--plant-variants", type=int, default=0, metavar="V",
                        help=f"also run every scenario clean on the plant variants 1..V "
                             f"(at most {MAX_VARIANTS})")
    add_executor_arguments(parser, default_workers=2)
    parser.add_argument("--cache-dir", default=None, metavar="DIR",
                        help="run cache (default: refrig's)")
    parser.add_argument("--csv", default=None, metavar="FILE.csv", help="write every run here")
    parser.add_argument("--json", default=None, metavar="FILE.json",
                        help="write the summary (and the suite) here")
    parser.add_argument("--plot", default=None, metavar="FILE.png",
                        help="draw the distributions of J against C2 here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _controller(spec: str) -> tuple[str, object]:
    """``(registered name, options)`` of a name or of ``module:Class`` (registered here)."""
    from refrig.benchmark.registry import controller_names, controller_options, register_controller
    from refrig.control.protocol import import_object

    if ":" not in spec:
        if spec not in controller_names():
            raise ValueError(f"--controller {spec!r} is not registered (registered: "
                             f"{', '.join(controller_names())}; or give module:Class)")
        return spec, controller_options(spec)
    import_object(spec)  # fails here, in one line, if it cannot be imported
    name = spec.replace(":", ".")
    register_controller(name, spec)
    return name, controller_options(name)


def run(args: argparse.Namespace) -> int:
    """Run ``refrig evaluate``; raises ValueError on bad input (exit code 2)."""
    from refrig.benchmark.suite import evaluate, expand_scenarios, suite_conditions
    from refrig.cli.executors import executor_from_args
    from refrig.control.parameters import read_params

    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    # every file is declared (outputs made absolute) before the user's code is imported
    files = CommandFiles()
    files.input(args.params, "--params")
    scenarios = expand_scenarios(args.scenarios)
    files.inputs([s for s in scenarios if s.endswith(".toml")], "--scenarios")
    if ":" in args.controller and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # a user's module:Class from this folder
    files.module(args.controller, "--controller")
    outputs = {k: files.output(v, f"--{k}") for k, v in
               (("csv", args.csv), ("json", args.json), ("plot", args.plot)) if v}
    cache_dir = files.folder(args.cache_dir, "--cache-dir")
    name, options = _controller(args.controller)
    params = read_params(args.params, name, options) if args.params else {}
    conditions = suite_conditions(scenarios, args.noise, args.noise_seeds, args.plant_variants)
    executor, close = executor_from_args(args, "refrig evaluate")  # after the registration of module:Class
    try:
        table, summary = evaluate(name, params, conditions, executor=executor,
                                  cache_dir=cache_dir, progress=not args.no_progress)
    finally:
        close()
    faults = table[(table["controller"] == name) & table["error"].notna()
                   & ~table["error"].fillna("").str.match(_PLANT_ERRORS)]
    if not faults.empty:
        # the controller's own code failed (not the plant leaving its valid region): no
        # summary of runs that did not happen
        raise ValueError(f"{args.controller}: {len(faults)} of {len(conditions)} runs failed in "
                         f"the controller's code; the first: {faults['error'].iloc[0]}")
    print(f"{args.controller} on {len(conditions)} conditions ({len(scenarios)} scenarios)")
    print(summary.round(4).to_string(index=False))
    # every output in one transaction: all of them, or none
    written = []
    if "csv" in outputs:
        written.append((outputs["csv"],
                        text_writer(table.to_csv(index=False, float_format="%.10g"))))
    if "json" in outputs:
        doc = {"controller": args.controller, "params": args.params,
               "scenarios": args.scenarios, "noise": args.noise,
               "noise_seeds": args.noise_seeds, "plant_variants": args.plant_variants,
               "conditions": len(conditions),
               "summary": json.loads(summary.to_json(orient="records"))}
        written.append((outputs["json"], text_writer(json.dumps(doc, indent=2) + "\n")))
    if "plot" in outputs:
        figure = _plot(table, name, outputs["plot"].suffix)
        written.append((outputs["plot"], lambda tmp: tmp.write_bytes(figure)))
    write_all_atomic(written)
    return 0


def _plot(table, label: str, suffix: str) -> bytes:
    """The figure of J against C2 per kind of condition, in the format of ``suffix``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = list(dict.fromkeys(table["kind"]))
    fig, axes = plt.subplots(1, len(kinds), figsize=(4 * len(kinds), 3), squeeze=False)
    for ax, kind in zip(axes[0], kinds, strict=True):
        part = table[(table["kind"] == kind) & table["ok"]]
        data = [part.loc[part["controller"] == c, "J_c2"].dropna() for c in (label, "c1")]
        ax.boxplot(data, orientation="horizontal", whis=(0, 100))
        ax.set_yticks([1, 2], [label, "c1"])
        ax.axvline(1.0, color="k", ls="--", lw=0.8)
        ax.set_title(kind)
        ax.set_xlabel("J against C2")
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=suffix.lstrip(".") or "png")
    plt.close(fig)
    return buf.getvalue()
