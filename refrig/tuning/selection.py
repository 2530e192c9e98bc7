"""Choosing among a search's best candidates on a set the search never saw.

A search minimizes its objective over its training conditions; its best trial is then the best
on those conditions, partly by chance (the noise seeds, the variants and the scenarios it was
run on). The ``k`` best trials are run on the selection set of
:mod:`refrig.benchmark.uncertainty` (other scenarios, other noise seeds, other variants) and the
one with the lowest mean J against C2 there, with no failed run and no solver failure, is
chosen. The test set, which the book reports, plays no part in either step.
"""

from __future__ import annotations

__all__ = ["choose", "read_base_params", "select_candidates", "top_trials"]

import math
from collections.abc import Sequence

import pandas as pd

from refrig.benchmark.uncertainty import run_conditions, set_conditions
from refrig.tuning.space import SearchError, space_dimensions, spaces, to_params
from refrig.tuning.validation import numeric_column


def top_trials(trials: pd.DataFrame, space: str, k: int) -> list[tuple[int, dict]]:
    """The ``k`` completed trials of lowest objective: ``[(trial number, parameters)]``.

    Raises
    ------
    ValueError
        If ``k`` < 1, the table lacks a dimension of ``space`` or has no completed trial.
    """
    if not (isinstance(k, int) and k >= 1):
        raise ValueError(f"--top must be an integer >= 1, got {k!r}")
    names = [d.name for d in space_dimensions(space)]
    missing = [n for n in (*names, "number", "state", "value") if n not in trials]
    if missing:
        raise ValueError(f"the trials table has no column {missing[0]!r} (space {space!r} "
                         f"needs {', '.join(names)})")
    # numbers, or one line naming the trial and the column (a text J made sort_values fail)
    trials = trials.assign(**{c: numeric_column(trials, c) for c in ("number", "value", *names)})
    done = trials[(trials["state"] == "COMPLETE") & trials["value"].notna()]
    if done.empty:
        raise ValueError("the trials table has no completed trial")
    best = done.sort_values(["value", "number"]).head(k)
    out = []
    for _, row in best.iterrows():
        bad = [n for n in ("number", *names) if not math.isfinite(row[n])]
        if bad or row["number"] % 1:
            raise ValueError(f"trial {row['number']!r}: {(bad or ['number'])[0]} = "
                             f"{row[(bad or ['number'])[0]]!r} is not a finite number"
                             + ("" if bad else " (a trial number is whole)"))
        values = {n: (int(row[n]) if d.integer else float(row[n]))
                  for n, d in zip(names, space_dimensions(space), strict=True)}
        out.append((int(row["number"]), to_params(values, space)))
    return out


def read_base_params(path, controller: str, space: str) -> dict:
    """The fixed parameters of a staged search (``refrig tune|tune-select --params``): the
    parameter file's, checked as options of ``controller``, none of them searched in ``space``.

    Raises
    ------
    SearchError
        Naming the file and the field: a file that cannot be used for ``controller``, or a
        parameter ``space`` searches.
    """
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import read_params

    try:
        fixed = read_params(path, controller, controller_options(controller),
                            other_controller=True)
    except ValueError as exc:
        raise SearchError(str(exc)) from None
    searched = [o.name for o in spaces()[space][1]]
    both = [k for k in fixed if k in searched]
    if both:
        raise SearchError(f"--params {path}: params.{both[0]} is searched in space {space!r} "
                          f"({', '.join(searched)}); a parameter is either fixed or searched")
    return fixed


def select_candidates(controller: str, candidates: Sequence[tuple[int, dict]],
                      set_name: str = "selection", executor=None, cache_dir=None,
                      progress: bool = True) -> pd.DataFrame:
    """Run the candidates on a set's conditions: one row per candidate with its trial, the
    mean, median and worst J against C2 over the reachable conditions, the mean per kind of
    condition, the failed runs and the solver failures.

    Raises
    ------
    ValueError
        If ``set_name`` is not a set candidates may be chosen on (``selection`` or
        ``training``): the test set of the noise study is judged, never chosen on.
    """
    if set_name not in ("selection", "training"):
        raise ValueError(f"set_name = {set_name!r}: candidates are chosen on the 'selection' "
                         "set (or 'training'), never on a set they are judged on")
    entries = {f"trial {n}": (controller, params) for n, params in candidates}
    table = run_conditions(entries, set_conditions(set_name), executor=executor,
                           cache_dir=cache_dir, progress=progress)
    rows = []
    for (n, _), label in zip(candidates, entries, strict=True):
        g = table[(table["controller"] == label) & ~table["unreachable"]]
        j = g["J_c2"].astype(float)
        row = {"trial": n, "mean_J_c2": j.mean(), "median_J_c2": j.median(),
               "max_J_c2": j.max(), "failed": int((~g["ok"]).sum()),
               "solver_failures": int(g["solver_failures"].fillna(0).sum())}
        for kind, gk in g.groupby("kind"):
            row[f"mean_J_c2_{kind}"] = gk["J_c2"].astype(float).mean()
        rows.append(row)
    return pd.DataFrame(rows)


def choose(selection: pd.DataFrame) -> int:
    """The trial chosen: the lowest mean J against C2 among the candidates without a failed run
    or a solver failure (ties to the lower trial number).

    Raises
    ------
    ValueError
        If every candidate failed somewhere.
    """
    fine = selection[(selection["failed"] == 0) & (selection["solver_failures"] == 0)
                     & selection["mean_J_c2"].map(math.isfinite)]
    if fine.empty:
        raise ValueError("every candidate has a failed run or a solver failure on the "
                         "selection set")
    return int(fine.sort_values(["mean_J_c2", "trial"]).iloc[0]["trial"])
