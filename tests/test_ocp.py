"""The optimal-control layer: QP path against IPOPT path, closed-form LQ answers, bounds."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from fakes import synthetic_model
from scipy.integrate import quad_vec

from refrig.control.ocp import (
    OCP,
    CondensedQP,
    LinearQuadraticOCP,
    MultipleShootingSolver,
    kkt_residual,
    polish_box_qp,
    solve_nlp,
)
from refrig.plant.signals import U0, U_MAX, U_MIN
from refrig.published import PAPER_CONTROLLER as PAPER

W_Y = np.diag(PAPER.W_y)


def synthetic_lti():
    """The matrices of tests/fakes.py's synthetic model (deviation variables)."""
    m = synthetic_model()
    return m.A, m.B, m.C, m.D


def paper_mpc_problem(control="constant", N_u=10) -> LinearQuadraticOCP:
    """The paper's MPC problem on the synthetic model: its W_y in both terms, its horizon N_p,
    the benchmark's input bounds around the operating point."""
    A, B, C, D = synthetic_lti()
    return LinearQuadraticOCP(A, B, C, D, Q=W_Y, Qf=W_Y, horizon=(0.0, PAPER.N_p_s), N_u=N_u,
                              control=control, u_min=U_MIN - U0, u_max=U_MAX - U0)


def _active(sol, lq, tol=1e-9):
    lb = np.tile(lq.u_min, lq.n_controls).reshape(-1, lq.n_u)
    ub = np.tile(lq.u_max, lq.n_controls).reshape(-1, lq.n_u)
    return int(np.sum(np.isclose(sol.u, lb, atol=tol) | np.isclose(sol.u, ub, atol=tol)))


# --- QP path against IPOPT path ------------------------------------------------------------

# Cases: a moderate deviation (one bound active at the optimum) and two large ones (11 and 13
# of the 20 control values at a bound).
CASES = [
    (np.array([0.3, -0.2, 0.1, 0.4]), np.array([-0.5, 0.8])),
    (np.array([2.0, -1.0, 3.0, 1.5]), np.array([-1.0, -3.0])),
    (np.array([-4.0, 6.0, -2.0, 5.0]), np.array([2.0, 1.0])),
]


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
@pytest.mark.parametrize("control, M", [("constant", 20), ("linear", 80)])
def test_qp_and_ipopt_agree_on_the_paper_mpc_problem(control, M, solver):
    """Both paths solve the same problem to 1e-6 in every control value.

    The QP path is exact (matrix exponentials). The IPOPT path integrates states and cost with
    RK4, whose error falls as (h/M)^4; the cost's Hessian has eigenvalues down to 4e-5 (the
    last intervals barely move the outputs), which turns small cost errors into larger control
    errors. Measured: 4 RK4 steps per 1-s interval leave 1e-4 (constant) and 6e-2 (linear)
    in the controls, 20 and 80 steps leave at most 2e-7 and 4e-7, hence these M.
    """
    lq = paper_mpc_problem(control)
    qp = CondensedQP(lq, solver=solver)
    nlp = MultipleShootingSolver(lq.to_ocp(), M=M, ipopt_options={"tol": 1e-12})
    n_active = 0
    for x0, r in CASES:
        s_qp = qp.solve(x0, r)
        s_nlp = nlp.solve(x0, r)
        assert s_qp.success and s_nlp.success, (s_qp.status, s_nlp.status)
        np.testing.assert_allclose(s_nlp.u, s_qp.u, rtol=0, atol=1e-6)
        np.testing.assert_allclose(s_nlp.x, s_qp.x, rtol=0, atol=1e-6)
        assert abs(s_nlp.cost - s_qp.cost) <= 1e-6 * max(1.0, s_qp.cost)
        n_active += _active(s_qp, lq)
    assert n_active > 0, "the cases must include active input bounds"


def test_qp_solvers_agree_and_are_optimal():
    """OSQP (polished), DAQP and qpOASES give the same controls; the KKT residual is ~0."""
    lq = paper_mpc_problem()
    names = ("osqp", "daqp", "qpoases", "daqp-casadi")
    solvers = {name: CondensedQP(lq, solver=name) for name in names}
    rng = np.random.default_rng(0)
    for _ in range(20):
        x0, r = rng.normal(size=4) * 4, rng.normal(size=2) * 2
        sols = {name: s.solve(x0, r) for name, s in solvers.items()}
        for name, sol in sols.items():
            assert sol.success, (name, sol.status)
            g = solvers[name].Gx @ x0 + solvers[name].Gr @ r
            assert kkt_residual(solvers[name].H, g, solvers[name].lbU, solvers[name].ubU,
                                sol.u.ravel()) < 1e-10, name
        np.testing.assert_allclose(sols["daqp"].u, sols["osqp"].u, atol=1e-9)
        np.testing.assert_allclose(sols["qpoases"].u, sols["osqp"].u, atol=1e-9)
        np.testing.assert_allclose(sols["daqp-casadi"].u, sols["osqp"].u, atol=1e-9)


def test_qp_cost_and_prediction_match_simulation():
    """The condensed cost and predicted states equal a direct fine simulation of the problem."""
    lq = paper_mpc_problem()
    qp = CondensedQP(lq, solver="daqp")
    A, B, C, D = synthetic_lti()
    rng = np.random.default_rng(3)
    x0, r, U = rng.normal(size=4), rng.normal(size=2), rng.normal(size=(10, 2))
    X = qp.predict(x0, U)
    Ad = sla.expm(A)
    Bd = np.linalg.solve(A, (Ad - np.eye(4)) @ B)
    x, cost = x0, 0.0
    for j in range(10):
        # integral over the interval by adaptive quadrature of the exact state
        def e(s, x=x, u=U[j]):
            xs = sla.expm(A * s) @ x + np.linalg.solve(A, (sla.expm(A * s) - np.eye(4)) @ B) @ u
            z = C @ xs + D @ u - r
            return np.array([z @ W_Y @ z])

        cost += quad_vec(e, 0.0, 1.0, epsabs=1e-13, epsrel=1e-12)[0][0]
        x = Ad @ x + Bd @ U[j]
        np.testing.assert_allclose(X[j + 1], x, rtol=1e-11, atol=1e-12)
    zb = C @ x + D @ U[-1] - r
    cost += zb @ W_Y @ zb
    assert qp.cost(x0, r, U) == pytest.approx(cost, rel=1e-10)


# --- closed-form linear-quadratic answers ----------------------------------------------------


def _scalar_riccati_cost(a, b, q, rho, qf, T, x0):
    """Optimal cost of min qf x(T)^2 + int_0^T (q x^2 + rho u^2) dt, dx/dt = a x + b u.

    The Riccati equation -dP/dt = 2 a P + q - (b^2/rho) P^2, P(T) = qf, in backward time
    s = T - t has the closed-form solution below (roots P+- = (a +- beta)/k of k P^2 - 2 a P
    - q, k = b^2/rho, beta = sqrt(a^2 + k q)); the cost is P(0) x0^2.
    """
    k = b * b / rho
    beta = np.sqrt(a * a + k * q)
    p_plus, p_minus = (a + beta) / k, (a - beta) / k
    c = (qf - p_plus) / (qf - p_minus) * np.exp(-2 * beta * T)
    return (p_plus - c * p_minus) / (1 - c) * x0 ** 2


def test_closed_form_continuous_lq():
    """Unconstrained scalar LQ: the sampled optimum converges to the Riccati cost.

    Restricting u to piecewise-constant (linear) functions can only raise the cost, by
    O(h^2) (O(h^4)): halving h divides the excess by about 4 (16).
    """
    a, b, q, rho, qf, T, x0 = -0.5, 1.0, 2.0, 0.5, 3.0, 2.0, 1.5
    J_star = _scalar_riccati_cost(a, b, q, rho, qf, T, x0)

    def lq(N, control):
        return LinearQuadraticOCP(
            A=[[a]], B=[[b]], Cz=[[1.0], [0.0]], Dz=[[0.0], [1.0]],
            Q=np.diag([q, rho]), Qf=np.diag([qf, 0.0]), horizon=(0.0, T), N_u=N,
            control=control,
        )

    for control, order in (("constant", 2), ("linear", 4)):
        excess = []
        for N in (20, 40, 80):
            sol = CondensedQP(lq(N, control), solver="daqp").solve([x0], [0.0, 0.0])
            excess.append(sol.cost - J_star)
        assert all(e > 0 for e in excess), excess
        ratios = [excess[0] / excess[1], excess[1] / excess[2]]
        np.testing.assert_allclose(ratios, 2.0 ** order, rtol=0.05)
        assert excess[-1] < 1e-4 * J_star
    # the IPOPT path on the same fine problem
    sol = solve_nlp(lq(80, "constant").to_ocp(), xi=[x0], p=[0.0, 0.0], M=4)
    ref = CondensedQP(lq(80, "constant"), solver="daqp").solve([x0], [0.0, 0.0])
    assert sol.cost == pytest.approx(ref.cost, rel=1e-9)


def _discrete_weights(A, B, Q, h):
    """Exact weights of one interval with u held: int_0^h [x;u]' M(s)' Q M(s) [x;u] ds.

    Computed by adaptive quadrature of the matrix exponential, independently of Van Loan.
    """
    n = B.shape[0]

    def integrand(s):
        E = sla.expm(A * s)
        G = np.linalg.solve(A, (E - np.eye(n)) @ B)
        Mx = np.hstack([E, G])
        return Mx.T @ Q @ Mx

    W = quad_vec(integrand, 0.0, h, epsabs=1e-14, epsrel=1e-13)[0]
    return (W + W.T) / 2


def test_closed_form_sampled_data_lq():
    """Piecewise-constant controls on a 2-state problem against the backward Riccati recursion.

    With u held over each interval the problem is exactly a discrete-time LQ problem with
    cross terms: x+ = Ad x + Bd u, stage cost [x;u]' W [x;u] + (u' R u h), end x' Qf x.
    """
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.0]])
    Qx, R, Qf = np.diag([1.0, 0.5]), np.array([[0.2]]), np.diag([4.0, 1.0])
    T, N = 5.0, 10
    h = T / N
    Ad = sla.expm(A * h)
    Bd = np.linalg.solve(A, (Ad - np.eye(2)) @ B)
    Wx = _discrete_weights(A, B, Qx, h)
    Wxx, Wxu, Wuu = Wx[:2, :2], Wx[:2, 2:], Wx[2:, 2:] + R * h
    P = Qf.copy()
    gains = []
    for _ in range(N):
        S = Wuu + Bd.T @ P @ Bd
        L = Wxu.T + Bd.T @ P @ Ad
        K = np.linalg.solve(S, L)
        P = Wxx + Ad.T @ P @ Ad - L.T @ K
        gains.append(K)
    x0 = np.array([1.0, -0.5])
    J_star = x0 @ P @ x0
    u0_star = -gains[-1] @ x0

    lq = LinearQuadraticOCP(
        A=A, B=B, Cz=np.vstack([np.eye(2), np.zeros((1, 2))]), Dz=np.array([[0.0], [0.0], [1.0]]),
        Q=sla.block_diag(Qx, R), Qf=sla.block_diag(Qf, np.zeros((1, 1))), horizon=(0.0, T),
        N_u=N,
    )
    for solver in ("osqp", "daqp"):
        sol = CondensedQP(lq, solver=solver).solve(x0, np.zeros(3))
        assert sol.cost == pytest.approx(J_star, rel=1e-10)
        np.testing.assert_allclose(sol.u[0], u0_star, rtol=1e-8)
    # IPOPT path: RK4 with 40 steps per interval (h/M = 0.0125 s), error ~ (h/M)^4
    sol = solve_nlp(lq.to_ocp(), xi=x0, p=np.zeros(3), M=40, ipopt_options={"tol": 1e-12})
    assert sol.cost == pytest.approx(J_star, rel=1e-8)
    np.testing.assert_allclose(sol.u[0], u0_star, rtol=1e-6)


# --- bounds ----------------------------------------------------------------------------------


@pytest.mark.parametrize("solver", ["osqp", "daqp", "qpoases", "daqp-casadi"])
@pytest.mark.parametrize("control", ["constant", "linear"])
def test_qp_bounds_never_violated(solver, control):
    """Over many random states and references, large enough to saturate, no bound is crossed.

    Tolerance: 1e-9 of the bound's size. Polished OSQP, qpOASES and DAQP through its own package
    (CondensedQP puts its active entries on the bound) return active entries exactly at the
    bound; DAQP through CasADi may overshoot by rounding (6e-12 seen).
    """
    lq = paper_mpc_problem(control)
    qp = CondensedQP(lq, solver=solver)
    lb = np.tile(lq.u_min, lq.n_controls)
    ub = np.tile(lq.u_max, lq.n_controls)
    tol = 1e-9 * np.maximum(1.0, np.maximum(np.abs(lb), np.abs(ub)))
    rng = np.random.default_rng(5)
    n_active = 0
    for _ in range(100):
        x0 = rng.normal(size=4) * rng.choice([0.5, 5.0, 50.0])
        r = rng.normal(size=2) * rng.choice([0.5, 5.0])
        sol = qp.solve(x0, r)
        assert sol.success, sol.status
        U = sol.u.ravel()
        assert np.all(U >= lb - tol) and np.all(U <= ub + tol)
        n_active += _active(sol, lq)
    assert n_active > 100, "the random cases must saturate often"


def test_ipopt_bounds_never_violated():
    lq = paper_mpc_problem()
    nlp = MultipleShootingSolver(lq.to_ocp(), M=4)
    rng = np.random.default_rng(6)
    for _ in range(5):
        sol = nlp.solve(rng.normal(size=4) * 20, rng.normal(size=2) * 3)
        assert sol.success, sol.status
        assert np.all(sol.u >= lq.u_min) and np.all(sol.u <= lq.u_max)


def test_polish_recovers_exact_solution_and_rejects_wrong_guess():
    rng = np.random.default_rng(7)
    M = rng.normal(size=(6, 6))
    H = M @ M.T + 0.1 * np.eye(6)
    g = rng.normal(size=6) * 5
    lb, ub = -np.ones(6), np.ones(6)
    qp = ca.conic("q", "qpoases", {"h": ca.Sparsity.dense(6, 6), "a": ca.Sparsity(0, 6)},
                  {"printLevel": "none"})
    U_ref = np.array(qp(h=H, g=g, lbx=lb, ubx=ub)["x"]).ravel()
    U_pol, ok = polish_box_qp(H, g, lb, ub, U_ref + 1e-9 * rng.normal(size=6))
    assert ok
    np.testing.assert_allclose(U_pol, U_ref, atol=1e-12)
    _, ok = polish_box_qp(H, g, lb, ub, np.zeros(6))  # not near the optimum: check must fail
    assert not ok


# --- general problems with known answers ------------------------------------------------------


def _integrator(t, x, u, p):
    return u


def test_end_point_equality_and_inequality():
    # min int u^2, dx/dt = u, x(0) = 0: with x(1) = 1 the answer is u = 1 (cost 1); with
    # x(1) >= 2 it is u = 2 (cost 4)
    base = {"n_x": 1, "n_u": 1, "dynamics": _integrator, "horizon": (0.0, 1.0), "N_u": 5,
            "running_cost": lambda t, x, u, p: u ** 2}
    sol = solve_nlp(OCP(**base, end_eq=lambda xi, xb, ub, p: xb - 1.0), xi=[0.0])
    np.testing.assert_allclose(sol.u, 1.0, atol=1e-8)
    assert sol.cost == pytest.approx(1.0, abs=1e-8)
    sol = solve_nlp(OCP(**base, end_ineq=lambda xi, xb, ub, p: 2.0 - xb), xi=[0.0])
    np.testing.assert_allclose(sol.u, 2.0, atol=1e-6)
    assert sol.cost == pytest.approx(4.0, abs=1e-6)


def test_free_initial_state_with_bounds():
    # min (x(1) - 1)^2 + int u^2, dx/dt = u, xi free in [-1, 0.5]: xi = 0.5 and the constant
    # u = c minimising (0.5 + c - 1)^2 + c^2, c = 0.25, cost 0.125
    ocp = OCP(n_x=1, n_u=1, dynamics=_integrator, horizon=(0.0, 1.0), N_u=4,
              running_cost=lambda t, x, u, p: u ** 2,
              end_cost=lambda xi, xb, ub, p: (xb - 1.0) ** 2,
              initial_state="free", xi_min=[-1.0], xi_max=[0.5])
    sol = solve_nlp(ocp)
    assert sol.xi[0] == pytest.approx(0.5, abs=1e-8)
    np.testing.assert_allclose(sol.u, 0.25, atol=1e-7)
    assert sol.cost == pytest.approx(0.125, abs=1e-8)


def test_path_constraint_at_nodes():
    # min (x(1) - 1)^2 with dx/dt = u, |u| <= 10 and x(t_j) <= 0.5: x ends at 0.5, cost 0.25
    ocp = OCP(n_x=1, n_u=1, dynamics=_integrator, horizon=(0.0, 1.0), N_u=10,
              end_cost=lambda xi, xb, ub, p: (xb - 1.0) ** 2, u_min=-10, u_max=10,
              path_ineq=lambda t, x, u, p: x - 0.5)
    sol = solve_nlp(ocp, xi=[0.0])
    assert np.all(sol.x <= 0.5 + 1e-8)
    assert sol.cost == pytest.approx(0.25, abs=1e-7)


def test_nonlinear_dynamics_with_active_bound():
    # min x(b), dx/dt = x^2 + u, u in [-1, 1], x(0) = 0.5 on [0, 1]: u = -1 throughout and
    # x(t) = tanh(atanh(0.5) - t), so x(1) = tanh(atanh(0.5) - 1)
    ocp = OCP(n_x=1, n_u=1, dynamics=lambda t, x, u, p: x ** 2 + u, horizon=(0.0, 1.0),
              N_u=5, end_cost=lambda xi, xb, ub, p: xb, u_min=-1.0, u_max=1.0)
    sol = solve_nlp(ocp, xi=[0.5], M=20)
    np.testing.assert_allclose(sol.u, -1.0, atol=1e-7)
    assert sol.x[-1, 0] == pytest.approx(np.tanh(np.arctanh(0.5) - 1.0), abs=1e-9)
    assert np.all(sol.u >= -1.0)


def test_piecewise_linear_control_follows_a_ramp():
    # min int (u - t)^2 dt + (x(2) - 2)^2 with dx/dt = u, x(0) = 0: u(t) = t gives cost 0. It
    # is a piecewise-linear control, and RK4 integrates both the quadratic integrand of t
    # and the state exactly, so the discrete optimum is exactly u = t; piecewise-constant
    # controls cannot reach 0.
    def cost(t, x, u, p):
        return (u - t) ** 2

    def end(xi, xb, ub, p):
        return (xb - 2.0) ** 2

    ocp = OCP(n_x=1, n_u=1, dynamics=_integrator, horizon=(0.0, 2.0), N_u=4, control="linear",
              running_cost=cost, end_cost=end)
    sol = solve_nlp(ocp, xi=[0.0], M=4)
    np.testing.assert_allclose(sol.u[:, 0], sol.t, atol=1e-7)
    assert sol.cost < 1e-12
    np.testing.assert_allclose(sol.u_at(1.25), [1.25], atol=1e-7)
    np.testing.assert_allclose(sol.x[:, 0], sol.t ** 2 / 2, atol=1e-7)
    constant = solve_nlp(OCP(n_x=1, n_u=1, dynamics=_integrator, horizon=(0.0, 2.0), N_u=4,
                             running_cost=cost, end_cost=end), xi=[0.0], M=4)
    assert constant.cost > 1e-3


def test_time_varying_parameterised_dynamics():
    # dx/dt = p t (no control effect), so x(1) = x0 + p/2; the cost only checks the plumbing
    ocp = OCP(n_x=1, n_u=1, dynamics=lambda t, x, u, p: p[0] * t + 0 * u, horizon=(0.0, 1.0),
              N_u=2, running_cost=lambda t, x, u, p: u ** 2, n_p=1)
    sol = solve_nlp(ocp, xi=[1.0], p=[3.0])
    assert sol.x[-1, 0] == pytest.approx(2.5, abs=1e-12)


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"horizon": (1.0, 1.0)}, "horizon"),
        ({"N_u": 0}, "N_u"),
        ({"control": "cubic"}, "control"),
        ({"u_min": [0.0, 1.0]}, "u_min must have 1 entries"),
        ({"u_min": 1.0, "u_max": 0.0}, "exceeds"),
        ({"initial_state": "given"}, "initial_state"),
        ({"running_cost": None}, "running_cost"),
    ],
)
def test_bad_ocp(kwargs, match):
    base = {"n_x": 1, "n_u": 1, "dynamics": _integrator,
            "running_cost": lambda t, x, u, p: u ** 2}
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        OCP(**base)


def test_bad_lq_and_solve_arguments():
    A, B, C, D = synthetic_lti()
    with pytest.raises(ValueError, match="Q has shape"):
        LinearQuadraticOCP(A, B, C, D, Q=np.eye(3), Qf=W_Y)
    with pytest.raises(ValueError, match="positive semi-definite"):
        LinearQuadraticOCP(A, B, C, D, Q=-W_Y, Qf=W_Y)
    with pytest.raises(ValueError, match="solver must be one of"):
        CondensedQP(paper_mpc_problem(), solver="qrqp")
    qp = CondensedQP(paper_mpc_problem(), solver="daqp")
    with pytest.raises(ValueError, match="x0 must have 4 entries"):
        qp.solve(np.zeros(3), np.zeros(2))
    nlp = MultipleShootingSolver(paper_mpc_problem().to_ocp())
    with pytest.raises(ValueError, match="fixed initial state"):
        nlp.solve(None, np.zeros(2))


# --- the move weight R_du ------------------------------------------------------------------


def _explicit_move_optimum(lq, x0, r, u_prev, R):
    """The optimum of the paper's cost plus the moves, assembled term by term (a loop over the
    moves, not CondensedQP's difference matrices) and solved by IPOPT."""
    plain = CondensedQP(lq, solver="osqp")
    nc, m = lq.n_controls, lq.n_u
    U = ca.SX.sym("U", nc * m)
    g0 = plain.Gx @ x0 + plain.Gr @ r
    f = 0.5 * ca.mtimes([U.T, ca.DM(plain.H), U]) + ca.mtimes(ca.DM(g0).T, U)
    prev = ca.DM(u_prev)
    for j in range(nc):
        du = U[j * m:(j + 1) * m] - prev
        f += ca.mtimes([du.T, ca.DM(R), du])
        prev = U[j * m:(j + 1) * m]
    nlp = ca.nlpsol("moves", "ipopt", {"x": U, "f": f},
                    {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-12})
    res = nlp(lbx=np.tile(lq.u_min, nc), ubx=np.tile(lq.u_max, nc))
    return np.array(res["x"]).ravel().reshape(nc, m)


@pytest.mark.parametrize("x0, r", CASES)
def test_move_weight_against_an_explicit_formulation(x0, r):
    lq = paper_mpc_problem()
    R = np.diag([0.3, 0.05])
    u_prev = np.array([4.0, -2.0])
    want = _explicit_move_optimum(lq, x0, r, u_prev, R)
    for solver in ("daqp", "osqp"):
        sol = CondensedQP(lq, solver=solver, R_du=R).solve(x0, r, u_prev=u_prev)
        assert sol.success, sol.status
        # IPOPT's tolerance 1e-12 on a problem of this conditioning: agreement to 1e-6
        np.testing.assert_allclose(sol.u, want, atol=1e-6)
        # the reported cost includes the moves, computed independently here
        moves = np.diff(np.vstack([u_prev, sol.u]), axis=0)
        plain = CondensedQP(lq).cost(x0, r, sol.u)
        assert sol.cost == pytest.approx(plain + np.einsum("ij,jk,ik->", moves, R, moves),
                                         rel=1e-10)


def test_move_weight_zero_is_the_paper_cost_and_a_larger_one_moves_less():
    lq = paper_mpc_problem()
    x0, r = CASES[0]
    u_prev = np.zeros(2)
    paper = CondensedQP(lq).solve(x0, r)
    zero = CondensedQP(lq, R_du=[0.0, 0.0]).solve(x0, r, u_prev=u_prev)
    np.testing.assert_allclose(zero.u, paper.u, atol=1e-9)
    def total_move(w):
        u = CondensedQP(lq, R_du=[w, w]).solve(x0, r, u_prev=u_prev).u
        return np.abs(np.diff(np.vstack([u_prev, u]), axis=0)).sum()

    total = [total_move(w) for w in (0.0, 0.01, 0.1, 1.0)]
    assert all(np.diff(total) < 0), total
    with pytest.raises(ValueError, match="needs u_prev"):
        CondensedQP(lq, R_du=[0.1, 0.1]).solve(x0, r)
    with pytest.raises(ValueError, match="positive semidefinite"):
        CondensedQP(lq, R_du=[-1.0, 0.1])
