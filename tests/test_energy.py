"""Energy of a run by replay (refrig.benchmark.energy), checked against the plant's physics.

A run held at a steady state must give that steady state's powers and COP; on pid2018 the
trapezoidal rule must agree with Simpson's; a record from another plant or scenario, or one
lacking columns, is refused.
"""

import numpy as np
import pytest
from scipy.integrate import simpson

from refrig.benchmark.energy import energy_table, replay_energy
from refrig.benchmark.registry import make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import Scenario, load_scenario
from refrig.control.open_loop import OpenLoop
from refrig.plant.model import PlantSimulator, default_plant

PID2018 = load_scenario("pid2018")


@pytest.fixture(scope="module")
def c2_run():
    return run_closed_loop(make_controller("c2"), PID2018).data


def test_a_run_at_a_steady_state_has_that_steady_states_powers_and_cop():
    flat = Scenario(name="flat", duration_s=60.0, Ts_s=1.0, initial=dict(PID2018.initial))
    record = run_closed_loop(OpenLoop(), flat).data
    e = replay_energy(record, flat)
    ss = default_plant().steady_state(flat.u0, flat.disturbances()[0])
    # the plant stays at its steady state (to Newton's 1e-10 residual), so both integrals are
    # the steady power times the duration
    assert e.duration_s == 60.0
    assert e.mean_compressor_power_W == pytest.approx(ss.cycle["W_comp_W"], rel=1e-8)
    assert e.cooling_kJ == pytest.approx(60.0 * ss.cycle["Q_evap_W"] / 1e3, rel=1e-8)
    assert e.mean_COP == pytest.approx(ss.cycle["COP"], rel=1e-8)


def test_trapezoid_agrees_with_simpson_on_pid2018(c2_run):
    # Simpson's rule is one order higher on the same samples: their difference bounds the
    # trapezoid's error; 1e-5 relative is far below the 0.3 % the controllers differ by
    sim = PlantSimulator()
    y = sim.reset(PID2018.u0, PID2018.disturbances()[0])
    W = [sim.cycle_variables()["W_comp_W"]]
    U = c2_run[["u1", "u2"]].to_numpy()
    D = c2_run[["Tsec_evap_in_C", "msec_evap_kg_s", "Tsec_cond_in_C", "msec_cond_kg_s"]]
    for k in range(len(c2_run) - 1):
        y = sim.step(U[k], D.to_numpy()[k])
        W.append(sim.cycle_variables()["W_comp_W"])
    assert np.allclose(y, c2_run[["y1_true", "y2_true"]].to_numpy()[-1], atol=0, rtol=0)
    e = replay_energy(c2_run, PID2018)
    simpson_kJ = simpson(np.array(W), x=c2_run["t"].to_numpy()) / 1e3
    assert e.compressor_work_kJ == pytest.approx(simpson_kJ, rel=1e-5)
    # and a refrigeration cycle at these conditions: COP between 1 and the Carnot bound of the
    # secondary fluxes' inlet temperatures (about 10 here)
    assert 1.0 < e.mean_COP < 10.0


def test_the_cheaper_controller_is_told_apart(c2_run):
    c1_run = run_closed_loop(make_controller("c1"), PID2018).data
    table = energy_table({"c1": c1_run, "c2": c2_run}, PID2018)
    assert list(table.index) == ["c1", "c2"]
    assert set(table.columns) == {"duration_s", "compressor_work_kJ", "cooling_kJ",
                                  "mean_compressor_power_W", "mean_COP"}
    # the two baselines follow the same references: their work differs, but by less than 5 %
    w = table["compressor_work_kJ"]
    assert w["c1"] != w["c2"]
    assert abs(w["c1"] / w["c2"] - 1) < 0.05


def test_a_record_of_another_scenario_is_refused(c2_run):
    other = PID2018.head(700.0)
    edited = c2_run.copy()
    edited.loc[300:, "u2"] += 1.0  # inputs that did not make these outputs
    with pytest.raises(ValueError, match=r"differ from y1_true, y2_true .* t = 301 s"):
        replay_energy(edited, PID2018)
    assert replay_energy(c2_run.iloc[:701], other).duration_s == 700.0


def test_bad_records_name_what_is_wrong(c2_run):
    with pytest.raises(ValueError, match=r"missing column\(s\) u2"):
        replay_energy(c2_run.drop(columns=["u2"]), PID2018)
    with pytest.raises(ValueError, match=r"1 sample\(s\)"):
        replay_energy(c2_run.iloc[:1], PID2018)
