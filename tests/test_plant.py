"""Physics checks of the plant re-creation (refrig.plant.model)."""

import math

import numpy as np
import pytest

from refrig.errors import ValidRegionError
from refrig.plant.equations import X_SCALE, PlantParameters
from refrig.plant.model import Plant, PlantSimulator, default_plant
from refrig.plant.responses import step_response
from refrig.plant.signals import D0, U0, U_MAX, U_MIN, Y0


@pytest.fixture(scope="module")
def plant():
    return default_plant()


@pytest.fixture(scope="module")
def nominal(plant):
    return plant.steady_state(U0, D0)


def test_calibrated_operating_point(nominal):
    # the calibration of the book's plant chapter: each output within 0.01 of the paper's operating point
    assert abs(nominal.y[0] - Y0[0]) < 0.01
    assert abs(nominal.y[1] - Y0[1]) < 0.01


def test_energy_balance_closes(nominal):
    c = nominal.cycle
    # the model has no losses: cooling + compressor power = heat rejected, to solver precision
    assert c["Q_evap_W"] + c["W_comp_W"] == pytest.approx(c["Q_cond_W"], rel=1e-6)
    # and each heat exchanger's two sides agree (walls and glycol store nothing at steady state)
    assert c["Q_evap_W"] == pytest.approx(c["Q_evap_ref_W"], rel=1e-6)
    assert c["Q_cond_W"] == pytest.approx(c["Q_cond_ref_W"], rel=1e-6)
    # refrigerant side: m (h_evap_out - h_cond_out) is the cooling
    m = c["m_dot_ref_kg_s"]
    assert m * (c["h_evap_out_J_kg"] - c["h_cond_out_J_kg"]) == pytest.approx(c["Q_evap_W"], rel=1e-6)
    assert m * (c["h_comp_out_J_kg"] - c["h_evap_out_J_kg"]) == pytest.approx(c["W_comp_W"], rel=1e-9)


def test_mass_flows_equal_at_steady_state(nominal):
    c = nominal.cycle
    assert c["m_dot_valve_kg_s"] == pytest.approx(c["m_dot_ref_kg_s"], rel=1e-8)


def test_physically_consistent_temperatures(nominal):
    c = nominal.cycle
    # counter-flow evaporator: the refrigerant leaves colder than the glycol enters
    assert c["T_evap_sat_C"] < D0[0] - nominal.y[1]
    assert c["T_evap_out_C"] < D0[0]
    # condensing above the air outlet; discharge above condensing
    assert c["T_cond_sat_C"] > c["T_sec_cond_out_C"] > D0[2]
    assert c["T_comp_out_C"] > c["T_cond_sat_C"]
    # about half a kilowatt of cooling, a plausible COP
    assert 300 < c["Q_evap_W"] < 800
    assert 1.0 < c["COP"] < 4.0


def test_steady_state_is_fixed_point(plant, nominal):
    xdot = plant.rhs(nominal.x, nominal.u, nominal.d) / X_SCALE
    assert np.max(np.abs(xdot)) < 1e-8
    x = nominal.x
    for _ in range(20):
        x = plant.step_state(x, nominal.u, nominal.d)
    assert np.allclose(plant.outputs(x), nominal.y, atol=1e-7)


def test_charge_is_conserved_in_transients(plant, nominal):
    # valve and compressor hold no refrigerant: d(charge)/dt = 0 exactly for the model; the
    # charge is a nonlinear function of the state, so RK4 keeps it only to its truncation
    # error (measured: 1.2e-7 relative after this 120-s transient, hence 1e-6)
    g = np.asarray(plant._jac_charge(nominal.x)).ravel()
    u = np.array([60.0, 45.0])
    assert abs(g @ plant.rhs(nominal.x, u, D0)) < 1e-12
    x = nominal.x
    for _ in range(120):
        x = plant.step_state(x, u, D0)
    assert plant.charge_kg(x) == pytest.approx(plant.charge_kg(nominal.x), rel=1e-6)


def test_linearization_matches_finite_differences(plant, nominal):
    lin = plant.linearize(nominal)
    # Jacobian by central differences on the right-hand side (scaled steps)
    h = 1e-6 * X_SCALE
    A_fd = np.empty_like(lin.A)
    for j in range(len(h)):
        e = np.zeros(len(h))
        e[j] = h[j]
        A_fd[:, j] = (plant.rhs(nominal.x + e, nominal.u, nominal.d)
                      - plant.rhs(nominal.x - e, nominal.u, nominal.d)) / (2 * h[j])
    scale = np.abs(lin.A).max(axis=1, keepdims=True)
    assert np.max(np.abs(A_fd - lin.A) / scale) < 1e-5
    # charge conservation: g A = 0, g B = 0
    g = lin.charge_gradient
    assert np.max(np.abs(g @ lin.A)) < 1e-10 * np.abs(g).max() * np.abs(lin.A).max()
    assert np.all(lin.poles().real < 0)


def test_dc_gains_agree_with_steady_state_differences(plant, nominal):
    lin = plant.linearize(nominal)
    K = lin.dc_gain_u()
    for j, du in enumerate((0.2, 0.1)):
        up = nominal.u.copy()
        um = nominal.u.copy()
        up[j] += du
        um[j] -= du
        yp = plant.steady_state(up, D0, x0=nominal.x).y
        ym = plant.steady_state(um, D0, x0=nominal.x).y
        # central difference: second-order error; the maps are smooth on this scale
        assert np.allclose((yp - ym) / (2 * du), K[:, j], rtol=2e-3, atol=1e-6)


def test_physical_signs(plant, nominal):
    K = plant.linearize(nominal).dc_gain_u()
    assert K[1, 0] < 0  # opening the valve lowers the superheat
    assert K[0, 1] < 0  # speeding up the compressor lowers the glycol outlet temperature
    assert K[0, 0] < 0  # more refrigerant flow, more cooling


@pytest.mark.parametrize("name,step", [("av", 3.0), ("n", -2.0)])
def test_step_responses_settle(plant, nominal, name, step):
    df = step_response(plant, name, step, duration_s=600.0, cycle=False)
    tail = df[df.t >= 500]
    for col in ("Tsec_evap_out_C", "TSH_K"):
        assert tail[col].max() - tail[col].min() < 1e-3
    j = 0 if name == "av" else 1
    u = nominal.u.copy()
    u[j] += step
    ss = plant.steady_state(u, D0, x0=nominal.x)
    assert df["Tsec_evap_out_C"].iloc[-1] == pytest.approx(ss.y[0], abs=1e-3)
    assert df["TSH_K"].iloc[-1] == pytest.approx(ss.y[1], abs=1e-3)


def test_integration_converged(nominal):
    # doubling the RK4 substeps changes a 120-s step response by less than 1e-4 K
    coarse = Plant(substeps=12)
    fine = Plant(substeps=24)
    u = nominal.u + np.array([4.0, 2.0])
    xa = xb = nominal.x
    worst = 0.0
    for _ in range(120):
        xa = coarse.step_state(xa, u, D0)
        xb = fine.step_state(xb, u, D0)
        worst = max(worst, np.max(np.abs(coarse.outputs(xa) - fine.outputs(xb))))
    assert worst < 1e-4


def test_inputs_saturate_inside_the_plant(plant, nominal):
    x_hi = plant.step_state(nominal.x, [50.0, 80.0], D0)
    x_max = plant.step_state(nominal.x, [50.0, U_MAX[1]], D0)
    assert np.array_equal(x_hi, x_max)
    x_lo = plant.step_state(nominal.x, [-5.0, 36.0], D0)
    x_min = plant.step_state(nominal.x, [U_MIN[0], 36.0], D0)
    assert np.array_equal(x_lo, x_min)
    sim = PlantSimulator(plant)
    sim.reset()
    sim.step([50.0, 10.0], D0)
    c = sim.cycle_variables()
    assert c["Av_applied_pct"] == 50.0 and c["N_applied_Hz"] == 30.0


@pytest.mark.parametrize("d,word", [
    ([math.nan, 0.064503, 30.0, 0.15], "Tsec_evap_in_C"),
    ([-20.0, 0.5, 30.0, 0.15], "msec_evap_kg_s"),
    ([-20.0, 0.064503, 80.0, 0.15], "Tsec_cond_in_C"),
    ([-20.0, 0.064503, 30.0, -1.0], "msec_cond_kg_s"),
])
def test_bad_disturbances_raise(plant, nominal, d, word):
    with pytest.raises(ValidRegionError, match=word):
        plant.step_state(nominal.x, U0, d)


def test_nan_input_raises(plant, nominal):
    with pytest.raises(ValidRegionError, match="Av_pct"):
        plant.step_state(nominal.x, [math.nan, 36.45], D0)


def test_vanishing_zone_is_reported(plant, nominal):
    x = nominal.x.copy()
    x[0] = 0.999  # the evaporator's superheated zone would vanish
    with pytest.raises(ValidRegionError, match="superheat lost"):
        plant.check_state(x)
    x = nominal.x.copy()
    x[1] = 0.3e5  # far below the property fits
    with pytest.raises(ValidRegionError, match="evaporating pressure"):
        plant.check_state(x)


def test_parameter_file_errors(tmp_path):
    bad = tmp_path / "p.toml"
    bad.write_text("[evaporator]\nlength_m = 3.0\n")
    with pytest.raises(ValueError, match="needs a 'value'"):
        PlantParameters.load(bad)
    bad.write_text('[evaporator]\nlength_m = { value = 3.0, reason = "x" }\n')
    with pytest.raises(ValueError, match="missing parameters"):
        PlantParameters.load(bad)


def test_every_parameter_has_a_reason(plant):
    for name in plant.params.as_dict():
        assert plant.params.reasons.get(name), f"{name} has no reason"
