"""The paper's Luenberger observer, run at the benchmark's 1-s sampling.

The paper estimates the state of its identified model with the continuous-time observer::

    dx̂/dt = (A - G C) x̂ + G y + B u,

with ``G`` placing the eigenvalues of ``A - G C`` at the paper's poles
(:data:`refrig.published.PAPER_CONTROLLER`, 1/s). Here the model is a
:class:`refrig.control.lti.LinearModel` in deviation variables, so the observer is driven by
``ũ = u - u_op`` and ``ỹ = y - y_op``; with a feed-through ``D`` the output injection is
``G (ỹ - C x̂ - D ũ)``, which is the paper's form when ``D = 0``.

Running it at Ts = 1 s. The controller measures ``y(t_k)`` and holds ``u(t_k)`` over
``[t_k, t_k+1)``. Between samples the input is known exactly (it is held) but the output is
not, so the continuous observer needs a reconstruction of ``y(t)`` there. Three choices are
implemented (``discretization``), all exact integrations of a linear ODE over the period by one
matrix exponential of an augmented system, all giving ``x̂(t_k+1) = Phi x̂(t_k) + ...`` with
the eigenvalues of ``Phi`` at ``exp(p_i Ts)``:

``'foh'`` (the default)
    The paper's continuous observer, with ``y`` interpolated linearly between consecutive
    samples. At ``t_k``, once ``y(t_k)`` is measured, the observer is integrated over
    ``[t_k-1, t_k]`` with ``u(t_k-1)`` held and ``y`` going linearly from ``y(t_k-1)`` to
    ``y(t_k)``; the estimate handed to the MPC at ``t_k`` thus uses the latest measurement.
    The error ``ε = x - x̂`` obeys ``dε/dt = (A - G C) ε + G (C x(t) - y_lin(t))``: it decays
    with the designed rates up to the interpolation error of ``y``, second order in ``Ts``
    (zero when ``y`` is constant or linear over the period).
``'zoh'``
    The same continuous observer with ``y`` held like ``u`` (what a continuous observer behind
    a zero-order hold would do). The estimate at ``t_k`` has integrated only up to
    ``y(t_k-1)``, and the error is driven by ``G C (x(t) - x(t_k))``, first order in ``Ts``:
    the measurement reaches the MPC one sample late. With the paper's fast poles (up to
    4 1/s against a 1-s period) and an MPC that weights only the outputs, that delay
    destabilized the nominal closed loop on this project's test model (spectral radius 1.41,
    against 0.986 with ``'foh'``; see ``tests/test_mpc.py``), so it is kept only for comparison.
``'predictor'``
    Not the paper's observer but its discrete-time counterpart: a predictor observer on the
    exact ZOH discretization ``(A_d, B_d)`` of the model,
    ``x̂(k+1) = A_d x̂(k) + B_d ũ(k) + L (ỹ(k) - C x̂(k) - D ũ(k))``, with ``L`` placing the
    eigenvalues of ``A_d - L C`` at ``exp(p_i Ts)``; its error obeys
    ``ε(k+1) = (A_d - L C) ε(k)`` exactly at the samples, whatever the inputs.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from refrig.control.lti import LinearModel, zoh_discretize
from refrig.errors import CacheWarning
from refrig.files import write_text_atomic
from refrig.published import PAPER_CONTROLLER

__all__ = ["DISCRETIZATIONS", "LinearEstimator", "LuenbergerObserver", "observer_gain"]

DISCRETIZATIONS = ("zoh", "foh", "predictor")


def observer_gain(A: np.ndarray, C: np.ndarray, poles) -> np.ndarray:
    """Gain ``G`` with the eigenvalues of ``A - G C`` at ``poles``.

    By duality ``G = place(A', C', poles)'``, with SciPy's ``place_poles`` (method ``'YT'``),
    which is what python-control's ``place`` calls (importing python-control would cost every
    process a few seconds for this one call). Importing SciPy's signal package alone costs a
    process about half a second, so the gains are also kept on disk (``_cached_gain``):
    a later process with the same ``(A, C, poles)`` and SciPy reads the same numbers exactly.

    Raises
    ------
    ValueError
        If the number of poles is not the number of states, or the placement fails (for
        instance ``(A, C)`` not observable or a pole repeated more than ``rank(C)`` times).
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    poles = np.asarray(poles)
    if poles.shape != (A.shape[0],):
        raise ValueError(
            f"observer poles: {A.shape[0]} are needed (one per state), got {poles.size}"
        )
    key = _gain_key(A, C, poles)
    G = _cached_gain(key, (A.shape[0], C.shape[0]))
    if G is not None:
        return G
    try:
        from scipy.signal import place_poles

        result = place_poles(A.T, C.T, np.atleast_1d(np.squeeze(poles)), method="YT")
    except ValueError as exc:
        raise ValueError(f"observer poles {poles} cannot be placed: {exc}") from exc
    G = np.asarray(result.gain_matrix, dtype=float).T
    _store_gain(key, G)
    return G


_GAIN_FORMAT = 1


def _scipy_version() -> str:
    from importlib.metadata import version

    return version("scipy")


def _gain_key(A: np.ndarray, C: np.ndarray, poles: np.ndarray) -> str:
    h = hashlib.sha256(json.dumps([_GAIN_FORMAT, _scipy_version(), "YT", A.shape, C.shape]
                                  ).encode())
    for arr in (A, C, np.asarray(poles, dtype=complex)):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def _gain_file(key: str) -> Path:
    from refrig.plant.properties import cache_dir

    return cache_dir() / "observer-gains" / f"{key}.json"


def _gain_payload(gain_hex) -> str:
    return hashlib.sha256(json.dumps(gain_hex).encode()).hexdigest()


def _cached_gain(key: str, shape: tuple[int, int]) -> np.ndarray | None:
    """The stored gain of ``key``, or None: quietly when there is none (computing one takes
    milliseconds), with one warning line when the file is unreadable, incomplete or wrong
    (then it is computed and written again)."""
    path = _gain_file(key)
    if not path.exists():
        return None
    try:
        entry = json.loads(path.read_text())
        gain_hex = entry["gain_hex"]
        ok = (entry.get("format") == _GAIN_FORMAT and entry.get("key") == key
              and entry.get("scipy_version") == _scipy_version()
              and entry.get("sha256") == _gain_payload(gain_hex))
        G = np.array([[float.fromhex(v) for v in row] for row in gain_hex]) if ok else None
        if G is not None and G.shape != shape:
            G = None
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        G = None
    if G is None:
        warnings.warn(f"refrig.control.observer: the stored observer gain {path} is unreadable "
                      "or wrong; computing it again", CacheWarning, stacklevel=3)
    return G


def _store_gain(key: str, G: np.ndarray) -> None:
    """Keep the gain on disk (atomically, with its hash and the versions that made it); a
    cache that cannot be written only costs the next process the computation."""
    from refrig import __version__

    gain_hex = [[float(v).hex() for v in row] for row in G]
    entry = {"format": _GAIN_FORMAT, "key": key, "scipy_version": _scipy_version(),
             "refrig_version": __version__, "method": "YT", "gain_hex": gain_hex,
             "sha256": _gain_payload(gain_hex)}
    path = _gain_file(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(json.dumps(entry), path)
    except OSError:
        pass


class LinearEstimator:
    """What every sampled linear estimator of a :class:`~refrig.control.lti.LinearModel` shares:
    the stepping ``x̂(t_k) = Phi x̂(t_k-1) + Gamma_u ũ(t_k-1) + Gamma_y0 ỹ(t_k-1) + Gamma_y1 ỹ(t_k)``.

    A subclass sets ``model``, ``Ts_s``, ``Phi``, ``Gamma_u``, ``Gamma_y0`` and ``Gamma_y1`` and
    calls :meth:`reset`; :class:`LuenbergerObserver` and
    :class:`refrig.control.kalman.SteadyStateKalmanFilter` are its two. Use, at every sample
    ``t_k``::

        x_hat = est.update(y_k)   # the estimate at t_k (integrates the interval just ended)
        ...                       # compute u_k from x_hat
        est.hold(u_k)             # the input applied over [t_k, t_k+1)
    """

    model: LinearModel
    Phi: np.ndarray
    Gamma_u: np.ndarray
    Gamma_y0: np.ndarray
    Gamma_y1: np.ndarray

    def error_matrix(self) -> np.ndarray:
        """The sample-to-sample map ``Phi`` of the estimate (its error's, when the model is exact)."""
        return self.Phi

    def steady_state(self, u) -> np.ndarray:
        """The model's steady state for the constant input ``u`` (plant units)."""
        du = np.asarray(u, dtype=float) - self.model.u_op
        # lstsq rather than solve: a model with an integrator has no unique steady state, and
        # the least-norm one is a sensible start
        return np.linalg.lstsq(self.model.A, -self.model.B @ du, rcond=None)[0]

    def reset(self, x_hat0=None, u0=None) -> None:
        """Start again: the estimate is ``x_hat0`` if given, else the steady state for ``u0``,
        else 0; the next :meth:`update` returns it (no interval has elapsed yet)."""
        n = self.model.n_states
        if x_hat0 is not None:
            x_hat0 = np.asarray(x_hat0, dtype=float).ravel()
            if x_hat0.shape != (n,) or not np.all(np.isfinite(x_hat0)):
                raise ValueError(f"x_hat0 must be {n} finite numbers, got {x_hat0}")
            self.x_hat = x_hat0.copy()
        elif u0 is not None:
            self.x_hat = self.steady_state(u0)
        else:
            self.x_hat = np.zeros(n)
        self._dy_prev = None
        self._du_held = None

    def update(self, y) -> np.ndarray:
        """Take the measurement ``y(t_k)`` (plant units) and return the estimate at ``t_k``.

        The first call after :meth:`reset` returns the initial estimate; every later call first
        integrates the interval ``[t_k-1, t_k)`` with the input given to :meth:`hold`.
        """
        dy = np.asarray(y, dtype=float).ravel() - self.model.y_op
        if self._dy_prev is not None:
            if self._du_held is None:
                raise RuntimeError(f"{type(self).__name__}.update: call hold(u) after "
                                   "each update")
            self.x_hat = (self.Phi @ self.x_hat + self.Gamma_u @ self._du_held
                          + self.Gamma_y0 @ self._dy_prev + self.Gamma_y1 @ dy)
        self._dy_prev = dy
        self._du_held = None
        return self.x_hat

    def hold(self, u) -> None:
        """The input (plant units) applied over ``[t_k, t_k+1)``, after :meth:`update`."""
        self._du_held = np.asarray(u, dtype=float).ravel() - self.model.u_op

    def output_estimate(self, u) -> np.ndarray:
        """``y_op + C x̂ + D (u - u_op)``: the output the current estimate predicts."""
        du = np.asarray(u, dtype=float) - self.model.u_op
        return self.model.y_op + self.model.C @ self.x_hat + self.model.D @ du


class LuenbergerObserver(LinearEstimator):
    """State observer of a :class:`~refrig.control.lti.LinearModel`, stepped once per sampling period.

    Use, at every sample ``t_k``::

        x_hat = obs.update(y_k)   # the estimate at t_k (integrates the interval just ended)
        ...                       # compute u_k from x_hat
        obs.hold(u_k)             # the input applied over [t_k, t_k+1)

    Parameters
    ----------
    model : LinearModel
        The (identified) model, in deviation variables.
    poles : sequence of float
        Eigenvalues of ``A - G C`` (1/s); the paper's by default (:mod:`refrig.published`).
    Ts_s : float
        Sampling period, s.
    discretization : {'zoh', 'foh', 'predictor'}
        How the observer is run at the sampling (see the module docstring).

    Attributes
    ----------
    G : ndarray
        Continuous gain (n, p) (``'zoh'``, ``'foh'``), or the discrete gain ``L``
        (``'predictor'``).
    Phi : ndarray
        Sample-to-sample map of the estimate (its eigenvalues are ``exp(poles Ts)``).
    x_hat : ndarray
        Estimate at the last sample (deviation state of the model).
    """

    def __init__(self, model: LinearModel, poles=PAPER_CONTROLLER.observer_poles,
                 Ts_s: float = 1.0, discretization: str = "foh"):
        if not (np.isfinite(Ts_s) and Ts_s > 0):
            raise ValueError(f"Ts_s must be a positive number of seconds, got {Ts_s!r}")
        if discretization not in DISCRETIZATIONS:
            raise ValueError(
                f"discretization must be one of {DISCRETIZATIONS}, got {discretization!r}"
            )
        poles = np.asarray(poles)
        if not np.all(np.real(poles) < 0):
            raise ValueError(f"observer poles must have negative real parts, got {poles}")
        self.model = model
        self.poles = poles
        self.Ts_s = float(Ts_s)
        self.discretization = discretization
        A, B, C, D = model.A, model.B, model.C, model.D
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        if discretization == "predictor":
            Ad, Bd = zoh_discretize(A, B, self.Ts_s)
            self.G = observer_gain(Ad, C, np.exp(poles * self.Ts_s))
            self.Phi = Ad - self.G @ C
            self.Gamma_u = Bd - self.G @ D
            self.Gamma_y0 = self.G
            self.Gamma_y1 = np.zeros((n, p))
        else:
            self.G = observer_gain(A, C, poles)
            Ao = A - self.G @ C
            Bu = B - self.G @ D
            if discretization == "zoh":
                self.Phi, Gam = zoh_discretize(Ao, np.hstack([Bu, self.G]), self.Ts_s)
                self.Gamma_u, self.Gamma_y0 = Gam[:, :m], Gam[:, m:]
                self.Gamma_y1 = np.zeros((n, p))
            else:
                # y(t_k-1 + s) = y_k-1 + (y_k - y_k-1) s / Ts: augmented state
                # [x̂; u; y(s); dy/ds] with constant u and slope
                na = n + m + 2 * p
                F = np.zeros((na, na))
                F[:n, :n] = Ao
                F[:n, n:n + m] = Bu
                F[:n, n + m:n + m + p] = self.G
                F[n + m:n + m + p, n + m + p:] = np.eye(p)
                E = sla.expm(F * self.Ts_s)[:n]
                self.Phi = E[:, :n]
                self.Gamma_u = E[:, n:n + m]
                slope = E[:, n + m + p:] / self.Ts_s
                self.Gamma_y0 = E[:, n + m:n + m + p] - slope
                self.Gamma_y1 = slope
        self.reset()
