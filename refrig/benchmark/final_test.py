"""The final test set: fifty schedules that no search and no selection may use, run once.

The study keeps three disjoint sets of schedules: the **training** scenarios (seeds 2001-2012,
``refrig.benchmark.scenario.TRAINING_SEEDS``), on which the searches run; the
**validation** scenarios (seeds 1001-1050), which chose among searches and candidates; and this
**final test** set, seeds 3001-3050 (:data:`FINAL_TEST_SEEDS`), drawn by the same generator
(:func:`~refrig.benchmark.scenario.random_scenario`, the margin rule included) and run once, at
the end, for the closing chapter (``refrig data final``). Nothing is chosen on it: ``refrig
tune`` refuses its scenarios (by folder, by name and by content, as it refuses the validation
ones) and its noise seeds (each scenario runs under noise at its own seed), and the selection of
a search's candidates refuses every judged set.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["FINAL_TEST_SEEDS", "final_test_dir", "final_test_header", "final_test_path",
           "final_test_scenarios", "write_final_test_set"]

#: The seeds of the final test scenarios (disjoint from the validation's 1001-1050 and the
#: training's 2001-2012); each is also the noise seed of its scenario's run under noise.
FINAL_TEST_SEEDS = tuple(range(3001, 3051))


def final_test_dir() -> Path:
    """The folder of the stored final test scenarios (``data/generated/scenarios/final_test``)."""
    from refrig.paths import FINAL_TEST_SCENARIOS_DIR

    return FINAL_TEST_SCENARIOS_DIR


def final_test_path(seed: int, folder: str | Path | None = None) -> Path:
    """The file of the final test scenario of ``seed``: ``seed-<seed>.toml``, named as every
    stored scenario set names its files (the name the set writer gives them)."""
    from refrig.benchmark.scenario import validation_path

    return validation_path(seed, final_test_dir() if folder is None else folder)


def final_test_scenarios(folder: str | Path | None = None) -> list[Path]:
    """The final test scenario files, by seed.

    Raises
    ------
    FileNotFoundError
        If one is missing (``refrig data scenarios`` writes them).
    """
    paths = [final_test_path(s, folder) for s in FINAL_TEST_SEEDS]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"{missing[0]}: no such final test scenario ({len(missing)} of "
                                f"{len(paths)} missing; `refrig data scenarios` writes them)")
    return paths


def final_test_header(seed: int) -> str:
    """The comment at the top of a stored final test scenario."""
    from refrig.benchmark.scenario import random_command

    return (f"Final test scenario of seed {seed} (the final test set is seeds "
            f"{FINAL_TEST_SEEDS[0]} to {FINAL_TEST_SEEDS[-1]}; never used by a search or a\n"
            "selection, run once by `refrig data final`). Written by `refrig data scenarios`;\n"
            f"the same scenario, with a shorter header, by `{random_command(seed, 'FILE.toml')}`.\n"
            "Format: see data/input/scenarios/pid2018.toml; "
            "refrig.benchmark.scenario.load_scenario reads it.")


def write_final_test_set(folder: str | Path | None = None, seeds=FINAL_TEST_SEEDS,
                         progress: bool = False) -> list[Path]:
    """Generate the final test scenarios and write them as ``seed-<seed>.toml`` into ``folder``
    (default :func:`final_test_dir`), all of them or none."""
    from refrig.benchmark.scenario import _write_seed_set

    return _write_seed_set(final_test_dir() if folder is None else Path(folder), seeds,
                           "final test", final_test_header, progress)
