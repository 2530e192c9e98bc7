"""Offset-free linear MPC: the identified model with a disturbance model, a Kalman filter of
the augmented state, a steady-state target problem and the paper's QP.

The paper removes the steady-state error of its MPC with a conditional integral on the
reference. The textbook alternative (Muske and Badgwell 2002; Pannocchia and Rawlings 2003)
puts the integral into the model: the identified model is augmented with ``n_d = p``
(two) constant disturbances,

    dx/dt = A x + B u + B_d d,   dd/dt = 0,   y = C x + D u + C_d d,

the augmented state ``(x, d)`` is estimated from the measured outputs, and the MPC predicts
with the estimate. Whatever the real cause of a mismatch (an unmeasured secondary-flux change,
the identified model's error, the nonlinearity), the estimator turns a persisting output error
into a disturbance estimate, and the controller holds ``y = r`` at every steady state it can
reach: zero offset by construction.

**The disturbance model.** Two classic choices, both implemented (``kind``):

``'input'`` (the default): ``B_d = B``, ``C_d = 0``, a disturbance in input units (% and Hz)
    that acts through the plant's dynamics like the inputs. The benchmark's disturbances (the
    secondary fluxes' inlet temperatures and flows) act on the heat exchangers, so their effect
    on the outputs builds up with the plant's slow time constants (35 s for the slowest pole of
    the identified model), as the effect of the inputs does; an input disturbance predicts
    that build-up. An output disturbance would see the same change as a step already complete
    at the output, so the MPC would under-react while the real effect is still growing: the
    known weakness of output disturbance models for slow plants (Muske and Badgwell 2002).

``'output'``: ``B_d = 0``, ``C_d = I``, the classic DMC-like offset.

Detectability: the augmented pair is detectable if and only if ``(A, C)`` is and
``rank [[A, B_d], [C, C_d]] = n + n_d`` (continuous time: no pole at the origin of the
augmented part, the discrete condition ``rank [[I - A_d, -B_d,d], [C, C_d]]`` is the same at
``z = 1``). For the input model it says that the model's steady-state gain
``G = D - C A^-1 B`` is non-singular; for the output model that ``A`` has no zero eigenvalue.
:func:`augment` checks both and raises a ``ValueError`` otherwise.

**The estimator.** A steady-state Kalman filter of the augmented model sampled with the input
held (exact ZOH), in the filter form that uses the latest measurement: at ``t_k`` the
prediction from ``t_k-1`` is corrected with ``y(t_k)``. Its design values are stated, not
searched: measurement noise 0.01 °C and 0.01 K (the resolution the indices are read at),
state noise 1 % of that per sample, disturbance noise ``sigma_d`` per sample in input units.

**A filter that adapts to the noise** (``noise_window > 0``). The gain above is designed for
one σ. Designed for the sensors' datasheet noise it averages the measurements of a bench whose
noise is smaller, and removes disturbances late; designed for no noise, it hands the noise to the
inputs. With ``noise_window = n`` the controller estimates σ of each output online from the
last ``n`` second differences of the measurements (:class:`refrig.control.noise_scale.NoiseScaleEstimator`),
bounds it below by ``sigma_y_floor`` and uses the steady-state gain of that σ, rounded to a
quarter octave (factors of 2^(1/4), so a run uses a handful of gains, each solved once and kept).
Until the window is full the gain is the design ``sigma_y``'s. The switch between two steady-state
gains is not itself optimal (the covariance does not jump); it is the usual suboptimal adaptive
filter, and the quarter-octave step keeps each switch small.

**The target problem.** For the estimate ``d̂`` and the reference ``r``, the steady state
``(x_s, u_s)`` of the model solves::

    min_u_s  (y_s - r)' W_y (y_s - r)   s.t.  y_s = G u_s + G_d d̂,  u_min <= u_s <= u_max,

with ``x_s = -A^-1 (B u_s + B_d d̂)`` and ``G_d = C_d - C A^-1 B_d``. With ``G`` non-singular
the cost is strictly convex; when the unconstrained solution is inside the bounds ``y_s = r``
exactly. It is a two-variable box QP, solved exactly by enumerating its active sets
(:func:`solve_box_qp`): no iterations, no tolerance.

**The MPC.** The paper's problem (W_y, N_p, N_u, input bounds), condensed exactly once by
:class:`refrig.control.ocp.CondensedQP`, on the augmented model (the disturbance is a constant state of
the prediction) with the reachable target output ``y_s`` as reference. With the target
reachable and the prediction started at the steady state, applying ``u_s`` keeps ``y = r`` and
costs zero, so the steady state of the loop is offset-free.

**The paper's conditional integral on top** (``K_I`` not zero, ``ofmpc-adaptive-ci``). The
reference given to the target problem can be the paper's ``r_MPC = r + K_I Σ e`` of
:class:`refrig.control.conditional_integral.ConditionalIntegral`, the error summed while it is
below ``e_th`` (read through the low-pass ``ci_filter_s`` if set). The disturbance estimate
already removes every steady offset, so here the sum has another role than in the paper: the
loop holds ``y = r_MPC``, the error ``r - y = -K_I Σ`` is summed, and the sum decays back to zero
once the output has settled. What it adds is a push in the direction of a small lingering
error, while the model's prediction is that the error is already being removed: where the
identified model is faster than the plant (its slow modes), the tail after a reference change
is shortened. ``K_I = (0, 0)`` (the default) is ``ofmpc`` without it, to the last bit.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from refrig.control._common import StepRecord, diag_weight, load_default_model, run_summary
from refrig.control.conditional_integral import ConditionalIntegral
from refrig.control.lti import LinearModel, zoh_discretize
from refrig.control.noise_scale import NoiseScaleEstimator, design_sigma
from refrig.control.ocp import CondensedQP, LinearQuadraticOCP
from refrig.control.options import (
    OFMPC_ADAPTIVE_CI_OPTIONS,
    OFMPC_ADAPTIVE_OPTIONS,
    OFMPC_OPTIONS,
)
from refrig.plant.signals import U_MAX, U_MIN

__all__ = [
    "DISTURBANCE_KINDS",
    "AugmentedModel",
    "OffsetFreeMPC",
    "augment",
    "kalman_gain",
    "make_ofmpc",
    "make_ofmpc_adaptive",
    "make_ofmpc_adaptive_ci",
    "solve_box_qp",
    "steady_state_target",
]

DISTURBANCE_KINDS = ("input", "output")

#: The defaults of the options a parameter file may set (:data:`refrig.control.options.OFMPC_OPTIONS`).
_D = OFMPC_OPTIONS.defaults()


@dataclass(frozen=True)
class AugmentedModel:
    """A :class:`~refrig.control.lti.LinearModel` with ``n_d`` constant disturbances (deviation variables).

    Attributes
    ----------
    model : LinearModel
    kind : str
        ``'input'`` or ``'output'``.
    Bd, Cd : ndarray
        Continuous-time disturbance matrices (n, n_d), (p, n_d).
    A_aug, B_aug, C_aug : ndarray
        Continuous-time augmented model of ``(x, d)``: ``[[A, Bd], [0, 0]]``, ``[B; 0]``,
        ``[C, Cd]``.
    Ad_aug, Bd_aug : ndarray
        Its exact ZOH sampling at ``Ts_s``.
    Ts_s : float
    detectability_rank : int
        ``rank [[A, Bd], [C, Cd]]`` (equals ``n + n_d`` when detectable).
    """

    model: LinearModel
    kind: str
    Bd: np.ndarray
    Cd: np.ndarray
    A_aug: np.ndarray
    B_aug: np.ndarray
    C_aug: np.ndarray
    Ad_aug: np.ndarray
    Bd_aug: np.ndarray
    Ts_s: float
    detectability_rank: int

    @property
    def n_states(self) -> int:
        return self.A_aug.shape[0]

    def steady_state_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """``(G, G_d)``: steady-state output per unit input and per unit disturbance."""
        m = self.model
        G = m.D - m.C @ np.linalg.solve(m.A, m.B)
        Gd = self.Cd - m.C @ np.linalg.solve(m.A, self.Bd)
        return G, Gd


def _observable(A, C, tol=1e-9) -> bool:
    """PBH test of detectability of ``(A, C)`` (continuous time): every eigenvalue with a
    non-negative real part is observable."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real < -tol:
            continue
        M = np.vstack([lam * np.eye(n) - A, C])
        if np.linalg.matrix_rank(M, tol=1e-9 * max(1.0, np.abs(M).max())) < n:
            return False
    return True


def augment(model: LinearModel, kind: str = "input", Ts_s: float = 1.0) -> AugmentedModel:
    """The model augmented with ``p`` constant disturbances, detectability checked.

    Parameters
    ----------
    model : LinearModel
        Continuous-time model with as many inputs as outputs for ``'input'``.
    kind : {'input', 'output'}
        Disturbance model (see the module docstring).
    Ts_s : float
        Sampling period of the estimator, s.

    Raises
    ------
    ValueError
        If the kind is unknown, an input model is asked for a non-square model, or the
        augmented model is not detectable (the rank condition or ``(A, C)`` fails).
    """
    if kind not in DISTURBANCE_KINDS:
        raise ValueError(f"disturbance kind must be one of {DISTURBANCE_KINDS}, got {kind!r}")
    if not (np.isfinite(Ts_s) and Ts_s > 0):
        raise ValueError(f"Ts_s must be a positive number of seconds, got {Ts_s!r}")
    A, B, C = model.A, model.B, model.C
    n, m, p = model.n_states, model.n_inputs, model.n_outputs
    if kind == "input":
        if m != p:
            raise ValueError(f"an input disturbance model needs as many inputs as outputs "
                             f"({m} inputs, {p} outputs)")
        Bd, Cd = B.copy(), np.zeros((p, p))
    else:
        Bd, Cd = np.zeros((n, p)), np.eye(p)
    nd = p
    if not _observable(A, C):
        raise ValueError("the model (A, C) is not detectable: no estimator can be built")
    M = np.block([[A, Bd], [C, Cd]])
    rank = int(np.linalg.matrix_rank(M, tol=1e-9 * max(1.0, np.abs(M).max())))
    if rank < n + nd:
        raise ValueError(
            f"the {kind} disturbance model is not detectable: rank [[A, Bd], [C, Cd]] = {rank} "
            f"< n + n_d = {n + nd}" + (" (the steady-state gain is singular)" if kind == "input"
                                      else " (A has an eigenvalue at 0)"))
    A_aug = np.block([[A, Bd], [np.zeros((nd, n + nd))]])
    B_aug = np.vstack([B, np.zeros((nd, m))])
    C_aug = np.hstack([C, Cd])
    Ad, Bdd = zoh_discretize(A_aug, B_aug, float(Ts_s))
    return AugmentedModel(model=model, kind=kind, Bd=Bd, Cd=Cd, A_aug=A_aug, B_aug=B_aug,
                          C_aug=C_aug, Ad_aug=Ad, Bd_aug=Bdd, Ts_s=float(Ts_s),
                          detectability_rank=rank)


def kalman_gain(aug: AugmentedModel, sigma_y, sigma_x, sigma_d) -> np.ndarray:
    """Steady-state Kalman gain ``L`` of the filter form ``x̂ = x̂⁻ + L (y - C x̂⁻ - D u)``.

    Parameters
    ----------
    aug : AugmentedModel
    sigma_y : array_like
        Measurement noise standard deviations (p,), output units.
    sigma_x : float or array_like
        Process noise on the model's states per sample (n,).
    sigma_d : float or array_like
        Process noise (random walk) on the disturbances per sample (n_d,), their units.

    Returns
    -------
    ndarray
        ``L`` (n + n_d, p) with ``P C' (C P C' + R)^-1``, ``P`` the predicted covariance from the
        discrete algebraic Riccati equation.
    """
    n, nd = aug.model.n_states, aug.Cd.shape[1]
    p = aug.model.n_outputs
    sy = np.broadcast_to(np.asarray(sigma_y, dtype=float), (p,))
    sx = np.broadcast_to(np.asarray(sigma_x, dtype=float), (n,))
    sd = np.broadcast_to(np.asarray(sigma_d, dtype=float), (nd,))
    for name, s in (("sigma_y", sy), ("sigma_x", sx), ("sigma_d", sd)):
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ValueError(f"{name} must be positive, got {s}")
    sz = np.concatenate([sx, sd])
    Ad, C = aug.Ad_aug, aug.C_aug
    try:
        R = np.diag(sy ** 2)
        P = sla.solve_discrete_are(Ad.T, C.T, np.diag(sz ** 2), R)
        return P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    except (ValueError, np.linalg.LinAlgError):
        # With a measurement σ of 1e-5 and disturbances' random walks of 0.1 the covariances
        # span 8 decades, and SciPy's reordering of the generalized Schur form can fail. The
        # same equation in states and outputs scaled by their σ (every covariance the
        # identity) is well conditioned; its gain, scaled back, is the same L. Only the cases
        # that fail take this path, so every gain the direct solve gives stays bit for bit.
        A_s = Ad * sz[None, :] / sz[:, None]  # diag(1/sz) Ad diag(sz)
        C_s = C * sz[None, :] / sy[:, None]  # diag(1/sy) C diag(sz)
        eye_y = np.eye(p)
        P_s = sla.solve_discrete_are(A_s.T, C_s.T, np.eye(n + nd), eye_y)
        L_s = P_s @ C_s.T @ np.linalg.inv(C_s @ P_s @ C_s.T + eye_y)
        return L_s * sz[:, None] / sy[None, :]  # diag(sz) L_s diag(1/sy)


def solve_box_qp(H, g, lb, ub) -> np.ndarray:
    """Exact minimizer of ``1/2 u' H u + g' u`` over the box ``lb <= u <= ub``.

    For the small QPs of the target problem (a few variables, ``H`` positive definite): the
    unconstrained minimizer is returned when it lies in the box; otherwise every active set
    (each variable free, at its lower or at its upper bound) is tried, the free part solved
    exactly, and the candidate that satisfies the KKT conditions returned; with ``H``
    positive definite exactly one does (up to rounding, the feasible candidate of least cost is
    taken, which is the same point).

    Raises
    ------
    ValueError
        If ``H`` is not positive definite or the shapes or the bounds are wrong.
    """
    H = np.atleast_2d(np.asarray(H, dtype=float))
    g = np.asarray(g, dtype=float).ravel()
    lb = np.asarray(lb, dtype=float).ravel()
    ub = np.asarray(ub, dtype=float).ravel()
    k = g.size
    if H.shape != (k, k) or lb.shape != (k,) or ub.shape != (k,):
        raise ValueError(f"box QP: H {H.shape}, g {g.shape}, lb {lb.shape}, ub {ub.shape} "
                         "do not match")
    if np.any(lb > ub):
        raise ValueError(f"box QP: lb {lb} exceeds ub {ub}")
    if k > 8:
        raise ValueError(f"solve_box_qp enumerates 3^k active sets; k = {k} is too many")
    Hs = (H + H.T) / 2
    if np.linalg.eigvalsh(Hs).min() <= 0:
        raise ValueError("box QP: H must be positive definite")
    # the unconstrained minimizer, when inside the box, is the answer (the usual case)
    u_free = np.linalg.solve(Hs, -g)
    if np.all(u_free >= lb) and np.all(u_free <= ub):
        return u_free
    best, best_cost = None, np.inf
    scale = max(1.0, float(np.abs(ub - lb)[np.isfinite(ub - lb)].max(initial=1.0)))
    for pattern in itertools.product((0, -1, 1), repeat=k):
        pat = np.array(pattern)
        if np.any((pat == -1) & ~np.isfinite(lb)) or np.any((pat == 1) & ~np.isfinite(ub)):
            continue
        u = np.where(pat == -1, lb, np.where(pat == 1, ub, 0.0))
        free = pat == 0
        if free.any():
            fixed = ~free
            rhs = -(g[free] + Hs[np.ix_(free, fixed)] @ u[fixed])
            u[free] = np.linalg.solve(Hs[np.ix_(free, free)], rhs)
        tol = 1e-12 * scale
        if np.any(u < lb - tol) or np.any(u > ub + tol):
            continue
        u = np.clip(u, lb, ub)
        cost = 0.5 * u @ Hs @ u + g @ u
        if cost < best_cost:
            best, best_cost = u, cost
    return best


def steady_state_target(aug: AugmentedModel, d_hat, r, du_min, du_max, W) -> dict:
    """The steady-state target ``(x_s, u_s, y_s)`` for the disturbance ``d_hat`` and ``r``.

    All in the model's deviation variables (``r`` and ``y_s`` relative to ``y_op``, the bounds
    relative to ``u_op``).

    Returns
    -------
    dict
        ``u_s`` (m,), ``x_s`` (n,), ``y_s`` (p,), ``reachable`` (bool: ``y_s = r`` to 1e-9 of
        the reference's size, i.e. the unconstrained target is within the bounds).
    """
    m = aug.model
    G, Gd = aug.steady_state_gains()
    d_hat = np.asarray(d_hat, dtype=float).ravel()
    r = np.asarray(r, dtype=float).ravel()
    W = np.asarray(W, dtype=float)
    offset = Gd @ d_hat - r
    H = 2 * G.T @ W @ G
    g = 2 * G.T @ W @ offset
    u_s = solve_box_qp(H, g, du_min, du_max)
    y_s = G @ u_s + Gd @ d_hat
    x_s = -np.linalg.solve(m.A, m.B @ u_s + aug.Bd @ d_hat)
    reachable = bool(np.all(np.abs(y_s - r) <= 1e-9 * max(1.0, float(np.abs(r).max()))))
    return {"u_s": u_s, "x_s": x_s, "y_s": y_s, "reachable": reachable}


@dataclass
class OffsetFreeMPC:
    """Offset-free MPC (``ofmpc``) on the identified model, as a benchmark controller.

    Parameters
    ----------
    model : LinearModel, optional
        The prediction model; default the identified 4th-order one (as the paper's RMPC).
    disturbance : {'input', 'output'}
        The disturbance model (see the module docstring).
    W_y, N_p_s, N_u, control, u_min, u_max, Ts_s
        The paper's problem, as in :class:`refrig.control.rmpc.RMPC`.
    qp_solver : str
        QP solver (see :data:`refrig.control.ocp.QP_SOLVERS`). Default ``'osqp'`` (polished to
        the exact optimum), not RMPC's default ``'daqp'``.
    sigma_y : tuple
        Measurement noise of the Kalman design (°C, K).
    sigma_x : float
        Process noise of the model's states per sample (the states' units).
    sigma_d : tuple
        Random-walk noise of the disturbances per sample (% and Hz for ``'input'``, °C and K
        for ``'output'``); the larger, the faster the offset is removed and the more the
        estimate follows noise.
    W_target : tuple
        Output weight of the steady-state target problem.
    noise_window : int
        Samples of the online noise estimate the filter adapts to; 0 keeps the design
        ``sigma_y`` (see the module docstring).
    sigma_y_floor : tuple
        Smallest σ (°C, K) the adaptive filter is designed for.
    W_du : tuple, optional
        Weight of the input moves ``sum_j du_j' W_du du_j`` (1/%², 1/Hz²); None: the paper's
        cost, without it.
    K_I, e_th, ci_filter_s
        The paper's conditional integral on the reference (dimensionless gains, thresholds in
        °C and K, the condition's low-pass in s; see the module docstring); ``K_I = (0, 0)``:
        none.
    keep_predictions : bool
        Keep the predicted outputs of every step.
    name : str
    """

    model: LinearModel | None = None
    disturbance: str = _D["disturbance"]
    W_y: tuple = _D["W_y"]
    N_p_s: float = _D["N_p_s"]
    N_u: int = _D["N_u"]
    control: str = _D["control"]
    u_min: np.ndarray = field(default_factory=lambda: U_MIN.copy())
    u_max: np.ndarray = field(default_factory=lambda: U_MAX.copy())
    qp_solver: str = "osqp"
    Ts_s: float = 1.0
    sigma_y: tuple = _D["sigma_y"]
    sigma_x: float = _D["sigma_x"]
    sigma_d: tuple = _D["sigma_d"]
    W_target: tuple = _D["W_target"]
    noise_window: int = _D["noise_window"]
    sigma_y_floor: tuple = _D["sigma_y_floor"]
    W_du: tuple | None = _D["W_du"]
    K_I: tuple = _D["K_I"]
    e_th: tuple = _D["e_th"]
    ci_filter_s: float = _D["ci_filter_s"]
    keep_predictions: bool = False
    name: str = "ofmpc"

    def __post_init__(self):
        if self.model is None:
            self.model = load_default_model()
        m = self.model
        p = m.n_outputs
        if not (np.isfinite(self.N_p_s) and self.N_p_s > 0):
            raise ValueError(f"N_p_s must be a positive horizon in seconds, got {self.N_p_s!r}")
        self._W_y = diag_weight(self.W_y, p, "W_y")
        self._W_target = diag_weight(self.W_target, p, "W_target")
        if np.linalg.eigvalsh(self._W_target).min() <= 0:
            raise ValueError(f"W_target must be positive definite, got {self.W_target}")
        u_min = np.asarray(self.u_min, dtype=float).ravel()
        u_max = np.asarray(self.u_max, dtype=float).ravel()
        if u_min.shape != (m.n_inputs,) or u_max.shape != (m.n_inputs,) or np.any(u_min >= u_max):
            raise ValueError(f"u_min {u_min} and u_max {u_max} must be {m.n_inputs} bounds with "
                             "u_min < u_max")
        self.u_min, self.u_max = u_min, u_max
        self.aug = augment(m, self.disturbance, self.Ts_s)
        self.L = kalman_gain(self.aug, self.sigma_y, self.sigma_x, self.sigma_d)
        if not (isinstance(self.noise_window, (int, np.integer)) and self.noise_window >= 0):
            raise ValueError("noise_window must be 0 (fixed design) or a number of samples "
                             f">= 5, got {self.noise_window!r}")
        self._floor = np.broadcast_to(np.asarray(self.sigma_y_floor, dtype=float), (p,))
        if not (np.all(np.isfinite(self._floor)) and np.all(self._floor > 0)):
            raise ValueError(f"sigma_y_floor must be {p} positive σ, got {self.sigma_y_floor}")
        self._noise = (NoiseScaleEstimator(p, int(self.noise_window))
                       if self.noise_window else None)
        self._gains: dict[tuple, np.ndarray] = {}
        self._R_du = None if self.W_du is None else diag_weight(self.W_du, m.n_inputs, "W_du")
        k_i = np.asarray(self.K_I, dtype=float).ravel()
        if k_i.shape != (p,) or not np.all(np.isfinite(k_i)) or np.any(k_i < 0):
            raise ValueError(f"K_I must be {p} finite gains >= 0, got {self.K_I}")
        self._ci = (ConditionalIntegral(k_i, self.e_th, self.ci_filter_s, self.Ts_s)
                    if np.any(k_i > 0) else None)
        # the paper's problem on the augmented model: the disturbance is a constant state
        self.lq = LinearQuadraticOCP(
            A=self.aug.A_aug, B=self.aug.B_aug, Cz=self.aug.C_aug, Dz=m.D, Q=self._W_y,
            Qf=self._W_y, horizon=(0.0, float(self.N_p_s)), N_u=self.N_u, control=self.control,
            u_min=u_min - m.u_op, u_max=u_max - m.u_op,
        )
        self._qp = CondensedQP(self.lq, solver=self.qp_solver, R_du=self._R_du)
        self.history: list[StepRecord] = []
        self.n_failures = 0
        self.failures: list[tuple[float, str]] = []
        self._u_prev = None
        self._z_pred = None

    def reset(self, y0, u0, scenario=None) -> None:
        """Start at the model's steady state for ``u0`` with zero disturbance estimate."""
        m = self.model
        u0 = np.asarray(u0, dtype=float).ravel()
        if u0.shape != (m.n_inputs,) or not np.all(np.isfinite(u0)):
            raise ValueError(f"u0 must be {m.n_inputs} finite numbers, got {u0}")
        if scenario is not None and not np.isclose(scenario.Ts_s, self.Ts_s):
            raise ValueError(f"ofmpc samples every {self.Ts_s:g} s but the scenario every "
                             f"{scenario.Ts_s:g} s")
        x0 = np.linalg.solve(m.A, -m.B @ (u0 - m.u_op))
        self._z_pred = np.concatenate([x0, np.zeros(self.aug.Cd.shape[1])])
        self._u_prev = u0.copy()
        if self._noise is not None:
            self._noise.reset()
        if self._ci is not None:
            self._ci.reset()
        self.sigma_hat = None
        self._qp.reset()
        self.history = []
        self.n_failures = 0
        self.failures = []

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """The current ``d̂`` (input or output units)."""
        return self._z_pred[self.model.n_states:].copy()

    def step(self, t_s: float, y, r) -> np.ndarray:
        """Estimate, target, QP; returns the inputs to hold over ``[t_k, t_k+1)``."""
        t_start = time.perf_counter()
        if self._u_prev is None:
            raise RuntimeError("OffsetFreeMPC.step called before reset")
        m = self.model
        y = np.asarray(y, dtype=float).ravel()
        r = np.asarray(r, dtype=float).ravel()
        p = m.n_outputs
        if y.shape != (p,) or not np.all(np.isfinite(y)):
            raise ValueError(f"y must be {p} finite numbers at t = {t_s} s, got {y}")
        if r.shape != (p,) or not np.all(np.isfinite(r)):
            raise ValueError(f"r must be {p} finite numbers at t = {t_s} s, got {r}")
        du_prev = self._u_prev - m.u_op
        # filter: correct the prediction with y(t_k) (the input in force was u(t_k-1))
        innovation = (y - m.y_op) - self.aug.C_aug @ self._z_pred - m.D @ du_prev
        z_hat = self._z_pred + self._gain(y) @ innovation
        n = m.n_states
        d_hat = z_hat[n:]
        r_target = r if self._ci is None else self._ci.update(r, y)
        target = steady_state_target(self.aug, d_hat, r_target - m.y_op, self.u_min - m.u_op,
                                     self.u_max - m.u_op, self._W_target)
        sol, status = None, ""
        try:
            sol = self._qp.solve(z_hat, target["y_s"],
                                 u_prev=None if self._R_du is None else du_prev)
            ok = sol.success and bool(np.all(np.isfinite(sol.u)))
            status = sol.status
        except (RuntimeError, ValueError, ArithmeticError) as exc:
            ok, status = False, f"{type(exc).__name__}: {exc}"
        if ok:
            u = m.u_op + sol.u[0]
        else:
            u = self._u_prev.copy()
            self.n_failures += 1
            self.failures.append((float(t_s), status))
        # predict to t_k+1 with the input now applied
        self._z_pred = self.aug.Ad_aug @ z_hat + self.aug.Bd_aug @ (u - m.u_op)
        self._u_prev = u.copy()
        rec = StepRecord(
            t_s=float(t_s), x_hat=z_hat, r_mpc=m.y_op + target["y_s"], u=u.copy(), success=ok,
            status=status, solve_time_s=sol.solve_time_s if sol is not None else np.nan,
            step_time_s=np.nan,
        )
        if self.keep_predictions and ok:
            rec.t_pred_s = float(t_s) + sol.t
            rec.u_plan = m.u_op + sol.u
            nc = sol.u.shape[0]
            u_nodes = sol.u[np.minimum(np.arange(len(sol.t)), nc - 1)]
            rec.y_pred = m.y_op + sol.x @ self.aug.C_aug.T + u_nodes @ m.D.T
        self.history.append(rec)
        rec.step_time_s = time.perf_counter() - t_start
        return u

    def _gain(self, y) -> np.ndarray:
        """The filter gain for this sample: the design one, or the one of the noise now
        estimated (quarter-octave steps, each solved once)."""
        if self._noise is None:
            return self.L
        sigma = self._noise.update(y)
        if sigma is None:
            return self.L
        key, self.sigma_hat = design_sigma(sigma, self._floor)
        if key not in self._gains:
            self._gains[key] = kalman_gain(self.aug, self.sigma_hat, self.sigma_x, self.sigma_d)
        return self._gains[key]

    def summary(self) -> dict:
        """Counts and timings of the run so far (as :meth:`refrig.control.rmpc.RMPC.summary`)."""
        return run_summary(self.history, self.failures, f"qp/{self.qp_solver}")


def make_ofmpc(**kwargs) -> OffsetFreeMPC:
    """Factory for the controller registry (``make_controller('ofmpc', ...)``)."""
    return OffsetFreeMPC(**kwargs)


def make_ofmpc_adaptive(**kwargs) -> OffsetFreeMPC:
    """``ofmpc-adaptive``: ``ofmpc`` with the defaults of
    :data:`~refrig.control.options.OFMPC_ADAPTIVE_OPTIONS` (the sensor level's σ, a filter that
    adapts to the noise it measures over 60 samples)."""
    return OffsetFreeMPC(**{**OFMPC_ADAPTIVE_OPTIONS.defaults(), "name": "ofmpc-adaptive",
                            **kwargs})


def make_ofmpc_adaptive_ci(**kwargs) -> OffsetFreeMPC:
    """``ofmpc-adaptive-ci``: ``ofmpc-adaptive`` with the paper's conditional integral on its
    reference, the defaults of :data:`~refrig.control.options.OFMPC_ADAPTIVE_CI_OPTIONS`."""
    return OffsetFreeMPC(**{**OFMPC_ADAPTIVE_CI_OPTIONS.defaults(), "name": "ofmpc-adaptive-ci",
                            **kwargs})
