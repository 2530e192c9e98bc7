"""Nonlinear MPC on the plant's own equations: the reference of what a model-exact controller does.

**Labelled as a reference, not as a practical controller.** ``nmpc`` predicts with the very
equations and integrator that simulate the plant (:attr:`refrig.plant.model.Plant.casadi_rhs`
with the plant's own fixed-step RK4, ``Plant.substeps`` steps per sample), and it is given the
scenario's disturbances as measured at every sample (the secondary fluxes' inlet temperatures
and flows at ``t_k``, held over the horizon, no preview). The linear controllers of the study see
only the two outputs. So the gap between ``nmpc`` and them measures what model error and
unmeasured disturbances cost, not a fair contest.

The problem is the paper's (weights ``W_y`` and horizon ``N_p`` of
:data:`refrig.published.PAPER_CONTROLLER`), controls piecewise constant
on ``N_p / Ts`` intervals of one sample, the input bounds, end-point term with ``W_end = W_y``.
The integral of the cost is approximated by the node values (rectangle rule at the end of each
interval), the only departure from the exact integral of the linear QP.

The solver is one sequential-quadratic-programming iteration per sample (real-time iteration,
Diehl et al. 2005) of direct multiple shooting with a Gauss-Newton Hessian:

1. the states are estimated by an extended Kalman filter on the same discretized model,
   started at the steady state of the initial inputs and disturbances;
2. the dynamics are linearized on every shooting interval around the previous solution shifted
   by one sample (the first node at the estimate); the interval maps and their sensitivities
   ``∂x_{j+1}/∂(x_j, u_j)`` come from the plant's right-hand side and its Jacobian, compiled
   once and cached on disk (:func:`compiled_sensitivities`), propagated through the RK4 steps;
3. the linearized problem is condensed (the shooting gaps enter as constants) into a bounded
   linear least-squares problem in the control moves, solved exactly by the bounded-variable
   least-squares method (``scipy.optimize.lsq_linear``, BVLS), with a Levenberg-Marquardt
   term ``lm`` on the moves for conditioning;
4. the first control is applied, the trajectory kept as the next guess.

If the step fails (non-finite numbers, a least-squares failure, or the model evaluated outside
its valid region), the last input is held, the failure is counted and the guess restarts from
the estimate.

**Offset-free form** (``sigma_dy > 0``; registered as ``nmpc-of``). The plain ``nmpc`` has no
disturbance model: on a plant whose parameters differ from its equations, the EKF can only
explain the output error by moving the states, and the moves computed on that estimate drove
the plant out of its valid region within the first minute on 18 of the 50 test variants. With
``sigma_dy`` the EKF also estimates a constant output bias ``d_y`` per output (a random walk of
``sigma_dy`` per sample), the prediction is ``h(x) + d_y`` held over the horizon, and the bias
starts at ``y0 - h(x_ss)``: the start of a variant, which the nominal equations do not reach
at the variant's inputs, is explained by the bias instead of a jump of the states. This is the
output-disturbance form of offset-free MPC (Muske and Badgwell 2002; Pannocchia and Rawlings
2003): at a steady state of the loop the measured output equals the reference, whatever the
mismatch, because the bias is what closes the gap. ``sigma_dy = 0`` is the plain ``nmpc``
unchanged.
"""

from __future__ import annotations

import hashlib
import inspect
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import lsq_linear

import refrig.plant.compiled as _artefacts
from refrig.control._common import StepRecord, diag_weight, run_summary
from refrig.control.options import NMPC_OPTIONS
from refrig.plant.equations import N_STATES, X_SCALE
from refrig.plant.model import Plant, default_plant
from refrig.plant.signals import U_MAX, U_MIN

#: The defaults of the options a parameter file may set (:data:`refrig.control.options.NMPC_OPTIONS`).
_D = NMPC_OPTIONS.defaults()

#: Interval maps per plant object (their compiled parts cached on disk: one build per machine).
_FUNCTIONS: dict[int, tuple[Plant, dict]] = {}


#: nmpc's compiled functions (:mod:`refrig.plant.compiled`): one library, optimised as
#: CasADi's JIT compiled them before they were cached (``-O1``).
NMPC_ARTEFACTS = _artefacts.Kind("nmpc", {"functions": "-O1"}, "compiled nmpc functions",
                                 "refrig.control.nmpc")


def _sensitivity_functions(plant: Plant) -> dict[str, ca.Function]:
    """The plant's right-hand side and outputs with their Jacobians, symbolic (the plant's
    equations are built for them: seconds)."""
    n = N_STATES
    xs, us, ds = ca.SX.sym("x", n), ca.SX.sym("u", 2), ca.SX.sym("d", 4)
    fe = plant.casadi_rhs(xs, us, ds)
    ye = plant.casadi_outputs(xs)
    return {
        "nmpc_f_jac": ca.Function("nmpc_f_jac", [xs, us, ds],
                                  [ca.horzcat(fe, ca.jacobian(fe, ca.vertcat(xs, us)))]),
        "nmpc_y_jac": ca.Function("nmpc_y_jac", [xs, us, ds],
                                  [ca.horzcat(ye, ca.jacobian(ye, xs))]),
    }


def sensitivity_key_parts(plant: Plant) -> dict:
    """What nmpc's compiled functions depend on: the plant's equations (the parts of the
    plant's own compiled key: sources, parameters, property fits, integrator) and the code
    that writes the functions. (The generated C code is not hashed: writing it needs the
    plant's symbolic equations, seconds that a process with the artefact cached never
    spends.)"""
    source = inspect.getsource(_sensitivity_functions)
    return {"plant": plant._key_parts(),
            "functions": hashlib.sha256(source.encode()).hexdigest()}


def compiled_sensitivities(plant: Plant) -> dict[str, ca.Function]:
    """``_sensitivity_functions`` compiled to C, from refrig's cache of compiled code
    (built once, checked at every load: :mod:`refrig.plant.compiled`), or interpreted if no
    compiler works or the cache cannot be used (one warning line)."""
    parts = sensitivity_key_parts(plant)
    key = _artefacts.artefact_key(parts, NMPC_ARTEFACTS)
    names = ("nmpc_f_jac", "nmpc_y_jac")
    loaded = _artefacts.load(key, names, NMPC_ARTEFACTS)
    if loaded is not None:
        return loaded[0]
    funcs = _sensitivity_functions(plant)
    try:
        return _artefacts.build(key, {"functions": [funcs[n] for n in names]}, {}, parts,
                                kind=NMPC_ARTEFACTS)[0]
    except (RuntimeError, OSError) as err:  # no working C compiler, or no usable cache
        warnings.warn(f"refrig.control.nmpc: compilation failed, using the interpreter "
                      f"({err})", RuntimeWarning, stacklevel=3)
        return funcs


def interval_functions(plant: Plant) -> dict:
    """CasADi functions of one sample of ``plant`` with forward sensitivities.

    Returns
    -------
    dict
        ``'G'``: ``(x, u, d) -> (x_next, S)`` with ``S = ∂x_next/∂(x, u)`` (n, n + 2), the
        plant's RK4 over ``Ts_s`` with ``substeps`` steps; ``'Gmap'``: the same mapped over
        columns; ``'Y'``: ``x -> [y, ∂y/∂x]`` (2, 1 + n).
    """
    key = id(plant)
    if key in _FUNCTIONS and _FUNCTIONS[key][0] is plant:
        return _FUNCTIONS[key][1]
    n = N_STATES
    compiled = compiled_sensitivities(plant)
    fj, yj = compiled["nmpc_f_jac"], compiled["nmpc_y_jac"]
    x, u, d = ca.MX.sym("x", n), ca.MX.sym("u", 2), ca.MX.sym("d", 4)
    E = ca.DM(np.hstack([np.zeros((2, n)), np.eye(2)]))
    S = ca.MX(ca.DM(np.hstack([np.eye(n), np.zeros((n, 2))])))
    h = plant.Ts_s / plant.substeps
    xk = x

    def stage(xa, Sa):
        out = fj(xa, u, d)
        k, J = out[:, 0], out[:, 1:]
        return k, ca.mtimes(J[:, :n], Sa) + ca.mtimes(J[:, n:], E)

    for _ in range(plant.substeps):
        k1, s1 = stage(xk, S)
        k2, s2 = stage(xk + h / 2 * k1, S + h / 2 * s1)
        k3, s3 = stage(xk + h / 2 * k2, S + h / 2 * s2)
        k4, s4 = stage(xk + h * k3, S + h * s3)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        S = S + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
    G = ca.Function("nmpc_interval", [x, u, d], [xk, S])
    Y = ca.Function("nmpc_outputs", [x], [yj(x, ca.DM.zeros(2), ca.DM.zeros(4))])
    funcs = {"G": G, "Y": Y}
    _FUNCTIONS[key] = (plant, funcs)
    return funcs


@dataclass
class NonlinearMPC:
    """Nonlinear MPC (``nmpc``), real-time iterations of multiple shooting on the plant's model.

    Parameters
    ----------
    W_y : tuple
        Output weights (default: the paper's); also the end-point weight.
    N_p_s : float
        Horizon, s (paper: 10); a multiple of ``Ts_s`` (one shooting interval per sample).
    lm : float
        Levenberg-Marquardt weight on the control moves of an iteration (per %² and Hz²).
        The default, 1e-4, damps the one Gauss-Newton step that a real-time iteration takes:
        with 1e-6, the step taken in full drove the plant out of its valid region on three
        of the 50 validation scenarios (seeds 1002, 1016 and 1018: evaporating pressure
        below the property fits' 0.8 bar) and failed 13 solves on seed 1036; with 1e-4 those
        four ran to the end without a failure, and J on pid2018 went from 3.74 to 3.92. This
        value was chosen after seeing those validation runs (the chapter "Beyond the paper"
        says so).
    ekf_q : float
        EKF process noise per sample, as a fraction of each state's scale.
    ekf_r : tuple
        EKF measurement noise (°C, K).
    sigma_dy : tuple
        Random walk per sample of the estimated output biases (°C, K); 0 (the default): no
        bias states, the plain ``nmpc``.
    u_min, u_max : array_like
        Input bounds.
    plant : Plant, optional
        The model; default :func:`refrig.plant.model.default_plant` (the simulated plant's
        equations and parameters).
    name : str
    """

    W_y: tuple = _D["W_y"]
    N_p_s: float = _D["N_p_s"]
    lm: float = _D["lm"]
    ekf_q: float = _D["ekf_q"]
    ekf_r: tuple = _D["ekf_r"]
    sigma_dy: tuple = _D["sigma_dy"]
    u_min: np.ndarray | None = None
    u_max: np.ndarray | None = None
    plant: Plant | None = None
    name: str = "nmpc"

    def __post_init__(self):
        self.plant = default_plant() if self.plant is None else self.plant
        self.Ts_s = self.plant.Ts_s
        N = self.N_p_s / self.Ts_s
        if not (np.isfinite(N) and N >= 1 and abs(N - round(N)) < 1e-9):
            raise ValueError(f"N_p_s must be a positive multiple of Ts = {self.Ts_s:g} s, got "
                             f"{self.N_p_s!r}")
        self.N = round(N)
        self._W = diag_weight(self.W_y, 2, "W_y")
        self.u_min = np.asarray(U_MIN if self.u_min is None else self.u_min, dtype=float)
        self.u_max = np.asarray(U_MAX if self.u_max is None else self.u_max, dtype=float)
        if np.any(self.u_min >= self.u_max):
            raise ValueError(f"u_min {self.u_min} must be below u_max {self.u_max}")
        if not (self.lm >= 0 and self.ekf_q > 0 and np.all(np.asarray(self.ekf_r) > 0)):
            raise ValueError("lm must be >= 0, ekf_q and ekf_r positive")
        sigma_dy = np.asarray(self.sigma_dy, dtype=float).ravel()
        if sigma_dy.shape != (2,) or not np.all(np.isfinite(sigma_dy)) or np.any(sigma_dy < 0):
            raise ValueError(f"sigma_dy must be 2 finite numbers >= 0 (°C, K), got {self.sigma_dy!r}")
        if np.any(sigma_dy > 0) and not np.all(sigma_dy > 0):
            raise ValueError(f"sigma_dy must be both 0 (no bias states) or both positive, got "
                             f"{self.sigma_dy!r}")
        self._offset_free = bool(np.all(sigma_dy > 0))
        #: the estimated output biases: 2 in the offset-free form, none in the plain one
        self._n_bias = 2 if self._offset_free else 0
        funcs = interval_functions(self.plant)
        self._G, self._Y = funcs["G"], funcs["Y"]
        self._Gmap = self._G.map(self.N)
        self._Ymap = self._Y.map(self.N)
        self._Q = np.diag(np.concatenate([(self.ekf_q * X_SCALE) ** 2,
                                          sigma_dy[:self._n_bias] ** 2]))
        self._R = np.diag(np.asarray(self.ekf_r, dtype=float) ** 2)
        # residual weights of the node outputs: Ts per interval, plus 1 (end term) at the end
        w = np.full(self.N, self.Ts_s)
        w[-1] += 1.0
        self._sqrtW = np.linalg.cholesky(self._W).T
        self._node_weights = np.sqrt(w)
        self.history: list[StepRecord] = []
        self.failures: list[tuple[float, str]] = []
        self.n_failures = 0
        self._disturbances = None
        self._u_prev = None

    # --- protocol ---------------------------------------------------------------------------

    def reset(self, y0, u0, scenario=None) -> None:
        """Start at the plant's steady state for ``u0`` and the scenario's initial disturbances.

        Raises
        ------
        ValueError
            Without a scenario (its disturbances are measured), or if its period differs.
        """
        if scenario is None:
            raise ValueError("nmpc measures the scenario's disturbances: reset needs the scenario")
        if not np.isclose(scenario.Ts_s, self.Ts_s):
            raise ValueError(f"nmpc samples every {self.Ts_s:g} s but the scenario every "
                             f"{scenario.Ts_s:g} s")
        u0 = np.asarray(u0, dtype=float).ravel()
        self._disturbances = np.asarray(scenario.disturbances(), dtype=float)
        ss = self.plant.steady_state(u0, self._disturbances[0])
        self._x_hat = ss.x.copy()
        self._dy_hat = np.zeros(2)
        if self._offset_free:
            y0 = np.asarray(y0, dtype=float).ravel()
            if y0.shape != (2,) or not np.all(np.isfinite(y0)):
                raise ValueError(f"y0 must be 2 finite numbers, got {y0}")
            self._dy_hat = y0 - np.asarray(self._Y(self._x_hat))[:, 0]
        self._P = self._initial_covariance()
        self._u_prev = u0.copy()
        self._d_prev = self._disturbances[0].copy()
        self._cold_guess()
        self._first = True
        self.history = []
        self.failures = []
        self.n_failures = 0

    def _cold_guess(self):
        self._Xbar = np.tile(self._x_hat[:, None], (1, self.N + 1))
        self._Ubar = np.tile(self._u_prev[:, None], (1, self.N))

    def _initial_covariance(self, P=None) -> np.ndarray:
        """The covariance of a (re)started estimate: the states' at 1e-3 of their scales; the
        biases' (offset-free form) at the measurement noise, or kept from ``P`` on a restart,
        their correlation with the states dropped."""
        n, m = N_STATES, self._n_bias
        out = np.zeros((n + m, n + m))
        out[:n, :n] = np.diag((1e-3 * X_SCALE) ** 2)
        if m:
            out[n:, n:] = (np.diag(np.asarray(self.ekf_r, dtype=float) ** 2) if P is None
                           else P[n:, n:])
        return out

    def _ekf(self, y) -> None:
        """Predict with the input held over the last sample, then correct with ``y``: the EKF
        on the states and, in the offset-free form, the output biases (``y = h(x) + d_y``)."""
        n, m = N_STATES, self._n_bias
        if not self._first:
            x_pred, S = self._G(self._x_hat, self._u_prev, self._d_prev)
            A = np.eye(n + m)
            A[:n, :n] = np.asarray(S)[:, :n]
            self._P = A @ self._P @ A.T + self._Q
            self._x_hat = np.asarray(x_pred).ravel()
        self._first = False
        YJ = np.asarray(self._Y(self._x_hat))
        H = np.hstack([YJ[:, 1:], np.eye(2)[:, :m]])
        innov = y - YJ[:, 0] - self._dy_hat
        Sinn = H @ self._P @ H.T + self._R
        K = np.linalg.solve(Sinn, H @ self._P).T
        step = K @ innov
        self._x_hat = self._x_hat + step[:n]
        self._dy_hat = self._dy_hat + step[n:] if m else self._dy_hat
        IKH = np.eye(n + m) - K @ H
        self._P = IKH @ self._P @ IKH.T + K @ self._R @ K.T

    def _rti(self, d, r) -> tuple[np.ndarray, float]:
        """One Gauss-Newton SQP iteration; returns the controls (2, N) and the solve time."""
        n, N = N_STATES, self.N
        Xbar, Ubar = self._Xbar, self._Ubar
        Xbar[:, 0] = self._x_hat
        D = np.tile(d[:, None], (1, N))
        Xn, S = self._Gmap(Xbar[:, :N], Ubar, D)
        Xn, S = np.asarray(Xn), np.asarray(S).reshape(n, N, n + 2)
        if not (np.all(np.isfinite(Xn)) and np.all(np.isfinite(S))):
            raise ArithmeticError("the model's prediction is not finite")
        # condensing: dx_{j+1} = A_j dx_j + B_j du_j + c_j, dx_0 = 0
        Xbar[:, N] = Xn[:, N - 1]
        gaps = Xn - Xbar[:, 1:]
        M = np.zeros((n, 2 * N))
        v = np.zeros(n)
        Ms, vs = [], []
        for j in range(N):
            A, B = S[:, j, :n], S[:, j, n:]
            M = A @ M
            M[:, 2 * j:2 * j + 2] += B
            v = A @ v + gaps[:, j]
            Ms.append(M.copy())
            vs.append(v.copy())
        YJ = np.asarray(self._Ymap(Xbar[:, 1:]))  # (2, N * (1 + n))
        YJ = YJ.reshape(2, N, 1 + n)
        rows, rhs = [], []
        for j in range(N):
            Hj = YJ[:, j, 1:]
            scale = self._node_weights[j] * self._sqrtW
            rows.append(scale @ Hj @ Ms[j])
            rhs.append(-scale @ (YJ[:, j, 0] + Hj @ vs[j] - r))
        A_ls = np.vstack(rows)
        b_ls = np.concatenate(rhs)
        if self.lm > 0:
            A_ls = np.vstack([A_ls, np.sqrt(self.lm) * np.eye(2 * N)])
            b_ls = np.concatenate([b_ls, np.zeros(2 * N)])
        lb = (self.u_min[:, None] - Ubar).ravel(order="F")
        ub = (self.u_max[:, None] - Ubar).ravel(order="F")
        lb, ub = np.minimum(lb, 0.0), np.maximum(ub, 0.0)  # a guess outside the box is moved in
        t0 = time.perf_counter()
        res = lsq_linear(A_ls, b_ls, bounds=(lb, ub), method="bvls")
        solve_s = time.perf_counter() - t0
        if res.status < 0 or not np.all(np.isfinite(res.x)):
            raise ArithmeticError(f"bounded least squares failed: {res.message}")
        dU = res.x
        U = np.clip(Ubar + dU.reshape(2, N, order="F"), self.u_min[:, None], self.u_max[:, None])
        dX = np.column_stack([np.zeros(n)] + [Ms[j] @ dU + vs[j] for j in range(N)])
        X = Xbar + dX
        # the guess of the next sample: shifted by one interval
        self._Xbar = np.column_stack([X[:, 1:], X[:, -1]])
        self._Ubar = np.column_stack([U[:, 1:], U[:, -1]])
        return U, solve_s

    def step(self, t_s: float, y, r) -> np.ndarray:
        """Estimate, one real-time iteration, apply the first control."""
        t_start = time.perf_counter()
        if self._u_prev is None:
            raise RuntimeError("NonlinearMPC.step called before reset")
        y = np.asarray(y, dtype=float).ravel()
        r = np.asarray(r, dtype=float).ravel()
        if y.shape != (2,) or not np.all(np.isfinite(y)):
            raise ValueError(f"y must be 2 finite numbers at t = {t_s} s, got {y}")
        if r.shape != (2,) or not np.all(np.isfinite(r)):
            raise ValueError(f"r must be 2 finite numbers at t = {t_s} s, got {r}")
        k = min(round(t_s / self.Ts_s), len(self._disturbances) - 1)
        d = self._disturbances[k]
        ok, status, solve_s = True, "", np.nan
        try:
            self._ekf(y)
            if not np.all(np.isfinite(self._x_hat)):
                raise ArithmeticError("the state estimate is not finite")
            # the biases held over the horizon: track r - d_y with the model's outputs
            U, solve_s = self._rti(d, r - self._dy_hat)
            u = U[:, 0].copy()
        except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            ok, status = False, f"{type(exc).__name__}: {exc}"
            u = self._u_prev.copy()
            self.n_failures += 1
            self.failures.append((float(t_s), status))
            if not np.all(np.isfinite(self._x_hat)):
                # restart the estimate at the steady state of the held input
                try:
                    self._x_hat = self.plant.steady_state(u, d).x.copy()
                except (RuntimeError, ValueError, ArithmeticError):
                    self._x_hat = self._Xbar[:, 0].copy()
                self._P = self._initial_covariance(self._P)
            self._cold_guess()
        self._u_prev = u.copy()
        self._d_prev = d.copy()
        rec = StepRecord(t_s=float(t_s), x_hat=self._x_hat.copy(), r_mpc=r.copy(), u=u.copy(),
                         success=ok, status=status, solve_time_s=solve_s, step_time_s=np.nan)
        self.history.append(rec)
        rec.step_time_s = time.perf_counter() - t_start
        return u

    def summary(self) -> dict:
        """Counts and timings of the run so far (as :meth:`refrig.control.rmpc.RMPC.summary`)."""
        return run_summary(self.history, self.failures, "rti/bvls")


def make_nmpc(**kwargs) -> NonlinearMPC:
    """Factory for the controller registry (``make_controller('nmpc', ...)``)."""
    return NonlinearMPC(**kwargs)


def make_nmpc_offset_free(**kwargs) -> NonlinearMPC:
    """Factory of ``nmpc-of``: :class:`NonlinearMPC` with output-bias states, its defaults
    those of :data:`refrig.control.options.NMPC_OF_OPTIONS`."""
    from refrig.control.options import NMPC_OF_OPTIONS

    return NonlinearMPC(**{**NMPC_OF_OPTIONS.defaults(), "name": "nmpc-of", **kwargs})
