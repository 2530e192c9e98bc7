"""Step-response identification of a continuous-time state-space model around the operating point.

The paper (section 3) identifies "a fourth order state-space model" of the plant "based on the
system's step response" with MATLAB's System Identification Toolbox. This module does the same
with open tools, in four stages:

1. **Experiments** (:class:`StepExperiment`, :func:`run_experiments`): from the plant's steady
   state at ``(u0, d0)``, hold the disturbances and step the inputs; record the samples
   ``t_k = k Ts`` with ``y(t_k)`` and the input ``u(t_k)`` held over ``[t_k, t_k+1)``.
2. **Subspace starts** (:func:`era_start`, :func:`nfoursid_start`): the eigensystem realization
   algorithm on the least-squares step responses (:func:`step_response_estimate`), at the sample
   time and decimated, and N4SID/PO-MOESP (package ``nfoursid``) on the concatenated data; each
   gives a discrete model at ``Ts`` that :func:`d2c_zoh` turns into continuous time through the
   matrix logarithm of the zero-order-hold discretization (Tustin if no real logarithm exists).
3. **Output-error refinement** (:func:`refine_output_error`): from each start, the continuous
   model, in a stable block-companion parametrization, is simulated exactly under ZOH inputs from
   ``x = 0`` for every identification experiment, and the weighted simulation error is minimised
   with :func:`scipy.optimize.least_squares` (``C`` solved linearly, variable projection); the
   best refined model is kept.
4. **Validation** (:func:`nrmse_fit`): the fit per output on separate validation experiments,
   with MATLAB's ``compare`` definition ``100 (1 - ||y - ŷ|| / ||y - mean(y)||)``.

Everything is in deviation variables: ``u - u_op`` and ``y - y_op``, with the operating point taken
from the steady state the experiments start from. The result is a :class:`refrig.control.lti.LinearModel`.

Feedthrough: the model has ``D = 0`` unless asked otherwise (the paper's model has a ``D``).
Sampled as the plant is sampled (``y(t_k)`` is read before ``u(t_k)`` acts, the input held over
the interval that follows), a plant without algebraic input-to-output paths has no direct
feedthrough, and the re-created plant has none (its outputs are functions of its state). The data
are asked too: the least-squares step response at lag 0, which is what a ``D`` would be, is kept
in the model's ``meta`` relative to the steady-state response.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.linalg as sla
from scipy.optimize import least_squares
from scipy.signal import lfilter

from refrig.control.lti import LinearModel, zoh_discretize
from refrig.paths import IDENTIFIED_MODEL_FILE
from refrig.plant import signals

#: Where ``refrig identify`` keeps the identified model (with its experiments in ``meta``).
DEFAULT_MODEL_PATH: Path = IDENTIFIED_MODEL_FILE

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


# --------------------------------------------------------------------------------------------
# Continuous <-> discrete (the exact ZOH discretization is refrig.control.lti.zoh_discretize)
# --------------------------------------------------------------------------------------------


def d2c_zoh(Ad: np.ndarray, Bd: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray, str]:
    """Continuous ``(A, B)`` whose ZOH discretization at ``Ts`` is ``(Ad, Bd)``.

    Uses the principal matrix logarithm of ``[[Ad, Bd], [0, I]]``. A real logarithm exists only
    if ``Ad`` has no eigenvalue on the closed negative real axis (such a discrete pole has no
    continuous-time ZOH counterpart); then the bilinear (Tustin) inverse is used instead.

    Returns
    -------
    A, B : ndarray
    method : str
        ``"zoh-logm"`` or a message starting with ``"tustin"`` that says why logm was not used.
    """
    Ad = np.atleast_2d(np.asarray(Ad, float))
    Bd = np.atleast_2d(np.asarray(Bd, float))
    n, m = Bd.shape
    ev = np.linalg.eigvals(Ad)
    scale = max(1.0, float(np.max(np.abs(ev))))
    bad = ev[(np.abs(ev.imag) <= 1e-9 * scale) & (ev.real <= 1e-9 * scale)]
    if bad.size:
        A, B = d2c_tustin(Ad, Bd, Ts)
        return A, B, (f"tustin: the discrete model has eigenvalue(s) {np.round(bad.real, 6).tolist()} "
                      "on the closed negative real axis, which have no real matrix logarithm")
    M = np.eye(n + m)
    M[:n, :n] = Ad
    M[:n, n:] = Bd
    L = sla.logm(M) / Ts
    L = np.asarray(L)
    imag = float(np.max(np.abs(L.imag))) if np.iscomplexobj(L) else 0.0
    L = L.real
    resid = np.linalg.norm(sla.expm(L * Ts) - M) / np.linalg.norm(M)
    if imag > 1e-8 * max(1.0, np.abs(L).max()) or resid > 1e-8 or np.abs(L[n:]).max() > 1e-8:
        A, B = d2c_tustin(Ad, Bd, Ts)
        return A, B, (f"tustin: logm did not give a real ZOH inverse (imaginary part {imag:.2e}, "
                      f"relative residual {resid:.2e})")
    return L[:n, :n], L[:n, n:], "zoh-logm"


def d2c_tustin(Ad: np.ndarray, Bd: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of the bilinear discretization (``scipy.signal.cont2discrete(..., "bilinear")``).

    Only ``(A, B)``; the output matrices are left as they are, which is the usual approximation
    when this serves as a starting point.
    """
    Ad = np.atleast_2d(np.asarray(Ad, float))
    Bd = np.atleast_2d(np.asarray(Bd, float))
    n = Ad.shape[0]
    eye = np.eye(n)
    # Ad = (I - A Ts/2)^-1 (I + A Ts/2)  <=>  A = (2/Ts) (Ad + I)^-1 (Ad - I)
    A = (2.0 / Ts) * np.linalg.solve(Ad + eye, Ad - eye)
    # Bd = (I - A Ts/2)^-1 B Ts  <=>  B = (I - A Ts/2) Bd / Ts
    B = (eye - 0.5 * Ts * A) @ Bd / Ts
    return A, B


# --------------------------------------------------------------------------------------------
# Simulation and fit
# --------------------------------------------------------------------------------------------


def simulate_zoh(model: LinearModel, u_dev: np.ndarray, Ts: float) -> np.ndarray:
    """Exact response of a continuous model to ZOH inputs, from ``x = 0``.

    Parameters
    ----------
    model : LinearModel
    u_dev : ndarray (K, m)
        Input deviations; row ``k`` is held over ``[t_k, t_k+1)``.
    Ts : float
        Sample time, s.

    Returns
    -------
    ndarray (K, p)
        Output deviations at ``t_k`` (``y_k = C x_k + D u_k``).
    """
    u_dev = np.atleast_2d(np.asarray(u_dev, float))
    Ad, Bd = zoh_discretize(model.A, model.B, Ts)
    x = np.zeros((u_dev.shape[0], model.n_states))
    for k in range(u_dev.shape[0] - 1):
        x[k + 1] = Ad @ x[k] + Bd @ u_dev[k]
    return x @ model.C.T + u_dev @ model.D.T


def nrmse_fit(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """Fit in percent per output: ``100 (1 - ||y - ŷ|| / ||y - mean(y)||)`` (MATLAB ``compare``).

    100 is a perfect fit, 0 is no better than the mean; it can be negative. An output that does not
    vary at all has an undefined fit (NaN).
    """
    y = np.asarray(y, float)
    y_hat = np.asarray(y_hat, float)
    if y.shape != y_hat.shape:
        raise ValueError(f"nrmse_fit: y has shape {y.shape} but y_hat has {y_hat.shape}")
    y2 = y.reshape(len(y), -1)
    e = np.linalg.norm(y2 - y_hat.reshape(y2.shape), axis=0)
    s = np.linalg.norm(y2 - y2.mean(axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        fit = np.where(s > 0, 100.0 * (1.0 - e / np.where(s > 0, s, 1.0)), np.nan)
    return fit if y.ndim > 1 else fit[0]


# --------------------------------------------------------------------------------------------
# Subspace start
# --------------------------------------------------------------------------------------------


@dataclass
class SubspaceStart:
    """A subspace estimate: discrete model, its continuous counterpart and how it was converted.

    Attributes
    ----------
    method : str
        ``"era(decimation=q)"`` or ``"nfoursid"``.
    Ad, Bd, Cd, Dd : ndarray
        The discrete model at ``Ts`` (``Dd``: the method's own feedthrough estimate).
    A, B : ndarray
        The continuous ``(A, B)`` (``C = Cd``), see :func:`d2c_zoh`.
    conversion : str
        How the continuous model was obtained.
    """

    method: str
    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    A: np.ndarray
    B: np.ndarray
    conversion: str

    def simulate(self, u_dev: np.ndarray) -> np.ndarray:
        """The discrete model's own response to ``u_dev`` from ``x = 0`` (with its ``Dd``).

        Row ``k`` of the result is ``Cd x_k + Dd u_k``: unlike the refined continuous models, a
        subspace estimate may put part of the response into a direct feedthrough.
        """
        u_dev = np.atleast_2d(np.asarray(u_dev, float))
        x = np.zeros((u_dev.shape[0], self.Ad.shape[0]))
        for k in range(u_dev.shape[0] - 1):
            x[k + 1] = self.Ad @ x[k] + self.Bd @ u_dev[k]
        return x @ self.Cd.T + u_dev @ self.Dd.T

    def dc_gain(self) -> np.ndarray:
        """Steady-state gain of the discrete model, ``Dd + Cd (I - Ad)^-1 Bd``."""
        n = self.Ad.shape[0]
        return self.Dd + self.Cd @ np.linalg.solve(np.eye(n) - self.Ad, self.Bd)


def nfoursid_start(datasets: Sequence[tuple[np.ndarray, np.ndarray]], order: int = 4,
                   Ts: float = 1.0, num_block_rows: int = 10) -> SubspaceStart:
    """N4SID (PO-MOESP, package ``nfoursid``) on the concatenated deviation data.

    Parameters
    ----------
    datasets : sequence of (u_dev, y_dev)
        Identification experiments in deviation variables.
    order : int
        Model order.
    Ts : float
        Sample time, s.
    num_block_rows : int
        Block rows of the Hankel matrices.

    Notes
    -----
    The experiments are concatenated; at each junction the state jumps from the end of one response
    back to rest. More important: a step is persistently exciting of order one only, far below the
    ``2 * num_block_rows`` that PO-MOESP's rank conditions ask for, so on pure step data this
    estimate is often poor (on the tests' synthetic system it misplaces the poles and puts most of
    the DC gain into ``D``). It is kept as a candidate start; :func:`era_start` is made for steps.
    """
    from nfoursid.nfoursid import NFourSID

    u = np.vstack([d[0] for d in datasets])
    y = np.vstack([d[1] for d in datasets])
    m, p = u.shape[1], y.shape[1]
    ucols = [f"u{j + 1}" for j in range(m)]
    ycols = [f"y{i + 1}" for i in range(p)]
    frame = pd.DataFrame(np.hstack([u, y]), columns=ucols + ycols)
    n4 = NFourSID(frame, output_columns=ycols, input_columns=ucols, num_block_rows=num_block_rows)
    n4.subspace_identification()
    ss, _ = n4.system_identification(rank=order)
    A, B, how = d2c_zoh(ss.a, ss.b, Ts)
    return SubspaceStart(method="nfoursid", Ad=ss.a, Bd=ss.b, Cd=ss.c, Dd=ss.d, A=A, B=B,
                         conversion=how)


def step_response_estimate(datasets: Sequence[tuple[np.ndarray, np.ndarray]],
                           n_lags: int | None = None) -> np.ndarray:
    """Least-squares step responses ``S_l`` (``p x m``, lag ``l = 0, 1, ...``) from step data.

    The data are modelled as ``y_k = sum_l S_l Δu_{k-l}`` with ``Δu_k = u_k - u_{k-1}`` and rest
    before ``k = 0``: exact for a linear system from steady state, with no assumption on the input
    sequence beyond being piecewise constant. With step inputs ``Δu`` is sparse, so the normal
    equations are formed cheaply (they are diagonal when each experiment is a single step).

    Parameters
    ----------
    datasets : sequence of (u_dev, y_dev)
    n_lags : int, optional
        Number of lags; default the longest span that every input's data covers (so that every
        ``S_l`` is determined by data).

    Returns
    -------
    ndarray (n_lags, p, m)

    Raises
    ------
    ValueError
        If an input never changes in the data (its step response cannot be estimated).
    """
    from scipy import sparse

    m = datasets[0][0].shape[1]
    p = datasets[0][1].shape[1]
    span = np.zeros(m, int)
    for u, _ in datasets:
        du = np.diff(u, axis=0, prepend=np.zeros((1, m)))
        for j in range(m):
            nz = np.flatnonzero(du[:, j])
            if nz.size:
                span[j] = max(span[j], len(u) - nz[0])
    if np.any(span == 0):
        raise ValueError(f"inputs {np.flatnonzero(span == 0).tolist()} never change in the "
                         "identification data; every input needs at least one step")
    L = int(span.min()) if n_lags is None else int(n_lags)
    rows, cols, vals, offset, Y = [], [], [], 0, []
    for u, y in datasets:
        K = len(u)
        du = np.diff(u, axis=0, prepend=np.zeros((1, m)))
        for k0, j in zip(*np.nonzero(du)):
            lags = np.arange(min(L, K - k0))
            rows.append(offset + k0 + lags)
            cols.append(lags * m + j)
            vals.append(np.full(lags.size, du[k0, j]))
        offset += K
        Y.append(y)
    Phi = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                            shape=(offset, L * m))
    G = (Phi.T @ Phi).toarray()
    rhs = Phi.T @ np.vstack(Y)
    if np.any(np.diag(G) <= 0):
        raise ValueError(f"n_lags = {L} is longer than the data after the steps")
    theta = sla.solve(G, rhs, assume_a="pos")
    return theta.reshape(L, m, p).transpose(0, 2, 1)


def era_start(datasets: Sequence[tuple[np.ndarray, np.ndarray]] | None, order: int = 4,
              Ts: float = 1.0, max_block_rows: int = 150, decimation: int = 1,
              step_responses: np.ndarray | None = None) -> SubspaceStart:
    """Eigensystem realization (Ho-Kalman / Kung) from the estimated step responses.

    The Markov parameters ``H_l = S_l - S_{l-1}`` of :func:`step_response_estimate` fill a block
    Hankel matrix; its rank-``order`` SVD gives ``(Ad, Bd, Cd)`` (Juang and Pappa, 1985). This is the
    subspace method for step and impulse data: unlike PO-MOESP it needs no persistent excitation.

    Parameters
    ----------
    datasets : sequence of (u_dev, y_dev), or None if ``step_responses`` is given
    order : int
    Ts : float
        Sample time, s.
    max_block_rows : int
        Upper limit on the Hankel block rows (= columns); at most half the estimated lags are
        used. 150 lags resolve time constants up to a few minutes at ``Ts = 1 s`` and keep the
        SVD small (``2 * 150`` square for a 2x2 plant).
    decimation : int
        Realize the model sampled at ``decimation * Ts``: its Markov parameters are
        ``S_{lq} - S_{(l-1)q}`` (exact, the step response of a ZOH system sampled more slowly is
        the step response of the slower ZOH system). Differences over ``q`` samples carry ``q``
        times more signal against the same noise, and noise modes near the Nyquist frequency drop
        out; modes faster than ``1 / (q Ts)`` are lost to this start (the refinement runs at ``Ts``).
    step_responses : ndarray (L, p, m), optional
        The output of :func:`step_response_estimate`, if already computed.
    """
    if decimation < 1:
        raise ValueError(f"era_start: decimation = {decimation} must be a positive integer")
    S = step_response_estimate(datasets) if step_responses is None else step_responses
    S = S[::decimation]
    Ts = Ts * decimation
    H = np.diff(S, axis=0, prepend=np.zeros((1,) + S.shape[1:]))
    r = min(max_block_rows, (len(H) - 2) // 2)
    if r < order:
        raise ValueError(f"too few lags ({len(H)}) in the step responses for an order-{order} "
                         "realization; make the experiments longer")
    p, m = H.shape[1:]
    lag = np.add.outer(np.arange(r), np.arange(r))  # block (i, j) holds H[i + j + 1]
    H0 = H[lag + 1].transpose(0, 2, 1, 3).reshape(r * p, r * m)
    H1 = H[lag + 2].transpose(0, 2, 1, 3).reshape(r * p, r * m)
    U, sv, Vt = np.linalg.svd(H0, full_matrices=False)
    U, sv, Vt = U[:, :order], sv[:order], Vt[:order]
    Si, Sh = np.diag(sv ** -0.5), np.diag(sv ** 0.5)
    Ad = Si @ U.T @ H1 @ Vt.T @ Si
    Bd = (Sh @ Vt)[:, :m]
    Cd = (U @ Sh)[:p]
    A, B, how = d2c_zoh(Ad, Bd, Ts)
    return SubspaceStart(method=f"era(decimation={decimation})", Ad=Ad, Bd=Bd, Cd=Cd, Dd=H[0],
                         A=A, B=B, conversion=how)


# --------------------------------------------------------------------------------------------
# Stable block-companion parametrization
# --------------------------------------------------------------------------------------------
#
# A is block diagonal with 2x2 blocks in companion form [[0, 1], [-a0, -a1]]. A second-order block
# is stable if and only if a0 > 0 and a1 > 0 (Routh-Hurwitz), so a0 = exp(θ0), a1 = exp(θ1) makes
# every parameter vector a stable model; a block can hold two real poles or a complex pair and can
# move between the two. (An odd order adds one 1x1 block, pole -exp(θ).) The realization is made
# unique by fixing, per block, the column of B of one input ("the normalising input") to (0, 1)
# (or 1 for a 1x1 block): the similarity transforms that keep a companion block are the
# polynomials αI + βM in it, two per block, and this removes exactly them. The other columns of B
# are free. C (and D if asked for) enter the outputs linearly: for given (A, B) they are solved by
# linear least squares (variable projection, Golub and Pereyra 1973), so the search runs over
# (A, B) only, 8 numbers for a fourth-order 2x2 model.

#: Bounds on the log-parameters, so that a wild trial step cannot overflow ``exp``; they allow
#: poles from about 1e-9 to 1e8 1/s, far outside anything the data can support.
_LOG_BOUNDS = (-40.0, 40.0)


@dataclass(frozen=True)
class _Structure:
    block_sizes: tuple[int, ...]
    norm_input: tuple[int, ...]   # per block, the input whose B column is fixed
    m: int


def _real_modes(A: np.ndarray) -> list[tuple[complex, list[np.ndarray]]]:
    """Eigenvalues of ``A`` with real invariant-subspace bases, slowest first.

    A real eigenvalue gives one column (its eigenvector); a pair ``σ ± jω`` gives the two columns
    ``[Re v, Im v]`` of the eigenvector of ``σ + jω``, in which ``A`` acts as ``[[σ, ω], [-ω, σ]]``.
    """
    ev, V = np.linalg.eig(A)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(ev))))
    pos = [i for i in range(len(ev)) if ev[i].imag > tol]
    neg = [i for i in range(len(ev)) if ev[i].imag < -tol]
    if len(pos) != len(neg):
        raise ValueError("A has complex eigenvalues without conjugates; it is not real")
    modes = [(complex(ev[i]), [V[:, i].real, V[:, i].imag]) for i in pos]
    modes += [(complex(ev[i].real), [V[:, i].real]) for i in range(len(ev))
              if abs(ev[i].imag) <= tol]
    modes.sort(key=lambda mode: -mode[0].real)
    T = np.column_stack([c for _, cols in modes for c in cols])
    if np.linalg.cond(T) > 1e10:
        raise ValueError("A is (nearly) defective (repeated poles without a full set of "
                         "eigenvectors); it cannot be brought to modal form")
    return modes


def _admissible(lam: complex, floor: float, ceiling: float) -> complex:
    """A starting pole moved into the region the refinement can work in.

    Unstable or marginal poles (``Re >= -floor``) are mirrored into the left half plane (at least
    ``floor`` inside). Poles faster than ``ceiling`` (``|λ| > ceiling``) are replaced by the real
    pole ``-ceiling``: at the sample time such a mode dies within a sample, so its parameters
    have almost no effect on the simulated outputs and a gradient search cannot bring it back;
    on noisy step data they are what a subspace start fits to the noise.
    """
    if abs(lam) > ceiling:
        return complex(-ceiling, 0.0)
    return lam if lam.real < -floor else complex(-max(abs(lam.real), floor), lam.imag)


def _model_to_theta(A: np.ndarray, B: np.ndarray, floor: float, ceiling: float
                    ) -> tuple[np.ndarray, _Structure, list[str]]:
    """Parameters of the block-companion form equivalent to ``(A, B)`` (poles made admissible).

    Complex pairs make one block each; the real poles, slowest first, are paired in turn (an odd
    one left makes a 1x1 block). ``C`` is not needed: it is re-solved from the data.
    """
    m = B.shape[1]
    modes = _real_modes(A)
    cplx = [md for md in modes if len(md[1]) == 2]
    reals = [md for md in modes if len(md[1]) == 1]
    groups = [([lam, lam.conjugate()], cols) for lam, cols in cplx]
    for i in range(0, len(reals) - 1, 2):
        groups.append(([reals[i][0], reals[i + 1][0]], reals[i][1] + reals[i + 1][1]))
    if len(reals) % 2:
        groups.append(([reals[-1][0]], reals[-1][1]))
    T = np.column_stack([c for _, cols in groups for c in cols])
    Ti = np.linalg.inv(T)
    Ab, Bb = Ti @ A @ T, Ti @ B
    notes = []
    theta, sizes, norm_in = [], [], []
    i0 = 0
    for poles, _ in groups:
        s = len(poles)
        Ak, Bk = Ab[i0:i0 + s, i0:i0 + s], Bb[i0:i0 + s]
        lam = [_admissible(z, floor, ceiling) for z in poles]
        for z, zs in zip(poles, lam):
            if z != zs:
                notes.append(f"starting pole {z:.4g} 1/s moved to {zs:.4g} 1/s (stable, and "
                             "no faster than the sampling resolves)")
        if s == 1:
            j = int(np.argmax(np.abs(Bk[0])))
            theta += [math.log(-lam[0].real)]
            theta += list(np.delete(Bk[0] / Bk[0, j], j))
        else:
            # The input whose column makes (Ak, b) best controllable is fixed to (0, 1): the
            # change of coordinates Tk takes (Ak, b) to the companion form with b = (0, 1).
            scores = []
            for j in range(m):
                sv = np.linalg.svd(np.column_stack([Bk[:, j], Ak @ Bk[:, j]]), compute_uv=False)
                scores.append(sv[-1] / max(sv[0], 1e-300))
            j = int(np.argmax(scores))
            if scores[j] < 1e-10:
                raise ValueError("a mode pair of the starting model is not excited by any input")
            Q = np.column_stack([Bk[:, j], Ak @ Bk[:, j]])
            Qz = np.array([[0.0, 1.0], [1.0, np.trace(Ak)]])  # [b, M b] in companion form
            Bz = np.linalg.solve(Q @ np.linalg.inv(Qz), Bk)
            a1 = float(-(lam[0] + lam[1]).real)
            a0 = float((lam[0] * lam[1]).real)
            theta += [math.log(a0), math.log(a1)]
            theta += list(np.delete(Bz, j, axis=1).ravel())
        sizes.append(s)
        norm_in.append(j)
        i0 += s
    return np.array(theta), _Structure(tuple(sizes), tuple(norm_in), m), notes


def _theta_to_blocks(theta: np.ndarray, st: _Structure) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per block ``(A_k, B_k)`` from the parameter vector."""
    blocks = []
    i = 0
    m = st.m
    lo, hi = _LOG_BOUNDS
    for s, j in zip(st.block_sizes, st.norm_input):
        if s == 1:
            Ak = np.array([[-math.exp(min(max(theta[i], lo), hi))]])
            i += 1
            Bk = np.insert(theta[i:i + m - 1], j, 1.0).reshape(1, m)
            i += m - 1
        else:
            a0 = math.exp(min(max(theta[i], lo), hi))
            a1 = math.exp(min(max(theta[i + 1], lo), hi))
            i += 2
            Ak = np.array([[0.0, 1.0], [-a0, -a1]])
            free = theta[i:i + 2 * (m - 1)].reshape(2, m - 1)
            i += 2 * (m - 1)
            Bk = np.insert(free, j, np.array([0.0, 1.0]), axis=1)
        blocks.append((Ak, Bk))
    return blocks


def _zoh_block(Ak: np.ndarray, Bk: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form ZOH discretization of a 1x1 block or a 2x2 companion block.

    For ``A = [[0, 1], [-a0, -a1]]``, with ``s = -a1/2`` and ``q = s^2 - a0``,
    ``e^{A t} = e^{s t} (c(t) I + g(t) (A - s I))`` where ``c = cosh(√q t)``, ``g = sinh(√q t)/√q``
    (``cos``/``sin`` for ``q < 0``, a series near the double pole ``q = 0``), and
    ``∫_0^T e^{A τ} dτ = A^{-1} (e^{A T} - I)`` (``a0 > 0``). Equal to ``expm`` of the augmented
    matrix to round-off, and much cheaper for these tiny matrices (the refinement discretises
    thousands of times).
    """
    if Ak.shape[0] == 1:
        lam = Ak[0, 0]
        x = lam * Ts
        gamma = Ts * (np.expm1(x) / x if x != 0.0 else 1.0)
        return np.array([[math.exp(x)]]), gamma * Bk
    a0, a1 = -Ak[1, 0], -Ak[1, 1]
    if a0 * Ts * Ts < 1e-6:
        # A^{-1} (e^{AT} - I) loses about eps / (a0 T^2) to cancellation; use expm there
        return zoh_discretize(Ak, Bk, Ts)
    s = -0.5 * a1
    q = s * s - a0
    t = Ts
    z = q * t * t
    if abs(z) < 1e-4:
        es = math.exp(s * t)
        ec = es * (1.0 + z / 2 + z * z / 24 + z ** 3 / 720)
        eg = es * t * (1.0 + z / 6 + z * z / 120 + z ** 3 / 5040)
    elif q > 0:
        d = math.sqrt(q)
        e1, e2 = math.exp((s + d) * t), math.exp((s - d) * t)
        ec, eg = 0.5 * (e1 + e2), (e1 - e2) / (2.0 * d)
    else:
        d = math.sqrt(-q)
        es = math.exp(s * t)
        ec, eg = es * math.cos(d * t), es * math.sin(d * t) / d
    M = ec * np.eye(2) + eg * (Ak - s * np.eye(2))
    Ainv = np.array([[-a1 / a0, -1.0 / a0], [1.0, 0.0]])
    return M, Ainv @ (M - np.eye(2)) @ Bk


def _block_states(blocks, u_dev: np.ndarray, Ts: float) -> np.ndarray:
    """Exact ZOH state trajectories ``x_k`` (from ``x_0 = 0``) of a block-diagonal ``(A, B)``.

    Each block discretises to ``(M, Bd)`` of order 1 or 2; state ``i`` of a 2x2 block responds to
    input ``j`` through ``e_i^T (zI - M)^-1 b_j``, with ``(zI - M)^-1 = (zI + M - tr(M) I) /
    det(zI - M)``. Low-order polynomials stay well conditioned even with poles close to 1, and
    ``scipy.signal.lfilter`` runs in C, which keeps the many simulations of the search cheap.

    Parameters
    ----------
    blocks : list of (A_k, B_k)
    u_dev : ndarray (K, ..., m)
        Inputs, time along the first axis; further axes (e.g. experiments) are filtered together.
    Ts : float

    Returns
    -------
    ndarray (K, ..., n)
    """
    m = u_dev.shape[-1]
    cols = []
    for Ak, Bk in blocks:
        M, Bd = _zoh_block(Ak, Bk, Ts)
        if M.shape[0] == 1:
            den = np.array([1.0, -M[0, 0]])
            cols.append(sum(lfilter([0.0, Bd[0, j]], den, u_dev[..., j], axis=0)
                            for j in range(m)))
        else:
            tr = M[0, 0] + M[1, 1]
            den = np.array([1.0, -tr, M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]])
            NB = (M - tr * np.eye(2)) @ Bd
            for i in range(2):
                cols.append(sum(lfilter([0.0, Bd[i, j], NB[i, j]], den, u_dev[..., j], axis=0)
                                for j in range(m)))
    return np.stack(cols, axis=-1)


def _output_map(X: np.ndarray, U: np.ndarray, Y: np.ndarray, fit_D: bool
                ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares ``C`` (and ``D``) in ``Y ≈ X C^T + U D^T``.

    Each output is its own least-squares problem, so the output weights do not change the solution.
    """
    R = np.hstack([X, U]) if fit_D else X
    theta, *_ = np.linalg.lstsq(R, Y, rcond=None)
    n = X.shape[1]
    C = theta[:n].T
    D = theta[n:].T if fit_D else np.zeros((Y.shape[1], U.shape[1]))
    return C, D


# --------------------------------------------------------------------------------------------
# Output-error refinement
# --------------------------------------------------------------------------------------------


@dataclass
class RefinementReport:
    """What the least-squares search did (costs: half the sum of squared weighted errors)."""

    cost_start: float
    cost_end: float
    n_evaluations: int
    status: int
    message: str
    notes: list[str] = field(default_factory=list)


def output_weights(datasets: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Per-output weights ``1 / std`` of the output deviations over all given experiments."""
    y = np.vstack([d[1] for d in datasets])
    s = y.std(axis=0)
    if np.any(s <= 0):
        raise ValueError(f"an output does not move in the identification data (std = {s}); "
                         "the steps are too small or the outputs are not connected to the inputs")
    return 1.0 / s


def refine_output_error(A: np.ndarray, B: np.ndarray,
                        datasets: Sequence[tuple[np.ndarray, np.ndarray]], Ts: float = 1.0,
                        fit_D: bool = False, pole_floor: float = 1e-5,
                        pole_ceiling: float | None = None, max_nfev: int = 200,
                        tol: float = 1e-10) -> tuple[tuple[np.ndarray, ...], RefinementReport]:
    """Minimise the weighted simulation error of a continuous model over all experiments.

    Parameters
    ----------
    A, B : ndarray
        Starting continuous ``(A, B)`` (deviation variables); ``C`` and ``D`` are solved from the
        data for every trial ``(A, B)``, so they need no start.
    datasets : sequence of (u_dev, y_dev)
        Identification experiments; each is simulated from ``x = 0`` (they start at steady state).
        Each output's error is weighted by :func:`output_weights`.
    Ts : float
        Sample time, s.
    fit_D : bool
        Estimate a direct feedthrough ``D`` (default: ``D = 0``, see the module's notes).
    pole_floor : float
        Starting poles with real part above ``-pole_floor`` (1/s) are mirrored or moved to
        ``-pole_floor`` so that the search starts from a stable model.
    pole_ceiling : float, optional
        Starting poles faster than this (1/s) are replaced by ``-pole_ceiling`` (see
        :func:`_admissible`); default ``1 / Ts``.
    max_nfev : int
        ``max_nfev`` of ``least_squares``. From a start near the best minimum the search converges
        in a few tens; a start that needs far more is wandering towards a worse local minimum,
        and another start will do better.
    tol : float
        ``ftol``, ``xtol`` and ``gtol`` of :func:`scipy.optimize.least_squares` (Levenberg-Marquardt).

    Returns
    -------
    (A, B, C, D) : tuple of ndarray
        The refined model (block-companion realization).
    RefinementReport
    """
    w = output_weights(datasets)
    theta0, st, notes = _model_to_theta(np.asarray(A, float), np.asarray(B, float), pole_floor,
                                        1.0 / Ts if pole_ceiling is None else pole_ceiling)
    U = np.vstack([u for u, _ in datasets])
    Y = np.vstack([y for _, y in datasets])
    # All experiments are filtered in one call per path: padded with zeros at their ends (which
    # cannot act on earlier samples) into a (K_max, n_experiments, m) array, the padding dropped.
    lengths = [len(u) for u, _ in datasets]
    U_pad = np.zeros((max(lengths), len(datasets), U.shape[1]))
    for e, (u, _) in enumerate(datasets):
        U_pad[:len(u), e] = u
    valid = np.arange(max(lengths))[None, :] < np.array(lengths)[:, None]  # (experiment, k)

    def states(theta):
        blocks = _theta_to_blocks(theta, st)
        return blocks, _block_states(blocks, U_pad, Ts).transpose(1, 0, 2)[valid]

    def residuals(theta):
        _, X = states(theta)
        C, D = _output_map(X, U, Y, fit_D)
        return ((X @ C.T + U @ D.T - Y) * w).ravel()

    r0 = residuals(theta0)
    # Levenberg-Marquardt (MINPACK): unconstrained, small, and here many times faster per
    # iteration than the trust-region reflective method.
    sol = least_squares(residuals, theta0, method="lm", x_scale="jac", max_nfev=max_nfev,
                        xtol=tol, ftol=tol, gtol=tol)
    blocks, X = states(sol.x)
    C, D = _output_map(X, U, Y, fit_D)
    A = sla.block_diag(*[b[0] for b in blocks])
    B = np.vstack([b[1] for b in blocks])
    report = RefinementReport(cost_start=0.5 * float(r0 @ r0), cost_end=float(sol.cost),
                              n_evaluations=int(sol.nfev), status=int(sol.status),
                              message=str(sol.message), notes=notes)
    return (A, B, C, D), report


def to_modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, ...]:
    """A real modal realization: diagonal for real poles, ``[[σ, ω], [-ω, σ]]`` for pairs.

    Slowest mode first; each mode's rows of ``B`` scaled to unit RMS norm so that the states have
    comparable sizes (a scalar per mode keeps its block unchanged). Raises ``ValueError`` if ``A``
    is (nearly) defective.
    """
    modes = _real_modes(A)
    T = np.column_stack([c for _, cols in modes for c in cols])
    sizes = [len(cols) for _, cols in modes]
    Ti = np.linalg.inv(T)
    Am, Bm, Cm = Ti @ A @ T, Ti @ B, C @ T
    S = np.ones(A.shape[0])
    i0 = 0
    for s in sizes:
        nb = np.linalg.norm(Bm[i0:i0 + s])
        if nb > 0:
            S[i0:i0 + s] = nb / math.sqrt(s)
        i0 += s
    Bm = Bm / S[:, None]
    Cm = Cm * S[None, :]
    # exact zeros outside the blocks (only round-off is there)
    mask = sla.block_diag(*[np.ones((s, s)) for s in sizes]).astype(bool)
    return np.where(mask, Am, 0.0), Bm, Cm


# --------------------------------------------------------------------------------------------
# Identification from data, and from the plant
# --------------------------------------------------------------------------------------------


@dataclass
class IdentificationResult:
    """An identified model with the data and the figures that qualify it.

    Attributes
    ----------
    model : LinearModel
        The refined continuous model; its ``meta`` holds the experiments, fits, poles, DC gain.
    start : LinearModel
        The subspace estimate converted to continuous time (before refinement).
    fit_identification, fit_validation : dict[str, list[float]]
        Fit in percent per output, per experiment name, plus ``"all"`` (all experiments concatenated).
    identification_data, validation_data : list of DataFrame
    refinement : RefinementReport
        The refinement from the chosen start.
    candidates : list of StartCandidate
        Every start tried, with its cost before and after refinement.
    linearization : LinearModel or None
        The plant's exact linearization at the operating point, when the plant offers one.
    """

    model: LinearModel
    start: LinearModel
    fit_identification: dict
    fit_validation: dict
    identification_data: list
    validation_data: list
    refinement: RefinementReport
    candidates: list = field(default_factory=list)
    linearization: LinearModel | None = None


def _fits(model: LinearModel, frames: Sequence[pd.DataFrame], Ts: float) -> dict:
    out, ys, yh = {}, [], []
    for i, df in enumerate(frames):
        u, y = to_deviation(df, model.u_op, model.y_op)
        y_hat = simulate_zoh(model, u, Ts)
        out[df.attrs.get("experiment", f"experiment_{i}")] = nrmse_fit(y, y_hat).tolist()
        ys.append(y)
        yh.append(y_hat)
    if frames:
        out["all"] = nrmse_fit(np.vstack(ys), np.vstack(yh)).tolist()
    return out


@dataclass
class StartCandidate:
    """One starting model and where the refinement took it."""

    method: str
    conversion: str
    cost_start: float
    cost_end: float
    n_evaluations: int
    notes: list[str]


def identify_from_data(identification_data: Sequence[pd.DataFrame],
                       validation_data: Sequence[pd.DataFrame], u_op: np.ndarray,
                       y_op: np.ndarray, Ts: float = 1.0, order: int = 4,
                       era_decimations: Sequence[int] = (1, 3, 10), use_nfoursid: bool = True,
                       nfoursid_block_rows: int = 10, fit_D: bool = False) -> IdentificationResult:
    """Subspace starts, output-error refinement and validation on recorded step experiments.

    Output-error fitting has local minima. The refinement is therefore run from several subspace
    starts: ERA on the estimated step responses at the given decimations, and N4SID (nfoursid) on
    the raw data; the refined model with the lowest identification cost is kept (the first one on
    a tie, so the result is deterministic). All candidates are listed in the model's ``meta``.

    Parameters
    ----------
    identification_data, validation_data : sequence of DataFrame
        Experiments as from :func:`run_experiments` (columns ``t, u1, u2, y1, y2``), each from
        the steady state ``(u_op, y_op)``.
    u_op, y_op : ndarray (2,)
        The operating point (the steady state the experiments start from).
    Ts : float
        Sample time, s.
    order : int
        Model order (the paper's: 4).
    era_decimations : sequence of int
        Decimations of the ERA starts (see :func:`era_start`).
    use_nfoursid : bool
        Also start from the nfoursid estimate.
    nfoursid_block_rows : int
        Hankel block rows of the nfoursid start.
    fit_D : bool
        Estimate a feedthrough (default ``D = 0``).
    """
    if not identification_data:
        raise ValueError("identify_from_data: no identification experiments given")
    if order < 1:
        raise ValueError(f"identify_from_data: order = {order} must be at least 1")
    if not era_decimations and not use_nfoursid:
        raise ValueError("identify_from_data: no starting method (era_decimations is empty and "
                         "use_nfoursid is False)")
    u_op = np.asarray(u_op, float).ravel()
    y_op = np.asarray(y_op, float).ravel()
    id_sets = [to_deviation(df, u_op, y_op) for df in identification_data]
    S = step_response_estimate(id_sets)
    starts: list[tuple[str, object]] = [
        (f"era(decimation={q})", lambda q=q: era_start(None, order, Ts, decimation=q,
                                                        step_responses=S))
        for q in era_decimations]
    if use_nfoursid:
        starts.append(("nfoursid", lambda: nfoursid_start(id_sets, order, Ts,
                                                          nfoursid_block_rows)))
    candidates, refined = [], []
    for name, make in starts:
        try:
            ss = make()
            (A, B, C, D), rep = refine_output_error(ss.A, ss.B, id_sets, Ts=Ts, fit_D=fit_D)
        except (ValueError, np.linalg.LinAlgError) as exc:
            candidates.append(StartCandidate(name, "", math.nan, math.nan, 0,
                                             [f"failed: {exc}"]))
            continue
        candidates.append(StartCandidate(ss.method, ss.conversion, rep.cost_start, rep.cost_end,
                                         rep.n_evaluations, rep.notes))
        refined.append((ss, (A, B, C, D), rep))
    if not refined:
        raise ValueError("identification failed from every start: "
                         + "; ".join(f"{c.method}: {c.notes}" for c in candidates))
    # Several starts usually reach the same minimum, with costs equal to round-off; the first
    # within a relative 1e-8 of the lowest is kept, so that round-off does not decide.
    lowest = min(r[2].cost_end for r in refined)
    ss, (A, B, C, D), rep = next(r for r in refined if r[2].cost_end <= lowest * (1 + 1e-8))
    start = LinearModel(ss.A, ss.B, ss.Cd, ss.Dd if fit_D else np.zeros_like(ss.Dd), u_op, y_op,
                        meta={"stage": f"subspace start {ss.method}, in continuous time",
                              "conversion": ss.conversion})
    try:
        A, B, C = to_modal_form(A, B, C)
        realization = "real modal form, slowest mode first, rows of B of unit RMS norm per mode"
    except ValueError:
        realization = "block-companion form (A is nearly defective, no modal form)"
    model = LinearModel(A, B, C, D, u_op, y_op)
    fit_id = _fits(model, identification_data, Ts)
    fit_val = _fits(model, validation_data, Ts)
    # The data's own look at a direct feedthrough: the step response at lag 0 (y(t_k) against the
    # step applied from t_k on), relative to the largest steady-state response.
    lag0 = float(np.abs(S[0]).max() / max(np.abs(S[-1]).max(), 1e-300))
    model.meta = {
        "description": (f"order-{order} continuous-time model in deviation variables, identified "
                        "from step experiments (subspace start, output-error refinement)"),
        "Ts_s": Ts,
        "order": order,
        "realization": realization,
        "feedthrough": ("estimated" if fit_D else
                        "fixed D = 0 (ZOH sampling: y(t_k) is read before u(t_k) acts)"),
        "step_response_lag0_over_steady_state": lag0,
        "start_chosen": ss.method,
        "start_candidates": [asdict(c) for c in candidates],
        "refinement": asdict(rep),
        "poles_1_per_s": _complex_list(model.poles()),
        "dc_gain": model.dc_gain().tolist(),
        "dc_gain_units": "rows (Tsec_evap_out °C, TSH K) per columns (Av %, N Hz)",
        "fit_percent_identification": fit_id,
        "fit_percent_validation": fit_val,
        "fit_definition": "100 (1 - ||y - yhat|| / ||y - mean(y)||) per output (MATLAB compare)",
    }
    return IdentificationResult(model=model, start=start, fit_identification=fit_id,
                                fit_validation=fit_val,
                                identification_data=list(identification_data),
                                validation_data=list(validation_data), refinement=rep,
                                candidates=candidates)


def _complex_list(z: np.ndarray) -> list:
    """Poles as ``[re, im]`` pairs (JSON has no complex numbers)."""
    return [[float(np.real(v)), float(np.imag(v))] for v in z]


def experiment_to_dict(e: StepExperiment) -> dict:
    return asdict(e)


def experiment_from_dict(d: dict) -> StepExperiment:
    return StepExperiment(name=d["name"], steps=tuple(Step(**s) for s in d["steps"]),
                          duration_s=float(d["duration_s"]), Ts_s=float(d.get("Ts_s", 1.0)))


def identify(plant, identification_experiments: Sequence[StepExperiment] | None = None,
             validation_experiments: Sequence[StepExperiment] | None = None,
             u0: np.ndarray | None = None, d0: np.ndarray | None = None, order: int = 4,
             fit_D: bool = False, progress: bool = True, **options) -> IdentificationResult:
    """Run the step experiments on the plant and identify a model from them.

    Parameters
    ----------
    plant : PlantSimulator-like
        See :func:`run_experiments`.
    identification_experiments, validation_experiments : sequence of StepExperiment, optional
        Default: :func:`default_identification_experiments`, :func:`default_validation_experiments`.
    u0, d0 : ndarray, optional
        The operating point's inputs and disturbances (default: the benchmark's ``U0``, ``D0``).
    order, fit_D, **options
        See :func:`identify_from_data`.
    progress : bool
        Show progress bars.
    """
    if u0 is None or d0 is None:
        u0 = signals.U0 if u0 is None else u0
        d0 = signals.D0 if d0 is None else d0
    u0 = np.asarray(u0, float).ravel()
    d0 = np.asarray(d0, float).ravel()
    id_exp = list(identification_experiments or default_identification_experiments())
    val_exp = list(validation_experiments or default_validation_experiments())
    names = [e.name for e in id_exp + val_exp]
    if len(set(names)) != len(names):
        raise ValueError(f"experiment names must be unique, got {names}")
    y_op = np.asarray(plant.reset(u0, d0), float).ravel()
    id_data = run_experiments(plant, id_exp, u0, d0, progress=progress)
    val_data = run_experiments(plant, val_exp, u0, d0, progress=progress)
    res = identify_from_data(id_data, val_data, u0, y_op, Ts=plant.Ts_s, order=order,
                             fit_D=fit_D, **options)
    res.model.meta["operating_point"] = {"u0": u0.tolist(), "d0": d0.tolist(),
                                         "y0": y_op.tolist()}
    res.linearization = plant_linearization(plant, u0, d0)
    if res.linearization is not None:
        res.model.meta["plant_linearization"] = compare_with_linearization(res)
    res.model.meta["identification_experiments"] = [experiment_to_dict(e) for e in id_exp]
    res.model.meta["validation_experiments"] = [experiment_to_dict(e) for e in val_exp]
    return res


def plant_linearization(plant, u0: np.ndarray, d0: np.ndarray) -> LinearModel | None:
    """The plant's exact linearization at ``(u0, d0)`` as a LinearModel, if the plant offers one.

    Works with :class:`refrig.plant.PlantSimulator` (its ``plant`` has ``steady_state`` and
    ``linearize``); the charge-preserving restriction is used (the full state has a zero
    eigenvalue from the conserved refrigerant charge). Returns ``None`` for other plants.
    """
    inner = getattr(plant, "plant", None)
    if inner is None or not (hasattr(inner, "linearize") and hasattr(inner, "steady_state")):
        return None
    ss = inner.steady_state(u0, d0)
    lin = inner.linearize(ss)
    return LinearModel(lin.A_r, lin.B_ur, lin.C_r, lin.D_u, u0, ss.y,
                       meta={"description": "exact linearization of the plant (charge-preserving)"})


def compare_with_linearization(result: IdentificationResult) -> dict:
    """DC gains, poles and fits of the identified model beside the plant's exact linearization.

    The linearization is simulated on the same experiments: its fits show how much of the
    identified model's misfit is the plant's nonlinearity at these step sizes (which no linear
    model removes) rather than the reduction to four states.
    """
    lin = result.linearization
    if lin is None:
        raise ValueError("compare_with_linearization: the result has no plant linearization")
    Ts = result.model.meta.get("Ts_s", 1.0)
    g_id, g_lin = result.model.dc_gain(), lin.dc_gain()
    return {
        "n_states": lin.n_states,
        "dc_gain": g_lin.tolist(),
        "dc_gain_identified_over_linearization": (g_id / g_lin).tolist(),
        "poles_1_per_s": _complex_list(lin.poles()),
        "fit_percent_identification": _fits(lin, result.identification_data, Ts),
        "fit_percent_validation": _fits(lin, result.validation_data, Ts),
    }


def save_result(result: IdentificationResult, path: str | Path = DEFAULT_MODEL_PATH) -> Path:
    """Save the model (with its experiments and figures in ``meta``) as JSON; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    result.model.save(path)
    return path


def load_model(path: str | Path = DEFAULT_MODEL_PATH) -> LinearModel:
    """Load an identified model saved by :func:`save_result`."""
    return LinearModel.load(path)


def load_experiments(path: str | Path = DEFAULT_MODEL_PATH
                     ) -> tuple[list[StepExperiment], list[StepExperiment]]:
    """The identification and validation experiments recorded with a saved model."""
    meta = json.loads(Path(path).read_text()).get("meta", {})
    try:
        return ([experiment_from_dict(d) for d in meta["identification_experiments"]],
                [experiment_from_dict(d) for d in meta["validation_experiments"]])
    except KeyError as exc:
        raise ValueError(f"{path}: the model's meta has no {exc.args[0]!r}") from None
