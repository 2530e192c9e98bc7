"""refrig.plant.analysis: closed forms against hand formulas, and the plant helpers at known points."""

from itertools import pairwise

import numpy as np
import pytest

from refrig.benchmark.scenario import load_scenario
from refrig.plant.analysis import (
    Segment,
    energy_balance_error,
    reachability,
    relative_gain_array,
    scenario_segments,
    settling_check,
    steady_state_grid,
    time_constants_s,
    valve_for_superheat,
)
from refrig.plant.model import default_plant
from refrig.plant.signals import D0, U0, Y0

# --- closed forms -------------------------------------------------------------------------------


def test_rga_2x2_matches_the_closed_form():
    G = np.array([[-0.04, -0.005], [-0.34, 0.35]])
    lam = G[0, 0] * G[1, 1] / (G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0])
    expected = np.array([[lam, 1 - lam], [1 - lam, lam]])
    np.testing.assert_allclose(relative_gain_array(G), expected, rtol=1e-12)


def test_rga_rows_and_columns_sum_to_one_and_scaling_does_not_matter():
    G = np.random.default_rng(1).normal(size=(3, 3))
    L = relative_gain_array(G)
    np.testing.assert_allclose(L.sum(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(L.sum(axis=1), 1.0, atol=1e-12)
    D1, D2 = np.diag([2.0, 0.1, 5.0]), np.diag([0.3, 7.0, 1.0])
    np.testing.assert_allclose(relative_gain_array(D1 @ G @ D2), L, atol=1e-10)


@pytest.mark.parametrize("G", [np.ones((2, 2)), np.ones((2, 3)), [[1.0, np.nan], [0.0, 1.0]]])
def test_rga_rejects_singular_non_square_and_non_finite(G):
    with pytest.raises(ValueError):
        relative_gain_array(G)


def test_time_constants_are_minus_one_over_the_real_part_slowest_first():
    tau = time_constants_s([-2.0, -0.1 + 1j, -0.1 - 1j, -0.5])
    np.testing.assert_allclose(tau, [10.0, 10.0, 2.0, 0.5])
    with pytest.raises(ValueError, match="non-negative"):
        time_constants_s([-1.0, 0.0])


def test_energy_balance_error():
    assert energy_balance_error({"Q_evap_W": 500.0, "W_comp_W": 300.0, "Q_cond_W": 800.0}) == 0.0
    assert energy_balance_error({"Q_evap_W": 500.0, "W_comp_W": 300.0,
                                 "Q_cond_W": 1000.0}) == pytest.approx(-0.2)


def test_settling_check_on_first_order_responses():
    t = np.arange(0.0, 601.0)
    settled, dev = settling_check(t, 2.0 * (1 - np.exp(-t / 30.0)), window_s=60.0)
    assert settled and dev < 1e-7  # 18 time constants: e^-18 of the change is left
    settled, dev = settling_check(t, 2.0 * (1 - np.exp(-t / 300.0)), window_s=60.0)
    assert not settled and dev > 0.02
    with pytest.raises(ValueError):
        settling_check(t, t, window_s=700.0)


def test_scenario_segments_of_pid2018():
    sc = load_scenario("pid2018")
    segs = scenario_segments(sc)
    starts = [s.t_start_s for s in segs]
    assert starts == sorted({0.0, *(e.t_s for e in sc.events)})
    assert segs[-1].t_end_s == sc.duration_s
    assert all(a.t_end_s == b.t_start_s for a, b in pairwise(segs))
    # each segment holds the values the scenario's own sampler gives inside it
    for s in segs:
        k = round(s.t_start_s / sc.Ts_s)
        np.testing.assert_array_equal(s.r, sc.references()[k])
        np.testing.assert_array_equal(s.d, sc.disturbances()[k])


# --- on the plant -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plant():
    return default_plant()


def test_grid_solves_the_nominal_point_and_blanks_an_invalid_one(plant):
    # Av = 10 % takes the evaporating pressure below the property fits at 36.45 Hz
    g = steady_state_grid(plant, [U0[0], 40.0, 10.0], [U0[1]])
    np.testing.assert_allclose(g.y[0, 0], Y0, atol=0.01)
    assert g.y[1, 0, 1] > g.y[0, 0, 1]  # a narrower valve: more superheat
    assert g.n_missing == 1 and np.isnan(g.y[2, 0]).all() and (2, 0) in g.errors
    assert g.cycle[2][0] is None and g.cycle[0][0]["COP"] > 0
    with pytest.raises(ValueError, match="av_pct"):
        steady_state_grid(plant, [5.0], [U0[1]])


def test_valve_for_superheat_holds_the_superheat(plant):
    ss = valve_for_superheat(plant, 40.0, Y0[1], n_continuation=2)
    assert ss.u[1] == pytest.approx(40.0)
    assert ss.y[1] == pytest.approx(Y0[1], abs=1e-6)
    assert ss.u[0] > U0[0]  # more compressor flow needs a wider valve for the same TSH


def test_reachability_of_the_nominal_point_and_of_an_unreachable_reference(plant):
    segs = [Segment(0.0, 100.0, Y0.copy(), D0.copy()),
            Segment(100.0, 300.0, Y0 + [-1.0, 0.0], D0.copy())]
    res = reachability(plant, segs)
    assert res[0].reachable
    np.testing.assert_allclose(res[0].steady_state.u, U0, atol=1e-3)
    assert not res[1].reachable and res[1].steady_state is None and res[1].reason
