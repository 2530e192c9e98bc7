"""The paper's tuning guidelines for the RMPC with conditional integral, made executable.

The paper (section "Guidelines for Tuning") tunes its controller by hand:

1. ``W_y`` and ``K_I`` start at 1 on both diagonal entries and are moved, by trial, in the
   direction that lowers the overall index J;
2. ``N_u`` is lowered as long as the results do not suffer, to save computing time;
3. ``e_th`` is "the maximum error between references and each output after early settlement
   of the system upon each disturbance or change in reference".

This module does each step from closed-loop runs (:mod:`refrig.benchmark.sweeps`, in parallel and
cached) and combines them in :func:`guideline_tune` (not to be confused with the Optuna search of
``refrig tune``, :mod:`refrig.tuning.search`):

* :func:`grid` evaluates J against C1 and C2 over a grid of the two diagonal entries of
  ``W_y`` or of ``K_I``; :func:`directions` gives, from the grid, the direction that lowers
  J at the identity, :func:`best_cell` the grid's best point and :func:`walk` the paper's
  trial and error from there;
* :func:`nu_sweep` and :func:`lowest_nu_holding` lower ``N_u`` while J holds, with the
  median solve time per step of each ``N_u`` (:func:`replay_solve_times` times the solves
  again in one quiet process, away from the parallel sweep's contention);
* :func:`e_th_from_trajectories` measures ``e_th`` on a recorded run (the definition of
  "early settling" is in its docstring);
* :func:`sensitivity` gives J against ``N_p`` and against a scaling of the observer poles.

The objective is J against C2 by default (``objective="J_c2"``): the paper's stronger
baseline. Both J are always reported. The C1 and C2 reference runs are made once per
:class:`Study` and reused for every J.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.benchmark.indices import relative_indices
from refrig.benchmark.sweeps import DEFAULT_PLANT, RunOutcome, RunSpec, run_many
from refrig.published import PAPER_CONTROLLER

__all__ = [
    "GUIDELINE_SETTINGS",
    "OBJECTIVES",
    "PAPER_PARAMS",
    "SETTLE_S",
    "START_PARAMS",
    "Study",
    "TuningResult",
    "best_cell",
    "controllable_outputs",
    "directions",
    "e_th_from_trajectories",
    "grid",
    "guideline_tune",
    "heat_table",
    "j_values",
    "lowest_nu_holding",
    "nu_sweep",
    "replay_solve_times",
    "sensitivity",
    "settled_errors",
    "walk",
]

#: The paper's parameters (:data:`refrig.published.PAPER_CONTROLLER`), with this project's N_u.
PAPER_PARAMS = {
    "W_y": PAPER_CONTROLLER.W_y, "K_I": PAPER_CONTROLLER.K_I, "e_th": PAPER_CONTROLLER.e_th,
    "N_p_s": PAPER_CONTROLLER.N_p_s, "N_u": 10, "observer_poles": PAPER_CONTROLLER.observer_poles,
}

#: The settings :func:`guideline_tune` runs with in the tuning chapter (and for the optimized tuning's
#: comparison): grids of factors of 2 around the identity the paper starts from, N_u from 10
#: down, "early settling" 60 s after each event, N_u lowered while J stays within 2 %.
GUIDELINE_SETTINGS = {
    "W_y_values": (0.25, 0.5, 1.0, 2.0, 4.0),
    "K_I_values": (0.125, 0.25, 0.5, 1.0, 2.0),
    "N_u_values": (10, 7, 5, 4, 3, 2, 1),
    "N_p_values": (5.0, 7.5, 10.0, 15.0, 20.0),
    "pole_factors": (0.25, 0.5, 1.0, 2.0, 4.0),
    "settle_s": 60.0,
    "nu_tol": 0.02,
}

#: Where the paper's procedure starts: W_y and K_I at the identity, the rest as the paper.
START_PARAMS = {**PAPER_PARAMS, "W_y": (1.0, 1.0), "K_I": (1.0, 1.0)}

#: The objectives a study can minimise.
OBJECTIVES = ("J_c1", "J_c2")

#: Default "early settling" time after an event, s (see :func:`e_th_from_trajectories`).
SETTLE_S = 60.0

# Two J closer than this (relative) are a tie; ties go to the point nearer the identity, so
# that the choice is deterministic and does not move without a reason.
_TIE_RTOL = 1e-9


# --- the study: runs against the references -------------------------------------------------


@dataclass
class Study:
    """Runs of RMPC variants on one scenario and plant, with J against C1 and C2.

    Parameters
    ----------
    scenario : str
        Scenario name or path.
    plant : str
        ``module:attribute`` of the plant factory.
    executor : concurrent.futures.Executor, optional
        Passed to :func:`refrig.benchmark.sweeps.run_many` (default there: a process pool per call; a
        :class:`refrig.benchmark.sweeps.LazyProcessPool` reuses one across calls).
    cache_dir : path, optional
        Cache folder (default :func:`refrig.benchmark.sweeps.default_cache_dir`).
    cache : bool
        Use the cache.
    progress : bool
        Progress bars.
    objective : {'J_c1', 'J_c2'}
        What :func:`guideline_tune` minimises.
    fixed : mapping
        RMPC keyword arguments added to every run (e.g. ``keep_predictions=False``).
    """

    scenario: str = "pid2018"
    plant: str = DEFAULT_PLANT
    executor: Executor | None = None
    cache_dir: str | Path | None = None
    cache: bool = True
    progress: bool = True
    objective: str = "J_c2"
    fixed: Mapping = field(default_factory=lambda: {"keep_predictions": False})
    _references: dict | None = field(default=None, init=False, repr=False)

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")

    def spec(self, params: Mapping) -> RunSpec:
        """The RMPC run spec of a parameter set (with :attr:`fixed`)."""
        return RunSpec.make("rmpc", scenario=self.scenario, plant=self.plant,
                            **{**self.fixed, **params})

    def run(self, specs: Sequence[RunSpec], desc: str = "runs") -> list[RunOutcome]:
        """:func:`refrig.benchmark.sweeps.run_many` with this study's executor, cache and progress."""
        return run_many(specs, executor=self.executor, cache_dir=self.cache_dir,
                        cache=self.cache, progress=self.progress, desc=desc)

    def references(self) -> dict[str, dict]:
        """Raw indices of the C1 and C2 runs (made once, then kept).

        Raises
        ------
        RuntimeError
            If a reference run fails (no J can be computed without it).
        """
        if self._references is None:
            specs = [RunSpec.make(k, scenario=self.scenario, plant=self.plant)
                     for k in ("c1", "c2")]
            out = self.run(specs, desc="C1, C2")
            bad = [o for o in out if not o.ok]
            if bad:
                raise RuntimeError(f"reference run {bad[0].spec.controller} failed: "
                                   f"{bad[0].error}")
            self._references = {o.spec.controller: o.indices for o in out}
        return self._references

    def evaluate(self, param_sets: Sequence[Mapping], desc: str = "runs"
                 ) -> tuple[pd.DataFrame, list[RunOutcome]]:
        """Run parameter sets; one row each with J against C1 and C2.

        Returns
        -------
        (table, outcomes)
            ``table`` has the parameters of each set, ``ok``, ``error``, ``J_c1``, ``J_c2``
            (NaN for a failed run), the RMPC's ``median_solve_time_s``,
            ``median_step_time_s`` and ``solver_failures``; ``outcomes`` the runs, in order.
        """
        refs = self.references()
        outcomes = self.run([self.spec(p) for p in param_sets], desc=desc)
        rows = []
        for params, o in zip(param_sets, outcomes, strict=True):
            rows.append({**params, **j_values(o, refs), "ok": o.ok, "error": o.error,
                         "median_solve_time_s": o.stats.get("median_solve_time_s", math.nan),
                         "median_step_time_s": o.stats.get("median_step_time_s", math.nan),
                         "solver_failures": o.stats.get("failures", math.nan)})
        return pd.DataFrame(rows), outcomes


def j_values(outcome: RunOutcome, references: Mapping[str, Mapping]) -> dict[str, float]:
    """``J_c1`` and ``J_c2`` of a run (NaN if it failed)."""
    if not outcome.ok:
        return {f"J_{k}": math.nan for k in references}
    return {f"J_{k}": relative_indices(outcome.indices, ref)["J"]
            for k, ref in references.items()}


# --- (1) grids of W_y and K_I ---------------------------------------------------------------


def grid(study: Study, name: str, values: Sequence[float], base: Mapping,
         desc: str | None = None) -> pd.DataFrame:
    """J over a grid of the two diagonal entries of ``W_y`` or ``K_I``.

    Parameters
    ----------
    study : Study
    name : {'W_y', 'K_I'}
        The matrix whose diagonal is varied.
    values : sequence of float
        Values of each diagonal entry; the grid is their Cartesian square.
    base : mapping
        The other parameters.

    Returns
    -------
    pandas.DataFrame
        Tidy: one row per grid point with ``<name>_1``, ``<name>_2``, ``J_c1``, ``J_c2``,
        ``ok``, ``error`` and the timing columns of :meth:`Study.evaluate`.
    """
    if name not in ("W_y", "K_I"):
        raise ValueError(f"name must be 'W_y' or 'K_I', got {name!r}")
    values = [float(v) for v in values]
    if not values or any(not (math.isfinite(v) and v >= 0) for v in values):
        raise ValueError(f"{name} grid values must be finite and >= 0, got {values}")
    points = [{**base, name: (a, b)} for a, b in itertools.product(values, values)]
    table, _ = study.evaluate(points, desc=desc or f"{name} grid")
    table.insert(0, f"{name}_1", [p[name][0] for p in points])
    table.insert(1, f"{name}_2", [p[name][1] for p in points])
    return table.drop(columns=[name])


def heat_table(table: pd.DataFrame, name: str, value: str = "J_c2") -> pd.DataFrame:
    """The grid as a matrix: rows ``<name>_1``, columns ``<name>_2``, cells ``value``."""
    return table.pivot(index=f"{name}_1", columns=f"{name}_2", values=value)


def _distance_from_identity(row: pd.Series, name: str) -> float:
    return abs(math.log(row[f"{name}_1"] or 1e-300)) + abs(math.log(row[f"{name}_2"] or 1e-300))


def best_cell(table: pd.DataFrame, name: str, objective: str = "J_c2") -> pd.Series:
    """The grid point with the lowest objective; ties (relative 1e-9) go to the point nearest
    the identity in log distance, then to the first in the table.

    Raises
    ------
    ValueError
        If no run of the grid completed.
    """
    ok = table[table["ok"] & np.isfinite(table[objective])]
    if ok.empty:
        raise ValueError(f"no run of the {name} grid completed")
    j_min = ok[objective].min()
    ties = ok[ok[objective] <= j_min + abs(j_min) * _TIE_RTOL]
    dist = ties.apply(_distance_from_identity, axis=1, name=name)
    return ties.loc[dist.idxmin()]


def directions(table: pd.DataFrame, name: str, at=(1.0, 1.0), objective: str = "J_c2"
               ) -> pd.DataFrame:
    """The direction that lowers J from ``at``, entry by entry, read off the grid.

    For each diagonal entry, J at ``at`` is compared with J at the grid's next value below and
    above on that entry's axis (the other entry held). One-sided differences rather than a
    central gradient: J is not smooth in these knobs, and at a kink or a minimum a central
    difference points somewhere meaningless.

    Returns
    -------
    pandas.DataFrame
        One row per entry: ``entry``, ``at``, ``down`` and ``up`` (the neighbouring values),
        ``J``, ``J down``, ``J up`` and ``lower J by`` (``'lowering it'``, ``'raising it'`` or
        ``'neither'``: both neighbours are no better).
    """
    c = (f"{name}_1", f"{name}_2")

    def j_at(a, b):
        row = table[np.isclose(table[c[0]], a) & np.isclose(table[c[1]], b)]
        if row.empty or not bool(row["ok"].iloc[0]):
            return math.nan
        return float(row[objective].iloc[0])

    j0 = j_at(*at)
    if not math.isfinite(j0):
        raise ValueError(f"the grid has no completed run at {name} = {at}")
    rows = []
    for axis in (0, 1):
        v = np.sort(table[c[axis]].unique())
        below, above = v[v < at[axis] - 1e-12], v[v > at[axis] + 1e-12]
        down = float(below.max()) if below.size else math.nan
        up = float(above.min()) if above.size else math.nan

        def moved(x, axis=axis):
            if not math.isfinite(x):
                return math.nan
            return j_at(x, at[1]) if axis == 0 else j_at(at[0], x)

        j_down, j_up = moved(down), moved(up)
        best = min((j for j in (j_down, j_up) if math.isfinite(j)), default=math.inf)
        verdict = "neither" if not best < j0 else (
            "lowering it" if best == j_down else "raising it")
        rows.append({"entry": c[axis], "at": at[axis], "down": down, "up": up, "J": j0,
                     "J down": j_down, "J up": j_up, "lower J by": verdict})
    return pd.DataFrame(rows)


def walk(study: Study, name: str, params: Mapping, factor: float = 2.0, max_steps: int = 4,
         ) -> tuple[tuple[float, float], pd.DataFrame]:
    """The paper's "trial and error in the direction that lowers J", entry by entry.

    From ``params[name]``, for each diagonal entry in turn: try it multiplied and divided by
    ``factor`` (both runs at once), move to the better one if it lowers the objective and keep
    going that way while J goes down, at most ``max_steps`` moves per entry.

    Returns
    -------
    (values, trials)
        The diagonal reached and every trial (``entry``, ``value``, ``J_c1``, ``J_c2``,
        ``accepted``).
    """
    if not (factor > 1):
        raise ValueError(f"factor must be > 1, got {factor}")
    objective = study.objective
    current = [float(x) for x in params[name]]
    row, _ = _one(study, params, f"{name} walk")
    j_best = float(row[objective])
    trials = []
    for axis in (0, 1):
        direction = None
        for _ in range(max_steps):
            options = [factor, 1 / factor] if direction is None else [direction]
            cands = []
            for f in options:
                d = list(current)
                d[axis] *= f
                cands.append((f, tuple(d)))
            table, _ = study.evaluate([{**params, name: d} for _, d in cands],
                                      desc=f"{name} walk")
            js = table[objective].to_numpy(dtype=float)
            i = int(np.nanargmin(js)) if np.any(np.isfinite(js)) else None
            for k, (_, d) in enumerate(cands):
                trials.append({"entry": f"{name}_{axis + 1}", "value": d[axis],
                               "J_c1": table["J_c1"].iloc[k], "J_c2": table["J_c2"].iloc[k],
                               "accepted": False})
            if i is None or not js[i] < j_best:
                break
            trials[len(trials) - len(cands) + i]["accepted"] = True
            direction, current, j_best = cands[i][0], list(cands[i][1]), float(js[i])
            params = {**params, name: tuple(current)}
    return tuple(current), pd.DataFrame(trials)


# --- (2) N_u --------------------------------------------------------------------------------


def nu_sweep(study: Study, values: Sequence[int], base: Mapping, replay: bool = True
             ) -> pd.DataFrame:
    """J and the solve time per step for each number of control intervals ``N_u``.

    The table has the in-run ``median_solve_time_s`` (measured while the sweep ran in
    parallel) and, with ``replay``, ``replay_median_solve_time_s`` and
    ``replay_p90_solve_time_s`` from :func:`replay_solve_times`, one value after the other in
    this process.
    """
    values = sorted({int(v) for v in values}, reverse=True)
    if not values or values[-1] < 1:
        raise ValueError(f"N_u values must be integers >= 1, got {values}")
    points = [{**base, "N_u": v} for v in values]
    table, outcomes = study.evaluate(points, desc="N_u sweep")
    if replay:
        scenario = _scenario(study)
        rep = [replay_solve_times({**study.fixed, **p}, o.data, scenario) if o.ok else {}
               for p, o in zip(points, outcomes, strict=True)]
        for key in ("median_solve_time_s", "p90_solve_time_s", "max_input_difference"):
            table[f"replay_{key}"] = [r.get(key, math.nan) for r in rep]
    return table


def replay_solve_times(params: Mapping, run: pd.DataFrame, scenario) -> dict:
    """Time the RMPC's solves again on the measurements of a recorded run of it.

    The RMPC is deterministic, so fed the recorded outputs and references it meets exactly the
    problems of the run; this repeats them in the calling process, one run after another, so
    that the times are not disturbed by the other runs of a parallel sweep.

    Parameters
    ----------
    params : mapping
        The RMPC's keyword arguments (those of the run).
    run : pandas.DataFrame
        The recorded run (``t``, ``r1``, ``r2``, ``y1``, ``y2``, ``y1_true``, ``y2_true``,
        ``u1_cmd``, ``u2_cmd``).
    scenario : refrig.benchmark.scenario.Scenario

    Returns
    -------
    dict
        ``median_solve_time_s``, ``p90_solve_time_s`` and ``max_input_difference``: the
        largest difference between the replayed and the recorded inputs (0 when the replay
        is faithful).
    """
    from refrig.control.rmpc import RMPC

    ctl = RMPC(**dict(params))
    ctl.reset(run[["y1_true", "y2_true"]].iloc[0].to_numpy(dtype=float), scenario.u0.copy(),
              scenario)
    t = run["t"].to_numpy(dtype=float)
    y = run[["y1", "y2"]].to_numpy(dtype=float)
    r = run[["r1", "r2"]].to_numpy(dtype=float)
    u_run = run[["u1_cmd", "u2_cmd"]].to_numpy(dtype=float)
    diff = 0.0
    for k in range(len(t)):
        u = ctl.step(float(t[k]), y[k].copy(), r[k].copy())
        diff = max(diff, float(np.max(np.abs(u - u_run[k]))))
    solves = np.array([h.solve_time_s for h in ctl.history], dtype=float)
    return {"median_solve_time_s": float(np.nanmedian(solves)),
            "p90_solve_time_s": float(np.nanpercentile(solves, 90)),
            "max_input_difference": diff}


def lowest_nu_holding(table: pd.DataFrame, tol: float = 0.02, objective: str = "J_c2") -> int:
    """The paper's rule: lower ``N_u`` from the largest while J stays within ``tol``.

    Starting from the largest ``N_u`` of the sweep, go down one value at a time and stop
    before the first whose J exceeds ``J(largest N_u) (1 + tol)`` (or whose run failed).

    Returns
    -------
    int
        The lowest ``N_u`` reached.
    """
    if not (tol >= 0):
        raise ValueError(f"tol must be >= 0, got {tol}")
    t = table.sort_values("N_u", ascending=False)
    j_ref = float(t[objective].iloc[0])
    if not math.isfinite(j_ref):
        raise ValueError("the run at the largest N_u failed: no reference J")
    chosen = int(t["N_u"].iloc[0])
    for _, row in t.iloc[1:].iterrows():
        if not (row["ok"] and row[objective] <= j_ref * (1 + tol)):
            break
        chosen = int(row["N_u"])
    return chosen


# --- (3) e_th from trajectories -------------------------------------------------------------


def settled_errors(run: pd.DataFrame, scenario, settle_s: float = SETTLE_S,
                   include=None) -> pd.DataFrame:
    """The largest error of each output after the early settling that follows each event.

    The run is cut into the scenario's segments of constant references and disturbances
    (:func:`refrig.plant.analysis.scenario_segments`). Each segment that starts with an event (not
    the one starting at t = 0) is looked at over its *settled part*,
    ``t_event + settle_s <= t < t_next_event`` (the last segment includes the last sample):
    "early settling" is taken as a fixed time ``settle_s`` after the event. A segment shorter
    than ``settle_s`` has no settled part.

    Parameters
    ----------
    run : pandas.DataFrame
        A recorded run (``t``, ``r1``, ``r2``, ``y1``, ``y2``).
    scenario : refrig.benchmark.scenario.Scenario
    settle_s : float
        Early settling time after each event, s (> 0).
    include : array_like of bool (n_segments, 2), optional
        Which (segment, output) pairs count; default all. :func:`controllable_outputs` gives
        the pairs in which the reference can be held at all.

    Returns
    -------
    pandas.DataFrame
        One row per segment: ``from (s)``, ``to (s)``, ``max |e1|``, ``max |e2|`` over the
        settled part (NaN if none) and ``counts1``, ``counts2``.
    """
    from refrig.plant.analysis import scenario_segments

    if not (math.isfinite(settle_s) and settle_s > 0):
        raise ValueError(f"settle_s must be a positive time in s, got {settle_s}")
    segments = scenario_segments(scenario)
    mask = np.ones((len(segments), 2), dtype=bool) if include is None else np.asarray(
        include, dtype=bool)
    if mask.shape != (len(segments), 2):
        raise ValueError(f"include must have shape ({len(segments)}, 2), got {mask.shape}")
    t = run["t"].to_numpy(dtype=float)
    e = np.abs(np.column_stack([run["r1"] - run["y1"], run["r2"] - run["y2"]]))
    atol = 1e-6
    rows = []
    for i, s in enumerate(segments):
        last = i == len(segments) - 1
        part = (t >= s.t_start_s + settle_s - atol) & (
            (t <= s.t_end_s + atol) if last else (t < s.t_end_s - atol))
        has_event = s.t_start_s > 0
        row = {"from (s)": s.t_start_s, "to (s)": s.t_end_s}
        for j in (0, 1):
            ok = has_event and bool(np.any(part)) and bool(mask[i, j])
            row[f"max |e{j + 1}|"] = float(e[part, j].max()) if has_event and part.any() \
                else math.nan
            row[f"counts{j + 1}"] = ok
        rows.append(row)
    return pd.DataFrame(rows)


def e_th_from_trajectories(run: pd.DataFrame, scenario, settle_s: float = SETTLE_S,
                           include=None) -> np.ndarray:
    """The paper's ``e_th`` measured on a run: per output, the largest ``|r - y|`` after the
    early settling that follows each event (see :func:`settled_errors` for the exact window).

    Returns
    -------
    ndarray (2,)
        Thresholds (°C, K).

    Raises
    ------
    ValueError
        If an output has no counted settled part (nothing to measure).
    """
    table = settled_errors(run, scenario, settle_s, include)
    out = np.empty(2)
    for j in (1, 2):
        counted = table[table[f"counts{j}"]]
        if counted.empty:
            raise ValueError(f"output {j} has no settled segment to measure e_th on")
        out[j - 1] = counted[f"max |e{j}|"].max()
    return out


def controllable_outputs(plant, scenario) -> np.ndarray:
    """Which output's reference can be held in each segment of the scenario.

    Output 1 (Tsec_evap_out) and output 2 (TSH) count in a segment whose references have a
    steady state with the inputs inside their limits (:func:`refrig.plant.analysis.reachability`).
    In a segment without one, the error of output 1 after settling is the plant's limit, not
    a steady-state error an integral could remove, so it does not count; output 2 still counts
    if the valve can hold its reference with N at its upper limit
    (:func:`refrig.plant.analysis.saturated_steady_state`).

    Parameters
    ----------
    plant : refrig.plant.model.Plant or refrig.plant.model.PlantSimulator
        The plant model (a simulator is unwrapped to its ``plant``).
    scenario : refrig.benchmark.scenario.Scenario

    Returns
    -------
    ndarray of bool (n_segments, 2)
    """
    from refrig.plant.analysis import reachability, saturated_steady_state, scenario_segments

    plant = getattr(plant, "plant", plant)

    segments = scenario_segments(scenario)
    mask = np.zeros((len(segments), 2), dtype=bool)
    for i, r in enumerate(reachability(plant, segments)):
        if r.reachable:
            mask[i] = True
        else:
            mask[i, 1] = saturated_steady_state(plant, r.segment) is not None
    return mask


# --- (4) sensitivity ------------------------------------------------------------------------


def sensitivity(study: Study, base: Mapping, N_p_values: Sequence[float] = (),
                pole_factors: Sequence[float] = ()) -> pd.DataFrame:
    """J against the prediction horizon and against a scaling of the observer poles.

    Parameters
    ----------
    base : mapping
        The parameters held (with ``observer_poles``, scaled by each factor).
    N_p_values : sequence of float
        Horizons, s.
    pole_factors : sequence of float
        Factors (> 0) multiplying every observer pole (2 = twice as fast).

    Returns
    -------
    pandas.DataFrame
        ``knob`` (``"N_p_s"`` or ``"pole factor"``), ``value``, the parameters, J and timings.
    """
    poles = tuple(float(p) for p in base.get("observer_poles", PAPER_PARAMS["observer_poles"]))
    if any(not (f > 0) for f in pole_factors):
        raise ValueError(f"pole factors must be > 0, got {list(pole_factors)}")
    if any(not (v > 0) for v in N_p_values):
        raise ValueError(f"N_p values must be > 0 s, got {list(N_p_values)}")
    points, knobs = [], []
    for v in N_p_values:
        points.append({**base, "N_p_s": float(v)})
        knobs.append(("N_p_s", float(v)))
    for f in pole_factors:
        points.append({**base, "observer_poles": tuple(f * p for p in poles)})
        knobs.append(("pole factor", float(f)))
    table, _ = study.evaluate(points, desc="sensitivity")
    table.insert(0, "knob", [k for k, _ in knobs])
    table.insert(1, "value", [v for _, v in knobs])
    return table


# --- (f) the procedure ----------------------------------------------------------------------


@dataclass
class TuningResult:
    """What :func:`guideline_tune` found, with every table it was found from.

    Attributes
    ----------
    params : dict
        The parameters found (``W_y``, ``K_I``, ``e_th``, ``N_u``, ``N_p_s``,
        ``observer_poles``).
    J : dict
        ``J_c1`` and ``J_c2`` with them.
    steps : pandas.DataFrame
        One row per step: what it set and J after it.
    tables : dict of DataFrame
        ``W_y grid``, ``K_I grid``, ``W_y walk``, ``K_I walk``, ``N_u sweep``,
        ``e_th start``, ``e_th final`` (:func:`settled_errors`), ``sensitivity``.
    directions : dict of DataFrame
        ``W_y`` and ``K_I``: :func:`directions` at the identity.
    e_th_runs : dict
        The recorded runs (DataFrames) e_th was measured on (``start``, ``final``).
    """

    params: dict
    J: dict
    steps: pd.DataFrame
    tables: dict
    directions: dict
    e_th_runs: dict


def _one(study: Study, params: Mapping, desc: str) -> tuple[pd.Series, RunOutcome]:
    table, outcomes = study.evaluate([params], desc=desc)
    return table.iloc[0], outcomes[0]


def _e_th_step(study: Study, params: Mapping, settle_s, include):
    _, out = _one(study, {**params, "K_I": (0.0, 0.0)}, "e_th run")
    if not out.ok:
        raise RuntimeError(f"the run without integral failed: {out.error}")
    scenario = _scenario(study)
    e_th = tuple(float(x) for x in e_th_from_trajectories(out.data, scenario, settle_s, include))
    return e_th, out.data, settled_errors(out.data, scenario, settle_s, include)


def guideline_tune(study: Study, W_y_values: Sequence[float], K_I_values: Sequence[float],
         N_u_values: Sequence[int], N_p_values: Sequence[float] = (),
         pole_factors: Sequence[float] = (), settle_s: float = SETTLE_S, include=None,
         nu_tol: float = 0.02, walk_factor: float = 2.0, walk_steps: int = 3,
         start: Mapping | None = None, replay: bool = True) -> TuningResult:
    """The paper's guidelines as a procedure.

    1. Start at :data:`START_PARAMS` (``W_y = K_I = I``, the rest as the paper).
    2. ``e_th``: measured (:func:`e_th_from_trajectories`, with ``settle_s`` and ``include``)
       on the start's run *without* the integral (``K_I = 0``): the errors left after early
       settling are those the conditional integral has to remove, so the threshold must let
       them in.
    3. ``W_y``: the grid over ``W_y_values`` at ``K_I = I``; its best cell, then
       :func:`walk` from there (factor ``walk_factor``, at most ``walk_steps`` moves per
       entry).
    4. ``K_I``: the same over ``K_I_values`` at that ``W_y``.
    5. ``N_u``: lowered over ``N_u_values`` while J holds within ``nu_tol``
       (:func:`lowest_nu_holding`).
    6. ``e_th`` again, on the run without the integral at the parameters found; kept if J with
       it is no worse.
    7. The sensitivity of J to ``N_p`` and to the observer poles at the result (reported, not
       tuned: the paper fixes both).

    Both grids must contain 1 (the identity start).
    """
    for name, values in (("W_y", W_y_values), ("K_I", K_I_values)):
        if not any(math.isclose(v, 1.0) for v in values):
            raise ValueError(f"the {name} grid must contain 1 (the procedure starts there)")
    objective = study.objective
    params = dict(START_PARAMS if start is None else start)
    steps = []

    def log(step, row, **changed):
        steps.append({"step": step, "set": ", ".join(f"{k} = {_fmt(v)}"
                                                     for k, v in changed.items()),
                      "J_c1": float(row["J_c1"]), "J_c2": float(row["J_c2"])})

    row, _ = _one(study, params, "start")
    log("start at the identity", row, W_y=params["W_y"], K_I=params["K_I"])

    params["e_th"], run0, table_e0 = _e_th_step(study, params, settle_s, include)
    e_th_runs = {"start": run0}
    row, _ = _one(study, params, "e_th")
    log("e_th from the run without integral", row, e_th=params["e_th"])

    tables, dirs = {}, {}
    for name, values, base in (("W_y", W_y_values, {"K_I": (1.0, 1.0)}), ("K_I", K_I_values, {})):
        g = grid(study, name, values, {**params, **base})
        tables[f"{name} grid"] = g
        dirs[name] = directions(g, name, objective=objective)
        best = best_cell(g, name, objective)
        params = {**params, **base, name: (float(best[f"{name}_1"]), float(best[f"{name}_2"]))}
        log(f"{name}: best cell of the grid", best, **{name: params[name]})
        params[name], trials = walk(study, name, params, walk_factor, walk_steps)
        tables[f"{name} walk"] = trials
        row, _ = _one(study, params, f"{name} walk")
        log(f"{name}: walk from the best cell", row, **{name: params[name]})

    nu = nu_sweep(study, N_u_values, params, replay=replay)
    tables["N_u sweep"] = nu
    params["N_u"] = lowest_nu_holding(nu, nu_tol, objective)
    log(f"N_u: lowest with J within {nu_tol:.0%}", nu[nu["N_u"] == params["N_u"]].iloc[0],
        N_u=params["N_u"])

    e_new, run1, table_e1 = _e_th_step(study, params, settle_s, include)
    e_th_runs["final"] = run1
    current, _ = _one(study, params, "current")
    row_new, _ = _one(study, {**params, "e_th": e_new}, "e_th")
    if row_new["ok"] and row_new[objective] <= current[objective]:
        params["e_th"] = e_new
        log("e_th re-measured at the result: kept", row_new, e_th=e_new)
    else:
        log("e_th re-measured at the result: not kept", current, e_th=e_new)

    final, _ = _one(study, params, "result")
    tables.update({"e_th start": table_e0, "e_th final": table_e1,
                   "sensitivity": sensitivity(study, params, N_p_values, pole_factors)
                   if (len(N_p_values) or len(pole_factors)) else pd.DataFrame()})
    return TuningResult(params=params, J={"J_c1": float(final["J_c1"]),
                                          "J_c2": float(final["J_c2"])},
                        steps=pd.DataFrame(steps), tables=tables, directions=dirs,
                        e_th_runs=e_th_runs)


def _scenario(study: Study):
    from refrig.benchmark.scenario import load_scenario

    return load_scenario(study.scenario)


def _fmt(v) -> str:
    if isinstance(v, tuple):
        return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
    return f"{v:.4g}" if isinstance(v, float) else str(v)
