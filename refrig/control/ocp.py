"""Optimal control problems of the paper's equations (5) and (6), solved with CasADi.

This module stands in for RIOTS, the MATLAB toolbox the paper's controller is built on. It states
a problem on a horizon ``[a, b]``::

    min   g0(xi, x(b), u(b), p) + integral_a^b l0(t, x, u, p) dt
    s.t.  dx/dt = h(t, x, u, p),  x(a) = xi
          u_min <= u(t) <= u_max
          xi_min <= xi <= xi_max                  (free initial state only)
          l_ti(t_j, x(t_j), u(t_j), p) <= 0       at the shooting nodes t_j
          g_ei(xi, x(b), u(b), p) <= 0
          g_ee(xi, x(b), u(b), p) == 0

with the control parametrized on ``N_u`` equal intervals, either piecewise constant or piecewise
linear and continuous (RIOTS's splines of order 1 and 2). The end-point functions also receive
``u(b)``, the control at the end of the horizon: RIOTS's ``g(xi, x(b))`` is the special case
that ignores it, and a model with a direct feed-through ``D`` needs it to write ``y(b)``.

Two solvers:

* :class:`MultipleShootingSolver` (and the one-shot :func:`solve_nlp`) for any such problem,
  linear or not: direct multiple shooting with one shooting interval per control interval, each
  integrated by ``M`` classical Runge-Kutta (RK4) steps together with the running cost, and
  solved by IPOPT.
* :class:`CondensedQP` for a :class:`LinearQuadraticOCP` (linear dynamics, quadratic tracking
  cost, control bounds): the problem is condensed once into a dense QP in the control values,
  with every matrix exact (matrix exponentials, Van Loan's formula for the cost integral), and
  each call only forms the linear term from ``(x0, r)`` and calls a QP solver built once through
  ``casadi.conic``, warm started from the previous solution shifted by one interval.

Conventions: time in seconds; arrays of node values are ``(nodes, dimension)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from refrig.control._common import all_finite
from refrig.control.van_loan import VAN_LOAN_MAX_RHO_H, van_loan_gramian  # noqa: F401 (API)

CONTROL_TYPES = ("constant", "linear")
INITIAL_STATE_TYPES = ("fixed", "free")

#: Options of the QP solvers that ``CondensedQP`` knows how to make accurate and quiet.
#: OSQP is a first-order (ADMM) method: at tolerances of 1e-9 its controls were still 5e-6 from
#: the exact optimum on ill-conditioned MPC problems (measured against qpOASES and DAQP), so
#: ``CondensedQP`` polishes its answer: it solves the KKT system of the active set OSQP found
#: and keeps that exact solution when it passes the optimality check. qpOASES and DAQP are
#: active-set methods whose answers are exact to rounding. qrqp is deliberately absent: it has
#: been seen to report success while violating bounds.
QP_SOLVER_OPTIONS: dict[str, dict] = {
    "osqp": {
        "osqp": {
            "eps_abs": 1e-9,
            "eps_rel": 1e-9,
            # OSQP's own polishing prints a line to stdout, ignoring verbose=False, whenever no
            # bound is active; CondensedQP polishes box QPs itself instead (polish_box_qp)
            "polish": False,
            "max_iter": 100_000,
            "verbose": False,
        },
    },
    "qpoases": {"printLevel": "none", "sparse": False},
    "daqp-casadi": {},
    "piqp": {"piqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10}},
}
#: Settings of DAQP's own package in ``CondensedQP``: an inactive bound may be violated by at
#: most ``primal_tol`` (its default, 1e-6, would be far from exact for controls of order 1-100).
DAQP_OPTIONS: dict = {"primal_tol": 1e-10}
#: CasADi's plugin behind each name of QP_SOLVER_OPTIONS that is not the plugin's own name.
_CASADI_PLUGIN = {"daqp-casadi": "daqp"}
#: QP solvers of ``CondensedQP``: ``'daqp'`` is DAQP through its own Python package (a dual
#: active-set method: exact to rounding, and warm-started from the previous active set at the
#: cost of a few microseconds per solve), the others ``casadi.conic`` plugins.
QP_SOLVERS = ("daqp", *QP_SOLVER_OPTIONS)

#: Default IPOPT options: quiet, tight, and never stepping outside the bounds at the end.
IPOPT_OPTIONS: dict = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-10,
    "max_iter": 500,
    # The interior-point method relaxes bounds by 1e-8 relative by default; with no relaxation
    # the controls it returns are inside their bounds, as the MPC promises the plant.
    "bound_relax_factor": 0.0,
}


# ----------------------------------------------------------------------------------------------
# Problem statements
# ----------------------------------------------------------------------------------------------


def _as_bounds(value, n: int, fill: float, name: str) -> np.ndarray:
    """A bound vector of length ``n`` (None -> ``fill``), with a clear error on a wrong shape."""
    if value is None:
        return np.full(n, fill)
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size == 1:
        arr = np.full(n, arr.item())
    if arr.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {np.shape(value)}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} must not contain NaN, got {arr}")
    return arr


def _check_common(horizon, N_u, control) -> tuple[float, float]:
    a, b = (float(v) for v in horizon)
    if not (np.isfinite(a) and np.isfinite(b) and b > a):
        raise ValueError(f"horizon must be (a, b) with finite a < b, got {horizon}")
    if not (isinstance(N_u, (int, np.integer)) and N_u >= 1):
        raise ValueError(f"N_u must be an integer >= 1, got {N_u!r}")
    if control not in CONTROL_TYPES:
        raise ValueError(f"control must be one of {CONTROL_TYPES}, got {control!r}")
    return a, b


@dataclass
class OCP:
    """An optimal control problem of the paper's form (5)-(6).

    Every function receives CasADi symbols and returns CasADi expressions (plain arithmetic and
    ``casadi`` functions; NumPy ufuncs do not work on symbols).

    Parameters
    ----------
    n_x, n_u : int
        Numbers of states and controls.
    dynamics : callable
        ``h(t, x, u, p) -> dx/dt`` with ``n_x`` entries.
    horizon : (float, float)
        ``(a, b)``, s.
    N_u : int
        Number of equal control intervals on the horizon.
    control : {'constant', 'linear'}
        Piecewise-constant controls (``N_u`` values) or continuous piecewise-linear controls
        (``N_u + 1`` node values).
    running_cost : callable, optional
        ``l0(t, x, u, p)``, scalar; its integral over ``[a, b]`` is part of the cost.
    end_cost : callable, optional
        ``g0(xi, x_b, u_b, p)``, scalar.
    u_min, u_max : array_like, optional
        Control bounds (``n_u``); None means unbounded. With linear controls the bounds on the
        node values bound the whole trajectory.
    path_ineq : callable, optional
        ``l_ti(t, x, u, p) <= 0`` (any number of entries), imposed at every shooting node
        ``t_j = a + j (b - a) / N_u``, ``j = 0 .. N_u`` (at ``t_N`` with the last control).
    end_ineq, end_eq : callable, optional
        ``g_ei(xi, x_b, u_b, p) <= 0`` and ``g_ee(xi, x_b, u_b, p) == 0``.
    initial_state : {'fixed', 'free'}
        Fixed: ``xi`` is given to each solve. Free: ``xi`` is optimized within
        ``[xi_min, xi_max]``.
    xi_min, xi_max : array_like, optional
        Bounds on a free initial state (None means unbounded).
    n_p : int
        Number of parameters ``p`` given to each solve (references, for instance).
    """

    n_x: int
    n_u: int
    dynamics: Callable
    horizon: tuple[float, float] = (0.0, 1.0)
    N_u: int = 10
    control: str = "constant"
    running_cost: Callable | None = None
    end_cost: Callable | None = None
    u_min: np.ndarray | None = None
    u_max: np.ndarray | None = None
    path_ineq: Callable | None = None
    end_ineq: Callable | None = None
    end_eq: Callable | None = None
    initial_state: str = "fixed"
    xi_min: np.ndarray | None = None
    xi_max: np.ndarray | None = None
    n_p: int = 0

    def __post_init__(self):
        for name in ("n_x", "n_u"):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"OCP.{name} must be an integer >= 1, got {value!r}")
        if not (isinstance(self.n_p, (int, np.integer)) and self.n_p >= 0):
            raise ValueError(f"OCP.n_p must be an integer >= 0, got {self.n_p!r}")
        self.horizon = _check_common(self.horizon, self.N_u, self.control)
        if self.initial_state not in INITIAL_STATE_TYPES:
            raise ValueError(
                f"OCP.initial_state must be one of {INITIAL_STATE_TYPES}, "
                f"got {self.initial_state!r}"
            )
        self.u_min = _as_bounds(self.u_min, self.n_u, -np.inf, "OCP.u_min")
        self.u_max = _as_bounds(self.u_max, self.n_u, np.inf, "OCP.u_max")
        if np.any(self.u_min > self.u_max):
            raise ValueError(f"OCP.u_min {self.u_min} exceeds OCP.u_max {self.u_max}")
        self.xi_min = _as_bounds(self.xi_min, self.n_x, -np.inf, "OCP.xi_min")
        self.xi_max = _as_bounds(self.xi_max, self.n_x, np.inf, "OCP.xi_max")
        if np.any(self.xi_min > self.xi_max):
            raise ValueError(f"OCP.xi_min {self.xi_min} exceeds OCP.xi_max {self.xi_max}")
        if self.running_cost is None and self.end_cost is None:
            raise ValueError("OCP needs a running_cost, an end_cost or both")

    @property
    def n_controls(self) -> int:
        """Number of control values: ``N_u`` (constant) or ``N_u + 1`` (linear)."""
        return self.N_u + (1 if self.control == "linear" else 0)

    @property
    def t_nodes(self) -> np.ndarray:
        """Shooting nodes ``t_j``, ``j = 0 .. N_u`` (s)."""
        a, b = self.horizon
        return np.linspace(a, b, self.N_u + 1)


@dataclass
class LinearQuadraticOCP:
    """A linear-quadratic tracking problem, the MPC's problem, in the form the QP path takes.

    Dynamics ``dx/dt = A x + B u``; tracked signal ``z = Cz x + Dz u`` with a reference ``r``
    held constant over the horizon; cost::

        (z(b) - r)' Qf (z(b) - r) + integral_a^b (z(t) - r)' Q (z(t) - r) dt

    where ``z(b)`` uses the control at the end of the horizon. Control weights are written by
    putting ``u`` into ``z`` (rows of ``Dz``) with a zero reference entry.

    Parameters
    ----------
    A, B, Cz, Dz : array_like
        Shapes (n, n), (n, m), (nz, n), (nz, m).
    Q, Qf : array_like
        Symmetric positive semi-definite weights (nz, nz) of the integral and end-point terms.
    horizon, N_u, control, u_min, u_max
        As in :class:`OCP`.
    """

    A: np.ndarray
    B: np.ndarray
    Cz: np.ndarray
    Dz: np.ndarray
    Q: np.ndarray
    Qf: np.ndarray
    horizon: tuple[float, float] = (0.0, 1.0)
    N_u: int = 10
    control: str = "constant"
    u_min: np.ndarray | None = None
    u_max: np.ndarray | None = None

    def __post_init__(self):
        for name in ("A", "B", "Cz", "Dz", "Q", "Qf"):
            arr = np.atleast_2d(np.asarray(getattr(self, name), dtype=float))
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"LinearQuadraticOCP.{name} must be finite")
            setattr(self, name, arr)
        n, m, nz = self.A.shape[0], self.B.shape[1], self.Cz.shape[0]
        shapes = {"A": (n, n), "B": (n, m), "Cz": (nz, n), "Dz": (nz, m), "Q": (nz, nz),
                  "Qf": (nz, nz)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(
                    f"LinearQuadraticOCP.{name} has shape {getattr(self, name).shape}, "
                    f"expected {shape}"
                )
        for name in ("Q", "Qf"):
            W = getattr(self, name)
            if not np.allclose(W, W.T, atol=1e-12 * max(1.0, np.abs(W).max())):
                raise ValueError(f"LinearQuadraticOCP.{name} must be symmetric")
            if np.linalg.eigvalsh(W).min() < -1e-12 * max(1.0, np.abs(W).max()):
                raise ValueError(f"LinearQuadraticOCP.{name} must be positive semi-definite")
        self.horizon = _check_common(self.horizon, self.N_u, self.control)
        self.u_min = _as_bounds(self.u_min, m, -np.inf, "LinearQuadraticOCP.u_min")
        self.u_max = _as_bounds(self.u_max, m, np.inf, "LinearQuadraticOCP.u_max")
        if np.any(self.u_min > self.u_max):
            raise ValueError(
                f"LinearQuadraticOCP.u_min {self.u_min} exceeds u_max {self.u_max}"
            )

    @property
    def n_x(self) -> int:
        return self.A.shape[0]

    @property
    def n_u(self) -> int:
        return self.B.shape[1]

    @property
    def n_z(self) -> int:
        return self.Cz.shape[0]

    @property
    def n_controls(self) -> int:
        return self.N_u + (1 if self.control == "linear" else 0)

    def to_ocp(self) -> OCP:
        """The same problem in the general form, with the reference as the parameter ``p``.

        Used to solve the MPC problem with IPOPT and to check the QP path against it.
        """
        A, B, Cz, Dz, Q, Qf = (ca.DM(M) for M in (self.A, self.B, self.Cz, self.Dz, self.Q,
                                                  self.Qf))

        def dynamics(t, x, u, p):
            return ca.mtimes(A, x) + ca.mtimes(B, u)

        def running_cost(t, x, u, p):
            e = ca.mtimes(Cz, x) + ca.mtimes(Dz, u) - p
            return ca.mtimes([e.T, Q, e])

        def end_cost(xi, xb, ub, p):
            e = ca.mtimes(Cz, xb) + ca.mtimes(Dz, ub) - p
            return ca.mtimes([e.T, Qf, e])

        return OCP(
            n_x=self.n_x, n_u=self.n_u, dynamics=dynamics, horizon=self.horizon, N_u=self.N_u,
            control=self.control, running_cost=running_cost, end_cost=end_cost,
            u_min=self.u_min, u_max=self.u_max, n_p=self.n_z,
        )


@dataclass
class OCPSolution:
    """What a solver returns.

    Attributes
    ----------
    t : ndarray
        Shooting nodes (N_u + 1,), s.
    x : ndarray
        States at the nodes (N_u + 1, n_x); ``x[0]`` is the initial state ``xi``.
    u : ndarray
        Control values (n_controls, n_u): one per interval (constant) or per node (linear).
    control : str
        ``'constant'`` or ``'linear'``, to interpret ``u``.
    cost : float
        Optimal cost.
    success : bool
        Whether the solver reported success.
    status : str
        The solver's own return status.
    solve_time_s : float
        Wall-clock time of the solver call, s.
    iterations : int
        Solver iterations, if the solver reports them (else -1).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    control: str
    cost: float
    success: bool
    status: str
    solve_time_s: float
    iterations: int = -1
    extra: dict = field(default_factory=dict)

    @property
    def xi(self) -> np.ndarray:
        return self.x[0]

    def u_at(self, t_s: float) -> np.ndarray:
        """The control at time ``t_s`` (the right-continuous value for constant controls)."""
        a, b = self.t[0], self.t[-1]
        if not (a - 1e-12 <= t_s <= b + 1e-12):
            raise ValueError(f"t = {t_s} s is outside the horizon [{a}, {b}] s")
        h = (b - a) / (len(self.t) - 1)
        j = min(int(np.floor((t_s - a) / h)), len(self.t) - 2)
        if self.control == "constant":
            return self.u[j].copy()
        s = (t_s - self.t[j]) / h
        return (1 - s) * self.u[j] + s * self.u[j + 1]


# ----------------------------------------------------------------------------------------------
# Direct multiple shooting with RK4 and IPOPT
# ----------------------------------------------------------------------------------------------


def _rk4_interval(ocp: OCP, M: int) -> ca.Function:
    """One shooting interval: ``(t0, x0, u0, u1, p) -> (x_end, integral of l0)``.

    The control on the interval is ``u0`` (constant) or goes linearly from ``u0`` to ``u1``
    (linear); RK4 with ``M`` equal steps integrates the state and the running cost together.
    """
    n_x, n_u = ocp.n_x, ocp.n_u
    h = (ocp.horizon[1] - ocp.horizon[0]) / ocp.N_u
    t0 = ca.SX.sym("t0")
    x0 = ca.SX.sym("x0", n_x)
    u0 = ca.SX.sym("u0", n_u)
    u1 = ca.SX.sym("u1", n_u)
    p = ca.SX.sym("p", ocp.n_p)

    def u_of(tau):
        if ocp.control == "constant":
            return u0
        return u0 + (u1 - u0) * (tau / h)

    def rhs(tau, x):
        u = u_of(tau)
        dx = ca.vertcat(ocp.dynamics(t0 + tau, x, u, p))
        if dx.shape != (n_x, 1):
            raise ValueError(f"OCP.dynamics must return {n_x} entries, got shape {dx.shape}")
        if ocp.running_cost is None:
            dq = ca.SX(0)
        else:
            dq = ca.vertcat(ocp.running_cost(t0 + tau, x, u, p))
            if dq.shape != (1, 1):
                raise ValueError(f"OCP.running_cost must be a scalar, got shape {dq.shape}")
        return dx, dq

    dt = h / M
    x, q = x0, ca.SX(0)
    for i in range(M):
        tau = i * dt
        k1x, k1q = rhs(tau, x)
        k2x, k2q = rhs(tau + dt / 2, x + dt / 2 * k1x)
        k3x, k3q = rhs(tau + dt / 2, x + dt / 2 * k2x)
        k4x, k4q = rhs(tau + dt, x + dt * k3x)
        x = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
    return ca.Function("interval", [t0, x0, u0, u1, p], [x, q])


class MultipleShootingSolver:
    """Direct multiple shooting for an :class:`OCP`, built once and solved many times by IPOPT.

    The decision variables are the states at the ``N_u + 1`` nodes and the control values; the
    continuity of the state between intervals is an equality constraint. A fixed initial state
    is the first node with equal lower and upper bounds (IPOPT removes it); a free one has the
    bounds ``xi_min, xi_max``.

    Parameters
    ----------
    ocp : OCP
        The problem.
    M : int
        RK4 steps per control interval (accuracy of the state and of the cost integral: the
        error of RK4 falls as ``(h / M)^4``).
    ipopt_options : dict, optional
        Overrides of :data:`IPOPT_OPTIONS` (IPOPT's own option names).
    """

    def __init__(self, ocp: OCP, M: int = 4, ipopt_options: dict | None = None):
        if not (isinstance(M, (int, np.integer)) and M >= 1):
            raise ValueError(f"M must be an integer >= 1, got {M!r}")
        self.ocp = ocp
        self.M = int(M)
        self._last = None  # previous primal and dual solution, for warm starts
        self._build(dict(IPOPT_OPTIONS, **(ipopt_options or {})))

    def _build(self, ipopt_opts: dict) -> None:
        ocp = self.ocp
        n_x, n_u, N, nc = ocp.n_x, ocp.n_u, ocp.N_u, ocp.n_controls
        F = _rk4_interval(ocp, self.M)
        X = ca.MX.sym("X", n_x, N + 1)
        U = ca.MX.sym("U", n_u, nc)
        p = ca.MX.sym("p", ocp.n_p)
        t = ocp.t_nodes

        def u_start(j):
            return U[:, j]

        def u_end(j):
            return U[:, j + 1] if ocp.control == "linear" else U[:, j]

        def u_node(j):  # the control at node t_j (the last node takes the last control)
            return U[:, min(j, nc - 1)]

        cost = 0
        g, lbg, ubg = [], [], []
        for j in range(N):
            x_end, q = F(t[j], X[:, j], u_start(j), u_end(j), p)
            cost = cost + q
            g.append(X[:, j + 1] - x_end)
            lbg.append(np.zeros(n_x))
            ubg.append(np.zeros(n_x))
        xi, xb, ub = X[:, 0], X[:, N], u_end(N - 1)
        if ocp.end_cost is not None:
            cost = cost + ocp.end_cost(xi, xb, ub, p)
        if ocp.path_ineq is not None:
            for j in range(N + 1):
                c = ca.vertcat(ocp.path_ineq(t[j], X[:, j], u_node(j), p))
                g.append(c)
                lbg.append(np.full(c.shape[0], -np.inf))
                ubg.append(np.zeros(c.shape[0]))
        if ocp.end_ineq is not None:
            c = ca.vertcat(ocp.end_ineq(xi, xb, ub, p))
            g.append(c)
            lbg.append(np.full(c.shape[0], -np.inf))
            ubg.append(np.zeros(c.shape[0]))
        if ocp.end_eq is not None:
            c = ca.vertcat(ocp.end_eq(xi, xb, ub, p))
            g.append(c)
            lbg.append(np.zeros(c.shape[0]))
            ubg.append(np.zeros(c.shape[0]))
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        nlp = {"x": w, "p": p, "f": cost, "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol(
            "ocp", "ipopt", nlp, {"ipopt": ipopt_opts, "print_time": False,
                                  "error_on_fail": False}
        )
        self._lbg = np.concatenate(lbg)
        self._ubg = np.concatenate(ubg)
        self._nX = n_x * (N + 1)
        lbU = np.tile(ocp.u_min, nc)
        ubU = np.tile(ocp.u_max, nc)
        self._lbU, self._ubU = lbU, ubU

    def solve(self, xi=None, p=None, guess: OCPSolution | None = None) -> OCPSolution:
        """Solve the problem.

        Parameters
        ----------
        xi : array_like, optional
            The initial state (required for a fixed initial state; for a free one, the initial
            guess of it).
        p : array_like, optional
            The parameters (``n_p`` entries).
        guess : OCPSolution, optional
            Initial guess; by default the previous solution of this solver (a warm start), else
            the initial state at every node and controls at the middle of their bounds (0 if
            unbounded).

        Returns
        -------
        OCPSolution
        """
        ocp = self.ocp
        n_x, n_u, N, nc = ocp.n_x, ocp.n_u, ocp.N_u, ocp.n_controls
        p = np.zeros(0) if p is None else np.asarray(p, dtype=float).ravel()
        if p.shape != (ocp.n_p,):
            raise ValueError(f"p must have {ocp.n_p} entries, got shape {p.shape}")
        if ocp.initial_state == "fixed":
            if xi is None:
                raise ValueError("this OCP has a fixed initial state: give xi")
            xi = np.asarray(xi, dtype=float).ravel()
            if xi.shape != (n_x,) or not np.all(np.isfinite(xi)):
                raise ValueError(f"xi must be {n_x} finite numbers, got {xi}")
            lbX = np.concatenate([xi, np.full(n_x * N, -np.inf)])
            ubX = np.concatenate([xi, np.full(n_x * N, np.inf)])
        else:
            lbX = np.concatenate([ocp.xi_min, np.full(n_x * N, -np.inf)])
            ubX = np.concatenate([ocp.xi_max, np.full(n_x * N, np.inf)])
            if xi is None:
                xi = np.clip(np.zeros(n_x), ocp.xi_min, ocp.xi_max)
            xi = np.asarray(xi, dtype=float).ravel()

        args = {"p": p, "lbx": np.concatenate([lbX, self._lbU]),
                "ubx": np.concatenate([ubX, self._ubU]), "lbg": self._lbg, "ubg": self._ubg}
        if guess is not None:
            args["x0"] = np.concatenate([guess.x.ravel(), guess.u.ravel()])
        elif self._last is not None:
            args["x0"], args["lam_x0"], args["lam_g0"] = self._last
        else:
            both = np.isfinite(ocp.u_min) & np.isfinite(ocp.u_max)
            mid = np.clip(np.zeros(n_u), ocp.u_min, ocp.u_max)
            mid[both] = (ocp.u_min[both] + ocp.u_max[both]) / 2
            args["x0"] = np.concatenate([np.tile(xi, N + 1), np.tile(mid, nc)])
        if ocp.initial_state == "fixed":
            # the first node is the given initial state, whatever the guess says
            args["x0"] = np.array(args["x0"], dtype=float).ravel()
            args["x0"][:n_x] = xi

        t0 = time.perf_counter()
        res = self._solver(**args)
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        w = np.array(res["x"]).ravel()
        self._last = (w, np.array(res["lam_x"]).ravel(), np.array(res["lam_g"]).ravel())
        # casadi stores matrices column-major: X is n_x by (N+1), node j in column j
        x = w[: self._nX].reshape(N + 1, n_x)
        u = w[self._nX:].reshape(nc, n_u)
        return OCPSolution(
            t=ocp.t_nodes, x=x, u=u, control=ocp.control, cost=float(res["f"]),
            success=bool(stats["success"]), status=str(stats["return_status"]),
            solve_time_s=elapsed, iterations=int(stats.get("iter_count", -1)),
        )


def solve_nlp(ocp: OCP, xi=None, p=None, M: int = 4, ipopt_options: dict | None = None,
              guess: OCPSolution | None = None) -> OCPSolution:
    """Build a :class:`MultipleShootingSolver` and solve the problem once (see its docs)."""
    return MultipleShootingSolver(ocp, M=M, ipopt_options=ipopt_options).solve(xi, p, guess)


# ----------------------------------------------------------------------------------------------
# Exact condensing of the linear-quadratic problem
# ----------------------------------------------------------------------------------------------


def condense(lq: LinearQuadraticOCP) -> dict[str, np.ndarray]:
    """The exact cost and predictions of ``lq`` as matrices of ``v = [x0; U; r]``.

    ``U`` stacks the control values (interval after interval, or node after node). On every
    interval the state, the control (and for linear controls its slope) and the reference obey
    a linear ODE of an augmented state ``xa``; the interval's cost is ``xa(0)' W_h xa(0)`` and
    its end state ``Phi_h xa(0)``, both from :func:`refrig.control.van_loan.van_loan_gramian`. Summing the intervals and
    the end-point term gives ``cost = v' P v`` exactly.

    Returns
    -------
    dict
        ``P`` (nv, nv), ``X`` (N_u + 1, n, nv): the node states as ``X[j] @ v``, and the index
        slices ``ix0``, ``iU``, ``ir`` of ``v``.
    """
    A, B, Cz, Dz = lq.A, lq.B, lq.Cz, lq.Dz
    n, m, nz, N, nc = lq.n_x, lq.n_u, lq.n_z, lq.N_u, lq.n_controls
    h = (lq.horizon[1] - lq.horizon[0]) / N
    linear = lq.control == "linear"
    nU = nc * m
    nv = n + nU + nz
    ix0, iU, ir = slice(0, n), slice(n, n + nU), slice(n + nU, nv)

    # augmented state xa = [x; u; (slope of u); r], with du/dt = slope, d(slope)/dt = dr/dt = 0
    ns = m if linear else 0
    na = n + m + ns + nz
    Fa = np.zeros((na, na))
    Fa[:n, :n] = A
    Fa[:n, n:n + m] = B
    if linear:
        Fa[n:n + m, n + m:n + 2 * m] = np.eye(m)
    Ma = np.hstack([Cz, Dz, np.zeros((nz, ns)), -np.eye(nz)])  # z - r
    Phi, Wh = van_loan_gramian(Fa, Ma.T @ lq.Q @ Ma, h)

    def sel_u(j):
        S = np.zeros((m, nv))
        S[:, n + j * m:n + (j + 1) * m] = np.eye(m)
        return S

    S_r = np.zeros((nz, nv))
    S_r[:, ir] = np.eye(nz)
    Xj = np.zeros((n, nv))
    Xj[:, ix0] = np.eye(n)
    X = [Xj]
    P = np.zeros((nv, nv))
    for j in range(N):
        parts = [Xj, sel_u(j)]
        if linear:
            parts.append((sel_u(j + 1) - sel_u(j)) / h)
        parts.append(S_r)
        T = np.vstack(parts)
        P += T.T @ Wh @ T
        Xj = Phi[:n] @ T
        X.append(Xj)
    zb = Cz @ Xj + Dz @ sel_u(nc - 1) - S_r
    P += zb.T @ lq.Qf @ zb
    return {"P": (P + P.T) / 2, "X": np.array(X), "ix0": ix0, "iU": iU, "ir": ir}


class CondensedQP:
    """The QP path: a :class:`LinearQuadraticOCP` condensed once, solved per call by a QP solver.

    The cost is ``1/2 U' H U + (Gx x0 + Gr r)' U + c(x0, r)`` with ``H`` constant, so a call
    costs one small matrix-vector product and one QP solve; the QP solver (through
    ``casadi.conic``, dense Hessian, box constraints only) is created once.

    Parameters
    ----------
    lq : LinearQuadraticOCP
        The problem.
    solver : str
        One of :data:`QP_SOLVERS`: ``'daqp'`` (DAQP's own Python package, the default) or a
        ``casadi.conic`` plugin of :data:`QP_SOLVER_OPTIONS` (``'osqp'``, ``'qpoases'``,
        ``'daqp-casadi'``, ``'piqp'``).
    solver_options : dict, optional
        Overrides of the solver's options: DAQP settings (see ``daqp.Model.settings``), or
        options merged into :data:`QP_SOLVER_OPTIONS` (a nested ``'osqp'`` or ``'piqp'`` dict
        is merged too).
    warm_start : bool
        DAQP: start each solve from the previous solve's active set. The CasADi plugins: start
        from the previous solution shifted by one control interval (and, for OSQP, from its
        previous multipliers).
    R_du : array_like, optional
        Weight (n_u, n_u), or its diagonal, of the moves: the cost gets
        ``sum_j (u_j - u_{j-1})' R_du (u_j - u_{j-1})`` over the control values, with
        ``u_{-1}`` the input applied before (``u_prev`` of :meth:`solve`). None: no such term
        (the paper's cost).

    Examples
    --------
    A first-order lag ``dx/dt = -0.1 x + 0.1 u`` asked to reach 5 with ``|u| <= 1``: out of reach,
    so the optimal input stays at its bound over the whole horizon.

    >>> import numpy as np
    >>> from refrig.control.ocp import CondensedQP, LinearQuadraticOCP
    >>> lq = LinearQuadraticOCP(A=[[-0.1]], B=[[0.1]], Cz=[[1.0]], Dz=[[0.0]], Q=[[1.0]],
    ...                         Qf=[[1.0]], horizon=(0.0, 10.0), N_u=10, u_min=[-1.0],
    ...                         u_max=[1.0])
    >>> sol = CondensedQP(lq).solve(x0=[0.0], r=[5.0])
    >>> sol.success, sol.u.shape, bool(np.allclose(sol.u, 1.0, atol=1e-6))
    (True, (10, 1), True)
    """

    def __init__(self, lq: LinearQuadraticOCP, solver: str = "daqp",
                 solver_options: dict | None = None, warm_start: bool = True,
                 R_du=None):
        if solver not in QP_SOLVERS:
            raise ValueError(f"solver must be one of {QP_SOLVERS}, got {solver!r}")
        self.lq = lq
        self.solver_name = solver
        self.warm_start = bool(warm_start)
        cond = condense(lq)
        P, iU, ix0, ir = cond["P"], cond["iU"], cond["ix0"], cond["ir"]
        self.H = 2 * P[iU, iU]
        self.Gx = 2 * P[iU, ix0]
        self.Gr = 2 * P[iU, ir]
        if not (np.all(np.isfinite(P))):
            h = (lq.horizon[1] - lq.horizon[0]) / lq.N_u
            raise ValueError(f"the condensed QP has non-finite entries (horizon "
                             f"{lq.horizon[1] - lq.horizon[0]:g} s in {lq.N_u} intervals of "
                             f"{h:g} s): are the model and the weights finite?")
        self._Pc = P  # for the constant term of the cost
        self._X = cond["X"]
        self._idx = (ix0, iU, ir)
        # the node states' maps from x0 and from U as two matrices, taken once: a matrix-vector
        # product each instead of a stack of them over strided views
        n_nodes, n = self._X.shape[:2]
        self._X_x0 = np.ascontiguousarray(self._X[:, :, ix0]).reshape(n_nodes * n, -1)
        self._X_U = np.ascontiguousarray(self._X[:, :, iU]).reshape(n_nodes * n, -1)
        m, nc = lq.n_u, lq.n_controls
        self._move = None
        self.Gu = np.zeros((nc * m, m))
        if R_du is not None:
            R = np.asarray(R_du, dtype=float)
            R = np.diag(R) if R.ndim == 1 else R
            if R.shape != (m, m) or not np.all(np.isfinite(R)) or not np.allclose(R, R.T) \
                    or np.linalg.eigvalsh(R).min() < 0:
                raise ValueError(f"R_du must be a symmetric positive semidefinite {m}x{m} "
                                 f"weight (or its {m} diagonal entries), got {R_du!r}")
            # moves = D U - E u_prev: D takes differences of consecutive control values, E
            # puts u_prev against the first one
            D = np.eye(nc * m) - np.eye(nc * m, k=-m)
            E = np.zeros((nc * m, m))
            E[:m] = np.eye(m)
            Rb = np.kron(np.eye(nc), R)
            self.H = self.H + 2 * D.T @ Rb @ D
            self.Gu = -2 * D.T @ Rb @ E
            self._move = (D, E, Rb)
        self._u_prev_solve = None
        self.lbU = np.tile(lq.u_min, nc)
        self.ubU = np.tile(lq.u_max, nc)
        # where a value counts as being at its bound, for polishing (see polish_box_qp)
        with np.errstate(invalid="ignore"):  # (-inf + inf: no bound there can be active)
            self._mid = 0.5 * (self.lbU + self.ubU)
        self._lb_active = _near_bound(self.lbU, +1)
        self._ub_active = _near_bound(self.ubU, -1)
        self._lbU_dm, self._ubU_dm = ca.DM(self.lbU), ca.DM(self.ubU)
        self._t = np.linspace(lq.horizon[0], lq.horizon[1], lq.N_u + 1)
        # [Gx Gr] in one matrix so that a call does a single product
        self._G = np.hstack([self.Gx, self.Gr])
        nU = self.H.shape[0]
        self._qp = self._daqp = None
        if solver == "daqp":
            self._daqp_options = dict(solver_options or {})
            self._new_daqp()
        else:
            opts = _merge_options(QP_SOLVER_OPTIONS[solver], solver_options or {})
            opts["error_on_fail"] = False
            self._qp = ca.conic(
                "mpc_qp", _CASADI_PLUGIN.get(solver, solver),
                {"h": ca.Sparsity.dense(nU, nU), "a": ca.Sparsity(0, nU)}, opts,
            )
        self._H_dm = ca.DM(self.H)
        self._prev_U = None
        self._prev_lam = None
        self._m = m
        # the shapes a call checks and makes, once (the problem's sizes are properties)
        self._x0_shape, self._r_shape, self._U_shape = (lq.n_x,), (lq.n_z,), (nc, m)

    @property
    def n_vars(self) -> int:
        return self.H.shape[0]

    def reset(self) -> None:
        """Forget the previous solution (the next solve starts cold)."""
        self._prev_U = None
        self._prev_lam = None
        if self._daqp is not None:
            self._new_daqp()

    def _new_daqp(self) -> None:
        """A DAQP workspace for the box QP, its active set empty."""
        import daqp

        n = self.H.shape[0]
        self._daqp = daqp.Model()
        # DAQP keeps H and the bounds; each solve only changes the linear term
        flag, _ = self._daqp.setup(self.H, np.zeros(n), np.zeros((0, n)), self.ubU, self.lbU)
        if flag < 0:
            raise ValueError(f"DAQP could not set up the QP (exit flag {flag}): is H positive "
                             "definite?")
        self._daqp.settings = {**DAQP_OPTIONS, **self._daqp_options}
        self._daqp_started = False

    def _shifted(self, vec: np.ndarray) -> np.ndarray:
        m = self._m
        return np.concatenate([vec[m:], vec[-m:]])

    def cost(self, x0, r, U, u_prev=None) -> float:
        """The exact cost of the control values ``U`` (n_controls, n_u) from ``x0`` for ``r``
        (with the moves from ``u_prev`` if the problem weighs them)."""
        v = np.concatenate((np.ravel(x0), np.ravel(U), np.ravel(r)))
        c = float(v @ self._Pc @ v)
        if self._move is not None:
            D, E, Rb = self._move
            du = D @ np.ravel(U) - E @ np.ravel(u_prev)
            c += float(du @ Rb @ du)
        return c

    def predict(self, x0, U) -> np.ndarray:
        """States at the nodes (N_u + 1, n) from ``x0`` under the control values ``U``."""
        return self._states(np.ravel(x0), np.ravel(U))

    def _states(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """:meth:`predict` for a flat ``x0`` and ``U``."""
        return (self._X_x0 @ x0 + self._X_U @ U).reshape(self._X.shape[:2])

    def solve(self, x0, r, u_prev=None, with_cost: bool = True) -> OCPSolution:
        """Solve from the initial state ``x0`` (n,) for the reference ``r`` (nz,); ``u_prev``
        (n_u,), the input applied before, is needed when the moves are weighed (``R_du``).
        ``with_cost=False`` leaves the solution's ``cost`` NaN (a controller that never reads
        it saves the product with the cost matrix at every step)."""
        lq = self.lq
        x0 = np.asarray(x0, dtype=float).ravel()
        r = np.asarray(r, dtype=float).ravel()
        if x0.shape != self._x0_shape or r.shape != self._r_shape:
            raise ValueError(
                f"x0 must have {lq.n_x} entries and r {lq.n_z}, got {x0.shape} and {r.shape}"
            )
        g = self._G @ np.concatenate((x0, r))
        if self._move is not None:
            if u_prev is None:
                raise ValueError("this problem weighs the moves (R_du): solve needs u_prev")
            u_prev = np.asarray(u_prev, dtype=float).ravel()
            if u_prev.shape != (lq.n_u,) or not np.all(np.isfinite(u_prev)):
                raise ValueError(f"u_prev must be {lq.n_u} finite numbers, got {u_prev}")
            g = g + self.Gu @ u_prev
        self._u_prev_solve = u_prev
        if self._daqp is not None:
            return self._solve_daqp(x0, r, g, with_cost)
        args = {"h": self._H_dm, "g": g, "lbx": self._lbU_dm, "ubx": self._ubU_dm}
        if self.warm_start and self._prev_U is not None:
            args["x0"] = self._shifted(self._prev_U)
            if self._prev_lam is not None:
                args["lam_x0"] = self._shifted(self._prev_lam)
        t0 = time.perf_counter()
        res = self._qp(**args)
        stats = self._qp.stats()
        U = np.array(res["x"]).ravel()
        success = bool(stats["success"]) and bool(np.all(np.isfinite(U)))
        polished = False
        if success and self.solver_name == "osqp":
            at_lb = U <= self._lb_active
            U, polished = _polish(self.H, g, self.lbU, self.ubU, U, at_lb,
                                  (U >= self._ub_active) & ~at_lb)
        elapsed = time.perf_counter() - t0
        if success:
            self._prev_U = U
            self._prev_lam = np.array(res["lam_x"]).ravel()
        Um = U.reshape(self._U_shape)
        return OCPSolution(
            t=self._t, x=self._states(x0, U), u=Um, control=lq.control,
            cost=self.cost(x0, r, Um, self._u_prev_solve) if with_cost else np.nan,
            success=success,
            status=str(stats.get("return_status", "")), solve_time_s=elapsed,
            iterations=int(stats.get("iter_count", -1)) if "iter_count" in stats else -1,
            extra={"polished": polished},
        )


    def _solve_daqp(self, x0, r, g, with_cost: bool) -> OCPSolution:
        lq = self.lq
        t0 = time.perf_counter()
        if self._daqp_started and not self.warm_start:
            self._new_daqp()
        self._daqp.update(f=g)
        U, _fval, flag, info = self._daqp.solve()
        elapsed = time.perf_counter() - t0
        self._daqp_started = True
        U = np.asarray(U, dtype=float)
        success = flag == 1 and all_finite(U)
        if success:
            # DAQP works on the dual: a bound in its active set (nonzero multiplier) comes back
            # within rounding (1e-12) of the bound, on either side; put it on the bound, and
            # the others inside (they are, to DAQP_OPTIONS' primal tolerance)
            lam = np.asarray(info["lam"])
            if any(lam.tolist()):  # (a NumPy reduction would cost more than the test saves)
                # nearer the lower bound than the upper: below the middle of the box
                U = np.where(lam != 0.0, np.where(U <= self._mid, self.lbU, self.ubU), U)
            # np.clip's result, without its dispatch overhead (lbU <= ubU)
            U = np.minimum(np.maximum(U, self.lbU), self.ubU)
            self._prev_U = U
        Um = U.reshape(self._U_shape)
        return OCPSolution(
            t=self._t, x=self._states(x0, U), u=Um, control=lq.control,
            cost=self.cost(x0, r, Um, self._u_prev_solve) if with_cost else np.nan,
            success=success,
            status=("optimal" if success else "DAQP returned non-finite values (exit flag 1)"
                    if flag == 1 else f"DAQP exit flag {flag}"), solve_time_s=elapsed,
            iterations=int(info["iterations"]), extra={"polished": False},
        )


def polish_box_qp(H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                  U: np.ndarray, rtol: float = 1e-7) -> tuple[np.ndarray, bool]:
    """Refine an approximate solution of ``min 1/2 U'HU + g'U, lb <= U <= ub`` to the exact one.

    The bounds that ``U`` meets (within ``rtol`` of the bound's size) are taken as the active
    set; with those entries fixed, the free ones solve ``H_FF U_F = -(g_F + H_FA U_A)``. The
    result is the exact optimum if it satisfies the KKT conditions: the free entries strictly
    inside their bounds, and the gradient ``H U + g`` pointing outward at every active bound
    (to a rounding tolerance). This is what OSQP's own polishing does; it is done here because
    OSQP prints to stdout from C whenever it polishes a solution without active bounds.

    Returns
    -------
    (ndarray, bool)
        The polished solution and True, or ``U`` unchanged and False if the check fails.
    """
    at_lb = U <= _near_bound(lb, +1, rtol)
    at_ub = (U >= _near_bound(ub, -1, rtol)) & ~at_lb
    return _polish(H, g, lb, ub, U, at_lb, at_ub)


def _near_bound(bound: np.ndarray, side: int, rtol: float = 1e-7) -> np.ndarray:
    """``bound + side * rtol * max(1, |bound|)``, with infinite bounds left infinite."""
    finite = np.isfinite(bound)
    out = bound.astype(float).copy()
    out[finite] += side * rtol * np.maximum(1.0, np.abs(bound[finite]))
    return out


def _polish(H, g, lb, ub, U, at_lb, at_ub):
    active = at_lb | at_ub
    V = np.where(at_lb, lb, np.where(at_ub, ub, U))
    if not active.all():
        f = np.flatnonzero(~active)
        if active.any():
            a = np.flatnonzero(active)
            rhs = -(g[f] + H[np.ix_(f, a)] @ V[a])
        else:
            rhs = -g
        try:
            V[f] = np.linalg.solve(H[np.ix_(f, f)], rhs)
        except np.linalg.LinAlgError:
            return U, False
        if (V[f] <= lb[f]).any() or (V[f] >= ub[f]).any():
            return U, False
    if active.any():
        grad = H @ V + g
        tol = 1e-9 * max(1.0, float(np.abs(g).max()), float(np.abs(H).max() * np.abs(V).max()))
        if (grad[at_lb] < -tol).any() or (grad[at_ub] > tol).any():
            return U, False
    return V, True


def kkt_residual(H, g, lb, ub, U) -> float:
    """``max |U - clip(U - (H U + g), lb, ub)|``: zero exactly at the box QP's optimum."""
    return float(np.abs(U - np.clip(U - (H @ U + g), lb, ub)).max())


def _merge_options(base: dict, override: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k].update(v)
        else:
            out[k] = v
    return out
