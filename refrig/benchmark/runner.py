"""The closed-loop runner: a controller, a plant and a scenario give a recorded run.

At every sample ``t_k = k Ts`` (k = 0 .. N) the runner measures the plant outputs (adding
Gaussian noise if asked, from a seeded generator), asks the controller for the inputs, saturates
them to the plant's limits, records everything and holds the inputs and the scenario's
disturbances over ``[t_k, t_k+1)`` while the plant integrates. The run is deterministic for a
given seed.

The record (:attr:`RunResult.data`) has one row per sample and the columns of
:data:`COLUMNS`: ``t`` (s); ``r1, r2`` the references; ``y1, y2`` the outputs the controller
saw (measured, noisy if noise was asked); ``y1_true, y2_true`` the plant outputs; ``u1, u2`` the
inputs actually applied (saturated as the plant does); ``u1_cmd, u2_cmd`` what the controller
asked; the four disturbances by name. At the last sample the inputs are computed and recorded
but not applied (the run ends there).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from refrig.benchmark.scenario import Scenario, ScenarioError
from refrig.control.protocol import Controller, ControllerError, import_object
from refrig.errors import (
    UserCodeError,
    ValidRegionError,
    call_factory,
    call_user,
    printable,
    qualified,
    user_attribute,
)
from refrig.files import write_atomic
from refrig.plant.signals import DISTURBANCES, U_MAX, U_MIN

__all__ = [
    "COLUMNS",
    "PartialRunError",
    "PlantLoop",
    "RunResult",
    "check_runnable",
    "make_plant",
    "new_simulator",
    "real_pair",
    "run_closed_loop",
    "solver_failures",
    "write_csv_atomic",
]

#: Columns of a recorded run, in order.
COLUMNS = (
    "t", "r1", "r2", "y1", "y2", "y1_true", "y2_true", "u1", "u2", "u1_cmd", "u2_cmd",
    *DISTURBANCES,
)


@dataclass
class RunResult:
    """A recorded closed-loop run.

    Attributes
    ----------
    data : pandas.DataFrame
        One row per sample, columns :data:`COLUMNS`.
    meta : dict
        Controller name, scenario name and source, plant class, noise level and seed, wall
        time (s) and the speed factor against real time; for a controller that counts its
        solver failures (refrig's MPCs), ``solver_failures`` (:func:`solver_failures`).
    """

    data: pd.DataFrame
    meta: dict = field(default_factory=dict)

    def to_csv(self, path: str | Path) -> Path:
        """Write :attr:`data` to a CSV file atomically (a temporary file, then a rename).

        Floats are written with full precision (Python ``repr``), so indices recomputed from
        the file agree with those of the in-memory run.
        """
        return write_csv_atomic(self.data, path)


class PartialRunError(ValidRegionError):
    """The plant left its valid region during a run.

    Attributes
    ----------
    t_s : float
        Time of the sample from which the failing plant step started, s.
    partial : RunResult
        The samples recorded up to and including that one.
    """

    def __init__(self, message: str, t_s: float, partial: RunResult):
        super().__init__(message)
        self.t_s = t_s
        self.partial = partial


def write_csv_atomic(df: pd.DataFrame, path: str | Path) -> Path:
    """Write a DataFrame to CSV without ever leaving a half-written file at ``path``."""
    return write_atomic(path, lambda tmp: df.to_csv(tmp, index=False))


def new_simulator():
    """A new instance of the project's plant re-creation (``refrig.plant.PlantSimulator``)."""
    from refrig.plant.model import PlantSimulator

    return PlantSimulator()


def real_pair(value) -> np.ndarray | str:
    """``value`` as two finite real numbers, or what is wrong with it.

    Accepts a sequence or array of two ints or floats (NumPy scalars included); refuses strings,
    complex numbers, booleans, mappings, objects and anything not finite, rather than converting
    them (``"48.79"`` or ``48.79 + 0j`` are bugs in the caller, not inputs).
    """
    if isinstance(value, (str, bytes, dict)):
        return "expected two finite real numbers"
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 - anything NumPy cannot read is refused
        return "expected two finite real numbers"
    if arr.dtype.kind not in "iuf":
        kind = {"U": "text", "S": "bytes", "c": "complex", "b": "boolean", "O": "object",
                "M": "datetime", "m": "timedelta"}.get(arr.dtype.kind, arr.dtype.name)
        return f"expected two finite real numbers, got {kind} values"
    if arr.shape != (2,):
        return f"expected two finite real numbers, got shape {arr.shape}"
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        return "expected two finite real numbers"
    return arr


def _short_repr(value, limit: int = 80) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _checked_outputs(value, plant, plant_name: str, method: str, t_s: float) -> np.ndarray:
    y = real_pair(value)
    if isinstance(y, str):
        raise UserCodeError("plant", plant_name, qualified(plant, method), t_s,
                            f"returned {_short_repr(value)}; {y} (y1 °C, y2 K)")
    return y


def make_plant(spec: str):
    """A new plant from ``"module:Class"`` (or a factory), made without arguments and checked.

    Raises
    ------
    ValueError
        If the spec cannot be imported, or the object made lacks ``Ts_s``, ``reset`` or ``step``
        (a :class:`~refrig.control.protocol.ControllerError`, message naming ``spec``).
    UserCodeError
        If importing the module or making the plant raises.
    """
    factory = import_object(spec, role="plant")
    plant = call_factory("plant", spec, factory)
    missing = [m for m in ("reset", "step") if not callable(getattr(plant, m, None))]
    ts = getattr(plant, "Ts_s", None)
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not np.isfinite(ts) or ts <= 0:
        missing.append("Ts_s (a sampling period > 0 s)")
    if missing:
        raise ControllerError(f"plant {spec!r} made a {type(plant).__name__} without "
                              f"{', '.join(missing)} (see refrig.benchmark.runner)")
    return plant


def _noise(n_rows: int, noise_std, seed) -> np.ndarray:
    if noise_std is None:
        return np.zeros((n_rows, 2))
    sigma = np.broadcast_to(np.asarray(noise_std, dtype=float), (2,))
    if np.any(~np.isfinite(sigma)) or np.any(sigma < 0):
        raise ValueError(f"noise_std must be finite and >= 0 per output, got {noise_std!r}")
    if np.any(sigma > 0) and seed is None:
        raise ValueError("measurement noise needs a seed, so that the run can be repeated")
    rng = np.random.default_rng(seed)
    # Drawn all at once, before the run: the noise sequence depends on the seed only, not on
    # the controller or on when a run stops.
    return rng.standard_normal((n_rows, 2)) * sigma


def check_runnable(scenario: Scenario, plant=None) -> None:
    """Check what a run checks before its first step, without running it.

    The plant's sampling period must be the scenario's; on the project's plant (``plant``
    None) the scenario's ``[initial]`` point must also have a valid steady state (a plant of a
    parameter file starts from its own steady state instead:
    :meth:`refrig.benchmark.mismatch.PlantFile.start`).

    Raises
    ------
    ValueError
        If the sampling periods differ.
    ScenarioError
        If the project's plant has no valid steady state at ``[initial]``.
    """
    loop = PlantLoop(scenario, new_simulator() if plant is None else plant)
    if plant is None:
        loop.reset()


class PlantLoop:
    """The plant's side of a closed-loop run, one sample at a time.

    What :func:`run_closed_loop` and the Gymnasium environment (``refrig.gym``) share: the
    plant reset at the scenario's initial point, the measurement noise of the whole run drawn
    from the seed before it starts, the inputs saturated and held over ``[t_k, t_k+1)`` with the
    scenario's disturbances of ``t_k``, and the record (:data:`COLUMNS`). Whoever drives the loop
    (a controller, a policy) reads :meth:`measure` at sample ``k`` and gives the inputs to
    :meth:`apply`, for ``k = 0 .. N``; at the last sample the inputs are recorded, not applied.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its initial inputs are the plant's start).
    plant, noise_std, seed
        The plant (a new ``refrig.plant.PlantSimulator`` if omitted), the noise σ on (y1 °C,
        y2 K) and its seed, as :func:`run_closed_loop` takes them.
    controller_name : str
        Who drives the loop, for the messages and :attr:`RunResult.meta`.

    Attributes
    ----------
    k : int
        The current sample (0 .. N; ``n_rows`` once the run is over).
    n_rows : int
        Samples of the run, N + 1.
    step_s : numpy.ndarray
        Wall time of each controller step, s (NaN where the driver does not time it).

    Raises
    ------
    ValueError
        If the plant's sampling period differs from the scenario's or the noise is
        ill-specified.
    """

    def __init__(self, scenario: Scenario, plant=None, noise_std=None, seed=None,
                 controller_name: str = "controller"):
        plant = new_simulator() if plant is None else plant
        if not np.isclose(plant.Ts_s, scenario.Ts_s, rtol=1e-12, atol=0):
            raise ValueError(
                f"plant samples every {plant.Ts_s:g} s but scenario {scenario.name!r} every "
                f"{scenario.Ts_s:g} s"
            )
        self.scenario = scenario
        self.plant = plant
        self.noise_std = noise_std
        self.seed = seed
        self.controller_name = controller_name
        self.plant_name = f"{type(plant).__module__}:{type(plant).__qualname__}"
        self.n_rows = scenario.n_steps + 1
        self.step_s = np.full(self.n_rows, np.nan)
        self.t = scenario.t
        self.R = scenario.references()
        self.D = scenario.disturbances()
        self.noise = _noise(self.n_rows, noise_std, seed)
        self.rec = np.full((self.n_rows, 8), np.nan)  # y(2), y_true(2), u(2), u_cmd(2)
        self.k = 0
        self.y_true = None
        self._start = None

    @property
    def t_k(self) -> float:
        """Time of the current sample, s."""
        return float(self.t[self.k])

    @property
    def done(self) -> bool:
        """True once the inputs of the last sample have been recorded."""
        return self.k >= self.n_rows

    def reset(self) -> np.ndarray:
        """Reset the plant at the scenario's initial point and start the clock.

        Returns
        -------
        numpy.ndarray
            The plant's outputs at ``t_0`` (y1 °C, y2 K), without noise (what a controller's
            ``reset`` receives).

        Raises
        ------
        ScenarioError
            If the plant has no valid steady state there.
        UserCodeError
            If the plant raises or returns something other than two finite real numbers.
        """
        scenario, plant, plant_name = self.scenario, self.plant, self.plant_name
        self._start = time.perf_counter()
        try:
            self.y_true = _checked_outputs(
                call_user("plant", plant_name, plant, "reset", scenario.u0.copy(),
                          self.D[0].copy(), t_s=0.0, passthrough=(ValidRegionError,)),
                plant, plant_name, "reset", 0.0)
        except ValidRegionError as exc:
            raise ScenarioError(scenario.source, "[initial]",
                                f"the plant has no valid steady state there: {exc}") from exc
        self.k = 0
        return self.y_true

    def measure(self) -> np.ndarray:
        """The outputs measured at the current sample (noisy if noise was asked), °C and K."""
        return self.y_true + self.noise[self.k]

    def apply(self, u_cmd: np.ndarray) -> np.ndarray:
        """Record the current sample with the inputs asked and move to the next one.

        Parameters
        ----------
        u_cmd : numpy.ndarray
            The inputs asked (Av %, N Hz), two finite numbers (:func:`real_pair`).

        Returns
        -------
        numpy.ndarray
            The inputs applied, ``u_cmd`` saturated to ``U_MIN .. U_MAX``; before the last
            sample the plant integrates them over ``[t_k, t_k+1)``.

        Raises
        ------
        PartialRunError
            If the plant leaves its valid region in that step; it holds the record up to and
            including the current sample.
        UserCodeError
            If the plant raises anything else or returns something other than two finite real
            numbers.
        """
        k, t, rec = self.k, self.t, self.rec
        u = np.clip(u_cmd, U_MIN, U_MAX)
        rec[k, 0:2] = self.measure()
        rec[k, 2:4] = self.y_true
        rec[k, 4:6] = u
        rec[k, 6:8] = u_cmd
        if k < self.n_rows - 1:
            t_k = float(t[k])
            plant, plant_name = self.plant, self.plant_name
            try:
                self.y_true = _checked_outputs(
                    call_user("plant", plant_name, plant, "step", u, self.D[k].copy(), t_s=t_k,
                              passthrough=(ValidRegionError,)),
                    plant, plant_name, "step", t_k)
            except ValidRegionError as exc:
                partial = self.result(k + 1)
                raise PartialRunError(
                    f"plant left its valid region in the step from t = {t[k]:g} s "
                    f"(controller {self.controller_name!r}, scenario {self.scenario.name!r}): "
                    f"{exc}",
                    t_s=float(t[k]),
                    partial=partial,
                ) from exc
        self.k = k + 1
        return u

    def result(self, n_done: int | None = None) -> RunResult:
        """The record of the first ``n_done`` samples (default: those done) and its metadata."""
        n_done = self.k if n_done is None else n_done
        wall_s = time.perf_counter() - self._start
        t, R, D, rec, step_s = self.t, self.R, self.D, self.rec, self.step_s
        noise_std = self.noise_std
        data = pd.DataFrame(
            {
                "t": t[:n_done], "r1": R[:n_done, 0], "r2": R[:n_done, 1],
                "y1": rec[:n_done, 0], "y2": rec[:n_done, 1],
                "y1_true": rec[:n_done, 2], "y2_true": rec[:n_done, 3],
                "u1": rec[:n_done, 4], "u2": rec[:n_done, 5],
                "u1_cmd": rec[:n_done, 6], "u2_cmd": rec[:n_done, 7],
                **{d: D[:n_done, j] for j, d in enumerate(DISTURBANCES)},
            },
            columns=list(COLUMNS),
        )
        timed = step_s[:n_done]
        meta = {
            "controller": self.controller_name,
            "scenario": self.scenario.name,
            "scenario_source": self.scenario.source,
            "plant": f"{type(self.plant).__module__}.{type(self.plant).__qualname__}",
            "noise_std": None if noise_std is None else np.broadcast_to(
                np.asarray(noise_std, dtype=float), (2,)).tolist(),
            "seed": self.seed,
            "samples": n_done,
            "wall_s": float(wall_s),
            "speed_factor": float(t[n_done - 1] / wall_s) if wall_s > 0 and n_done else None,
            "controller_step_max_s": (float(np.nanmax(timed))
                                      if n_done and np.isfinite(timed).any() else None),
        }
        return RunResult(data=data, meta=meta)


def run_closed_loop(
    controller: Controller,
    scenario: Scenario,
    plant=None,
    noise_std: float | np.ndarray | None = None,
    seed: int | None = None,
    progress: bool = False,
) -> RunResult:
    """Run a controller on the plant over a scenario.

    Parameters
    ----------
    controller : Controller
        The controller (see :mod:`refrig.control.protocol`); it is reset by the runner.
    scenario : Scenario
        Schedule of references and disturbances, initial inputs, sampling period.
    plant : PlantSimulator-like, optional
        Anything with ``Ts_s``, ``reset(u0, d0) -> y0`` and ``step(u, d) -> y``; a new
        ``refrig.plant.PlantSimulator`` if omitted.
    noise_std : float or array of 2, optional
        Standard deviation of the additive Gaussian measurement noise on (y1 °C, y2 K).
    seed : int, optional
        Seed of the noise generator (``numpy.random.default_rng``); required with noise.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    RunResult

    Raises
    ------
    ValueError
        If the plant's sampling period differs from the scenario's or the noise is
        ill-specified.
    ScenarioError
        If the plant has no valid steady state at the scenario's ``[initial]`` point.
    UserCodeError
        If the controller or the plant raises in ``reset`` or ``step``, or returns something
        other than two finite real numbers; the message names the class, the method, the time
        and the exception.
    PartialRunError
        (a :class:`refrig.errors.ValidRegionError`) if the plant leaves its valid region; the
        message gives the time, the exception holds the partial record.

    Examples
    --------
    C1 on the first 250 s of pid2018 (its first reference step and the window after it):

    >>> from refrig.benchmark.baselines import make_c1
    >>> from refrig.benchmark.runner import run_closed_loop
    >>> from refrig.benchmark.scenario import load_scenario
    >>> short = load_scenario("pid2018").head(250.0)
    >>> run = run_closed_loop(make_c1(), short)  # on a new refrig.plant.PlantSimulator
    >>> len(run.data) == short.n_steps + 1, list(run.data.columns[:5])
    (True, ['t', 'r1', 'r2', 'y1', 'y2'])
    >>> late = run.data["t"] >= 200.0  # C1 has followed the r1 step within 0.1 °C
    >>> bool((run.data["r1"] - run.data["y1"])[late].abs().max() < 0.1)
    True
    """
    loop = PlantLoop(scenario, plant, noise_std, seed,
                     controller_name=user_attribute("controller", type(controller).__name__,
                                                    controller, "name",
                                                    type(controller).__name__))
    name, R = loop.controller_name, loop.R
    y_true = loop.reset()
    call_user("controller", name, controller, "reset", y_true.copy(), loop.scenario.u0.copy(),
              loop.scenario, t_s=0.0)
    bar = tqdm(total=loop.n_rows, desc=printable(f"{name} on {scenario.name}"), disable=not progress,
               unit="sample", leave=False)
    try:
        for k in range(loop.n_rows):
            y = loop.measure()
            t_k = loop.t_k
            tic = time.perf_counter()
            value = call_user("controller", name, controller, "step", t_k, y.copy(), R[k].copy(),
                              t_s=t_k)
            loop.step_s[k] = time.perf_counter() - tic
            u_cmd = real_pair(value)
            if isinstance(u_cmd, str):
                raise UserCodeError("controller", name, qualified(controller, "step"), t_k,
                                    f"returned {_short_repr(value)}; {u_cmd} (Av %, N Hz)")
            loop.apply(u_cmd)
            bar.update(1)
    finally:
        bar.close()
    result = loop.result()
    failures = solver_failures(controller)
    if failures is not None:
        result.meta["solver_failures"] = failures
    return result


def solver_failures(controller) -> dict | None:
    """The solver failures a controller counted over its last run, or None if it counts none.

    refrig's MPCs hold their previous input when a solve fails (no success, non-finite values
    or an exception) and keep ``n_failures`` and ``failures`` (``(t_s, status)`` pairs).

    Returns
    -------
    dict or None
        ``count``, and ``first_t_s`` and ``first_status`` (None without failures).
    """
    try:
        n = getattr(controller, "n_failures", None)
        listed = getattr(controller, "failures", None) or []
        first = listed[0] if n else None
    except Exception:  # noqa: BLE001 - a diagnostic of user code must not fail a finished run
        return None
    if not isinstance(n, int) or isinstance(n, bool):
        return None
    return {"count": n,
            "first_t_s": None if first is None else float(first[0]),
            "first_status": None if first is None else str(first[1])}
