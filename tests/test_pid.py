"""Discrete PID, SIMC rules, FOPDT fits and the C1/C2 structures, on the fake linear plant."""

import math

import control
import numpy as np
import pytest
from fakes import DELAY_FAKE, K_FAKE, TAU_FAKE, FakeFOPDTPlant, fake_simc_gains

from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import Scenario
from refrig.control.pid import (
    DecentralizedPID,
    MultivariablePID,
    PIDGains,
    PIDLoop,
    PIDMatrixController,
    pairing_matrix,
    simc_pi,
    simc_pid,
    static_decoupler,
)
from refrig.identification.fopdt import FOPDT, fit_fopdt
from refrig.plant.signals import D0, U0, Y0

INITIAL = {"r1": Y0[0], "r2": Y0[1], "Av_pct": U0[0], "N_Hz": U0[1],
           "Tsec_evap_in_C": D0[0], "msec_evap_kg_s": D0[1], "Tsec_cond_in_C": D0[2],
           "msec_cond_kg_s": D0[3]}


def steps_scenario(events, duration_s=600.0):
    return Scenario.from_mapping(
        {"name": "steps", "duration_s": duration_s, "Ts_s": 1.0, "initial": INITIAL,
         "events": [{"t_s": t, "signal": s, "value": v} for t, s, v in events]}
    )


# --- SIMC -----------------------------------------------------------------------------------


@pytest.mark.parametrize("K, tau, theta", [(2.0, 30.0, 2.0), (-0.4, 15.0, 1.5), (0.6, 100, 20)])
def test_simc_pi_tight_closed_form(K, tau, theta):
    # The paper-independent closed form of SIMC with tau_c = theta: Kc = tau/(2 K theta),
    # tau_I = min(tau, 8 theta).
    g = simc_pi(K, tau, theta)
    assert g.Kc == pytest.approx(tau / (2 * K * theta), rel=1e-14)
    assert g.Ti_s == pytest.approx(min(tau, 8 * theta), rel=1e-14)
    assert g.Td_s == 0.0


def test_simc_pi_general_tau_c():
    g = simc_pi(0.5, 40.0, 2.0, tau_c_s=6.0)
    assert g.Kc == pytest.approx(40.0 / (0.5 * 8.0))
    assert g.Ti_s == pytest.approx(min(40.0, 32.0))
    with pytest.raises(ValueError):
        simc_pi(0.0, 40.0, 2.0)
    with pytest.raises(ValueError):
        simc_pi(1.0, 40.0, 0.0)  # tau_c = theta = 0: infinite gain


def test_simc_pid_ideal_equals_series_form():
    K, tau1, tau2, theta = 1.5, 50.0, 8.0, 3.0
    ideal = simc_pid(K, tau1, tau2, theta)
    series = simc_pi(K, tau1, theta)
    s = control.tf("s")
    c_series = series.Kc * (1 + 1 / (series.Ti_s * s)) * (tau2 * s + 1)
    c_ideal = ideal.Kc * (1 + 1 / (ideal.Ti_s * s) + ideal.Td_s * s)
    for w in (1e-3, 0.05, 1.0, 20.0):
        assert complex(c_ideal(1j * w)) == pytest.approx(complex(c_series(1j * w)), rel=1e-12)


def test_pid_gains_checks():
    with pytest.raises(ValueError, match="Ti_s"):
        PIDGains(Kc=1.0, Ti_s=0.0)
    with pytest.raises(ValueError, match="Kc"):
        PIDGains(Kc=math.nan)
    assert PIDGains(Kc=1.0, Ti_s=10.0).tracking_time_s == 10.0
    assert PIDGains(Kc=1.0, Ti_s=16.0, Td_s=4.0).tracking_time_s == 8.0


# --- the discrete loop against python-control ---------------------------------------------------


def test_pid_loop_matches_transfer_function():
    # With r = 0 and no saturation the loop is the LTI filter from e = -y to v:
    # C(z) = Kc + Kc Ts/Ti / (z - 1) + Kc Td/(Tf + Ts) (z - 1)/(z - ad), ad = Tf/(Tf + Ts).
    g = PIDGains(Kc=1.7, Ti_s=12.0, Td_s=3.0, N_d=5.0)
    Ts = 0.5
    Tf = g.Td_s / g.N_d
    ad = Tf / (Tf + Ts)
    z = control.tf([1, 0], [1], dt=Ts)
    C = g.Kc + g.Kc * Ts / g.Ti_s / (z - 1) + g.Kc * g.Td_s / (Tf + Ts) * (z - 1) / (z - ad)
    rng = np.random.default_rng(0)
    e = rng.normal(size=200)
    e[0] = 0.0  # the loop starts at rest: e(-1) = e(0) = 0 as for the transfer function
    t = np.arange(200) * Ts
    expected = control.forced_response(C, T=t, U=e).outputs
    loop = PIDLoop(g, Ts)
    loop.reset(0.0)
    v = []
    for ek in e:
        v.append(loop.output(0.0, -ek))
        loop.update(v[-1])
    np.testing.assert_allclose(v, expected, rtol=1e-10, atol=1e-12)


def test_back_calculation_term():
    g = PIDGains(Kc=2.0, Ti_s=10.0, Tt_s=5.0)
    loop = PIDLoop(g, 1.0)
    loop.reset(0.0)
    v = loop.output(1.0, 0.0)  # e = 1: v = P = 2
    assert v == 2.0
    loop.update(0.5)  # the actuator gave only 0.5
    # I = Kc Ts/Ti e + Ts/Tt (v_sat - v) = 0.2 + 0.2 * (0.5 - 2) = -0.1
    assert loop.I == pytest.approx(0.2 - 0.3)


def test_tracking_gain_is_capped_at_one_sample():
    # Tt = 0.01 s at Ts = 1 s: an uncapped gain Ts/Tt = 100 would multiply I - I_sat by -99
    # every sample while saturated; capped at 1, the integral lands on the saturated value.
    loop = PIDLoop(PIDGains(Kc=2.0, Ti_s=10.0, Tt_s=0.01), 1.0)
    loop.reset(0.0)
    for _ in range(50):
        v = loop.output(1.0, 0.0)
        loop.update(0.5)  # saturated at 0.5 throughout
    # I(k+1) = I + 0.2 + (0.5 - 2 - I) = -1.3 exactly, whatever I was.
    assert loop.I == pytest.approx(-1.3, abs=1e-12)
    assert abs(v) < 10


# --- structures -------------------------------------------------------------------------------


def test_pairing_and_static_decoupler():
    np.testing.assert_array_equal(pairing_matrix({0: 1, 1: 0}), [[0, 1], [1, 0]])
    with pytest.raises(ValueError):
        pairing_matrix({0: 1, 1: 1})
    G0 = K_FAKE
    M = static_decoupler(G0)
    np.testing.assert_allclose(G0 @ M, np.diag([G0[0, 1], G0[1, 0]]), atol=1e-14)
    # No coupling: the decoupler is the pairing's permutation.
    G_diag = np.array([[0.0, -0.25], [-0.4, 0.0]])
    np.testing.assert_allclose(static_decoupler(G_diag), [[0, 1], [1, 0]], atol=1e-15)


def test_pid_matrix_of_c1_and_c2():
    gains = fake_simc_gains()
    c1 = DecentralizedPID(gains)
    K = c1.pid_matrix()
    np.testing.assert_array_equal(K["Kp"], [[0, gains[1].Kc], [gains[0].Kc, 0]])
    M = static_decoupler(K_FAKE)
    c2 = MultivariablePID(gains, M)
    K2 = c2.pid_matrix()
    np.testing.assert_allclose(K2["Ki"], M * np.array([g.Kc / g.Ti_s for g in gains]))


def test_bumpless_start():
    for ctl in (DecentralizedPID(fake_simc_gains()),
                MultivariablePID(fake_simc_gains(), static_decoupler(K_FAKE))):
        ctl.reset(Y0, U0, steps_scenario([]))
        for k in range(5):
            np.testing.assert_array_equal(ctl.step(float(k), Y0, Y0), U0)


def test_bumpless_in_closed_loop():
    sc = steps_scenario([(100.0, "r1", -23.15)])
    df = run_closed_loop(DecentralizedPID(fake_simc_gains()), sc, plant=FakeFOPDTPlant()).data
    assert (df.loc[:99, "u1"] == U0[0]).all() and (df.loc[:99, "u2"] == U0[1]).all()


# --- closed loop on the fake plant ----------------------------------------------------------


@pytest.mark.parametrize("kind", ["c1", "c2"])
def test_tracking_without_steady_state_error(kind):
    sc = steps_scenario(
        [(50.0, "r1", -23.0), (200.0, "r2", 12.0), (350.0, "Tsec_cond_in_C", 33.0)],
        duration_s=1400.0,
    )
    gains = fake_simc_gains(3.0)
    ctl = (DecentralizedPID(gains) if kind == "c1"
           else MultivariablePID(gains, static_decoupler(K_FAKE)))
    df = run_closed_loop(ctl, sc, plant=FakeFOPDTPlant()).data
    end = df.iloc[-1]
    # Integral action on a stable linear plant: the error decays geometrically, with a slowest
    # closed-loop time constant of about 65 s here; 1050 s after the last event it is ~1e-8.
    assert abs(end["r1"] - end["y1"]) < 1e-6
    assert abs(end["r2"] - end["y2"]) < 1e-6


def test_decoupler_reduces_interaction():
    # A reference step of y1 (small enough not to saturate N) disturbs y2 less with the
    # static decoupler. It removes the steady-state coupling only, so the transient peak is
    # reduced less than the integrated deviation.
    sc = steps_scenario([(50.0, "r1", -22.5)], duration_s=400.0)
    gains = fake_simc_gains(3.0)
    d1 = run_closed_loop(DecentralizedPID(gains), sc, plant=FakeFOPDTPlant()).data
    d2 = run_closed_loop(MultivariablePID(gains, static_decoupler(K_FAKE)), sc,
                         plant=FakeFOPDTPlant()).data
    assert d1["u2"].max() < 50.0 and d2["u2"].max() < 50.0
    peak1, peak2 = (np.abs(d["y2"] - Y0[1]).max() for d in (d1, d2))
    iae1, iae2 = (np.abs(d["y2"] - Y0[1]).sum() for d in (d1, d2))
    assert peak2 < 0.7 * peak1, (peak1, peak2)
    assert iae2 < 0.6 * iae1, (iae1, iae2)


def _windup_run(Tt_s):
    # A large step of r1 that drives N to its upper limit for a while; the final N is inside.
    sc = steps_scenario([(20.0, "r1", -24.5)], duration_s=500.0)
    g1, g2 = fake_simc_gains(1.0)
    g1 = PIDGains(Kc=g1.Kc, Ti_s=g1.Ti_s, Tt_s=Tt_s)
    df = run_closed_loop(DecentralizedPID([g1, g2]), sc, plant=FakeFOPDTPlant()).data
    return df


def test_anti_windup_recovers_fast():
    with_aw = _windup_run(Tt_s=None)  # default Tt = Ti
    without = _windup_run(Tt_s=1e12)  # back-calculation practically off
    assert (with_aw["u2"] == 50.0).sum() > 5  # the test does saturate
    # r1 steps down, so an overshoot takes y1 below r1: e = r1 - y1 > 0.
    over_aw = (with_aw["r1"] - with_aw["y1"]).max()
    over_no = (without["r1"] - without["y1"]).max()
    assert over_aw < 0.5 * over_no, (over_aw, over_no)

    def settle_time(df):
        err = np.abs(df["r1"] - df["y1"]).to_numpy()
        outside = np.flatnonzero(err > 0.02 * 2.35)
        return df["t"].iloc[outside[-1] + 1] - 20.0

    assert settle_time(with_aw) < 0.6 * settle_time(without)
    assert abs(with_aw["r1"].iloc[-1] - with_aw["y1"].iloc[-1]) < 1e-4


def test_saturated_output_is_within_limits_and_consistent():
    ctl = MultivariablePID(fake_simc_gains(), static_decoupler(K_FAKE))
    ctl.reset(Y0, U0, steps_scenario([]))
    u = ctl.step(0.0, Y0, Y0 + np.array([-5.0, -8.0]))
    assert 10.0 <= u[0] <= 100.0 and 30.0 <= u[1] <= 50.0
    assert u[1] == 50.0


# --- FOPDT fits -------------------------------------------------------------------------------


def test_fit_recovers_fake_plant_elements():
    plant = FakeFOPDTPlant()
    for j, du in ((0, 5.0), (1, 2.0)):
        y0 = plant.reset(U0, D0)
        u = U0.copy()
        u[j] += du
        y = [y0] + [plant.step(u, D0) for _ in range(400)]
        y = np.array(y)
        t = np.arange(401.0)
        for i in range(2):
            fit = fit_fopdt(t, y[:, i], du).model
            # Exact data of an FOPDT: the fit is exact up to the solver's tolerance.
            assert fit.K == pytest.approx(K_FAKE[i, j], rel=1e-6)
            assert fit.tau_s == pytest.approx(TAU_FAKE[i, j], rel=1e-6)
            assert fit.theta_s == pytest.approx(DELAY_FAKE[i, j], abs=1e-5)


def test_fit_fractional_delay_and_noise():
    t = np.arange(0, 300.0)
    true = FOPDT(K=-0.8, tau_s=22.0, theta_s=3.4)
    y = 5.0 + true.step_response(t, du=2.0)
    fit = fit_fopdt(t, y, du=2.0)
    assert fit.model.K == pytest.approx(-0.8, rel=1e-7)
    assert fit.model.tau_s == pytest.approx(22.0, rel=1e-7)
    assert fit.model.theta_s == pytest.approx(3.4, rel=1e-6)
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(5)
    noisy = y + rng.normal(scale=0.01, size=t.size)  # 0.6 % of the 1.6 K change
    fit = fit_fopdt(t, noisy, du=2.0, y0=5.0)
    # With 300 samples at noise 0.01 the parameters are within a few percent (sd ~ 0.1-1 %).
    assert fit.model.K == pytest.approx(-0.8, rel=0.01)
    assert fit.model.tau_s == pytest.approx(22.0, rel=0.05)
    assert fit.model.theta_s == pytest.approx(3.4, abs=0.5)
    assert fit.rmse == pytest.approx(0.01, rel=0.2)


def test_fit_errors():
    with pytest.raises(ValueError, match="non-zero"):
        fit_fopdt(np.arange(10.0), np.zeros(10), du=0.0)
    with pytest.raises(ValueError, match="at least 4"):
        fit_fopdt(np.arange(3.0), np.zeros(3), du=1.0)


def test_saturated_input_leaves_the_other_loop_exact():
    # A decoupler M (not a permutation): when N is pushed beyond 50 Hz, Av is recomputed so
    # that loop 2 (paired with Av) gets exactly its v2, (M^-1 (u - u0))_2 = v2 (inverted
    # decoupling under saturation), and the plain clip would not give that.
    M = np.array([[0.12, 0.115], [0.115, -0.84]])
    ctl = PIDMatrixController([PIDGains(Kc=-1000.0), PIDGains(Kc=-2.0)], M, Ts_s=1.0)
    u0 = U0.copy()
    ctl.reset(Y0, u0)
    u = ctl.step(0.0, Y0, Y0 + [-0.2, -0.5])
    v = ctl.last_v
    assert u[1] == 50.0 and (u0 + M @ v)[1] > 50.0
    assert (np.linalg.inv(M) @ (u - u0))[1] == pytest.approx(v[1], rel=1e-12)
    assert not np.isclose(u[0], np.clip(u0 + M @ v, [10, 30], [100, 50])[0])


def test_permutation_controller_is_a_plain_clip():
    g = [PIDGains(Kc=-500.0), PIDGains(Kc=-2.0)]
    ctl = DecentralizedPID(g, Ts_s=1.0)
    u0 = U0.copy()
    ctl.reset(Y0, u0)
    u = ctl.step(0.0, Y0, Y0 + [-0.2, -0.5])
    np.testing.assert_array_equal(u, np.clip(u0 + ctl.M @ ctl.last_v, [10, 30], [100, 50]))
