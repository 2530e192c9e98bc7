"""The search's conditions (:mod:`refrig.tuning.conditions`): the product of scenarios, noise
seeds and plant files; the references run with each condition's noise seed (common random
numbers); a condition whose plant cannot hold the scenario is left out of J and flagged; the
settings store noise, seeds and plant files and resume only on the same ones; ``refrig tune
--noise`` records them in the best file's provenance.

The evaluator tests run the fake FOPDT plant (tests/fakes.py) on the 300-s test scenario in a
thread pool, through a worker that records the specs it is given; the CLI test runs the
project's plant on the same scenario.
"""

from __future__ import annotations

import math
import threading
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.noise import NOISE_LEVELS
from refrig.benchmark.sweeps import DEFAULT_PLANT, RunOutcome, RunSpec, run_spec
from refrig.benchmark.uncertainty import Condition, condition_product
from refrig.cli.main import main
from refrig.plant.variants import write_parameter_file
from refrig.tuning.conditions import (
    JUDGED_VARIANT_SEEDS,
    RESERVED_NOISE_SEEDS,
    check_training_noise_seeds,
    parse_seed_list,
)
from refrig.tuning.evaluation import Evaluator, aggregate
from refrig.tuning.guideline import PAPER_PARAMS, j_values
from refrig.tuning.space import SearchError
from refrig.tuning.storage import SearchSettings, open_study

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
FAKE_PLANT = "fakes:FakeFOPDTPlant"
SENSOR = NOISE_LEVELS["sensor"].sigma
#: Training noise seeds: above every seed the judged sets use (RESERVED_NOISE_SEEDS).
SEEDS = (5001, 5002)


def test_the_product_is_clean_then_noisy_then_on_each_plant_file():
    conds = condition_product(["a", "b"], SENSOR, SEEDS, ["v1.toml", "v2.toml"])
    assert [(c.scenario, c.seed, c.plant_params) for c in conds] == [
        ("a", None, None), ("b", None, None),
        ("a", 5001, None), ("b", 5001, None), ("a", 5002, None), ("b", 5002, None),
        ("a", None, "v1.toml"), ("b", None, "v1.toml"),
        ("a", None, "v2.toml"), ("b", None, "v2.toml")]
    assert all(c.noise_std == SENSOR for c in conds if c.seed is not None)
    assert all(c.noise_std is None for c in conds if c.seed is None)
    # without noise or files: each scenario clean, as Evaluator(scenarios=...) has it
    assert condition_product(["a"]) == (Condition("a"),)
    # a base plant file (one --plant-params): clean and noisy conditions on it
    assert {c.plant_params for c in condition_product(["a"], 0.1, [5001], plant_params="p")} \
        == {"p"}
    with pytest.raises(ValueError, match="noise and noise seeds go together"):
        condition_product(["a"], SENSOR, ())
    with pytest.raises(ValueError, match="noise seed exactly when"):
        Condition("a", seed=5001)
    with pytest.raises(ValueError, match=r"allowed range \[0, 10\]"):
        Condition("a", (0.05, -1.0), 5001)


def test_seed_lists_and_the_seeds_of_the_judged_sets():
    assert parse_seed_list("5001-5003, 5010") == (5001, 5002, 5003, 5010)
    for bad in ("", "5001-", "a", "5003-5001"):
        with pytest.raises(ValueError, match="--noise-seeds"):
            parse_seed_list(bad)
    assert check_training_noise_seeds(SEEDS) == SEEDS
    # pid2018's benchmark seeds 1..N and the validation family's, refused with the ranges
    for taken in ((1,), (5001, 3), (1001,), (1050,), (101,)):
        with pytest.raises(ValueError, match=r"judged sets .*1-1000.*1001-1050"):
            check_training_noise_seeds(taken)
    assert {1, 5, 1000, 1001, 1050} <= RESERVED_NOISE_SEEDS and 1051 not in RESERVED_NOISE_SEEDS
    with pytest.raises(ValueError, match="at least one"):
        check_training_noise_seeds(())
    with pytest.raises(ValueError, match="appears twice"):
        check_training_noise_seeds((5001, 5001))
    with pytest.raises(ValueError, match="allowed range"):
        check_training_noise_seeds((-1,))


class Recorder:
    """A worker that records every spec and runs it on the fake plant.

    A spec on the default plant or on a plant file (which needs the default plant) runs the
    fake plant too (the project's plant is not run in threads); a file named ``weak*`` stands
    for a plant that cannot hold the scenario (the outcome run_spec gives then: failed,
    ``UnreachableStart``)."""

    def __init__(self):
        self.specs: list[RunSpec] = []
        self._lock = threading.Lock()

    def __call__(self, spec: RunSpec) -> RunOutcome:
        with self._lock:
            self.specs.append(spec)
        if spec.plant == FAKE_PLANT:
            return run_spec(spec)
        if spec.plant_params is not None and Path(spec.plant_params).name.startswith("weak"):
            return RunOutcome(spec=spec, ok=False, error="UnreachableStart: no steady state "
                              "holds the initial references")
        fake = RunSpec.make(spec.controller, scenario=spec.scenario, plant=FAKE_PLANT,
                            noise_std=spec.noise_std, seed=spec.seed, **spec.kwargs)
        return replace(run_spec(fake), spec=spec)


def evaluator(conditions, worker, plant=FAKE_PLANT, pool=None):
    return Evaluator(conditions=conditions, plant=plant, executor=pool, cache=False,
                     worker=worker)


def test_the_references_of_a_noisy_condition_share_its_seed():
    rec = Recorder()
    conds = condition_product([SCENARIO], SENSOR, SEEDS)
    with ThreadPoolExecutor(2) as pool:
        res = evaluator(conds, rec, pool=pool).evaluate([PAPER_PARAMS])[0]
    assert res.fail_reason is None
    by_seed: dict = {}
    for s in rec.specs:
        by_seed.setdefault(s.seed, set()).add((s.controller, s.noise_std))
    # every seed (None: clean) has its controller run and both references, same noise
    assert set(by_seed) == {None, *SEEDS}
    for seed, runs in by_seed.items():
        noise = None if seed is None else SENSOR
        assert runs == {("c1", noise), ("c2", noise), ("rmpc", noise)}
    rows = pd.DataFrame(res.per_scenario)
    assert list(rows.noise_seed.fillna(0)) == [0, *SEEDS]
    assert not rows.unreachable.any()
    # the noise changes J, and each condition's J is its own (two seeds, two values)
    assert len(set(rows.J_c2)) == 3
    assert res.J["J_c2"] == pytest.approx(np.mean(rows.J_c2), rel=1e-12)
    # J on the true outputs: a seed's J is the ratio of the true-output indices of the three
    # runs under that seed; the measured ones carry the noise floor (a larger IAE)
    runs = {k: run_spec(conds[1].spec(k, FAKE_PLANT, **p)) for k, p in
            (("c1", {}), ("c2", {}), ("rmpc", {**PAPER_PARAMS, "keep_predictions": False}))}
    refs = {k: runs[k].indices for k in ("c1", "c2")}
    assert rows.J_c2.iloc[1] == j_values(runs["rmpc"], refs)["J_c2"]
    assert runs["c2"].indices["IAE1"] < runs["c2"].indices_measured["IAE1"]


def test_a_condition_on_a_plant_that_cannot_hold_the_scenario_is_left_out(tmp_path):
    variant, weak = tmp_path / "variant.toml", tmp_path / "weak.toml"
    conds = condition_product([SCENARIO], SENSOR, SEEDS[:1], [variant, weak])
    rec = Recorder()
    with ThreadPoolExecutor(2) as pool:
        res = evaluator(conds, rec, plant=DEFAULT_PLANT, pool=pool).evaluate([PAPER_PARAMS])[0]
    rows = pd.DataFrame(res.per_scenario)
    assert res.fail_reason is None
    assert list(rows.unreachable) == [False, False, False, True]
    assert rows.plant_file.iloc[3] == str(weak) and math.isnan(rows.J_c2.iloc[3])
    held = rows[~rows.unreachable]
    assert res.J["J_c2"] == aggregate(list(held.J_c2), "mean")
    # the references ran on each plant file, with the condition's (clean) noise
    assert {(s.controller, s.plant_params) for s in rec.specs if s.plant_params} == {
        (k, str(f)) for k in ("c1", "c2", "rmpc") for f in (variant, weak)}
    # a set with no condition held is failed, with the reason
    with ThreadPoolExecutor(1) as pool:
        only_weak = evaluator([Condition(SCENARIO, plant_params=str(weak))], Recorder(),
                              plant=DEFAULT_PLANT, pool=pool).evaluate([PAPER_PARAMS])[0]
    assert "UnreachableStart" in only_weak.fail_reason
    assert all(math.isnan(v) for v in only_weak.J.values())


@pytest.fixture
def plant_files(tmp_path):
    """Two variants outside the judged ones (the files are hashed and read, not run)."""
    files = [tmp_path / "a.toml", tmp_path / "b.toml"]
    for seed, f in zip((5001, 5002), files, strict=True):
        write_parameter_file(seed, f)
    return [str(f) for f in files]


def test_settings_store_noise_seeds_and_plant_files_and_resume_only_on_them(tmp_path,
                                                                           plant_files):
    plain = SearchSettings(scenarios=(SCENARIO,), plant=DEFAULT_PLANT)
    on = SearchSettings(scenarios=(SCENARIO,), noise=list(SENSOR), noise_seeds=SEEDS,
                        plant_files=tuple(plant_files))
    for key in ("noise", "noise_seeds", "plant_files", "plant_files_sha256"):
        assert key not in plain.attrs()
    attrs = on.attrs()
    assert attrs.pop("noise") == list(SENSOR) and attrs.pop("noise_seeds") == list(SEEDS)
    assert [f["path"] for f in attrs.pop("plant_files")] == plant_files
    assert attrs == plain.attrs() and on.study_name == plain.study_name
    assert len(on.conditions()) == 1 + len(SEEDS) + len(plant_files)
    journal = tmp_path / "study.journal"
    open_study(on, journal)
    open_study(replace(on), journal)  # the same settings resume
    with pytest.raises(SearchError, match=r"other settings \(noise_seeds differ\)"):
        open_study(replace(on, noise_seeds=(5001, 5003)), journal)
    Path(plant_files[1]).write_text(Path(plant_files[1]).read_text() + "# edited\n")
    with pytest.raises(SearchError, match=r"other settings \(plant_files differ\)"):
        open_study(replace(on), journal)


@pytest.mark.parametrize(("kw", "match"), [
    ({"noise": SENSOR}, "--noise-seeds: expected at least one"),
    ({"noise_seeds": (5001,)}, "--noise-seeds needs --noise"),
    ({"noise": (0.0, 0.0), "noise_seeds": (5001,)}, r"--noise .*not both 0"),
    ({"noise": SENSOR, "noise_seeds": (3,)}, "noise seeds of the judged sets"),
    ({"plant_files": ("none.toml",)}, "--plant-params none.toml: cannot read it"),
])
def test_bad_condition_settings(kw, match):
    with pytest.raises(ValueError, match=match):
        SearchSettings(scenarios=(SCENARIO,), **kw)


def test_a_judged_variant_is_refused_whatever_its_name(tmp_path, plant_files):
    judged = tmp_path / "mine.toml"
    write_parameter_file(JUDGED_VARIANT_SEEDS[-1], judged)
    # its header names the seed: drop every comment, the values still say which variant it is
    judged.write_text("".join(line for line in judged.read_text().splitlines(keepends=True)
                              if not line.startswith("#")))
    with pytest.raises(ValueError, match=rf"{judged}: the plant variant of seed 50, one of "
                                         r"the judged variants \(seeds 1-50\)"):
        SearchSettings(plant_files=(plant_files[0], str(judged)))
    not_plant = tmp_path / "not.toml"
    not_plant.write_text("x = 1\n")
    with pytest.raises(ValueError, match=f"{not_plant}: not a plant parameter file"):
        SearchSettings(plant_files=(plant_files[0], str(not_plant)))


def test_bad_plant_file_combinations(plant_files):
    with pytest.raises(SearchError, match="is given twice"):
        SearchSettings(plant_files=(plant_files[0], plant_files[0]))
    with pytest.raises(SearchError, match="exclude each other"):
        SearchSettings(plant_files=tuple(plant_files), plant_params=plant_files[0])


def test_cli_tune_under_noise_records_the_conditions(tmp_path, capsys):
    out = tmp_path / "best.toml"
    args = ["tune", "--controller", "rmpc", "--trials", "2", "--workers", "1",
            "--batch-size", "2", "--seed", "3", "--scenario", SCENARIO, "--noise", "sensor",
            "--noise-seeds", "5001", "--no-cache", "--no-progress", "--out", str(out),
            "--trials-csv", str(tmp_path / "trials.csv")]
    assert main(args) == 0
    prov = tomllib.loads(out.read_text())["provenance"]
    assert prov["noise"] == list(SENSOR) and prov["noise_seeds"] == [5001]
    per = prov["per_condition"]
    assert [r.get("noise_seed") for r in per] == [None, 5001]
    assert all(r["unreachable"] is False and r["solver_failures"] == 0 for r in per)
    # J is the mean over the two conditions, and the noisy condition's J is not the clean one
    assert prov["J_c2"] == pytest.approx(np.mean([r["J_c2"] for r in per]), rel=1e-12)
    assert per[0]["J_c2"] != per[1]["J_c2"]
    trials = pd.read_csv(tmp_path / "trials.csv")
    assert len(trials) == 2 and (trials.state == "COMPLETE").all()
    capsys.readouterr()
    # the judged sets' seeds are refused in one line, nothing written
    bad = tmp_path / "bad.toml"
    refused = [str(bad) if a == str(out) else "101" if a == "5001" else a for a in args]
    assert main(refused) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--noise-seeds: seed(s) 101 are the noise seeds" in err
    assert not bad.exists()


def test_recheck_stored_rebuilds_the_conditions_of_the_provenance(tmp_path):
    # a search under noise on two plant files: the stored J is reproduced from the provenance
    # alone (its noise, seeds and files), and an edited plant file is refused
    from refrig.tuning.validation import recheck_stored

    files = [tmp_path / "v101.toml", tmp_path / "v102.toml"]
    for seed, f in zip((101, 102), files, strict=True):
        write_parameter_file(seed, f)
    out = tmp_path / "best.toml"
    args = ["tune", "--controller", "rmpc", "--trials", "1", "--workers", "1",
            "--batch-size", "1", "--seed", "3", "--scenario", SCENARIO, "--noise", "sensor",
            "--noise-seeds", "5001", "--plant-params", str(files[0]), "--plant-params",
            str(files[1]), "--no-progress", "--cache-dir", str(tmp_path / "cache"),
            "--out", str(out)]
    assert main(args) == 0
    res = recheck_stored(out, cache=False)
    assert len(res.per_scenario) == 4   # clean, one noise seed, two plant files
    files[1].write_text(files[1].read_text() + "\n# edited\n")
    with pytest.raises(SearchError, match="changed since the study ran on it"):
        recheck_stored(out, cache=False)
