"""Optimized tuning of the RMPC with conditional integral: an Optuna search, run on any executor.

The paper tunes ``W_y`` and ``K_I`` by trial and error and names an optimized search as future
work. This module does that search with Optuna over the parameters of ``rmpc``
(:data:`RMPC_SPACE`: the ratio of the ``W_y`` entries, ``K_I``, ``e_th``, ``N_p``, ``N_u`` and a
scale of the observer poles) or of ``rmpc-sci`` (:data:`RMPC_SCI_SPACE`: the same and the two
parameters of its settled condition and the move weights; :data:`RMPC_MOVES_SPACE` is ``rmpc``'s
with the move weights), minimizing J against C2 (the paper's stronger baseline; J against C1 is
recorded too) on one or more training scenarios, combined by one of :data:`AGGREGATES`, and
evaluates what it finds on scenarios it never saw (:func:`evaluate_on`, :func:`distribution`,
:func:`benchmark_front`).

How a search runs (:func:`run_search`)
--------------------------------------
Trials are asked, evaluated and told in **batches** of a fixed size (``batch_size``, not the
number of workers). A batch's closed-loop runs go through :func:`refrig.benchmark.sweeps.run_many`
on any :class:`concurrent.futures.Executor`: a local process pool, a Dask ``distributed``
client's executor (``Client.get_executor()``), or anything else with ``submit``; runs are cached
on disk like every other sweep.

Determinism. The parameters of trial ``n`` are a function of the seed, of ``n`` and of the
results of the trials of the *earlier batches* only:

* the sampler that proposes trial ``n`` is made afresh with a seed drawn from
  ``(seed, n)`` (:func:`trial_seed`), so no random state lives in the process;
* it sees only the trials numbered below the start of ``n``'s batch (:class:`_BatchSampler`),
  whatever else the storage holds at that moment;
* the batch is told in trial-number order.

So the same seed and trial count give the same trials and the same best trial, whatever the
executor, the number of workers, the order in which runs finish, or how often the search was
interrupted and resumed.

Storage and resumption. The study lives in an Optuna storage (:func:`open_storage`): a
journal file (``*.journal``, the default: plain text, append-only) or SQLite (``*.db``). A search
started again on the same storage with the same settings resumes: trials asked but not told
(the batch that was running when it stopped) are evaluated with their stored parameters and
told, and the search goes on until the study has the number of trials asked for. Settings that
differ from the stored study's are refused (:class:`SearchError`).

Failures. A run that fails (the plant leaves its valid region, the controller cannot be built
with the parameters, J is not finite) or in which the QP solver failed at any step is a
*failed* trial (``TrialState.FAIL``, with its reason in the user attribute ``fail_reason``),
never a good value. An executor that breaks (a worker killed) stops the search instead: its
trials stay "running" and are evaluated again when the search resumes.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from refrig.benchmark.scenario import VALIDATION_SEEDS
from refrig.benchmark.sweeps import DEFAULT_PLANT, RunOutcome, RunSpec, run_many, run_spec
from refrig.study.tuning import PAPER_PARAMS, j_values

if TYPE_CHECKING:
    import optuna

#: Samplers :func:`run_search` can use.
SAMPLERS = ("tpe", "cmaes")

#: Objectives (the mean over the training scenarios of J against this reference).
OBJECTIVES = ("J_c2", "J_c1")

#: Trials of the same batch are asked together, evaluated in parallel, told together.
DEFAULT_BATCH_SIZE = 8

#: The observer poles the pole scale multiplies (the paper's).
BASE_POLES = tuple(float(p) for p in PAPER_PARAMS["observer_poles"])

#: RMPC keyword arguments of every run of a search (no predicted trajectories kept: faster, the
#: same control). The same as :class:`refrig.study.tuning.Study`'s, so the runs share the cache.
FIXED_PARAMS = {"keep_predictions": False}

#: Error types of an executor that broke (not a property of the trial): the search stops and the
#: trial is evaluated again on resumption.
_EXECUTOR_ERRORS = ("BrokenProcessPool", "BrokenExecutor", "KilledWorker", "CancelledError",
                    "CommClosedError", "FutureCancelledError")


class SearchError(ValueError):
    """Settings that do not fit the stored study, or a search that cannot start."""


# --- the search space -----------------------------------------------------------------------


@dataclass(frozen=True)
class Dimension:
    """One searched quantity.

    Parameters
    ----------
    name : str
        Optuna parameter name.
    low, high : float
        Range searched (both ends included).
    log : bool
        Searched on a log scale.
    integer : bool
        Integer-valued.
    unit : str
    meaning : str
        What it sets in the controller.
    """

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False
    unit: str = ""
    meaning: str = ""

    def distribution(self):
        """The Optuna distribution of this dimension."""
        from optuna.distributions import FloatDistribution, IntDistribution

        if self.integer:
            return IntDistribution(int(self.low), int(self.high), log=self.log)
        return FloatDistribution(float(self.low), float(self.high), log=self.log)


#: The search space of ``rmpc``. ``W_y`` enters as the ratio of its entries: the cost has no
#: input weight, so scaling ``W_y`` leaves the optimal control unchanged (the tuning chapter
#: shows J constant along the diagonals of its W_y grid); ``W_y = (ratio, 1)``.
RMPC_SPACE: tuple[Dimension, ...] = (
    Dimension("W_y_ratio", 0.05, 20.0, log=True, meaning="W_y = (ratio, 1)"),
    Dimension("K_I_1", 0.01, 3.0, log=True, meaning="K_I entry 1 (Tsec_evap_out)"),
    Dimension("K_I_2", 0.01, 3.0, log=True, meaning="K_I entry 2 (TSH)"),
    Dimension("e_th_1", 0.005, 1.0, log=True, unit="°C", meaning="e_th entry 1"),
    Dimension("e_th_2", 0.01, 3.0, log=True, unit="K", meaning="e_th entry 2"),
    Dimension("N_p_s", 4.0, 30.0, unit="s", meaning="prediction horizon N_p"),
    Dimension("N_u", 1, 15, integer=True, meaning="control intervals on the horizon"),
    Dimension("pole_scale", 0.25, 4.0, log=True,
              meaning="observer poles = scale x the paper's poles, 1/s"),
)

#: The search space of ``rmpc-sci`` (:func:`refrig.control.rmpc_variants.make_rmpc_sci`): that
#: of ``rmpc``, the two parameters of the settled condition, the window and the tolerance (as a
#: ratio to ``e_th``, the form of ``rmpc-sci``'s default ``settle_tol = 0.4 e_th``), and the
#: weights of the input moves ``W_du`` (:class:`refrig.control.mpc.RMPC`), which the paper's
#: cost does not have: without them the output-only cost asks for deadbeat-like moves, which
#: ring on the plant that the identified model only approximates. Their lower end, 1e-6, is
#: negligible against the output terms (the warm start uses it for "no weight").
RMPC_SCI_SPACE: tuple[Dimension, ...] = RMPC_SPACE + (
    Dimension("settle_window", 5, 60, integer=True, unit="samples",
              meaning="samples over which a settled error must stay within settle_tol"),
    Dimension("settle_tol_ratio", 0.05, 2.0, log=True,
              meaning="settle_tol = ratio x e_th"),
    Dimension("W_du_1", 1e-6, 1e-2, log=True, unit="1/%²",
              meaning="weight of the valve moves"),
    Dimension("W_du_2", 1e-6, 1e-2, log=True, unit="1/Hz²",
              meaning="weight of the compressor-speed moves"),
)
#: The move weight that stands for "none" in a point of :data:`RMPC_SCI_SPACE`.
NO_MOVE_WEIGHT = 1e-6

#: ``rmpc``'s space with the two move weights of :data:`RMPC_SCI_SPACE`: the paper's
#: controller with the one knob its cost lacks (``refrig tune --space rmpc-moves``).
RMPC_MOVES_SPACE: tuple[Dimension, ...] = RMPC_SPACE + RMPC_SCI_SPACE[-2:]

#: The search spaces ``refrig tune`` knows, by name; a controller's own space has its name.
SPACES: dict[str, tuple[Dimension, ...]] = {"rmpc": RMPC_SPACE, "rmpc-sci": RMPC_SCI_SPACE,
                                            "rmpc-moves": RMPC_MOVES_SPACE}
#: The controller each space's points are parameters of.
SPACE_CONTROLLER = {"rmpc": "rmpc", "rmpc-sci": "rmpc-sci", "rmpc-moves": "rmpc"}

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


def space_of(controller: str) -> tuple[Dimension, ...]:
    """The search space of a controller, or a space of :data:`SPACES` by name.

    Raises
    ------
    SearchError
        If the controller has none.
    """
    try:
        return SPACES[controller]
    except KeyError:
        raise SearchError(f"--controller {controller}: no search space (controllers with "
                          f"one: {', '.join(sorted(set(SPACE_CONTROLLER.values())))})") from None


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


def distributions(space: Sequence[Dimension] = RMPC_SPACE) -> dict:
    """``{name: optuna distribution}`` of a space."""
    return {d.name: d.distribution() for d in space}


def to_params(values: Mapping[str, float]) -> dict:
    """The controller keyword arguments of a point of a space of :data:`SPACES` (a point of
    :data:`RMPC_SCI_SPACE` has ``settle_window`` and ``settle_tol_ratio`` too, and one of it or
    of :data:`RMPC_MOVES_SPACE` ``W_du_1`` and ``W_du_2``).

    Examples
    --------
    >>> to_params({"W_y_ratio": 2.0, "K_I_1": 0.5, "K_I_2": 0.1, "e_th_1": 0.1,
    ...            "e_th_2": 0.2, "N_p_s": 12.0, "N_u": 6, "pole_scale": 0.5})["observer_poles"]
    (-0.5, -1.0, -1.5, -2.0)
    >>> to_params({"W_y_ratio": 2.0, "K_I_1": 0.5, "K_I_2": 0.1, "e_th_1": 0.1,
    ...            "e_th_2": 0.2, "N_p_s": 12.0, "N_u": 6, "pole_scale": 0.5,
    ...            "settle_window": 20, "settle_tol_ratio": 0.5})["settle_tol"]
    (0.05, 0.1)
    """
    params = {
        "W_y": (float(values["W_y_ratio"]), 1.0),
        "K_I": (float(values["K_I_1"]), float(values["K_I_2"])),
        "e_th": (float(values["e_th_1"]), float(values["e_th_2"])),
        "N_p_s": float(values["N_p_s"]),
        "N_u": int(values["N_u"]),
        "observer_poles": tuple(float(values["pole_scale"]) * p for p in BASE_POLES),
    }
    if "settle_window" in values:
        ratio = float(values["settle_tol_ratio"])
        params["settle_window"] = int(values["settle_window"])
        params["settle_tol"] = tuple(ratio * e for e in params["e_th"])
    if "W_du_1" in values:
        params["W_du"] = (float(values["W_du_1"]), float(values["W_du_2"]))
    return params


def from_params(params: Mapping[str, Any]) -> dict:
    """The point of the search space of controller keyword arguments (the inverse of
    :func:`to_params`; the observer poles must be a multiple of the paper's, and a
    ``settle_tol``, if given, a multiple of ``e_th``).

    Raises
    ------
    ValueError
        If the poles are not a common multiple of the paper's (:data:`BASE_POLES`), or
        ``settle_tol`` not a multiple of ``e_th``.
    """
    poles = np.asarray(params["observer_poles"], dtype=float)
    scale = float(poles[0] / BASE_POLES[0])
    if not np.allclose(poles, scale * np.asarray(BASE_POLES), rtol=1e-12, atol=0):
        raise ValueError(f"observer_poles {poles.tolist()} are not a multiple of {BASE_POLES}")
    w = params["W_y"]
    point = {"W_y_ratio": float(w[0]) / float(w[1]), "K_I_1": float(params["K_I"][0]),
             "K_I_2": float(params["K_I"][1]), "e_th_1": float(params["e_th"][0]),
             "e_th_2": float(params["e_th"][1]), "N_p_s": float(params["N_p_s"]),
             "N_u": int(params["N_u"]), "pole_scale": scale}
    if "settle_window" in params:
        tol = np.asarray(params["settle_tol"], dtype=float)
        e_th = np.asarray(params["e_th"], dtype=float)
        ratio = float(tol[0] / e_th[0])
        if not np.allclose(tol, ratio * e_th, rtol=1e-12, atol=0):
            raise ValueError(f"settle_tol {tol.tolist()} is not a multiple of e_th "
                             f"{e_th.tolist()}")
        point["settle_window"] = int(params["settle_window"])
        point["settle_tol_ratio"] = ratio
    if "W_du" in params:
        point["W_du_1"], point["W_du_2"] = (float(w) for w in params["W_du"])
    return point


def warm_start_params(space: str) -> dict:
    """The parameters of a search's trial 0: the paper's, with ``rmpc-sci``'s defaults for the
    settled condition (:func:`refrig.control.rmpc_variants.make_rmpc_sci`) and the smallest
    move weight of its space (:data:`NO_MOVE_WEIGHT`)."""
    params = dict(PAPER_PARAMS)
    if space == "rmpc-moves":
        params["W_du"] = (NO_MOVE_WEIGHT, NO_MOVE_WEIGHT)
    if space == "rmpc-sci":
        from refrig.control.rmpc_variants import SCI_TOL_RATIO, RMPCGeneralizedCI

        params["settle_window"] = RMPCGeneralizedCI.settle_window
        params["settle_tol"] = tuple(SCI_TOL_RATIO * float(e) for e in params["e_th"])
        params["W_du"] = (NO_MOVE_WEIGHT, NO_MOVE_WEIGHT)
    return params


# --- settings and storage -------------------------------------------------------------------


@dataclass(frozen=True)
class SearchSettings:
    """What defines a search (stored with the study; a resumed search must match).

    Parameters
    ----------
    controller : str
        ``'rmpc'`` or ``'rmpc-sci'`` (the controllers of :data:`SPACE_CONTROLLER`).
    sampler : {'tpe', 'cmaes'}
        Optuna's TPE (multivariate) or CMA-ES (population = ``batch_size``, at least 4).
    seed : int
    batch_size : int
        Trials per batch (see the module docstring).
    objective : {'J_c2', 'J_c1'}
        Minimized: J against C2 (or C1) over ``scenarios``, combined by ``aggregate``.
    scenarios : tuple of str
        Training scenarios (names or paths). Never the validation seeds.
    plant : str
        ``module:attribute`` of the plant factory.
    warm_start : bool
        Trial 0 is the paper's parameters (a point of the space), so the search starts from
        where the paper stopped.
    aggregate : {'mean', 'worst', 'balanced', 'guarded'}
        How the J of the scenarios combine (:func:`aggregate`).
    space : str
        The search space, a name of :data:`SPACES` for ``controller``; empty: the
        controller's own.
    """

    controller: str = "rmpc"
    sampler: str = "tpe"
    seed: int = 0
    batch_size: int = DEFAULT_BATCH_SIZE
    objective: str = "J_c2"
    scenarios: tuple = ("pid2018",)
    plant: str = DEFAULT_PLANT
    warm_start: bool = True
    aggregate: str = "mean"
    space: str = ""

    def __post_init__(self):
        space_of(self.controller)
        if not self.space:
            object.__setattr__(self, "space", self.controller)
        if SPACE_CONTROLLER.get(self.space) != self.controller:
            raise SearchError(f"--space {self.space}: not a search space of {self.controller} "
                              f"(those that are: " + ", ".join(
                                  k for k, c in SPACE_CONTROLLER.items()
                                  if c == self.controller) + ")")
        if self.aggregate not in AGGREGATES:
            raise SearchError(f"--aggregate must be one of {AGGREGATES}, got "
                              f"{self.aggregate!r}")
        if self.sampler not in SAMPLERS:
            raise SearchError(f"sampler must be one of {SAMPLERS}, got {self.sampler!r}")
        if self.objective not in OBJECTIVES:
            raise SearchError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SearchError(f"--seed must be an integer >= 0, got {self.seed!r}")
        if not (isinstance(self.batch_size, int) and 1 <= self.batch_size <= 1000):
            raise SearchError(f"batch size must be an integer in [1, 1000], got "
                              f"{self.batch_size!r}")
        if self.sampler == "cmaes" and self.batch_size < 4:
            raise SearchError(f"CMA-ES needs a batch (its population) of at least 4, got "
                              f"{self.batch_size}")
        if not self.scenarios:
            raise SearchError("a search needs at least one training scenario")
        object.__setattr__(self, "scenarios", tuple(str(s) for s in self.scenarios))

    @property
    def study_name(self) -> str:
        """The study's name in its storage."""
        return f"{self.space}-{self.sampler}-seed{self.seed}"

    def attrs(self) -> dict:
        """The settings as JSON-able study attributes (with the search space)."""
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        d["space"] = [[x.name, x.low, x.high, x.log, x.integer]
                      for x in SPACES[self.space]]
        # the studies stored before there was a choice: mean, the controller's own space
        if self.aggregate == "mean":
            del d["aggregate"]
        if self.space != self.controller:
            d["space_name"] = self.space
        return d


def open_storage(path: str | Path | None):
    """An Optuna storage: in memory (``None``), SQLite (``*.db``, ``*.sqlite``, ``*.sqlite3``)
    or a journal file (any other name)."""
    import optuna

    if path is None:
        return optuna.storages.InMemoryStorage()
    path = Path(path)
    if not path.parent.is_dir():
        raise SearchError(f"--storage {path}: folder {path.parent} does not exist")
    if path.suffix in (".db", ".sqlite", ".sqlite3"):
        return optuna.storages.RDBStorage(f"sqlite:///{path.resolve()}")
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(str(path)))


def open_study(settings: SearchSettings, storage=None) -> optuna.Study:
    """Create the study of ``settings`` in ``storage``, or load it if it is there.

    Raises
    ------
    SearchError
        If the stored study was made with other settings.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if storage is None or isinstance(storage, str | Path):
        storage = open_storage(storage)
    names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    if settings.study_name in names:
        study = optuna.load_study(study_name=settings.study_name, storage=storage)
        stored = study.user_attrs.get("settings")
        if stored != settings.attrs():
            diff = sorted(k for k in settings.attrs() if (stored or {}).get(k)
                          != settings.attrs()[k])
            raise SearchError(
                f"the storage holds study {settings.study_name!r} made with other settings "
                f"({', '.join(diff)} differ); use another --storage file or the same settings")
        return study
    study = optuna.create_study(study_name=settings.study_name, storage=storage,
                                direction="minimize")
    study.set_user_attr("settings", settings.attrs())
    if settings.warm_start:
        study.enqueue_trial(from_params(warm_start_params(settings.space)),
                            user_attrs={"origin": "paper"})
    return study


# --- determinism: a fresh, seeded sampler per trial that sees earlier batches only ----------


def trial_seed(seed: int, number: int) -> int:
    """The seed of the sampler that proposes trial ``number`` of a search seeded ``seed``."""
    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


class _TrialsBefore:
    """A view of a study whose trials are those numbered below ``cutoff`` (for the samplers)."""

    def __init__(self, study, cutoff: int):
        self._study_ = study
        self._cutoff = cutoff

    def __getattr__(self, name):
        return getattr(self._study_, name)

    def _get_trials(self, deepcopy=True, states=None, use_cache=False):
        trials = self._study_._get_trials(deepcopy=deepcopy, states=states, use_cache=use_cache)
        return [t for t in trials if t.number < self._cutoff]

    def get_trials(self, deepcopy=True, states=None):
        return self._get_trials(deepcopy=deepcopy, states=states)

    @property
    def trials(self):
        return self.get_trials()


def _base_sampler(kind: str, seed: int, batch_size: int):
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if kind == "tpe":
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=False,
                                              n_startup_trials=max(10, batch_size))
        return optuna.samplers.CmaEsSampler(seed=seed, popsize=batch_size, n_startup_trials=0,
                                            warn_independent_sampling=False)


def _batch_sampler(kind: str, seed: int, batch_size: int, cutoff: int):
    import optuna

    class _BatchSampler(optuna.samplers.BaseSampler):
        """Forwards to ``base`` with the study seen through :class:`_TrialsBefore`."""

        def __init__(self, base, cutoff):
            self.base, self.cutoff = base, cutoff

        def _view(self, study):
            return _TrialsBefore(study, self.cutoff)

        def infer_relative_search_space(self, study, trial):
            return self.base.infer_relative_search_space(self._view(study), trial)

        def sample_relative(self, study, trial, search_space):
            return self.base.sample_relative(self._view(study), trial, search_space)

        def sample_independent(self, study, trial, param_name, param_distribution):
            return self.base.sample_independent(self._view(study), trial, param_name,
                                                param_distribution)

        def before_trial(self, study, trial):
            self.base.before_trial(self._view(study), trial)

        def after_trial(self, study, trial, state, values):
            self.base.after_trial(study, trial, state, values)

    return _BatchSampler(_base_sampler(kind, seed, batch_size), cutoff)


# --- evaluation -----------------------------------------------------------------------------


@dataclass
class Evaluation:
    """The result of one parameter set on the training (or validation) scenarios.

    Attributes
    ----------
    J : dict
        ``{"J_c1": value, "J_c2": value}``: the scenarios' J combined by the evaluator's
        aggregate (NaN if any run failed).
    per_scenario : list of dict
        ``scenario``, ``J_c1``, ``J_c2``, ``solver_failures``, ``median_solve_time_s``.
    fail_reason : str or None
        Why the parameter set counts as failed (first failing scenario), or None.
    """

    J: dict
    per_scenario: list
    fail_reason: str | None = None


def _failure(outcome: RunOutcome) -> str | None:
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
    """Runs a controller's parameter sets on scenarios through :func:`run_many`, with J
    against C1 and C2.

    The C1 and C2 runs of every scenario are made once (on first use) and kept.

    Parameters
    ----------
    scenarios : sequence of str
    plant : str
    executor : concurrent.futures.Executor, optional
        Passed to :func:`run_many` (default there: a process pool per call).
    cache_dir, cache, progress
        As for :func:`run_many`.
    fixed : mapping
        Controller keyword arguments added to every run.
    worker : callable
        ``worker(spec) -> RunOutcome`` (:func:`run_many`'s; tests replace it).
    controller : str
        The registered controller the parameter sets are for.
    aggregate : str
        How the scenarios' J combine (:func:`aggregate`).
    """

    scenarios: Sequence[str] = ("pid2018",)
    plant: str = DEFAULT_PLANT
    executor: Executor | None = None
    cache_dir: str | Path | None = None
    cache: bool = True
    progress: bool = False
    fixed: Mapping = field(default_factory=lambda: dict(FIXED_PARAMS))
    worker: Callable[[RunSpec], RunOutcome] = run_spec
    controller: str = "rmpc"
    aggregate: str = "mean"
    _refs: dict | None = field(default=None, init=False, repr=False)

    def _run(self, specs, desc):
        return run_many(specs, executor=self.executor, cache_dir=self.cache_dir,
                        cache=self.cache, progress=self.progress, desc=desc,
                        worker=self.worker)

    def references(self) -> dict:
        """``{scenario: {"c1": raw indices, "c2": raw indices}}``.

        Raises
        ------
        RuntimeError
            If a reference run fails.
        """
        if self._refs is None:
            specs = [RunSpec.make(k, scenario=s, plant=self.plant)
                     for s in self.scenarios for k in ("c1", "c2")]
            out = self._run(specs, "C1, C2")
            refs: dict = {}
            for o in out:
                if not o.ok:
                    raise RuntimeError(f"reference run {o.spec.controller} on {o.spec.scenario} "
                                       f"failed: {o.error}")
                refs.setdefault(o.spec.scenario, {})[o.spec.controller] = o.indices
            self._refs = refs
        return self._refs

    def spec(self, params: Mapping, scenario: str, controller: str | None = None) -> RunSpec:
        """The run spec of a parameter set on a scenario (of the evaluator's controller unless
        another is named)."""
        return RunSpec.make(controller or self.controller, scenario=scenario, plant=self.plant,
                            **{**self.fixed, **params})

    def evaluate(self, param_sets: Sequence[Mapping], desc: str = "trials"
                 ) -> list[Evaluation]:
        """Evaluate parameter sets (all runs in one :func:`run_many` call).

        Raises
        ------
        RuntimeError
            If the executor broke (a run did not complete for a reason that is not the run's).
        """
        refs = self.references()
        specs = [self.spec(p, s) for p in param_sets for s in self.scenarios]
        out = self._run(specs, desc)
        broke = [o for o in out if _executor_broke(o)]
        if broke:
            raise RuntimeError(f"the executor failed ({broke[0].error.splitlines()[0]}); the "
                               "trials are kept as running and evaluated again on resumption")
        results = []
        n = len(self.scenarios)
        for i in range(len(param_sets)):
            rows, reason = [], None
            for s, o in zip(self.scenarios, out[i * n:(i + 1) * n], strict=True):
                why = _failure(o)
                reason = reason or (None if why is None else f"{s}: {why}")
                j = j_values(o, refs[s])
                rows.append({"scenario": s, **j,
                             "solver_failures": o.stats.get("failures", math.nan),
                             "median_solve_time_s": o.stats.get("median_solve_time_s",
                                                                math.nan)})
            means = {k: aggregate([r[k] for r in rows], self.aggregate)
                     for k in ("J_c1", "J_c2")}
            if reason is None and not all(math.isfinite(v) for v in means.values()):
                reason = "J is not finite"
            if reason is not None:
                means = {k: math.nan for k in means}
            results.append(Evaluation(J=means, per_scenario=rows, fail_reason=reason))
        return results


# --- the search -----------------------------------------------------------------------------


def check_training_scenarios(scenarios: Sequence[str]) -> None:
    """Refuse a validation scenario as a training scenario.

    A scenario is a validation scenario if its file is in ``data/generated/scenarios/validation/`` or its
    name is ``seed-XXXX`` with XXXX in :data:`VALIDATION_SEEDS`.

    Raises
    ------
    SearchError
    """
    import re

    from refrig.paths import VALIDATION_SCENARIOS_DIR

    folder = VALIDATION_SCENARIOS_DIR.resolve()
    for s in scenarios:
        p = Path(s)
        m = re.fullmatch(r"seed-0*(\d+)", p.stem)
        in_folder = p.suffix == ".toml" and p.resolve().parent == folder
        if in_folder or (m and int(m.group(1)) in VALIDATION_SEEDS):
            raise SearchError(f"--scenario {s}: a validation scenario (seeds "
                              f"{VALIDATION_SEEDS[0]}-{VALIDATION_SEEDS[-1]}) cannot "
                              "be used by a search")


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
        Where the study lives (:func:`open_storage`); default in memory (no resumption).
    executor : concurrent.futures.Executor, optional
        Where the runs execute (:func:`run_many`'s default if None).
    cache_dir, cache
        The run cache (:func:`run_many`).
    progress : bool
        A tqdm bar over the trials with the best J so far.
    on_batch : callable, optional
        Called with the study after every batch is told.
    worker : callable
        The worker of :func:`run_many` (default :func:`refrig.benchmark.sweeps.run_spec`).

    Returns
    -------
    optuna.Study
    """
    from optuna.trial import TrialState
    from tqdm.auto import tqdm

    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise SearchError(f"--trials must be an integer >= 1, got {n_trials!r}")
    study = open_study(settings, storage)
    check_training_scenarios(settings.scenarios)
    evaluator = Evaluator(scenarios=settings.scenarios, plant=settings.plant,
                          executor=executor, cache_dir=cache_dir, cache=cache, worker=worker,
                          controller=settings.controller, aggregate=settings.aggregate)
    dists = distributions(SPACES[settings.space])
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
                study.sampler = _batch_sampler(settings.sampler,
                                               trial_seed(settings.seed, number), B, start)
                trial = study.ask(fixed_distributions=dists)
                if trial.number != number:
                    raise SearchError(f"trial {trial.number} asked where {number} was expected "
                                      "(is another search writing to the same storage?)")
            trials = study.get_trials(deepcopy=False)
            todo = [t for t in trials
                    if start <= t.number < end and t.state == TrialState.RUNNING]
            todo.sort(key=lambda t: t.number)
            results = evaluator.evaluate([to_params(t.params) for t in todo],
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
    for k, v in res.J.items():
        storage.set_trial_user_attr(frozen._trial_id, k, None if math.isnan(v) else v)
    storage.set_trial_user_attr(frozen._trial_id, "per_scenario", [
        {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
        for r in res.per_scenario])
    objective = study.user_attrs["settings"]["objective"]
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
    """One row per trial: ``number``, ``state``, the searched values, ``J_c2``, ``J_c1``,
    ``fail_reason`` and ``best_so_far`` (the running minimum of the objective)."""
    rows = []
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        if n_trials is not None and t.number >= n_trials:
            continue
        rows.append({"number": t.number, "state": t.state.name, **t.params,
                     "value": t.value if t.value is not None else math.nan,
                     "J_c2": _num(t.user_attrs.get("J_c2")),
                     "J_c1": _num(t.user_attrs.get("J_c1")),
                     "fail_reason": t.user_attrs.get("fail_reason", ""),
                     "origin": t.user_attrs.get("origin", "sampler")})
    table = pd.DataFrame(rows)
    if not table.empty:
        table["best_so_far"] = table["value"].where(table["state"] == "COMPLETE").cummin()
    return table


def _num(x) -> float:
    return math.nan if x is None else float(x)


def plot_search_history(trials: pd.DataFrame, ax, column: str = "value",
                        failed_at: float | None = None):
    """A search's history on a log axis: every completed trial's ``column``, the best so far,
    and the failed trials as crosses at the height ``failed_at``.

    Parameters
    ----------
    trials : pandas.DataFrame
        A :func:`trials_table` (e.g. read back from a study's trials CSV).
    ax : matplotlib.axes.Axes
    column : str
        What the dots show (default the minimized objective, ``value``).
    failed_at : float, optional
        Height of the crosses; default 1.3 times the largest completed ``column``, above every
        dot.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``, with the x label "trial" and a log-scaled y axis; the caller labels y and adds
        its reference lines and legend.
    """
    done = trials[trials["state"] == "COMPLETE"]
    failed = trials[trials["state"] == "FAIL"]
    if failed_at is None:
        failed_at = float(done[column].max()) * 1.3
    ax.semilogy(done["number"], done[column], ".", color="0.6", label="trial")
    ax.semilogy(trials["number"], trials["best_so_far"], "-", color="C0", lw=2,
                label="best so far")
    ax.plot(failed["number"], np.full(len(failed), failed_at), "x", color="C3",
            label="failed trial")
    ax.set_xlabel("trial")
    ax.grid(alpha=0.3, which="both")
    return ax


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
    """An in-memory study of the completed trials of a :func:`trials_table` (e.g. read back
    from its CSV), for Optuna's analyses."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # the largest space whose dimensions are all columns of the table
    space = max((sp for sp in SPACES.values() if all(d.name in table for d in sp)), key=len)
    dists = distributions(space)
    study = optuna.create_study(direction="minimize")
    for _, r in table[table["state"] == "COMPLETE"].iterrows():
        params = {d.name: int(r[d.name]) if d.integer else float(r[d.name]) for d in space}
        study.add_trial(optuna.trial.create_trial(params=params, distributions=dists,
                                                  value=float(r["value"])))
    return study


def recheck_stored(params_file: str | Path, executor: Executor | None = None,
                   cache_dir=None, cache: bool = True, tol: float = 1e-6) -> Evaluation:
    """Run the best parameters stored by ``refrig tune`` again on the study's own training
    scenarios, and check that they give the stored objective.

    The file's provenance names the controller, the scenarios (paths relative to the repository
    or absolute), the plant and the aggregate; J against C1 and C2 must both agree with the
    stored ones to ``tol``. The runs are deterministic, so a difference means that the plant,
    the controller or its solver changed since the study was made.

    Returns
    -------
    Evaluation

    Raises
    ------
    SearchError
        If a run fails or a J differs from the stored one by more than ``tol``.
    """
    import tomllib

    from refrig.control.parameters import read_params
    from refrig.paths import REPO_ROOT

    path = Path(params_file)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    controller = data.get("controller", "rmpc")
    prov = data.get("provenance", {})
    params = read_params(path, controller)
    # a name (pid2018) as it is; a file relative to the repository, where the study ran
    scenarios = [str(REPO_ROOT / s) if s.endswith(".toml") else s for s in prov["scenarios"]]
    ev = Evaluator(scenarios=scenarios, plant=prov.get("plant", DEFAULT_PLANT),
                   executor=executor, cache_dir=cache_dir, cache=cache, controller=controller,
                   aggregate=prov.get("aggregate", "mean"))
    res = ev.evaluate([params], desc=f"re-check {path.name}")[0]
    if res.fail_reason is not None:
        raise SearchError(f"{path}: the stored parameters now fail: {res.fail_reason}")
    for k in ("J_c1", "J_c2"):
        if not abs(res.J[k] - float(prov[k])) <= tol:
            raise SearchError(f"{path}: {k} is now {res.J[k]:.9g}, stored {prov[k]:.9g} "
                              f"(more than {tol:g} apart): regenerate the study")
    return res


def benchmark_front(trials: pd.DataFrame, max_J: float, scenarios: Sequence[str | Path],
                    plant: str = DEFAULT_PLANT, executor: Executor | None = None,
                    cache_dir=None, cache: bool = True, progress: bool = False
                    ) -> pd.DataFrame:
    """Every completed trial of a single-scenario study with J against C2 at most ``max_J``
    there, run on other scenarios: does what is good on the benchmark hold elsewhere?

    Parameters
    ----------
    trials : pandas.DataFrame
        A :func:`trials_table` (e.g. read back from ``rmpc_pid2018_trials.csv``) of an
        ``rmpc`` study.
    max_J : float
        Largest J against C2 on the study's scenario kept.
    scenarios : sequence
        Where the kept sets run (not the validation scenarios).

    Returns
    -------
    pandas.DataFrame
        One row per kept trial, best first: ``number``, ``J_c2`` (the study's), ``median``
        and ``worst`` J against C2 over ``scenarios``, ``median_over_J``.
    """
    check_training_scenarios([str(s) for s in scenarios])
    kept = trials[(trials["state"] == "COMPLETE") & (trials["J_c2"] <= max_J)]
    kept = kept.sort_values(["J_c2", "number"])
    names = [d.name for d in RMPC_SPACE]
    sets = {str(int(r["number"])): to_params({k: r[k] for k in names})
            for _, r in kept.iterrows()}
    if not sets:
        raise SearchError(f"no completed trial has J_c2 <= {max_J:g}")
    table = evaluate_on(sets, scenarios, plant=plant, executor=executor, cache_dir=cache_dir,
                        cache=cache, progress=progress)
    v = table["J_c2"].to_numpy(dtype=float)
    table = table.assign(J_c2=np.where(np.isfinite(v), v, np.inf))  # a failed run: the worst
    g = table.groupby("params", sort=False)["J_c2"]
    out = pd.DataFrame({"number": [int(k) for k in sets],
                        "J_c2": kept["J_c2"].to_numpy(dtype=float),
                        "median": g.median().reindex(list(sets)).to_numpy(),
                        "worst": g.max().reindex(list(sets)).to_numpy()})
    out["median_over_J"] = out["median"] / out["J_c2"]
    return out


# --- generalization: parameter sets on scenarios the search never saw ---------------------


def evaluate_on(param_sets: Mapping[str, Mapping], scenarios: Sequence[str | Path],
                plant: str = DEFAULT_PLANT, executor: Executor | None = None,
                cache_dir=None, cache: bool = True, progress: bool = False,
                controllers: Mapping[str, str] | None = None) -> pd.DataFrame:
    """J of named parameter sets on every scenario (one :func:`run_many` call for all runs).

    ``controllers`` names the controller of a parameter set (``{name: controller}``); the sets
    it does not name are ``rmpc``'s.

    Returns
    -------
    pandas.DataFrame
        Tidy: ``params`` (the name), ``scenario`` (file stem), ``J_c1``, ``J_c2`` (NaN for a
        failed run), ``fail_reason``.
    """
    scen = [str(s) for s in scenarios]
    ev = Evaluator(scenarios=scen, plant=plant, executor=executor, cache_dir=cache_dir,
                   cache=cache, progress=progress)
    names = list(param_sets)
    refs = ev.references()
    controllers = controllers or {}
    specs = [ev.spec(param_sets[n], s, controllers.get(n)) for n in names for s in scen]
    out = ev._run(specs, "validation")
    rows = []
    for k, o in enumerate(out):
        name, s = names[k // len(scen)], scen[k % len(scen)]
        why = _failure(o)
        j = j_values(o, refs[s]) if why is None else {"J_c1": math.nan, "J_c2": math.nan}
        rows.append({"params": name, "scenario": Path(s).stem, **j,
                     "fail_reason": why or ""})
    return pd.DataFrame(rows)


def distribution(table: pd.DataFrame, value: str = "J_c2") -> pd.DataFrame:
    """Median, 90th percentile and worst of ``value`` per parameter set, with the number of
    failed runs.

    A failed run counts as infinite J (the worst). The percentile interpolates linearly
    between order statistics (numpy's default), or takes the next higher one when a run failed
    (interpolating towards an infinite J has no meaning).
    """
    rows = []
    for name, g in table.groupby("params", sort=False):
        v = g[value].to_numpy(dtype=float)
        v = np.where(np.isfinite(v), v, np.inf)
        failed = int(np.isinf(v).sum())
        rows.append({"params": name, "scenarios": len(v), "failed": failed,
                     "median": float(np.median(v)),
                     "p90": float(np.percentile(v, 90, method="higher" if failed else "linear")),
                     "worst": float(v.max())})
    return pd.DataFrame(rows).set_index("params")


def relative_tables(param_sets: Mapping[str, Mapping], scenario: str = "pid2018",
                    plant: str = DEFAULT_PLANT, executor: Executor | None = None,
                    cache_dir=None, cache: bool = True,
                    controllers: Mapping[str, str] | None = None) -> dict[str, pd.DataFrame]:
    """The relative entries and J (rows ``RIAE1`` .. ``J``, columns ``c1``, ``c2``) of named
    parameter sets on one scenario, as in the paper's Table 2 (``controllers`` as for
    :func:`evaluate_on`).

    Raises
    ------
    RuntimeError
        If a run fails.
    """
    from refrig.benchmark.indices import relative_indices

    ev = Evaluator(scenarios=[scenario], plant=plant, executor=executor, cache_dir=cache_dir,
                   cache=cache)
    refs = ev.references()[scenario]
    names = list(param_sets)
    controllers = controllers or {}
    out = ev._run([ev.spec(param_sets[n], scenario, controllers.get(n)) for n in names],
                  "Table 2")
    tables = {}
    for name, o in zip(names, out, strict=True):
        why = _failure(o)
        if why is not None:
            raise RuntimeError(f"the run of {name} on {scenario} failed: {why}")
        tables[name] = pd.DataFrame({k: relative_indices(o.indices, refs[k]) for k in refs})
    return tables


def guideline_tuning(scenario: str = "pid2018", executor: Executor | None = None,
                     cache_dir=None, cache: bool = True, progress: bool = False):
    """The paper's guideline procedure (:func:`refrig.study.tuning.tune`) with the settings of
    the tuning chapter (:data:`refrig.study.tuning.GUIDELINE_SETTINGS`), on the project's plant,
    without the sensitivity sweeps and solve-time replays (they change no parameter).

    Returns
    -------
    refrig.study.tuning.TuningResult
    """
    from refrig.benchmark.scenario import load_scenario
    from refrig.plant.model import default_plant
    from refrig.study.tuning import GUIDELINE_SETTINGS, Study, controllable_outputs, tune

    study = Study(scenario=scenario, executor=executor, cache_dir=cache_dir, cache=cache,
                  progress=progress)
    include = controllable_outputs(default_plant(), load_scenario(scenario))
    s = GUIDELINE_SETTINGS
    return tune(study, s["W_y_values"], s["K_I_values"], s["N_u_values"],
                settle_s=s["settle_s"], include=include, nu_tol=s["nu_tol"], replay=False)
