"""The study of the chapter "Beyond the paper": every controller on pid2018, capacity-stress and
the validation scenarios, stored under :data:`refrig.paths.BEYOND_RESULTS_DIR` and re-checked at
build time.

Regenerate the stored result (heavy: about 7 x 52 closed-loop runs, the nonlinear MPC the
slowest; run in the background)::

    refrig data beyond --workers 2

which writes (:func:`store_study`) ``beyond_runs.csv`` (one row per scenario and controller: J
against C1 and C2, solver failures, step times, the worst end error over the reachable
segments), ``beyond_indices.csv`` (one row per run and relative index against C2: ``RIAE1``,
``RITAE2_540``, ...; each scenario has its own RITAE windows), ``beyond_segments.csv`` (one row
per scenario, controller and segment: the mean error over the segment's last 10 samples, whether
the segment is reachable), ``beyond_nmpc_pid2018.csv`` (the nonlinear MPC's run on pid2018, for
the chapter's figure) and ``beyond_meta.json`` (the study's name, the command, the scenarios, the
controllers). ``--nmpc-seeds N`` limits the nonlinear MPC to the first N validation seeds (it
takes about a minute per run); the meta file says which ones were run. ``refrig data beyond
--sci-candidates`` writes ``beyond_sci_candidates.csv`` (:func:`store_sci_candidates`).

:func:`recheck` re-runs a few of the stored (scenario, controller) pairs and compares them with
the stored numbers; the chapter calls it on a fixed small subset.
"""

from __future__ import annotations

__all__ = [
    "CONTROLLERS",
    "END_SAMPLES",
    "INDEX_COLUMNS",
    "INDICES_FILE",
    "LINEAR_CONTROLLERS",
    "META_FILE",
    "NMPC_RUN_FILE",
    "RECHECK_COLUMNS",
    "RECHECK_RTOL",
    "RESULTS_DIR",
    "RUNS_FILE",
    "RUN_COLUMNS",
    "SCI_CANDIDATES",
    "SCI_CANDIDATES_FILE",
    "SEGMENTS_FILE",
    "STUDY",
    "choose_sci_candidate",
    "compare_runs",
    "compare_sci_candidates",
    "convert_wide_runs",
    "distribution",
    "index_medians_by_outcome",
    "load_stored",
    "long_indices",
    "reachable_segments",
    "recheck",
    "run_and_store",
    "run_study",
    "scenario_label",
    "sci_candidate_name",
    "sci_candidate_summary",
    "segment_end_errors",
    "store_sci_candidates",
    "store_study",
    "validation_scenario",
    "wide_indices",
]

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.benchmark.indices import combined_index, relative_indices
from refrig.benchmark.scenario import VALIDATION_SEEDS, load_scenario, validation_path
from refrig.benchmark.sweeps import LazyProcessPool, RunSpec, run_many
from refrig.paths import BEYOND_RESULTS_DIR

#: The controllers of the chapter, in table order (C1 and C2 are the references).
CONTROLLERS = ("c1", "c2", "rmpc", "ofmpc", "rmpc-sci", "rmpc-fci", "nmpc")
#: The linear controllers (the step-time criterion of 1 ms applies to them).
LINEAR_CONTROLLERS = ("c1", "c2", "rmpc", "ofmpc", "rmpc-sci", "rmpc-fci")
#: Samples at the end of each segment whose mean error is the segment's end error.
END_SAMPLES = 10
#: The study's name, in its meta file.
STUDY = "beyond-the-paper"
#: Where the stored study lives.
RESULTS_DIR = BEYOND_RESULTS_DIR
RUNS_FILE = RESULTS_DIR / "beyond_runs.csv"
#: The relative indices against C2 of every run, one row per run and index (long format).
INDICES_FILE = RESULTS_DIR / "beyond_indices.csv"
#: Columns of :data:`INDICES_FILE`.
INDEX_COLUMNS = ("scenario", "controller", "index", "vs_C2")
SEGMENTS_FILE = RESULTS_DIR / "beyond_segments.csv"
META_FILE = RESULTS_DIR / "beyond_meta.json"
#: The nonlinear MPC's run on pid2018 (too slow to repeat at build time; the chapter plots it).
NMPC_RUN_FILE = RESULTS_DIR / "beyond_nmpc_pid2018.csv"
#: Columns of a run kept in NMPC_RUN_FILE.
RUN_COLUMNS = ("t", "r1", "r2", "y1", "y2", "u1", "u2")
#: Relative agreement asked of a re-run with the stored numbers. The runs are deterministic
#: on one machine (equal to the last digit); another machine's BLAS or compiler may round
#: differently, and a closed loop carries such differences along, so the re-check allows 1e-6.
RECHECK_RTOL = 1e-6


def validation_scenario(seed: int) -> Path:
    """The stored validation scenario of a seed (``data/generated/scenarios/validation/seed-XXXX.toml``)."""
    path = validation_path(seed)
    if not path.exists():
        raise FileNotFoundError(f"validation scenario {path} does not exist (seeds "
                                f"{VALIDATION_SEEDS[0]}-{VALIDATION_SEEDS[-1]} are stored there)")
    return path


def scenario_label(scenario: str | Path) -> str:
    """Short name of a scenario in the tables: its file stem or its name."""
    return Path(str(scenario)).stem


def segment_end_errors(run: pd.DataFrame, scenario, n_samples: int = END_SAMPLES
                       ) -> pd.DataFrame:
    """Mean errors ``r - y`` over the last ``n_samples`` samples of each segment.

    Returns
    -------
    pandas.DataFrame
        One row per segment: ``segment``, ``from (s)``, ``to (s)``, ``e1``, ``e2``; for the last
        segment the last ``n_samples`` samples of the run (its end sample included).
    """
    from refrig.plant.analysis import scenario_segments

    t = run["t"].to_numpy(dtype=float)
    e1 = (run["r1"] - run["y1"]).to_numpy(dtype=float)
    e2 = (run["r2"] - run["y2"]).to_numpy(dtype=float)
    segments = scenario_segments(scenario)
    rows = []
    for i, s in enumerate(segments):
        last = i == len(segments) - 1
        inside = (t >= s.t_start_s - 1e-9) & ((t <= s.t_end_s + 1e-9) if last
                                              else (t < s.t_end_s - 1e-9))
        idx = np.flatnonzero(inside)[-n_samples:]
        rows.append({"segment": i, "from (s)": s.t_start_s, "to (s)": s.t_end_s,
                     "e1": float(e1[idx].mean()), "e2": float(e2[idx].mean())})
    return pd.DataFrame(rows)


def reachable_segments(scenario, plant=None) -> list[bool]:
    """Whether each segment's references have a steady state with the inputs in the box, on
    ``plant`` (default: the nominal plant)."""
    from refrig.plant.analysis import reachability, scenario_segments
    from refrig.plant.model import default_plant

    plant = default_plant() if plant is None else plant
    return [r.reachable for r in reachability(plant, scenario_segments(scenario))]


def run_study(scenarios: Sequence[str | Path], controllers: Sequence[str] = CONTROLLERS,
              skip: set | None = None, executor=None, cache_dir=None, progress: bool = True,
              plant_params: str | Path | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run every controller on every scenario; the per-run and per-segment tables.

    Parameters
    ----------
    scenarios : sequence
        Scenario names or paths.
    controllers : sequence of str
        Registered controller names; ``c2`` is always run (the reference of J), ``c1`` where it
        is not skipped (J against C1 is NaN where it is).
    skip : set of (scenario, controller), optional
        Pairs not to run (their rows are absent); C2 is never skipped.
    executor, cache_dir, progress
        As :func:`refrig.benchmark.sweeps.run_many`.
    plant_params : str or Path, optional
        A plant parameter file (``--plant-params``): every run, the references' included, on
        that plant, each scenario started from its steady state; the segments' reachability is
        that of this plant. None: the nominal plant.

    Returns
    -------
    (runs, indices, segments) : pandas.DataFrame
        See the module docstring for the columns; ``indices`` in the columns
        :data:`INDEX_COLUMNS` (the relative indices of each run in the order of
        :func:`refrig.benchmark.indices.relative_indices`).
    """
    skip = skip or set()
    ctrls = list(dict.fromkeys(["c1", "c2", *controllers]))
    pairs = [(str(s), c) for s in scenarios for c in ctrls
             if (str(s), c) not in skip or c == "c2"]
    pfile = None
    if plant_params is not None:
        from refrig.benchmark.mismatch import PlantFile

        pfile = PlantFile(plant_params)
        plant_params = str(plant_params)
    outcomes = run_many([RunSpec.make(c, scenario=s, plant_params=plant_params)
                         for s, c in pairs], executor=executor,
                        cache_dir=cache_dir, progress=progress, desc="beyond")
    by_pair = dict(zip(pairs, outcomes))
    run_rows, index_rows, seg_rows = [], [], []
    for s in dict.fromkeys(str(x) for x in scenarios):
        scenario = load_scenario(s)
        if pfile is not None:
            scenario = pfile.start(scenario)
        reach = reachable_segments(scenario, None if pfile is None else pfile.plant)
        ref1, ref2 = by_pair.get((s, "c1")), by_pair[(s, "c2")]
        for c in ctrls:
            if (s, c) not in by_pair:
                continue
            o = by_pair[(s, c)]
            row = {"scenario": scenario_label(s), "controller": c, "ok": o.ok,
                   "error": (o.error or "").splitlines()[0][:200] if not o.ok else ""}
            if o.ok and ref2.ok:
                rel2 = relative_indices(o.indices, ref2.indices)
                row["J_vs_C1"] = (combined_index(relative_indices(o.indices, ref1.indices))
                                  if ref1 is not None and ref1.ok else math.nan)
                row["J_vs_C2"] = combined_index(rel2)
                index_rows += [{"scenario": scenario_label(s), "controller": c, "index": k,
                                "vs_C2": v} for k, v in rel2.items() if k != "J"]
            stats = o.stats or {}
            row["solver_failures"] = stats.get("failures", 0)
            row["median_step_ms"] = 1e3 * stats.get("median_step_time_s", math.nan)
            row["max_step_ms"] = 1e3 * stats.get("max_step_time_s", math.nan)
            if o.ok:
                ends = segment_end_errors(o.data, scenario)
                ends["reachable"] = reach
                ok_seg = ends[ends["reachable"]]
                row["worst_end_e1"] = float(ok_seg["e1"].abs().max())
                row["worst_end_e2"] = float(ok_seg["e2"].abs().max())
                for rec in ends.to_dict("records"):
                    seg_rows.append({"scenario": scenario_label(s), "controller": c, **rec})
            run_rows.append(row)
    return (pd.DataFrame(run_rows), pd.DataFrame(index_rows, columns=list(INDEX_COLUMNS)),
            pd.DataFrame(seg_rows))


def _nan_or(reduce, values) -> float:
    """``reduce`` of the finite values, NaN (without numpy's all-NaN warning) if there are none:
    the baselines' steps are not timed."""
    v = np.asarray(values, dtype=float)
    return float(reduce(v)) if np.isfinite(v).any() else float("nan")


def distribution(runs: pd.DataFrame, scenarios: Sequence[str] | None = None) -> pd.DataFrame:
    """Per controller: the distribution of J against C2 over the given scenarios.

    Returns
    -------
    pandas.DataFrame
        Indexed by controller: ``runs``, ``crashes`` (runs that did not complete),
        ``solver failures`` (summed), ``median J``, ``90th percentile J``, ``worst J``,
        ``J < 1`` (count), ``median step (ms)``, ``worst step (ms)`` (NaN for a controller
        whose steps are not timed).
    """
    df = runs if scenarios is None else runs[runs["scenario"].isin(list(scenarios))]
    rows = {}
    for c, g in df.groupby("controller", sort=False):
        J = g["J_vs_C2"].to_numpy(dtype=float)
        rows[c] = {"runs": len(g), "crashes": int((~g["ok"]).sum()),
                   "solver failures": int(g["solver_failures"].sum()),
                   "median J": float(np.nanmedian(J)),
                   "90th percentile J": float(np.nanpercentile(J, 90)),
                   "worst J": float(np.nanmax(J)), "J < 1": int(np.sum(J < 1)),
                   "median step (ms)": _nan_or(np.nanmedian, g["median_step_ms"]),
                   "worst step (ms)": _nan_or(np.nanmax, g["max_step_ms"])}
    return pd.DataFrame.from_dict(rows, orient="index")


def wide_indices(runs: pd.DataFrame, indices: pd.DataFrame) -> pd.DataFrame:
    """``runs`` with one column ``<index>_vs_C2`` per relative index (NaN where a run has none).

    The view for a table of a few runs; the stored form is the long one (:data:`INDICES_FILE`).

    Examples
    --------
    >>> runs = pd.DataFrame({"scenario": ["a", "b"], "controller": ["x", "x"], "J_vs_C2": [1, 2]})
    >>> idx = pd.DataFrame({"scenario": ["a", "a", "b"], "controller": ["x"] * 3,
    ...                     "index": ["RIAE1", "RITAE2_540", "RIAE1"], "vs_C2": [0.5, 2.0, 0.7]})
    >>> wide_indices(runs, idx).columns.tolist()
    ['scenario', 'controller', 'J_vs_C2', 'RIAE1_vs_C2', 'RITAE2_540_vs_C2']
    >>> wide_indices(runs, idx)["RITAE2_540_vs_C2"].isna().tolist()
    [False, True]
    """
    keys = ["scenario", "controller"]
    if indices.duplicated(keys + ["index"]).any():
        raise ValueError("an index appears twice for one run")
    names = list(dict.fromkeys(indices["index"]))
    wide = indices.pivot(index=keys, columns="index", values="vs_C2").reindex(columns=names)
    wide.columns = [f"{n}_vs_C2" for n in names]
    return runs.merge(wide.reset_index(), on=keys, how="left", validate="one_to_one")


def _index_order(scenario) -> list[str]:
    """The relative indices of a run on ``scenario``, in :func:`relative_indices`'s order."""
    return [f"R{k}" for k in ("IAE1", "IAE2", *scenario.ritae_keys(), "IAVU1", "IAVU2")]


def long_indices(wide: pd.DataFrame, scenario_paths: dict) -> pd.DataFrame:
    """The ``<index>_vs_C2`` columns of a wide runs table as rows of :data:`INDEX_COLUMNS`.

    Each run's indices come in the order :func:`run_study` writes them (that of its scenario's
    windows); a run must have a value for exactly its scenario's indices, or none (a failed run).

    Parameters
    ----------
    wide : pandas.DataFrame
        A runs table with one column per relative index (the format before the long one).
    scenario_paths : dict
        Scenario label -> name or path to load it by (for its windows).
    """
    cols = {c[:-len("_vs_C2")]: c for c in wide.columns
            if c.endswith("_vs_C2") and c != "J_vs_C2"}
    rows = []
    order = {}
    for rec in wide.to_dict("records"):
        s = rec["scenario"]
        if s not in order:
            order[s] = _index_order(load_scenario(scenario_paths[s]))
        present = {k for k, c in cols.items() if not pd.isna(rec[c])}
        if present and present != set(order[s]):
            raise ValueError(f"({s}, {rec['controller']}): indices {sorted(present)} are not "
                             f"those of its scenario {order[s]}")
        rows += [{"scenario": s, "controller": rec["controller"], "index": k,
                  "vs_C2": rec[cols[k]]} for k in order[s] if k in present]
    return pd.DataFrame(rows, columns=list(INDEX_COLUMNS))


def _scenario_paths(labels) -> dict:
    """Label -> loadable name or path, for the labels of the stored study."""
    out = {}
    for s in labels:
        m = re.fullmatch(r"seed-(\d+)", s)
        out[s] = validation_scenario(int(m.group(1))) if m else s
    return out


def convert_wide_runs(folder: str | Path = RESULTS_DIR) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Rewrite a stored study whose ``beyond_runs.csv`` has one column per relative index into
    the long format (``beyond_runs.csv`` without those columns, and ``beyond_indices.csv``).

    The values are kept as stored: converting back (:func:`wide_indices`) and writing as
    :func:`store_study` does gives the old file's text, which is checked before anything is
    written (``ValueError`` otherwise).

    Returns
    -------
    (runs, indices) : pandas.DataFrame
        As written.
    """
    from refrig.files import write_text_atomic

    folder = Path(folder)
    runs_file, indices_file = folder / RUNS_FILE.name, folder / INDICES_FILE.name
    text = runs_file.read_text()
    wide = pd.read_csv(runs_file, keep_default_na=False, na_values=[""])
    index_cols = [c for c in wide.columns if c.endswith("_vs_C2") and c != "J_vs_C2"]
    if not index_cols:
        raise ValueError(f"{runs_file} has no per-index columns: already in the long format")
    indices = long_indices(wide, _scenario_paths(dict.fromkeys(wide["scenario"])))
    runs = wide.drop(columns=index_cols)
    back = wide_indices(runs, indices)[list(wide.columns)]
    if _csv(back) != text:
        raise ValueError("the long tables do not give the stored wide table back")
    write_text_atomic(_csv(indices), indices_file)
    write_text_atomic(_csv(runs), runs_file)
    return runs, indices


def index_medians_by_outcome(runs: pd.DataFrame, indices: pd.DataFrame,
                             controllers: Sequence[str], scenarios: Sequence[str]
                             ) -> pd.DataFrame:
    """Where a controller loses against C2: per controller and outcome (J >= 1, J < 1 against
    C2) over ``scenarios``, the median of each kind of relative index.

    The RITAE windows differ between scenarios, so the windows of an output are one kind
    (``RITAE2 (all windows)``); the other kinds are ``RIAE1``, ``RIAE2``, ``RITAE1``, ``RIAVU1``,
    ``RIAVU2`` (a scenario with several RITAE1 windows gives ``RITAE1 (all windows)``).

    Returns
    -------
    pandas.DataFrame
        Indexed by ``(controller, "J >= 1 (n)")`` and ``(controller, "J < 1 (n)")``, ``n`` the
        number of runs; one column per kind.

    Examples
    --------
    >>> runs = pd.DataFrame({"scenario": ["a", "b"], "controller": ["x", "x"],
    ...                      "J_vs_C2": [1.5, 0.5]})
    >>> idx = pd.DataFrame({"scenario": ["a", "a", "b", "b"], "controller": ["x"] * 4,
    ...                     "index": ["RIAE1", "RITAE2_540", "RIAE1", "RITAE2_100"],
    ...                     "vs_C2": [2.0, 3.0, 0.5, 0.25]})
    >>> index_medians_by_outcome(runs, idx, ["x"], ["a", "b"]).to_dict("index")
    {('x', 'J >= 1 (1)'): {'RIAE1': 2.0, 'RITAE2 (all windows)': 3.0}, \
('x', 'J < 1 (1)'): {'RIAE1': 0.5, 'RITAE2 (all windows)': 0.25}}
    """
    keys = ["scenario", "controller"]
    vr = runs[runs["scenario"].isin(list(scenarios))]
    kind = indices["index"].str.replace(r"^(RITAE\d)_.*$", r"\1 (all windows)", regex=True)
    idx = indices.assign(kind=kind)
    rows = {}
    for c in controllers:
        for label, won in (("J >= 1", False), ("J < 1", True)):
            g = vr[(vr["controller"] == c) & ((vr["J_vs_C2"] < 1) == won)]
            vals = idx.merge(g[keys], on=keys).dropna(subset=["vs_C2"])
            med = vals.groupby("kind", sort=False)["vs_C2"].median()
            rows[(c, f"{label} ({len(g)})")] = {k: float(v) for k, v in med.items()}
    return pd.DataFrame.from_dict(rows, orient="index")


def load_stored(folder: str | Path = RESULTS_DIR
                ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, dict]:
    """The stored study: runs, indices, segments and meta (see the module docstring)."""
    folder = Path(folder)
    files = [folder / f.name for f in (RUNS_FILE, INDICES_FILE, SEGMENTS_FILE, META_FILE)]
    for p in files:
        if not p.exists():
            raise FileNotFoundError(f"{p} does not exist: run `refrig data beyond`")
    runs_file, indices_file, segments_file, meta_file = files
    return (pd.read_csv(runs_file, keep_default_na=False, na_values=[""]),
            pd.read_csv(indices_file), pd.read_csv(segments_file),
            json.loads(meta_file.read_text()))


def _csv(table: pd.DataFrame) -> str:
    return table.to_csv(index=False, float_format="%.10g")


def store_study(runs: pd.DataFrame, indices: pd.DataFrame, segments: pd.DataFrame, meta: dict,
                nmpc_run: pd.DataFrame | None = None, folder: str | Path = RESULTS_DIR
                ) -> list[Path]:
    """Write the study's tables and meta into ``folder``, each file atomically.

    ``meta`` gets ``"study": STUDY`` first. ``nmpc_run`` (a run's table) is written with the
    columns :data:`RUN_COLUMNS` when given. Returns the paths written.
    """
    from refrig.files import write_text_atomic

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    if nmpc_run is not None:
        path = folder / NMPC_RUN_FILE.name
        write_text_atomic(_csv(nmpc_run[list(RUN_COLUMNS)]), path)
        written.append(path)
    for table, name in ((runs, RUNS_FILE), (indices, INDICES_FILE), (segments, SEGMENTS_FILE)):
        write_text_atomic(_csv(table), folder / name.name)
        written.append(folder / name.name)
    meta = {"study": STUDY, **{k: v for k, v in meta.items() if k != "study"}}
    write_text_atomic(json.dumps(meta, indent=1) + "\n", folder / META_FILE.name)
    return [*written, folder / META_FILE.name]


def run_and_store(seeds: int = len(VALIDATION_SEEDS), nmpc_seeds: int = len(VALIDATION_SEEDS),
                  validation_controllers: Sequence[str] = CONTROLLERS, workers: int = 2,
                  cache_dir=None, command: str = "refrig data beyond",
                  folder: str | Path = RESULTS_DIR,
                  plant_params: str | Path | None = None) -> pd.DataFrame:
    """Run the study (pid2018, capacity-stress, the first ``seeds`` validation scenarios) and
    store it (:func:`store_study`); what ``refrig data beyond`` does.

    Parameters
    ----------
    seeds, nmpc_seeds : int
        Validation seeds from 1001 to run, and on how many of them ``nmpc`` runs.
    validation_controllers : sequence of str
        Controllers run on the validation seeds (C2 always).
    workers : int
        Parallel runs.
    cache_dir
        The run cache (default: refrig's).
    command : str
        The command line stored in the meta file (the one that regenerates the result).
    folder : str or Path
        Where the study is written.
    plant_params : str or Path, optional
        Run the study on this plant file (:func:`run_study`); the meta file records it and its
        SHA-256. The stored study of the chapter is the nominal plant's, so a study on a plant
        file must be written to another ``folder``.

    Returns
    -------
    pandas.DataFrame
        The distribution of J against C2 on the validation seeds (:func:`distribution`).
    """
    if not 1 <= seeds <= len(VALIDATION_SEEDS):
        raise ValueError(f"--seeds = {seeds}: must be in 1..{len(VALIDATION_SEEDS)}")
    if not 0 <= nmpc_seeds <= seeds:
        raise ValueError(f"--nmpc-seeds = {nmpc_seeds}: must be in 0..--seeds")
    if workers < 1:
        raise ValueError(f"--workers = {workers}: must be >= 1")
    unknown = [c for c in validation_controllers if c not in CONTROLLERS]
    if unknown:
        raise ValueError(f"--validation-controllers: {unknown} not in {list(CONTROLLERS)}")
    if plant_params is not None and Path(folder).resolve() == Path(RESULTS_DIR).resolve():
        raise ValueError(f"--plant-params {plant_params}: the study in {RESULTS_DIR} is the "
                         "nominal plant's; give --out DIR for a study on a plant file")
    plant_meta = None
    if plant_params is not None:
        from refrig.benchmark.mismatch import PlantFile

        plant_meta = PlantFile(plant_params, jit=False).describe()
    chosen = VALIDATION_SEEDS[:seeds]
    paths = [str(validation_scenario(s)) for s in chosen]
    scenarios = ["pid2018", "capacity-stress", *paths]
    skip = {(p, "nmpc") for p in paths[nmpc_seeds:]}
    skip |= {(p, c) for p in paths for c in CONTROLLERS if c not in validation_controllers}
    with LazyProcessPool(workers) as pool:
        runs, indices, segments = run_study(scenarios, CONTROLLERS, skip=skip, executor=pool,
                                            cache_dir=cache_dir, plant_params=plant_params)
    nmpc_run = None
    if "nmpc" in CONTROLLERS:
        (out,) = run_many([RunSpec.make("nmpc", plant_params=None if plant_params is None
                                        else str(plant_params))],
                          cache_dir=cache_dir, progress=False)
        nmpc_run = out.data if out.ok else None
    meta = {"command": command,
            "scenarios": ["pid2018", "capacity-stress"] + [f"seed-{s}" for s in chosen],
            "validation_seeds": list(chosen),
            "validation_controllers": sorted({"c2", *validation_controllers},
                                             key=CONTROLLERS.index),
            "nmpc_validation_seeds": (list(chosen[:nmpc_seeds])
                                      if "nmpc" in validation_controllers else []),
            "controllers": list(CONTROLLERS), "end_samples": END_SAMPLES}
    if plant_meta is not None:
        meta["plant_params"] = plant_meta
    store_study(runs, indices, segments, meta, nmpc_run, folder)
    return distribution(runs, [f"seed-{s}" for s in chosen])


#: The stored columns a re-check compares (timings are measurements and are left out).
RECHECK_COLUMNS = ("J_vs_C1", "J_vs_C2", "worst_end_e1", "worst_end_e2", "solver_failures")


def recheck(pairs: Sequence[tuple[str, str]], runs: pd.DataFrame, scenario_paths: dict,
            executor=None, cache_dir=None, rtol: float = RECHECK_RTOL) -> pd.DataFrame:
    """Re-run stored (scenario label, controller) pairs and compare with the stored numbers.

    Parameters
    ----------
    pairs : sequence of (str, str)
        (scenario label as in ``runs``, controller).
    runs : pandas.DataFrame
        The stored runs table.
    scenario_paths : dict
        Scenario label -> name or path to load it by.
    rtol : float
        Relative tolerance (see :data:`RECHECK_RTOL`); absolute floor 1e-9.

    Returns
    -------
    pandas.DataFrame
        One row per pair and column: stored, recomputed, ``agrees``.
    """
    labels = list(dict.fromkeys(p[0] for p in pairs))
    ctrls = list(dict.fromkeys(p[1] for p in pairs))
    fresh, _, _ = run_study([scenario_paths[s] for s in labels], ctrls,
                         skip={(str(scenario_paths[s]), c) for s in labels
                               for c in ("c1", *ctrls) if (s, c) not in pairs},
                         executor=executor, cache_dir=cache_dir, progress=False)
    return compare_runs(pairs, runs, fresh, RECHECK_COLUMNS, rtol)


def compare_runs(pairs: Sequence[tuple[str, str]], stored: pd.DataFrame, fresh: pd.DataFrame,
                 columns: Sequence[str] = RECHECK_COLUMNS, rtol: float = RECHECK_RTOL
                 ) -> pd.DataFrame:
    """Compare the rows of (scenario label, controller) pairs of two runs tables.

    Returns
    -------
    pandas.DataFrame
        One row per pair and column: ``scenario``, ``controller``, ``quantity``, ``stored``,
        ``recomputed``, ``agrees`` (both NaN, or equal to ``rtol`` with an absolute floor 1e-9).

    Raises
    ------
    ValueError
        If a pair is not exactly once in each table.

    Examples
    --------
    >>> a = pd.DataFrame({"scenario": ["s"], "controller": ["c"], "J_vs_C2": [0.5]})
    >>> compare_runs([("s", "c")], a, a.assign(J_vs_C2=0.5 + 1e-8), ["J_vs_C2"])["agrees"].all()
    np.True_
    """
    rows = []
    for s, c in pairs:
        old = stored[(stored["scenario"] == s) & (stored["controller"] == c)]
        new = fresh[(fresh["scenario"] == s) & (fresh["controller"] == c)]
        if len(old) != 1 or len(new) != 1:
            raise ValueError(f"({s}, {c}) is not exactly once in the stored or the new table")
        for col in columns:
            a, b = float(old[col].iloc[0]), float(new[col].iloc[0])
            agrees = (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=rtol,
                                                                         abs_tol=1e-9)
            rows.append({"scenario": s, "controller": c, "quantity": col, "stored": a,
                         "recomputed": b, "agrees": agrees})
    return pd.DataFrame(rows)


#: The settled-condition settings among which ``rmpc-sci``'s defaults were chosen:
#: (``settle_window`` in samples, ``settle_tol`` as a fraction of ``e_th``).
SCI_CANDIDATES = ((15, 0.2), (30, 0.2), (60, 0.2), (15, 0.4))
#: Where their comparison on the training scenarios is stored.
SCI_CANDIDATES_FILE = RESULTS_DIR / "beyond_sci_candidates.csv"


def sci_candidate_name(window: int, ratio: float) -> str:
    """The label of a candidate of :data:`SCI_CANDIDATES`, e.g. ``'15 s, 0.4 e_th'``."""
    return f"{window} s, {ratio:g} e_th"


def compare_sci_candidates(scenarios: Sequence[str | Path], candidates=SCI_CANDIDATES,
                           plant: str | None = None, executor=None, cache_dir=None,
                           cache: bool = True, progress: bool = False) -> pd.DataFrame:
    """J of ``rmpc-sci`` with each candidate setting on each scenario (the paper's other
    parameters).

    Returns
    -------
    pandas.DataFrame
        Tidy, as :func:`refrig.tuning.validation.evaluate_on`: ``params`` (the candidate's
        label), ``scenario``, ``J_c1``, ``J_c2``, ``fail_reason``.
    """
    from refrig.benchmark.sweeps import DEFAULT_PLANT
    from refrig.control.rmpc import RMPC
    from refrig.tuning.validation import evaluate_on

    e_th = np.asarray(RMPC.e_th, dtype=float)
    sets = {sci_candidate_name(w, r): {"settle_window": int(w),
                                       "settle_tol": tuple(float(r) * e_th)}
            for w, r in candidates}
    return evaluate_on(sets, scenarios, plant=plant or DEFAULT_PLANT, executor=executor,
                       cache_dir=cache_dir, cache=cache, progress=progress,
                       controllers=dict.fromkeys(sets, "rmpc-sci"))


def sci_candidate_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per candidate of a :func:`compare_sci_candidates` table: median and worst J against C2,
    how many scenarios have J < 1, and how many scenarios there are.

    Examples
    --------
    >>> t = pd.DataFrame({"params": ["a", "a", "b", "b"], "J_c2": [0.5, 1.1, 0.8, 0.9]})
    >>> sci_candidate_summary(t)["J < 1"].tolist()
    [1, 2]
    """
    g = table.groupby("params", sort=False)["J_c2"]
    out = pd.DataFrame({"median J vs C2": g.median(), "worst J vs C2": g.max(),
                        "J < 1": g.apply(lambda v: int((v < 1).sum())), "scenarios": g.size()})
    out.index.name = "window, tolerance"
    return out


def choose_sci_candidate(table: pd.DataFrame) -> str:
    """The rule by which ``rmpc-sci``'s defaults were chosen: among the candidates with J < 1
    against C2 on every scenario, the lowest median J; if none has, the lowest median.

    Examples
    --------
    >>> t = pd.DataFrame({"params": ["a", "a", "b", "b"], "J_c2": [0.5, 1.1, 0.8, 0.9]})
    >>> choose_sci_candidate(t)  # a has the lower median but loses once
    'b'
    """
    g = table.groupby("params", sort=False)["J_c2"]
    med, worst = g.median(), g.max()
    pool = med[worst < 1] if (worst < 1).any() else med
    return str(pool.idxmin())


def store_sci_candidates(workers: int = 2, cache_dir=None,
                         path: str | Path = SCI_CANDIDATES_FILE) -> pd.DataFrame:
    """Compare the candidates on pid2018 and the training scenarios and store the table in
    ``path`` (what ``refrig data beyond --sci-candidates`` does); returns the table."""
    from refrig.benchmark.scenario import training_scenarios
    from refrig.files import write_text_atomic

    scenarios = ["pid2018", *map(str, training_scenarios())]
    with LazyProcessPool(workers) as pool:
        table = compare_sci_candidates(scenarios, executor=pool, cache_dir=cache_dir,
                                       progress=True)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(table.to_csv(index=False, float_format="%.17g"), path)
    return table
