"""The final test set (refrig.benchmark.final_test): its files are the generator's, and no search
or selection may use it (refrig tune, the noise seeds of a search, the choice of candidates)."""

import shutil

import pandas as pd
import pytest

from refrig.benchmark.final_test import (
    FINAL_TEST_SEEDS,
    final_test_path,
    final_test_scenarios,
)
from refrig.benchmark.scenario import (
    TRAINING_SEEDS,
    VALIDATION_SEEDS,
    load_scenario,
    random_scenario,
)
from refrig.cli.main import main
from refrig.report.final_test import summary
from refrig.tuning.conditions import check_training_noise_seeds
from refrig.tuning.search import SearchError
from refrig.tuning.selection import select_candidates
from refrig.tuning.validation import check_training_scenarios


def _schedule(scenario):
    m = scenario.to_mapping()
    m.pop("name"), m.pop("description")
    return m


def test_the_set_is_disjoint_from_the_others_and_stored_whole():
    assert not set(FINAL_TEST_SEEDS) & (set(VALIDATION_SEEDS) | set(TRAINING_SEEDS))
    assert len(final_test_scenarios()) == len(FINAL_TEST_SEEDS) == 50


@pytest.mark.parametrize("seed", [FINAL_TEST_SEEDS[0], FINAL_TEST_SEEDS[-1]])
def test_a_stored_final_scenario_is_the_generators(seed):
    assert _schedule(load_scenario(final_test_path(seed))) == _schedule(random_scenario(seed))


def test_a_search_may_not_use_a_final_test_scenario(tmp_path):
    with pytest.raises(SearchError, match="a final test scenario"):
        check_training_scenarios([str(final_test_path(3001))])
    with pytest.raises(SearchError, match="a final test scenario"):
        check_training_scenarios(["seed-3007"])
    copy = tmp_path / "mine.toml"  # a renamed copy is refused by its content
    shutil.copy(final_test_path(3002), copy)
    with pytest.raises(SearchError, match="the schedule of seed-3002.toml"):
        check_training_scenarios([str(copy)])
    check_training_scenarios(["pid2018"])  # a scenario of no judged set is fine


def test_a_search_may_not_train_on_the_final_tests_noise_seeds():
    with pytest.raises(ValueError, match="final test set's 3001-3050"):
        check_training_noise_seeds([5001, 3010])
    assert check_training_noise_seeds([5001, 5002]) == (5001, 5002)


def test_candidates_are_never_chosen_on_a_judged_set():
    with pytest.raises(ValueError, match="never on a set they are judged on"):
        select_candidates("rmpc", [(0, {})], set_name="test")


def test_refrig_tune_refuses_a_final_test_scenario_in_one_line(tmp_path, capsys):
    code = main(["tune", "--controller", "rmpc", "--trials", "1", "--scenario",
                 str(final_test_path(3003)), "--out", str(tmp_path / "best.toml"),
                 "--storage", str(tmp_path / "s.journal")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "a final test scenario" in err[0]
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_the_summary_counts_a_failed_run_as_not_below_one():
    runs = pd.DataFrame({"controller": ["a", "a", "a"], "kind": ["clean"] * 3,
                         "ok": [True, True, False], "solver_failures": [0, 1, 0],
                         "J_c2": [0.5, 1.5, float("nan")], "J_c1": [0.2, 0.3, float("nan")]})
    row = summary(runs).loc[("a", "clean")]
    assert (row["runs"], row["failed"], row["solver failures"], row["J < 1 vs C2"]) == (3, 1, 1, 1)
    assert row["median J vs C2"] == 1.0
