"""Property fits against CoolProp's HEOS at random points of the operating envelope."""

import CoolProp.CoolProp as CP
import numpy as np
import pytest

from refrig.plant.properties import (
    DH_LIQ_HIGH_J_KG,
    DH_VAP_HIGH_J_KG,
    DH_VAP_LOW_J_KG,
    P_HIGH_PA,
    P_LOW_PA,
    air_properties,
    glycol_properties,
    r404a,
)

N_POINTS = 200


@pytest.fixture(scope="module")
def fits():
    return r404a()


@pytest.fixture(scope="module")
def heos():
    return CP.AbstractState("HEOS", "R404A")


def _log_uniform(rng, lo, hi, n):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), n))


def test_saturation(fits, heos):
    # tolerances: 1 mK, 1 J/kg, 1e-5 relative: far below what the plant's 0.01-K calibration
    # or any control result could notice, and about 10x the fits' measured errors
    rng = np.random.default_rng(1)
    for p in _log_uniform(rng, P_LOW_PA[0], P_HIGH_PA[1], N_POINTS):
        heos.update(CP.PQ_INPUTS, p, 0.0)
        assert fits.T_bubble_K(p) == pytest.approx(heos.T(), abs=1e-3)
        assert fits.h_f_J_kg(p) == pytest.approx(heos.hmass(), abs=1.0)
        assert fits.rho_f_kg_m3(p) == pytest.approx(heos.rhomass(), rel=1e-5)
        heos.update(CP.PQ_INPUTS, p, 1.0)
        assert fits.T_dew_K(p) == pytest.approx(heos.T(), abs=1e-3)
        assert fits.h_g_J_kg(p) == pytest.approx(heos.hmass(), abs=1.0)
        assert fits.rho_g_kg_m3(p) == pytest.approx(heos.rhomass(), rel=1e-5)
        assert fits.s_g_J_kgK(p) == pytest.approx(heos.smass(), abs=0.01)


def test_single_phase(fits, heos):
    rng = np.random.default_rng(2)
    for _ in range(N_POINTS):
        xi = rng.uniform(0.0, 1.0)
        p = _log_uniform(rng, *P_LOW_PA, 1)[0]
        h = fits.h_g_J_kg(p) + xi * DH_VAP_LOW_J_KG
        heos.update(CP.HmassP_INPUTS, h, p)
        assert fits.T_vap_low_K(p, h) == pytest.approx(heos.T(), abs=1e-3)
        assert fits.rho_vap_low_kg_m3(p, h) == pytest.approx(heos.rhomass(), rel=1e-5)
        assert fits.s_vap_low_J_kgK(p, h) == pytest.approx(heos.smass(), abs=0.01)
        p = _log_uniform(rng, *P_HIGH_PA, 1)[0]
        h = fits.h_g_J_kg(p) + xi * DH_VAP_HIGH_J_KG
        heos.update(CP.HmassP_INPUTS, h, p)
        assert fits.T_vap_high_K(p, h) == pytest.approx(heos.T(), abs=1e-3)
        assert fits.rho_vap_high_kg_m3(p, h) == pytest.approx(heos.rhomass(), rel=1e-5)
        assert fits.h_vap_high_from_s_J_kg(p, heos.smass()) == pytest.approx(h, abs=1.0)
        h = fits.h_f_J_kg(p) - xi * DH_LIQ_HIGH_J_KG
        heos.update(CP.HmassP_INPUTS, h, p)
        assert fits.T_liq_high_K(p, h) == pytest.approx(heos.T(), abs=1e-3)
        assert fits.rho_liq_high_kg_m3(p, h) == pytest.approx(heos.rhomass(), rel=1e-5)


def test_derivatives_match_coolprop(fits, heos):
    # the plant's Jacobians differentiate the fits: compare (dT/dh)_p and (drho/dp)_h
    import casadi as ca

    p_s, h_s = ca.SX.sym("p"), ca.SX.sym("h")
    dT = ca.Function("dT", [p_s, h_s], [ca.jacobian(fits.T_vap_low_K(p_s, h_s), h_s)])
    drho = ca.Function("drho", [p_s, h_s], [ca.jacobian(fits.rho_vap_low_kg_m3(p_s, h_s), p_s)])
    rng = np.random.default_rng(3)
    for _ in range(50):
        p = _log_uniform(rng, 1.0e5, 3.5e5, 1)[0]
        h = fits.h_g_J_kg(p) + rng.uniform(0.1, 0.9) * DH_VAP_LOW_J_KG
        heos.update(CP.HmassP_INPUTS, h, p)
        cp = heos.cpmass()
        drho_dp = heos.first_partial_deriv(CP.iDmass, CP.iP, CP.iHmass)
        assert float(dT(p, h)) == pytest.approx(1.0 / cp, rel=1e-3)
        assert float(drho(p, h)) == pytest.approx(drho_dp, rel=1e-3)


def test_secondary_fluids():
    g = glycol_properties(-21.0)
    assert 3000 < g["cp_J_kgK"] < 4000
    assert 1000 < g["rho_kg_m3"] < 1100
    # freezing margin below the coldest glycol of the scenario (about -24 °C)
    assert g["T_freeze_C"] < -30
    a = air_properties(30.0)
    assert a["cp_J_kgK"] == pytest.approx(1006, rel=0.01)
