"""The frozen baselines on the real plant (refrig.plant.model): reproducible tuning, complete runs of the
pid2018 scenario, the choice of R and J(C2 vs C1) < 1 (spec sections 3 and 5).

The plant is built once per process (a few seconds); a scenario run takes about a second.
"""

import numpy as np
import pytest

from refrig.benchmark.baselines import (
    C1_RULE,
    C2_RULE,
    R_AFTER_S,
    R_CANDIDATES_K,
    choose_R,
    load_baseline,
    make_c1,
    make_c2,
    n_limit_samples,
    tune_c1,
    tune_c2,
)
from refrig.benchmark.indices import combined_index, raw_indices, relative_indices
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario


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


def test_N_reaches_a_limit_after_540_s_under_c1_and_c2(runs, scenario):
    R = scenario.references()[scenario.t == R_AFTER_S, 1][0]
    assert R == R_CANDIDATES_K[0]  # the scenario holds the R that the rule chose
    for data in runs.values():
        hits = n_limit_samples(data)
        assert hits.size > 0 and hits.min() > R_AFTER_S


def test_choose_R_gives_the_scenario_value(scenario):
    # The first candidate qualifies, so the rule stops there (one run per controller); this
    # re-runs the rule rather than trusting the file.
    R, trials = choose_R(scenario, {"c1": make_c1, "c2": make_c2})
    assert R == scenario.references()[scenario.t == R_AFTER_S, 1][0]
    assert [t["R_K"] for t in trials] == [R]


def test_n_limit_samples_definition():
    import pandas as pd

    run = pd.DataFrame({"t": [539.0, 540.0, 541.0, 542.0, 543.0],
                        "u2": [50.0, 50.0, 50.0 - 2e-6, 30.0 + 5e-7, 49.0]})
    # 540 itself is not "after 540 s"; 2e-6 Hz from the limit is not at it, 5e-7 Hz is.
    np.testing.assert_array_equal(n_limit_samples(run), [542.0])


def test_c2_beats_c1(runs, scenario):
    rel = relative_indices(raw_indices(runs["c2"], scenario), raw_indices(runs["c1"], scenario))
    assert combined_index(rel) == pytest.approx(rel["J"])
    assert rel["J"] < 1.0


def test_retuning_reproduces_the_frozen_baselines():
    # The plant is deterministic, so re-tuning repeats the step tests exactly up to the
    # integrator's and the least-squares solver's rounding. The tolerance (1e-6 relative) leaves
    # room for the FOPDT fit of N -> Tsec_evap_out, whose response is far from first order
    # (r2 ~ 0.05) and whose fit is therefore ill-conditioned.
    for name, tune, rule in (("c1", tune_c1, C1_RULE), ("c2", tune_c2, C2_RULE)):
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
