"""What the stored studies of run conditions share (:mod:`~refrig.report.final_test`,
:mod:`~refrig.report.baseline_rules`): the runs on a process pool, then the runs' table and the
metadata written atomically, both after all the runs, and read back."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd


def run_and_store(entries: Mapping[str, tuple[str, Mapping]], conditions: Sequence, meta: dict,
                  folder: str | Path, runs_name: str, meta_name: str, workers: int = 2,
                  cache_dir=None) -> pd.DataFrame:
    """:func:`refrig.benchmark.uncertainty.run_conditions` of ``entries`` on ``conditions``
    with ``workers`` processes, stored as ``folder/runs_name`` and ``folder/meta_name``."""
    from refrig.benchmark.sweeps import LazyProcessPool
    from refrig.benchmark.uncertainty import run_conditions
    from refrig.files import write_text_atomic

    pool = LazyProcessPool(workers)
    try:
        runs = run_conditions(entries, conditions, executor=pool, cache_dir=cache_dir)
    finally:
        pool.shutdown()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(runs.to_csv(index=False, float_format="%.10g"), folder / runs_name)
    write_text_atomic(json.dumps(meta, indent=2) + "\n", folder / meta_name)
    return runs


def load(folder: str | Path, runs_name: str, meta_name: str) -> tuple[pd.DataFrame, dict]:
    """A stored study: its runs and its metadata."""
    folder = Path(folder)
    return (pd.read_csv(folder / runs_name), json.loads((folder / meta_name).read_text()))
