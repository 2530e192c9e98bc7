"""Hostile inputs and user code end in one line, wrong answers are refused, outputs are all or none.

One test (or a few) per defect of the third reliability round that is not about the run cache,
the tune storage or signals: TOML values that overflow or nest too deep, a plant entry that is
``true``, the TOML writer's escapes, user code raising ``BaseException``/``SystemExit`` or a
raising ``name``, a controller writing into the scenario, ``scenario check`` checking less
than ``simulate``, names printed with terminal escapes, ``--workers`` capped silently,
``identify`` making folders, ``--cache-dir`` that cannot be written, a renamed copy of a
validation scenario, names TOML cannot hold, and outputs written part way. Runs use the fake
plant of ``tests/fakes.py`` and the 300 s scenario ``tests/data/short_two_events.toml``.
"""

from __future__ import annotations

import argparse
import errno
import os
import shutil
import stat
import sys
import textwrap
import tomllib
import warnings
from pathlib import Path

import pytest
from test_io_safety import _one_line

from refrig.cli.main import EXIT_BUG, main

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SHORT = HERE / "data" / "short_two_events.toml"
FAKE = ["--plant", "fakes:FakeFOPDTPlant"]
PLANT_FILE = REPO / "data" / "input" / "plant" / "parameters.toml"


def _simulate(tmp_path, *argv, controller="open-loop", scenario=SHORT):
    return main(["simulate", "--scenario", str(scenario), "--controller", controller, *FAKE,
                 *argv, "--out", str(tmp_path / "out.csv")])


# --- TOML in: numbers TOML cannot hold, nesting that exhausts the parser ----------------------

#: An integer of 401 digits (10^400): no 64-bit integer and no float holds it.
HUGE = "1" + "0" * 400
#: Arrays nested 3000 deep: Python's recursion ends before the parser does.
DEEP = "[" * 3000 + "]" * 3000


@pytest.mark.parametrize("value, words", [(HUGE, "outside the integers TOML holds"),
                                           (DEEP, "levels deep, more than the 64 levels refrig reads")])
def test_a_parameter_file_of_huge_or_deep_values_is_one_line(value, words, tmp_path, capsys):
    params = tmp_path / "p.toml"
    params.write_text(f'controller = "rmpc"\n\n[params]\nN_p_s = {value}\n')
    code = _simulate(tmp_path, "--params", str(params), controller="rmpc")
    line = _one_line(capsys, code)
    assert f"--params {params}" in line and words in line
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize("value, words", [(HUGE, "outside the integers TOML holds"),
                                           (DEEP, "levels deep, more than the 64 levels refrig reads"),
                                           ("true", "must be a number")])
@pytest.mark.parametrize("command", ["calibrate", "simulate"])
def test_a_plant_file_of_huge_deep_or_boolean_values_is_one_line(value, words, command,
                                                                 tmp_path, capsys):
    # `value = true` was read as 1.0 m of evaporator; 10^400 raised OverflowError
    text = PLANT_FILE.read_text()
    entry = "length_m = { value = 6.0,"
    assert text.count(entry) == 1
    plant = tmp_path / "plant.toml"
    plant.write_text(text.replace(entry, f"length_m = {{ value = {value},"))
    if command == "calibrate":
        code = main(["calibrate", "--parameters", str(plant), "--out", str(tmp_path / "c.toml")])
    else:
        code = main(["simulate", "--controller", "c1", "--scenario", str(SHORT),
                     "--plant-params", str(plant), "--out", str(tmp_path / "out.csv")])
    line = _one_line(capsys, code)
    assert str(plant) in line and words in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plant.toml"]


def test_toml_integers_of_64_bits_are_read_and_larger_ones_refused():
    from refrig.files import TOMLFileError, loads_toml

    assert loads_toml(f"a = {2**63 - 1}\nb = {-(2**63)}") == {"a": 2**63 - 1, "b": -(2**63)}
    with pytest.raises(TOMLFileError, match="outside the integers TOML holds"):
        loads_toml(f"[t]\na = [1, {2**63}]")
    assert isinstance(TOMLFileError("x"), tomllib.TOMLDecodeError)  # every reader's except


# --- TOML out: the writer escapes what the specification asks ---------------------------------


@pytest.mark.parametrize("name", ["a\x7fb", "tab\there", 'quote " and \\', "\x00\x1b[2J",
                                  "ünï cødé \u2028 \U0001f600"])
def test_a_parameter_file_with_any_text_reads_back(name, tmp_path):
    # a scenario name with DEL made `refrig tune` write a file refrig could not read
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import params_toml, read_params, read_provenance

    path = tmp_path / "p.toml"
    path.write_text(params_toml("rmpc", {"N_u": 5}, controller_options("rmpc"),
                                {"scenarios": [name], name: 1}, comment="x"), encoding="utf-8")
    assert read_params(path, "rmpc", controller_options("rmpc"))["N_u"] == 5
    assert read_provenance(path) == {"scenarios": [name], name: 1}


def test_text_toml_cannot_hold_is_refused_when_written():
    from refrig.files import dumps_toml

    with pytest.raises(ValueError, match="U[+]DCFF is a lone surrogate"):
        dumps_toml({"name": "bad\udcff.toml"})  # a file name of bytes that are not UTF-8
    with pytest.raises(ValueError, match="outside -2.63"):
        dumps_toml({"n": 2**64})


# --- user code: nothing it raises ends refrig or prints a traceback ----------------------------

USER_CODE = textwrap.dedent("""
    import sys

    import numpy as np


    class Base:
        def reset(self, y0, u0, scenario):
            self.u0 = np.array(u0, dtype=float)

        def step(self, t_s, y, r):
            return self.u0.copy()


    class StepBaseException(Base):
        def step(self, t_s, y, r):
            raise BaseException("bare")


    class ResetGeneratorExit(Base):
        def reset(self, y0, u0, scenario):
            raise GeneratorExit


    class StepExit0(Base):
        def step(self, t_s, y, r):
            sys.exit(0)


    class InitExit3(Base):
        def __init__(self):
            sys.exit(3)


    class NameRaises(Base):
        @property
        def name(self):
            raise RuntimeError("no name yet")


    class WritesScenario(Base):
        def reset(self, y0, u0, scenario):
            scenario.initial["r1"] = -20.0
            super().reset(y0, u0, scenario)
    """)


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "hostile_uc.py").write_text(USER_CODE)
    (tmp_path / "exits_at_import.py").write_text("import sys\n\nsys.exit(7)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "hostile_uc"
    for name in ("hostile_uc", "exits_at_import"):
        sys.modules.pop(name, None)


@pytest.mark.parametrize("spec, where, problem", [
    ("hostile_uc:StepBaseException", "hostile_uc.StepBaseException.step failed at t = 0 s",
     "BaseException: bare"),
    ("hostile_uc:ResetGeneratorExit", "hostile_uc.ResetGeneratorExit.reset failed at t = 0 s",
     "GeneratorExit"),
    ("hostile_uc:StepExit0", "hostile_uc.StepExit0.step failed at t = 0 s", "SystemExit: 0"),
    ("hostile_uc:InitExit3", "hostile_uc.InitExit3.__init__ failed before the run",
     "SystemExit: 3"),
    ("hostile_uc:NameRaises", "hostile_uc.NameRaises.name failed before the run",
     "RuntimeError: no name yet"),
    ("exits_at_import:C", "import of module exits_at_import failed before the run",
     "SystemExit: 7"),
])
def test_every_exception_of_user_code_is_one_attributed_line(spec, where, problem, user_module,
                                                             tmp_path, capsys):
    code = _simulate(tmp_path, controller=spec)
    line = _one_line(capsys, code)
    assert line == f"refrig simulate: error: controller {spec!r}: {where}: {problem}"
    assert code != EXIT_BUG and not (tmp_path / "out.csv").exists()


def test_a_controller_cannot_change_the_scenario_of_the_runs_after_it(user_module, tmp_path,
                                                                     capsys):
    # its reset wrote r1 = -20 into scenario.initial and C1's reference run started there
    from refrig.benchmark.scenario import load_scenario

    scenario = load_scenario(SHORT)
    before = dict(scenario.initial)
    code = main(["benchmark", "--controller", "hostile_uc:WritesScenario", "--scenario",
                 str(SHORT), *FAKE])
    line = _one_line(capsys, code)
    assert "hostile_uc.WritesScenario.reset failed at t = 0 s: TypeError: a scenario's " \
           "initial values are read-only" in line
    with pytest.raises(TypeError, match="read-only"):
        scenario.initial["r1"] = -20.0
    with pytest.raises(TypeError, match="read-only"):
        scenario.initial.update(r1=-20.0)
    assert scenario.initial == before and scenario.r0.tolist() == [before["r1"], before["r2"]]


def test_a_read_only_scenario_still_pickles_copies_and_compares():
    import copy
    import dataclasses
    import json
    import pickle

    from refrig.benchmark.scenario import ReadOnlyDict, load_scenario

    s = load_scenario("pid2018")
    for other in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s),
                  dataclasses.replace(s, name="x")):
        assert other.initial == s.initial and isinstance(other.initial, ReadOnlyDict)
    assert json.loads(json.dumps(s.initial)) == dict(s.initial)
    mine = s.initial.copy()
    mine["r1"] = 0.0  # a copy is the user's to change
    assert s.initial["r1"] != 0.0


# --- scenario check: what simulate refuses, --debug after the action, special files ----------


@pytest.mark.parametrize("edit, words", [
    (("Av_pct = 48.79", "Av_pct = 10.0"), "[initial]: the plant has no valid steady state there"),
    (("Ts_s = 1.0", "Ts_s = 0.5"), "plant samples every 1 s but scenario"),
])
def test_scenario_check_refuses_what_simulate_refuses(edit, words, tmp_path, capsys):
    path = tmp_path / "s.toml"
    text = SHORT.read_text()
    assert text.count(edit[0]) == 1
    path.write_text(text.replace(*edit))
    assert main(["simulate", "--controller", "c1", "--scenario", str(path), "--out",
                 str(tmp_path / "o.csv")]) == 2
    simulate_line = capsys.readouterr().err.strip().splitlines()[-1]
    assert words in simulate_line
    code = main(["scenario", "check", str(path)])
    line = _one_line(capsys, code)
    assert line.startswith("refrig scenario: error: ") and words in line


def test_debug_is_accepted_after_an_action(tmp_path, capsys):
    missing = str(tmp_path / "missing.toml")
    code = main(["scenario", "check", missing, "--debug"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" in err and "no such scenario file" in err


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_fifo_or_folder_scenario_is_named_as_such(kind, tmp_path, capsys):
    path = tmp_path / "s.toml"
    os.mkfifo(path) if kind == "fifo" else path.mkdir()
    code = main(["scenario", "check", str(path)])  # the command's input check says so
    line = _one_line(capsys, code)
    assert ("a FIFO" if kind == "fifo" else "is a folder") in line
    from refrig.benchmark.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError) as refused:  # and the loader, for every other caller
        load_scenario(path)
    assert ("a FIFO" if kind == "fifo" else "is a folder") in str(refused.value)
    assert "no such scenario file" not in str(refused.value)


def test_the_margin_rule_failing_has_its_own_exit_code(capsys):
    from refrig.cli.run import EXIT_UNREACHABLE
    from refrig.cli.scenario import EXIT_RULE_FAILS

    assert EXIT_RULE_FAILS not in (0, EXIT_BUG, 2, EXIT_UNREACHABLE, 130, 141)
    assert main(["scenario", "check", "capacity-stress"]) == EXIT_RULE_FAILS
    capsys.readouterr()
    readme = (REPO / "README.md").read_text()
    assert f"{EXIT_RULE_FAILS} `refrig scenario check` finding the margin rule broken" in \
        " ".join(readme.split())


# --- names printed: no terminal escapes -------------------------------------------------------


def test_a_scenario_name_is_printed_without_its_control_characters(tmp_path, capsys):
    path = tmp_path / "evil.toml"
    text = SHORT.read_text()
    path.write_text(text.replace('name = "short_two_events"', 'name = "evil\\u001b[2J\\u007f"'))
    assert _simulate(tmp_path, scenario=path) == 0
    out = capsys.readouterr().out
    assert "on evil\\x1b[2J\\x7f:" in out and "\x1b" not in out and "\x7f" not in out
    assert main(["scenario", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "scenario evil\\x1b[2J\\x7f (" in out and "\x1b" not in out


# --- --workers above the cores ----------------------------------------------------------------


def test_workers_above_the_core_count_are_said(monkeypatch):
    from refrig.cli.executors import executor_from_args

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, close = executor_from_args(argparse.Namespace(workers=4, dask=None))
        close()
    messages = [str(w.message) for w in caught]
    assert any("--workers 4: this machine has 2 core(s); the local pool runs 2" in m
               for m in messages), messages


# --- identify and --cache-dir: the folders are checked before the work ------------------------


@pytest.fixture
def no_experiments(monkeypatch):
    import refrig.identification as ide

    def identify(*args, **kwargs):
        raise AssertionError("the experiments ran")

    monkeypatch.setattr(ide, "identify", identify)


def test_identify_does_not_make_a_missing_folder(no_experiments, tmp_path, capsys):
    out = tmp_path / "new" / "deeper" / "model.json"
    code = main(["identify", "--out", str(out), "--no-progress"])
    line = _one_line(capsys, code)
    assert "does not exist" in line and not (tmp_path / "new").exists()


def test_identify_into_a_read_only_folder_is_refused_before_the_experiments(no_experiments,
                                                                           tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code = main(["identify", "--out", str(ro / "sub" / "model.json"), "--no-progress"])
        _one_line(capsys, code)
        code = main(["identify", "--out", str(ro / "model.json"), "--no-progress"])
        assert "is not writable" in _one_line(capsys, code)
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_a_cache_dir_that_cannot_be_written_is_refused_at_once(tmp_path):
    from refrig.files import CommandFiles

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    afile = tmp_path / "afile"
    afile.write_text("")
    try:
        for path, words in ((ro, "folder is not writable"),
                            (ro / "cache", "where it is made, is not writable"),
                            (afile, "is not a folder"), (afile / "cache", "is not a folder")):
            with pytest.raises(ValueError, match=words):
                CommandFiles().folder(path, "--cache-dir")
        assert CommandFiles().folder(tmp_path / "a" / "b", "--cache-dir") == tmp_path / "a" / "b"
    finally:
        ro.chmod(0o755)


# --- training scenarios: a copy of a validation scenario is one -------------------------------


@pytest.mark.parametrize("how", ["renamed copy", "copy with another name inside",
                                 "copy named as a training seed"])
def test_a_copy_of_a_validation_scenario_is_refused_for_training(how, tmp_path):
    from refrig.paths import VALIDATION_SCENARIOS_DIR
    from refrig.tuning.search import SearchError
    from refrig.tuning.validation import check_training_scenarios

    text = (VALIDATION_SCENARIOS_DIR / "seed-1007.toml").read_text()
    name = "seed-2001.toml" if how == "copy named as a training seed" else "mine.toml"
    copy = tmp_path / name
    copy.write_text(text if how != "copy with another name inside"
                    else text.replace('name = "seed-1007"', 'name = "mine"'))
    with pytest.raises(SearchError, match="the schedule of seed-1007.toml"):
        check_training_scenarios([str(copy)])
    check_training_scenarios([str(SHORT), "pid2018"])  # the others stay allowed


# --- tune: a name --out cannot hold is refused before the search ------------------------------


def test_tune_refuses_a_name_its_output_cannot_hold_before_the_search(tmp_path, capsys,
                                                                      monkeypatch):
    pytest.importorskip("optuna")
    from refrig.tuning import search

    def run_search(*args, **kwargs):
        raise AssertionError("the search ran")

    monkeypatch.setattr(search, "run_search", run_search)
    scenario = Path(os.fsdecode(bytes(tmp_path) + b"/bad\xff.toml"))  # not UTF-8
    shutil.copy(SHORT, scenario)
    code = main(["tune", "--controller", "rmpc", "--trials", "1", "--workers", "1", *FAKE,
                 "--no-progress", "--scenario", str(scenario), "--out", str(tmp_path / "b.toml")])
    line = _one_line(capsys, code)
    assert "--scenario" in line and "bad\\udcff.toml" in line and "provenance" in line
    assert sorted(os.listdir(tmp_path)) == [os.fsdecode(b"bad\xff.toml")]


# --- outputs: all or none ---------------------------------------------------------------------


def _full_disk(path):
    raise OSError(errno.ENOSPC, "No space left on device", str(path))


def test_several_outputs_are_one_transaction(tmp_path):
    from refrig.files import write_all_atomic

    kept = tmp_path / "kept.csv"
    kept.write_text("old\n")
    items = [(tmp_path / "a.csv", lambda p: p.write_text("a\n")),
             (kept, lambda p: p.write_text("new\n")),
             (tmp_path / "c.json", _full_disk)]
    with pytest.raises(OSError, match="No space left"):
        write_all_atomic(items)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.csv"]  # no temporary either
    assert kept.read_text() == "old\n"
    assert write_all_atomic(items[:2]) == [tmp_path / "a.csv", kept]
    assert kept.read_text() == "new\n" and (tmp_path / "a.csv").read_text() == "a\n"


def test_benchmark_writes_its_csv_files_and_json_together_or_not_at_all(tmp_path, capsys,
                                                                        monkeypatch):
    # on a full disk c2.csv was written, then c1.csv and the JSON failed
    import json

    import refrig.cli.run as cli_run

    class FullDiskJson:
        def __getattr__(self, name):
            return getattr(json, name)

        def dumps(self, *args, **kwargs):
            _full_disk("the JSON")

    monkeypatch.setattr(cli_run, "json", FullDiskJson())
    folder = tmp_path / "runs"
    folder.mkdir()
    code = main(["benchmark", "--controller", "c2", "--scenario", str(SHORT), *FAKE,
                 "--csv-dir", str(folder), "--json", str(tmp_path / "r.json")])
    assert code == 2 and "No space left" in capsys.readouterr().err
    assert list(folder.iterdir()) == [] and not (tmp_path / "r.json").exists()


def test_the_validation_set_is_written_in_full_or_not_at_all(tmp_path, monkeypatch):
    # Ctrl-C said "nothing written" after 10 of the 50 files were
    import refrig.benchmark.scenario as sc

    real = sc.random_scenario

    def interrupted_at_the_third(seed, **kwargs):
        if seed == 1003:
            raise KeyboardInterrupt
        return real(seed, **kwargs)

    monkeypatch.setattr(sc, "random_scenario", interrupted_at_the_third)
    with pytest.raises(KeyboardInterrupt):
        sc.write_validation_set(tmp_path, seeds=[1001, 1002, 1003])
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(sc, "random_scenario", real)
    written = sc.write_validation_set(tmp_path, seeds=[1001, 1002])
    stored = sc.validation_dir()
    assert [p.read_text() for p in written] == [
        (stored / p.name).read_text() for p in written]  # the same bytes as the stored set
    assert stat.S_IMODE(written[0].stat().st_mode) == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# --- tune-front: the controller the table was made with ---------------------------------------


def test_tune_front_reruns_trial_138_of_the_stored_move_weight_study_at_its_own_J(tmp_path,
                                                                                  capsys):
    # run without its W_du, trial 138 was reported at 29.06, "33.34 times its J"; run on the
    # scenario of the study (pid2018) it is the same controller on the same runs, so its J
    # comes back. rtol 1e-6: the stored J was computed with other library builds (the runs
    # agree to about 1e-9 across them, the README's wheel check), far below the 30x error.
    trials = REPO / "data" / "results" / "tuning" / "rmpc-moves_trials.csv"
    out = tmp_path / "front.csv"
    code = main(["tune-front", "--trials-csv", str(trials), "--max-J", "0.872", "--scenario",
                 "pid2018", "--workers", "1", "--cache-dir", str(tmp_path / "cache"),
                 "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    import pandas as pd

    row = pd.read_csv(out).set_index("number").loc[138]
    assert row["J_c2"] == pytest.approx(0.8714, abs=5e-5)
    assert row["median"] == pytest.approx(row["J_c2"], rel=1e-6)
    assert row["median_over_J"] == pytest.approx(1.0, rel=1e-6)


def test_tune_writes_its_parameters_and_trials_together_or_not_at_all(tmp_path, capsys,
                                                                     monkeypatch):
    # the best parameters were written, then the trials table failed on the full disk
    pytest.importorskip("optuna")
    import pandas as pd

    real = pd.DataFrame.to_csv

    def full_disk_for_the_trials(self, *args, **kwargs):
        if kwargs.get("float_format") == "%.17g" and "J_c2" in self.columns:
            _full_disk("the trials table")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_csv", full_disk_for_the_trials)
    out, trials = tmp_path / "best.toml", tmp_path / "trials.csv"
    code = main(["tune", "--controller", "rmpc", "--trials", "1", "--workers", "1",
                 "--batch-size", "1", *FAKE, "--no-cache", "--no-progress", "--scenario",
                 str(SHORT), "--out", str(out), "--trials-csv", str(trials)])
    assert code == 2 and "No space left" in capsys.readouterr().err
    assert not out.exists() and not trials.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["best.journal"]  # the study stays


@pytest.mark.parametrize("column, cell", [("value", "abc"), ("K_I_1", "abc"), ("N_u", "1.5x"),
                                          ("K_I_1", "inf")])
def test_tune_select_names_the_trial_and_column_of_a_cell_that_is_no_number(column, cell,
                                                                            tmp_path):
    # a text J made sort_values raise TypeError; a text gain "could not convert string"
    import pandas as pd

    from refrig.cli.tune import read_trials_csv
    from refrig.tuning.selection import top_trials

    trials = pd.read_csv(REPO / "data" / "results" / "tuning" / "rmpc-moves_trials.csv")
    trials[column] = trials[column].astype(object)
    trials.loc[trials["number"] == 138, column] = cell  # the best trial: always a candidate
    path = tmp_path / "t.csv"
    trials.to_csv(path, index=False)
    with pytest.raises(ValueError, match=f"trial 138: {column} = '?{cell}'? is not a"):
        top_trials(read_trials_csv(path), "rmpc-moves", 3)
