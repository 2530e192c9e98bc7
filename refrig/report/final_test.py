"""The final test: the headline controllers on the fifty schedules nothing was chosen on, once.

:func:`run_and_store` runs every controller of :data:`CONTROLLERS` (and C1 and C2, their
references) on each final test scenario (:mod:`refrig.benchmark.final_test`) clean and under
the sensor noise at the scenario's own seed, and stores the table in ``data/results/final/``
(``refrig data final``). The closing chapter reads it (:func:`load_stored`), summarizes it
(:func:`summary`) and runs one scenario again (:func:`recheck`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.paths import FINAL_RESULTS_DIR
from refrig.report import _stored

__all__ = ["CONTROLLERS", "META_FILE", "RUNS_FILE", "final_conditions", "load_stored",
           "recheck", "run_and_store", "summary"]

#: The controllers of the final test, labels of :data:`refrig.report.noise_mismatch.CONTROLLERS`
#: (their parameter files are the study's): the paper's, the tuned ones and the offset-free ones.
CONTROLLERS = ("rmpc", "rmpc tuned", "rmpc-sci tuned", "ofmpc", "ofmpc-adaptive",
               "ofmpc-adaptive-sh")

RUNS_FILE = FINAL_RESULTS_DIR / "final_runs.csv"
META_FILE = FINAL_RESULTS_DIR / "final_meta.json"


def final_conditions(folder: str | Path | None = None) -> list:
    """Each final test scenario clean, then under the ``sensor`` noise at its seed."""
    from refrig.benchmark.final_test import FINAL_TEST_SEEDS, final_test_scenarios
    from refrig.benchmark.noise import NOISE_LEVELS
    from refrig.benchmark.uncertainty import Condition

    paths = final_test_scenarios(folder)
    sensor = NOISE_LEVELS["sensor"].sigma
    return ([Condition(str(p)) for p in paths]
            + [Condition(str(p), sensor, seed)
               for seed, p in zip(FINAL_TEST_SEEDS, paths, strict=True)])


def run_and_store(workers: int = 2, cache_dir=None, folder: str | Path = FINAL_RESULTS_DIR,
                  command: str = "refrig data final") -> pd.DataFrame:
    """Run the final test and store it (both files written after all the runs).

    Returns
    -------
    pandas.DataFrame
        :func:`summary` of the runs.
    """
    from refrig.report.noise_mismatch import controller_params

    entries = {label: controller_params(label) for label in CONTROLLERS}
    meta = {"study": "final test", "command": command, "controllers": list(CONTROLLERS)}
    runs = _stored.run_and_store(entries, final_conditions(), meta, folder, RUNS_FILE.name,
                                 META_FILE.name, workers, cache_dir)
    return summary(runs)


def load_stored(folder: str | Path = FINAL_RESULTS_DIR) -> tuple[pd.DataFrame, dict]:
    """The stored final test: its runs and its metadata."""
    return _stored.load(folder, RUNS_FILE.name, META_FILE.name)


def summary(runs: pd.DataFrame) -> pd.DataFrame:
    """Per controller and kind (``clean``, ``sensor``): runs, failed runs, solver failures,
    the median J against C2 and C1, and how many runs have J below 1 against C2 (a failed run
    is not below 1)."""
    rows = []
    for (label, kind), g in runs.groupby(["controller", "kind"], sort=False):
        j2 = g["J_c2"].astype(float)
        rows.append({"controller": label, "kind": kind, "runs": len(g),
                     "failed": int((~g["ok"].astype(bool)).sum()),
                     "solver failures": int(g["solver_failures"].fillna(0).sum()),
                     "median J vs C2": float(np.nanmedian(j2)) if j2.notna().any() else np.nan,
                     "median J vs C1": float(g["J_c1"].astype(float).median()),
                     "J < 1 vs C2": int((j2 < 1).sum())})
    return pd.DataFrame(rows).set_index(["controller", "kind"])


def recheck(stored: pd.DataFrame, scenario: str, labels: Sequence[str],
            rtol: float = 1e-6) -> pd.DataFrame:
    """Run the stored rows of ``labels`` on ``scenario`` (file stem) again and compare J.

    Returns
    -------
    pandas.DataFrame
        One row per stored row: controller, kind, stored and fresh ``J_c2`` and ``J_c1``, and
        whether both agree to ``rtol``.
    """
    from refrig.benchmark.uncertainty import condition_of_row
    from refrig.report.noise_mismatch import controller_params

    rows = []
    pick = stored[(stored["scenario"] == scenario) & stored["controller"].isin(list(labels))]
    if pick.empty:
        raise ValueError(f"no stored row of {list(labels)} on {scenario!r}")
    for _, row in pick.iterrows():
        cond = condition_of_row(row.to_dict())
        label = row["controller"]
        fresh = _stored.rerun(label, controller_params(label), cond)
        agree = all(np.isclose(float(row[c]), float(fresh[c]), rtol=rtol, atol=1e-12)
                    for c in ("J_c2", "J_c1"))
        rows.append({"controller": label, "kind": row["kind"], "stored J_c2": row["J_c2"],
                     "fresh J_c2": fresh["J_c2"], "stored J_c1": row["J_c1"],
                     "fresh J_c1": fresh["J_c1"], "agree": bool(agree)})
    return pd.DataFrame(rows)
