"""The stored tuning studies on thirteen schedules, read, re-checked and compared with the targets.

The optimized-tuning chapter reports five searches on ``pid2018`` and the twelve training
scenarios (``make tuning-data-13`` makes them with ``refrig tune`` and ``refrig tune-validate``).
This module names their files once (:data:`THIRTEEN_SCHEDULE_STUDIES`), builds the chapter's
table of them (:func:`thirteen_schedule_table`: each best set re-run on its own training
scenarios, its validation distribution, its J as a fraction of the paper parameters') and says
whether a search meets the chapter's targets (:func:`targets_met`).
"""

from __future__ import annotations

__all__ = ["OVERFIT_MAX", "RATIO_TARGET", "THIRTEEN_SCHEDULE_STUDIES", "StoredStudy",
           "study_values", "targets_met", "thirteen_schedule_table"]

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from refrig.paths import REPO_ROOT, TUNING_RESULTS_DIR

#: The search's target: J on pid2018 at most this fraction of the paper parameters' J, against
#: C1 and against C2.
RATIO_TARGET = 0.8
#: The target against overfitting: the validation median of J over the set's own J on pid2018.
OVERFIT_MAX = 1.25


@dataclass(frozen=True)
class StoredStudy:
    """One stored search and its validation runs.

    Attributes
    ----------
    label : str
        Its name in the chapter's table (e.g. ``"rmpc, balanced"``).
    key : str
        Short key of its numbers in the chapter (``"bal"``).
    stem : str
        Its files are ``<stem>_best.toml`` and ``<stem>_trials.csv``.
    validation : str
        Its validation runs (``refrig tune-validate``), e.g. ``"validation_balanced.csv"``.
    """

    label: str
    key: str
    stem: str
    validation: str

    def best_file(self, folder: str | Path = TUNING_RESULTS_DIR) -> Path:
        """The best parameter set, with the study's provenance."""
        return Path(folder) / f"{self.stem}_best.toml"

    def trials_file(self, folder: str | Path = TUNING_RESULTS_DIR) -> Path:
        """The table of trials."""
        return Path(folder) / f"{self.stem}_trials.csv"

    def validation_file(self, folder: str | Path = TUNING_RESULTS_DIR) -> Path:
        """The validation runs."""
        return Path(folder) / self.validation


#: The five searches on thirteen schedules, in the chapter's order (``make tuning-data-13``).
THIRTEEN_SCHEDULE_STUDIES: tuple[StoredStudy, ...] = (
    StoredStudy("rmpc, balanced", "bal", "rmpc_balanced", "validation_balanced.csv"),
    StoredStudy("rmpc, guarded", "gua", "rmpc_guarded", "validation_guarded.csv"),
    StoredStudy("rmpc + moves, balanced", "mov", "rmpc-moves", "validation_moves.csv"),
    StoredStudy("rmpc + moves, guarded", "mg", "rmpc", "validation.csv"),
    StoredStudy("rmpc-sci, worst", "sci", "rmpc-sci", "validation_sci.csv"),
)


def thirteen_schedule_table(paper_J: Mapping[str, float], executor=None, cache_dir=None,
                            studies: Sequence[StoredStudy] = THIRTEEN_SCHEDULE_STUDIES,
                            folder: str | Path = TUNING_RESULTS_DIR,
                            recheck: Callable | None = None
                            ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Each stored search, re-checked, beside its validation distribution.

    Every best set is run again on its own training scenarios and must give its stored
    objective (``recheck``, default :func:`refrig.tuning.validation.recheck_stored`, raises
    otherwise).

    Parameters
    ----------
    paper_J : mapping
        J of the paper parameters on pid2018: ``"J vs C2"``, ``"J vs C1"``.
    executor, cache_dir
        For the re-runs.
    studies : sequence of StoredStudy
    folder : path
        Where the studies are stored.
    recheck : callable, optional
        ``recheck(best_file, executor=..., cache_dir=...)`` returning an object with
        ``per_scenario`` (dicts with ``scenario``, ``J_c1``, ``J_c2``).

    Returns
    -------
    (table, validation, distribution) : pandas.DataFrame
        ``table``: one row per study (index ``search``): ``aggregate``, ``trials``,
        ``objective``, ``J vs C2 on pid2018``, ``J vs C1 on pid2018``, ``validation median``,
        ``p90``, ``worst``, ``J < 1``, ``failed``, ``pid2018 / paper, vs C2``, ``pid2018 / paper,
        vs C1``, ``median / own pid2018``. ``validation``: the validation runs of the studies'
        best sets (``params`` = the study's label) and of the ``rmpc-sci default`` set where a
        study has it. ``distribution``: :func:`refrig.tuning.validation.distribution` of
        ``validation``.

    Raises
    ------
    ValueError
        If a study's files disagree with its provenance (a trial count, the thirteen training
        scenarios), a validation scenario is among its training scenarios
        (:func:`refrig.tuning.validation.check_training_scenarios`), or its validation runs
        are not on the validation seeds.
    """
    import refrig.tuning as ot
    from refrig.benchmark.scenario import VALIDATION_SEEDS
    from refrig.control.parameters import read_provenance

    recheck = ot.recheck_stored if recheck is None else recheck
    seeds = {f"seed-{s}" for s in VALIDATION_SEEDS}
    rows, runs = {}, []
    for study in studies:
        prov = read_provenance(study.best_file(folder))
        n_trials = len(pd.read_csv(study.trials_file(folder)))
        if n_trials != prov["trials"] or len(prov["scenarios"]) != 13:
            raise ValueError(f"{study.label}: {n_trials} trials stored, {prov['trials']} in its "
                             f"provenance, {len(prov['scenarios'])} scenarios (13 expected)")
        # the one definition of a validation scenario; the files are relative to the repository
        ot.check_training_scenarios([str(REPO_ROOT / s) if s.endswith(".toml") else s
                                     for s in prov["scenarios"]])
        res = recheck(study.best_file(folder), executor=executor, cache_dir=cache_dir)
        pid = next(r for r in res.per_scenario if r["scenario"] == "pid2018")
        val = pd.read_csv(study.validation_file(folder))
        if set(val.scenario) != seeds:
            raise ValueError(f"{study.validation_file(folder)} is not on the validation seeds")
        runs.append(val[val.params == "tuned"].assign(params=study.label))
        if "rmpc-sci default" in set(val.params):
            runs.append(val[val.params == "rmpc-sci default"])
        rows[study.label] = {"aggregate": prov["aggregate"], "trials": n_trials,
                             "objective": prov["J_c2"], "J vs C2 on pid2018": pid["J_c2"],
                             "J vs C1 on pid2018": pid["J_c1"]}
    validation = pd.concat(runs)
    dist = ot.distribution(validation, "J_c2")
    for label, row in rows.items():
        v = validation[validation.params == label].J_c2
        row.update({"validation median": dist.loc[label, "median"],
                    "p90": dist.loc[label, "p90"], "worst": dist.loc[label, "worst"],
                    "J < 1": int((v < 1).sum()), "failed": int(dist.loc[label, "failed"])})
    table = pd.DataFrame(rows).T
    table["pid2018 / paper, vs C2"] = (table["J vs C2 on pid2018"].astype(float)
                                       / paper_J["J vs C2"])
    table["pid2018 / paper, vs C1"] = (table["J vs C1 on pid2018"].astype(float)
                                       / paper_J["J vs C1"])
    table["median / own pid2018"] = (table["validation median"].astype(float)
                                     / table["J vs C2 on pid2018"].astype(float))
    table.index.name = "search"
    return table, validation, dist


def targets_met(row: Mapping[str, float], paper_median: float,
                ratio_target: float = RATIO_TARGET, overfit_max: float = OVERFIT_MAX) -> bool:
    """Whether a search of :func:`thirteen_schedule_table` meets the chapter's targets.

    Its J on pid2018 is at most ``ratio_target`` times the paper parameters' (against C2 and
    C1), its validation median is below the paper parameters' (``paper_median``), and that
    median is at most ``overfit_max`` times its own J on pid2018.

    Examples
    --------
    >>> row = {"pid2018 / paper, vs C2": 0.7, "pid2018 / paper, vs C1": 0.8,
    ...        "validation median": 0.9, "median / own pid2018": 1.2}
    >>> targets_met(row, paper_median=1.0), targets_met(row, paper_median=0.9)
    (True, False)
    """
    return bool(row["pid2018 / paper, vs C2"] <= ratio_target
                and row["pid2018 / paper, vs C1"] <= ratio_target
                and row["validation median"] < paper_median
                and row["median / own pid2018"] <= overfit_max)


def study_values(row: Mapping[str, float]) -> dict[str, float]:
    """The numbers the chapter quotes of a study (a row of :func:`thirteen_schedule_table`), by
    short name: ``pid_c2``, ``pid_c1`` (J on pid2018), ``ratio_c2``, ``ratio_c1`` (as fractions
    of the paper parameters'), ``med`` (validation median), ``med_over_pid``, ``below1`` (the
    validation scenarios with J < 1 against C2).

    Examples
    --------
    >>> row = {"J vs C2 on pid2018": 0.5, "J vs C1 on pid2018": 0.25,
    ...        "pid2018 / paper, vs C2": 0.7, "pid2018 / paper, vs C1": 0.6,
    ...        "validation median": 0.8, "median / own pid2018": 1.6, "J < 1": 40}
    >>> study_values(row)["below1"], study_values(row)["ratio_c1"]
    (40, 0.6)
    """
    quantities = {"pid_c2": "J vs C2 on pid2018", "pid_c1": "J vs C1 on pid2018",
                  "ratio_c2": "pid2018 / paper, vs C2", "ratio_c1": "pid2018 / paper, vs C1",
                  "med": "validation median", "med_over_pid": "median / own pid2018"}
    return {**{q: float(row[col]) for q, col in quantities.items()},
            "below1": int(row["J < 1"])}
