"""The paper's RMPC with conditional integral on the real plant over the pid2018 scenario.

One plant is built per process (a few seconds); the RMPC run and the two baseline runs take
about two seconds each, the steady states of the reachability checks about ten.

The issue's target "at the end of each RITAE window the error is below e_th on both outputs" is
checked where it can hold. On this plant none of the four windows ends in a segment whose
references have a steady state with the inputs in the box (the plant chapter's reachability
table): r1 is colder than the plant reaches, N runs at 50 Hz and the valve holds TSH. So the
test asserts (a) output 2 below e_th where the valve can hold r2 with N at its limit, (b) output 1
within e_th,1 of the best any controller can reach there (the steady state with N at its limit
and TSH at r2), and (c) both outputs below e_th at the end of every segment that is reachable.
"""

import numpy as np
import pytest

from refrig.benchmark.baselines import make_c1, make_c2
from refrig.benchmark.indices import relative_table
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.mpc import make_rmpc
from refrig.plant.analysis import reachability, scenario_segments
from refrig.plant.model import PlantSimulator, default_plant
from refrig.plant.signals import U_MAX, U_MIN
from refrig.study.mpc_report import (
    output_estimates,
    saturated_steady_state,
    segment_errors,
    window_end_errors,
)

# Segments shorter than this are not looked at for a settled error: the last 20 s of a segment
# are read as its steady state (segment_errors), and the shortest segment is 100 s.
TAIL_S = 20.0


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
    ends = window_end_errors(data, scenario, e_th)
    n_checked = 0
    for key, row in ends.iterrows():
        seg = segments[int(row["segment"])]
        best = saturated_steady_state(plant, seg)
        if best is None:
            continue
        n_checked += 1
        # (a) the valve alone can hold r2 with N at its limit: TSH is below its threshold
        assert abs(row["e2"]) < e_th[1], (key, row["e2"])
        # (b) Tsec_evap_out is within e_th,1 of the closest value any controller can hold
        floor = seg.r[0] - best.y[0]
        assert abs(row["e1"] - floor) < e_th[0], (key, row["e1"], floor)
    assert n_checked == len(ends)  # on this plant every window ends where r2 can be held

    # (c) both outputs below e_th at the end of every reachable segment
    reach = reachability(plant, segments)
    reachable = [i for i, r in enumerate(reach) if r.reachable]
    # the operating point and 700-840 s (lower superheat, smaller glycol flow)
    assert len(reachable) >= 2
    errs = segment_errors(data, segments, tail_s=TAIL_S)
    for i in reachable:
        seg = segments[i]
        k = int(np.flatnonzero(np.isclose(data["t"], seg.t_end_s - scenario.Ts_s))[0])
        e = np.array([data["r1"].iloc[k] - data["y1"].iloc[k],
                      data["r2"].iloc[k] - data["y2"].iloc[k]])
        assert np.all(np.abs(e) < e_th), (seg.t_start_s, e)
        assert np.all(np.abs(errs.loc[i, ["e1", "e2"]].to_numpy(dtype=float)) < e_th)
