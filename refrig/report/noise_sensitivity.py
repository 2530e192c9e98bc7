"""Is the noise-designed controller's clean J its tuning's or its design's? The chosen parameters
of ``ofmpc-adaptive`` moved one at a time on the training set, stored and re-checked.

:func:`run_and_store` (``refrig data noise-sensitivity``, a few minutes) runs
:func:`refrig.tuning.sensitivity.run_sensitivity` on the stored parameters
(``data/results/noise/ofmpc-adaptive_best.toml``), each searched quantity halved and doubled, on
the training set the search minimized over (never the test set), and stores the runs with the
parameter file's SHA-256: :func:`load_stored` reads them back and :func:`is_current` says
whether they are still of the stored parameters; :func:`recheck` runs one point on one
condition again.
"""

from __future__ import annotations

__all__ = ["CONTROLLER", "FACTOR", "META_FILE", "RUNS_FILE", "SET", "SPACE", "is_current",
           "load_stored", "recheck", "run_and_store"]

from pathlib import Path

import numpy as np
import pandas as pd

from refrig.paths import NOISE_RESULTS_DIR, REPO_ROOT
from refrig.report import _stored

#: The study's controller (a label of :data:`refrig.report.noise_mismatch.CONTROLLERS`), the
#: space it was searched in, the set it is moved on and the step: halved and doubled, a step a
#: hand-tuner would try (0.3 of a decade on the log-scaled quantities, whose ranges span two to
#: four decades; half or double a horizon).
CONTROLLER = "ofmpc-adaptive"
SPACE = "ofmpc-adaptive"
SET = "training"
FACTOR = 2.0

RUNS_FILE = NOISE_RESULTS_DIR / "ofmpc-adaptive_sensitivity.csv"
META_FILE = NOISE_RESULTS_DIR / "ofmpc-adaptive_sensitivity_meta.json"


def _params_file() -> Path:
    from refrig.report.noise_mismatch import CONTROLLERS

    return REPO_ROOT / CONTROLLERS[CONTROLLER][1]


def run_and_store(workers: int = 2, cache_dir=None, folder: str | Path = NOISE_RESULTS_DIR,
                  command: str = "refrig data noise-sensitivity") -> pd.DataFrame:
    """Run the study and store it (both files written after all the runs).

    Returns
    -------
    pandas.DataFrame
        :func:`refrig.tuning.sensitivity.summary` of the runs.
    """
    from refrig.files import file_sha256
    from refrig.report.noise_mismatch import controller_params
    from refrig.tuning.sensitivity import run_sensitivity, summary

    _, params = controller_params(CONTROLLER)
    runs = _stored.on_pool(workers, lambda pool: run_sensitivity(
        params, SPACE, SET, FACTOR, executor=pool, cache_dir=cache_dir))
    path = _params_file()
    meta = {"study": "sensitivity of the chosen ofmpc-adaptive", "command": command,
            "controller": CONTROLLER, "space": SPACE, "set": SET, "factor": FACTOR,
            "params": str(path.relative_to(REPO_ROOT)), "params_sha256": file_sha256(path)}
    _stored.store(runs, meta, folder, RUNS_FILE.name, META_FILE.name)
    return summary(runs)


def load_stored(folder: str | Path = NOISE_RESULTS_DIR) -> tuple[pd.DataFrame, dict]:
    """The stored study: its runs and its metadata."""
    return _stored.load(folder, RUNS_FILE.name, META_FILE.name)


def is_current(meta: dict) -> bool:
    """Whether the stored study is of the parameter file as it is now (its SHA-256)."""
    from refrig.files import file_sha256

    return meta.get("params_sha256") == file_sha256(_params_file())


def recheck(stored: pd.DataFrame, point: str, row: int = 0, rtol: float = 1e-6) -> dict:
    """Run the stored ``point`` (a label of the table) on its ``row``-th condition again.

    Returns
    -------
    dict
        The condition's label, the stored and fresh ``J_c2``, and whether they agree to
        ``rtol`` (the runs are deterministic; the stored numbers have ten digits).
    """
    from refrig.benchmark.uncertainty import condition_of_row
    from refrig.report.noise_mismatch import controller_params
    from refrig.tuning.sensitivity import perturbations
    from refrig.tuning.space import space_controller

    rows = stored[stored["controller"] == point]
    if rows.empty:
        raise ValueError(f"no stored point {point!r}")
    if not 0 <= row < len(rows):
        raise ValueError(f"row = {row}: the point has {len(rows)} conditions (0..{len(rows) - 1})")
    stored_row = rows.iloc[row]
    _, params = controller_params(CONTROLLER)
    moved = {p.label: p.params for p in perturbations(params, SPACE, FACTOR)}
    if point not in moved:
        raise ValueError(f"{point!r} is not a point of the study as it is now "
                         f"({', '.join(moved)})")
    cond = condition_of_row(stored_row.to_dict())
    fresh = float(_stored.rerun(point, (space_controller(SPACE), moved[point]), cond)["J_c2"])
    return {"condition": cond.label, "stored J_c2": float(stored_row["J_c2"]),
            "fresh J_c2": fresh,
            "agree": bool(np.isclose(fresh, float(stored_row["J_c2"]), rtol=rtol, atol=0))}
