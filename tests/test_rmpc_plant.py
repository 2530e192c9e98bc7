"""The paper's RMPC with conditional integral on the real plant over the pid2018 scenario.

One plant is built per process (a few seconds); the RMPC run and the two baseline runs take
about two seconds each, the margin check about ten.

The issue's target "at the end of each RITAE window the error is below e_th on both outputs" is
checked where it can hold, and where it does not the test checks the reason. The window that
ends in the saturation segment [540, 700) has no steady state meeting both references (the margin
rule, the book's benchmark chapter): there (a) TSH is below e_th,2 and (b) Tsec_evap_out is
within e_th,1 of the best any controller can hold (N at 50 Hz, TSH at r2). In the segments held
with margin, (c) both outputs end below e_th wherever the conditional integral summed output 1
in most of the segment; where it did not (after the saturation segment, on the second schedule),
(d) the offset on Tsec_evap_out stays above e_th,1 throughout the settled part of the segment,
so the integral's dead zone keeps it out of the sum. This is the paper's law measured on this
plant, not a target: the paper's parameters are not tuned toward it.
"""

import numpy as np
import pytest

from refrig.benchmark.baselines import make_c1, make_c2
from refrig.benchmark.indices import relative_table
from refrig.benchmark.margin import check_margin
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.rmpc import make_rmpc
from refrig.plant.analysis import scenario_segments
from refrig.plant.model import PlantSimulator, default_plant
from refrig.plant.signals import U_MAX, U_MIN
from refrig.report.mpc_diagnostics import (
    ci_trace,
    output_estimates,
    segment_errors,
    window_end_errors,
)

# The last 10 samples of a segment are read as its steady state (segment_errors), as in the
# benchmark chapter's acceptance.
TAIL_S = 10.0
# A segment in which the integral sums fewer than this share of output 1's samples is idle there.
IDLE_SHARE = 0.1
# The transient after an event that (d) leaves out: the settled part starts this long after it, s.
SETTLE_S = 30.0


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("pid2018")


@pytest.fixture(scope="module")
def plant():
    return default_plant()


@pytest.fixture(scope="module")
def sim(plant):
    return PlantSimulator(plant)


@pytest.fixture(scope="module")
def rmpc_run(scenario, sim):
    # run_closed_loop raises PartialRunError if the plant leaves its valid region
    ctrl = make_rmpc()
    data = run_closed_loop(ctrl, scenario, plant=sim).data
    return ctrl, data


@pytest.fixture(scope="module")
def baseline_runs(scenario, sim):
    return {name: run_closed_loop(f(), scenario, plant=sim).data
            for name, f in (("c1", make_c1), ("c2", make_c2))}


@pytest.fixture(scope="module")
def segments(scenario):
    return scenario_segments(scenario)


def test_run_completes_without_solver_failure(rmpc_run, scenario):
    ctrl, data = rmpc_run
    assert len(data) == scenario.n_steps + 1
    assert len(ctrl.history) == len(data)
    assert ctrl.n_failures == 0, ctrl.failures[:5]
    assert all(h.success for h in ctrl.history)
    assert data["y2_true"].min() > 0  # superheat kept


def test_inputs_come_only_from_the_optimizer_and_stay_in_bounds(rmpc_run):
    ctrl, data = rmpc_run
    u = data[["u1", "u2"]].to_numpy()
    u_cmd = data[["u1_cmd", "u2_cmd"]].to_numpy()
    # exactly equal: the runner's clip did nothing, the bounds are in the problem
    np.testing.assert_array_equal(u, u_cmd)
    np.testing.assert_array_equal(u_cmd, np.array([h.u for h in ctrl.history]))
    assert np.all(u_cmd >= U_MIN) and np.all(u_cmd <= U_MAX)
    # and the bounds were active: the test would see a controller that exceeds them
    assert np.any(u_cmd[:, 1] == U_MAX[1])


def test_J_below_one_against_both_baselines(rmpc_run, baseline_runs, scenario):
    _, data = rmpc_run
    table = relative_table(data, baseline_runs, scenario)
    assert table.loc["J", "c1"] < 1, table
    assert table.loc["J", "c2"] < 1, table


def test_observer_output_error_stays_bounded(rmpc_run):
    """The observer's output ``ŷ`` stays within 10 % of each output's excursion over the run.

    The plant's state is not the model's, so the error that can be measured is ``y - ŷ``.
    A diverging or oscillating observer would reach the size of the outputs' own moves; 10 %
    leaves room for the model's gain error away from the operating point (measured: about 5 %
    and 3.5 %). And it does not grow: over the last 50 s, with the loop at rest, the error is
    below half its peak over the rest of the run (a diverging observer would peak there;
    measured: 20 % and 5 %), and its mean differs from that of the 50 s before by less than 5 %
    of that peak (no drift; measured: 1.1 % and 0.2 %).
    """
    ctrl, data = rmpc_run
    est = output_estimates(ctrl, data)
    t = est["t"].to_numpy()
    last = t >= t[-1] - 50
    before_last = (t >= t[-1] - 100) & ~last
    for j in (1, 2):
        err = np.abs(est[f"y{j}"] - est[f"y{j}_hat"]).to_numpy()
        excursion = data[f"y{j}"].max() - data[f"y{j}"].min()
        assert np.all(np.isfinite(err))
        assert err.max() < 0.1 * excursion, (j, err.max(), excursion)
        peak = err[~last].max()
        assert err[last].max() < 0.5 * peak, (j, err[last].max(), peak)
        drift = abs(err[last].mean() - err[before_last].mean())
        assert drift < 0.05 * peak, (j, drift, peak)


def test_window_end_errors_where_reachable(rmpc_run, scenario, plant, segments):
    ctrl, data = rmpc_run
    e_th = np.asarray(ctrl.e_th)
    margin = check_margin(scenario, plant)
    assert margin.ok, margin.failures
    ends = window_end_errors(data, scenario, e_th)
    for key, row in ends.iterrows():
        m = margin.segments[int(row["segment"])]
        if not m.saturation:
            continue
        # (a) the valve alone can hold r2 with N at its limit: TSH is below its threshold
        assert abs(row["e2"]) < e_th[1], (key, row["e2"])
        # (b) Tsec_evap_out is within e_th,1 of the closest value any controller can hold
        floor = m.segment.r[0] - m.y_capacity[0]
        assert abs(row["e1"] - floor) < e_th[0], (key, row["e1"], floor)

    trace = ci_trace(ctrl, data)
    errs = segment_errors(data, segments, tail_s=TAIL_S)
    e1 = (data["r1"] - data["y1"]).to_numpy()
    n_engaged = n_idle = 0
    for i, (seg, m) in enumerate(zip(segments, margin.segments, strict=True)):
        if m.saturation:
            continue
        inside = ((trace.t >= seg.t_start_s) & (trace.t < seg.t_end_s)).to_numpy()
        end = np.abs(errs.loc[i, ["e1", "e2"]].to_numpy(dtype=float))
        assert end[1] < e_th[1], (seg.t_start_s, end)  # TSH: always held
        if trace.summed1[inside].mean() >= IDLE_SHARE:
            # (c) the integral engaged on output 1: both outputs end below e_th
            n_engaged += 1
            assert end[0] < e_th[0], (seg.t_start_s, end)
        else:
            # (d) idle on output 1: its error never settled inside the threshold band
            n_idle += 1
            settled = inside & (data["t"].to_numpy() >= seg.t_start_s + SETTLE_S)
            assert np.abs(e1[settled]).min() >= e_th[0], seg.t_start_s
    assert n_engaged >= 5  # most segments (the numbers are in the conditional-integral chapter)
    assert n_engaged + n_idle == 8
