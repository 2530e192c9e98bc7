"""Diagnostics of RMPC runs (refrig.report.mpc_diagnostics), on linear stand-in plants (no CoolProp plant)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.indices import relative_table
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import Scenario
from refrig.control.lti import LinearModel
from refrig.control.observer import zoh_discretize
from refrig.control.open_loop import OpenLoop
from refrig.control.rmpc import RMPC
from refrig.plant.analysis import scenario_segments
from refrig.plant.signals import D0, U0, Y0
from refrig.report.mpc_diagnostics import (
    ci_trace,
    output_estimates,
    plan_vs_realised,
    run_variants,
    segment_errors,
    segment_of,
    solver_agreement,
    window_end_errors,
)

INITIAL = {"r1": Y0[0], "r2": Y0[1], "Av_pct": U0[0], "N_Hz": U0[1],
           "Tsec_evap_in_C": D0[0], "msec_evap_kg_s": D0[1], "Tsec_cond_in_C": D0[2],
           "msec_cond_kg_s": D0[3]}


def synthetic_model() -> LinearModel:
    """The stable 4th-order 2x2 test model of tests/test_mpc.py (time constants 8 to 60 s)."""
    A = np.diag([-1 / 15, -1 / 40, -1 / 8, -1 / 60])
    A[0, 1] = 0.01
    B = np.array([[0.02, -0.05], [0.01, 0.03], [-0.04, 0.06], [0.005, 0.01]])
    C = np.array([[1.0, 0.5, 0.2, -0.3], [0.4, -1.0, 0.8, 0.6]])
    return LinearModel(A, B, C, np.zeros((2, 2)), u_op=U0, y_op=Y0)


class ModelPlant:
    """A LinearModel as a plant: sampled exactly (ZOH), disturbances ignored, at rest at u_op."""

    Ts_s = 1.0

    def __init__(self, model: LinearModel):
        self.m = model
        self.Ad, self.Bd = zoh_discretize(model.A, model.B, self.Ts_s)

    def reset(self, u0, d0):
        self.x = np.linalg.solve(self.m.A, -self.m.B @ (np.asarray(u0) - self.m.u_op))
        return self.m.y_op + self.m.C @ self.x

    def step(self, u, d):
        self.x = self.Ad @ self.x + self.Bd @ (np.asarray(u) - self.m.u_op)
        return self.m.y_op + self.m.C @ self.x


def scenario(duration_s=200.0):
    return Scenario.from_mapping({
        "name": "short", "duration_s": duration_s, "Ts_s": 1.0, "initial": INITIAL,
        "ritae_window_s": 50.0,
        "events": [{"t_s": 20.0, "signal": "r1", "value": Y0[0] - 0.3},
                   {"t_s": 100.0, "signal": "r2", "value": Y0[1] - 0.5}],
        "ritae": [{"output": 1, "t_c_s": 20.0}, {"output": 2, "t_c_s": 100.0}],
    })


@pytest.fixture(scope="module")
def model_run():
    """RMPC with the exact ('predictor') observer on a plant equal to its model."""
    m = synthetic_model()
    ctrl = RMPC(model=m, observer_discretization="predictor", K_I=(0.0, 0.0))
    data = run_closed_loop(ctrl, scenario(), plant=ModelPlant(m)).data
    return ctrl, data


def test_output_estimates_on_the_model_are_exact(model_run):
    ctrl, data = model_run
    est = output_estimates(ctrl, data)
    assert list(est.columns) == ["t", "y1", "y2", "y1_hat", "y2_hat", "y1_pred", "y2_pred"]
    # plant = model and the predictor observer started at the plant's state: no error at all
    for j in (1, 2):
        np.testing.assert_allclose(est[f"y{j}_hat"], est[f"y{j}"], atol=1e-9)
        assert np.isnan(est[f"y{j}_pred"].iloc[0])
        np.testing.assert_allclose(est[f"y{j}_pred"].iloc[1:], est[f"y{j}"].iloc[1:], atol=1e-9)


def test_output_estimates_see_a_model_error():
    m = synthetic_model()
    plant = LinearModel(m.A * 0.8, m.B * 1.3, m.C, m.D, m.u_op, m.y_op)
    ctrl = RMPC(model=m)
    data = run_closed_loop(ctrl, scenario(), plant=ModelPlant(plant)).data
    est = output_estimates(ctrl, data)
    assert np.abs(est["y1"] - est["y1_hat"]).max() > 1e-4
    with pytest.raises(ValueError, match="history"):
        output_estimates(ctrl, data.iloc[:-1])


def test_plan_vs_realised_on_the_model(model_run):
    ctrl, data = model_run
    plan = plan_vs_realised(ctrl, data, 20.0)
    assert len(plan) == 11 and plan["t"].iloc[0] == 20.0 and plan["t"].iloc[-1] == 30.0
    # the first planned input is the applied one
    np.testing.assert_allclose(plan[["u1_plan", "u2_plan"]].iloc[0], data.loc[20, ["u1", "u2"]])
    # plant = model, exact estimate: the first predicted interval comes true
    np.testing.assert_allclose(plan[["y1_pred", "y2_pred"]].iloc[:2],
                               plan[["y1", "y2"]].iloc[:2], atol=1e-9)
    np.testing.assert_allclose(plan["r1_mpc"], Y0[0] - 0.3)
    # near the end of the run the horizon is cut
    assert len(plan_vs_realised(ctrl, data, 195.0)) == 6
    with pytest.raises(ValueError, match="not a sample"):
        plan_vs_realised(ctrl, data, 20.5)


def test_solver_agreement_on_a_recorded_step(model_run):
    ctrl, _ = model_run
    a = solver_agreement(ctrl, 20.0, M=40)
    assert a.max_du < 1e-6
    assert a.cost_rel_diff < 1e-6
    np.testing.assert_allclose(a.u_qp[0], ctrl.history[20].u, atol=1e-6)
    with pytest.raises(ValueError):
        solver_agreement(ctrl, 1e4)


def _table_run(t, e1, e2):
    return pd.DataFrame({"t": t, "r1": np.zeros_like(t), "r2": np.ones_like(t),
                         "y1": -e1, "y2": 1.0 - e2, "u1": np.zeros_like(t),
                         "u2": np.zeros_like(t)})


def test_window_end_errors_reads_the_last_sample_of_each_window():
    sc = scenario()
    t = sc.t.astype(float)
    run = _table_run(t, e1=0.001 * t, e2=-0.002 * t)
    ends = window_end_errors(run, sc, e_th=(0.1, 0.25))
    assert list(ends.index) == list(sc.ritae_keys())
    np.testing.assert_allclose(ends["t_end (s)"], [70.0, 150.0])
    np.testing.assert_allclose(ends["e1"], [0.07, 0.15])
    np.testing.assert_allclose(ends["e2"], [-0.14, -0.30])
    assert ends["below1"].tolist() == [True, False]
    assert ends["below2"].tolist() == [True, False]
    segs = scenario_segments(sc)
    assert ends["segment"].tolist() == [segment_of(segs, 70.0), segment_of(segs, 150.0)] == [1, 2]
    with pytest.raises(ValueError, match="e_th"):
        window_end_errors(run, sc, e_th=(0.1, -1.0))


def test_segment_errors_average_the_tail():
    sc = scenario()
    t = sc.t.astype(float)
    run = _table_run(t, e1=np.where(t < 20, 0.5, 0.1), e2=np.where(t < 100, 0.0, -0.2))
    errs = segment_errors(run, scenario_segments(sc), tail_s=10.0)
    np.testing.assert_allclose(errs["e1"], [0.5, 0.1, 0.1])
    np.testing.assert_allclose(errs["e2"], [0.0, 0.0, -0.2])
    np.testing.assert_allclose(errs["from (s)"], [0.0, 20.0, 100.0])
    # IAE over each whole segment; the run's last sample (t = 200 s) counts in the last one
    np.testing.assert_allclose(errs["IAE1"], [20 * 0.5, 80 * 0.1, 101 * 0.1])
    np.testing.assert_allclose(errs["IAE2"], [0.0, 0.0, 101 * 0.2])
    with pytest.raises(ValueError, match="longer"):
        segment_errors(run, scenario_segments(sc), tail_s=50.0)
    with pytest.raises(ValueError):
        segment_of(scenario_segments(sc), 500.0)


def test_ci_trace_follows_the_conditional_integral():
    m = synthetic_model()
    plant = ModelPlant(LinearModel(m.A * 0.8, m.B * 1.3, m.C, m.D, m.u_op, m.y_op))
    ctrl = RMPC(model=m)
    data = run_closed_loop(ctrl, scenario(), plant=plant).data
    tr = ci_trace(ctrl, data)
    e = data[["r1", "r2"]].to_numpy() - data[["y1", "y2"]].to_numpy()
    summed = tr[["summed1", "summed2"]].to_numpy()
    # the summed samples are those below the thresholds (r_d(k+1) = r(t_k) without preview)
    np.testing.assert_array_equal(summed, np.abs(e) < np.asarray(ctrl.e_th))
    # r_MPC = r_d + K_I times the running sum of the summed errors
    expected = data[["r1", "r2"]].to_numpy() + np.asarray(ctrl.K_I) * np.cumsum(
        np.where(summed, e, 0.0), axis=0)
    np.testing.assert_allclose(tr[["r1_mpc", "r2_mpc"]].to_numpy(), expected, atol=1e-12)
    assert summed.any() and not summed.all()


def test_run_variants_tables_are_the_relative_tables():
    m = synthetic_model()
    sc = scenario()
    plant = ModelPlant(LinearModel(m.A * 0.8, m.B * 1.3, m.C, m.D, m.u_op, m.y_op))
    out = run_variants({"no CI": lambda: RMPC(model=m, K_I=(0.0, 0.0)),
                        "CI": lambda: RMPC(model=m)},
                       sc, plant=plant, references={"open": OpenLoop})
    table = out.table()
    assert list(table.columns) == [("no CI", "open"), ("CI", "open")]
    for label in ("no CI", "CI"):
        expected = relative_table(out.runs[label], out.reference_runs, sc)
        pd.testing.assert_frame_equal(out.tables[label], expected)
        assert out.controllers[label].n_failures == 0
    assert np.isclose(table.loc["J", ("CI", "open")], out.tables["CI"].loc["J", "open"])
    with pytest.raises(ValueError, match="variant"):
        run_variants({}, sc, plant=plant)


def test_ci_segment_table_shares_shifts_and_errors():
    from refrig.report.mpc_diagnostics import ci_segment_table

    class Seg:
        def __init__(self, a, b):
            self.t_start_s, self.t_end_s = a, b

    t = np.arange(6.0)
    trace = pd.DataFrame({"t": t, "r1": 0.0, "r2": 1.0, "r1_mpc": [0, 0.5, 1.0, 1.0, 2.0, 3.0],
                          "r2_mpc": 1.0, "summed1": [False, True, True, False, True, True],
                          "summed2": False})
    errs = {"no": pd.DataFrame({"e1": [1.0, 2.0], "e2": [3.0, 4.0], "IAE1": [5.0, 6.0]}),
            "yes": pd.DataFrame({"e1": [0.1, 0.2], "e2": [0.3, 0.4], "IAE1": [0.5, 0.6]})}
    table = ci_segment_table(trace, [Seg(0, 3), Seg(3, 6)], [False, True], errs, "no", "yes")
    assert table["rule"].tolist() == ["margin", "saturation"]
    np.testing.assert_allclose(table["summed 1 (%)"], [200 / 3, 200 / 3])
    np.testing.assert_allclose(table["shift 1 at end"], [1.0, 3.0])
    np.testing.assert_allclose(table["shift 1 change"], [1.0, 2.0])
    assert table["e2 no CI"].tolist() == [3.0, 4.0] and table["IAE1 CI"].tolist() == [0.5, 0.6]
    with pytest.raises(ValueError, match="saturation flags"):
        ci_segment_table(trace, [Seg(0, 3)], [False, True], errs, "no", "yes")
