"""Offset-free MPC: augmented model and its detectability, Kalman gain, target problem, loop."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from fakes import synthetic_model
from test_mpc import run_loop

from refrig.benchmark.registry import make_controller
from refrig.control.lti import LinearModel, zoh_discretize
from refrig.control.ofmpc import (
    OffsetFreeMPC,
    augment,
    kalman_gain,
    solve_box_qp,
    steady_state_target,
)
from refrig.plant.signals import U0, U_MAX, U_MIN, Y0


def test_input_disturbance_augmentation():
    m = synthetic_model()
    aug = augment(m, "input", Ts_s=1.0)
    n = m.n_states
    np.testing.assert_array_equal(aug.Bd, m.B)
    np.testing.assert_array_equal(aug.Cd, np.zeros((2, 2)))
    np.testing.assert_array_equal(aug.A_aug[:n, n:], m.B)
    np.testing.assert_array_equal(aug.A_aug[n:], np.zeros((2, n + 2)))
    assert aug.detectability_rank == n + 2
    # sampled: the disturbance block is the ZOH input matrix, the disturbance stays constant
    Ad, Bd = zoh_discretize(m.A, m.B, 1.0)
    np.testing.assert_allclose(aug.Ad_aug[:n, :n], Ad, atol=1e-13)
    np.testing.assert_allclose(aug.Ad_aug[:n, n:], Bd, atol=1e-13)
    np.testing.assert_allclose(aug.Ad_aug[n:, n:], np.eye(2), atol=1e-15)
    np.testing.assert_allclose(aug.Bd_aug[:n], Bd, atol=1e-13)
    np.testing.assert_array_equal(aug.Bd_aug[n:], np.zeros((2, 2)))
    # steady state: an input disturbance acts like the input
    G, Gd = aug.steady_state_gains()
    np.testing.assert_allclose(Gd, G, atol=1e-14)
    np.testing.assert_allclose(G, m.dc_gain(), atol=1e-12)


def test_output_disturbance_augmentation():
    m = synthetic_model()
    aug = augment(m, "output")
    n = m.n_states
    np.testing.assert_array_equal(aug.Bd, np.zeros((n, 2)))
    np.testing.assert_array_equal(aug.C_aug[:, n:], np.eye(2))
    _, Gd = aug.steady_state_gains()
    np.testing.assert_array_equal(Gd, np.eye(2))


def test_identified_model_is_detectable_both_ways():
    m = OffsetFreeMPC().model
    for kind in ("input", "output"):
        assert augment(m, kind).detectability_rank == m.n_states + 2


def test_undetectable_models_are_refused():
    m = synthetic_model()
    # an input disturbance model needs a non-singular steady-state gain: make its rows equal
    C = m.C.copy()
    G = m.dc_gain()
    # choose C2 so that the second row of the gain is twice the first: C2 = 2 C1 (D = 0)
    C[1] = 2 * C[0]
    singular = LinearModel(m.A, m.B, C, m.D, u_op=U0, y_op=Y0)
    assert abs(np.linalg.det(singular.dc_gain())) < 1e-12 < abs(np.linalg.det(G))
    with pytest.raises(ValueError, match="input disturbance model is not detectable"):
        augment(singular, "input")
    # an output disturbance model cannot be told from an integrator of the model
    A = m.A.copy()
    A[0] = 0.0
    integrating = LinearModel(A, m.B, m.C, m.D, u_op=U0, y_op=Y0)
    with pytest.raises(ValueError, match="output disturbance model is not detectable"):
        augment(integrating, "output")
    with pytest.raises(ValueError, match="disturbance kind"):
        augment(m, "state")


def test_kalman_filter_error_is_stable():
    aug = augment(synthetic_model(), "input")
    L = kalman_gain(aug, (0.01, 0.01), 1e-4, (0.05, 0.05))
    # filter form: the prediction error obeys e+ = Ad (I - L C) e
    E = aug.Ad_aug @ (np.eye(aug.n_states) - L @ aug.C_aug)
    assert np.abs(np.linalg.eigvals(E)).max() < 1 - 1e-6
    with pytest.raises(ValueError, match="sigma_d"):
        kalman_gain(aug, (0.01, 0.01), 1e-4, (0.0, 0.05))


def _riccati_iteration_gain(aug, sigma_y, sigma_x, sigma_d, steps=5000):
    """The filter's gain from the Riccati recursion run to its fixed point (an independent
    solution: no Schur form)."""
    A, C = aug.Ad_aug, aug.C_aug
    n = A.shape[0]
    Q = np.diag(np.concatenate([np.full(n - len(sigma_d), sigma_x), sigma_d]) ** 2)
    R = np.diag(np.asarray(sigma_y) ** 2)
    P = Q.copy()
    for _ in range(steps):
        K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        P = A @ (P - K @ C @ P) @ A.T + Q
        P = 0.5 * (P + P.T)
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + R)


def test_kalman_gain_where_the_covariances_span_eight_decades():
    # the identified model, a measurement σ of 1.2e-5 °C and 3.1e-5 K (an adaptive filter's
    # floor on a clean bench) and random walks of 0.3 % and 0.02 Hz: SciPy 1.17's Schur
    # reordering fails on this equation (a search's trial stopped on it); the gain must
    # still be the filter's, as the Riccati recursion gives it (5000 steps: the slowest error
    # mode, 0.974 per sample, has decayed by 1e-57)
    aug = make_controller("ofmpc-adaptive").aug
    sigma_y, sigma_d = 2.0 ** (np.array([-65, -60]) / 4), np.array([0.3, 0.02])
    L = kalman_gain(aug, sigma_y, 1e-4, sigma_d)
    np.testing.assert_allclose(L, _riccati_iteration_gain(aug, sigma_y, 1e-4, sigma_d),
                               rtol=0, atol=1e-9 * np.abs(L).max())
    E = aug.Ad_aug @ (np.eye(aug.n_states) - L @ aug.C_aug)
    assert np.abs(np.linalg.eigvals(E)).max() < 1 - 1e-6


def test_kalman_gain_when_the_direct_solve_fails_is_the_direct_gain(monkeypatch):
    # the fallback (the equation in scaled states and outputs) on a case both forms solve:
    # the same gain to rounding
    from refrig.control import ofmpc

    aug = make_controller("ofmpc-adaptive").aug
    direct = kalman_gain(aug, (0.05, 0.1), 1e-4, (0.07, 0.09))
    solve = ofmpc.sla.solve_discrete_are
    calls = []

    def fail_once(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise ValueError("Reordering of (A, B) failed")
        return solve(*args, **kwargs)

    monkeypatch.setattr(ofmpc.sla, "solve_discrete_are", fail_once)
    fallback = kalman_gain(aug, (0.05, 0.1), 1e-4, (0.07, 0.09))
    assert len(calls) == 2
    np.testing.assert_allclose(fallback, direct, rtol=1e-9, atol=1e-12 * np.abs(direct).max())


def _brute_force_box_qp(H, g, lb, ub, n_grid=401):
    grids = [np.linspace(lo, hi, n_grid) for lo, hi in zip(lb, ub)]
    U = np.array(list(itertools.product(*grids)))
    cost = 0.5 * np.einsum("ij,jk,ik->i", U, H, U) + U @ g
    return U[np.argmin(cost)], cost.min()


def test_box_qp_is_exact():
    rng = np.random.default_rng(3)
    for _ in range(30):
        Mh = rng.normal(size=(2, 2))
        H = Mh @ Mh.T + 0.1 * np.eye(2)
        g = rng.normal(size=2) * 3
        lb, ub = -rng.uniform(0.2, 1.5, 2), rng.uniform(0.2, 1.5, 2)
        u = solve_box_qp(H, g, lb, ub)
        # KKT: projected gradient is zero
        grad = H @ u + g
        np.testing.assert_allclose(u, np.clip(u - grad, lb, ub), atol=1e-12)
        # and no grid point does better (grid spacing bounds the brute force's own error)
        _, best = _brute_force_box_qp(H, g, lb, ub)
        assert 0.5 * u @ H @ u + g @ u <= best + 1e-12


def test_box_qp_bad_input():
    with pytest.raises(ValueError, match="positive definite"):
        solve_box_qp(np.diag([1.0, 0.0]), [0, 0], [-1, -1], [1, 1])
    with pytest.raises(ValueError, match="exceeds"):
        solve_box_qp(np.eye(2), [0, 0], [1, -1], [0, 1])


def test_target_reachable_is_exact():
    m = synthetic_model()
    aug = augment(m, "input")
    d = np.array([0.5, -0.3])
    r = np.array([0.2, -0.1])
    t = steady_state_target(aug, d, r, U_MIN - U0, U_MAX - U0, np.diag([1.0, 1e4]))
    assert t["reachable"]
    np.testing.assert_allclose(t["y_s"], r, atol=1e-12)
    # (x_s, u_s) is a steady state of the augmented model and gives y_s
    np.testing.assert_allclose(m.A @ t["x_s"] + m.B @ t["u_s"] + aug.Bd @ d, 0, atol=1e-12)
    np.testing.assert_allclose(m.C @ t["x_s"] + aug.Cd @ d, t["y_s"], atol=1e-12)


def test_target_unreachable_keeps_the_priority_output():
    m = synthetic_model()
    aug = augment(m, "input")
    G, _ = aug.steady_state_gains()
    du_min, du_max = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    # output 2 can be held inside the box (at u = (0.5, 0.5), for one), output 1 cannot with it
    u_in = np.array([0.5, 0.5])
    r = G @ u_in + np.array([10.0, 0.0])
    W = np.diag([1.0, 1e4])
    t = steady_state_target(aug, np.zeros(2), r, du_min, du_max, W)
    assert not t["reachable"]
    assert np.any(np.isclose(t["u_s"], du_min) | np.isclose(t["u_s"], du_max))
    # the weighted problem's own optimality (KKT of the box QP)
    H, g = 2 * G.T @ W @ G, -2 * G.T @ W @ r
    np.testing.assert_allclose(t["u_s"], np.clip(t["u_s"] - (H @ t["u_s"] + g), du_min, du_max),
                               atol=1e-9)
    # output 2 (weight 1e4) is held, to the weights' ratio, and output 1 gives way
    assert abs(t["y_s"][1] - r[1]) < 1e-3 * abs(t["y_s"][0] - r[0])
    assert abs(t["y_s"][0] - r[0]) > 1.0


@pytest.mark.parametrize("kind", ["input", "output"])
def test_offset_free_on_a_mismatched_plant(kind):
    # the controller's model is the synthetic one; the plant has 30 % more gain and an output
    # disturbance: the conditional-integral-free MPC still ends with no offset
    model = synthetic_model()
    plant = LinearModel(model.A, 1.3 * model.B, model.C, model.D, u_op=U0, y_op=Y0)
    ctrl = OffsetFreeMPC(model=model, disturbance=kind)
    r_step = Y0 + np.array([-0.5, 0.4])
    ys, us, _ = run_loop(ctrl, plant, 900, lambda k: Y0 if k < 10 else r_step,
                         d_out_of_k=lambda k: np.array([0.1, -0.2]) if k > 400 else np.zeros(2))
    np.testing.assert_allclose(ys[-10:].mean(axis=0), r_step, atol=1e-4)
    assert ctrl.n_failures == 0
    assert np.all(us >= U_MIN - 1e-9) and np.all(us <= U_MAX + 1e-9)


def test_registered_and_reset_needed():
    c = make_controller("ofmpc")
    assert isinstance(c, OffsetFreeMPC) and c.name == "ofmpc" and c.disturbance == "input"
    with pytest.raises(RuntimeError, match="before reset"):
        c.step(0.0, Y0, Y0)


def test_solver_failure_holds_the_last_input():
    ctrl = OffsetFreeMPC(model=synthetic_model())
    ctrl.reset(Y0, U0)

    def broken(*args, **kwargs):
        raise RuntimeError("solver broke")

    ctrl._qp.solve = broken
    u = ctrl.step(0.0, Y0 + 0.1, Y0)
    np.testing.assert_array_equal(u, U0)
    assert ctrl.n_failures == 1 and ctrl.summary()["failures"] == 1


def test_no_conditional_integral_by_default_and_at_zero_gain():
    # ofmpc and ofmpc-adaptive have none; K_I = (0, 0) is ofmpc without it, to the last bit
    assert make_controller("ofmpc")._ci is None
    assert make_controller("ofmpc-adaptive")._ci is None
    model = synthetic_model()
    plant = LinearModel(model.A, 1.3 * model.B, model.C, model.D, u_op=U0, y_op=Y0)
    r_step = Y0 + np.array([-0.5, 0.4])
    runs = [run_loop(OffsetFreeMPC(model=model, **kw), plant, 200,
                     lambda k: Y0 if k < 10 else r_step)
            for kw in ({}, {"K_I": (0.0, 0.0), "e_th": (0.2, 1.0), "ci_filter_s": 5.0})]
    for a, b in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(a, b)


def test_conditional_integral_moves_the_target_by_the_papers_sum():
    # fed a given output sequence (no loop), the target the MPC tracks is, while reachable,
    # r + K_I * (the sum of the errors below e_th so far), output by output
    model = synthetic_model()
    K_I, e_th = np.array([0.05, 0.2]), np.array([0.2, 0.5])
    ctrl = OffsetFreeMPC(model=model, K_I=tuple(K_I), e_th=tuple(e_th))
    ctrl.reset(Y0, U0)
    rng = np.random.default_rng(3)
    r = Y0 + np.array([-0.1, 0.2])
    total = np.zeros(2)
    for k in range(40):
        y = r + rng.normal(0.0, [0.15, 0.4])
        e = r - y
        total += np.where(np.abs(e) < e_th, e, 0.0)
        ctrl.step(float(k), y, r)
        np.testing.assert_allclose(ctrl.history[-1].r_mpc, r + K_I * total, rtol=0,
                                   atol=1e-9)
    # some samples of each output were summed and some left out
    assert 0 < np.abs(total).sum()


def test_conditional_integral_keeps_the_loop_offset_free():
    # the sum decays once the output settles: still no offset on the mismatched plant
    model = synthetic_model()
    plant = LinearModel(model.A, 1.3 * model.B, model.C, model.D, u_op=U0, y_op=Y0)
    ctrl = OffsetFreeMPC(model=model, K_I=(0.05, 0.1), e_th=(0.2, 1.0), ci_filter_s=5.0)
    r_step = Y0 + np.array([-0.5, 0.4])
    ys, us, _ = run_loop(ctrl, plant, 1500, lambda k: Y0 if k < 10 else r_step,
                         d_out_of_k=lambda k: np.array([0.1, -0.2]) if k > 400 else np.zeros(2))
    np.testing.assert_allclose(ys[-10:].mean(axis=0), r_step, atol=1e-4)
    np.testing.assert_allclose(ctrl.history[-1].r_mpc, r_step, atol=1e-4)
    assert ctrl.n_failures == 0
    assert np.all(us >= U_MIN - 1e-9) and np.all(us <= U_MAX + 1e-9)


def test_ofmpc_adaptive_ci_is_registered_with_its_search(tmp_path):
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import ParamsFileError, read_params
    from refrig.tuning.space import space_dimensions

    c = make_controller("ofmpc-adaptive-ci")
    assert c.name == "ofmpc-adaptive-ci" and c.noise_window == 60 and c._ci is not None
    names = [d.name for d in space_dimensions("ofmpc-adaptive-ci")]
    adaptive = [d.name for d in space_dimensions("ofmpc-adaptive")]
    assert names == adaptive + ["K_I_1", "K_I_2", "e_th_1", "e_th_2", "ci_filter_s"]
    path = tmp_path / "bad.toml"
    path.write_text('controller = "ofmpc-adaptive-ci"\n[params]\nK_I = [-1.0, 0.1]\n')
    with pytest.raises(ParamsFileError, match=r"params.K_I = .*each in \[0, 1000\]"):
        read_params(path, "ofmpc-adaptive-ci", controller_options("ofmpc-adaptive-ci"))
    with pytest.raises(ValueError, match="K_I must be 2 finite gains >= 0"):
        OffsetFreeMPC(model=synthetic_model(), K_I=(0.1,))
    with pytest.raises(ValueError, match="filter_s"):
        OffsetFreeMPC(model=synthetic_model(), K_I=(0.1, 0.1), ci_filter_s=-1.0)
