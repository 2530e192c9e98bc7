"""How a parameter set is judged: closed-loop runs in conditions, J against C1 and C2, combined.

An :class:`Evaluator` runs a controller's parameter sets in *conditions*
(:class:`~refrig.benchmark.uncertainty.Condition`: a scenario, clean or under a noise seed, on the
nominal plant or a plant file; by default each scenario clean) through
:func:`refrig.benchmark.sweeps.run_many`, on any :class:`concurrent.futures.Executor` (a local
process pool, a Dask ``distributed`` client's executor, ...), cached on disk like every other
sweep. The references C1 and C2 run in every condition with its noise seed and plant (common
random numbers); J is on the plant's true outputs
(:attr:`~refrig.benchmark.sweeps.RunOutcome.indices`), and the J of the conditions combine by
one of :data:`AGGREGATES`.

Failures. A run that fails (the plant leaves its valid region, the controller cannot be built
with the parameters, J is not finite) or in which the QP solver failed at any step makes the
parameter set *failed* (:attr:`Evaluation.fail_reason`), never a good value. On a plant file
that cannot hold a scenario's initial references, that condition's runs, the references'
included, fail with ``UnreachableStart``
(:attr:`~refrig.benchmark.sweeps.RunOutcome.unreachable`): the condition is left out of J and
flagged ``unreachable`` in its row, not a failure; a parameter set none of whose conditions is
held is failed with that reason. An executor that breaks (a worker killed) raises instead: the
search stops, and the trials are evaluated again when it resumes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from refrig.benchmark.sweeps import DEFAULT_PLANT, RunOutcome, RunSpec, run_many, run_spec
from refrig.benchmark.uncertainty import Condition
from refrig.tuning.guideline import j_values
from refrig.tuning.space import SearchError

__all__ = [
    "AGGREGATES",
    "FIXED_PARAMS",
    "GUARD_RATIO",
    "Evaluation",
    "Evaluator",
    "aggregate",
    "fixed_params",
    "run_failure",
]

#: Controller keyword arguments of every run of a search, for the controllers whose factory
#: takes them (no predicted trajectories kept: faster, the same control). The same as
#: :class:`refrig.tuning.guideline.Study`'s, so the runs share the cache.
FIXED_PARAMS = {"keep_predictions": False}


def fixed_params(controller: str, fixed: Mapping) -> dict:
    """The entries of ``fixed`` that the factory of ``controller`` takes (all of them for a
    factory with ``**kwargs``, as the project's MPCs have)."""
    import inspect

    from refrig.benchmark.registry import controller_factory

    try:
        sig = inspect.signature(controller_factory(controller))
    except (TypeError, ValueError):
        return dict(fixed)
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return dict(fixed)
    return {k: v for k, v in fixed.items() if k in sig.parameters}

#: Error types of an executor that broke (not a property of the trial): the search stops and the
#: trial is evaluated again on resumption.
_EXECUTOR_ERRORS = ("BrokenProcessPool", "BrokenExecutor", "KilledWorker", "CancelledError",
                    "CommClosedError", "FutureCancelledError")

#: How the J of the training scenarios combine into the minimized value:
#: ``mean`` (their mean), ``worst`` (their largest), ``balanced`` (the larger of J on the first
#: scenario, the benchmark, and the mean J on the others: a set must be good on the benchmark
#: and on average elsewhere, and neither can buy the other), ``guarded`` (the larger of J on
#: the first scenario and the median J on the others over :data:`GUARD_RATIO`: the benchmark's
#: J, as low as it can be while the others' median stays within that ratio of it).
AGGREGATES = ("mean", "worst", "balanced", "guarded")
#: The ratio of the ``guarded`` aggregate: the optimized-tuning chapter's bound against
#: overfitting (a median elsewhere at most 1.25 times the benchmark's J).
GUARD_RATIO = 1.25


def aggregate(values: Sequence[float], how: str = "mean") -> float:
    """Combine per-scenario J into one value (:data:`AGGREGATES`).

    Examples
    --------
    >>> aggregate([0.7, 1.0, 0.8], "mean"), aggregate([0.7, 1.0, 0.8], "worst")
    (0.8333333333333334, 1.0)
    >>> aggregate([0.7, 1.0, 0.8], "balanced")  # max(0.7, mean(1.0, 0.8))
    0.9
    >>> aggregate([0.95], "balanced")
    0.95
    >>> aggregate([0.7, 1.0, 0.8, 2.0], "guarded")  # max(0.7, median(1.0, 0.8, 2.0) / 1.25)
    0.8
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        raise ValueError("no values to aggregate")
    if how == "mean":
        return float(np.mean(v))
    if how == "worst":
        return float(np.max(v))
    if how == "balanced":
        return float(max(v[0], np.mean(v[1:]))) if v.size > 1 else float(v[0])
    if how == "guarded":
        if v.size == 1:
            return float(v[0])
        if not np.all(np.isfinite(v)):
            return math.nan  # a failed run is not hidden by the median
        return float(max(v[0], np.median(v[1:]) / GUARD_RATIO))
    raise SearchError(f"aggregate must be one of {AGGREGATES}, got {how!r}")


@dataclass
class Evaluation:
    """The result of one parameter set on the conditions of an evaluator.

    Attributes
    ----------
    J : dict
        ``{"J_c1": value, "J_c2": value}``: the conditions' J combined by the evaluator's
        aggregate, over the conditions whose plant holds the scenario (NaN if any run failed).
    per_scenario : list of dict
        One row per condition (:class:`~refrig.benchmark.uncertainty.Condition`), in the
        evaluator's order: ``scenario``, ``J_c1``, ``J_c2``, ``solver_failures``,
        ``median_solve_time_s``; a search with noise or plant files adds ``noise_seed``,
        ``plant_file`` (None where they do not apply) and ``unreachable`` (True: the plant cannot
        hold the scenario's initial references, the condition is left out of J).
    fail_reason : str or None
        Why the parameter set counts as failed (first failing condition), or None.
    """

    J: dict
    per_scenario: list
    fail_reason: str | None = None


def run_failure(outcome: RunOutcome) -> str | None:
    """Why a run counts as failed (its error, or the solver's failures), or None."""
    if not outcome.ok:
        return (outcome.error or "failed").splitlines()[0]
    n = outcome.stats.get("failures", 0)
    if n:
        return f"the QP solver failed at {n} steps"
    return None


def _executor_broke(outcome: RunOutcome) -> bool:
    head = (outcome.error or "").split(":", 1)[0]
    return not outcome.ok and not outcome.cacheable and head in _EXECUTOR_ERRORS


@dataclass
class Evaluator:
    """Runs a controller's parameter sets in conditions through
    :func:`~refrig.benchmark.sweeps.run_many`, with J against C1 and C2.

    The C1 and C2 runs of every condition are made once (on first use) and kept; they have the
    condition's noise seed and plant (common random numbers, :mod:`refrig.tuning.conditions`).
    A condition whose plant cannot hold its scenario's initial references (the references'
    runs are :attr:`~refrig.benchmark.sweeps.RunOutcome.unreachable`) is left out of J and
    flagged in its row; a parameter set all of whose conditions are so is failed.

    Parameters
    ----------
    scenarios : sequence of str
        Without ``conditions``: one condition per scenario, clean, on the plant of
        ``plant_params`` (the nominal one if None).
    plant : str
    plant_params : str, optional
        A plant parameter file: every run of the ``scenarios`` conditions, C1's and C2's
        included, is on the plant built from it
        (:attr:`~refrig.benchmark.sweeps.RunSpec.plant_params`).
    conditions : sequence of Condition, optional
        The conditions (e.g. :func:`~refrig.benchmark.uncertainty.condition_product`); replace
        ``scenarios`` and ``plant_params``.
    executor : concurrent.futures.Executor, optional
        Passed to :func:`~refrig.benchmark.sweeps.run_many` (default there: a process pool per call).
    cache_dir, cache, progress
        As for :func:`~refrig.benchmark.sweeps.run_many`.
    fixed : mapping
        Controller keyword arguments added to every run whose controller's factory takes them
        (:func:`~refrig.tuning.evaluation.fixed_params`).
    worker : callable
        ``worker(spec) -> RunOutcome`` (:func:`~refrig.benchmark.sweeps.run_many`'s; tests replace it).
    controller : str
        The registered controller the parameter sets are for.
    aggregate : str
        How the conditions' J combine (:func:`aggregate`).
    """

    scenarios: Sequence[str] = ("pid2018",)
    plant: str = DEFAULT_PLANT
    executor: Executor | None = None
    plant_params: str | None = None
    cache_dir: str | Path | None = None
    cache: bool = True
    progress: bool = False
    fixed: Mapping = field(default_factory=lambda: dict(FIXED_PARAMS))
    worker: Callable[[RunSpec], RunOutcome] = run_spec
    controller: str = "rmpc"
    aggregate: str = "mean"
    conditions: Sequence[Condition] | None = None
    _refs: dict | None = field(default=None, init=False, repr=False)

    def __post_init__(self):
        # the rows of a search with noise or plant files say which condition they are
        self._detailed = self.conditions is not None and any(
            c.seed is not None or c.plant_params is not None for c in self.conditions)
        if self.conditions is None:
            self.conditions = tuple(Condition(s, plant_params=self.plant_params)
                                    for s in self.scenarios)
        else:
            self.conditions = tuple(self.conditions)
            if not self.conditions:
                raise SearchError("an evaluator needs at least one condition")

    def _run(self, specs, desc):
        return run_many(specs, executor=self.executor, cache_dir=self.cache_dir,
                        cache=self.cache, progress=self.progress, desc=desc,
                        worker=self.worker)

    def references(self) -> dict:
        """``{scenario: {"c1": raw indices, "c2": raw indices}}`` of an evaluator with one
        condition per scenario (the indices None where the plant cannot hold the scenario).

        Raises
        ------
        ValueError
            If a scenario has several conditions (then :meth:`condition_references`).
        SearchError
            If a reference run fails otherwise (a ValueError: the scenario or the plant cannot
            be run; its first line).
        """
        scenarios = [c.scenario for c in self.conditions]
        if len(set(scenarios)) != len(scenarios):
            raise ValueError("the evaluator has several conditions per scenario: its "
                             "references are condition_references()")
        return {c.scenario: {"c1": None, "c2": None} if r is None else r
                for c, r in self.condition_references().items()}

    def condition_references(self) -> dict:
        """``{condition: {"c1": raw indices, "c2": raw indices}}``; a condition whose plant
        cannot hold its scenario maps to None.

        Raises
        ------
        SearchError
            If a reference run fails otherwise (a ValueError: the scenario or the plant cannot
            be run; its first line).
        """
        if self._refs is None:
            specs = [c.spec(k, self.plant) for c in self.conditions for k in ("c1", "c2")]
            out = self._run(specs, "C1, C2")
            refs: dict = {}
            for i, c in enumerate(self.conditions):
                pair = out[2 * i:2 * i + 2]
                if any(o.unreachable for o in pair):
                    refs[c] = None
                    continue
                for o in pair:
                    if not o.ok:  # the scenario's or the plant's fault: one line
                        first = (o.error or "failed").splitlines()[0]
                        raise SearchError(f"reference run {o.spec.controller} on {c.label} "
                                          f"failed: {first}")
                refs[c] = {o.spec.controller: o.indices for o in pair}
            self._refs = refs
        return self._refs

    def spec(self, params: Mapping, scenario: str | Condition,
             controller: str | None = None) -> RunSpec:
        """The run spec of a parameter set in a condition (a scenario name: clean, on the
        evaluator's ``plant_params``), of the evaluator's controller unless another is named."""
        controller = controller or self.controller
        cond = scenario if isinstance(scenario, Condition) else Condition(
            scenario, plant_params=self.plant_params)
        return cond.spec(controller, self.plant,
                         **{**fixed_params(controller, self.fixed), **params})

    def evaluate(self, param_sets: Sequence[Mapping], desc: str = "trials"
                 ) -> list[Evaluation]:
        """Evaluate parameter sets (all runs in one :func:`~refrig.benchmark.sweeps.run_many` call).

        Raises
        ------
        RuntimeError
            If the executor broke (a run did not complete for a reason that is not the run's).
        """
        refs = self.condition_references()
        conds = self.conditions
        specs = [self.spec(p, c) for p in param_sets for c in conds]
        out = self._run(specs, desc)
        broke = [o for o in out if _executor_broke(o)]
        if broke:
            raise RuntimeError(f"the executor failed ({broke[0].error.splitlines()[0]}); the "
                               "trials are kept as running and evaluated again on resumption")
        n = len(conds)
        return [self._evaluation(out[i * n:(i + 1) * n], refs) for i in range(len(param_sets))]

    def _evaluation(self, outcomes: Sequence[RunOutcome], refs: dict) -> Evaluation:
        rows, reason, unreachable = [], None, None
        for c, o in zip(self.conditions, outcomes, strict=True):
            lost = refs[c] is None or o.unreachable
            why = run_failure(o)
            if lost:
                unreachable = unreachable or f"{c.label}: {why or 'UnreachableStart'}"
            else:
                reason = reason or (None if why is None else f"{c.label}: {why}")
            j = ({"J_c1": math.nan, "J_c2": math.nan} if lost else j_values(o, refs[c]))
            row = {"scenario": c.scenario}
            if self._detailed:
                row |= {"noise_seed": c.seed, "plant_file": c.plant_params,
                        "unreachable": lost}
            rows.append(row | j | {
                "solver_failures": o.stats.get("failures", math.nan),
                "median_solve_time_s": o.stats.get("median_solve_time_s", math.nan)})
        kept = [r for r, c, o in zip(rows, self.conditions, outcomes, strict=True)
                if not (refs[c] is None or o.unreachable)]
        if not kept:
            reason = reason or unreachable or "no condition to judge"
        means = ({k: aggregate([r[k] for r in kept], self.aggregate) for k in ("J_c1", "J_c2")}
                 if kept else {"J_c1": math.nan, "J_c2": math.nan})
        if reason is None and not all(math.isfinite(v) for v in means.values()):
            reason = "J is not finite"
        if reason is not None:
            means = {k: math.nan for k in means}
        return Evaluation(J=means, per_scenario=rows, fail_reason=reason)
