"""No command destroys an input, replaces a special file, or hangs on one (refrig.files).

One check serves every command (:class:`refrig.files.CommandFiles`): no output is an input or
another output (symbolic and hard links included), a stream (``/dev/null``, ``/dev/stdout``, a
FIFO) is written to and never replaced, an output path is absolute before any user code runs,
and an input is a regular file of bounded size. And ``refrig tune-front`` runs the trials of a
table as points of the space they belong to. Runs use the fake plant of ``tests/fakes.py`` and
the 300 s scenario ``tests/data/short_two_events.toml``; every refusal comes before any run.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pandas as pd
import pytest

from refrig.cli.main import main

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SHORT = str(HERE / "data" / "short_two_events.toml")
FAKE = ["--plant", "fakes:FakeFOPDTPlant"]
#: A parameter file of ``rmpc`` (every option at its default).
EMPTY_PARAMS = 'controller = "rmpc"\n\n[params]\n'


def _one_line(capsys, code, expected=2) -> str:
    err = capsys.readouterr().err
    assert code == expected, err
    lines = [x for x in err.splitlines() if x.strip() and not x.startswith("refrig: warning:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _params(tmp_path, name="p.toml") -> Path:
    p = tmp_path / name
    p.write_text(EMPTY_PARAMS)
    return p


def _simulate(*argv, controller="open-loop"):
    return main(["simulate", "--scenario", SHORT, "--controller", controller, *FAKE, *argv])


# --- outputs that are inputs ------------------------------------------------------------------


@pytest.mark.parametrize("how", ["same", "symlink", "hardlink"])
def test_simulate_out_is_not_the_params_file(how, tmp_path, capsys):
    params = _params(tmp_path)
    out = {"same": params, "symlink": tmp_path / "link.toml",
           "hardlink": tmp_path / "hard.toml"}[how]
    if how == "symlink":
        out.symlink_to(params)
    elif how == "hardlink":
        os.link(params, out)
    code = _simulate("--params", str(params), "--out", str(out), controller="rmpc")
    assert "is the input file --params" in _one_line(capsys, code)
    assert params.read_text() == EMPTY_PARAMS


def test_benchmark_json_and_csv_dir_members_are_not_the_params_file(tmp_path, capsys):
    params = _params(tmp_path)
    code = main(["benchmark", "--controller", "rmpc", "--against", "fakes:FakeC1",
                 "--scenario", SHORT, *FAKE, "--params", str(params), "--json", str(params)])
    assert "--json" in _one_line(capsys, code)
    member = _params(tmp_path, "rmpc.csv")  # the record --csv-dir writes for rmpc
    code = main(["benchmark", "--controller", "rmpc", "--against", "fakes:FakeC1",
                 "--scenario", SHORT, *FAKE, "--params", str(member), "--csv-dir", str(tmp_path)])
    assert "--csv-dir" in _one_line(capsys, code)
    assert params.read_text() == member.read_text() == EMPTY_PARAMS


def test_user_controller_module_is_an_input(tmp_path, capsys, monkeypatch):
    source = textwrap.dedent("""
        import numpy as np

        class Base:
            name = "base"

            def reset(self, y0, u0, scenario):
                self.u0 = np.array(u0, dtype=float)

            def step(self, t_s, y, r):
                return self.u0.copy()
        """)
    module = tmp_path / "io_uc_base.py"
    module.write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    code = main(["simulate", "--scenario", SHORT, "--controller", "io_uc_base:Base", *FAKE,
                 "--out", str(module)])
    line = _one_line(capsys, code)
    assert "io_uc_base:Base: module" in line and "is the input file" in line
    assert module.read_text() == source


def _tune(tmp_path, *argv):
    return main(["tune", "--controller", "rmpc", "--trials", "1", "--workers", "1",
                 "--batch-size", "1", "--plant", "fakes:FakeFOPDTPlant", "--no-cache",
                 "--no-progress", *argv])


@pytest.mark.parametrize("case", ["default-storage", "storage-trials", "out-trials",
                                  "scenario-out"])
def test_tune_outputs_are_distinct_and_not_inputs(case, tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    shutil.copy(SHORT, scenario)
    argv = {
        "default-storage": ["--out", str(tmp_path / "a.journal")],
        "storage-trials": ["--storage", str(tmp_path / "b.csv"), "--trials-csv",
                           str(tmp_path / "b.csv"), "--out", str(tmp_path / "best.toml")],
        "out-trials": ["--out", str(tmp_path / "c.csv"), "--trials-csv", str(tmp_path / "c.csv")],
        "scenario-out": ["--out", str(scenario)],
    }[case]
    before = scenario.read_bytes()
    code = _tune(tmp_path, "--scenario", str(scenario), *argv)
    line = _one_line(capsys, code)
    assert ("is the input file --scenario" if case == "scenario-out" else "is also the output") \
        in line, line
    assert scenario.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_tune_cache_dir_that_is_a_file_is_refused_before_the_study(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a folder\n")
    code = main(["tune", "--controller", "rmpc", "--trials", "1", "--workers", "1",
                 "--batch-size", "1", "--plant", "fakes:FakeFOPDTPlant", "--no-progress",
                 "--scenario", SHORT, "--cache-dir", str(afile),
                 "--out", str(tmp_path / "best.toml")])
    assert f"--cache-dir {afile}: is not a folder" in _one_line(capsys, code)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # no study was opened


def _validation_dir(tmp_path) -> Path:
    folder = tmp_path / "validation"
    folder.mkdir()
    shutil.copy(SHORT, folder / "seed-1001.toml")
    return folder


@pytest.mark.parametrize("which", ["--tuned", "--guideline"])
def test_tune_validate_out_is_not_its_parameter_files(which, tmp_path, capsys):
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import params_toml
    from refrig.tuning.guideline import PAPER_PARAMS

    text = params_toml("rmpc", PAPER_PARAMS, controller_options("rmpc"))
    tuned, guideline = tmp_path / "tuned.toml", tmp_path / "guideline.toml"
    tuned.write_text(text)
    guideline.write_text(text)
    out = {"--tuned": tuned, "--guideline": guideline}[which]
    code = main(["tune-validate", "--tuned", str(tuned), "--guideline", str(guideline),
                 "--scenario-dir", str(_validation_dir(tmp_path)), "--workers", "1", *FAKE,
                 "--out", str(out)])
    assert f"is the input file {which}" in _one_line(capsys, code)
    assert tuned.read_text() == guideline.read_text() == text


def _trials_table(space: str, n: int = 2) -> pd.DataFrame:
    from refrig.tuning.space import from_params, warm_start_params

    point = from_params(warm_start_params(space), space)
    return pd.DataFrame([{"number": k, "state": "COMPLETE", **point, "value": 0.5 + k,
                          "J_c2": 0.5 + k} for k in range(n)])


def test_tune_front_out_is_not_the_trials_table(tmp_path, capsys):
    csv = tmp_path / "p18.csv"
    _trials_table("rmpc").to_csv(csv, index=False)
    before = csv.read_bytes()
    code = main(["tune-front", "--trials-csv", str(csv), "--max-J", "1", "--scenario", SHORT,
                 "--workers", "1", *FAKE, "--cache-dir", str(tmp_path / "cache"),
                 "--out", str(csv)])
    assert "is the input file --trials-csv" in _one_line(capsys, code)
    assert csv.read_bytes() == before


def test_tune_select_outputs_are_distinct_and_not_the_trials_table(tmp_path, capsys):
    csv = tmp_path / "t.csv"
    _trials_table("ofmpc-adaptive").to_csv(csv, index=False)
    before = csv.read_bytes()
    base = ["tune-select", "--controller", "ofmpc-adaptive", "--space", "ofmpc-adaptive",
            "--trials-csv", str(csv), "--workers", "1"]
    code = main([*base, "--table", str(csv), "--out", str(tmp_path / "best.toml")])
    assert "is the input file --trials-csv" in _one_line(capsys, code)
    code = main([*base, "--table", str(tmp_path / "x.csv"), "--out", str(tmp_path / "x.csv")])
    line = _one_line(capsys, code)
    assert line.startswith("refrig tune-select: error: --table") and "is also the output --out" \
        in line, line
    assert csv.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


def test_scenario_random_and_plant_sample_outputs_are_not_inputs(tmp_path, capsys, monkeypatch):
    import refrig.paths
    from refrig.paths import PLANT_PARAMETERS_FILE

    # the nominal plant file the commands read, as a copy: a regression destroys only the copy
    nominal = tmp_path / "nominal.toml"
    shutil.copy(PLANT_PARAMETERS_FILE, nominal)
    monkeypatch.setattr(refrig.paths, "PLANT_PARAMETERS_FILE", nominal)
    before = nominal.read_bytes()
    link = tmp_path / "link.toml"
    link.symlink_to(nominal)
    code = main(["scenario", "random", "--seed", "3", "--out", str(link)])
    assert "is the input file the plant's parameter file" in _one_line(capsys, code)
    copy = tmp_path / "p.toml"
    shutil.copy(PLANT_PARAMETERS_FILE, copy)
    hard = tmp_path / "hard.toml"
    os.link(copy, hard)
    code = main(["plant", "sample", "--seed", "1", "--parameters", str(copy), "--out", str(hard)])
    assert "is the input file --parameters" in _one_line(capsys, code)
    assert nominal.read_bytes() == before == copy.read_bytes()


# --- special outputs --------------------------------------------------------------------------


def test_a_fifo_output_is_written_as_a_stream(tmp_path):
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    assert _simulate("--out", str(fifo)) == 0
    reader.join(timeout=10)
    assert stat.S_ISFIFO(fifo.lstat().st_mode)  # still the FIFO, not a file put in its place
    assert got and got[0].startswith(b"t,r1,r2") and got[0].count(b"\n") == 302
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_dev_null_output_is_written_not_replaced(capsys):
    # (root could replace /dev/null; the stream is opened and written instead)
    before = os.stat("/dev/null")
    assert _simulate("--out", "/dev/null") == 0
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino
    assert "-> /dev/null" in capsys.readouterr().out


def test_dev_stdout_output_is_a_stream_into_a_pipe(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(HERE)])}
    proc = subprocess.run([sys.executable, "-m", "refrig", "simulate", "--scenario", SHORT,
                           "--controller", "open-loop", *FAKE, "--out", "/dev/stdout"],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("t,r1,r2") and "-> /dev/stdout" in proc.stdout
    assert list(tmp_path.iterdir()) == []


def test_dev_stdout_read_by_head_ends_in_one_line(tmp_path):
    # `refrig simulate --out /dev/stdout | head -1`: the reader closes the pipe after a line.
    # pid2018's record (1401 rows, about 170 kB) is larger than a pipe's buffer (64 kB), so
    # the writer is still writing when the pipe closes
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(HERE)])}
    proc = subprocess.Popen([sys.executable, "-m", "refrig", "simulate", "--scenario", "pid2018",
                             "--controller", "open-loop", *FAKE, "--out", "/dev/stdout"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env, cwd=tmp_path)
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert first.startswith(b"t,r1,r2")
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "broken pipe" in lines[0], err


def test_storage_cannot_be_a_stream(tmp_path, capsys):
    code = _tune(tmp_path, "--scenario", SHORT, "--storage", "/dev/null",
                 "--out", str(tmp_path / "best.toml"))
    assert "--storage /dev/null: is a character device" in _one_line(capsys, code)
    code = _tune(tmp_path, "--scenario", SHORT, "--out", "/dev/null")
    assert "give --storage" in _one_line(capsys, code)


def test_a_controller_changing_directory_does_not_move_the_output(tmp_path, monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "io_uc_chdir.py").write_text(textwrap.dedent(f"""
        import os

        import numpy as np

        class Wanders:
            name = "wanders"

            def reset(self, y0, u0, scenario):
                os.chdir({str(elsewhere)!r})
                self.u0 = np.array(u0, dtype=float)

            def step(self, t_s, y, r):
                return self.u0.copy()
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--scenario", SHORT, "--controller", "io_uc_chdir:Wanders", *FAKE,
                 "--out", "rel.csv"]) == 0
    assert (tmp_path / "rel.csv").read_text().startswith("t,r1,r2")
    assert list(elsewhere.iterdir()) == []


# --- special and huge inputs ------------------------------------------------------------------


def _fifo_cases(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    out = str(tmp_path / "out.csv")
    return {
        "params-fifo": (["simulate", "--scenario", SHORT, "--controller", "rmpc", *FAKE,
                         "--params", str(fifo), "--out", out], "--params"),
        "params-zero": (["simulate", "--scenario", SHORT, "--controller", "rmpc", *FAKE,
                         "--params", "/dev/zero", "--out", out], "--params /dev/zero"),
        "tuned-fifo": (["tune-validate", "--tuned", str(fifo), "--guideline",
                        str(tmp_path / "g.toml"), *FAKE, "--out", out], "--tuned"),
        "trials-fifo": (["tune-front", "--trials-csv", str(fifo), "--max-J", "1", "--scenario",
                         SHORT, *FAKE, "--out", out], "--trials-csv"),
    }


@pytest.mark.parametrize("case", ["params-fifo", "params-zero", "tuned-fifo", "trials-fifo"])
def test_special_input_files_are_refused_at_once(case, tmp_path):
    # in a child process: before the fix, these block forever (or fill the memory)
    argv, option = _fifo_cases(tmp_path)[case]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(HERE)])}
    proc = subprocess.run([sys.executable, "-m", "refrig", *argv], capture_output=True,
                          text=True, env=env, timeout=60, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and option in lines[0] and "not a regular file" in lines[0], lines
    assert not (tmp_path / "out.csv").exists()


def test_an_input_larger_than_the_cap_is_refused(tmp_path, capsys):
    big = tmp_path / "big.toml"
    size = 64 * 2**20 + 1  # one byte over the cap
    with open(big, "wb") as fh:  # sparse: no disk used
        fh.truncate(size)
    code = _simulate("--params", str(big), "--out", str(tmp_path / "out.csv"), controller="rmpc")
    line = _one_line(capsys, code)
    assert f"--params {big}: {size} bytes, more than the" in line, line
    from refrig.files import MAX_INPUT_BYTES, InputFileError, read_input_bytes

    assert size == MAX_INPUT_BYTES + 1
    with pytest.raises(InputFileError, match="not a regular file"):
        read_input_bytes(tmp_path)  # a folder


# --- the check itself -------------------------------------------------------------------------


def test_command_files_compare_in_any_order_and_allow_an_update_in_place(tmp_path):
    from refrig.files import CommandFiles

    a = tmp_path / "a.toml"
    a.write_text("x = 1\n")
    files = CommandFiles()
    out = files.output(tmp_path / "b.csv", "--o")
    assert out.is_absolute()
    with pytest.raises(ValueError, match="is the input file --in"):
        files.input(tmp_path / "b.csv", "--in")  # declared after the output: still compared
    files.input(a, "--parameters")
    assert files.output(a, "--out", replaces=a) == a  # calibrate's in-place update
    with pytest.raises(ValueError, match="is also the output --o"):
        files.output(tmp_path / "b.csv", "--other")
    # two streams are not a conflict: nothing is replaced
    files.output("/dev/null", "--json")
    files.output("/dev/null", "--trials-csv")


def test_a_failed_stream_write_sends_nothing(tmp_path):
    fifo = tmp_path / "f"
    os.mkfifo(fifo)

    def fail(tmp):
        raise RuntimeError("boom")

    from refrig.files import write_atomic, write_text_atomic

    with pytest.raises(RuntimeError, match="boom"):
        write_atomic(fifo, fail)  # the FIFO is never opened (no reader needed)
    write_text_atomic("ok\n", "/dev/null")
    assert stat.S_ISFIFO(fifo.lstat().st_mode)


# --- tune-front: the trials' own space ----------------------------------------------------------


@pytest.fixture
def captured_front(monkeypatch):
    """benchmark_front with evaluate_on replaced by a recorder (no runs)."""
    from refrig.tuning import validation

    seen = {}

    def fake(sets, scenarios, controllers=None, **kwargs):
        seen.update(sets=sets, controllers=controllers)
        return pd.DataFrame([{"params": k, "scenario": "s", "J_c1": 1.0, "J_c2": 1.0,
                              "fail_reason": ""} for k in sets])

    monkeypatch.setattr(validation, "evaluate_on", fake)
    return seen


def test_tune_front_keeps_the_move_weights_of_an_rmpc_moves_table(captured_front):
    from refrig.tuning.validation import benchmark_front

    table = _trials_table("rmpc-moves").assign(W_du_1=0.003, W_du_2=0.0007)
    benchmark_front(table, 1.0, [SHORT])
    assert captured_front["sets"]["0"]["W_du"] == (0.003, 0.0007)
    assert captured_front["controllers"] is None  # rmpc's space: rmpc, as before


def test_tune_front_runs_an_rmpc_sci_table_on_rmpc_sci(captured_front):
    from refrig.tuning.validation import benchmark_front

    benchmark_front(_trials_table("rmpc-sci"), 1.0, [SHORT])
    assert set(captured_front["controllers"].values()) == {"rmpc-sci"}
    assert {"settle_window", "settle_tol", "W_du"} <= set(captured_front["sets"]["0"])


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.drop(columns="W_du_2"), "are the dimensions of no search space"),
    (lambda t: t.drop(columns="J_c2"), "no column 'J_c2'"),
    (lambda t: t.assign(J_c2=["abc", 0.5]), "trial 0: J_c2 = 'abc' is not a number"),
    (lambda t: t.assign(K_I_1=["x", "y"]), "trial 0: K_I_1 = 'x' is not a number"),
])
def test_tune_front_refuses_a_table_that_does_not_fit(edit, message, tmp_path, capsys):
    csv = tmp_path / "t.csv"
    edit(_trials_table("rmpc-moves")).to_csv(csv, index=False)
    code = main(["tune-front", "--trials-csv", str(csv), "--max-J", "2", "--scenario", SHORT,
                 "--workers", "1", *FAKE, "--out", str(tmp_path / "front.csv")])
    line = _one_line(capsys, code)
    assert f"--trials-csv {csv}" in line and message in line, line
    assert not (tmp_path / "front.csv").exists()


def test_tune_front_space_option_must_fit_the_table(tmp_path, capsys):
    csv = tmp_path / "t.csv"
    _trials_table("rmpc-moves").to_csv(csv, index=False)
    code = main(["tune-front", "--trials-csv", str(csv), "--space", "rmpc", "--max-J", "2",
                 "--scenario", SHORT, "--workers", "1", *FAKE, "--out", str(tmp_path / "f.csv")])
    assert "'W_du_1' is not a dimension of space 'rmpc'" in _one_line(capsys, code)


# --- generated trial tables -------------------------------------------------------------------


def _generated_table():
    """Trial tables of a named space, mostly well formed: a column dropped or added now and
    then, and now and then a cell that is not a number (or a state that is not one)."""
    from hypothesis import strategies as st

    from refrig.tuning.space import space_dimensions

    good = st.floats(0.05, 20.0)
    bad = st.sampled_from(["", "abc", "1e400", "nan", None, float("inf"), True])
    cell = st.one_of(good, good, good, bad)

    def rows(space, change, column):
        cols = [d.name for d in space_dimensions(space)]
        cols = ([c for c in cols if c != column] if change == "drop" else
                [*cols, column] if change == "add" else cols)
        row = st.fixed_dictionaries({
            "number": st.one_of(st.integers(0, 3), bad), "state": st.sampled_from(
                ["COMPLETE", "COMPLETE", "FAIL", 3]), "J_c2": st.one_of(good, bad),
            **{c: cell for c in cols}})
        return st.lists(row, min_size=1, max_size=4)

    return st.tuples(st.sampled_from(["rmpc", "rmpc-moves", "rmpc-sci", "ofmpc-adaptive"]),
                     st.sampled_from(["keep", "keep", "drop", "add"]),
                     st.sampled_from(["W_du_1", "W_du_2", "settle_window", "K_I_1", "extra"])
                     ).flatmap(lambda t: rows(*t))


def test_any_trials_table_fits_a_space_or_is_refused_in_words():
    from hypothesis import given, settings

    from refrig.tuning.space import SearchError, space_dimensions, spaces, trials_space
    from refrig.tuning.validation import front_sets

    # the table of every named space is read as that space: all its options, no other
    for space in ("rmpc", "rmpc-moves", "rmpc-sci"):
        table = _trials_table(space)
        assert trials_space(table) == space
        _, sets = front_sets(table, 1.0, space)
        assert set(sets["0"]) == {o.name for o in spaces()[space][1]}

    @settings(max_examples=150, derandomize=True, database=None, deadline=None)
    @given(_generated_table())
    def check(rows):
        table = pd.DataFrame(rows)
        try:
            space = trials_space(table)
            kept, sets = front_sets(table, 10.0, space)
        except SearchError as exc:
            assert str(exc) and "\n" not in str(exc)
            return
        dims = {d.name for d in space_dimensions(space)}
        assert dims == set(table.columns) - {"number", "state", "J_c2"}
        assert len(sets) == len(kept) >= 1 and (kept["J_c2"] <= 10.0).all()
        assert all(set(p) == {o.name for o in spaces()[space][1]} for p in sets.values())

    check()
