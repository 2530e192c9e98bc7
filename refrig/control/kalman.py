"""A steady-state Kalman filter for the RMPC, designed for the sensors' noise.

The paper's Luenberger observer (:mod:`refrig.control.observer`) places its poles at -1 .. -4
1/s, chosen for speed: under the sensors' noise it passes the noise to the state estimate and so
to the inputs. A Kalman filter chooses its gain from the noise instead: the steady-state gain
that minimizes the error covariance of the estimate for the model::

    x(k+1) = A_d x(k) + B_d ũ(k) + w(k),    ỹ(k) = C x(k) + D ũ(k) + v(k),

with ``(A_d, B_d)`` the exact ZOH discretization of the identified model at ``Ts`` (the
discretization of the ``'predictor'`` observer), ``w`` white with covariance ``Q`` and ``v``
white with covariance ``R``.

**Measurement noise** ``R = diag(σ²)`` with σ the sensors' random error per sample
(:data:`refrig.plant.sensors.SENSOR_SIGMA`, the benchmark's ``sensor`` level, by default).

**Process noise** ``Q = q G_w G_wᵀ`` (``w = G_w η``, ``η`` white of covariance ``q I``), in one of two
documented shapes (``shape``):

``'modal'`` (the default)
    One column per mode of the model (a real eigenvector, or the real and the imaginary part of
    a complex pair), each scaled to move the outputs by a vector of unit norm:
    ``G_w = [v_i / |C v_i|]``. ``q`` is then the variance per sample, K² (°C and K differences
    alike), by which each mode's contribution to the outputs may drift. The shape does not
    depend on the coordinates of the realization, and it gives the nearly unobservable modes
    of the identified model (in the one of ``data/generated/models``, the slowest, -0.029 1/s,
    moves TSH by 0.0014 K per unit state and Tsec_evap_out not at all)
    the noise that lets the filter move them: they then absorb the model-plant mismatch
    as disturbance states do, which is what the paper's fast observer does with its large
    gain on them (about 6000 on that state).
``'input'``
    Input-disturbance shaped, ``G_w = B_d S`` with ``S = diag(u_max - u_min)`` (Av %, N Hz):
    ``q`` is the variance per sample of an unknown input added to ``ũ``, as a fraction of each
    input's range, squared. It is the textbook shape for a mismatch that acts through the
    inputs (the identified gains and time constants, the heat loads that enter the plant like
    an input change), but as ``q`` grows the filter's poles go to the transmission zeros of
    ``(A_d, B_d, C)``, and for the identified model one of them is at 0.972 (a 35-s mode): that
    mode is then corrected no faster than the model runs, the filter leaves the mismatch in the
    estimate's drift, and the conditional integral, blocked by its threshold, cannot remove the
    offset (on clean ``pid2018``, J against C2 near 40 or worse for every ``q`` tried, 1e-6
    to 1). It is kept to show that.

A ``q I`` shape is not offered: it would depend on the arbitrary coordinates of the identified
realization (the states of an ERA model have no physical units).

**Forms**, following how the observer is stepped (``update(y_k)`` then ``hold(u_k)``,
:class:`refrig.control.observer.LinearEstimator`):

``'current'`` (the filtered form; the one for ``'foh'``, the default)
    ``x̂⁻(k) = A_d x̂(k-1) + B_d ũ(k-1)``, then ``x̂(k) = x̂⁻(k) + M (ỹ(k) - C x̂⁻(k) - D ũ(k-1))``
    with ``M = P Cᵀ (C P Cᵀ + R)⁻¹``: like the ``'foh'`` observer, the estimate handed to the MPC
    at ``t_k`` uses the measurement of ``t_k``. (``D ũ`` uses the input held until ``t_k``: the
    new one is not known yet; the identified model has ``D = 0``.)
``'predictor'`` (for ``'predictor'``)
    ``x̂(k+1) = A_d x̂(k) + B_d ũ(k) + L (ỹ(k) - C x̂(k) - D ũ(k))`` with ``L = A_d M``, python-
    control's ``dlqe`` gain: the estimate at ``t_k`` uses the measurements up to ``t_k-1``.

``P`` is the stabilizing solution of the discrete algebraic Riccati equation
``P = A_d P A_dᵀ - A_d P Cᵀ (C P Cᵀ + R)⁻¹ C P A_dᵀ + Q`` (:func:`scipy.linalg.solve_discrete_are`),
the covariance of the predicted estimate; the current estimate's is ``(I - M C) P``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from refrig.control.lti import LinearModel, zoh_discretize
from refrig.control.noise_scale import NoiseScaleEstimator, design_sigma
from refrig.control.observer import LinearEstimator
from refrig.plant.sensors import SENSOR_SIGMA
from refrig.plant.signals import U_MAX, U_MIN

__all__ = ["KALMAN_FORMS", "NOISE_SHAPES", "AdaptiveKalmanFilter", "SteadyStateKalmanFilter",
           "kalman_form", "noise_input"]

#: The forms of the filter (see the module docstring).
KALMAN_FORMS = ("current", "predictor")
#: The shapes of the process noise (see the module docstring).
NOISE_SHAPES = ("modal", "input")


def kalman_form(observer_discretization: str) -> str:
    """The filter's form that steps like the observer ``observer_discretization``.

    Raises
    ------
    ValueError
        For ``'zoh'``: the observer that reads the measurement one sample late is kept for
        comparison only (see :mod:`refrig.control.observer`); the Kalman filter has no such form.
    """
    forms = {"foh": "current", "predictor": "predictor"}
    if observer_discretization not in forms:
        raise ValueError(f"observer_discretization = {observer_discretization!r}: the Kalman "
                         f"estimator needs one of {tuple(forms)} ('current' or 'predictor' form)")
    return forms[observer_discretization]


def noise_input(model: LinearModel, shape: str, Bd: np.ndarray, input_scale) -> np.ndarray:
    """``G_w`` of the process noise ``Q = q G_w G_wᵀ`` in the shape ``shape`` (module docstring).

    Raises
    ------
    ValueError
        For an unknown shape, or (``'modal'``) a mode that does not reach the outputs (the filter
        could not estimate it).
    """
    if shape == "input":
        return np.asarray(Bd, dtype=float) * np.asarray(input_scale, dtype=float)
    if shape != "modal":
        raise ValueError(f"shape must be one of {NOISE_SHAPES}, got {shape!r}")
    w, V = np.linalg.eig(model.A)
    cols = []
    for i in np.argsort(-w.real, kind="stable"):
        if w[i].imag < 0:
            continue  # its conjugate gives the same real and imaginary parts
        parts = [V[:, i].real, V[:, i].imag] if w[i].imag > 0 else [V[:, i].real]
        for v in parts:
            reach = np.linalg.norm(model.C @ v)
            if not reach > 1e-12 * np.linalg.norm(v):
                raise ValueError(f"the mode at {w[i]:.4g} 1/s does not reach the outputs: "
                                 "the Kalman filter cannot estimate it")
            cols.append(v / reach)
    return np.column_stack(cols)


class SteadyStateKalmanFilter(LinearEstimator):
    """Steady-state Kalman filter of a :class:`~refrig.control.lti.LinearModel`, stepped as the
    Luenberger observer (``update``, ``hold``, ``reset``; :class:`~refrig.control.observer.LinearEstimator`).

    Parameters
    ----------
    model : LinearModel
        The (identified) model, in deviation variables.
    q : float
        Process-noise intensity, ``> 0``: K² per sample for ``'modal'``, dimensionless for
        ``'input'`` (see the module docstring).
    sigma_y : sequence of float
        Measurement noise σ per output, ``> 0`` (°C, K); the sensor level by default.
    Ts_s : float
        Sampling period, s.
    form : {'current', 'predictor'}
        See the module docstring (:func:`kalman_form` maps an observer discretization to it).
    shape : {'modal', 'input'}
        Shape of the process noise (see the module docstring).
    input_scale : sequence of float
        ``S`` of the ``'input'`` shape, per input (Av %, N Hz); the benchmark's input ranges by
        default.

    Attributes
    ----------
    Ad, Bd : ndarray
        The model's ZOH discretization.
    G_w : ndarray
        Process-noise input (n, r): ``Q = q G_w G_wᵀ``.
    Q, R : ndarray
        Process and measurement noise covariances of the design.
    P : ndarray
        Covariance of the predicted estimate (the Riccati solution).
    M : ndarray
        Measurement-update gain ``P Cᵀ (C P Cᵀ + R)⁻¹`` (n, p).
    L : ndarray
        Predictor gain ``A_d M`` (python-control's ``dlqe``).
    G : ndarray
        The gain the stepping uses: ``M`` (``'current'``) or ``L`` (``'predictor'``).
    Phi : ndarray
        Sample-to-sample map of the estimate (of its error when the model is exact).
    """

    def __init__(self, model: LinearModel, q: float, sigma_y=SENSOR_SIGMA, Ts_s: float = 1.0,
                 form: str = "current", shape: str = "modal", input_scale=None):
        if not (np.isfinite(Ts_s) and Ts_s > 0):
            raise ValueError(f"Ts_s must be a positive number of seconds, got {Ts_s!r}")
        if form not in KALMAN_FORMS:
            raise ValueError(f"form must be one of {KALMAN_FORMS}, got {form!r}")
        if not (np.isfinite(q) and q > 0):
            raise ValueError(f"q = {q!r}: expected a finite number > 0 (dimensionless)")
        p, m = model.n_outputs, model.n_inputs
        sigma_y = np.asarray(sigma_y, dtype=float).ravel()
        if sigma_y.shape != (p,) or not np.all(np.isfinite(sigma_y) & (sigma_y > 0)):
            raise ValueError(f"sigma_y = {sigma_y.tolist()}: expected {p} finite numbers > 0 "
                             "(°C, K)")
        scale = U_MAX - U_MIN if input_scale is None else input_scale
        scale = np.asarray(scale, dtype=float).ravel()
        if scale.shape != (m,) or not np.all(np.isfinite(scale) & (scale > 0)):
            raise ValueError(f"input_scale = {scale.tolist()}: expected {m} finite numbers > 0")
        self.model, self.q, self.sigma_y, self.Ts_s = model, float(q), sigma_y, float(Ts_s)
        self.form, self.shape = form, shape
        C, D = model.C, model.D
        self.Ad, self.Bd = zoh_discretize(model.A, model.B, self.Ts_s)
        self.G_w = noise_input(model, shape, self.Bd, scale)
        self.Q = self.q * (self.G_w @ self.G_w.T)
        self.Q = 0.5 * (self.Q + self.Q.T)  # exactly symmetric
        self.R = np.diag(sigma_y ** 2)
        try:
            self.P = sla.solve_discrete_are(self.Ad.T, C.T, self.Q, self.R)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ValueError(f"Kalman filter: no stabilizing Riccati solution for q = {q!r}, "
                             f"sigma_y = {sigma_y.tolist()}: {exc}") from exc
        S = C @ self.P @ C.T + self.R
        self.M = np.linalg.solve(S, C @ self.P).T
        self.L = self.Ad @ self.M
        n = model.n_states
        if form == "current":
            IMC = np.eye(n) - self.M @ C
            self.G = self.M
            self.Phi = IMC @ self.Ad
            self.Gamma_u = IMC @ self.Bd - self.M @ D
            self.Gamma_y0 = np.zeros((n, p))
            self.Gamma_y1 = self.M
        else:
            self.G = self.L
            self.Phi = self.Ad - self.L @ C
            self.Gamma_u = self.Bd - self.L @ D
            self.Gamma_y0 = self.L
            self.Gamma_y1 = np.zeros((n, p))
        self.reset()

    def error_covariance(self) -> np.ndarray:
        """Steady-state covariance of ``x - x̂`` at the samples, for the estimate ``update``
        returns: ``(I - M C) P`` (``'current'``) or ``P`` (``'predictor'``), model units²."""
        if self.form == "current":
            return (np.eye(self.model.n_states) - self.M @ self.model.C) @ self.P
        return self.P


class AdaptiveKalmanFilter(LinearEstimator):
    """A steady-state Kalman filter whose measurement noise σ follows the noise it measures.

    The filter of :class:`SteadyStateKalmanFilter` for a σ estimated online from the
    measurements (:class:`refrig.control.noise_scale.NoiseScaleEstimator`, the last ``window``
    second differences), bounded below by ``sigma_y_floor`` and rounded to a quarter octave
    (factors of 2^(1/4)): the rule of ``ofmpc-adaptive``'s filter
    (:mod:`refrig.control.ofmpc`), here for the RMPC's state estimate. Until the window is full
    the filter is the design ``sigma_y``'s. Each rounded σ's filter is solved once and kept;
    a switch changes the gain and keeps the estimate (the usual suboptimal adaptive filter).

    Parameters
    ----------
    model, q, sigma_y, Ts_s, form, shape, input_scale
        As for :class:`SteadyStateKalmanFilter`; ``sigma_y`` is the design the filter starts
        from (°C, K).
    sigma_y_floor : sequence of float
        Smallest σ per output the filter is designed for, ``> 0`` (°C, K).
    window : int
        Number of second differences the σ estimate uses (samples, ``>= 5``).

    Attributes
    ----------
    sigma_hat : ndarray or None
        The σ (rounded, floored) of the filter in use, or None while it is the design's.
    active : SteadyStateKalmanFilter
        The filter in use.

    Examples
    --------
    >>> import numpy as np
    >>> from refrig.control import load_default_model
    >>> model = load_default_model()
    >>> kf = AdaptiveKalmanFilter(model, q=1e-3, sigma_y_floor=(1e-3, 1e-3), window=20)
    >>> kf.reset(u0=model.u_op)
    >>> for k in range(30):
    ...     _ = kf.update(model.y_op)   # a noise-free, constant measurement
    ...     kf.hold(model.u_op)
    >>> kf.sigma_hat.tolist()   # no noise measured: the floor
    [0.0009765625, 0.0009765625]
    """

    def __init__(self, model: LinearModel, q: float, sigma_y=SENSOR_SIGMA,
                 sigma_y_floor=(0.01, 0.01), window: int = 60, Ts_s: float = 1.0,
                 form: str = "current", shape: str = "modal", input_scale=None):
        p = model.n_outputs
        floor = np.asarray(sigma_y_floor, dtype=float).ravel()
        if floor.shape != (p,) or not np.all(np.isfinite(floor) & (floor > 0)):
            raise ValueError(f"sigma_y_floor = {floor.tolist()}: expected {p} finite numbers > 0 "
                             "(°C, K)")
        self._noise = NoiseScaleEstimator(p, window)
        self._options = {"q": q, "Ts_s": Ts_s, "form": form, "shape": shape,
                         "input_scale": input_scale}
        self.design = SteadyStateKalmanFilter(model, sigma_y=sigma_y, **self._options)
        self.model, self.Ts_s, self.sigma_y_floor = model, float(Ts_s), floor
        self._filters: dict[tuple, SteadyStateKalmanFilter] = {}
        self._use(self.design, None)
        self.reset()

    def _use(self, kf: SteadyStateKalmanFilter, sigma_hat) -> None:
        self.active, self.sigma_hat = kf, sigma_hat
        self.Phi, self.Gamma_u = kf.Phi, kf.Gamma_u
        self.Gamma_y0, self.Gamma_y1 = kf.Gamma_y0, kf.Gamma_y1

    def reset(self, x_hat0=None, u0=None) -> None:
        """Start again (as :meth:`refrig.control.observer.LinearEstimator.reset`) with the
        design filter and no measured noise."""
        self._noise.reset()
        self._use(self.design, None)
        super().reset(x_hat0=x_hat0, u0=u0)

    def update(self, y) -> np.ndarray:
        """Take ``y(t_k)``, choose the filter of the noise measured up to it, return the
        estimate at ``t_k``."""
        sigma = self._noise.update(y)
        if sigma is not None:
            key, design = design_sigma(sigma, self.sigma_y_floor)
            if key not in self._filters:
                self._filters[key] = SteadyStateKalmanFilter(self.model, sigma_y=design,
                                                             **self._options)
            self._use(self._filters[key], design)
        return super().update(y)
