"""Performance indices of a closed-loop run and their combination J (this project's decision,
stated in the book's benchmark chapter).

For output i with the error ``e_i(k) = r_i(t_k) - y_i(t_k)`` at every sample ``k = 0 .. N``:

* ``IAE_i = sum_k |e_i(k)| Ts`` over all samples;
* ``ITAE_i(t_c) = sum_k (t_k - t_c) |e_i(k)| Ts`` over the samples with
  ``t_c <= t_k <= t_c + window`` (window = 150 s in the project's scenario);
* ``IAVU_j = sum_{k>=1} |u_j(k) - u_j(k-1)|`` for input j, in its own unit (% and Hz).

A relative index is the value of the controller under test divided by the value of the reference
controller on the same plant and scenario. ``J = sum_k w_k R_k / sum_k w_k`` over the relative
entries with ``w = 1`` for each RIAE, ``0.75`` for each RITAE and ``0.25`` for each RIAVU. These
weights are this project's (the official ones are unknown); they reproduce the paper's own J from
the paper's own entries to within 0.015.

The indices of a run are computed from its recorded table (a DataFrame with columns ``t, r1, r2,
y1, y2, u1, u2``), so that anyone can recompute them from a CSV file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from refrig.benchmark.scenario import Scenario

__all__ = [
    "OUTPUT_COLUMNS",
    "WEIGHTS",
    "combined_index",
    "iae",
    "iavu",
    "in_window",
    "itae",
    "output_columns",
    "ratio",
    "raw_indices",
    "relative_indices",
    "relative_table",
    "weight_of",
]

#: Weight of each kind of relative entry in J (this project's choice; the book's benchmark chapter).
WEIGHTS = {"RIAE": 1.0, "RITAE": 0.75, "RIAVU": 0.25}

#: The output columns of a record the indices read: ``"measured"`` the outputs the controller saw
#: (noisy under measurement noise), ``"true"`` the plant's outputs (:mod:`refrig.benchmark.runner`).
OUTPUT_COLUMNS = {"measured": ("y1", "y2"), "true": ("y1_true", "y2_true")}

# A sample belongs to an ITAE window if t_c <= t_k <= t_c + window up to this absolute
# tolerance (s): the recorded times are k * Ts in floating point, possibly read back from text.
_WINDOW_ATOL_S = 1e-9


def iae(e: np.ndarray, Ts_s: float) -> float:
    """Integral of the absolute error, ``sum |e(k)| Ts``.

    Parameters
    ----------
    e : array_like
        Error at every sample (output unit).
    Ts_s : float
        Sampling period, s.

    Returns
    -------
    float
        IAE in output unit times seconds.
    """
    return float(np.sum(np.abs(np.asarray(e, dtype=float))) * Ts_s)


def in_window(t_s: np.ndarray, t_c_s: float, window_s: float) -> np.ndarray:
    """Which samples belong to the ITAE window ``[t_c, t_c + window]`` (boolean array),
    up to a nanosecond: recorded times are ``k * Ts`` in floating point, possibly read back
    from text."""
    t = np.asarray(t_s, dtype=float)
    return (t >= t_c_s - _WINDOW_ATOL_S) & (t <= t_c_s + window_s + _WINDOW_ATOL_S)


def itae(t_s: np.ndarray, e: np.ndarray, t_c_s: float, window_s: float, Ts_s: float) -> float:
    """Integral of the time-weighted absolute error over one window.

    ``sum (t_k - t_c) |e(k)| Ts`` over the samples with ``t_c <= t_k <= t_c + window_s``.

    Parameters
    ----------
    t_s : array_like
        Sample times, s.
    e : array_like
        Error at those samples (output unit).
    t_c_s : float
        Start of the window (the time of the event the window looks at), s.
    window_s : float
        Window length, s.
    Ts_s : float
        Sampling period, s.

    Returns
    -------
    float
        ITAE in output unit times seconds squared.
    """
    t = np.asarray(t_s, dtype=float)
    e = np.asarray(e, dtype=float)
    inside = in_window(t, t_c_s, window_s)
    return float(np.sum((t[inside] - t_c_s) * np.abs(e[inside])) * Ts_s)


def iavu(u: np.ndarray) -> float:
    """Integral of the absolute variation of an input, ``sum_{k>=1} |u(k) - u(k-1)|``.

    Parameters
    ----------
    u : array_like
        The input applied at every sample (its own unit).

    Returns
    -------
    float
        IAVU in the input's unit.
    """
    return float(np.sum(np.abs(np.diff(np.asarray(u, dtype=float)))))


def output_columns(outputs: str | tuple[str, str]) -> tuple[str, str]:
    """The two columns read as y1 and y2: ``"measured"``, ``"true"`` (:data:`OUTPUT_COLUMNS`)
    or a pair of column names.

    Raises
    ------
    ValueError
        If ``outputs`` is another name, or not a pair of names.
    """
    if isinstance(outputs, str):
        if outputs not in OUTPUT_COLUMNS:
            raise ValueError(f"outputs = {outputs!r}: expected one of "
                             f"{', '.join(map(repr, OUTPUT_COLUMNS))} or two column names")
        return OUTPUT_COLUMNS[outputs]
    pair = tuple(outputs)
    if len(pair) != 2 or not all(isinstance(c, str) for c in pair):
        raise ValueError(f"outputs = {outputs!r}: expected one of "
                         f"{', '.join(map(repr, OUTPUT_COLUMNS))} or two column names")
    return pair


def raw_indices(
    run: pd.DataFrame, scenario: Scenario, outputs: str | tuple[str, str] = "measured"
) -> dict[str, float]:
    """The raw indices of one run.

    Parameters
    ----------
    run : pandas.DataFrame
        The recorded run, with columns ``t`` (s), ``r1``, ``r2``, ``u1``, ``u2`` and the output
        columns named in ``outputs``, one row per sample.
    scenario : Scenario
        Gives ``Ts_s``, the ITAE windows and their length.
    outputs : {"measured", "true"} or tuple of str
        The columns used as y1 and y2 (:func:`output_columns`): ``"measured"`` by default
        (``y1, y2``, what the controller saw, the definition of the book's benchmark chapter);
        ``"true"`` for the plant's outputs ``y1_true, y2_true``, the ones the indices under
        measurement noise are read on (:mod:`refrig.benchmark.noise` says why); or two column
        names. Without noise both give the same indices.

    Returns
    -------
    dict
        ``IAE1, IAE2``, one ``ITAE..`` entry per window (names of
        :meth:`refrig.benchmark.scenario.Scenario.ritae_keys`), ``IAVU1, IAVU2``, in this order.

    Raises
    ------
    ValueError
        If a column is missing or holds a non-finite value, or the times are not the
        scenario's samples.
    """
    outputs = output_columns(outputs)
    needed = ("t", "r1", "r2", *outputs, "u1", "u2")
    missing = [c for c in needed if c not in run.columns]
    if missing:
        raise ValueError(f"run table lacks column(s) {', '.join(missing)} (needs {needed})")
    cols = {c: run[c].to_numpy(dtype=float) for c in needed}
    for c, x in cols.items():
        if not np.all(np.isfinite(x)):
            raise ValueError(f"column {c} of the run holds non-finite values")
    t = cols["t"]
    if len(t) != scenario.n_steps + 1 or not np.allclose(t, scenario.t, rtol=0, atol=1e-6):
        raise ValueError(
            f"run times do not match the scenario {scenario.name!r}: expected "
            f"{scenario.n_steps + 1} samples t_k = k * {scenario.Ts_s:g} s, got {len(t)} rows"
        )
    e = [cols["r1"] - cols[outputs[0]], cols["r2"] - cols[outputs[1]]]
    Ts = scenario.Ts_s
    out = {"IAE1": iae(e[0], Ts), "IAE2": iae(e[1], Ts)}
    for key, w in zip(scenario.ritae_keys(), scenario.ritae, strict=True):
        out[key] = itae(t, e[w.output - 1], w.t_c_s, scenario.ritae_window_s, Ts)
    out["IAVU1"] = iavu(cols["u1"])
    out["IAVU2"] = iavu(cols["u2"])
    return out


def ratio(test: float, reference: float) -> float:
    """``test / reference``, with ``0 / 0 = 1`` (equal, both perfect) and ``x / 0 = inf``.

    A zero reference index happens, for example, for the IAVU of an open-loop reference; the
    convention keeps "a controller against itself gives exactly 1" true there too.
    """
    if reference == 0.0:
        return 1.0 if test == 0.0 else math.inf
    return test / reference


def relative_indices(test: Mapping[str, float], reference: Mapping[str, float]) -> dict:
    """The relative indices of a run against a reference run, and J.

    Parameters
    ----------
    test, reference : mapping
        Raw indices (as :func:`raw_indices` returns) of the controller under test and of the
        reference controller, with the same keys.

    Returns
    -------
    dict
        ``R`` + every raw key (``RIAE1``, ..., ``RITAE2_540``, ..., ``RIAVU2``) and ``J``.

    Raises
    ------
    ValueError
        If the two sets of keys differ.
    """
    if list(test) != list(reference):
        raise ValueError(
            f"the runs have different indices: {list(test)} against {list(reference)} "
            "(were they run on the same scenario?)"
        )
    rel = {f"R{key}": ratio(test[key], reference[key]) for key in test}
    rel["J"] = combined_index(rel)
    return rel


def weight_of(key: str) -> float:
    """Weight in J of a relative entry, from its name (``RIAE..``, ``RITAE..``, ``RIAVU..``)."""
    # Longest kind first, so that a shorter name that is a prefix of a longer one cannot
    # shadow it.
    for kind in sorted(WEIGHTS, key=len, reverse=True):
        if key.startswith(kind):
            return WEIGHTS[kind]
    raise ValueError(f"{key!r} is not a relative index (expected RIAE.., RITAE.. or RIAVU..)")


def combined_index(relative: Mapping[str, float]) -> float:
    """J, the weighted mean of the relative entries (the book's benchmark chapter).

    Parameters
    ----------
    relative : mapping
        Relative entries by name; a ``J`` key, if present, is ignored.

    Returns
    -------
    float
        ``sum w_k R_k / sum w_k``.
    """
    items = [(k, v) for k, v in relative.items() if k != "J"]
    if not items:
        raise ValueError("no relative entries to combine")
    weights = np.array([weight_of(k) for k, _ in items])
    values = np.array([v for _, v in items], dtype=float)
    return float(np.sum(weights * values) / np.sum(weights))


def relative_table(
    test_run: pd.DataFrame,
    reference_runs: Mapping[str, pd.DataFrame],
    scenario: Scenario,
    outputs: str | tuple[str, str] = "measured",
) -> pd.DataFrame:
    """The table of relative entries and J of a run against one or more reference runs.

    Parameters
    ----------
    test_run : pandas.DataFrame
        The run of the controller under test.
    reference_runs : mapping of str to pandas.DataFrame
        Runs of the reference controllers, by name (e.g. ``{"c1": ..., "c2": ...}``).
    scenario : Scenario
        The scenario of all runs.
    outputs : {"measured", "true"} or tuple of str
        Output columns used (see :func:`raw_indices`).

    Returns
    -------
    pandas.DataFrame
        One row per entry (``RIAE1`` .. ``RIAVU2``, ``J``), one column per reference.

    Examples
    --------
    C2 against C1 on the first 250 s of pid2018 (one ITAE window, of output 1):

    >>> from refrig.benchmark.baselines import make_c1, make_c2
    >>> from refrig.benchmark.indices import relative_table
    >>> from refrig.benchmark.runner import run_closed_loop
    >>> from refrig.benchmark.scenario import load_scenario
    >>> short = load_scenario("pid2018").head(250.0)
    >>> c1, c2 = (run_closed_loop(make(), short).data for make in (make_c1, make_c2))
    >>> table = relative_table(c2, {"c1": c1}, short)
    >>> list(table.index)
    ['RIAE1', 'RIAE2', 'RITAE1', 'RIAVU1', 'RIAVU2', 'J']
    >>> bool(table.loc["J", "c1"] > 0)
    True
    >>> bool((relative_table(c1, {"c1": c1}, short) == 1).all().all())  # C1 against itself
    True
    """
    test = raw_indices(test_run, scenario, outputs)
    columns = {
        name: relative_indices(test, raw_indices(run, scenario, outputs))
        for name, run in reference_runs.items()
    }
    return pd.DataFrame(columns)
