"""The search of ``refrig tune``: trials asked, evaluated and told in batches; its tables.

How a search runs (:func:`run_search`): trials are asked, evaluated and told in **batches** of a
fixed size (``batch_size``, not the number of workers). A batch's closed-loop runs go through
:class:`~refrig.tuning.evaluation.Evaluator` on any executor. The same seed and trial count give
the same trials and the same best trial, whatever the executor, the number of workers, the
order in which runs finish, or how often the search was interrupted and resumed (see
:mod:`refrig.tuning.storage`).

Resumption. A search started again on the same storage with the same settings resumes: trials
asked but not told (the batch that was running when it stopped) are evaluated with their stored
parameters and told, and the search goes on until the study has the number of trials asked
for. A failed parameter set is a *failed* trial (``TrialState.FAIL``, with its reason in the
user attribute ``fail_reason``).

With fixed parameters (:attr:`~refrig.tuning.storage.SearchSettings.base_params`), every trial
runs them with its point of the space on top; the trial records its point only.

What a trial records: its parameters, its value, J against the objective's baseline (C2 by
default; with the ``mean`` aggregate that J is the value), per scenario too, and why it failed.
J against the other baseline is not recorded: the search never reads it, and a record of it would
go stale whenever that baseline is re-frozen, while the trials, values and best set would not
change. It is measured where it is reported, on the chosen sets (``refrig tune-validate``).

Its results: :func:`best_trial`, :func:`~refrig.tuning.search.trials_table` (one row per trial, as ``refrig tune
--trials-csv`` writes it), :func:`importances`, :func:`study_from_table` (a study from such a
table, for Optuna's analyses).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from refrig.benchmark.sweeps import RunOutcome, RunSpec, run_spec
from refrig.tuning.evaluation import Evaluation, Evaluator
from refrig.tuning.space import SearchError, distributions, space_dimensions, spaces, to_params
from refrig.tuning.storage import OBJECTIVES, SearchSettings, batch_sampler, open_study, trial_seed
from refrig.tuning.storage_files import check_storage_file, study_lock
from refrig.tuning.validation import check_training_scenarios

if TYPE_CHECKING:
    import optuna

__all__ = ["best_trial", "check_run_inputs", "importances", "run_search", "study_from_table",
           "trials_table"]


def _finished(trial) -> bool:
    from optuna.trial import TrialState

    return trial.state in (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED)


def run_search(settings: SearchSettings, n_trials: int, storage=None,
               executor: Executor | None = None, cache_dir: str | Path | None = None,
               cache: bool = True, progress: bool = True,
               on_batch: Callable[[optuna.Study], None] | None = None,
               worker: Callable[[RunSpec], RunOutcome] = run_spec) -> optuna.Study:
    """Run (or resume) a search until its study has ``n_trials`` finished trials.

    Parameters
    ----------
    settings : SearchSettings
    n_trials : int
        Total number of trials of the study (not additional ones).
    storage : path or optuna storage, optional
        Where the study lives (:func:`~refrig.tuning.storage.open_storage`); default in memory (no resumption).
    executor : concurrent.futures.Executor, optional
        Where the runs execute (:func:`~refrig.benchmark.sweeps.run_many`'s default if None).
    cache_dir, cache
        The run cache (:func:`~refrig.benchmark.sweeps.run_many`).
    progress : bool
        A tqdm bar over the trials with the best J so far.
    on_batch : callable, optional
        Called with the study after every batch is told.
    worker : callable
        The worker of :func:`~refrig.benchmark.sweeps.run_many` (default :func:`refrig.benchmark.sweeps.run_spec`).

    Returns
    -------
    optuna.Study

    Raises
    ------
    SearchError
        Before any storage is made or changed, for inputs that cannot be used
        (:func:`check_run_inputs`, a reference run that fails); for a storage another search
        holds (:func:`~refrig.tuning.storage_files.study_lock`) or that is damaged
        (:func:`~refrig.tuning.storage_files.check_storage_file`; a journal cut short is
        repaired); for stored settings that differ.
    """
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise SearchError(f"--trials must be an integer >= 1, got {n_trials!r}")
    check_training_scenarios(settings.scenarios)
    check_run_inputs(settings.scenarios, settings.plant)
    evaluator = Evaluator(conditions=settings.conditions(), plant=settings.plant,
                          executor=executor, cache_dir=cache_dir, cache=cache, worker=worker,
                          controller=settings.controller, aggregate=settings.aggregate)
    if not isinstance(storage, str | Path):
        return _search(settings, n_trials, open_study(settings, storage), evaluator, progress,
                       on_batch)
    with study_lock(storage):
        check_storage_file(storage)
        if not Path(storage).is_file() or Path(storage).stat().st_size == 0:
            # a new study: its references first, so that a scenario or a plant that cannot be
            # run leaves no storage behind (a corrected command would find "other settings")
            evaluator.condition_references()
        study = open_study(settings, storage)
        return _search(settings, n_trials, study, evaluator, progress, on_batch)


def check_run_inputs(scenarios, plant: str) -> None:
    """Refuse runs whose inputs cannot be used, before any run starts: a scenario that does not
    load, a plant factory that cannot be imported (importing it is what the user asked for).

    Raises
    ------
    ValueError
        One line naming the scenario file or ``--plant`` and the reason.
    """
    from refrig.benchmark.scenario import load_scenario
    from refrig.control.protocol import ControllerError, import_object

    for scenario in scenarios:
        load_scenario(scenario)
    try:
        import_object(plant, "plant")
    except ControllerError as exc:
        raise SearchError(f"--plant {plant}: {exc}") from None


def _search(settings: SearchSettings, n_trials: int, study, evaluator: Evaluator,
            progress: bool, on_batch) -> optuna.Study:
    """The loop of :func:`run_search` on an opened study."""
    from optuna.trial import TrialState
    from tqdm.auto import tqdm

    dists = distributions(space_dimensions(settings.space))
    fixed = settings.base()
    B = settings.batch_size
    trials = study.get_trials(deepcopy=False)
    done = sum(_finished(t) for t in trials)
    bar = tqdm(total=n_trials, initial=min(done, n_trials), desc=f"{settings.study_name}",
               unit="trial", disable=not progress)
    try:
        _show_best(bar, study, n_trials)
        while done < n_trials:
            start = (done // B) * B
            end = min(start + B, n_trials)
            # ask the batch's missing trials (a resumed batch may have some already)
            while True:
                trials = study.get_trials(deepcopy=False)
                waiting = [t.number for t in trials if t.state == TrialState.WAITING]
                number = min(waiting) if waiting else len(trials)
                if number >= end:
                    break
                study.sampler = batch_sampler(settings.sampler,
                                               trial_seed(settings.seed, number), B, start)
                trial = study.ask(fixed_distributions=dists)
                if trial.number != number:
                    raise SearchError(f"trial {trial.number} asked where {number} was expected "
                                      "(is another search writing to the same storage?)")
            trials = study.get_trials(deepcopy=False)
            todo = [t for t in trials
                    if start <= t.number < end and t.state == TrialState.RUNNING]
            todo.sort(key=lambda t: t.number)
            results = evaluator.evaluate([{**fixed, **to_params(t.params, settings.space)}
                                          for t in todo],
                                         desc=f"trials {start}-{end - 1}")
            for t, res in zip(todo, results, strict=True):
                _tell(study, t, res)
            done = sum(_finished(t) for t in study.get_trials(deepcopy=False))
            bar.update(min(done, n_trials) - bar.n)
            _show_best(bar, study, n_trials)
            if on_batch is not None:
                on_batch(study)
    finally:
        bar.close()
    return study


def _tell(study, frozen, res: Evaluation) -> None:
    from optuna.trial import TrialState

    storage = study._storage
    objective = study.user_attrs["settings"]["objective"]
    # only J against the objective's baseline (the module's docstring says why)
    other = set(OBJECTIVES) - {objective}
    v = res.J[objective]
    storage.set_trial_user_attr(frozen._trial_id, objective, None if math.isnan(v) else v)
    storage.set_trial_user_attr(frozen._trial_id, "per_scenario", [
        {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()
         if k not in other}
        for r in res.per_scenario])
    if res.fail_reason is not None:
        storage.set_trial_user_attr(frozen._trial_id, "fail_reason", res.fail_reason)
        study.tell(frozen.number, state=TrialState.FAIL)
    else:
        study.tell(frozen.number, res.J[objective])


def _show_best(bar, study, n_trials: int) -> None:
    best = best_trial(study, n_trials, missing_ok=True)
    bar.set_postfix_str("best J -" if best is None else f"best J {best.value:.4f} "
                        f"(trial {best.number})")


def best_trial(study, n_trials: int | None = None, missing_ok: bool = False):
    """The completed trial with the lowest value among the first ``n_trials`` (all if None);
    ties go to the lower trial number.

    Raises
    ------
    SearchError
        If no trial completed (unless ``missing_ok``: then None).
    """
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            if n_trials is None or t.number < n_trials]
    if not done:
        if missing_ok:
            return None
        raise SearchError("no trial of the search completed")
    return min(done, key=lambda t: (t.value, t.number))


def trials_table(study, n_trials: int | None = None) -> pd.DataFrame:
    """One row per trial: ``number``, ``state``, the searched values, ``value``, J against the
    objective's baseline (``J_c2`` or ``J_c1``, the study's objective), ``fail_reason``,
    ``origin`` and ``best_so_far`` (the running minimum of the objective)."""
    objective = study.user_attrs["settings"]["objective"]
    rows = []
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        if n_trials is not None and t.number >= n_trials:
            continue
        rows.append({"number": t.number, "state": t.state.name, **t.params,
                     "value": t.value if t.value is not None else math.nan,
                     objective: _num(t.user_attrs.get(objective)),
                     "fail_reason": t.user_attrs.get("fail_reason", ""),
                     "origin": t.user_attrs.get("origin", "sampler")})
    table = pd.DataFrame(rows)
    if not table.empty:
        table["best_so_far"] = table["value"].where(table["state"] == "COMPLETE").cummin()
    return table


def _num(x) -> float:
    return math.nan if x is None else float(x)


def importances(study) -> pd.Series:
    """Optuna's parameter importances (PED-ANOVA, deterministic) of the completed trials,
    largest first."""
    import optuna
    from optuna.importance import PedAnovaImportanceEvaluator

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        imp = optuna.importance.get_param_importances(
            study, evaluator=PedAnovaImportanceEvaluator())
    return pd.Series(imp, name="importance").sort_values(ascending=False)


def study_from_table(table: pd.DataFrame) -> optuna.Study:
    """An in-memory study of the completed trials of a :func:`~refrig.tuning.search.trials_table` (e.g. read back
    from its CSV), for Optuna's analyses."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # the largest space whose dimensions are all columns of the table
    space = max((sp for sp in map(space_dimensions, spaces())
                 if all(d.name in table for d in sp)), key=len)
    dists = distributions(space)
    study = optuna.create_study(direction="minimize")
    for _, r in table[table["state"] == "COMPLETE"].iterrows():
        params = {d.name: int(r[d.name]) if d.integer else float(r[d.name]) for d in space}
        study.add_trial(optuna.trial.create_trial(params=params, distributions=dists,
                                                  value=float(r["value"])))
    return study
