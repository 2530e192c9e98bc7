"""The noise-and-mismatch sets (refrig.benchmark.uncertainty), the choice among candidates
(refrig.tuning.selection) and the study's stored form (refrig.report.noise_mismatch)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.noise import NOISE_LEVELS
from refrig.benchmark.scenario import VALIDATION_SEEDS
from refrig.benchmark.uncertainty import (
    NOISE_SEEDS,
    SCENARIO_SEEDS,
    SETS,
    VARIANT_SEEDS,
    Condition,
    check_variant_files,
    run_conditions,
    set_conditions,
    summarize,
    variant_file,
    write_variant_files,
)
from refrig.tuning.selection import choose, top_trials

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")


def test_the_three_sets_share_no_scenario_noise_seed_or_variant():
    conds = {name: set_conditions(name) for name in SETS}
    for a in SETS:
        for b in SETS:
            if a >= b:
                continue
            assert not {c.scenario for c in conds[a]} & {c.scenario for c in conds[b]}
            assert not ({c.seed for c in conds[a]} & {c.seed for c in conds[b]}) - {None}
            assert not ({c.variant for c in conds[a]} & {c.variant for c in conds[b]}) - {None}
    # the test set's validation scenarios run at their own seeds, none of the other sets'
    val = [c for c in conds["test"] if c.scenario != "pid2018"]
    assert [c.seed for c in val] == list(VALIDATION_SEEDS)
    assert not set(VALIDATION_SEEDS) & set(NOISE_SEEDS["training"] + NOISE_SEEDS["selection"])


def test_set_shapes():
    train = set_conditions("training")
    assert len(train) == len(SCENARIO_SEEDS["training"]) * (
        1 + len(NOISE_SEEDS["training"]) + len(VARIANT_SEEDS["training"]))
    assert sorted({c.variant for c in train if c.kind == "variant"}) == list(
        VARIANT_SEEDS["training"])
    test = set_conditions("test", validation=False)
    kinds = pd.Series([c.kind for c in test]).value_counts().to_dict()
    assert kinds == {"clean": 1, "sensor": 5, "sensor-4x": 5, "variant": 50}
    four = next(c for c in test if c.kind == "sensor-4x")
    np.testing.assert_allclose(four.noise_std, 4 * np.array(NOISE_LEVELS["sensor"].sigma))
    with pytest.raises(ValueError, match="set must be one of"):
        set_conditions("validation")


def test_condition_kind_and_variant_are_read_from_its_fields():
    sensor, four = NOISE_LEVELS["sensor"].sigma, NOISE_LEVELS["sensor-4x"].sigma
    assert Condition("pid2018").kind == "clean"
    assert Condition("pid2018", sensor, 1).kind == "sensor"
    assert Condition("pid2018", four, 1).kind == "sensor-4x"
    assert Condition("pid2018", (0.3, 0.3), 1).kind == "noise"
    on = Condition("pid2018", plant_params=str(variant_file(7)))
    assert on.kind == "variant" and on.variant == 7
    assert Condition("pid2018", plant_params="mine.toml").variant is None
    with pytest.raises(ValueError, match="noise seed exactly when it has a noise"):
        Condition("pid2018", sensor)
    spec = on.spec("rmpc", N_u=5)
    assert spec.plant_params == str(variant_file(7)) and spec.noise_std is None
    assert spec.kwargs == {"N_u": 5}


def test_training_set_is_what_refrig_tune_builds_from_the_makefiles_options():
    # the noise-tuning target's options, read from the Makefile, give the training set
    from refrig.paths import REPO_ROOT
    from refrig.tuning.conditions import check_training_noise_seeds, check_training_plant_files

    text = (REPO_ROOT / "Makefile").read_text()
    block = text[text.index("noise-tuning:"):].split("\n\n")[0]
    seeds = re.search(r"--noise-seeds (\S+)", block)[1]
    assert tuple(int(s) for s in seeds.split(",")) == NOISE_SEEDS["training"]
    assert re.findall(r"variant-(\d{4})\.toml", block) == [f"{v:04d}" for v in
                                                         VARIANT_SEEDS["training"]]
    assert re.findall(r"seed-(\d{4})\.toml", block) == [str(s) for s in
                                                      SCENARIO_SEEDS["training"]]
    # and the search's own checks accept it: no judged noise seed, no judged variant
    check_training_noise_seeds(NOISE_SEEDS["training"] + NOISE_SEEDS["selection"])
    check_training_plant_files([variant_file(v) for v in
                                VARIANT_SEEDS["training"] + VARIANT_SEEDS["selection"]])


def test_stored_variants_are_those_of_their_seeds(tmp_path):
    # the committed files are what `refrig data variants` writes now
    assert check_variant_files() == []
    write_variant_files([3, 4], tmp_path)
    (tmp_path / "variant-0004.toml").write_text("x = 1\n")
    assert check_variant_files([3, 4, 5], tmp_path) == [
        f"{tmp_path / 'variant-0004.toml'}: differs from the variant of seed 4",
        f"{tmp_path / 'variant-0005.toml'}: missing"]


def test_run_conditions_common_noise_and_relative_indices():
    conds = [Condition(SCENARIO), Condition(SCENARIO, NOISE_LEVELS["sensor"].sigma, 7)]
    table = run_conditions({"c1 again": ("c1", {})}, conds, progress=False)
    assert list(table["controller"]) == ["c1", "c2", "c1 again"] * 2
    # the same controller in the same condition gives the same run: J against itself is 1
    # exactly, and C1 against C1 too
    again = table[table["controller"] == "c1 again"]
    np.testing.assert_allclose(again["J_c1"], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(table.loc[table["controller"] == "c2", "J_c2"], 1.0, atol=1e-12)
    # under noise the measured-output J differs from the true-output one; clean they agree
    c2 = table[table["controller"] == "c2"].set_index("kind")
    assert c2.loc["clean", "J_c1"] == pytest.approx(c2.loc["clean", "J_c1_measured"], abs=1e-12)
    assert c2.loc["sensor", "J_c1"] != pytest.approx(c2.loc["sensor", "J_c1_measured"], rel=1e-3)
    s = summarize(table)
    assert set(s["kind"]) == {"clean", "sensor"} and (s["failed"] == 0).all()


def test_top_trials_and_choose():
    trials = pd.DataFrame({
        "number": [0, 1, 2, 3], "state": ["COMPLETE", "FAIL", "COMPLETE", "COMPLETE"],
        "value": [0.9, np.nan, 0.5, 0.7],
        "W_y_ratio": [1.0, 2.0, 3.0, 4.0], "N_p_s": [10.0, 11, 12, 13], "N_u": [5, 6, 7, 8],
        "sigma_d_1": [0.05] * 4, "sigma_d_2": [0.1] * 4, "floor_scale": [1.0, 0.5, 0.1, 0.01],
        "W_du_1": [1e-6] * 4, "W_du_2": [1e-3] * 4})
    top = top_trials(trials, "ofmpc-adaptive", 2)
    assert [n for n, _ in top] == [2, 3]
    assert top[0][1]["W_y"] == (3.0, 1.0) and top[0][1]["N_u"] == 7
    # the floor's scale multiplies (0.01 °C, 0.01 K)
    assert top[0][1]["sigma_y_floor"] == pytest.approx((1e-3, 1e-3), rel=1e-12)
    assert top[0][1]["sigma_d"] == (0.05, 0.1) and top[0][1]["W_du"] == (1e-6, 1e-3)
    with pytest.raises(ValueError, match="no column 'W_du_1'"):
        top_trials(trials.drop(columns="W_du_1"), "ofmpc-adaptive", 2)
    with pytest.raises(ValueError, match="--top must be an integer >= 1"):
        top_trials(trials, "ofmpc-adaptive", 0)
    sel = pd.DataFrame({"trial": [2, 3, 0], "mean_J_c2": [0.6, 0.5, 0.4],
                        "failed": [0, 0, 1], "solver_failures": [0, 0, 0]})
    assert choose(sel) == 3   # trial 0 is lower but failed a run
    with pytest.raises(ValueError, match="every candidate"):
        choose(sel.assign(failed=1))
