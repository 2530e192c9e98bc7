"""Random scenarios under the margin rule (refrig.benchmark.scenario.random_scenario) and the stored
validation set (data/generated/scenarios/validation, seeds 1001-1050).

Costs, on one plant per process: a random scenario takes a few seconds to generate (a steady-state
solve per drawn step, about 0.3 s each, and redraws), a margin check about 3 s, a C2 run about
a second. Checking all 50 stored scenarios against the margin rule would take about 2.5 minutes,
so every stored file is loaded and checked for its form, and a fixed subset of five (every tenth
seed) is checked against the rule on the plant; two seeds are regenerated and compared byte for
byte with the stored files.
"""

import numpy as np
import pytest

from refrig.benchmark.baselines import make_c2
from refrig.benchmark.margin import check_margin
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import (
    EVENT_KINDS,
    RANDOM_BANDS,
    RANDOM_DURATION_S,
    RANDOM_LAST_SEGMENT_S,
    RANDOM_MIN_GAP_S,
    VALIDATION_SEEDS,
    load_scenario,
    random_scenario,
    validation_dir,
    validation_path,
    write_validation_set,
)
from refrig.plant.analysis import scenario_segments
from refrig.plant.model import PlantSimulator, default_plant
from refrig.report.mpc_diagnostics import segment_errors

#: The acceptance threshold of the benchmark chapter: mean error of the last 10 samples of each
#: segment, °C and K (see tests/test_baselines_plant.py).
END_ERROR_MAX = 0.02
ACCEPTANCE_SEEDS = (1, 2, 3)
CHECKED_SUBSET = VALIDATION_SEEDS[::10]
REGENERATED = (1001, 1002)


@pytest.fixture(scope="module")
def plant():
    return default_plant()


@pytest.fixture(scope="module")
def acceptance(plant):
    return {seed: random_scenario(seed, plant=plant) for seed in ACCEPTANCE_SEEDS}


def _check_form(sc):
    assert sc.duration_s == RANDOM_DURATION_S and sc.Ts_s == 1.0
    assert sorted(e.signal for e in sc.events) == sorted(EVENT_KINDS)
    times = np.array([0.0] + [e.t_s for e in sc.events] + [sc.duration_s])
    assert np.all(np.diff(times)[:-1] >= RANDOM_MIN_GAP_S)
    assert times[-1] - times[-2] >= RANDOM_LAST_SEGMENT_S
    assert np.all(times == np.round(times))  # integer seconds, on the sampling grid
    for e in sc.events:
        lo, hi = RANDOM_BANDS[e.signal]
        assert lo <= e.value <= hi, e
    refs = [(1 if e.signal == "r1" else 2, e.t_s) for e in sc.events if e.signal in ("r1", "r2")]
    assert sorted((w.output, w.t_c_s) for w in sc.ritae) == sorted(refs)


def test_acceptance_seeds_obey_the_rule_and_c2_settles(acceptance, plant):
    sim = PlantSimulator(plant)
    for seed, sc in acceptance.items():
        _check_form(sc)
        assert sc.saturation_segments_s == ()
        rep = check_margin(sc, plant)
        assert rep.ok, (seed, rep.failures)
        data = run_closed_loop(make_c2(), sc, plant=sim).data
        errs = segment_errors(data, scenario_segments(sc), tail_s=10 * sc.Ts_s)
        bad = errs[(errs["e1"].abs() >= END_ERROR_MAX) | (errs["e2"].abs() >= END_ERROR_MAX)]
        assert bad.empty, (seed, bad[["from (s)", "e1", "e2"]])


def test_other_seed_other_scenario(acceptance):
    # the same seed giving the same scenario is checked against the stored files, written by
    # another process (test_stored_validation_files_regenerate_identically)
    assert acceptance[1] != acceptance[2] != acceptance[3]


def test_saturation_episode(plant):
    sc = random_scenario(4, saturation_episode=True, plant=plant)
    _check_form(sc)
    (t_sat,) = sc.saturation_segments_s
    assert any(e.t_s == t_sat and e.signal == "r2" for e in sc.events)
    rep = check_margin(sc, plant)
    assert rep.ok, rep.failures
    sat = [s for s in rep.segments if s.saturation]
    assert len(sat) == 1 and sat[0].y_capacity[0] > sat[0].segment.r[0]


def test_bad_seed():
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="seed must be an integer >= 0"):
            random_scenario(bad)


def test_stored_validation_set_is_complete_and_well_formed():
    files = sorted(validation_dir().glob("*.toml"))
    assert [p.name for p in files] == sorted(f"seed-{s}.toml" for s in VALIDATION_SEEDS)
    for seed in VALIDATION_SEEDS:
        sc = load_scenario(validation_path(seed))
        assert sc.name == f"seed-{seed}"
        assert sc.saturation_segments_s == ()
        _check_form(sc)


def test_stored_validation_files_regenerate_identically(tmp_path):
    write_validation_set(tmp_path, REGENERATED)
    for seed in REGENERATED:
        fresh = (tmp_path / f"seed-{seed}.toml").read_bytes()
        assert fresh == validation_path(seed).read_bytes(), seed


@pytest.mark.parametrize("seed", CHECKED_SUBSET)
def test_stored_validation_subset_obeys_the_margin_rule(seed, plant):
    rep = check_margin(load_scenario(validation_path(seed)), plant)
    assert rep.ok, rep.failures
