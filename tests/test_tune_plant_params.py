"""``refrig tune`` and ``refrig tune-validate`` on a plant variant (``--plant-params``): the runs
are on the variant, the search records the file in its settings and the best file's provenance,
a study is resumed only with the same file, a variant that cannot hold the scenario is reported.

The runs are real (``--plant-params`` builds the project's plant) on the first 160 s of pid2018
(its first event, the r1 step at 100 s, and 60 s after it), so that J against C1 and C2 is a
ratio of settled responses rather than of noise-free zeros.
"""

from __future__ import annotations

import math
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import optuna
import pandas as pd
import pytest

from refrig.benchmark.mismatch import PlantFile
from refrig.benchmark.registry import controller_options
from refrig.benchmark.scenario import load_scenario, write_scenario
from refrig.cli.main import main
from refrig.cli.run import EXIT_UNREACHABLE
from refrig.control.parameters import params_toml
from refrig.plant.equations import PlantParameters
from refrig.plant.variants import parameter_file_text, write_parameter_file
from refrig.tuning.evaluation import Evaluator
from refrig.tuning.guideline import PAPER_PARAMS
from refrig.tuning.storage import SearchSettings, open_storage

#: Variant seeds whose plants hold pid2018's initial references (tests/test_variants.py runs 3).
SEED, OTHER_SEED = 3, 4


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("tunevar")
    short = write_scenario(load_scenario("pid2018").head(160.0), root / "short.toml")
    variant, other = root / "plant.toml", root / "other.toml"
    write_parameter_file(SEED, variant)
    write_parameter_file(OTHER_SEED, other)
    # 70 % of the displacement: cannot hold pid2018's initial references (tests/test_variants.py)
    nominal = PlantParameters.load()
    weak = root / "weak.toml"
    weak.write_text(parameter_file_text(replace(
        nominal, comp_displacement_m3=0.7 * nominal.comp_displacement_m3)))
    # compile each plant once here: on a cold cache a compile prints a warning line, which would
    # precede the one-line messages the tests read
    for path in (variant, other, weak):
        PlantFile(path).plant.steady_state(load_scenario(str(short)).u0,
                                           load_scenario(str(short)).d0)
    return {"short": str(short), "variant": variant, "other": other, "weak": weak}


def tune_args(tmp_path, files, trials, plant):
    return ["tune", "--controller", "rmpc", "--trials", str(trials), "--workers", "1",
            "--batch-size", "2", "--seed", "5", "--scenario", files["short"],
            "--plant-params", str(plant), "--no-cache", "--no-progress",
            "--storage", str(tmp_path / "study.journal"), "--out", str(tmp_path / "best.toml"),
            "--trials-csv", str(tmp_path / "trials.csv")]


def test_settings_without_a_plant_file_are_todays(files):
    plain = SearchSettings(scenarios=(files["short"],))
    on = SearchSettings(scenarios=(files["short"],), plant_params=str(files["variant"]))
    assert "plant_params" not in plain.attrs() and plain.plant_params_sha256 is None
    with_file = on.attrs()
    assert with_file.pop("plant_params") == {"path": str(files["variant"]),
                                             "sha256": on.plant_params_sha256}
    assert with_file == plain.attrs()
    assert len(on.plant_params_sha256) == 64
    assert SearchSettings(plant_params=str(files["other"])).attrs() != on.attrs()


def test_tune_on_a_variant_records_it_and_resumes_only_with_it(tmp_path, files, capsys):
    assert main(tune_args(tmp_path, files, 2, files["variant"])) == 0
    trials = pd.read_csv(tmp_path / "trials.csv")
    assert len(trials) == 2 and (trials.state == "COMPLETE").all()
    assert trials.J_c2.map(math.isfinite).all() and (trials.J_c2 > 0).all()
    best = tomllib.loads((tmp_path / "best.toml").read_text())["provenance"]
    sha = SearchSettings(plant_params=str(files["variant"])).plant_params_sha256
    assert best["plant_params"] == {"path": str(files["variant"]), "sha256": sha}
    storage = open_storage(tmp_path / "study.journal")
    study = optuna.load_study(study_name="rmpc-tpe-seed5", storage=storage)
    assert study.user_attrs["settings"]["plant_params"]["sha256"] == sha
    # the variant changes the runs: the paper's parameters (trial 0) on the nominal plant
    nominal = Evaluator(scenarios=[files["short"]], executor=ThreadPoolExecutor(1), cache=False)
    j_nominal = nominal.evaluate([PAPER_PARAMS])[0].J["J_c2"]
    assert trials.J_c2.iloc[0] != j_nominal
    capsys.readouterr()
    # resuming with another plant file is refused in one line, and nothing is written
    before = (tmp_path / "best.toml").read_bytes()
    assert main(tune_args(tmp_path, files, 3, files["other"])) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "made with other settings (plant_params differ)" in err
    assert (tmp_path / "best.toml").read_bytes() == before


def test_tune_on_a_plant_that_cannot_hold_the_scenario(tmp_path, files, capsys):
    assert main(tune_args(tmp_path, files, 2, files["weak"])) == EXIT_UNREACHABLE
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"refrig tune: unreachable: {files['weak']}")
    assert not (tmp_path / "study.journal").exists() and not (tmp_path / "best.toml").exists()


def test_the_evaluator_fails_a_set_on_an_unreachable_plant(files):
    ev = Evaluator(scenarios=[files["short"]], plant_params=str(files["weak"]),
                   executor=ThreadPoolExecutor(1), cache=False)
    res = ev.evaluate([PAPER_PARAMS])[0]
    assert res.fail_reason.startswith(f"{files['short']}, on {files['weak']}: UnreachableStart:")
    assert all(math.isnan(v) for v in res.J.values())


def test_tune_validate_on_a_variant(tmp_path, files, capsys):
    scen = tmp_path / "validation"
    scen.mkdir()
    text = Path(files["short"]).read_text()
    (scen / "seed-1001.toml").write_text(text)
    tuned = tmp_path / "tuned.toml"
    tuned.write_text(params_toml("rmpc", {**PAPER_PARAMS, "N_u": 3}, controller_options("rmpc")))
    guideline = tmp_path / "guideline.toml"
    guideline.write_text(params_toml("rmpc", {**PAPER_PARAMS, "K_I": (0.5, 0.5)},
                                     controller_options("rmpc")))
    out = tmp_path / "validation.csv"
    args = ["tune-validate", "--tuned", str(tuned), "--guideline", str(guideline),
            "--scenario-dir", str(scen), "--workers", "1", "--plant-params",
            str(files["variant"]), "--cache-dir", str(tmp_path / "cache"), "--out", str(out)]
    assert main(args) == 0
    table = pd.read_csv(out)
    assert sorted(table.params) == ["guideline", "paper", "tuned"]
    assert table.J_c2.notna().all() and (table.J_c2 > 0).all()
    assert "median" in capsys.readouterr().out
    # the guideline procedure runs on the nominal plant only: a missing file is refused
    missing = [str(tmp_path / "none.toml") if a == str(guideline) else a for a in args]
    assert main(missing) == 2
    assert "guideline procedure runs on the default plant only" in capsys.readouterr().err
    # a plant that cannot hold any validation scenario: one line, exit 3, nothing written
    weak_out = tmp_path / "weak.csv"
    weak = [str(files["weak"]) if a == str(files["variant"]) else
            str(weak_out) if a == str(out) else a for a in args]
    assert main(weak) == EXIT_UNREACHABLE
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"refrig tune-validate: unreachable: {files['weak']}")
    assert not weak_out.exists()


def test_tune_front_on_a_variant(tmp_path, files, capsys):
    # two trials of a one-scenario study, run on the short scenario on the variant: the table's
    # J are the runs' J against C2 on that variant, and a plant that cannot hold it is exit 3
    from refrig.tuning.space import from_params

    point = from_params(PAPER_PARAMS, "rmpc")
    trials = pd.DataFrame([{"number": n, "state": "COMPLETE", **point,
                            "N_u": nu, "J_c2": 0.5} for n, nu in ((0, 3), (1, 5))])
    csv = tmp_path / "trials.csv"
    trials.to_csv(csv, index=False)
    out = tmp_path / "front.csv"
    args = ["tune-front", "--trials-csv", str(csv), "--max-J", "1", "--scenario",
            files["short"], "--workers", "1", "--plant-params", str(files["variant"]),
            "--cache-dir", str(tmp_path / "cache"), "--out", str(out)]
    assert main(args) == 0
    front = pd.read_csv(out)
    ev = Evaluator(scenarios=(files["short"],), plant_params=str(files["variant"]),
                   executor=ThreadPoolExecutor(1), cache_dir=tmp_path / "cache")
    direct = ev.evaluate([{**PAPER_PARAMS, "N_u": 3}])[0].J["J_c2"]
    # the same runs; the two paths differ only in rounding (1e-12 relative seen)
    assert front.set_index("number").loc[0, "median"] == pytest.approx(direct, rel=1e-9)
    weak_out = tmp_path / "weak.csv"
    weak = [str(files["weak"]) if a == str(files["variant"]) else
            str(weak_out) if a == str(out) else a for a in args]
    assert main(weak) == EXIT_UNREACHABLE
    assert "refrig tune-front: unreachable" in capsys.readouterr().err
    assert not weak_out.exists()
