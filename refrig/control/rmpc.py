"""The paper's controller: RIOTS-style MPC (RMPC) with a conditional integral on the reference.

At every sample ``t_k`` (Ts = 1 s), :meth:`RMPC.step`:

1. gives the measured ``y(t_k)`` to the observer and takes its estimate ``x̂(t_k)`` of the
   identified model's state (:class:`refrig.control.observer.LuenbergerObserver`, or with
   ``estimator='kalman'`` a :class:`refrig.control.kalman.SteadyStateKalmanFilter`);
2. updates the conditional integral with the measured ``y(t_k)`` and the desired reference,
   giving ``r_MPC`` (:class:`refrig.control.conditional_integral.ConditionalIntegral`);
3. solves the optimal control problem from ``x̂(t_k)``::

       min  (y(N_p) - r_MPC)' W_end (y(N_p) - r_MPC) + ∫_0^N_p (y(t) - r_MPC)' W_y (y(t) - r_MPC) dt
       s.t. the identified model, u_min <= u(t) <= u_max,

   with ``r_MPC`` held over the horizon, ``W_end = W_y`` and the horizon ``N_p`` by default the
   paper's (:data:`refrig.published.PAPER_CONTROLLER`; the paper prints ``y(N_p)`` inside the
   integral, the integrand is ``y(t)``),
   the controls piecewise constant (or linear) on ``N_u`` intervals;
4. applies the first control, held over ``[t_k, t_k+1)``, exactly as the optimizer returned it
   (the bounds are in the problem: nothing saturates it afterwards);
5. tells the observer which input is held until the next sample.

If the solver fails (it reports no success, returns non-finite values or raises), the previous
input is held, the failure is counted (``RMPC.n_failures``) and recorded, and the run goes on.

Timing of the reference: the paper writes ``r_MPC(k+1) = r_d(k+1) + K_I Σ (r_d(i+1) - y(i))``.
The controller protocol gives the reference in force at ``t_k``; by default that is used as
``r_d(k+1)``, the reference the new input aims at (it differs from the reference at ``t_k+1``
only at the single sample before a scheduled step). With ``reference_preview=True`` the
scenario's reference at ``t_k+1`` is used instead (one sample of preview, which the PID
baselines do not have).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from refrig.control._common import (
    StepRecord,
    all_finite,
    diag_weight,
    load_default_model,
    run_summary,
)
from refrig.control.conditional_integral import ConditionalIntegral
from refrig.control.kalman import AdaptiveKalmanFilter, SteadyStateKalmanFilter, kalman_form
from refrig.control.lti import LinearModel
from refrig.control.observer import LinearEstimator, LuenbergerObserver, zoh_discretize
from refrig.control.ocp import CondensedQP, LinearQuadraticOCP, MultipleShootingSolver, condense
from refrig.control.options import ESTIMATORS, RMPC_OPTIONS
from refrig.plant.signals import U_MAX, U_MIN

__all__ = ["RMPC", "SOLVERS", "make_rmpc", "nominal_closed_loop", "unconstrained_feedback"]

SOLVERS = ("qp", "ipopt")

#: The defaults of the options a parameter file may set (:data:`refrig.control.options.RMPC_OPTIONS`).
_D = RMPC_OPTIONS.defaults()


@dataclass
class RMPC:
    """The paper's RMPC with a conditional integral, as a benchmark controller.

    Parameters
    ----------
    model : LinearModel, optional
        The prediction model (deviation variables). Default: ``refrig.control.load_default_model``.
    W_y : array_like
        Output weight of the integral term (diagonal entries or a matrix); default: the paper's
        (:data:`refrig.published.PAPER_CONTROLLER`, as the other defaults marked "paper").
    W_end : array_like, optional
        Output weight of the end-point term; None means ``W_y`` (the paper's choice, "to
        reduce a knob").
    N_p_s : float
        Prediction horizon, s; default: the paper's.
    N_u : int
        Number of control intervals on the horizon; 10 (1-s intervals, the sampling period).
    control : {'constant', 'linear'}
        Control parametrization on the intervals.
    K_I, e_th : array_like
        Conditional-integral gains and thresholds; default: the paper's.
    observer_poles : sequence
        Eigenvalues of ``A - G C`` (1/s); default: the paper's.
    W_du : array_like, optional
        Weight of the input moves (per input, 1/%² and 1/Hz², or a 2x2 matrix), in the units
        of the cost (``W_y`` times K² s): the cost gets ``sum_j du_j' W_du du_j`` over the
        moves between consecutive control values, the first from the input applied at the
        previous sample. None (the default): no such term, the paper's cost, whose output-only
        weighting asks for deadbeat-like moves. QP path only.
    observer_discretization : {'foh', 'zoh', 'predictor'}
        How the continuous observer runs at the sampling; see :mod:`refrig.control.observer`.
    u_min, u_max : array_like
        Input bounds in the problem (Av %, N Hz); the benchmark's limits by default.
    solver : {'qp', 'ipopt'}
        ``'qp'``: the problem condensed once and solved by a QP solver (:class:`~refrig.control.ocp.CondensedQP`);
        ``'ipopt'``: direct multiple shooting with RK4 and IPOPT (:class:`~refrig.control.ocp.MultipleShootingSolver`).
    qp_solver : str
        QP solver of the QP path (see :data:`refrig.control.ocp.QP_SOLVERS`): ``'daqp'`` (an
        exact active-set method, warm-started; the default) or a ``casadi.conic`` plugin such
        as ``'osqp'`` (polished to the exact optimum) or ``'qpoases'``.
    rk4_steps : int
        RK4 steps per control interval of the IPOPT path.
    Ts_s : float
        Sampling period, s.
    reference_preview : bool
        Use the scenario's reference at ``t_k+1`` as ``r_d(k+1)`` (see the module docstring).
    estimator : {'luenberger', 'kalman'}
        The paper's Luenberger observer (``observer_poles``), or a steady-state Kalman filter
        designed for the sensors' noise (``kalman_shape``, ``kalman_q``, ``kalman_sigma``;
        :class:`refrig.control.kalman.SteadyStateKalmanFilter`), in the current form for
        ``observer_discretization='foh'`` and the predictor form for ``'predictor'``.
    kalman_shape : {'modal', 'input'}
        Shape of the Kalman filter's process noise (see :mod:`refrig.control.kalman`).
    kalman_q : float
        The Kalman filter's process-noise intensity (K² per sample for ``'modal'``).
    kalman_sigma : tuple
        The Kalman filter's measurement noise σ (°C, K); the sensor level by default.
    kalman_noise_window : int
        With ``estimator='kalman'``: 0 (the default) keeps the filter of ``kalman_sigma``;
        ``n > 0`` redesigns it for the σ measured over the last ``n`` second differences, never
        below ``kalman_sigma_floor`` (:class:`refrig.control.kalman.AdaptiveKalmanFilter`).
    kalman_sigma_floor : tuple
        Smallest σ (°C, K) the adaptive filter is designed for.
    ci_filter_s : float
        Time constant (s) of the first-order low-pass on the measured output in the error that
        decides the conditional integral's condition; 0, the paper's law
        (:class:`~refrig.control.conditional_integral.ConditionalIntegral`).
    keep_predictions : bool
        Keep the predicted output trajectory of every step (for "predicted vs realised" plots).
    name : str
        Name in tables.

    Examples
    --------
    >>> import numpy as np
    >>> from refrig import published
    >>> from refrig.benchmark.scenario import load_scenario
    >>> from refrig.control.rmpc import RMPC
    >>> from refrig.plant.signals import U_MAX, U_MIN
    >>> rmpc = RMPC()  # the identified model of data/generated/models, the paper's parameters
    >>> rmpc.W_y == published.PAPER_CONTROLLER.W_y
    True
    >>> scenario = load_scenario("pid2018")
    >>> rmpc.reset(scenario.r0, scenario.u0, scenario)
    >>> u = rmpc.step(0.0, scenario.r0 + [0.0, 1.0], scenario.r0)  # superheat 1 K too high
    >>> bool(u[0] > scenario.u0[0])  # opens the valve to lower it
    True
    >>> bool(np.all((U_MIN <= u) & (u <= U_MAX))) and rmpc.history[-1].success
    True
    """

    model: LinearModel | None = None
    W_y: tuple = _D["W_y"]
    W_end: tuple | None = _D["W_end"]
    N_p_s: float = _D["N_p_s"]
    N_u: int = _D["N_u"]
    control: str = _D["control"]
    K_I: tuple = _D["K_I"]
    e_th: tuple = _D["e_th"]
    observer_poles: tuple = _D["observer_poles"]
    W_du: tuple | None = _D["W_du"]
    observer_discretization: str = _D["observer_discretization"]
    u_min: np.ndarray = field(default_factory=lambda: U_MIN.copy())
    u_max: np.ndarray = field(default_factory=lambda: U_MAX.copy())
    solver: str = _D["solver"]
    qp_solver: str = "daqp"
    rk4_steps: int = 4
    Ts_s: float = 1.0
    reference_preview: bool = _D["reference_preview"]
    estimator: str = _D["estimator"]
    kalman_shape: str = _D["kalman_shape"]
    kalman_q: float = _D["kalman_q"]
    kalman_sigma: tuple = _D["kalman_sigma"]
    kalman_noise_window: int = _D["kalman_noise_window"]
    kalman_sigma_floor: tuple = _D["kalman_sigma_floor"]
    ci_filter_s: float = _D["ci_filter_s"]
    keep_predictions: bool = True
    name: str = "rmpc"

    def __post_init__(self):
        if self.model is None:
            self.model = load_default_model()
        model = self.model
        p = model.n_outputs
        if not (np.isfinite(self.N_p_s) and self.N_p_s > 0):
            raise ValueError(f"N_p_s must be a positive horizon in seconds, got {self.N_p_s!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        self._W_y = diag_weight(self.W_y, p, "W_y")
        self._W_end = self._W_y if self.W_end is None else diag_weight(self.W_end, p, "W_end")
        u_min = np.asarray(self.u_min, dtype=float)
        u_max = np.asarray(self.u_max, dtype=float)
        if u_min.shape != (model.n_inputs,) or u_max.shape != (model.n_inputs,):
            raise ValueError(f"u_min and u_max need {model.n_inputs} entries")
        if np.any(u_min >= u_max):
            raise ValueError(f"u_min {u_min} must be below u_max {u_max}")
        self.u_min, self.u_max = u_min, u_max
        # the problem in the model's deviation variables
        self.lq = LinearQuadraticOCP(
            A=model.A, B=model.B, Cz=model.C, Dz=model.D, Q=self._W_y, Qf=self._W_end,
            horizon=(0.0, float(self.N_p_s)), N_u=self.N_u, control=self.control,
            u_min=u_min - model.u_op, u_max=u_max - model.u_op,
        )
        self._R_du = None
        if self.W_du is not None:
            self._R_du = diag_weight(self.W_du, model.n_inputs, "W_du")
            if self.solver != "qp":
                raise ValueError("W_du (a weight on the moves) needs solver='qp'")
        if self.solver == "qp":
            self._qp = CondensedQP(self.lq, solver=self.qp_solver, R_du=self._R_du)
            self._solve = self._solve_qp
        else:
            self._nlp = MultipleShootingSolver(self.lq.to_ocp(), M=self.rk4_steps)
            self._solve = self._nlp.solve
        self.observer = self._make_estimator()
        self.ci = ConditionalIntegral(K_I=self.K_I, e_th=self.e_th, filter_s=self.ci_filter_s,
                                      Ts_s=self.Ts_s)
        self._u_prev = None
        self._references = None
        #: which control value is in force at each node of the horizon (made at the first use)
        self._node_controls = None
        self._has_feedthrough = bool(np.any(model.D != 0))
        self.history: list[StepRecord] = []
        self.n_failures = 0
        self.failures: list[tuple[float, str]] = []

    def _make_estimator(self) -> LinearEstimator:
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        window = self.kalman_noise_window
        if not (isinstance(window, (int, np.integer)) and (window == 0 or window >= 5)):
            raise ValueError("kalman_noise_window must be 0 (the fixed filter) or a number of "
                             f"samples >= 5, got {window!r}")
        if self.estimator == "kalman":
            design = {"q": self.kalman_q, "sigma_y": self.kalman_sigma, "Ts_s": self.Ts_s,
                      "form": kalman_form(self.observer_discretization),
                      "shape": self.kalman_shape, "input_scale": self.u_max - self.u_min}
            if window:
                return AdaptiveKalmanFilter(self.model, sigma_y_floor=self.kalman_sigma_floor,
                                            window=int(window), **design)
            return SteadyStateKalmanFilter(self.model, **design)
        return LuenbergerObserver(self.model, poles=self.observer_poles, Ts_s=self.Ts_s,
                                  discretization=self.observer_discretization)

    def _solve_qp(self, x0, r, u_prev=None):
        return self._qp.solve(x0, r, u_prev, False)  # the cost is never read here

    # --- protocol ---------------------------------------------------------------------------

    def reset(self, y0, u0, scenario=None) -> None:
        """Start a run at the operating point (``y0``, ``u0``).

        The observer starts at the model's steady state for ``u0``, the conditional integral
        empty, the previous input (held on a solver failure) at ``u0``.
        """
        u0 = np.asarray(u0, dtype=float).ravel()
        if u0.shape != (self.model.n_inputs,) or not np.all(np.isfinite(u0)):
            raise ValueError(f"u0 must be {self.model.n_inputs} finite numbers, got {u0}")
        if scenario is not None and not np.isclose(scenario.Ts_s, self.Ts_s):
            raise ValueError(
                f"RMPC samples every {self.Ts_s:g} s but the scenario every {scenario.Ts_s:g} s"
            )
        if self.reference_preview:
            if scenario is None:
                raise ValueError("reference_preview needs the scenario in reset()")
            self._references = np.asarray(scenario.references())
        self.observer.reset(u0=u0)
        self.ci.reset()
        if self.solver == "qp":
            self._qp.reset()
        self._u_prev = u0.copy()
        self.history = []
        self.n_failures = 0
        self.failures = []

    def step(self, t_s: float, y, r) -> np.ndarray:
        """One sample: estimate, conditional integral, optimal control, observer update.

        Returns
        -------
        ndarray
            The inputs (Av %, N Hz) to hold over ``[t_k, t_k+1)``.
        """
        t_start = time.perf_counter()
        if self._u_prev is None:
            raise RuntimeError("RMPC.step called before reset")
        y = np.asarray(y, dtype=float).ravel()
        r = np.asarray(r, dtype=float).ravel()
        p = self.model.n_outputs
        if y.shape != (p,) or not all_finite(y):
            raise ValueError(f"y must be {p} finite numbers at t = {t_s} s, got {y}")
        if r.shape != (p,) or not all_finite(r):
            raise ValueError(f"r must be {p} finite numbers at t = {t_s} s, got {r}")
        r_next = r
        if self.reference_preview:
            k = round(t_s / self.Ts_s)
            r_next = self._references[min(k + 1, len(self._references) - 1)]

        x_hat = self.observer.update(y).copy()
        r_mpc = self.ci.update(r_next, y)
        sol, status = None, ""
        try:
            if self._R_du is None:
                sol = self._solve(x_hat, r_mpc - self.model.y_op)
            else:
                sol = self._solve(x_hat, r_mpc - self.model.y_op,
                                  u_prev=self._u_prev - self.model.u_op)
            # (CondensedQP reports success only for finite controls; IPOPT's are checked here)
            ok = sol.success and (self.solver == "qp" or all_finite(sol.u))
            status = sol.status
        except (RuntimeError, ValueError, ArithmeticError) as exc:
            # what CasADi and NumPy raise when a solve fails: it must never stop a run
            ok, status = False, f"{type(exc).__name__}: {exc}"
        if ok:
            u = self.model.u_op + sol.u[0]
        else:
            u = self._u_prev.copy()
            self.n_failures += 1
            self.failures.append((float(t_s), status))
        self.observer.hold(u)
        self._u_prev = u.copy()

        # r_mpc and the integral's last_included are new arrays at every update: no copies
        rec = StepRecord(
            t_s=float(t_s), x_hat=x_hat, r_mpc=r_mpc, u=u.copy(), success=ok,
            status=status, solve_time_s=sol.solve_time_s if sol is not None else np.nan,
            step_time_s=np.nan, ci_included=self.ci.last_included,
        )
        if self.keep_predictions and ok:
            rec.t_pred_s = float(t_s) + sol.t
            rec.u_plan = self.model.u_op + sol.u
            rec.y_pred = self._predicted_outputs(sol)
        self.history.append(rec)
        # the step's time includes this bookkeeping: it is part of what a run pays per sample
        rec.step_time_s = time.perf_counter() - t_start
        return u

    # --- diagnostics ------------------------------------------------------------------------

    def _predicted_outputs(self, sol) -> np.ndarray:
        """Outputs (plant units) at the horizon's nodes, with the control in force there."""
        m = self.model
        nodes = self._node_controls
        if nodes is None or nodes.size != len(sol.t):
            nodes = self._node_controls = np.minimum(np.arange(len(sol.t)), sol.u.shape[0] - 1)
        y = m.y_op + sol.x @ m.C.T
        # (adding D u when D = 0, as the identified model's, would add zeros: the same values)
        return y + sol.u[nodes] @ m.D.T if self._has_feedthrough else y

    def summary(self) -> dict:
        """Counts and timings of the run so far (failures, median and max step and solve times)."""
        return run_summary(self.history, self.failures,
                           self.solver if self.solver == "ipopt" else f"qp/{self.qp_solver}")

    def r_mpc_history(self) -> np.ndarray:
        """``r_MPC`` at every step so far (steps, outputs)."""
        return np.array([h.r_mpc for h in self.history])


def unconstrained_feedback(rmpc: RMPC) -> tuple[np.ndarray, np.ndarray]:
    """The RMPC's first input as a linear law when no bound is active.

    Returns
    -------
    (K_x, K_r)
        ``u - u_op = K_x x̂ + K_r (r_MPC - y_op)``, from the condensed problem (exact).

    Raises
    ------
    ValueError
        If the RMPC weighs its moves (``W_du``): its law depends on the previous input too.
    """
    if rmpc.W_du is not None:
        raise ValueError("with W_du the first input depends on the previous input too; "
                         "unconstrained_feedback covers the paper's cost only")
    cond = condense(rmpc.lq)
    P, iU, ix0, ir = cond["P"], cond["iU"], cond["ix0"], cond["ir"]
    H = 2 * P[iU, iU]
    m = rmpc.model.n_inputs
    K_x = -np.linalg.solve(H, 2 * P[iU, ix0])[:m]
    K_r = -np.linalg.solve(H, 2 * P[iU, ir])[:m]
    return K_x, K_r


def nominal_closed_loop(rmpc: RMPC) -> np.ndarray:
    """Sample-to-sample matrix of the loop RMPC + observer + plant equal to the model.

    With no bound active, a zero reference deviation and the conditional integral left out, the
    loop is linear in ``z_k = (x(t_k), x̂(t_k))``: the plant is the model sampled exactly
    (ZOH), the input the :func:`unconstrained_feedback` of the estimate, the estimate the
    observer's update (which for ``'foh'`` uses ``y(t_k+1)``). Its spectral radius below 1 means
    the nominal loop is stable; it depends on ``N_u``, ``N_p``, the weights and the observer.

    Returns
    -------
    ndarray
        The (2n, 2n) matrix M with ``z_k+1 = M z_k``.
    """
    model, obs = rmpc.model, rmpc.observer
    A, B, C, D = model.A, model.B, model.C, model.D
    n = model.n_states
    K, _ = unconstrained_feedback(rmpc)
    Ad, Bd = zoh_discretize(A, B, rmpc.Ts_s)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = Ad
    M[:n, n:] = Bd @ K
    # x̂+ = Phi x̂ + Γu K x̂ + Γy0 (C x + D K x̂) + Γy1 (C x+ + D K x̂+); solved for x̂+
    rhs = np.hstack([obs.Gamma_y0 @ C, obs.Phi + obs.Gamma_u @ K + obs.Gamma_y0 @ D @ K])
    rhs = rhs + obs.Gamma_y1 @ C @ M[:n]
    M[n:] = np.linalg.solve(np.eye(n) - obs.Gamma_y1 @ D @ K, rhs)
    return M


def make_rmpc(**kwargs) -> RMPC:
    """Factory for the controller registry (``make_controller('rmpc', ...)``)."""
    return RMPC(**kwargs)
