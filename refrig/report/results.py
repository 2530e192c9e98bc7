"""Results against the paper: Table 2 side by side, saturation episodes, steady-state errors.

The functions here turn closed-loop records (the DataFrames of :func:`refrig.benchmark.runner.run_closed_loop`:
columns ``t, r1, r2, y1, y2, u1, u2, ...``) into the statements the Results chapter makes, so that
every number of the chapter is computed and unit-tested.
"""

from __future__ import annotations

__all__ = [
    "TABLE2_KEYS",
    "Episode",
    "published_table2",
    "saturated_in_segment",
    "saturation_episodes",
    "saturation_lines",
    "saturation_summary",
    "step_response",
    "table2_beside",
    "table2_side_by_side",
]

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from refrig import published
from refrig.plant.signals import U_MAX, U_MIN

#: Entries of the paper's Table 2, in its order (keys of this project's index tables).
TABLE2_KEYS = tuple(row.key for row in published.TABLE2)


def published_table2() -> pd.DataFrame:
    """The paper's Table 2 (RMPC against C1 and C2), from :func:`refrig.published.table2`.

    Returns a DataFrame indexed by this project's keys with columns ``label`` (the paper's row
    label), ``vs_c1``, ``vs_c2`` and ``source``.
    """
    return published.table2()


def table2_side_by_side(ours: pd.DataFrame, published: pd.DataFrame | None = None) -> pd.DataFrame:
    """Our relative entries beside the published ones, with the differences.

    Parameters
    ----------
    ours : pandas.DataFrame
        Relative table of the controller under test (rows ``RIAE1`` .. ``J``, columns ``c1``,
        ``c2``), as :func:`refrig.benchmark.indices.relative_table` returns it.
    published : pandas.DataFrame, optional
        Default: :func:`published_table2`.
    """
    published = published_table2() if published is None else published
    _check_relative_table(ours, "ours")
    out = pd.DataFrame(index=list(TABLE2_KEYS))
    out["paper label"] = published.loc[list(TABLE2_KEYS), "label"].to_numpy()
    for ref in ("c1", "c2"):
        out[f"ours vs {ref.upper()}"] = ours.loc[list(TABLE2_KEYS), ref].to_numpy(dtype=float)
        out[f"paper vs {ref.upper()}"] = published.loc[list(TABLE2_KEYS), f"vs_{ref}"].to_numpy(
            dtype=float)
        out[f"difference vs {ref.upper()}"] = out[f"ours vs {ref.upper()}"] - out[f"paper vs {ref.upper()}"]
    return out


def table2_beside(sets: Mapping[str, pd.DataFrame],
                  published: pd.DataFrame | None = None) -> pd.DataFrame:
    """The relative entries of several controllers or parameter sets beside the published ones.

    Parameters
    ----------
    sets : mapping of str to pandas.DataFrame
        For each name, a relative table (rows ``RIAE1`` .. ``J``, columns ``c1``, ``c2``), as
        :func:`refrig.benchmark.indices.relative_table` returns it.
    published : pandas.DataFrame, optional
        Default: :func:`published_table2`.

    Returns
    -------
    pandas.DataFrame
        Indexed by :data:`TABLE2_KEYS`: ``paper label``, then ``<name> vs C1`` and
        ``<name> vs C2`` for each set in the given order, then ``published vs C1`` and
        ``published vs C2``.
    """
    if not sets:
        raise ValueError("sets: give at least one relative table")
    published = published_table2() if published is None else published
    keys = list(TABLE2_KEYS)
    out = pd.DataFrame(index=keys)
    out["paper label"] = published.loc[keys, "label"].to_numpy()
    for name, table in sets.items():
        _check_relative_table(table, name)
        for ref in ("c1", "c2"):
            out[f"{name} vs {ref.upper()}"] = table.loc[keys, ref].to_numpy(dtype=float)
    for ref in ("c1", "c2"):
        out[f"published vs {ref.upper()}"] = published.loc[keys, f"vs_{ref}"].to_numpy(dtype=float)
    return out


def _check_relative_table(table: pd.DataFrame, name: str) -> None:
    missing = [k for k in TABLE2_KEYS if k not in table.index]
    if missing or not {"c1", "c2"} <= set(table.columns):
        raise ValueError(f"{name}: the table needs rows {list(TABLE2_KEYS)} and columns c1, c2; "
                         f"missing rows {missing}, columns {list(table.columns)}")


@dataclass(frozen=True)
class Episode:
    """A maximal run of consecutive samples with an input at one of its limits."""

    input: str
    limit: str  # "lower" or "upper"
    start_s: float
    end_s: float  # time of the last sample at the limit

    def length_s(self, Ts_s: float) -> float:
        """Length, counting each sample as one sampling period (end - start + Ts)."""
        return self.end_s - self.start_s + Ts_s


def saturation_episodes(run: pd.DataFrame, tol: float = 1e-6, after_s: float = -np.inf
                        ) -> list[Episode]:
    """Episodes in which an applied input sits at a limit (within ``tol`` of it).

    ``u1`` is the valve opening (limits 10 and 100 %), ``u2`` the compressor speed (30 and
    50 Hz). Only samples with ``t >= after_s`` count. Episodes are sorted by start time.
    """
    t = run["t"].to_numpy(dtype=float)
    keep = t >= after_s
    episodes = []
    for j, col in enumerate(("u1", "u2")):
        u = run[col].to_numpy(dtype=float)
        for name, bound in (("lower", U_MIN[j]), ("upper", U_MAX[j])):
            at = keep & (np.abs(u - bound) <= tol)
            k = 0
            while k < len(at):
                if at[k]:
                    k0 = k
                    while k + 1 < len(at) and at[k + 1]:
                        k += 1
                    episodes.append(Episode(col, name, float(t[k0]), float(t[k])))
                k += 1
    return sorted(episodes, key=lambda e: (e.start_s, e.input))


def saturation_summary(runs: dict[str, pd.DataFrame], Ts_s: float) -> pd.DataFrame:
    """Per controller and input: samples at a limit, first time, and the longest episode."""
    rows = []
    for name, run in runs.items():
        eps = saturation_episodes(run)
        for col, label in (("u1", "Av"), ("u2", "N")):
            mine = [e for e in eps if e.input == col]
            longest = max(mine, key=lambda e: e.length_s(Ts_s), default=None)
            rows.append({
                "controller": name, "input": label,
                "time at a limit (s)": sum(e.length_s(Ts_s) for e in mine),
                "episodes": len(mine),
                "first at a limit (s)": mine[0].start_s if mine else np.nan,
                "longest episode (s)": longest.length_s(Ts_s) if longest else 0.0,
                "longest from (s)": longest.start_s if longest else np.nan,
                "limit of the longest": longest.limit if longest else "",
            })
    return pd.DataFrame(rows).set_index(["controller", "input"])


def saturation_lines(runs: Mapping[str, pd.DataFrame], Ts_s: float, duration_s: float
                     ) -> list[str]:
    """One Markdown bullet per run: how long the compressor speed (``u2``) sat at a limit, and
    its first episode.

    Examples
    --------
    >>> run = pd.DataFrame({"t": [0.0, 1.0, 2.0, 3.0], "u1": 50.0, "u2": [40.0, 50.0, 50.0, 45.0]})
    >>> saturation_lines({"c2": run}, 1.0, 4.0)
    ['- C2: N at a limit for 2 s of 4 s, first at t = 1 s (upper limit, 50 Hz).']
    """
    lines = []
    for name, run in runs.items():
        n_eps = [e for e in saturation_episodes(run) if e.input == "u2"]
        total = sum(e.length_s(Ts_s) for e in n_eps)
        first = n_eps[0] if n_eps else None
        lines.append(
            f"- {name.upper()}: N at a limit for {total:.0f} s of {duration_s:.0f} s"
            + (f", first at t = {first.start_s:.0f} s ({first.limit} limit, "
               f"{U_MAX[1] if first.limit == 'upper' else U_MIN[1]:.0f} Hz)" if first else "")
            + ".")
    return lines


def saturated_in_segment(runs: Mapping[str, pd.DataFrame], t_start_s: float, t_end_s: float
                         ) -> dict[str, bool]:
    """Per run: whether the compressor speed sits at a limit at some time in
    ``[t_start_s, t_end_s)``.

    Examples
    --------
    >>> run = pd.DataFrame({"t": [0.0, 1.0, 2.0, 3.0], "u1": 50.0, "u2": [40.0, 50.0, 50.0, 45.0]})
    >>> saturated_in_segment({"c2": run}, 2.0, 3.0), saturated_in_segment({"c2": run}, 3.0, 4.0)
    ({'c2': True}, {'c2': False})
    """
    return {name: any(e.input == "u2" and e.start_s < t_end_s and e.end_s >= t_start_s
                      for e in saturation_episodes(run))
            for name, run in runs.items()}


def step_response(run: pd.DataFrame, t0_s: float, output: int = 2, band: float = 0.1,
                  window_s: float = 60.0) -> dict:
    """How an output answers a step of its reference at ``t0_s``: the step, the swing, the settling.

    Parameters
    ----------
    run : pandas.DataFrame
        A recorded run (columns ``t``, ``r1``, ``r2``, ``y1``, ``y2``).
    t0_s : float
        Time of the step (s): the first sample with the new reference.
    output : int
        1 or 2 (°C or K).
    band : float
        Half-width of the band around the reference that counts as settled (°C or K).
    window_s : float
        Length of the window after the step that is examined (s).

    Returns
    -------
    dict
        ``step`` (the reference's change), ``y_min`` and ``y_max`` (the output's range from the
        first sample it reaches the new reference to the end of the window: its swing around
        it; NaN if it never reaches it), ``settle_s`` (time after the step from which it stays
        within ``band`` of the reference to the end of the window; NaN if it never does).

    Raises
    ------
    ValueError
        If ``output`` is not 1 or 2, or no sample is at ``t0_s`` or before it.

    Examples
    --------
    >>> t = np.arange(10.0)
    >>> run = pd.DataFrame({"t": t, "r2": np.where(t >= 2, 1.0, 0.0),
    ...                     "y2": [0, 0, 0.5, 1.2, 0.9, 1.05, 1.0, 1.0, 1.0, 1.0]})
    >>> step_response(run, 2.0, band=0.1)
    {'step': 1.0, 'y_min': 0.9, 'y_max': 1.2, 'settle_s': 2.0}
    """
    if output not in (1, 2):
        raise ValueError(f"output must be 1 or 2, got {output!r}")
    t = run["t"].to_numpy(float)
    r = run[f"r{output}"].to_numpy(float)
    y = run[f"y{output}"].to_numpy(float)
    k0 = int(np.searchsorted(t, t0_s))
    if k0 == 0 or k0 >= len(t):
        raise ValueError(f"t0_s = {t0_s:g} s: the run needs a sample before it and one at it")
    step = float(r[k0] - r[k0 - 1])
    inside = (t >= t0_s) & (t < t0_s + window_s)
    tw, rw, yw = t[inside], r[inside], y[inside]
    reached = np.nonzero(np.sign(step) * (yw - rw) >= 0)[0]
    swing = yw[reached[0]:] if reached.size else np.array([])
    outside = np.nonzero(np.abs(yw - rw) > band)[0]
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] + 1 < len(tw):
        settle = float(tw[outside[-1] + 1] - t0_s)
    else:
        settle = float("nan")
    return {"step": step,
            "y_min": float(swing.min()) if swing.size else float("nan"),
            "y_max": float(swing.max()) if swing.size else float("nan"),
            "settle_s": settle}
