"""The nonlinear MPC: its interval map is the plant's own sample, its sensitivities are right,
and it tracks on a short scenario without solver failures. (Builds the compiled functions once:
about a minute of C compilation.)"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from refrig.benchmark.registry import make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.nmpc import NonlinearMPC, interval_functions, rk4_transition
from refrig.plant.equations import X_SCALE
from refrig.plant.model import default_plant

SHORT = Path(__file__).parent / "data" / "short_two_events.toml"


@pytest.fixture(scope="module")
def funcs():
    return interval_functions(default_plant())


@pytest.fixture(scope="module")
def point():
    plant = default_plant()
    ss = plant.steady_state()
    return plant, ss.x, ss.u + np.array([3.0, 2.0]), ss.d


def test_interval_is_the_plants_sample(funcs, point):
    plant, x, u, d = point
    x_next, _ = funcs["G"](x, u, d)
    expected = plant.step_state(x, u, d)
    # the same RK4 with the same steps; the right-hand side compiled twice, so equal to rounding
    np.testing.assert_allclose(np.asarray(x_next).ravel(), expected, rtol=1e-10,
                               atol=1e-10 * X_SCALE.min())


def _scaled_sensitivity_and_fd(funcs, x, u, d):
    _, S = funcs["G"](x, u, d)
    S = np.asarray(S)
    z = np.concatenate([x, u])
    scale = np.concatenate([X_SCALE, [1.0, 1.0]])
    fd = np.zeros_like(S)
    for j in range(z.size):
        h = 1e-6 * scale[j]
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        fp = np.asarray(funcs["G"](zp[:14], zp[14:], d)[0]).ravel()
        fm = np.asarray(funcs["G"](zm[:14], zm[14:], d)[0]).ravel()
        fd[:, j] = (fp - fm) / (2 * h)
    # in scaled units (states by their scales)
    return S * scale[None, :] / X_SCALE[:, None], fd * scale[None, :] / X_SCALE[:, None]


def test_sensitivities_match_finite_differences(funcs, point):
    plant, x, u, d = point
    # at rest over the sample (the steady state's own inputs) the Jacobian is the same at every
    # point of it, so the per-part Jacobians give the exact sensitivity: central differences'
    # error ~1e-6
    Ss, fds = _scaled_sensitivity_and_fd(funcs, x, plant.steady_state().u, d)
    np.testing.assert_allclose(Ss, fds, rtol=0, atol=1e-5 * max(1.0, np.abs(Ss).max()))
    # after a step of the inputs (3 %, 2 Hz) the state moves fast within the sample and the
    # Jacobian with it: two Jacobians per sample are second order in the sample, measured at
    # 0.65 % of the largest entry here; 1 % bounds it
    Ss, fds = _scaled_sensitivity_and_fd(funcs, x, u, d)
    err = np.abs(Ss - fds).max() / np.abs(Ss).max()
    assert 1e-4 < err < 1e-2  # approximate, and not exact by a mistake of the test
    # the output map and its Jacobian
    YJ = np.asarray(funcs["Y"](x))
    np.testing.assert_allclose(YJ[:, 0], plant.outputs(x), rtol=1e-12)


def test_rk4_transition_is_rk4_on_the_linear_system():
    rng = np.random.default_rng(3)
    n, m, h, steps = 4, 2, 0.1, 6
    parts = [rng.normal(size=(n, n + m)) for _ in range(2)]
    # RK4 on dx/dt = Jx x + Ju u, one step at a time, for each column of [I; 0] and [0; I]
    Z = np.eye(n + m)
    for J in parts:
        Ja = np.vstack([J, np.zeros((m, n + m))])
        for _ in range(steps):
            k1 = Ja @ Z
            k2 = Ja @ (Z + h / 2 * k1)
            k3 = Ja @ (Z + h / 2 * k2)
            k4 = Ja @ (Z + h * k3)
            Z = Z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    expected = Z[:n]
    stacked = np.stack([np.stack(parts)] * 3)  # (3, parts, n, n + m): a stack at once
    np.testing.assert_allclose(rk4_transition(stacked, h, steps), np.stack([expected] * 3),
                               rtol=1e-12, atol=1e-12)
    casadi = np.asarray(rk4_transition([ca.DM(J) for J in parts], h, steps))
    np.testing.assert_allclose(casadi, expected, rtol=1e-12, atol=1e-12)


def test_needs_the_scenario():
    c = NonlinearMPC()
    with pytest.raises(ValueError, match="scenario"):
        c.reset(np.zeros(2), np.array([48.79, 36.45]), None)
    with pytest.raises(ValueError, match="multiple of Ts"):
        NonlinearMPC(N_p_s=2.5)


def test_tracks_a_short_scenario():
    scenario = load_scenario(SHORT)
    c = make_controller("nmpc")
    run = run_closed_loop(c, scenario).data
    s = c.summary()
    assert s["failures"] == 0 and s["steps"] == len(run)
    # model-exact, disturbances measured: both references held at the end of each segment
    for t_end in (49.0, 149.0, 300.0):
        tail = run[(run["t"] > t_end - 10) & (run["t"] <= t_end)]
        assert abs((tail["r1"] - tail["y1"]).mean()) < 0.01
        assert abs((tail["r2"] - tail["y2"]).mean()) < 0.01


# --- the offset-free form (nmpc-of): output-bias states in the EKF ---------------------------

VARIANT = Path(__file__).parents[1] / "data" / "generated" / "plants" / "variant-0101.toml"


def test_offset_free_options_are_checked():
    with pytest.raises(ValueError, match="sigma_dy"):
        NonlinearMPC(sigma_dy=(-0.01, 0.01))
    with pytest.raises(ValueError, match="both 0"):
        NonlinearMPC(sigma_dy=(0.0, 0.01))
    assert make_controller("nmpc-of").name == "nmpc-of"


def test_offset_free_start_explains_the_initial_offset_by_the_bias():
    """At reset the bias is y0 - h(x_ss): a measured start that the nominal equations do not
    reach at u0 (a mismatched plant) gives no innovation and, with r = y0, no move."""
    scenario = load_scenario(SHORT)
    plant = default_plant()
    u0 = np.asarray(scenario.u0, dtype=float)
    y_nominal = plant.outputs(plant.steady_state(u0, scenario.disturbances()[0]).x)
    y0 = y_nominal + np.array([0.4, -0.8])  # a plant 0.4 °C warmer, 0.8 K less superheat
    c = make_controller("nmpc-of")
    c.reset(y0, u0, scenario)
    u = c.step(0.0, y0, y0)
    # the bias takes the whole offset, so the states stay at the steady state and the plan is
    # to hold u0; 1e-3 % and 1e-3 Hz are far below one sample's move on an offset of 0.4 °C
    np.testing.assert_allclose(u, u0, atol=1e-3)
    plain = make_controller("nmpc", sigma_dy=(0.0, 0.0), ekf_r=(0.01, 0.01))
    plain.reset(y0, u0, scenario)
    assert np.abs(plain.step(0.0, y0, y0) - u0).max() > 0.05


def test_nmpc_and_nmpc_of_are_one_controller_whose_defaults_are_offset_free():
    assert make_controller("nmpc").sigma_dy == make_controller("nmpc-of").sigma_dy != (0, 0)


def test_the_two_forms_make_the_same_clean_run_on_the_nominal_plant():
    """Clean, on the plant of its own equations, the EKF's innovations are exactly 0: the bias
    states and the measurement noise they are designed for change nothing, to the last bit."""
    scenario = load_scenario(SHORT)
    runs = [run_closed_loop(c, scenario).data for c in
            (make_controller("nmpc"),
             make_controller("nmpc", sigma_dy=(0.0, 0.0), ekf_r=(0.01, 0.01)))]
    np.testing.assert_array_equal(runs[0][["u1", "u2", "y1", "y2"]].to_numpy(),
                                  runs[1][["u1", "u2", "y1", "y2"]].to_numpy())


def test_under_noise_the_two_forms_differ():
    scenario = load_scenario(SHORT)
    runs = [run_closed_loop(c, scenario, noise_std=(0.05, 0.1), seed=3).data for c in
            (make_controller("nmpc"),
             make_controller("nmpc", sigma_dy=(0.0, 0.0), ekf_r=(0.01, 0.01)))]
    assert not np.array_equal(runs[0]["u2"].to_numpy(), runs[1]["u2"].to_numpy())


def test_offset_free_tracks_on_a_mismatched_plant():
    """On a plant variant (the training set's first), the measured outputs reach the references
    at the end of each segment: the bias closes the gap the model error leaves."""
    from refrig.benchmark.sweeps import RunSpec, run_many

    spec = RunSpec.make("nmpc-of", scenario=SHORT, plant_params=VARIANT)
    (out,) = run_many([spec], cache=False, progress=False)
    assert out.ok, out.error
    run = out.data
    assert out.stats["failures"] == 0
    for t_end in (49.0, 149.0, 300.0):
        tail = run[(run["t"] > t_end - 10) & (run["t"] <= t_end)]
        # the bias is a random walk of 0.01 °C and 0.02 K per sample, so after the ~50-s
        # segments its residual error is a few hundredths; 0.05 is twice what was measured
        assert abs((tail["r1"] - tail["y1"]).mean()) < 0.05, t_end
        assert abs((tail["r2"] - tail["y2"]).mean()) < 0.05, t_end


def test_closed_loop_step_times_counts_every_step():
    from refrig.report.performance import closed_loop_step_times

    res = closed_loop_step_times("nmpc", scenario=str(SHORT), repeat=2)
    steps = len(load_scenario(SHORT).references())
    assert len(res["runs"]) == 2 and all(r["steps"] == steps for r in res["runs"])
    assert res["failures"] == 0 and res["solver"] == "rti/daqp"
    assert 0 < res["solver_median_ms"] < res["median_ms"] <= res["worst_ms"]
    assert 0 < res["cpu_median_ms"]
