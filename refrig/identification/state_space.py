"""Step-response identification of a continuous-time state-space model around the operating point.

The paper (section 3) identifies "a fourth order state-space model" of the plant "based on the
system's step response" with MATLAB's System Identification Toolbox. This module does the same
with open tools, in four stages (the experiments are :mod:`refrig.identification.experiments`,
the refinement :mod:`refrig.identification.refinement`; this module does the rest and runs all):

1. **Experiments** (:class:`~refrig.identification.experiments.StepExperiment`,
   :func:`~refrig.identification.experiments.run_experiments`): from the plant's steady
   state at ``(u0, d0)``, hold the disturbances and step the inputs; record the samples
   ``t_k = k Ts`` with ``y(t_k)`` and the input ``u(t_k)`` held over ``[t_k, t_k+1)``.
2. **Subspace starts** (:func:`era_start`, :func:`nfoursid_start`): the eigensystem realization
   algorithm on the least-squares step responses (:func:`step_response_estimate`), at the sample
   time and decimated, and N4SID/PO-MOESP (package ``nfoursid``) on the concatenated data; each
   gives a discrete model at ``Ts`` that :func:`d2c_zoh` turns into continuous time through the
   matrix logarithm of the zero-order-hold discretization (Tustin if no real logarithm exists).
3. **Output-error refinement** (:func:`~refrig.identification.refinement.refine_output_error`): from each start, the continuous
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

from refrig.control.lti import LinearModel, zoh_discretize
from refrig.identification.experiments import (
    StepExperiment,
    default_identification_experiments,
    default_validation_experiments,
    experiment_from_dict,
    experiment_to_dict,
    run_experiments,
    to_deviation,
)
from refrig.identification.refinement import RefinementReport, refine_output_error, to_modal_form
from refrig.paths import IDENTIFIED_MODEL_FILE
from refrig.plant import signals

__all__ = [
    "IdentificationResult",
    "StartCandidate",
    "SubspaceStart",
    "compare_with_linearization",
    "d2c_tustin",
    "d2c_zoh",
    "era_start",
    "identify",
    "identify_from_data",
    "load_experiments",
    "load_model",
    "nfoursid_start",
    "nrmse_fit",
    "plant_linearization",
    "save_result",
    "simulate_zoh",
    "step_response_estimate",
]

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
        Experiments as from :func:`~refrig.identification.experiments.run_experiments` (columns ``t, u1, u2, y1, y2``), each from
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



def identify(plant, identification_experiments: Sequence[StepExperiment] | None = None,
             validation_experiments: Sequence[StepExperiment] | None = None,
             u0: np.ndarray | None = None, d0: np.ndarray | None = None, order: int = 4,
             fit_D: bool = False, progress: bool = True, **options) -> IdentificationResult:
    """Run the step experiments on the plant and identify a model from them.

    Parameters
    ----------
    plant : PlantSimulator-like
        See :func:`~refrig.identification.experiments.run_experiments`.
    identification_experiments, validation_experiments : sequence of StepExperiment, optional
        Default: :func:`~refrig.identification.experiments.default_identification_experiments`,
        :func:`~refrig.identification.experiments.default_validation_experiments`.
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

    Works with :class:`refrig.plant.model.PlantSimulator` (its ``plant`` has ``steady_state`` and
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


def save_result(result: IdentificationResult, path: str | Path = IDENTIFIED_MODEL_FILE) -> Path:
    """Save the model (with its experiments and figures in ``meta``) as JSON; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    result.model.save(path)
    return path


def load_model(path: str | Path = IDENTIFIED_MODEL_FILE) -> LinearModel:
    """Load an identified model saved by :func:`save_result`."""
    return LinearModel.load(path)


def load_experiments(path: str | Path = IDENTIFIED_MODEL_FILE
                     ) -> tuple[list[StepExperiment], list[StepExperiment]]:
    """The identification and validation experiments recorded with a saved model."""
    meta = json.loads(Path(path).read_text()).get("meta", {})
    try:
        return ([experiment_from_dict(d) for d in meta["identification_experiments"]],
                [experiment_from_dict(d) for d in meta["validation_experiments"]])
    except KeyError as exc:
        raise ValueError(f"{path}: the model's meta has no {exc.args[0]!r}") from None
