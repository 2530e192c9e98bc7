"""Many closed-loop runs, in parallel, cached on disk.

A run is described by a :class:`RunSpec` (controller kind and parameters, scenario, plant,
measurement noise and seed). :func:`~refrig.benchmark.sweeps.run_many` runs a list of them through any
:class:`concurrent.futures.Executor` (by default a process pool over all cores), shows a tqdm
progress bar and returns one :class:`RunOutcome` per spec, in the order of the specs.

Each worker process builds its plant once (the plant compiles its right-hand side with CasADi,
which takes seconds) and reuses it for every spec it receives; a pool reuses its workers, so
the build is paid once per worker, not once per run. Reusing a plant does not change a run:
:meth:`refrig.plant.model.PlantSimulator.reset` goes to the same steady state every time.

Caching. Every outcome is stored in ``cache_dir`` (by default ``runs/`` in refrig's cache
folder, ``$REFRIG_CACHE`` or ``~/.cache/refrig``: :func:`refrig.plant.properties.cache_dir`, the
one root of every refrig cache) under a key that hashes the spec (with the
contents of its scenario file), the source of the user modules it names
(:func:`user_code_digest`) and :func:`code_version`: the source files of ``refrig/``, the
data files that affect a run (plant parameters, frozen baselines, identified models,
scenarios) and the versions of Python and of the numerical libraries. Changing any of these
gives new keys, so nothing stale is ever read back; old entries are simply not used (delete
the folder to reclaim the space). A file is written to a temporary name and then renamed, so
a crash never leaves a half-written entry, and it carries a header with its format, its key, the
refrig version and the SHA-256 of its content, checked before the content is read. The content
is data only (JSON; a recorded run as the bytes of its columns), never a pickle: reading an
entry runs no code, whoever wrote it. An
entry that is damaged (truncated, altered, unreadable, of another format) is a miss that says
so in one warning line, and is recomputed and rewritten. A missing entry is the ordinary miss,
without a warning. An outcome whose statistics are not data (a user controller's
``summary()`` returning objects) is not cached. Successful runs are cached; a run that fails
because the plant leaves its valid region (:class:`refrig.errors.ValidRegionError`, a
deterministic property of the spec) is cached *as a failure*; any other error (a bug, a
broken worker, a bad parameter) is returned as a failure and not cached, so that it is
retried next time.

Determinism: a run depends only on its spec (the runner and the controllers are
deterministic, the noise comes from the spec's seed). Timing statistics (the RMPC's solve
time per step) are measurements, not results: they are cached with the run they belong to.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import multiprocessing
import os
import platform
import threading
import traceback
import warnings
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from refrig.files import file_sha256, write_bytes_atomic
from refrig.paths import DATA_DIR, RUN_INPUT_DIRS

__all__ = [
    "DEFAULT_PLANT",
    "LazyProcessPool",
    "RunOutcome",
    "RunSpec",
    "cache_key",
    "code_version",
    "default_cache_dir",
    "default_executor",
    "failures",
    "indices_table",
    "run_many",
    "run_spec",
    "user_code_digest",
]

#: The plant a spec uses unless it names another (``module:attribute`` of a factory).
DEFAULT_PLANT = "refrig.plant.model:PlantSimulator"

#: Libraries whose version is part of :func:`code_version` (they compute the runs).
_VERSIONED_LIBRARIES = ("numpy", "scipy", "pandas", "casadi", "CoolProp", "control")

#: Bumped when the layout of a cache entry changes (3: RunOutcome.indices_measured; 4: JSON
#: instead of a pickle, so that reading an entry can never run code).
_CACHE_FORMAT = 4


# --- the run specification ------------------------------------------------------------------


def _canonical(value: Any, name: str) -> Any:
    """A hashable, JSON-able form of a parameter value (numbers as floats, arrays as tuples)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int | float):
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"parameter {name} must be finite, got {value!r}")
        return value
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _canonical(value.tolist(), name)
    if isinstance(value, list | tuple):
        # numbers inside a vector as floats, so that (1, 1) and (1.0, 1.0) are one spec
        return tuple(float(v) if isinstance(v, int) and not isinstance(v, bool)
                     else _canonical(v, name) for v in value)
    raise ValueError(
        f"parameter {name} = {value!r} ({type(value).__name__}) is not a number, string, "
        "bool, None or a sequence of those"
    )


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run: what :func:`run_spec` needs to repeat it exactly.

    Build one with :meth:`make`, which puts the parameters in canonical form.

    Parameters
    ----------
    controller : str
        A registered controller name (:func:`refrig.benchmark.registry.controller_names`:
        ``c1``, ``c2``, ``rmpc``, ``ofmpc``, ...).
    params : tuple of (str, value)
        Keyword arguments of the controller's factory, sorted by name, values canonical
        (numbers, strings, tuples).
    scenario : str
        A scenario name in ``data/input/scenarios`` or the path of a scenario file.
    plant : str
        ``module:attribute`` of the plant factory (called without arguments).
    noise_std : tuple of 2 floats, optional
        Measurement noise standard deviation (y1 °C, y2 K).
    seed : int, optional
        Seed of the noise.
    plant_params : str, optional
        A plant parameter file (e.g. a variant from ``refrig plant sample``): the run is on the
        project's plant built from it, started from its steady state at the scenario's initial
        references (:mod:`refrig.benchmark.mismatch`); a plant that cannot hold them gives a
        failed outcome whose error starts with ``UnreachableStart``. The cache key covers the
        file's content.
    """

    controller: str
    params: tuple = ()
    scenario: str = "pid2018"
    plant: str = DEFAULT_PLANT
    noise_std: tuple | None = None
    seed: int | None = None
    plant_params: str | None = None

    def __post_init__(self):
        from refrig.benchmark.registry import controller_names

        kinds = tuple(controller_names())
        if self.controller not in kinds:
            raise ValueError(
                f"controller must be one of {kinds}, got {self.controller!r}"
            )
        names = [k for k, _ in self.params]
        if names != sorted(set(names)):
            raise ValueError(f"params must be sorted by unique name, got {names}")
        if ":" not in self.plant:
            raise ValueError(f"plant must be 'module:attribute', got {self.plant!r}")
        if self.plant_params is not None and self.plant != DEFAULT_PLANT:
            raise ValueError("plant_params builds the project's plant; it cannot be combined "
                             f"with plant = {self.plant!r}")

    @classmethod
    def make(cls, controller: str, scenario: str | Path = "pid2018", plant: str = DEFAULT_PLANT,
             noise_std=None, seed: int | None = None, plant_params: str | Path | None = None,
             **params) -> RunSpec:
        """A spec with its parameters in canonical form.

        Examples
        --------
        >>> RunSpec.make("rmpc", W_y=(1, 1), N_u=5).params  # sorted; a count stays an integer
        (('N_u', 5), ('W_y', (1.0, 1.0)))
        """
        canon = tuple(sorted((k, _canonical(v, k)) for k, v in params.items()))
        noise = None if noise_std is None else tuple(
            float(x) for x in (noise_std if hasattr(noise_std, "__len__") else (noise_std,) * 2)
        )
        return cls(controller=controller, params=canon, scenario=str(scenario), plant=plant,
                   noise_std=noise, seed=seed,
                   plant_params=None if plant_params is None else str(plant_params))

    @property
    def kwargs(self) -> dict:
        """The controller's keyword arguments."""
        return dict(self.params)

    def replace(self, **params) -> RunSpec:
        """A copy with some controller parameters changed (or added)."""
        merged = {**self.kwargs, **params}
        return RunSpec.make(self.controller, scenario=self.scenario, plant=self.plant,
                            noise_std=self.noise_std, seed=self.seed,
                            plant_params=self.plant_params, **merged)

    def to_json(self) -> str:
        """A canonical JSON text of the spec (sorted keys; the cache key hashes it).

        ``plant_params`` appears only when set, so the specs on the nominal plant keep their
        text."""
        data = {"controller": self.controller, "params": [list(p) for p in self.params],
                "scenario": self.scenario, "plant": self.plant,
                "noise_std": self.noise_std, "seed": self.seed}
        if self.plant_params is not None:
            data["plant_params"] = self.plant_params
        return json.dumps(data, sort_keys=True)


@dataclass
class RunOutcome:
    """What one run gave.

    Attributes
    ----------
    spec : RunSpec
    ok : bool
        The run completed.
    indices : dict or None
        Raw indices (:func:`refrig.benchmark.indices.raw_indices`: IAE1, IAE2, the ITAE windows, IAVU1,
        IAVU2) of a completed run, on the plant's true outputs (``y1_true, y2_true``): under
        measurement noise the IAE of the measured outputs carries a noise floor common to every
        controller, which pulls every ratio to a reference toward 1 (:mod:`refrig.benchmark.noise`).
        Without noise the measured outputs are the true ones, and so are the indices.
    indices_measured : dict or None
        The same on the measured outputs (``y1, y2``, what the controller saw).
    data : pandas.DataFrame or None
        The recorded run (:data:`refrig.benchmark.runner.COLUMNS`); for a plant failure, the samples up
        to the failure.
    stats : dict
        Wall time of the run (s) and, for a controller with a ``summary()`` (the RMPC), its
        summary: solver failures, median and max step and solve times (s).
    error : str or None
        ``"ExceptionType: message"`` of a failed run.
    cacheable : bool
        Whether the outcome is a property of the spec (success or a plant failure).
    cached : bool
        Read from the cache rather than computed now.
    """

    spec: RunSpec
    ok: bool
    indices: dict | None = None
    data: pd.DataFrame | None = None
    indices_measured: dict | None = None
    stats: dict = field(default_factory=dict)
    error: str | None = None
    cacheable: bool = True
    cached: bool = False

    @property
    def unreachable(self) -> bool:
        """The run was not made: the plant of ``spec.plant_params`` cannot hold the scenario's
        initial references (a study leaves it out of J rather than counting it a failure)."""
        return not self.ok and (self.error or "").startswith("UnreachableStart:")


# --- the worker -----------------------------------------------------------------------------

# One plant per (thread, factory): a process-pool worker builds its plant once and reuses it;
# threads of a thread pool each get their own, because a plant holds its state.
_local = threading.local()


def _plant_for(factory_spec: str):
    plants = getattr(_local, "plants", None)
    if plants is None:
        plants = _local.plants = {}
    if factory_spec not in plants:
        from refrig.control.protocol import import_object

        plants[factory_spec] = import_object(factory_spec)()
    return plants[factory_spec]


def _plant_file_for(path: str):
    """The PlantFile of a parameter file, built once per (thread, path, content)."""
    from refrig.benchmark.mismatch import PlantFile

    files = getattr(_local, "plant_files", None)
    if files is None:
        files = _local.plant_files = {}
    key = (path, _file_digest(path))
    if key not in files:
        files[key] = PlantFile(path)
    return files[key]


def run_spec(spec: RunSpec) -> RunOutcome:
    """Run one spec (the worker of :func:`~refrig.benchmark.sweeps.run_many`; top-level, so it pickles for processes).

    Never raises for a failing run: the failure is returned in the outcome.
    """
    from refrig.benchmark.indices import raw_indices
    from refrig.benchmark.registry import make_controller
    from refrig.benchmark.runner import PartialRunError, run_closed_loop
    from refrig.benchmark.scenario import load_scenario
    from refrig.errors import ValidRegionError

    try:
        scenario = load_scenario(spec.scenario)
        if spec.plant_params is None:
            plant = _plant_for(spec.plant)
        else:
            plant_file = _plant_file_for(spec.plant_params)
            scenario = plant_file.start(scenario)
            plant = plant_file.simulator()
        controller = make_controller(spec.controller, **spec.kwargs)
        result = run_closed_loop(controller, scenario, plant=plant, noise_std=spec.noise_std,
                                 seed=spec.seed)
    except ValidRegionError as exc:
        partial = exc.partial.data if isinstance(exc, PartialRunError) else None
        return RunOutcome(spec=spec, ok=False, data=partial,
                          error=f"{type(exc).__name__}: {exc}", cacheable=True)
    except Exception as exc:  # noqa: BLE001 - one bad run must not stop a sweep
        return RunOutcome(spec=spec, ok=False, error=f"{type(exc).__name__}: {exc}\n"
                          + traceback.format_exc(), cacheable=False)
    stats = {"wall_s": result.meta["wall_s"]}
    summary = getattr(controller, "summary", None)
    if callable(summary):
        stats.update(summary())
    return RunOutcome(spec=spec, ok=True, indices=raw_indices(result.data, scenario, "true"),
                      indices_measured=raw_indices(result.data, scenario, "measured"),
                      data=result.data, stats=stats)


# --- cache ----------------------------------------------------------------------------------


def _hash_files(h, root: Path, paths: Iterable[Path]) -> None:
    for p in sorted(paths):
        h.update(str(p.relative_to(root)).encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of everything besides the spec that decides what a run computes.

    The source files ``refrig/**/*.py``, the files under
    :data:`refrig.paths.RUN_INPUT_DIRS` (plant, property samples, baselines, models, named and
    validation scenarios), the Python version, the versions of the numerical libraries and the
    cache format. Computed once per process.
    """
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256(f"format {_CACHE_FORMAT}\n".encode())
    package = Path(__file__).resolve().parent.parent  # refrig/, all its subpackages
    _hash_files(h, package.parent, package.rglob("*.py"))
    for folder in RUN_INPUT_DIRS:
        if folder.is_dir():
            _hash_files(h, DATA_DIR, (p for p in folder.rglob("*") if p.is_file()))
    h.update(platform.python_version().encode())
    for lib in _VERSIONED_LIBRARIES:
        try:
            h.update(f"{lib} {version(lib)}\n".encode())
        except PackageNotFoundError:
            h.update(f"{lib} absent\n".encode())
    return h.hexdigest()[:16]


def _scenario_digest(scenario: str) -> str:
    """Hash of the scenario file a spec names (so an edited user scenario gets new keys)."""
    from refrig.benchmark.scenario import load_scenario

    try:
        return file_sha256(load_scenario(scenario).source)
    except (OSError, ValueError):
        return "unreadable"  # the run will fail with the scenario's own message


def _file_digest(path: str) -> str:
    """SHA-256 of a file's bytes (``unreadable`` if it cannot be read: the run reports why)."""
    try:
        return file_sha256(path)
    except OSError:
        return "unreadable"


def _user_modules(spec: RunSpec) -> list[str]:
    """The modules outside ``refrig`` whose code a spec's run imports by name: its plant
    factory's and, for a controller registered at run time, its factory's."""
    from refrig.benchmark.registry import added_entries

    names = [spec.plant.partition(":")[0]]
    entry = added_entries().get(spec.controller)
    if entry is not None:
        factory = entry.factory
        names.append(factory.partition(":")[0] if isinstance(factory, str)
                     else getattr(factory, "__module__", None) or "")
    return [m for m in dict.fromkeys(names) if m != "refrig" and not m.startswith("refrig.")]


def user_code_digest(spec: RunSpec) -> str | None:
    """SHA-256 of the source of the user modules a spec names (its plant's and its
    controller's, :func:`cache_key` covers them), ``""`` if it names none.

    The file of each module (found without importing it), or every ``*.py`` under a package's
    folder. Not covered: the modules a user module imports from elsewhere, and the data files
    it reads; a change there is not seen (``--no-cache``). None if a module's source cannot be
    found (a module typed in a notebook, a compiled extension, a module that does not exist):
    such a run is not cached.
    """
    from refrig.files import module_file

    modules = _user_modules(spec)
    if not modules:
        return ""
    h = hashlib.sha256()
    for module in modules:
        path = module_file(module)
        if path is None or path.suffix != ".py" or not path.is_file():
            return None
        files = sorted(path.parent.rglob("*.py")) if path.name == "__init__.py" else [path]
        for f in files:
            h.update(f"{module} {f.name}\n".encode())
            try:
                h.update(f.read_bytes())
            except OSError:
                return None
    return h.hexdigest()


def cache_key(spec: RunSpec, version: str | None = None) -> str | None:
    """The cache key of a spec: hash of its JSON, its scenario file, its plant parameter file
    (if any), the source of the user modules it names (:func:`user_code_digest`) and the code
    version; None if that source cannot be found (the run is not cached)."""
    version = code_version() if version is None else version
    user = user_code_digest(spec)
    if user is None:
        return None
    parts = [spec.to_json(), _scenario_digest(spec.scenario), version]
    if spec.plant_params is not None:
        parts.append(_file_digest(spec.plant_params))
    if user:  # the specs of refrig's own plant and controllers keep their keys
        parts.append(f"user code {user}")
    text = "\n".join(parts)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def default_cache_dir() -> Path:
    """``runs/`` in refrig's cache folder (:func:`refrig.plant.properties.cache_dir`:
    ``$REFRIG_CACHE`` or ``~/.cache/refrig``), where the property fits and the compiled plant
    are cached too: one root for every cache, set by one variable."""
    from refrig.plant.properties import cache_dir

    return cache_dir() / "runs"


def _cache_file(cache_dir: Path, key: str) -> Path:
    return cache_dir / f"{key}{ENTRY_SUFFIX}"


#: Suffix of a cache entry (``.pkl`` before format 4: those files are never read).
ENTRY_SUFFIX = ".entry"

#: First line of every cache entry; the second is a JSON header, the rest the outcome as JSON.
_MAGIC = b"refrig sweep cache entry\n"

#: The column types a recorded run may have in an entry (stored as their little-endian bytes).
_FRAME_DTYPES = ("float64", "int64", "bool")


def _json_default(value):
    """NumPy scalars and arrays as plain numbers and lists (anything else is not cacheable)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"a {type(value).__name__} is not data")


def _frame_doc(frame: pd.DataFrame | None) -> dict | None:
    """A recorded run as data: its columns' names, types and bytes (base64); TypeError for a
    frame that is not a plain table of numbers on a 0, 1, 2, ... index."""
    import base64

    if frame is None:
        return None
    index = frame.index
    if not (isinstance(index, pd.RangeIndex) and index.start == 0 and index.step == 1):
        raise TypeError("the recorded run has an index other than 0, 1, 2, ...")
    columns = []
    for name in frame.columns:
        dtype = str(frame[name].dtype)
        if not isinstance(name, str) or dtype not in _FRAME_DTYPES:
            raise TypeError(f"column {name!r} of type {dtype} is not cached")
        raw = frame[name].to_numpy().astype(np.dtype(dtype).newbyteorder("<")).tobytes()
        columns.append([name, dtype, base64.b64encode(raw).decode("ascii")])
    return {"rows": len(frame), "columns": columns}


def _frame_from_doc(doc) -> pd.DataFrame | None:
    import base64

    if doc is None:
        return None
    rows, columns = doc["rows"], doc["columns"]
    data = {}
    for name, dtype, text in columns:
        if dtype not in _FRAME_DTYPES or not isinstance(name, str):
            raise ValueError(f"column {name!r} of type {dtype!r}")
        values = np.frombuffer(base64.b64decode(text, validate=True),
                               dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype)
        if len(values) != rows:
            raise ValueError(f"column {name!r} has {len(values)} rows, not {rows}")
        data[name] = values
    return pd.DataFrame(data, index=pd.RangeIndex(rows))


def _outcome_payload(outcome: RunOutcome) -> bytes | None:
    """The outcome as JSON (data only: numbers, strings, lists), or None if some of it is not
    data (a user controller's ``summary()`` holding objects): that run is not cached."""
    try:
        doc = {"spec": outcome.spec.to_json(), "ok": bool(outcome.ok),
               "indices": outcome.indices, "indices_measured": outcome.indices_measured,
               "stats": outcome.stats, "error": outcome.error,
               "data": _frame_doc(outcome.data)}
        return json.dumps(doc, default=_json_default).encode()  # key order kept
    except (TypeError, ValueError):
        return None


def _outcome_from_payload(payload: bytes, spec: RunSpec) -> RunOutcome:
    """The outcome of ``spec`` stored in ``payload``; ValueError if it is not one. Only JSON is
    parsed: no code runs, whatever the bytes."""
    try:
        doc = json.loads(payload)
        if not isinstance(doc, dict):
            raise ValueError("not an object")  # noqa: TRY004 - a damaged file
        if doc["spec"] != spec.to_json():
            raise LookupError
        ok, error, stats = doc["ok"], doc["error"], doc["stats"]
        indices, measured = doc["indices"], doc["indices_measured"]
        if not (isinstance(ok, bool) and isinstance(stats, dict)
                and (error is None or isinstance(error, str))
                and all(i is None or isinstance(i, dict) for i in (indices, measured))):
            raise ValueError("fields of the wrong type")
        data = _frame_from_doc(doc["data"])
    except LookupError:
        raise ValueError("the outcome of another run") from None
    except (ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"unreadable ({type(exc).__name__})") from None
    return RunOutcome(spec=spec, ok=ok, indices=indices, data=data, indices_measured=measured,
                      stats=stats, error=error, cacheable=True)


def _encode_entry(key: str, outcome: RunOutcome) -> bytes | None:
    """The bytes of a cache entry, or None for an outcome that is not all data."""
    payload = _outcome_payload(outcome)
    if payload is None:
        return None
    header = {"format": _CACHE_FORMAT, "key": key, "refrig": _refrig_version(),
              "size": len(payload), "sha256": hashlib.sha256(payload).hexdigest()}
    return _MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n" + payload


def _refrig_version() -> str:
    from refrig import __version__

    return __version__


def _decode_entry(data: bytes, key: str, spec: RunSpec) -> RunOutcome:
    """The outcome stored in an entry, verified before it is parsed; ValueError says why."""
    if not data.startswith(_MAGIC):
        raise ValueError("not a cache entry (written by an older refrig, or damaged)")
    header_line, sep, payload = data[len(_MAGIC):].partition(b"\n")
    try:
        header = json.loads(header_line)
    except ValueError:
        raise ValueError("its header is damaged") from None
    if not sep or not isinstance(header, dict) or header.get("format") != _CACHE_FORMAT:
        raise ValueError("of another cache format")
    if header.get("key") != key:
        raise ValueError("stored under another key")
    if header.get("size") != len(payload):
        raise ValueError("incomplete (truncated)")
    if header.get("sha256") != hashlib.sha256(payload).hexdigest():
        raise ValueError("altered (its content does not match its hash)")
    return _outcome_from_payload(payload, spec)


def _read_cache(cache_dir: Path, key: str, spec: RunSpec) -> RunOutcome | None:
    """The cached outcome of ``spec``, or None (a miss). A damaged entry is a miss that says so
    with one warning line; it is recomputed and rewritten by :func:`~refrig.benchmark.sweeps.run_many`."""
    from refrig.errors import CacheWarning, warn

    path = _cache_file(cache_dir, key)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        warn(f"sweep cache entry {path} cannot be read ({exc.strerror}); recomputing the run",
             CacheWarning)
        return None
    try:
        outcome = _decode_entry(data, key, spec)
    except ValueError as exc:
        warn(f"sweep cache entry {path} is {exc}; recomputing the run", CacheWarning)
        return None
    outcome.cached = True
    return outcome


def _write_cache(cache_dir: Path, key: str, outcome: RunOutcome) -> None:
    entry = _encode_entry(key, outcome)
    if entry is None:
        return  # not all data: computed again next time
    cache_dir.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(entry, _cache_file(cache_dir, key))


# --- the sweep ------------------------------------------------------------------------------


def default_executor(n_tasks: int) -> ProcessPoolExecutor:
    """A process pool with one worker per core (at most one per task), started by 'spawn'.

    'spawn' rather than 'fork': the parent may hold CasADi, OpenMP or BLAS threads, which a
    forked child would inherit in an undefined state. The controllers registered at run time
    are registered again in each worker.
    """
    from refrig.benchmark.registry import added_entries

    workers = max(1, min(os.cpu_count() or 1, n_tasks))
    main = threading.current_thread() is threading.main_thread()
    return ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker,
                               initargs=(added_entries(), os.getpid(), main,
                                         _warning_filters()))


def _warning_filters() -> list:
    """This process's warning filters that a spawned worker can rebuild (a filter of a
    category defined in ``__main__``, such as a notebook's, or inside a function cannot be:
    it is left out)."""
    return [entry for entry in warnings.filters
            if getattr(entry[2], "__module__", "__main__") != "__main__"
            and "<locals>" not in getattr(entry[2], "__qualname__", "<locals>")]


def _init_worker(added: dict, parent_pid: int | None = None, main: bool = False,
                 filters: list | None = None) -> None:
    """Workers ignore Ctrl-C: the parent handles it (one line) and ends them (:func:`_abort`,
    with SIGTERM, which they keep at its default), instead of every worker printing its own
    KeyboardInterrupt traceback. They die with their parent (:func:`refrig.processes.die_with_parent`: a parent killed
    with SIGKILL leaves no worker running). They register the controllers the parent
    registered at run time (a spawned process starts without them), and take the parent's
    warning filters (a warning silenced in a notebook stays silent in the runs it starts)."""
    import signal

    import tqdm.std

    from refrig.benchmark.registry import restore_entries
    from refrig.processes import die_with_parent

    if parent_pid is not None:
        die_with_parent(parent_pid, kernel=main)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # tqdm's default lock is a multiprocessing semaphore made in the worker; a worker ended by
    # _abort cannot release it, and the resource tracker then prints a warning of several
    # lines after the one-line message. A worker's bars need no lock shared between processes.
    tqdm.std.tqdm.set_lock(threading.RLock())
    restore_entries(added)
    if filters is not None:
        warnings.resetwarnings()
        for action, message, category, module, lineno in filters:
            # a pattern is kept compiled or as text, depending on how it was added
            with contextlib.suppress(TypeError, ValueError, AssertionError):
                warnings.filterwarnings(action, getattr(message, "pattern", message) or "",
                                        category, getattr(module, "pattern", module) or "",
                                        lineno, append=True)


def _abort(pool: Executor) -> None:
    """End a process pool at once after Ctrl-C: cancel what is queued, stop the workers."""
    inner = pool._pool if isinstance(pool, LazyProcessPool) else pool
    if isinstance(inner, ProcessPoolExecutor):
        for proc in list((getattr(inner, "_processes", None) or {}).values()):
            proc.terminate()
        inner.shutdown(wait=False, cancel_futures=True)
        if isinstance(pool, LazyProcessPool):
            pool._pool = None


class LazyProcessPool(Executor):
    """A process pool created on the first ``submit`` and kept for later sweeps.

    Hand one to several :func:`~refrig.benchmark.sweeps.run_many` calls: the workers (and the plants they built) are
    reused across the calls, and no process starts at all if every run is in the cache.
    Call :meth:`shutdown` (or use it as a context manager) when done.

    Parameters
    ----------
    max_workers : int, optional
        Default: the number of cores.
    """

    def __init__(self, max_workers: int | None = None):
        self.max_workers = max_workers or os.cpu_count() or 1
        self._pool: ProcessPoolExecutor | None = None

    def submit(self, fn, /, *args, **kwargs):
        """``fn(*args, **kwargs)`` on the pool (started on first use); returns its future."""
        if self._pool is None:
            self._pool = default_executor(self.max_workers)
        return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)
            self._pool = None


def run_many(
    specs: Sequence[RunSpec],
    executor: Executor | None = None,
    cache_dir: str | Path | None = None,
    cache: bool = True,
    progress: bool = True,
    version: str | None = None,
    worker=run_spec,
    desc: str = "runs",
) -> list[RunOutcome]:
    """Run many specs, in parallel, reading and writing the on-disk cache.

    Parameters
    ----------
    specs : sequence of RunSpec
        The runs; duplicates are computed once.
    executor : concurrent.futures.Executor, optional
        Where the runs execute (``submit`` is all that is used; it is not shut down). Default:
        :func:`default_executor`, created only if some run is not in the cache.
    cache_dir : path, optional
        Folder of the cache; default :func:`default_cache_dir`.
    cache : bool
        Read and write the cache; False computes everything and stores nothing.
    progress : bool
        Show a tqdm progress bar over the runs to compute (it disappears when done).
    version : str, optional
        Code version in the keys; default :func:`code_version` (tests change it).
    worker : callable
        ``worker(spec) -> RunOutcome``, picklable for a process pool; default :func:`run_spec`.
    desc : str
        Label of the progress bar.

    Returns
    -------
    list of RunOutcome
        One per spec, in the order of ``specs``.
    """
    specs = list(specs)
    for i, s in enumerate(specs):
        if not isinstance(s, RunSpec):
            raise TypeError(f"specs[{i}] is a {type(s).__name__}, not a RunSpec")
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir() if cache else None
    unique = list(dict.fromkeys(specs))
    found: dict[RunSpec, RunOutcome] = {}
    keys: dict[RunSpec, str] = {}
    if cache:
        version = code_version() if version is None else version
        for s in unique:
            key = cache_key(s, version)
            if key is None:  # user code whose source is not found: never cached
                continue
            keys[s] = key
            hit = _read_cache(folder, key, s)
            if hit is not None:
                found[s] = hit
    todo = [s for s in unique if s not in found]
    if todo:
        own = executor is None
        pool = default_executor(len(todo)) if own else executor
        try:
            futures = {pool.submit(worker, s): s for s in todo}
            with tqdm(total=len(todo), desc=desc, disable=not progress, leave=False,
                      unit="run") as bar:
                for fut in as_completed(futures):
                    s = futures[fut]
                    try:
                        outcome = fut.result()
                    except Exception as exc:  # noqa: BLE001 - e.g. a broken worker process
                        outcome = RunOutcome(spec=s, ok=False, cacheable=False,
                                             error=f"{type(exc).__name__}: {exc}")
                    outcome.cached = False
                    found[s] = outcome
                    if s in keys and outcome.cacheable:
                        _write_cache(folder, keys[s], outcome)
                    bar.update(1)
        except KeyboardInterrupt:
            _abort(pool)
            raise
        finally:
            if own:
                pool.shutdown()
    return [found[s] for s in specs]


def indices_table(outcomes: Sequence[RunOutcome]) -> pd.DataFrame:
    """One row per outcome: the spec's parameters, ``ok``, ``error`` and the raw indices."""
    rows = []
    for o in outcomes:
        row: dict[str, Any] = {"controller": o.spec.controller, **o.spec.kwargs,
                               "ok": o.ok, "error": o.error}
        if o.indices:
            row.update(o.indices)
        rows.append(row)
    return pd.DataFrame(rows)


def failures(outcomes: Sequence[RunOutcome]) -> Mapping[RunSpec, str]:
    """The failed specs and their errors."""
    return {o.spec: o.error for o in outcomes if not o.ok}
