"""C1 by the open-loop rule against the frozen C1 (sequential loop closing) and C2, on the 50
validation schedules.

The benchmark chapter asks what tuning C1 on a fit that holds changed. C1 tuned by the
open-loop rule (``c1-open-loop``, :data:`refrig.benchmark.baselines.C1_OPEN_LOOP_RULE`, loop 1
on a failed fit with a hand-set floor on tau_c), the C1 of the study's earlier versions, answers
it beside the frozen C1. :func:`run_and_store` runs it with C1 and C2 on ``pid2018`` and
each validation scenario, clean, and stores the table in ``data/results/baselines/``
(``refrig data c1-rules``); the chapter reads it (:func:`load_stored`), summarizes it
(:func:`summary`) and compares its stored ``pid2018`` row with its own run; :func:`recheck`
runs any stored scenario again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from refrig.paths import RESULTS_DIR
from refrig.report import _stored

__all__ = ["CONTROLLER", "META_FILE", "RESULTS", "RUNS_FILE", "conditions", "load_stored",
           "recheck", "run_and_store", "summary"]

#: The compared controller (its label and registered name).
CONTROLLER = "c1-open-loop"

RESULTS = RESULTS_DIR / "baselines"
RUNS_FILE = RESULTS / "c1_rules_runs.csv"
META_FILE = RESULTS / "c1_rules_meta.json"


def conditions() -> list:
    """``pid2018`` and the 50 validation scenarios, clean."""
    from refrig.benchmark.scenario import validation_scenarios
    from refrig.benchmark.uncertainty import Condition

    return [Condition("pid2018")] + [Condition(str(p)) for p in validation_scenarios()]


def run_and_store(workers: int = 2, cache_dir=None, folder: str | Path = RESULTS,
                  command: str = "refrig data c1-rules") -> pd.DataFrame:
    """Run the comparison and store it (both files written after all the runs).

    Returns
    -------
    pandas.DataFrame
        :func:`summary` of the runs.
    """
    meta = {"study": "C1 by the open-loop rule", "command": command,
            "controllers": ["c1", "c2", CONTROLLER]}
    runs = _stored.run_and_store({CONTROLLER: (CONTROLLER, {})}, conditions(), meta, folder,
                                 RUNS_FILE.name, META_FILE.name, workers, cache_dir)
    return summary(runs)


def load_stored(folder: str | Path = RESULTS) -> tuple[pd.DataFrame, dict]:
    """The stored comparison: its runs and its metadata."""
    return _stored.load(folder, RUNS_FILE.name, META_FILE.name)


def _raw(row: pd.Series) -> dict:
    """The raw indices of a stored row (the ITAE windows its scenario has)."""
    keys = [k for k in row.index if k.startswith(("IAE", "ITAE", "IAVU")) and pd.notna(row[k])]
    return {k: float(row[k]) for k in keys}


def summary(runs: pd.DataFrame) -> pd.DataFrame:
    """Per comparison, ``pid2018`` and the validation schedules' median, count below 1, runs.

    Rows: ``c1-open-loop vs C1``, ``c1-open-loop vs C2``, ``C2 vs C1``, ``C2 vs
    c1-open-loop`` (the last from the stored raw indices).
    """
    from refrig.benchmark.indices import relative_indices

    ok = runs[runs["ok"].astype(bool)]
    by = {c: ok[ok["controller"] == c].set_index("scenario") for c in ("c2", CONTROLLER)}
    series = {
        f"{CONTROLLER} vs C1": by[CONTROLLER]["J_c1"],
        f"{CONTROLLER} vs C2": by[CONTROLLER]["J_c2"],
        "C2 vs C1": by["c2"]["J_c1"],
        f"C2 vs {CONTROLLER}": pd.Series({
            s: relative_indices(_raw(by["c2"].loc[s]), _raw(by[CONTROLLER].loc[s]))["J"]
            for s in by[CONTROLLER].index if s in by["c2"].index}),
    }
    rows = []
    for label, j in series.items():
        j = j.astype(float)
        val = j.drop("pid2018", errors="ignore")
        rows.append({"comparison": label, "pid2018": float(j.get("pid2018", np.nan)),
                     "validation: median": float(val.median()),
                     "validation: < 1": int((val < 1).sum()), "validation: runs": len(val)})
    return pd.DataFrame(rows).set_index("comparison")


def recheck(runs: pd.DataFrame, scenario: str = "pid2018", cache: bool = False) -> pd.DataFrame:
    """Run ``scenario`` again (without the run cache by default) and compare with the stored
    ``J_c1`` and ``J_c2`` of each controller (relative 1e-6: the runs are deterministic, the
    stored numbers have ten significant digits)."""
    from refrig.benchmark.uncertainty import condition_of_row, run_conditions

    stored = runs[runs["scenario"] == scenario]
    if stored.empty:
        raise ValueError(f"scenario {scenario!r} is not in the stored comparison")
    fresh = run_conditions({CONTROLLER: (CONTROLLER, {})}, [condition_of_row(stored.iloc[0])],
                           cache=cache, progress=False).set_index("controller")
    rows = []
    for _, row in stored.iterrows():
        f = fresh.loc[row["controller"]]
        agree = all(np.isclose(float(f[c]), float(row[c]), rtol=1e-6, atol=0)
                    for c in ("J_c1", "J_c2"))
        rows.append({"controller": row["controller"], "stored J_c1": row["J_c1"],
                     "fresh J_c1": f["J_c1"], "stored J_c2": row["J_c2"],
                     "fresh J_c2": f["J_c2"], "agree": bool(agree)})
    return pd.DataFrame(rows)
