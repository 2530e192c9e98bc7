"""The ``refrig tune-select`` subcommand: choose among a search's best trials on the selection set.

``refrig tune-select --controller NAME --space NAME --trials-csv trials.csv --top K --out
best.toml --table selection.csv`` runs the ``K`` best completed trials of a search (the trials
table ``refrig tune --trials-csv`` writes) on the selection set of
:mod:`refrig.benchmark.uncertainty` (scenarios, noise seeds and plant variants that neither the
search nor the book's test set uses), writes the table of their results and the parameters of
the chosen one (:func:`refrig.tuning.selection.choose`) in the format ``--params`` reads.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from refrig.files import CommandFiles, text_writer, write_all_atomic

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig tune-select``."""
    parser.add_argument("--controller", required=True, metavar="NAME",
                        help="the registered controller the trials are of")
    parser.add_argument("--space", required=True, metavar="NAME",
                        help="the search space of the trials (as refrig tune --space)")
    parser.add_argument("--trials-csv", required=True, metavar="FILE.csv",
                        help="the trials table of the search (refrig tune --trials-csv)")
    parser.add_argument("--params", default=None, metavar="FILE.toml",
                        help="the fixed parameters of the search (refrig tune --params): every "
                             "candidate runs them with its trial's point; --out holds both")
    parser.add_argument("--top", type=int, default=5, metavar="K",
                        help="number of best trials to compare (default 5)")
    parser.add_argument("--workers", type=int, default=2, metavar="W",
                        help="parallel runs (default 2)")
    parser.add_argument("--cache-dir", default=None, metavar="DIR",
                        help="run cache (default: refrig's)")
    parser.add_argument("--table", required=True, metavar="FILE.csv",
                        help="write the candidates' results on the selection set here")
    parser.add_argument("--out", required=True, metavar="FILE.toml",
                        help="write the chosen parameters here")


def run(args: argparse.Namespace) -> int:
    """Run ``refrig tune-select``; raises ValueError on bad input (exit code 2)."""
    from refrig.benchmark.registry import controller_names, controller_options
    from refrig.cli.executors import local_pool
    from refrig.cli.tune import read_trials_csv
    from refrig.control.parameters import params_toml
    from refrig.files import file_sha256
    from refrig.tuning.selection import choose, read_base_params, select_candidates, top_trials
    from refrig.tuning.space import space_controller

    if args.controller not in controller_names():
        raise ValueError(f"--controller {args.controller!r} is not registered (registered: "
                         f"{', '.join(controller_names())})")
    if space_controller(args.space) != args.controller:
        raise ValueError(f"--space {args.space} is a space of "
                         f"{space_controller(args.space)!r}, not of {args.controller!r}")
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    files = CommandFiles()
    out = files.output(args.out, "--out")
    table_path = files.output(args.table, "--table")
    trials_path = files.input(args.trials_csv, "--trials-csv")
    fixed = {}
    if args.params is not None:
        fixed = read_base_params(files.input(args.params, "--params"), args.controller,
                                 args.space)
    candidates = [(n, {**fixed, **p}) for n, p in
                  top_trials(read_trials_csv(trials_path), args.space, args.top)]
    pool = local_pool(args.workers)
    try:
        table = select_candidates(args.controller, candidates, executor=pool,
                                  cache_dir=files.folder(args.cache_dir, "--cache-dir"))
    finally:
        pool.shutdown()
    chosen = choose(table)
    params = dict(candidates)[chosen]
    row = table[table["trial"] == chosen].iloc[0]
    command = "refrig tune-select " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 2 and sys.argv[1] == "tune-select" else ""
    provenance = {"trials_csv": trials_path.name, "trials_csv_sha256": file_sha256(trials_path),
                  "space": args.space,
                  **({"base_params": {"path": args.params,
                                      "sha256": file_sha256(args.params)}} if fixed else {}),
                  "trial": chosen, "candidates": [n for n, _ in candidates],
                  "selection_set": "refrig.benchmark.uncertainty.set_conditions('selection')",
                  "selection_mean_J_c2": float(row["mean_J_c2"]),
                  "selection_max_J_c2": float(row["max_J_c2"])}
    if command:
        provenance["command"] = command
    text = params_toml(args.controller, params, controller_options(args.controller), provenance,
                       comment=f"Parameters of {args.controller} chosen by `refrig tune-select`: "
                               f"trial {chosen} of {trials_path.name}, the lowest mean J against "
                               f"C2 on the selection set among its {len(candidates)} best "
                               "trials.\nRead by `refrig benchmark --controller "
                               f"{args.controller} --params FILE`.")
    write_all_atomic([(table_path, text_writer(table.to_csv(index=False, float_format="%.10g"))),
                      (out, text_writer(text))])  # both or neither
    print(table.round(4).to_string(index=False))
    print(f"chose trial {chosen} (mean J_c2 {row['mean_J_c2']:.4f} on the selection set) -> {args.out}")
    return 0
