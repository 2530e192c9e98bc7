"""Step experiments on the plant: their description, input profiles, runs and data.

A :class:`StepExperiment` holds the disturbances and steps the inputs from the plant's steady
state at ``(u0, d0)``; :func:`run_experiments` records the samples ``t_k = k Ts`` with ``y(t_k)``
and the input ``u(t_k)`` held over ``[t_k, t_k+1)``, in the columns :data:`DATA_COLUMNS`;
:func:`to_deviation` turns them into deviation variables for :mod:`refrig.identification.state_space`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from refrig.plant import signals

__all__ = [
    "DATA_COLUMNS",
    "Step",
    "StepExperiment",
    "default_identification_experiments",
    "default_validation_experiments",
    "experiment_from_dict",
    "experiment_to_dict",
    "input_profile",
    "run_experiments",
    "to_deviation",
]

#: Column names of an experiment's data frame (absolute units: %, Hz, °C, K; time in s).
DATA_COLUMNS = ("t", "u1", "u2", "y1", "y2")


def _signal_definitions() -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Input names and limits of the benchmark (:mod:`refrig.plant.signals`)."""
    return tuple(signals.INPUTS), np.asarray(signals.U_MIN, float), np.asarray(signals.U_MAX, float)



# --------------------------------------------------------------------------------------------
# Experiments
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Step:
    """One step of one input.

    Parameters
    ----------
    input : str
        Name of the stepped input (one of the plant's input names, e.g. ``"Av_pct"``, ``"N_Hz"``).
    size : float
        Change of that input at ``time_s``, in the input's units (% or Hz). Steps of one input
        add up: the level after several steps is ``u0 + sum(sizes)``.
    time_s : float
        Time of the step, s; on the sample grid (a multiple of ``Ts``).
    """

    input: str
    size: float
    time_s: float


@dataclass(frozen=True)
class StepExperiment:
    """An experiment from the steady state: the inputs step as listed, the disturbances are held.

    Parameters
    ----------
    name : str
        A short label (kept in the data and in the saved model's ``meta``).
    steps : tuple of Step
        The steps, in any order.
    duration_s : float
        Length of the record, s; the record has ``duration_s / Ts_s`` samples, ``t = 0 .. duration - Ts``.
    Ts_s : float
        Sample time, s (the plant's, 1 s).
    """

    name: str
    steps: tuple[Step, ...]
    duration_s: float
    Ts_s: float = 1.0

    @classmethod
    def single(cls, name: str, input: str, size: float, time_s: float, duration_s: float,
               Ts_s: float = 1.0) -> StepExperiment:
        """An experiment with one step of one input."""
        return cls(name=name, steps=(Step(input, size, time_s),), duration_s=duration_s, Ts_s=Ts_s)

    @property
    def n_samples(self) -> int:
        return round(self.duration_s / self.Ts_s)

    def validate(self, u0: np.ndarray, input_names: Sequence[str] | None = None,
                 u_min: np.ndarray | None = None, u_max: np.ndarray | None = None) -> None:
        """Check the experiment against the input names and limits; raise ``ValueError`` if bad.

        The inputs must stay strictly inside their limits: the plant saturates them, and a
        saturated step would not be the step the model is fitted to.
        """
        names, lo, hi = _signal_definitions()
        names = tuple(input_names) if input_names is not None else names
        lo = np.asarray(u_min, float) if u_min is not None else lo
        hi = np.asarray(u_max, float) if u_max is not None else hi
        where = f"StepExperiment {self.name!r}"
        if not (math.isfinite(self.Ts_s) and self.Ts_s > 0):
            raise ValueError(f"{where}: Ts_s = {self.Ts_s} must be a positive number of seconds")
        if not (math.isfinite(self.duration_s) and self.duration_s >= 10 * self.Ts_s):
            raise ValueError(f"{where}: duration_s = {self.duration_s} must be at least "
                             f"10 samples ({10 * self.Ts_s} s)")
        if abs(self.duration_s / self.Ts_s - self.n_samples) > 1e-9:
            raise ValueError(f"{where}: duration_s = {self.duration_s} is not a multiple of "
                             f"Ts_s = {self.Ts_s}")
        if not self.steps:
            raise ValueError(f"{where}: has no steps")
        for s in self.steps:
            if s.input not in names:
                raise ValueError(f"{where}: unknown input {s.input!r}; allowed inputs are {names}")
            if not math.isfinite(s.size) or s.size == 0.0:
                raise ValueError(f"{where}: step of {s.input} has size {s.size}; "
                                 "it must be a finite non-zero number in the input's units")
            k = s.time_s / self.Ts_s
            if not (math.isfinite(s.time_s) and 0 < s.time_s < self.duration_s
                    and abs(k - round(k)) < 1e-9):
                raise ValueError(f"{where}: step of {s.input} at time_s = {s.time_s} must be on "
                                 f"the sample grid (multiple of {self.Ts_s} s) and inside "
                                 f"(0, {self.duration_s}) s, so that the record starts at steady state")
        u = input_profile(self, u0, names)
        for j, name in enumerate(names):
            if u[:, j].min() <= lo[j] or u[:, j].max() >= hi[j]:
                raise ValueError(
                    f"{where}: input {name} reaches [{u[:, j].min():.4g}, {u[:, j].max():.4g}], "
                    f"outside the open range ({lo[j]:g}, {hi[j]:g}) where the plant does not saturate"
                )


def input_profile(experiment: StepExperiment, u0: np.ndarray,
                  input_names: Sequence[str] | None = None) -> np.ndarray:
    """Absolute inputs of an experiment, one row per sample (``u(t_k)``, held over ``[t_k, t_k+1)``).

    Parameters
    ----------
    experiment : StepExperiment
    u0 : ndarray (m,)
        Inputs of the initial steady state, in the inputs' units.
    input_names : sequence of str, optional
        Input names in the plant's order (default: the benchmark's).

    Returns
    -------
    ndarray (n_samples, m)
    """
    names = tuple(input_names) if input_names is not None else _signal_definitions()[0]
    u0 = np.asarray(u0, float).ravel()
    t = np.arange(experiment.n_samples) * experiment.Ts_s
    u = np.tile(u0, (len(t), 1))
    for s in experiment.steps:
        if s.input not in names:
            raise ValueError(f"StepExperiment {experiment.name!r}: unknown input {s.input!r}; "
                             f"allowed inputs are {names}")
        # A small tolerance so that a step at exactly t_k acts from the sample at t_k on.
        u[t >= s.time_s - 1e-9 * experiment.Ts_s, names.index(s.input)] += s.size
    return u


def default_identification_experiments(av_step_pct: float = 5.0, n_step_Hz: float = 2.0,
                                       duration_s: float = 600.0, step_time_s: float = 20.0
                                       ) -> list[StepExperiment]:
    """Identification design: a positive and a negative step on each input, each from steady state.

    Steps of both signs make the linear model an average of the plant's slightly different up and
    down responses around the operating point, instead of the up response only.
    """
    return [
        StepExperiment.single("Av_up", "Av_pct", +av_step_pct, step_time_s, duration_s),
        StepExperiment.single("Av_down", "Av_pct", -av_step_pct, step_time_s, duration_s),
        StepExperiment.single("N_up", "N_Hz", +n_step_Hz, step_time_s, duration_s),
        StepExperiment.single("N_down", "N_Hz", -n_step_Hz, step_time_s, duration_s),
    ]


def default_validation_experiments(av_step_pct: float = 3.0, n_step_Hz: float = 1.5,
                                   dwell_s: float = 300.0) -> list[StepExperiment]:
    """Validation design: other amplitudes, both inputs moving, in a staircase and a mixed pair.

    None of these signals is in the identification data: the amplitudes differ, and the inputs
    move together, so that the coupling is tested with both inputs active at once.
    """
    d = dwell_s
    staircase = StepExperiment(
        "staircase",
        steps=(Step("Av_pct", +av_step_pct, 20.0), Step("N_Hz", +n_step_Hz, 20.0 + d),
               Step("Av_pct", -2 * av_step_pct, 20.0 + 2 * d),
               Step("N_Hz", -2 * n_step_Hz, 20.0 + 3 * d)),
        duration_s=20.0 + 4 * d,
    )
    opposite = StepExperiment(
        "opposite",
        steps=(Step("Av_pct", -av_step_pct, 20.0), Step("N_Hz", +n_step_Hz, 20.0)),
        duration_s=20.0 + 2 * d,
    )
    return [staircase, opposite]


def run_experiments(plant, experiments: Sequence[StepExperiment], u0: np.ndarray, d0: np.ndarray,
                    progress: bool = True) -> list[pd.DataFrame]:
    """Run step experiments on a plant, each from the steady state at ``(u0, d0)``.

    Parameters
    ----------
    plant : PlantSimulator-like
        Has ``Ts_s``, ``reset(u0, d0) -> y0`` and ``step(u, d) -> y`` (``u`` held over one ``Ts``).
    experiments : sequence of StepExperiment
    u0 : ndarray (2,)
        Inputs of the steady state (Av %, N Hz).
    d0 : ndarray (4,)
        Disturbances, held constant.
    progress : bool
        Show a tqdm bar over the samples.

    Returns
    -------
    list of DataFrame
        One per experiment, columns ``t, u1, u2, y1, y2`` (absolute units); row ``k`` holds
        ``y(t_k)`` and the input ``u(t_k)`` applied over ``[t_k, t_k+1)``. ``df.attrs`` holds
        the experiment's name.

    Raises
    ------
    ValueError
        A bad experiment (before anything runs), or a sample time different from the plant's.
    refrig.errors.ValidRegionError
        If the plant leaves its valid region; a note names the experiment and the time.
    """
    from tqdm.auto import tqdm

    u0 = np.asarray(u0, float).ravel()
    d0 = np.asarray(d0, float).ravel()
    for e in experiments:
        e.validate(u0)
        if abs(e.Ts_s - plant.Ts_s) > 1e-12:
            raise ValueError(f"StepExperiment {e.name!r}: Ts_s = {e.Ts_s} differs from the "
                             f"plant's sample time {plant.Ts_s}")
    total = sum(e.n_samples - 1 for e in experiments)
    out = []
    with tqdm(total=total, desc="step experiments", disable=not progress) as bar:
        for e in experiments:
            u = input_profile(e, u0)
            y = np.empty((e.n_samples, 2))
            y[0] = plant.reset(u0, d0)
            k = 0
            try:
                for k in range(e.n_samples - 1):
                    y[k + 1] = plant.step(u[k], d0)
                    bar.update(1)
            except ValueError as exc:
                exc.add_note(f"during step experiment {e.name!r} at t = {k * e.Ts_s:g} s "
                             f"(u = {u[k].tolist()}); use smaller steps")
                raise
            df = pd.DataFrame({"t": np.arange(e.n_samples) * e.Ts_s, "u1": u[:, 0], "u2": u[:, 1],
                               "y1": y[:, 0], "y2": y[:, 1]})
            df.attrs["experiment"] = e.name
            out.append(df)
    return out


def to_deviation(df: pd.DataFrame, u_op: np.ndarray, y_op: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and outputs of an experiment in deviation variables, ``(u - u_op, y - y_op)``."""
    missing = [c for c in DATA_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"experiment data lacks the columns {missing}; expected {DATA_COLUMNS}")
    u = df[["u1", "u2"]].to_numpy(float) - np.asarray(u_op, float)
    y = df[["y1", "y2"]].to_numpy(float) - np.asarray(y_op, float)
    return u, y


def experiment_to_dict(e: StepExperiment) -> dict:
    return asdict(e)


def experiment_from_dict(d: dict) -> StepExperiment:
    return StepExperiment(name=d["name"], steps=tuple(Step(**s) for s in d["steps"]),
                          duration_s=float(d["duration_s"]), Ts_s=float(d.get("Ts_s", 1.0)))

