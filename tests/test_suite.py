"""The benchmark suite for any controller (refrig.benchmark.suite, refrig evaluate)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.noise import NOISE_LEVELS
from refrig.benchmark.scenario import VALIDATION_SEEDS
from refrig.benchmark.suite import expand_scenarios, suite_conditions, summarize_suite
from refrig.cli.main import main

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")


def test_scenario_sets_expand_and_bad_names_are_refused():
    val = expand_scenarios(["validation"])
    assert len(val) == len(VALIDATION_SEEDS) and val[0].endswith("seed-1001.toml")
    assert expand_scenarios(["pid2018", "pid2018", SCENARIO]) == [
        "pid2018", str(Path(SCENARIO).resolve())]
    with pytest.raises(ValueError, match="--scenarios 'nope': not a scenario set"):
        expand_scenarios(["nope"])
    with pytest.raises(ValueError, match="expected at least one"):
        expand_scenarios([])


def test_suite_conditions_order_and_ranges():
    conds = suite_conditions(["a", "b"], "sensor", 2, 1)
    assert [(c.scenario, c.kind, c.seed, c.variant) for c in conds] == [
        ("a", "clean", None, None), ("b", "clean", None, None),
        ("a", "sensor", 1, None), ("b", "sensor", 1, None),
        ("a", "sensor", 2, None), ("b", "sensor", 2, None),
        ("a", "variant", None, 1), ("b", "variant", None, 1)]
    assert conds[2].noise_std == NOISE_LEVELS["sensor"].sigma
    assert suite_conditions(["a"], "0.2,0.3", 1)[1].noise_std == (0.2, 0.3)
    with pytest.raises(ValueError, match="go together"):
        suite_conditions(["a"], "sensor", 0)
    with pytest.raises(ValueError, match=r"--plant-variants must be an integer in \[0, 50\]"):
        suite_conditions(["a"], plant_variants=51)


def test_summary_median_interval_and_counts():
    j = np.array([0.5, 0.8, 0.9, 1.2, 3.0])
    table = pd.DataFrame({"controller": "x", "kind": "clean", "ok": True, "unreachable": False,
                          "J_c1": j, "J_c2": j / 2})
    s = summarize_suite(table, "x").set_index(["kind", "against"])
    row = s.loc[("clean", "C1")]
    assert row["median"] == 0.9 and row["worst"] == 3.0 and row["below_1"] == 3
    assert row["median_low"] <= row["median"] <= row["median_high"]
    assert row["median_low"] >= j.min() and row["median_high"] <= j.max()
    assert s.loc[("clean", "C2"), "median"] == 0.45
    # seeded: the same interval every time
    again = summarize_suite(table, "x").set_index(["kind", "against"])
    assert again.loc[("clean", "C1"), "median_low"] == row["median_low"]
    # one kind only: 'all' is the same runs, so the same interval
    for ref in ("C1", "C2"):
        assert s.loc[("all", ref), "median_low"] == s.loc[("clean", ref), "median_low"]
        assert s.loc[("all", ref), "median_high"] == s.loc[("clean", ref), "median_high"]


def test_cli_evaluates_a_user_controller_from_the_current_folder(tmp_path, monkeypatch, capsys):
    (tmp_path / "mine_hold.py").write_text(
        "import numpy as np\n\nclass Hold:\n    def reset(self, y0, u0, scenario=None):\n"
        "        self.u = np.asarray(u0, float)\n\n    def step(self, t_s, y, r):\n"
        "        return self.u\n")
    monkeypatch.chdir(tmp_path)
    args = ["evaluate", "--controller", "mine_hold:Hold", "--scenarios", SCENARIO, "--noise",
            "sensor", "--noise-seeds", "1", "--workers", "1", "--no-progress",
            "--cache-dir", str(tmp_path / "cache"), "--json", "s.json", "--csv", "r.csv"]
    assert main(args) == 0
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["conditions"] == 2
    runs = pd.read_csv(tmp_path / "r.csv")
    assert set(runs["controller"]) == {"c1", "c2", "mine_hold.Hold"} and runs["ok"].all()
    # a second run reads the cache and gives the same summary
    assert main(args) == 0
    assert json.loads((tmp_path / "s.json").read_text()) == doc
    assert main(["evaluate", "--controller", "nope", "--no-progress"]) == 2
    assert "not registered" in capsys.readouterr().err


def test_cli_evaluate_outputs_never_replace_its_inputs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine_hold2.py").write_text("class Hold:\n    pass\n")
    before = (tmp_path / "mine_hold2.py").read_text()
    args = ["evaluate", "--controller", "mine_hold2:Hold", "--scenarios", SCENARIO,
            "--no-progress", "--csv", "mine_hold2.py"]
    assert main(args) == 2
    assert "would destroy the input" in capsys.readouterr().err
    assert (tmp_path / "mine_hold2.py").read_text() == before


def test_cli_evaluate_a_controller_fault_is_one_line_not_a_summary(tmp_path, monkeypatch,
                                                                   capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine_broken.py").write_text(
        "class Broken:\n    def reset(self, y0, u0, scenario=None):\n        pass\n\n"
        "    def step(self, t_s, y, r):\n        raise RuntimeError('boom')\n")
    args = ["evaluate", "--controller", "mine_broken:Broken", "--scenarios", SCENARIO,
            "--workers", "1", "--no-progress", "--cache-dir", str(tmp_path / "cache"),
            "--json", "s.json"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "1 of 1 runs failed in the controller's code" in err and "boom" in err
    assert not (tmp_path / "s.json").exists()
