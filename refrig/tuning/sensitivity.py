"""How a chosen parameter set's J moves when one searched quantity moves: is it an optimum?

A search ends at the best point it found, and a selection picks one of the best; neither says
whether a better point is close by, or whether what holds J back in one condition (clean, say)
is the tuning or the design. :func:`perturbations` moves each dimension of a search space by a
factor down and up from the chosen point, one at a time (the others kept), and
:func:`run_sensitivity` runs the chosen point and each perturbed one on a set's conditions
(:mod:`refrig.benchmark.uncertainty`), the training set by default: the set the search
minimized over, on which the chosen point should be hard to beat in every direction if the
search did its work. :func:`summary` gives, per point, the mean J against C2 of each kind of
condition and its change from the chosen point's.

A perturbed value may leave the searched range (the point can be at its end): such rows are
marked, since they ask whether the range was the limit. Like the selection, this never runs on
the test set.
"""

from __future__ import annotations

__all__ = ["BASE_LABEL", "Perturbation", "perturbations", "run_sensitivity", "summary"]

import math
from collections.abc import Mapping
from dataclasses import dataclass

import pandas as pd

from refrig.tuning.space import from_params, space_controller, space_dimensions, to_params

#: The label of the chosen point in the tables.
BASE_LABEL = "chosen"


@dataclass(frozen=True)
class Perturbation:
    """One point of a sensitivity study: the chosen point with one dimension moved."""

    label: str
    dimension: str | None  # None for the chosen point itself
    value: float | None  # the dimension's value at this point
    chosen_value: float | None  # the same dimension's value at the chosen point
    in_range: bool  # the value is inside the space's searched range
    params: dict


def perturbations(params: Mapping, space: str, factor: float = 2.0) -> list[Perturbation]:
    """The chosen point, then each dimension of ``space`` divided and multiplied by ``factor``.

    Parameters
    ----------
    params : mapping
        The controller's parameters (a ``*_best.toml``'s ``[params]``); options outside the
        space are kept in every point.
    space : str
        A search space of :mod:`refrig.tuning.space`.
    factor : float
        The step, > 1. An integer dimension is rounded, and moved by at least 1.

    Raises
    ------
    ValueError
        If ``factor`` is not a number above 1, or ``params`` lacks a dimension of ``space``.

    Examples
    --------
    >>> from refrig.tuning.guideline import PAPER_PARAMS
    >>> ps = perturbations(PAPER_PARAMS, "rmpc", factor=2.0)
    >>> [p.label for p in ps][:3]
    ['chosen', 'W_y_ratio / 2', 'W_y_ratio x 2']
    >>> [(p.value, p.params["N_u"]) for p in ps if p.dimension == "N_u"]
    [(5, 5), (20, 20)]
    """
    if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 1):
        raise ValueError(f"factor must be a number > 1, got {factor!r}")
    dims = space_dimensions(space)
    point = from_params(params, space)
    missing = [d.name for d in dims if d.name not in point]
    if missing:
        raise ValueError(f"the parameters have no value for {missing[0]!r}, a dimension of "
                         f"space {space!r}")
    base = dict(params)
    at_point = to_params(point, space)
    out = [Perturbation(BASE_LABEL, None, None, None, True, base)]
    for d in dims:
        v0 = point[d.name]
        for sign, op in ((-1, "/"), (1, "x")):
            v = v0 * factor ** sign
            if d.integer:
                v = round(v)
                if v == v0:
                    v = int(v0) + sign
                if v < 1:
                    continue  # no integer dimension here counts from below 1 (N_u, windows)
            moved = to_params({**point, d.name: v}, space)
            # only the options this dimension feeds change: the others keep the chosen
            # parameters' own values, bit for bit (a point's round trip may move a last digit)
            changed = {k: x for k, x in moved.items() if x != at_point.get(k)}
            out.append(Perturbation(f"{d.name} {op} {factor:g}", d.name, v, v0,
                                    bool(d.low <= v <= d.high), {**base, **changed}))
    return out


def run_sensitivity(params: Mapping, space: str, set_name: str = "training",
                    factor: float = 2.0, executor=None, cache_dir=None,
                    progress: bool = True) -> pd.DataFrame:
    """Run every point of :func:`perturbations` on the conditions of ``set_name``.

    Returns
    -------
    pandas.DataFrame
        :func:`refrig.benchmark.uncertainty.run_conditions`'s table, one row per point (its
        label in ``controller``) and condition, C1's and C2's rows included, with the columns
        ``dimension``, ``value``, ``chosen_value`` and ``in_range`` of the point.

    Raises
    ------
    ValueError
        If ``set_name`` is not ``training`` or ``selection`` (the test set is judged, never
        searched around), or as :func:`perturbations`.
    """
    from refrig.benchmark.uncertainty import run_conditions, set_conditions

    if set_name not in ("training", "selection"):
        raise ValueError(f"set_name = {set_name!r}: a sensitivity study runs on the "
                         "'training' set (or 'selection'), never on a set that is judged")
    points = perturbations(params, space, factor)
    controller = space_controller(space)
    table = run_conditions({p.label: (controller, p.params) for p in points},
                           set_conditions(set_name), executor=executor, cache_dir=cache_dir,
                           progress=progress)
    by_label = {p.label: p for p in points}
    for column in ("dimension", "value", "chosen_value", "in_range"):
        table[column] = [getattr(by_label[c], column) if c in by_label else None
                         for c in table["controller"]]
    return table


def summary(runs: pd.DataFrame, value: str = "J_c2") -> pd.DataFrame:
    """Per point: the mean of ``value`` over each kind of condition and over all (reachable
    runs), the change of each from the chosen point's, and the solver failures.

    Raises
    ------
    ValueError
        If the table has no row of the chosen point, or a point has a failed run (its mean
        would not be comparable: the table then says which point and condition).
    """
    points = runs[runs["in_range"].notna()]  # C1's and C2's rows have no point
    if BASE_LABEL not in set(points["controller"]):
        raise ValueError(f"the table has no row of the chosen point ({BASE_LABEL!r})")
    failed = points[~points["ok"].astype(bool)]
    if not failed.empty:
        row = failed.iloc[0]
        raise ValueError(f"{row['controller']}: the run on {row['scenario']} ({row['kind']}) "
                         f"failed: {row['error']}")
    points = points[~points["unreachable"].astype(bool)]
    kinds = list(dict.fromkeys(points["kind"]))
    rows = []
    for label, g in points.groupby("controller", sort=False):
        first = g.iloc[0]
        row = {"point": label,
               "dimension": first["dimension"] if isinstance(first["dimension"], str) else "",
               "value": first["value"], "chosen value": first["chosen_value"],
               "in searched range": bool(first["in_range"])}
        for kind in kinds:
            row[f"{kind}: mean"] = float(g.loc[g["kind"] == kind, value].astype(float).mean())
        row["all: mean"] = float(g[value].astype(float).mean())
        row["solver failures"] = int(g["solver_failures"].fillna(0).sum())
        rows.append(row)
    table = pd.DataFrame(rows).set_index("point")
    for col in [f"{k}: mean" for k in kinds] + ["all: mean"]:
        table[col.replace(": mean", ": change")] = table[col] - table.loc[BASE_LABEL, col]
    return table
