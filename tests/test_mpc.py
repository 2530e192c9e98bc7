"""The paper's RMPC with conditional integral, in closed loop on linear plants."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import synthetic_model

from refrig.control import load_default_model
from refrig.control.lti import LinearModel
from refrig.control.observer import zoh_discretize
from refrig.control.rmpc import RMPC, nominal_closed_loop, unconstrained_feedback
from refrig.plant.signals import U0, U_MAX, U_MIN, Y0
from refrig.published import PAPER_CONTROLLER as PAPER


def run_loop(ctrl, plant: LinearModel, n_steps, r_of_k, d_out_of_k=None, x0=None):
    """Closed loop on a linear plant sampled exactly (inputs held over 1 s).

    Returns the plant outputs, inputs and states per sample (k = 0 .. n_steps - 1).
    """
    Ad, Bd = zoh_discretize(plant.A, plant.B, 1.0)
    x = np.zeros(plant.n_states) if x0 is None else np.array(x0, dtype=float)
    ctrl.reset(plant.y_op + plant.C @ x, plant.u_op)
    ys, us, xs = [], [], []
    for k in range(n_steps):
        d = np.zeros(2) if d_out_of_k is None else d_out_of_k(k)
        y = plant.y_op + plant.C @ x + d
        u = ctrl.step(float(k), y, r_of_k(k))
        ys.append(y)
        us.append(u)
        xs.append(x)
        x = Ad @ x + Bd @ (u - plant.u_op)
    return np.array(ys), np.array(us), np.array(xs)


def test_defaults_are_the_papers():
    c = RMPC(model=synthetic_model())
    np.testing.assert_array_equal(c.lq.Q, np.diag(PAPER.W_y))
    np.testing.assert_array_equal(c.lq.Qf, np.diag(PAPER.W_y))
    assert c.lq.horizon == (0.0, PAPER.N_p_s) and c.N_u == 10 and c.control == "constant"
    np.testing.assert_array_equal(c.ci.K_I, PAPER.K_I)
    np.testing.assert_array_equal(c.ci.e_th, PAPER.e_th)
    np.testing.assert_array_equal(c.observer.poles, PAPER.observer_poles)
    np.testing.assert_array_equal(c.u_min, U_MIN)
    np.testing.assert_array_equal(c.u_max, U_MAX)
    assert c.name == "rmpc"


def test_tracks_reference_on_its_own_model():
    c = RMPC(model=synthetic_model())
    r_step = Y0 + np.array([-1.0, 0.5])
    ys, _, _ = run_loop(c, synthetic_model(), 200, lambda k: Y0 if k < 10 else r_step)
    np.testing.assert_allclose(ys[-1], r_step, atol=1e-8)
    assert c.n_failures == 0


def test_nominal_loop_matches_simulation_and_observer_choice():
    """The linear analysis of the loop equals the simulated loop; 'foh' is stable, 'zoh' is not.

    With a small initial state error nothing saturates, so the simulated (x, x̂) follows
    z_k = M^k z_0 exactly. On this model the paper's fast observer fed with held outputs
    ('zoh') destabilizes the loop, the interpolated one ('foh', the default) does not.
    """
    m = synthetic_model()
    c = RMPC(model=m, K_I=(0.0, 0.0))
    M = nominal_closed_loop(c)
    x0 = np.array([0.02, -0.01, 0.01, 0.03])
    _, us, xs = run_loop(c, m, 30, lambda k: Y0, x0=x0)
    x_hat = np.array([h.x_hat for h in c.history])
    z = np.hstack([xs, x_hat])
    z_pred = np.array([np.linalg.matrix_power(M, k) @ z[0] for k in range(30)])
    np.testing.assert_allclose(z, z_pred, atol=1e-12)
    K, _ = unconstrained_feedback(c)
    np.testing.assert_allclose(us - U0, x_hat @ K.T, atol=1e-10)
    radius = {
        form: max(abs(np.linalg.eigvals(nominal_closed_loop(
            RMPC(model=m, observer_discretization=form)))))
        for form in ("foh", "zoh", "predictor")
    }
    assert radius["foh"] < 1 and radius["predictor"] < 1
    assert radius["zoh"] > 1.2


def test_conditional_integral_removes_the_offset():
    """Plant gains 20 % above the model's and a constant output disturbance from t = 200 s.

    Without the integral the outputs settle off the reference (by 8e-4 and 3e-3 here); with
    the paper's conditional integral the error goes to zero (to rounding).
    """
    m = synthetic_model()
    plant = LinearModel(m.A, m.B * 1.2, m.C, m.D, m.u_op, m.y_op)
    r = Y0 + np.array([-0.5, 0.5])

    def disturbance(k):
        return np.array([0.5, -1.0]) if k >= 200 else np.zeros(2)

    def final_error(K_I):
        c = RMPC(model=m, K_I=K_I)
        ys, _, _ = run_loop(c, plant, 1200, lambda k: Y0 if k < 20 else r, disturbance)
        return np.abs(ys[-100:] - r).max(axis=0), c

    err_ci, c = final_error(PAPER.K_I)
    err_none, _ = final_error((0.0, 0.0))
    assert np.all(err_ci < 1e-9)
    assert np.all(err_none > 5e-4)
    # the large errors right after the reference step were left out of the sum
    included = np.array([h.ci_included for h in c.history])
    assert not included[20].any()
    assert included[-1].all()


def test_inputs_come_only_from_the_optimizer_and_stay_in_bounds():
    """Large reference steps saturate the inputs: they sit at the bounds, never beyond, and
    each applied input is exactly the first control the optimizer returned."""
    m = synthetic_model()
    c = RMPC(model=m)

    def r(k):
        return Y0 + (np.array([-6.0, 8.0]) if 10 <= k < 60 else np.array([5.0, -6.0]))

    _, us, _ = run_loop(c, m, 120, r)
    assert np.all(us >= U_MIN) and np.all(us <= U_MAX)
    at_bound = np.isclose(us, U_MIN, atol=1e-9) | np.isclose(us, U_MAX, atol=1e-9)
    assert at_bound.sum() > 20
    for h in c.history:
        np.testing.assert_array_equal(h.u, h.u_plan[0])
        assert np.all(h.u_plan >= U_MIN) and np.all(h.u_plan <= U_MAX)


def test_predicted_trajectory_is_recorded():
    m = synthetic_model()
    c = RMPC(model=m)
    run_loop(c, m, 15, lambda k: Y0 + [-0.5, 0.0])
    h = c.history[5]
    np.testing.assert_allclose(h.t_pred_s, 5.0 + np.linspace(0, 10, 11))
    assert h.y_pred.shape == (11, 2)
    # the first predicted output is the observer's estimate of y(t_k)
    np.testing.assert_allclose(h.y_pred[0], m.y_op + m.C @ h.x_hat, atol=1e-12)


def test_solver_failure_holds_the_input_and_is_counted():
    m = synthetic_model()
    c = RMPC(model=m)
    real_solve = c._solve
    calls = {"k": 0}

    def flaky(x0, r):
        k = calls["k"]
        calls["k"] += 1
        if k in (3, 4):
            raise RuntimeError("forced failure")
        sol = real_solve(x0, r)
        if k == 7:
            sol.success, sol.status = False, "forced: not converged"
        return sol

    c._solve = flaky
    _, us, _ = run_loop(c, m, 12, lambda k: Y0 + [-1.0, 0.5])
    assert c.n_failures == 3
    assert [t for t, _ in c.failures] == [3.0, 4.0, 7.0]
    assert "forced failure" in c.failures[0][1]
    np.testing.assert_array_equal(us[3], us[2])
    np.testing.assert_array_equal(us[4], us[2])
    np.testing.assert_array_equal(us[7], us[6])
    assert not np.allclose(us[8], us[7])  # back to the optimizer
    assert [h.success for h in c.history].count(False) == 3
    assert c.summary()["failures"] == 3 and c.summary()["steps"] == 12


def test_failure_on_the_first_step_holds_u0():
    c = RMPC(model=synthetic_model())
    c._solve = lambda x0, r: (_ for _ in ()).throw(ValueError("nan in problem"))
    c.reset(Y0, U0)
    np.testing.assert_array_equal(c.step(0.0, Y0, Y0 + 1.0), U0)
    assert c.n_failures == 1


def test_ipopt_path_gives_the_same_inputs():
    """The IPOPT path (RK4 with 20 steps per interval) agrees with the QP path to 1e-6 (the
    accuracy measured for this problem in tests/test_ocp.py)."""
    m = synthetic_model()
    r = lambda k: Y0 + np.array([-1.0, 1.0]) * (k >= 2)
    _, us_qp, _ = run_loop(RMPC(model=m), m, 8, r)
    _, us_ip, _ = run_loop(RMPC(model=m, solver="ipopt", rk4_steps=20), m, 8, r)
    np.testing.assert_allclose(us_ip, us_qp, atol=1e-6)


@pytest.mark.parametrize("qp_solver", ["osqp", "qpoases", "daqp-casadi"])
def test_other_qp_solvers_give_the_same_run(qp_solver):
    m = synthetic_model()
    r = lambda k: Y0 + np.array([-3.0, 4.0]) * (k >= 2)
    _, us_default, _ = run_loop(RMPC(model=m), m, 40, r)
    _, us_other, _ = run_loop(RMPC(model=m, qp_solver=qp_solver), m, 40, r)
    np.testing.assert_allclose(us_other, us_default, atol=1e-8)


def test_warm_started_daqp_is_exact_on_recorded_problems():
    """Every problem of a closed-loop run with saturation (the recorded estimate and r_MPC of
    each step), solved again cold by qpOASES, gives the warm-started DAQP answer to 1e-9, and
    DAQP's bounds are met exactly."""
    from refrig.control.ocp import CondensedQP

    m = synthetic_model()
    c = RMPC(model=m)
    assert c.qp_solver == "daqp"
    r = lambda k: Y0 + (np.array([-6.0, 8.0]) if 10 <= k < 60 else np.array([5.0, -6.0]))
    run_loop(c, m, 120, r)
    ref = CondensedQP(c.lq, solver="qpoases", warm_start=False)
    n_at_bound = 0
    for h in c.history:
        sol = ref.solve(h.x_hat, h.r_mpc - m.y_op)
        np.testing.assert_allclose(h.u_plan - m.u_op, sol.u, rtol=0, atol=1e-9)
        n_at_bound += int(np.sum((h.u_plan == U_MIN) | (h.u_plan == U_MAX)))
    assert n_at_bound > 100, "the run must exercise the bounds"


def test_linear_controls_run():
    m = synthetic_model()
    c = RMPC(model=m, control="linear", N_u=5)
    ys, us, _ = run_loop(c, m, 150, lambda k: Y0 + [-0.5, 0.5])
    assert c.n_failures == 0
    assert np.all(us >= U_MIN) and np.all(us <= U_MAX)
    np.testing.assert_allclose(ys[-1], Y0 + [-0.5, 0.5], atol=1e-6)
    assert c.history[-1].u_plan.shape == (6, 2)  # node values


def test_feedthrough_enters_the_predicted_outputs():
    # A model with D != 0 (the identification keeps D = 0, but the interface allows it): the
    # predicted output at each node includes D times the control in force there
    m = synthetic_model(D=np.array([[0.02, 0.0], [0.0, -0.03]]))
    c = RMPC(model=m)
    c.reset(Y0, U0)
    c.step(0.0, Y0, Y0 + [-1.0, 1.0])
    h = c.history[0]
    expected = m.y_op + m.C @ h.x_hat + m.D @ (h.u_plan[0] - m.u_op)
    np.testing.assert_allclose(h.y_pred[0], expected, atol=1e-12)
    np.testing.assert_allclose(h.y_pred[-1, :], m.y_op + m.C @ _node_state(c, h, 10)
                               + m.D @ (h.u_plan[-1] - m.u_op), atol=1e-10)


def _node_state(c, h, j):
    """The model state at node j of the plan, recomputed from the plan by the QP's predictor."""
    return c._qp.predict(h.x_hat, h.u_plan - c.model.u_op)[j]


def test_reference_preview_uses_the_next_sample():
    from refrig.benchmark.scenario import load_scenario

    sc = load_scenario("pid2018")
    R = sc.references()
    k_step = int(np.flatnonzero(np.any(np.diff(R, axis=0) != 0, axis=1))[0]) + 1
    m = synthetic_model()
    c = RMPC(model=m, K_I=(0.0, 0.0), reference_preview=True)
    c.reset(Y0, U0, sc)
    for k in range(k_step + 1):
        c.step(float(k), Y0, R[k])
    np.testing.assert_array_equal(c.history[k_step - 1].r_mpc, R[k_step])
    plain = RMPC(model=m, K_I=(0.0, 0.0))
    plain.reset(Y0, U0, sc)
    plain.step(0.0, Y0, R[k_step - 1])
    np.testing.assert_array_equal(plain.history[0].r_mpc, R[k_step - 1])


def test_default_model_missing_is_reported(monkeypatch, tmp_path):
    import refrig.paths

    monkeypatch.setattr(refrig.paths, "IDENTIFIED_MODEL_FILE",
                        tmp_path / "models" / "identified_4th_order.json")
    with pytest.raises(FileNotFoundError, match="identified_4th_order.json"):
        load_default_model()


def test_default_model_is_loaded_from_data(monkeypatch, tmp_path):
    import refrig.paths

    (tmp_path / "models").mkdir()
    synthetic_model().save(tmp_path / "models" / "identified_4th_order.json")
    monkeypatch.setattr(refrig.paths, "IDENTIFIED_MODEL_FILE",
                        tmp_path / "models" / "identified_4th_order.json")
    c = RMPC()
    np.testing.assert_array_equal(c.model.A, synthetic_model().A)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"W_y": (1.0, 2.0, 3.0)}, "W_y"),
        ({"W_end": np.diag([-1.0, 1.0])}, "W_end"),
        ({"N_p_s": 0.0}, "N_p_s"),
        ({"solver": "riots"}, "solver"),
        ({"qp_solver": "qrqp"}, "solver must be one of"),
        ({"u_min": np.array([50.0, 30.0]), "u_max": np.array([40.0, 50.0])}, "below u_max"),
        ({"observer_discretization": "tustin"}, "discretization"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RMPC(model=synthetic_model(), **kwargs)


def test_bad_calls():
    c = RMPC(model=synthetic_model())
    with pytest.raises(RuntimeError, match="before reset"):
        c.step(0.0, Y0, Y0)
    c.reset(Y0, U0)
    with pytest.raises(ValueError, match="y must be 2 finite numbers"):
        c.step(0.0, [np.nan, 1.0], Y0)
    with pytest.raises(ValueError, match="r must be 2 finite"):
        c.step(0.0, Y0, [1.0])
    with pytest.raises(ValueError, match="reference_preview needs the scenario"):
        RMPC(model=synthetic_model(), reference_preview=True).reset(Y0, U0)



def test_move_weight_zero_is_the_paper_controller_and_a_weight_moves_less():
    from refrig.benchmark.scenario import load_scenario

    scenario = load_scenario("pid2018")
    y = scenario.r0 + np.array([0.0, 1.0])  # superheat 1 K above its reference

    def first_moves(**kw):
        c = RMPC(keep_predictions=False, **kw)
        c.reset(scenario.r0, scenario.u0, scenario)
        return np.array([c.step(float(k), y, scenario.r0) for k in range(5)]) - scenario.u0

    paper = first_moves()
    np.testing.assert_allclose(first_moves(W_du=(0.0, 0.0)), paper, atol=1e-9)
    damped = first_moves(W_du=(1e-3, 1e-3))

    def travel(u):  # the summed size of the moves, from u0
        return np.abs(np.diff(np.vstack([np.zeros(2), u]), axis=0)).sum()

    assert travel(paper) > 1e-3  # the paper's controller does move within 5 samples
    assert travel(damped) < travel(paper)
    # the valve opens in both (to lower the superheat), the damped one less far
    assert paper[-1, 0] > damped[-1, 0] > 0
    with pytest.raises(ValueError, match="needs solver='qp'"):
        RMPC(W_du=(1e-3, 1e-3), solver="ipopt")
    with pytest.raises(ValueError, match="W_du must be"):
        RMPC(W_du=(1e-3, -1.0))
    with pytest.raises(ValueError, match="previous input too"):
        unconstrained_feedback(RMPC(W_du=(1e-3, 1e-3)))
