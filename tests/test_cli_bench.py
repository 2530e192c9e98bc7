"""``refrig simulate`` and ``refrig benchmark`` on the fake plant, and their error handling."""

import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.runner import COLUMNS
from refrig.benchmark.scenario import load_scenario
from refrig.cli.main import main
from refrig.paths import SCENARIOS_DIR
from refrig.plant.signals import RANGES

FAKE = ["--plant", "fakes:FakeFOPDTPlant"]
TEST, REF1, REF2 = "fakes:FakeC1Tight", "fakes:FakeC1", "open-loop"
SCENARIO = load_scenario("pid2018")
RAW_KEYS = ["IAE1", "IAE2", *SCENARIO.ritae_keys(), "IAVU1", "IAVU2"]
KEYS = [f"R{k}" for k in RAW_KEYS] + ["J"]


# --- an independent computation of the indices from a CSV record --------------------------------
# Written from the definitions (the benchmark chapter) directly with pandas, sharing no code with
# refrig.benchmark.indices; the windows are the scenario's.

WINDOWS = {key: (w.output, w.t_c_s) for key, w in zip(SCENARIO.ritae_keys(), SCENARIO.ritae)}
W = {k: {"IAE": 1.0, "ITA": 0.75, "IAV": 0.25}[k[:3]] for k in RAW_KEYS}


def indices_from_csv(path, Ts=1.0):
    df = pd.read_csv(path)
    out = {}
    for i in (1, 2):
        out[f"IAE{i}"] = (df[f"r{i}"] - df[f"y{i}"]).abs().sum() * Ts
    for key, (i, tc) in WINDOWS.items():
        win = df[(df["t"] >= tc) & (df["t"] <= tc + SCENARIO.ritae_window_s)]
        out[key] = ((win["t"] - tc) * (win[f"r{i}"] - win[f"y{i}"]).abs()).sum() * Ts
    for j in (1, 2):
        out[f"IAVU{j}"] = df[f"u{j}"].diff().abs().sum()
    return out


def relative_from_csv(test_csv, ref_csv):
    a, b = indices_from_csv(test_csv), indices_from_csv(ref_csv)
    rel = {f"R{k}": a[k] / b[k] for k in a}
    rel["J"] = sum(W[k] * rel[f"R{k}"] for k in a) / sum(W.values())
    return rel


@pytest.fixture(scope="module")
def bench_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench")
    csv = {}
    for name, spec in (("test", TEST), ("ref1", REF1), ("ref2", REF2)):
        csv[name] = folder / f"{name}.csv"
        code = main(["simulate", "--controller", spec, *FAKE, "--noise", "0.01", "--seed", "4",
                     "--out", str(csv[name])])
        assert code == 0
    report = folder / "report.json"
    runs = folder / "runs"
    runs.mkdir()
    code = main(["benchmark", "--controller", TEST, "--against", REF1, REF2, *FAKE,
                 "--noise", "0.01", "--seed", "4", "--json", str(report), "--csv-dir",
                 str(runs)])
    assert code == 0
    return csv, json.loads(report.read_text()), runs


def test_simulate_writes_the_record(bench_files):
    csv, _, _ = bench_files
    df = pd.read_csv(csv["test"])
    assert list(df.columns) == list(COLUMNS) and len(df) == SCENARIO.n_steps + 1
    ol = pd.read_csv(csv["ref2"])
    assert (ol["u1"] == SCENARIO.u0[0]).all() and (ol["u2"] == SCENARIO.u0[1]).all()


def test_json_has_the_issue_keys(bench_files):
    _, report, _ = bench_files
    assert set(report["relative"]) == {REF1, REF2}
    for ref in (REF1, REF2):
        assert list(report["relative"][ref]) == KEYS
    assert set(report["raw"]) == {TEST, REF1, REF2}
    assert list(report["raw"][TEST]) == RAW_KEYS
    assert [w["t_c_s"] for w in report["scenario"]["ritae"]] == [w.t_c_s for w in SCENARIO.ritae]
    assert {k: report["weights"][f"R{k}"] for k in RAW_KEYS} == W
    # The open-loop reference moves no input: its IAVU is 0 and the ratio is written as null.
    assert report["relative"][REF2]["RIAVU1"] is None and report["relative"][REF2]["J"] is None


def test_independent_recomputation_matches_json(bench_files):
    csv, report, runs = bench_files
    for name, spec in (("test", TEST), ("ref1", REF1), ("ref2", REF2)):
        ours = indices_from_csv(csv[name])
        for key, value in report["raw"][spec].items():
            assert ours[key] == pytest.approx(value, rel=1e-9, abs=0), (spec, key)
    rel = relative_from_csv(csv["test"], csv["ref1"])
    for key in KEYS:
        assert rel[key] == pytest.approx(report["relative"][REF1][key], rel=1e-9), key
    # The records written by benchmark are those of simulate (same noise seed).
    for name, spec in (("test", TEST), ("ref1", REF1)):
        pd.testing.assert_frame_equal(
            pd.read_csv(runs / report["runs"][spec]["csv"]), pd.read_csv(csv[name])
        )


def test_benchmark_prints_the_table(bench_files, capsys, tmp_path):
    code = main(["benchmark", "--controller", TEST, "--against", REF1, *FAKE])
    assert code == 0
    out = capsys.readouterr().out
    for key in KEYS:
        assert key in out
    assert f"vs {REF1}" in out
    assert list(tmp_path.iterdir()) == []


def test_self_comparison_is_one(capsys):
    code = main(["benchmark", "--controller", REF1, "--against", REF1, *FAKE])
    assert code == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(("RI", "J"))]
    assert len(lines) == 9 and all(ln.split()[-1] == "1.0000" for ln in lines)


def _bad_scenario(tmp_path):
    """pid2018 with its last condenser-flow event set to 0.5 kg/s, outside the signal's range;
    returns the file and the 1-based number of that events entry."""
    text = (SCENARIOS_DIR / "pid2018.toml").read_text()
    entry = max(i for i, e in enumerate(SCENARIO.events, 1) if e.signal == "msec_cond_kg_s")
    blocks = re.split(r"(?m)^\[\[events\]\]$", text)  # blocks[i] is events entry i
    assert 'signal = "msec_cond_kg_s"' in blocks[entry]
    blocks[entry] = re.sub(r"(?m)^value = .*$", "value = 0.5", blocks[entry], count=1)
    bad = tmp_path / "bad.toml"
    bad.write_text("[[events]]".join(blocks))
    assert len(blocks) == len(SCENARIO.events) + 1
    assert not RANGES["msec_cond_kg_s"].contains(0.5)
    return bad, entry


def test_bad_scenario_exit_2_nothing_written(tmp_path):
    bad, entry = _bad_scenario(tmp_path)
    out_json = tmp_path / "r.json"
    out_csv = tmp_path / "r.csv"
    for argv in (
        ["benchmark", "--controller", "open-loop", "--against", "open-loop", "--scenario",
         str(bad), "--json", str(out_json)],
        ["simulate", "--controller", "open-loop", "--scenario", str(bad), "--out", str(out_csv)],
    ):
        result = subprocess.run([sys.executable, "-m", "refrig", *argv], capture_output=True,
                                text=True, timeout=120, check=False)
        assert result.returncode == 2, result.stderr
        msg = result.stderr
        assert str(bad) in msg and f"events entry {entry}" in msg and "msec_cond_kg_s" in msg
        assert RANGES["msec_cond_kg_s"].describe() in msg and "Traceback" not in msg
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--controller", "nope"], "unknown controller 'nope'"),
        (["--controller", "open-loop", "--noise", "0.1"], "--noise needs --seed"),
        (["--controller", "open-loop", "--noise", "x", "--seed", "1"], "expected SIGMA"),
        (["--controller", "open-loop", "--seed", "1"], "--seed is given without --noise"),
        # Opening the valve fully takes the fake superheat below its 13 K limit in the third
        # step (the valve acts after one sample of delay).
        (["--controller", "fakes:FullValve", "--plant", "fakes:FakeFragilePlant"],
         "plant left its valid region in the step from t = 2 s"),
        (["--controller", "open-loop", "--scenario", "nonexistent"], "no such scenario file"),
    ],
)
def test_errors_exit_2_nothing_written(argv, message, tmp_path, capsys):
    out = tmp_path / "x.csv"
    if "--plant" not in argv:
        argv = [*argv, *FAKE]
    code = main(["simulate", *argv, "--out", str(out)])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_output_folder_must_exist(tmp_path, capsys):
    code = main(["simulate", "--controller", "open-loop", *FAKE, "--out",
                 str(tmp_path / "no" / "x.csv")])
    assert code == 2
    assert "does not exist" in capsys.readouterr().err
    code = main(["benchmark", "--controller", "open-loop", "--against", "open-loop", *FAKE,
                 "--csv-dir", str(tmp_path / "missing")])
    assert code == 2


def test_noise_is_the_same_for_all_runs(bench_files):
    csv, _, _ = bench_files
    a, b = pd.read_csv(csv["test"]), pd.read_csv(csv["ref2"])
    np.testing.assert_allclose(a["y1"] - a["y1_true"], b["y1"] - b["y1_true"], atol=1e-12)
