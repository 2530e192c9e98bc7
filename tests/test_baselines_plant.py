"""The frozen baselines on the real plant (refrig.plant.model): reproducible tuning, complete runs of
the pid2018 scenario, the benchmark chapter's acceptance on it (C2 ends every segment but the
saturation segment [540, 700) with both errors below 0.02; N reaches 50 Hz in [540, 700) under
C1 and C2) and J(C2 vs C1) < 1.

The plant is built once per process (a few seconds); a scenario run takes about a second.
"""

import numpy as np
import pytest

from refrig.benchmark.baselines import (
    C1_RULE,
    C2_RULE,
    load_baseline,
    make_c1,
    make_c2,
    tune_c1,
    tune_c2,
)
from refrig.benchmark.indices import combined_index, raw_indices, relative_indices
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.plant.analysis import scenario_segments
from refrig.plant.signals import U_MAX
from refrig.report.mpc_diagnostics import segment_errors

#: The acceptance threshold on the error each segment ends with (mean of its last 10 samples),
#: in °C and K: a fifth of the paper's smaller e_th (0.05 °C), well above the steady-state error
#: of an integrating controller and well below the size of any step of the schedule (0.3 K).
END_ERROR_MAX = 0.02
END_SAMPLES = 10


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("pid2018")


@pytest.fixture(scope="module")
def runs(scenario):
    # run_closed_loop raises PartialRunError if the plant leaves its valid region, so getting
    # here means both runs kept the plant valid over the whole scenario.
    return {name: run_closed_loop(factory(), scenario).data
            for name, factory in (("c1", make_c1), ("c2", make_c2))}


def test_runs_complete_in_the_valid_region(runs, scenario):
    for data in runs.values():
        assert len(data) == scenario.n_steps + 1
        assert np.all(np.isfinite(data[["y1_true", "y2_true", "u1", "u2"]].to_numpy()))
        assert data["y2_true"].min() > 0  # superheat kept


def test_N_reaches_50_Hz_in_the_saturation_segment(runs, scenario):
    (t0,) = scenario.saturation_segments_s
    seg = next(s for s in scenario_segments(scenario) if s.t_start_s == t0)
    for name, data in runs.items():
        inside = (data["t"] >= seg.t_start_s) & (data["t"] < seg.t_end_s)
        assert data.loc[inside, "u2"].max() == U_MAX[1], name  # the runner clips at exactly 50


def test_c2_ends_every_segment_but_the_saturation_one_with_small_errors(runs, scenario):
    errs = segment_errors(runs["c2"], scenario_segments(scenario), tail_s=END_SAMPLES * scenario.Ts_s)
    held = ~errs["from (s)"].isin(scenario.saturation_segments_s)
    assert held.sum() == 8
    bad = errs[held & ((errs["e1"].abs() >= END_ERROR_MAX) | (errs["e2"].abs() >= END_ERROR_MAX))]
    assert bad.empty, bad[["from (s)", "e1", "e2"]]
    # in the saturation segment the glycol error is unavoidable, and C2 shows it
    assert errs.loc[~held, "e1"].abs().min() > END_ERROR_MAX


def test_c2_beats_c1(runs, scenario):
    rel = relative_indices(raw_indices(runs["c2"], scenario), raw_indices(runs["c1"], scenario))
    assert combined_index(rel) == pytest.approx(rel["J"])
    assert rel["J"] < 1.0


def test_retuning_reproduces_the_frozen_baselines():
    # The plant is deterministic, so re-tuning repeats the step tests exactly up to the
    # integrator's and the least-squares solver's rounding. The tolerance (1e-6 relative) leaves
    # room for the FOPDT fit of N -> Tsec_evap_out, whose response is far from first order
    # (r2 ~ 0.05) and whose fit is therefore ill-conditioned.
    from refrig.benchmark.baselines import C1_OPEN_LOOP_RULE

    for name, tune, rule in (("c1", tune_c1, C1_RULE), ("c2", tune_c2, C2_RULE),
                             ("c1-open-loop", tune_c1, C1_OPEN_LOOP_RULE)):
        frozen = load_baseline(name)
        assert frozen.rule == rule
        fresh = tune(rule=rule)
        np.testing.assert_allclose(fresh.M, frozen.M, rtol=1e-6, atol=1e-12)
        for a, b in zip(fresh.gains, frozen.gains, strict=True):
            np.testing.assert_allclose([a.Kc, a.Ti_s], [b.Kc, b.Ti_s], rtol=1e-6)
        for key, fit in frozen.models.items():
            m = fresh.models[key].model
            np.testing.assert_allclose([m.K, m.tau_s, m.theta_s],
                                       [fit.model.K, fit.model.tau_s, fit.model.theta_s],
                                       rtol=1e-6, atol=1e-9)


def test_c1_is_tuned_on_the_response_loop_1_acts_on():
    # The open-loop Tsec_evap_out <- N response is a dip that mostly recovers (r2 of its FOPDT
    # fit ~ 0.05); with the TSH loop closed it is a first-order-like response (SIMC can be
    # applied to its fit without a floor on tau_c): C1's rule tunes loop 1 on that one.
    from refrig.benchmark.baselines import C1_OPEN_LOOP_NAME, SEQUENTIAL_MODEL

    b = tune_c1()
    assert b.loop_models[0] == SEQUENTIAL_MODEL and b.loop_design[0]["tau_c_s"] == pytest.approx(
        b.loop_design[0]["theta_eff_s"])  # SIMC tight, no floor
    assert b.models["Tsec_evap_out_C <- N_Hz"].r2 < 0.9 <= b.models[SEQUENTIAL_MODEL].r2
    tests = {st.name: st for st in b.step_tests}
    gain = {name: st.final_gain for name, st in tests.items()}
    # The closed form g11 - g12 g21 / g22 of the open-loop steps' final values: the 5 % and
    # 2 Hz steps are not infinitesimal and the valve moves about 2 % in the closed test, so
    # the plant's curvature leaves a difference of 1.5 %; 3 % bounds it.
    av, n = gain["Av_pct"], gain["N_Hz"]
    closed_form = n[0] - av[0] * n[1] / av[1]
    seq = gain["N_Hz, TSH loop closed"]
    assert seq[0] == pytest.approx(closed_form, rel=0.03)
    assert abs(tests["N_Hz, TSH loop closed"].y[-1, 1] - b.y0[1]) < 1e-6  # integral action
    # about 1 / lambda times the open-loop gain: the valve, moved by the TSH loop, does most
    assert abs(seq[0]) > 5 * abs(n[0])
    # the open-loop rule's C1 has the same TSH loop
    open_loop = load_baseline(C1_OPEN_LOOP_NAME)
    np.testing.assert_allclose([b.gains[1].Kc, b.gains[1].Ti_s],
                               [open_loop.gains[1].Kc, open_loop.gains[1].Ti_s], rtol=1e-6)
