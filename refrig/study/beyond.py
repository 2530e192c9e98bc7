"""The study of the chapter "Beyond the paper": every controller on pid2018, capacity-stress and
the validation scenarios, stored under ``data/results/`` and re-checked at build time.

Regenerate the stored result (heavy: about 7 x 52 closed-loop runs, the nonlinear MPC the
slowest; run in the background)::

    python -m refrig.study.beyond --workers 2

which writes ``data/results/beyond_runs.csv`` (one row per scenario and controller: J against
C1 and C2, the relative indices against C2, solver failures, step times, the worst end error
over the reachable segments), ``data/results/beyond_segments.csv`` (one row per scenario,
controller and segment: the mean error over the segment's last 10 samples, whether the segment
is reachable), ``data/results/beyond_nmpc_pid2018.csv`` (the nonlinear MPC's run on pid2018,
for the chapter's figure) and ``data/results/beyond_meta.json`` (the command, the scenarios,
the controllers). ``--nmpc-seeds N`` limits the nonlinear MPC to the first N validation seeds (it
takes about a minute per run); the meta file says which ones were run.

:func:`recheck` re-runs a few of the stored (scenario, controller) pairs and compares them with
the stored numbers; the chapter calls it on a fixed small subset.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.benchmark.indices import combined_index, relative_indices
from refrig.benchmark.scenario import VALIDATION_SEEDS, load_scenario
from refrig.benchmark.sweeps import LazyProcessPool, RunSpec, run_many
from refrig.paths import BEYOND_RESULTS_DIR, SCENARIOS_DIR

#: The controllers of the chapter, in table order (C1 and C2 are the references).
CONTROLLERS = ("c1", "c2", "rmpc", "ofmpc", "rmpc-sci", "rmpc-fci", "nmpc")
#: The linear controllers (the step-time criterion of 1 ms applies to them).
LINEAR_CONTROLLERS = ("c1", "c2", "rmpc", "ofmpc", "rmpc-sci", "rmpc-fci")
#: Samples at the end of each segment whose mean error is the segment's end error.
END_SAMPLES = 10
#: Where the stored study lives.
RESULTS_DIR = BEYOND_RESULTS_DIR
RUNS_FILE = RESULTS_DIR / "beyond_runs.csv"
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
    """The stored validation scenario of a seed (``data/scenarios/validation/seed-XXXX.toml``)."""
    path = SCENARIOS_DIR / "validation" / f"seed-{seed}.toml"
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


def reachable_segments(scenario) -> list[bool]:
    """Whether each segment's references have a steady state with the inputs in the box."""
    from refrig.plant.analysis import reachability, scenario_segments
    from refrig.plant.model import default_plant

    return [r.reachable for r in reachability(default_plant(), scenario_segments(scenario))]


def run_study(scenarios: Sequence[str | Path], controllers: Sequence[str] = CONTROLLERS,
              skip: set | None = None, executor=None, cache_dir=None, progress: bool = True
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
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

    Returns
    -------
    (runs, segments) : pandas.DataFrame
        See the module docstring for the columns.
    """
    skip = skip or set()
    ctrls = list(dict.fromkeys(["c1", "c2", *controllers]))
    pairs = [(str(s), c) for s in scenarios for c in ctrls
             if (str(s), c) not in skip or c == "c2"]
    outcomes = run_many([RunSpec.make(c, scenario=s) for s, c in pairs], executor=executor,
                        cache_dir=cache_dir, progress=progress, desc="beyond")
    by_pair = dict(zip(pairs, outcomes))
    run_rows, seg_rows = [], []
    for s in dict.fromkeys(str(x) for x in scenarios):
        scenario = load_scenario(s)
        reach = reachable_segments(scenario)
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
                row.update({f"{k}_vs_C2": v for k, v in rel2.items() if k != "J"})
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
    return pd.DataFrame(run_rows), pd.DataFrame(seg_rows)


def distribution(runs: pd.DataFrame, scenarios: Sequence[str] | None = None) -> pd.DataFrame:
    """Per controller: the distribution of J against C2 over the given scenarios.

    Returns
    -------
    pandas.DataFrame
        Indexed by controller: ``runs``, ``crashes`` (runs that did not complete),
        ``solver failures`` (summed), ``median J``, ``90th percentile J``, ``worst J``,
        ``J < 1`` (count), ``median step (ms)``, ``worst step (ms)``.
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
                   "median step (ms)": float(np.nanmedian(g["median_step_ms"])),
                   "worst step (ms)": float(np.nanmax(g["max_step_ms"]))}
    return pd.DataFrame.from_dict(rows, orient="index")


def load_stored() -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """The stored study: runs, segments and meta (see the module docstring)."""
    for p in (RUNS_FILE, SEGMENTS_FILE, META_FILE):
        if not p.exists():
            raise FileNotFoundError(f"{p} does not exist: run `python -m refrig.study.beyond`")
    return (pd.read_csv(RUNS_FILE, keep_default_na=False, na_values=[""]),
            pd.read_csv(SEGMENTS_FILE), json.loads(META_FILE.read_text()))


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
    fresh, _ = run_study([scenario_paths[s] for s in labels], ctrls,
                         skip={(str(scenario_paths[s]), c) for s in labels
                               for c in ("c1", *ctrls) if (s, c) not in pairs},
                         executor=executor, cache_dir=cache_dir, progress=False)
    rows = []
    for s, c in pairs:
        old = runs[(runs["scenario"] == s) & (runs["controller"] == c)]
        new = fresh[(fresh["scenario"] == s) & (fresh["controller"] == c)]
        if len(old) != 1 or len(new) != 1:
            raise ValueError(f"({s}, {c}) is not exactly once in the stored or the new table")
        for col in RECHECK_COLUMNS:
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m refrig.study.beyond",
        description="Run the study of 'Beyond the paper' and store it under data/results/.")
    parser.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    parser.add_argument("--seeds", type=int, default=len(VALIDATION_SEEDS),
                        help="number of validation seeds from 1001 (default: all 50)")
    parser.add_argument("--nmpc-seeds", type=int, default=len(VALIDATION_SEEDS),
                        help="validation seeds on which nmpc runs (default: all)")
    parser.add_argument("--validation-controllers", nargs="+", default=list(CONTROLLERS),
                        choices=CONTROLLERS, metavar="NAME",
                        help="controllers run on the validation seeds (default: all; C2 always)")
    parser.add_argument("--cache-dir", default=None, help="run cache (default: refrig's)")
    parser.add_argument("--sci-candidates", action="store_true",
                        help="instead: compare rmpc-sci's candidate settled-condition settings "
                             f"on the training scenarios and write {SCI_CANDIDATES_FILE.name}")
    args = parser.parse_args(argv)
    if args.sci_candidates:
        return _main_sci_candidates(args)
    if not 1 <= args.seeds <= len(VALIDATION_SEEDS):
        parser.error(f"--seeds must be in 1..{len(VALIDATION_SEEDS)}")
    if not 0 <= args.nmpc_seeds <= args.seeds:
        parser.error("--nmpc-seeds must be in 0..--seeds")
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    seeds = VALIDATION_SEEDS[: args.seeds]
    paths = [str(validation_scenario(s)) for s in seeds]
    scenarios = ["pid2018", "capacity-stress", *paths]
    skip = {(p, "nmpc") for p in paths[args.nmpc_seeds:]}
    skip |= {(p, c) for p in paths for c in CONTROLLERS if c not in args.validation_controllers}
    with LazyProcessPool(args.workers) as pool:
        runs, segments = run_study(scenarios, CONTROLLERS, skip=skip, executor=pool,
                                   cache_dir=args.cache_dir)
    from refrig.files import write_text_atomic

    RESULTS_DIR.mkdir(parents=True, exist_ok=True)
    if "nmpc" in CONTROLLERS:
        (nmpc_run,) = run_many([RunSpec.make("nmpc")], cache_dir=args.cache_dir, progress=False)
        if nmpc_run.ok:
            write_text_atomic(nmpc_run.data[list(RUN_COLUMNS)].to_csv(
                index=False, float_format="%.10g"), NMPC_RUN_FILE)
    write_text_atomic(runs.to_csv(index=False, float_format="%.10g"), RUNS_FILE)
    write_text_atomic(segments.to_csv(index=False, float_format="%.10g"), SEGMENTS_FILE)
    # the command that regenerates the result (the cache folder does not change it: left out)
    given = list(sys.argv[1:] if argv is None else argv)
    if "--cache-dir" in given:
        i = given.index("--cache-dir")
        del given[i:i + 2]
    meta = {"command": " ".join(["python -m refrig.study.beyond", *given]),
            "scenarios": ["pid2018", "capacity-stress"] + [f"seed-{s}" for s in seeds],
            "validation_seeds": list(seeds),
            "validation_controllers": sorted({"c2", *args.validation_controllers},
                                             key=CONTROLLERS.index),
            "nmpc_validation_seeds": (list(seeds[:args.nmpc_seeds])
                                      if "nmpc" in args.validation_controllers else []),
            "controllers": list(CONTROLLERS), "end_samples": END_SAMPLES}
    write_text_atomic(json.dumps(meta, indent=1) + "\n", META_FILE)
    print(distribution(runs, [f"seed-{s}" for s in seeds]).round(3).to_string())
    print(f"wrote {RUNS_FILE}, {SEGMENTS_FILE}, {META_FILE}")
    return 0


def _main_sci_candidates(args) -> int:
    from refrig.benchmark.scenario import training_scenarios
    from refrig.files import write_text_atomic

    scenarios = ["pid2018", *map(str, training_scenarios())]
    with LazyProcessPool(args.workers) as pool:
        table = compare_sci_candidates(scenarios, executor=pool, cache_dir=args.cache_dir,
                                       progress=True)
    RESULTS_DIR.mkdir(parents=True, exist_ok=True)
    write_text_atomic(table.to_csv(index=False, float_format="%.17g"), SCI_CANDIDATES_FILE)
    print(sci_candidate_summary(table).round(4).to_string())
    print(f"chosen by the rule: {choose_sci_candidate(table)} -> {SCI_CANDIDATES_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
