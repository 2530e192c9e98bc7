"""Where a search lives and how it stays deterministic: settings, storage, study, samplers.

A search is defined by its :class:`SearchSettings` (stored with the study; a resumed search
must match them). The study lives in an Optuna storage (:func:`open_storage`): a journal file
(``*.journal``, the default: plain text, append-only) or SQLite (``*.db``). :func:`open_study`
creates it (with the warm-start trial) or loads it, refusing other settings
(:class:`~refrig.tuning.space.SearchError`).

Determinism. The parameters of trial ``n`` are a function of the seed, of ``n`` and of the
results of the trials of the *earlier batches* only:

* the sampler that proposes trial ``n`` is made afresh with a seed drawn from
  ``(seed, n)`` (:func:`trial_seed`), so no random state lives in the process;
* it sees only the trials numbered below the start of ``n``'s batch (:func:`batch_sampler`),
  whatever else the storage holds at that moment;
* the batch is told in trial-number order (:func:`refrig.tuning.search.run_search`).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from refrig.benchmark.sweeps import DEFAULT_PLANT
from refrig.files import file_sha256
from refrig.tuning.evaluation import AGGREGATES
from refrig.tuning.space import (
    SearchError,
    from_params,
    space_dimensions,
    space_of,
    spaces,
    warm_start_params,
)

if TYPE_CHECKING:
    import optuna

__all__ = [
    "DEFAULT_BATCH_SIZE",
    "OBJECTIVES",
    "SAMPLERS",
    "SearchSettings",
    "batch_sampler",
    "open_storage",
    "open_study",
    "trial_seed",
]

#: Samplers :func:`refrig.tuning.search.run_search` can use.
SAMPLERS = ("tpe", "cmaes")

#: Objectives (the mean over the training scenarios of J against this reference).
OBJECTIVES = ("J_c2", "J_c1")

#: Trials of the same batch are asked together, evaluated in parallel, told together.
DEFAULT_BATCH_SIZE = 8


@dataclass(frozen=True)
class SearchSettings:
    """What defines a search (stored with the study; a resumed search must match).

    Parameters
    ----------
    controller : str
        A controller with a search space (:func:`refrig.tuning.space.spaces`): ``'rmpc'``,
        ``'rmpc-sci'``, or a registered one whose options have search ranges.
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
        The search space, a name of :func:`~refrig.tuning.space.spaces` for ``controller``;
        empty: the controller's own.
    plant_params : str, optional
        A plant parameter file (``refrig tune --plant-params``): every run of the search, the
        C1 and C2 references included, is on the project's plant built from it
        (:attr:`refrig.benchmark.sweeps.RunSpec.plant_params`). Stored with its content hash
        (:attr:`plant_params_sha256`, computed here), so that resuming with another file, or
        the same file edited, is refused; a search without it stores no such entry, as the
        searches made before the option.
    plant_params_sha256 : str, optional
        SHA-256 of ``plant_params``'s bytes; computed from the file (a value passed is
        replaced).
    noise : tuple of 2 floats, optional
        Measurement noise σ (y1 °C, y2 K), each in [0, ``NOISE_MAX``], not both 0 (``refrig
        tune --noise``): every scenario also runs under it at every seed of ``noise_seeds``
        (:func:`~refrig.benchmark.uncertainty.condition_product`).
    noise_seeds : tuple of int
        The noise seeds of the search, given exactly with ``noise``; disjoint from the judged
        sets' (:func:`~refrig.tuning.conditions.check_training_noise_seeds`).
    plant_files : tuple of str
        Plant parameter files (``refrig tune --plant-params`` given twice or more): every
        scenario also runs clean on each, besides the nominal plant. Excludes ``plant_params``.
    plant_files_sha256 : tuple of str
        SHA-256 of each plant file; computed from the files (a value passed is replaced).
    base_params : str, optional
        A parameter file (``refrig tune --params``): the controller's options it sets are fixed
        at its values in every trial, and the space's options are searched on top of them
        (:meth:`base`). It may be written for another controller whose options are
        ``controller``'s (the chosen ``ofmpc-adaptive`` under a search of
        ``ofmpc-adaptive-ci``'s integral); an option both fixed and searched is refused. Stored
        with its content hash, as ``plant_params``.
    base_params_sha256 : str, optional
        SHA-256 of ``base_params``'s bytes; computed from the file (a value passed is replaced).

    Notes
    -----
    A search without ``noise`` and ``plant_files`` stores no such entries (:meth:`attrs`), as
    the searches made before them, so those resume as they were.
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
    plant_params: str | None = None
    plant_params_sha256: str | None = None
    noise: tuple | None = None
    noise_seeds: tuple = ()
    plant_files: tuple = ()
    plant_files_sha256: tuple = ()
    base_params: str | None = None
    base_params_sha256: str | None = None

    def __post_init__(self):
        space_of(self.controller)
        if not self.space:
            object.__setattr__(self, "space", self.controller)
        known = spaces()
        if self.space not in known or known[self.space][0] != self.controller:
            raise SearchError(f"--space {self.space}: not a search space of {self.controller} "
                              f"(those that are: " + ", ".join(
                                  k for k, (c, _) in known.items()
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
        digest = None
        if self.plant_params is not None:
            if self.plant != DEFAULT_PLANT:
                raise SearchError("--plant-params builds the project's plant from a parameter "
                                  f"file; it cannot be combined with --plant {self.plant}")
            object.__setattr__(self, "plant_params", str(self.plant_params))
            digest = _digest(self.plant_params, "--plant-params")
        object.__setattr__(self, "plant_params_sha256", digest)
        self._check_conditions()
        self._check_base()

    def _check_base(self) -> None:
        digest = None
        if self.base_params is not None:
            object.__setattr__(self, "base_params", str(self.base_params))
            digest = _digest(self.base_params, "--params")
        object.__setattr__(self, "base_params_sha256", digest)
        self.base()  # refused here, before any storage, if it cannot be used

    def base(self) -> dict:
        """The controller's options every trial fixes (``base_params``'s; empty without it).

        Raises
        ------
        SearchError
            If the file cannot be read or used for ``controller``, has changed since the
            settings were made, or fixes an option the space searches (naming it).
        """
        if self.base_params is None:
            return {}
        from refrig.tuning.selection import read_base_params

        if _digest(self.base_params, "--params") != self.base_params_sha256:
            raise SearchError(f"--params {self.base_params}: changed since the search's "
                              "settings were made")
        return read_base_params(self.base_params, self.controller, self.space)

    def _check_conditions(self) -> None:
        from refrig.benchmark.uncertainty import check_noise_pair
        from refrig.tuning.conditions import (
            check_training_noise_seeds,
            check_training_plant_files,
        )

        if self.noise is not None:
            object.__setattr__(self, "noise", check_noise_pair(self.noise, "--noise"))
            object.__setattr__(self, "noise_seeds",
                               check_training_noise_seeds(tuple(self.noise_seeds)))
        elif self.noise_seeds:
            raise SearchError("--noise-seeds needs --noise (the σ the seeds draw)")
        files = tuple(str(f) for f in self.plant_files)
        if files and self.plant_params is not None:
            raise SearchError("plant_params (one file: every run on it) and plant_files "
                              "(several: the nominal plant and each file) exclude each other")
        if files and self.plant != DEFAULT_PLANT:
            raise SearchError("--plant-params builds the project's plant from a parameter "
                              f"file; it cannot be combined with --plant {self.plant}")
        if len(set(files)) != len(files):
            raise SearchError(f"--plant-params: {next(f for f in files if files.count(f) > 1)} "
                              "is given twice")
        digests = [_digest(f, "--plant-params") for f in files]
        check_training_plant_files(files)
        object.__setattr__(self, "plant_files", files)
        object.__setattr__(self, "plant_files_sha256", tuple(digests))

    def conditions(self) -> tuple:
        """The conditions the search judges a trial on
        (:func:`~refrig.benchmark.uncertainty.condition_product`)."""
        from refrig.benchmark.uncertainty import condition_product

        return condition_product(self.scenarios, self.noise, self.noise_seeds,
                                 self.plant_files, self.plant_params)

    @property
    def study_name(self) -> str:
        """The study's name in its storage."""
        return f"{self.space}-{self.sampler}-seed{self.seed}"

    def attrs(self) -> dict:
        """The settings as JSON-able study attributes (with the search space)."""
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        d["space"] = [[x.name, x.low, x.high, x.log, x.integer]
                      for x in space_dimensions(self.space)]
        # the studies stored before there was a choice: mean, the controller's own space
        if self.aggregate == "mean":
            del d["aggregate"]
        if self.space != self.controller:
            d["space_name"] = self.space
        # the plant file by content and path; absent on the nominal plant (the stored studies)
        del d["plant_params"], d["plant_params_sha256"]
        if self.plant_params is not None:
            d["plant_params"] = {"path": self.plant_params, "sha256": self.plant_params_sha256}
        # noise and plant files only when set (the stored studies have neither)
        del d["noise"], d["noise_seeds"], d["plant_files"], d["plant_files_sha256"]
        if self.noise is not None:
            d["noise"] = list(self.noise)
            d["noise_seeds"] = list(self.noise_seeds)
        if self.plant_files:
            d["plant_files"] = [{"path": p, "sha256": h} for p, h in
                                zip(self.plant_files, self.plant_files_sha256, strict=True)]
        # the fixed parameters by content and path; absent without them (the stored studies)
        del d["base_params"], d["base_params_sha256"]
        if self.base_params is not None:
            d["base_params"] = {"path": self.base_params, "sha256": self.base_params_sha256}
        return d


def _digest(path: str, option: str) -> str:
    """SHA-256 of a file a search's settings name, or one line naming the option and the file."""
    try:
        return file_sha256(path)
    except OSError as exc:
        raise SearchError(f"{option} {path}: cannot read it: {exc}") from None


def open_storage(path: str | Path | None):
    """An Optuna storage: in memory (``None``), SQLite (``*.db``, ``*.sqlite``, ``*.sqlite3``)
    or a journal file (any other name), whose appends Ctrl-C and SIGTERM wait for
    (:func:`refrig.processes.signals_deferred`)."""
    import optuna

    if path is None:
        return optuna.storages.InMemoryStorage()
    path = Path(path)
    if not path.parent.is_dir():
        raise SearchError(f"--storage {path}: folder {path.parent} does not exist")
    if path.suffix in (".db", ".sqlite", ".sqlite3"):
        return optuna.storages.RDBStorage(f"sqlite:///{path.resolve()}")
    from optuna.storages.journal import JournalFileBackend

    from refrig.processes import signals_deferred

    class _Backend(JournalFileBackend):
        """Appends that Ctrl-C or SIGTERM cannot cut in their middle (the lock of the journal
        left taken, a record half-written): the signal waits for the append to end."""

        def append_logs(self, logs):
            with signals_deferred():
                super().append_logs(logs)

    return optuna.storages.JournalStorage(_Backend(str(path)))


def open_study(settings: SearchSettings, storage=None) -> optuna.Study:
    """Create the study of ``settings`` in ``storage``, or load it if it is there.

    Raises
    ------
    SearchError
        If the stored study was made with other settings, or the file ``storage`` names cannot
        be read by Optuna (one line naming it).
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    where = storage if isinstance(storage, str | Path) else None
    try:
        if storage is None or where is not None:
            storage = open_storage(storage)
        names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
        study = (optuna.load_study(study_name=settings.study_name, storage=storage)
                 if settings.study_name in names else None)
    except SearchError:
        raise
    except Exception as exc:
        if where is None:
            raise
        from refrig.errors import describe

        raise SearchError(f"--storage {where}: not a storage of Optuna studies that can be "
                          f"read ({describe(exc)})") from None
    if study is not None:
        stored = study.user_attrs.get("settings")
        if stored != settings.attrs():
            # over the keys of both: an entry only the stored study has differs too
            given, stored = settings.attrs(), stored or {}
            diff = sorted(k for k in given.keys() | stored.keys()
                          if stored.get(k) != given.get(k))
            raise SearchError(
                f"the storage holds study {settings.study_name!r} made with other settings "
                f"({', '.join(diff)} differ); use another --storage file or the same settings")
        return study
    study = optuna.create_study(study_name=settings.study_name, storage=storage,
                                direction="minimize")
    study.set_user_attr("settings", settings.attrs())
    if settings.warm_start:
        study.enqueue_trial(from_params(warm_start_params(settings.space), settings.space),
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


def batch_sampler(kind: str, seed: int, batch_size: int, cutoff: int):
    """The sampler of a trial: ``kind`` seeded ``seed``, seeing the trials below ``cutoff``."""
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
