"""``refrig scenario random|check|validation``: exit codes, printed tables, files and bad input.

In-process through :func:`refrig.cli.main.main`; the plant is built once per process. A check
costs a steady-state solve per segment (and a capacity solve where none exists), a random
scenario a few seconds.
"""

import pytest

from refrig.benchmark.scenario import load_scenario, validation_path
from refrig.cli.main import main
from refrig.cli.scenario import EXIT_RULE_FAILS


def test_check_pid2018_passes(capsys):
    assert main(["scenario", "check", "pid2018"]) == 0
    out = capsys.readouterr().out
    assert "pid2018: the margin rule holds in all 9 segments" in out
    assert "saturation segment [540, 700): at N = 50 Hz" in out
    assert "N margin (Hz)" in out  # the table is printed


def test_check_capacity_stress_fails_naming_the_segments(capsys):
    assert main(["scenario", "check", "capacity-stress"]) == EXIT_RULE_FAILS == 4
    out = capsys.readouterr().out
    assert "capacity-stress: the margin rule fails in 7 place(s):" in out
    for seg in ("[100, 300)", "[300, 540)", "[540, 700)", "[840, 1000)", "[1000, 1140)",
                "[1140, 1300)", "[1300, 1400)"):
        assert f"  {seg}: no steady state meets both references" in out
    assert "[700, 840):" not in out


def test_random_writes_a_scenario_that_loads_and_checks(tmp_path, capsys):
    out = tmp_path / "s.toml"
    assert main(["scenario", "random", "--seed", "1003", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    sc = load_scenario(out)  # a generated file loads like any other scenario
    assert sc == load_scenario(validation_path(1003))  # the stored validation file, same seed
    assert main(["scenario", "check", str(out)]) == 0


@pytest.mark.parametrize("argv, words", [
    (["scenario", "random", "--seed", "-4", "--out", "{tmp}/a.toml"], "--seed = -4: must be"),
    (["scenario", "random", "--seed", "1", "--out", "{tmp}/no/a.toml"], "--out"),
    (["scenario", "random", "--seed", "1", "--out", "{tmp}"], "--out"),
    (["scenario", "check", "{tmp}/missing.toml"], "no such scenario file"),
    (["scenario", "check", "{tmp}/bad.toml"], "saturation_segments_s entry 1"),
    (["scenario", "validation", "--out-dir", "{tmp}/no"], "does not exist"),
    (["scenario"], "an action is required"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, argv, words):
    (tmp_path / "bad.toml").write_text(
        validation_path(1001).read_text().replace("saturation_segments_s = []",
                                                  "saturation_segments_s = [5.0]"))
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
