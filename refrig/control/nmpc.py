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
   by one sample (the first node at the estimate): the N intervals are one call of compiled
   code (the interval map :func:`interval_functions` mapped over the horizon, through
   preallocated buffers), which returns each interval's end state by the plant's RK4 and the
   right-hand side's Jacobian at two points of it, compiled to C once and cached on disk
   (:func:`compiled_functions`); the sensitivities ``∂x_{j+1}/∂(x_j, u_j)``
   are the same RK4 on the plant linearized there (:func:`rk4_transition`, all intervals at
   once), a second-order approximation of the exact ones that costs two Jacobians per
   interval instead of 48 (the exact ones made nine tenths of a step, about 20 ms);
3. the linearized problem is condensed (the shooting gaps enter as constants) into a bounded
   linear least-squares problem in the control moves, with a Levenberg-Marquardt term ``lm``
   on the moves for conditioning, and solved exactly as the QP of its normal equations by
   DAQP (:func:`solve_box_least_squares`; a dual active-set method for the 2N moves with
   simple bounds). At this size (20 moves, 14 states, 10 intervals) a structure-exploiting
   solver of the uncondensed problem gains nothing: condensing is a few small products, and
   the QP takes microseconds against the model's evaluations, which are most of a step;
4. the first control is applied, the trajectory kept as the next guess.

If the step fails (non-finite numbers, a least-squares failure, or the model evaluated outside
its valid region), the last input is held, the failure is counted and the guess restarts from
the estimate.

**Offset-free form** (``sigma_dy > 0``: the defaults of ``nmpc``, also registered as
``nmpc-of``). The plain form (``sigma_dy = (0, 0)``) has no disturbance model: on a plant whose parameters differ from its equations, the EKF can only
explain the output error by moving the states, and the moves computed on that estimate drove
the plant out of its valid region within the first minute on 18 of the 50 test variants. With
``sigma_dy`` the EKF also estimates a constant output bias ``d_y`` per output (a random walk of
``sigma_dy`` per sample), the prediction is ``h(x) + d_y`` held over the horizon, and the bias
starts at ``y0 - h(x_ss)``: the start of a variant, which the nominal equations do not reach
at the variant's inputs, is explained by the bias instead of a jump of the states. This is the
output-disturbance form of offset-free MPC (Muske and Badgwell 2002; Pannocchia and Rawlings
2003): at a steady state of the loop the measured output equals the reference, whatever the
mismatch, because the bias is what closes the gap. ``sigma_dy = (0, 0)`` is the plain form
unchanged. On the nominal plant, clean, the two forms make the same runs to the last bit (the
EKF's innovations are exactly 0, so its gain does not matter); under noise the plain form is
ahead (J 0.264 against 0.431 on pid2018) and on plant variants it fails, so the default is the
form that survives a plant that is not its model.
"""

from __future__ import annotations

import hashlib
import inspect
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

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

#: nmpc's compiled functions (:mod:`refrig.plant.compiled`): one library, at the optimisation
#: level CasADi's JIT compiled them with before they were cached (``-O1``; the cache's own flags
#: add ``-fno-math-errno``, as the JIT's did).
NMPC_ARTEFACTS = _artefacts.Kind("nmpc", {"functions": "-O1"}, "compiled nmpc functions",
                                 "refrig.control.nmpc")


def _nmpc_functions(plant: Plant) -> dict[str, ca.Function]:
    """The two functions nmpc compiles, symbolic (the plant's equations are built for them:
    seconds): ``nmpc_interval``, ``(x, u, d) -> (x_next, [J_1 ... J_P])``, one sample by the
    plant's own RK4 with the right-hand side's Jacobian ``∂f/∂(x, u)`` at the middle of each of
    its :data:`SENSITIVITY_PARTS` parts; ``nmpc_outputs``, ``(x, u, d) -> [y, ∂y/∂x]``.

    Raises
    ------
    ValueError
        If the plant's substeps are not an even multiple of :data:`SENSITIVITY_PARTS`.
    """
    n = N_STATES
    xs, us, ds = ca.SX.sym("x", n), ca.SX.sym("u", 2), ca.SX.sym("d", 4)
    # the right-hand side as the plant's (no rewriting such as ca.cse, which gained nothing
    # compiled): the interval's end state is then the plant's sample to the last bit, and on
    # the nominal plant the EKF's innovations are exactly 0
    fe = plant.casadi_rhs(xs, us, ds)
    rhs = ca.Function("nmpc_rhs", [xs, us, ds], [fe])
    jac = ca.Function("nmpc_jac", [xs, us, ds],
                      [ca.densify(ca.jacobian(fe, ca.vertcat(xs, us)))])
    h = plant.Ts_s / plant.substeps
    per_part = plant.substeps // SENSITIVITY_PARTS
    if per_part * SENSITIVITY_PARTS != plant.substeps or per_part % 2:
        raise ValueError(f"nmpc needs the plant's substeps ({plant.substeps}) to be an even "
                         f"multiple of {SENSITIVITY_PARTS}")
    at = [per_part * i + per_part // 2 for i in range(SENSITIVITY_PARTS)]
    x, u, d = ca.MX.sym("x", n), ca.MX.sym("u", 2), ca.MX.sym("d", 4)
    xk, J = x, []
    for i in range(plant.substeps):
        if i in at:
            J.append(jac(xk, u, d))
        k1 = rhs(xk, u, d)
        k2 = rhs(xk + h / 2 * k1, u, d)
        k3 = rhs(xk + h / 2 * k2, u, d)
        k4 = rhs(xk + h * k3, u, d)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ye = plant.casadi_outputs(xs)
    return {
        "nmpc_interval": ca.Function("nmpc_interval", [x, u, d], [xk, ca.horzcat(*J)]),
        "nmpc_outputs": ca.Function("nmpc_outputs", [xs, us, ds],
                                    [ca.densify(ca.horzcat(ye, ca.jacobian(ye, xs)))]),
    }


def functions_key_parts(plant: Plant) -> dict:
    """What nmpc's compiled functions depend on: the plant's equations (the parts of the
    plant's own compiled key: sources, parameters, property fits, integrator) and the code
    that writes the functions, with the number of parts it splits a sample into. (The
    generated C code is not hashed: writing it needs the plant's symbolic equations, seconds
    that a process with the artefact cached never spends.)"""
    source = inspect.getsource(_nmpc_functions)
    return {"plant": plant._key_parts(), "parts": SENSITIVITY_PARTS,
            "functions": hashlib.sha256(source.encode()).hexdigest()}


#: The functions of nmpc's compiled artefact, in the order they are stored.
_COMPILED_NAMES = ("nmpc_interval", "nmpc_outputs")


def compiled_functions(plant: Plant) -> dict[str, ca.Function]:
    """``_nmpc_functions`` compiled to C, from refrig's cache of compiled code (built once,
    checked at every load: :mod:`refrig.plant.compiled`), or interpreted if no compiler works
    or the cache cannot be used (one warning line)."""
    parts = functions_key_parts(plant)
    key = _artefacts.artefact_key(parts, NMPC_ARTEFACTS)
    loaded = _artefacts.load(key, _COMPILED_NAMES, NMPC_ARTEFACTS)
    if loaded is not None:
        return loaded[0]
    try:
        if type(plant) is Plant:  # built in a child process: this one stays responsive
            _artefacts.build_in_child(_build_artefact,
                                      (plant.params, plant.Ts_s, plant.substeps,
                                       plant.compiled_key is not None, key, parts),
                                      (_artefacts.PLANT, NMPC_ARTEFACTS))
            loaded = _artefacts.load(key, _COMPILED_NAMES, NMPC_ARTEFACTS)
            if loaded is not None:
                return loaded[0]
        with _artefacts.keep_interrupts():
            return _build_functions(plant, key, parts)
    except (RuntimeError, OSError) as err:  # no working C compiler, or no usable cache
        warnings.warn(f"refrig.control.nmpc: compilation failed, using the interpreter "
                      f"({err})", RuntimeWarning, stacklevel=3)
    with _artefacts.keep_interrupts():
        return _nmpc_functions(plant)


def _build_functions(plant: Plant, key: str, parts: dict) -> dict[str, ca.Function]:
    """Compile ``_nmpc_functions(plant)`` and install them as artefact ``key``."""
    funcs = _nmpc_functions(plant)
    return _artefacts.build(key, {"functions": [funcs[n] for n in _COMPILED_NAMES]}, {}, parts,
                            kind=NMPC_ARTEFACTS)[0]


def _build_artefact(params, Ts_s: float, substeps: int, jit: bool, key: str,
                    parts: dict) -> None:
    """In a build process (:func:`refrig.plant.compiled.build_in_child`): compile nmpc's
    functions for the plant of these arguments and install them as artefact ``key``."""
    _build_functions(Plant(params, Ts_s, substeps, jit=jit), key, parts)


#: DAQP's settings for the iteration's QP: the primal tolerance of the linear MPCs'
#: (:data:`refrig.control.ocp.DAQP_OPTIONS`), far below the inputs' resolution.
DAQP_SETTINGS = {"primal_tol": 1e-10}


def solve_box_least_squares(A, b, lm: float, lb, ub) -> np.ndarray:
    """``argmin |A z - b|² + lm |z|²`` over ``lb <= z <= ub``, by DAQP on its normal equations.

    The QP ``1/2 z' (A'A + lm I) z - (A'b)' z`` with simple bounds, solved exactly (to
    rounding) by DAQP's dual active-set method from a cold start; the Hessian is positive
    definite for ``lm > 0`` (for ``lm = 0`` DAQP's proximal iterations handle a singular
    one).

    Raises
    ------
    ArithmeticError
        If DAQP reports no optimal solution or returns non-finite numbers.
    """
    import daqp

    H = A.T @ A
    if lm > 0:
        H[np.diag_indices_from(H)] += lm
    f = -(A.T @ b)
    settings = DAQP_SETTINGS if lm > 0 else {**DAQP_SETTINGS, "eps_prox": 1e-6}
    z, _fval, flag, _info = daqp.solve(H, f, np.zeros((0, f.size)), np.asarray(ub, float),
                                       np.asarray(lb, float), **settings)
    z = np.asarray(z, dtype=float)
    if flag != 1 or not np.all(np.isfinite(z)):
        raise ArithmeticError(f"the iteration's QP failed (DAQP exit flag {flag})")
    return z


def condense(S, gaps, YJ, scale, r, M=None, v=None) -> tuple[np.ndarray, np.ndarray]:
    """The linearized multiple-shooting problem as a least-squares problem in the moves alone.

    With ``dx_{j+1} = A_j dx_j + B_j du_j + gap_j`` from ``dx_0 = 0`` (``[A_j, B_j] = S[j]``),
    ``dx_{j+1} = M_j dU + v_j``; the residual of node ``j + 1`` is
    ``scale_j (y_j + C_j dx_{j+1} - r)`` with ``[y_j, C_j] = YJ[j]``.

    Parameters
    ----------
    S : numpy.ndarray
        Shape (N, n, n + m).
        The intervals' sensitivities.
    gaps : numpy.ndarray
        Shape (n, N).
        End states of the intervals less the guess's next nodes.
    YJ : numpy.ndarray
        Shape (N, p, 1 + n).
        Outputs and their Jacobians at the guess's nodes 1..N.
    scale : numpy.ndarray
        Shape (N, p, p).
        Square roots of the nodes' weights.
    r : numpy.ndarray
        Shape (p,) or (N, p).
        The reference the outputs track (one for all nodes, or one per node).
    M, v : numpy.ndarray, optional
        Shapes (N, n, m N) and (N, n).
        Where to write ``M_j`` and ``v_j`` (new arrays if None).

    Returns
    -------
    A, b : numpy.ndarray
        Shapes (p N, m N) and (p N,).
        ``min |A dU - b|²`` is the problem (``dU`` interval by interval).
    """
    N, n, nm = S.shape
    m = nm - n
    M = np.zeros((N, n, m * N)) if M is None else M
    v = np.zeros((N, n)) if v is None else v
    M[0] = 0.0
    M[0, :, 0:m] = S[0, :, n:]
    v[0] = gaps[:, 0]
    for j in range(1, N):
        A = S[j, :, :n]
        np.matmul(A, M[j - 1], out=M[j])
        M[j, :, m * j:m * j + m] = S[j, :, n:]
        np.matmul(A, v[j - 1], out=v[j])
        v[j] += gaps[:, j]
    Hx = YJ[:, :, 1:]
    A_ls = (scale @ (Hx @ M)).reshape(-1, m * N)
    resid = YJ[:, :, 0] + (Hx @ v[:, :, None])[:, :, 0] - r  # (N, p)
    return A_ls, -(scale @ resid[:, :, None]).reshape(-1)


#: Parts of a sample with a Jacobian of their own for the sensitivities (see
#: :func:`interval_functions`): 2, the Jacobians after a quarter and three quarters of the
#: substeps. On iterations recorded on pid2018 (every 20th sample of nmpc and nmpc-of, clean
#: and noisy) one Jacobian at the middle moved the first control from the exact
#: sensitivities' by up to 0.085 % and 0.15 Hz, two by up to 0.027 % and 0.047 Hz (the error
#: falls as the square of a part's length); each Jacobian costs about a tenth of the sample's
#: RK4.
SENSITIVITY_PARTS = 2


def rk4_transition(J, h: float, steps: int):
    """The sensitivity ``∂x_end/∂(x_0, u)`` (n, n + m) of RK4 steps of length ``h`` on the
    linear system ``dx/dt = J_i [x; u]`` with ``u`` held, ``steps`` steps for each ``J_i``.

    With the augmented matrix ``M = h [[J_x, J_u], [0, 0]]`` one RK4 step maps ``[x; u]`` by
    ``P = I + M + M²/2 + M³/6 + M⁴/24`` (exactly, for a linear system), so a part maps by
    ``P^steps`` (repeated squaring) and the result is the first n rows of the parts'
    product, the first part rightmost. ``J`` is a list of CasADi matrices (n, n + m), or a
    NumPy array (..., parts, n, n + m): a stack of them is done at once."""
    casadi = isinstance(J, list)
    if casadi:  # the parts one after the other
        n, nz = J[0].shape
        dot, eye = ca.mtimes, ca.DM.eye(nz)
        Ms = [ca.vertcat(Ji, ca.DM(nz - n, nz)) * h for Ji in J]
    else:  # all parts of the stack at once
        n, nz = J.shape[-2:]
        dot, eye = np.matmul, np.eye(nz)
        M = np.zeros(J.shape[:-2] + (nz, nz))
        M[..., :n, :] = J * h
        Ms = [M]
    Ps = []
    for M in Ms:
        M2 = dot(M, M)
        M3 = dot(M2, M)
        P = eye + M + M2 / 2 + M3 / 6 + dot(M3, M) / 24
        part, power, k = None, P, int(steps)
        while k:
            if k & 1:
                part = power if part is None else dot(part, power)
            k >>= 1
            if k:
                power = dot(power, power)
        Ps.append(part)
    if not casadi:
        Ps = [Ps[0][..., i, :, :] for i in range(J.shape[-3])]
    out = Ps[0]
    for part in Ps[1:]:
        out = dot(part, out)
    return out[:n, :] if casadi else out[..., :n, :]


def interval_functions(plant: Plant) -> dict:
    """CasADi functions of one sample of ``plant`` with its sensitivities, compiled once.

    The state at the end of the sample is the plant's own RK4 (``substeps`` steps over
    ``Ts_s``, the same arithmetic as :meth:`refrig.plant.model.Plant.step_state`). Its
    sensitivity is that of the same RK4 on the plant *linearized* within the sample: the
    substeps are split into :data:`SENSITIVITY_PARTS` equal parts, each with the Jacobian at
    its middle (the inputs and disturbances held), and :func:`rk4_transition` chains them.
    This is the midpoint rule for the variational equation, second order in the sample and
    exact when the state is at rest over it; it costs two Jacobians per sample instead of one
    per RK4 stage (48 with 12 substeps), which made nine tenths of an nmpc step. Its error
    against the exact sensitivity is measured in ``tests/test_nmpc.py`` (0.65 % of the largest
    entry after a step of the inputs of 3 % and 2 Hz) and its effect on the controls in
    ``tests/test_nmpc_recorded.py`` (at most 0.03 % and 0.05 Hz on recorded iterations).

    Returns
    -------
    dict
        ``'F'``: ``(x, u, d) -> (x_next, J)``, compiled, with ``J = ∂f/∂(x, u)`` (n, n + 2)
        at the middle of the sample; ``'G'``: ``(x, u, d) -> (x_next, S)`` with
        ``S = rk4_transition(J, h, substeps) ≈ ∂x_next/∂(x, u)`` (n, n + 2); ``'Y'``:
        ``x -> [y, ∂y/∂x]`` (2, 1 + n), compiled; ``'h'`` and ``'substeps'``: the RK4 step
        (s) and their number.
    """
    key = id(plant)
    if key in _FUNCTIONS and _FUNCTIONS[key][0] is plant:
        return _FUNCTIONS[key][1]
    n = N_STATES
    compiled = compiled_functions(plant)
    F, yj = compiled["nmpc_interval"], compiled["nmpc_outputs"]
    h = plant.Ts_s / plant.substeps
    per_part = plant.substeps // SENSITIVITY_PARTS
    x, u, d = ca.MX.sym("x", n), ca.MX.sym("u", 2), ca.MX.sym("d", 4)
    x_next, J = F(x, u, d)
    G = ca.Function("nmpc_interval_sensitivity", [x, u, d],
                    [x_next, rk4_transition(ca.horzsplit(J, n + 2), h, per_part)])
    Y = ca.Function("nmpc_outputs_x", [x], [yj(x, ca.DM.zeros(2), ca.DM.zeros(4))])
    funcs = {"F": F, "G": G, "Y": Y, "h": h, "substeps": per_part}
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
        EKF measurement noise (°C, K); default the sensor classes'
        (:data:`refrig.plant.sensors.SENSOR_SIGMA`).
    sigma_dy : tuple
        Random walk per sample of the estimated output biases (°C, K); default
        :data:`refrig.control.options.NMPC_OF_SIGMA_DY`; ``(0, 0)``: no bias states, the plain
        form.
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
        self._F, self._Y = funcs["F"], funcs["Y"]
        self._h, self._substeps = funcs["h"], funcs["substeps"]
        self._bind_buffers()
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
            self._dy_hat = y0 - self._outputs(self._x_hat)[:, 0]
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

    def _bind_buffers(self) -> None:
        """Preallocated arrays that the compiled functions read and write through CasADi
        buffers (no conversion or allocation per call): the N intervals of the horizon in one
        call of the mapped interval map, the output maps at the N nodes in one call, and the
        single interval of the EKF. The intervals' sensitivities are formed from their
        Jacobians by :func:`rk4_transition`, all N at once."""
        n, N = N_STATES, self.N

        def bind(fn, ins, outs):
            buf, run = fn.buffer()
            for i, a in enumerate(ins):
                buf.set_arg(i, memoryview(a))
            for i, a in enumerate(outs):
                buf.set_res(i, memoryview(a))
            self._buffers.append(buf)  # kept alive with the arrays it points to
            return run

        self._buffers = []
        # column-major (n, N) blocks as flat arrays, seen through their transposed views
        self._in_x, self._in_u, self._in_d = np.zeros(n * N), np.zeros(2 * N), np.zeros(4 * N)
        k = SENSITIVITY_PARTS
        self._out_x, self._out_J = np.zeros(n * N), np.zeros(n * (n + 2) * k * N)
        self._run_map = bind(self._F.map(N), (self._in_x, self._in_u, self._in_d),
                             (self._out_x, self._out_J))
        self._in_y, self._out_y = np.zeros(n * N), np.zeros(2 * (1 + n) * N)
        self._run_ymap = bind(self._Y.map(N), (self._in_y,), (self._out_y,))
        self._in1 = (np.zeros(n), np.zeros(2), np.zeros(4))
        self._out1 = (np.zeros(n), np.zeros(n * (n + 2) * k))
        self._run_one = bind(self._F, self._in1, self._out1)
        self._y1_out = np.zeros(2 * (1 + n))
        self._run_y1 = bind(self._Y, (self._in1[0],), (self._y1_out,))
        # views: interval j's end state, Jacobian (n, n + 2) and node outputs (2, 1 + n)
        self._Xn = self._out_x.reshape(N, n).T
        self._J = self._out_J.reshape(N, k, n + 2, n).transpose(0, 1, 3, 2)
        self._YJ = self._out_y.reshape(N, 1 + n, 2).transpose(0, 2, 1)
        self._M = np.zeros((N, n, 2 * N))  # ∂x_{j+1}/∂(du_0..du_{N-1}) of the condensed form
        self._v = np.zeros((N, n))  # x_{j+1} - xbar_{j+1} at du = 0 (the gaps carried on)
        self._eye_lm = np.sqrt(self.lm) * np.eye(2 * N)

    def _interval(self, x, u, d) -> tuple[np.ndarray, np.ndarray]:
        """One sample from ``x``: the end state (n,) and its sensitivity (n, n + 2), views of
        the buffers (overwritten by the next call)."""
        for a, v in zip(self._in1, (x, u, d)):
            a[:] = v
        self._run_one()
        J = self._out1[1].reshape(SENSITIVITY_PARTS, N_STATES + 2, N_STATES).transpose(0, 2, 1)
        return self._out1[0], rk4_transition(J, self._h, self._substeps)

    def _outputs(self, x) -> np.ndarray:
        """``[y, ∂y/∂x]`` (2, 1 + n) at ``x`` (a view of the buffer)."""
        self._in1[0][:] = x
        self._run_y1()
        return self._y1_out.reshape(1 + N_STATES, 2).T

    def _ekf(self, y) -> None:
        """Predict with the input held over the last sample, then correct with ``y``: the EKF
        on the states and, in the offset-free form, the output biases (``y = h(x) + d_y``)."""
        n, m = N_STATES, self._n_bias
        if not self._first:
            x_pred, S = self._interval(self._x_hat, self._u_prev, self._d_prev)
            A = np.eye(n + m)
            A[:n, :n] = S[:, :n]
            self._P = A @ self._P @ A.T + self._Q
            self._x_hat = x_pred.copy()
        self._first = False
        YJ = self._outputs(self._x_hat)
        H = np.hstack([YJ[:, 1:], np.eye(2)[:, :m]])
        innov = y - YJ[:, 0] - self._dy_hat
        Sinn = H @ self._P @ H.T + self._R
        K = np.linalg.solve(Sinn, H @ self._P).T
        step = K @ innov
        self._x_hat = self._x_hat + step[:n]
        self._dy_hat = self._dy_hat + step[n:] if m else self._dy_hat
        IKH = np.eye(n + m) - K @ H
        self._P = IKH @ self._P @ IKH.T + K @ self._R @ K.T

    def _condensed(self, d, r) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The linearized problem of one real-time iteration as a bounded linear least-squares
        problem in the moves ``dU`` (2N,) (interval by interval, u before Hz):
        ``min |A dU - b|² + lm |dU|²`` over ``lb <= dU <= ub``; returns ``A, b, lb, ub``.

        The intervals are linearized around the guess (its first node at the estimate), the
        states condensed out (``dx_{j+1} = A_j dx_j + B_j du_j + gap_j``, ``dx_0 = 0``)."""
        n, N = N_STATES, self.N
        Xbar, Ubar = self._Xbar, self._Ubar
        Xbar[:, 0] = self._x_hat
        self._in_x.reshape(N, n).T[:] = Xbar[:, :N]
        self._in_u.reshape(N, 2).T[:] = Ubar
        self._in_d.reshape(N, 4)[:] = d
        self._run_map()
        if not (np.all(np.isfinite(self._out_x)) and np.all(np.isfinite(self._out_J))):
            raise ArithmeticError("the model's prediction is not finite")
        Xn, S = self._Xn, rk4_transition(self._J, self._h, self._substeps)
        Xbar[:, N] = Xn[:, N - 1]
        gaps = Xn - Xbar[:, 1:]
        self._in_y.reshape(N, n).T[:] = Xbar[:, 1:]
        self._run_ymap()
        self._last = (S, gaps)  # what bench/bench_nmpc_qp.py poses in the uncondensed form
        A_ls, b_ls = condense(S, gaps, self._YJ, self._node_scale(), r, self._M, self._v)
        A_ls, b_ls = self._extra_rows(A_ls, b_ls)
        lb = (self.u_min[:, None] - Ubar).ravel(order="F")
        ub = (self.u_max[:, None] - Ubar).ravel(order="F")
        lb, ub = np.minimum(lb, 0.0), np.maximum(ub, 0.0)  # a guess outside the box is moved in
        return A_ls, b_ls, lb, ub

    def _node_scale(self) -> np.ndarray:
        """Square roots of the nodes' output weights (N, 2, 2): ``W_y`` per second of each
        interval, the end term's ``W_y`` added at the last node."""
        return self._node_weights[:, None, None] * self._sqrtW

    def _extra_rows(self, A_ls, b_ls) -> tuple[np.ndarray, np.ndarray]:
        """Residuals added to the condensed problem (none here; a move penalty in the
        benchmark's bound, a subclass)."""
        return A_ls, b_ls

    def _horizon(self, k: int, d, r) -> tuple[np.ndarray, np.ndarray]:
        """The disturbances of the intervals and the references of the nodes at sample ``k``:
        here the measured ones held, ``(4,)`` and ``(2,)`` (a preview in
        the benchmark's bound, a subclass)."""
        return d, r

    def _rti(self, d, r) -> tuple[np.ndarray, float]:
        """One Gauss-Newton SQP iteration; returns the controls (2, N) and the solve time."""
        N = self.N
        A_ls, b_ls, lb, ub = self._condensed(d, r)
        t0 = time.perf_counter()
        dU = solve_box_least_squares(A_ls, b_ls, self.lm, lb, ub)
        solve_s = time.perf_counter() - t0
        Ubar, Xbar = self._Ubar, self._Xbar
        U = np.clip(Ubar + dU.reshape(N, 2).T, self.u_min[:, None], self.u_max[:, None])
        X = Xbar.copy()
        X[:, 1:] += (self._M @ dU).T + self._v.T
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
            self._k = k
            U, solve_s = self._rti(*self._horizon(k, d, r - self._dy_hat))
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
        return run_summary(self.history, self.failures, "rti/daqp")


def make_nmpc(**kwargs) -> NonlinearMPC:
    """Factory for the controller registry (``make_controller('nmpc', ...)``)."""
    return NonlinearMPC(**kwargs)


def make_nmpc_offset_free(**kwargs) -> NonlinearMPC:
    """Factory of ``nmpc-of``: ``nmpc`` (whose defaults are the offset-free form) under the name
    the noise-and-mismatch study's tables use."""
    return NonlinearMPC(**{"name": "nmpc-of", **kwargs})
