"""What the stored studies of run conditions share (:mod:`~refrig.report.final_test`,
:mod:`~refrig.report.baseline_rules`, :mod:`~refrig.report.noise_sensitivity`): the runs on a
process pool, then the runs' table and the metadata written atomically, both after all the runs,
and read back; and one stored run made again, to re-check it (also
:mod:`~refrig.report.noise_mismatch`, :mod:`~refrig.report.noise_designs`)."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import pandas as pd


def run_and_store(entries: Mapping[str, tuple[str, Mapping]], conditions: Sequence, meta: dict,
                  folder: str | Path, runs_name: str, meta_name: str, workers: int = 2,
                  cache_dir=None) -> pd.DataFrame:
    """:func:`refrig.benchmark.uncertainty.run_conditions` of ``entries`` on ``conditions``
    with ``workers`` processes, stored as ``folder/runs_name`` and ``folder/meta_name``."""
    from refrig.benchmark.uncertainty import run_conditions

    runs = on_pool(workers, lambda pool: run_conditions(entries, conditions, executor=pool,
                                                        cache_dir=cache_dir))
    store(runs, meta, folder, runs_name, meta_name)
    return runs


def on_pool(workers: int, work: Callable):
    """``work(pool)`` on a process pool of ``workers`` processes, shut down after it."""
    from refrig.benchmark.sweeps import LazyProcessPool

    pool = LazyProcessPool(workers)
    try:
        return work(pool)
    finally:
        pool.shutdown()


def store(runs: pd.DataFrame, meta: dict, folder: str | Path, runs_name: str,
          meta_name: str) -> None:
    """Write a study's runs and metadata as ``folder/runs_name`` and ``folder/meta_name``, each
    atomically."""
    from refrig.files import write_text_atomic

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(runs.to_csv(index=False, float_format="%.10g"), folder / runs_name)
    write_text_atomic(json.dumps(meta, indent=2) + "\n", folder / meta_name)


def rerun(label: str, entry: tuple[str, Mapping], condition) -> pd.Series:
    """The fresh row of ``label`` (a controller ``entry``, ``(name, params)``) run on one
    condition of :mod:`refrig.benchmark.uncertainty` (C1 and C2 with it, for its J)."""
    from refrig.benchmark.uncertainty import run_conditions

    table = run_conditions({label: entry}, [condition], progress=False)
    return table[table["controller"] == label].iloc[0]


def load(folder: str | Path, runs_name: str, meta_name: str) -> tuple[pd.DataFrame, dict]:
    """A stored study: its runs and its metadata."""
    folder = Path(folder)
    return (pd.read_csv(folder / runs_name), json.loads((folder / meta_name).read_text()))
