"""Every fault a user or a machine can cause ends in one line, with nothing written.

One test per reproduction of the reliability issue (items 1-9), run the way a user would, and
the rules of the one error path of ``refrig.cli.main``: bad input, a fault in a user's
controller or plant, an OS error -> one line, exit 2; Ctrl-C -> one line, exit 130; tracebacks
only with ``--debug``. Most runs use the fake plant of ``tests/fakes.py`` and the 300 s scenario
``tests/data/short_two_events.toml`` so that they take milliseconds.
"""

from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from faulty import FAULT_T_S
from terminal import popen_like_a_terminal

from refrig.cli.main import COMMANDS, main

HERE = Path(__file__).resolve().parent
SHORT = str(HERE / "data" / "short_two_events.toml")
FAKE = ["--plant", "fakes:FakeFOPDTPlant"]


def _error_lines(err: str) -> list[str]:
    """The lines of stderr that are not one-line warnings (``refrig: warning: ...``, e.g. the
    compiled plant announcing its first build)."""
    return [line for line in err.splitlines()
            if line.strip() and not line.startswith("refrig: warning: ")]


def _one_line_error(capsys, code, expected_code=2) -> str:
    """The stderr of a finished command: exactly one line, no traceback, the expected code."""
    err = capsys.readouterr().err
    assert code == expected_code, err
    lines = _error_lines(err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _simulate(tmp_path, *argv):
    out = tmp_path / "out.csv"
    code = main(["simulate", "--scenario", SHORT, *argv, "--out", str(out)])
    return code, out


# --- 1: every command's --help -------------------------------------------------------------------


@pytest.mark.parametrize("name", [c.name for c in COMMANDS])
def test_every_help_text_renders(name, capsys):
    with pytest.raises(SystemExit) as stop:
        main([name, "--help"])
    assert stop.value.code == 0
    assert "--debug" in capsys.readouterr().out


# --- 2 and 4: faults inside a user's controller, attributed --------------------------------------


@pytest.mark.parametrize(
    "cls, method, when, exception",
    [
        ("InitRaises", "InitRaises.__init__", "before the run",
         "RuntimeError: cannot open the tuning file"),
        ("ResetRaises", "ResetRaises.reset", "at t = 0 s", "TypeError: reset() got confused"),
        ("StepRuntimeError", "StepRuntimeError.step", f"at t = {FAULT_T_S:g} s",
         "RuntimeError: solver diverged"),
        ("StepTypeError", "StepTypeError.step", f"at t = {FAULT_T_S:g} s", "TypeError: "),
        ("StepValueError", "StepValueError.step", f"at t = {FAULT_T_S:g} s",
         "ValueError: math domain error"),
        ("ReturnsDict", "ReturnsDict.step", f"at t = {FAULT_T_S:g} s", "returned {'Av': 50.0"),
        ("ReturnsStrings", "ReturnsStrings.step", f"at t = {FAULT_T_S:g} s",
         "returned ['48.79', '36.45']; expected two finite real numbers, got text values"),
        ("ReturnsComplex", "ReturnsComplex.step", f"at t = {FAULT_T_S:g} s", "got complex values"),
        ("ReturnsNaN", "ReturnsNaN.step", f"at t = {FAULT_T_S:g} s", "nan"),
        ("ReturnsThree", "ReturnsThree.step", f"at t = {FAULT_T_S:g} s", "shape (3,)"),
    ],
)
def test_controller_fault_is_one_attributed_line(cls, method, when, exception, tmp_path, capsys):
    code, _out = _simulate(tmp_path, "--controller", f"faulty:{cls}", *FAKE)
    line = _one_line_error(capsys, code)
    assert f"controller 'faulty:{cls}'" in line
    assert f"faulty.{method} failed {when}" in line
    assert exception in line
    assert list(tmp_path.iterdir()) == []


def test_import_time_error_of_a_controller_module(tmp_path, capsys, monkeypatch):
    (tmp_path / "broken_ctl.py").write_text("raise RuntimeError('half-edited file')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out" / "x.csv"
    out.parent.mkdir()
    code = main(["simulate", "--scenario", SHORT, "--controller", "broken_ctl:C", *FAKE,
                 "--out", str(out)])
    line = _one_line_error(capsys, code)
    assert "controller 'broken_ctl:C': import of module broken_ctl failed before the run" in line
    assert "RuntimeError: half-edited file" in line
    assert list(out.parent.iterdir()) == []


def test_controller_without_step_is_refused(tmp_path, capsys):
    code, _ = _simulate(tmp_path, "--controller", "faulty:NoStep", *FAKE)
    assert "without step" in _one_line_error(capsys, code)


@pytest.mark.parametrize("where", ["before the command", "after it"])
def test_debug_shows_the_traceback(where, tmp_path, capsys):
    argv = ["simulate", "--scenario", SHORT, "--controller", "faulty:StepRuntimeError", *FAKE,
            "--out", str(tmp_path / "x.csv")]
    code = main(["--debug", *argv] if where == "before the command" else [*argv, "--debug"])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" in err and "solver diverged" in err
    assert err.strip().splitlines()[-1].startswith("refrig simulate: error: controller")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("cls", ["ReturnsFarOutOfRange", "Slow"])
def test_out_of_range_and_slow_controllers_run_to_the_end(cls, tmp_path, capsys):
    code, out = _simulate(tmp_path, "--controller", f"faulty:{cls}", *FAKE)
    assert code == 0, capsys.readouterr().err
    assert out.is_file()


def test_ctrl_c_inside_a_run_exits_130_and_writes_nothing(tmp_path, capsys):
    code, _ = _simulate(tmp_path, "--controller", "faulty:StepInterrupt", *FAKE)
    line = _one_line_error(capsys, code, expected_code=130)
    assert line == "refrig simulate: interrupted (Ctrl-C); nothing written"
    assert list(tmp_path.iterdir()) == []


def test_sigint_to_a_running_command(tmp_path):
    """A real SIGINT, sent while a (slowed) run is going: one line, 130, no file, no temp."""
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "out.csv"
    marker = tmp_path / "started"
    env = {**os.environ, "REFRIG_TEST_MARKER": str(marker),
           "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    proc = popen_like_a_terminal(
        [sys.executable, "-m", "refrig", "simulate", "--scenario", SHORT, "--controller",
         "faulty:SlowWithMarker", *FAKE, "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)  # inside the run now
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "refrig simulate: interrupted (Ctrl-C); nothing written"
    assert list(out_dir.iterdir()) == []


# --- faults inside a user's plant ----------------------------------------------------------------


@pytest.mark.parametrize(
    "plant, expected",
    [
        ("faulty:PlantStepRaises",
         (f"plant 'faulty:PlantStepRaises': faulty.PlantStepRaises.step failed at t = "
         f"{FAULT_T_S:g} s: ZeroDivisionError: float division by zero")),
        ("faulty:PlantReturnsString", ("faulty.PlantReturnsString.step failed at t = 0 s: "
                                      "returned 'cold'; expected two finite real numbers")),
        ("faulty:PlantInitRaises", ("plant 'faulty:PlantInitRaises': "
                                   "faulty.PlantInitRaises.__init__ failed before the run: "
                                   "OSError: parameter file missing")),
        # 7: a class that is no plant at all
        ("builtins:dict", "plant 'builtins:dict' made a dict without reset, step, Ts_s"),
    ],
)
def test_plant_fault_is_one_attributed_line(plant, expected, tmp_path, capsys):
    code, _ = _simulate(tmp_path, "--controller", "open-loop", "--plant", plant)
    assert expected in _one_line_error(capsys, code)
    assert list(tmp_path.iterdir()) == []


# --- 5: huge numbers in a scenario file ----------------------------------------------------------


def test_huge_toml_integer_is_refused(tmp_path, capsys):
    huge = "9" * 400  # 400 digits
    text = Path(SHORT).read_text().replace("duration_s = 300.0", f"duration_s = {huge}")
    bad = tmp_path / "huge.toml"
    bad.write_text(text)
    code = main(["simulate", "--scenario", str(bad), "--controller", "open-loop", *FAKE,
                 "--out", str(tmp_path / "x.csv")])
    line = _one_line_error(capsys, code)
    assert str(bad) in line and "duration_s" in line and "400 digits" in line, line
    assert [p.name for p in tmp_path.iterdir()] == ["huge.toml"]


# --- 6: files ------------------------------------------------------------------------------------


def test_output_honours_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        assert main(["simulate", "--scenario", SHORT, "--controller", "open-loop", *FAKE,
                     "--out", str(tmp_path / "x.csv")]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "x.csv").stat().st_mode) == 0o640


def test_read_only_output_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "x.csv"
    out.write_text("keep me\n")
    out.chmod(0o444)
    code = main(["simulate", "--scenario", SHORT, "--controller", "open-loop", *FAKE,
                 "--out", str(out)])
    assert "not writable (read-only)" in _one_line_error(capsys, code)
    assert out.read_text() == "keep me\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]


def test_symlinked_output_is_written_through(tmp_path):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    assert main(["simulate", "--scenario", SHORT, "--controller", "open-loop", *FAKE,
                 "--out", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text().startswith("t,r1,r2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "real.csv"]


def test_output_equal_to_the_scenario_file_is_refused(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(Path(SHORT).read_text())
    before = scenario.read_bytes()
    for out in (scenario, tmp_path / "." / "s.toml"):
        code = main(["simulate", "--scenario", str(scenario), "--controller", "open-loop",
                     *FAKE, "--out", str(out)])
        assert "is the input file" in _one_line_error(capsys, code)
    assert scenario.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]


# --- 7: benchmark options checked before the runs ------------------------------------------------


def test_unwritable_csv_dir_found_before_the_runs(tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    start = time.perf_counter()
    code = main(["benchmark", "--controller", "open-loop", "--against", "faulty:Slow",
                 "--scenario", SHORT, *FAKE, "--csv-dir", str(folder)])
    elapsed = time.perf_counter() - start
    assert "--csv-dir" in _one_line_error(capsys, code) and elapsed < 1.0
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--noise", "0.1", "--seed", "-1"], "--seed = -1 is outside the allowed range"),
        (["--noise", "1e308", "--seed", "1"], ("--noise '1e308': expected one or two numbers in "
                                              "the allowed range [0, 10]")),
    ],
)
def test_noise_options_refused_before_the_plant(argv, message, tmp_path, capsys):
    # --plant names a plant that fails when made: the options must be refused before that
    code = main(["benchmark", "--controller", "open-loop", "--against", "open-loop",
                 "--scenario", SHORT, "--plant", "faulty:PlantInitRaises", *argv])
    assert message in _one_line_error(capsys, code)


# --- 8 and 9: step-response and steady-state -----------------------------------------------------


@pytest.mark.parametrize("duration, message", [
    ("10.4", "--duration = 10.4 is outside the allowed range [11, 86400] s"),
    ("60.5", "--duration = 60.5 is not a whole number of samples (Ts = 1 s)"),
])
def test_step_response_duration_must_be_on_the_grid(duration, message, tmp_path, capsys):
    out = tmp_path / "s.csv"
    code = main(["step-response", "--input", "av", "--step", "1", "--duration", duration,
                 "--out", str(out)])
    assert message in _one_line_error(capsys, code)
    assert list(tmp_path.iterdir()) == []


def test_step_response_valid_region_error_gives_the_time(tmp_path, capsys):
    # closing the valve to 10.8 % lowers the evaporating pressure below the property fits'
    # range a second after the step at 10 s
    out = tmp_path / "s.csv"
    code = main(["step-response", "--input", "av", "--step", "-38", "--duration", "60",
                 "--out", str(out)])
    line = _one_line_error(capsys, code)
    assert "plant left its valid region in the step from t = " in line
    assert list(tmp_path.iterdir()) == []


def test_steady_state_without_solution_names_the_options(capsys):
    code = main(["steady-state", "--av", "10"])
    line = _one_line_error(capsys, code)
    assert "--av 10 %, --n 36.45 Hz: the plant has no valid steady state there" in line


def test_initial_point_without_steady_state_names_initial_and_the_file(tmp_path, capsys):
    text = Path(SHORT).read_text().replace("Av_pct = 48.79", "Av_pct = 10.0")
    bad = tmp_path / "init.toml"
    bad.write_text(text)
    code = main(["simulate", "--scenario", str(bad), "--controller", "open-loop",
                 "--out", str(tmp_path / "x.csv")])
    line = _one_line_error(capsys, code)
    assert f"{bad}: [initial]: the plant has no valid steady state there" in line
    assert [p.name for p in tmp_path.iterdir()] == ["init.toml"]


# --- the generic path: OS errors and bugs --------------------------------------------------------


def test_os_error_and_bug_are_one_line():
    from refrig.cli.main import Command

    def add(parser):
        pass

    def os_error(args):
        raise PermissionError(13, "Permission denied", "/some/file")

    def bug(args):
        return {}["missing"]

    cmds = [Command("os", "h", add, os_error), Command("bug", "h", add, bug)]
    assert main(["os"], commands=cmds) == 2
    assert main(["bug"], commands=cmds) == 1


def test_warnings_are_one_line(capsys):
    import warnings

    from refrig.cli.main import Command

    def run(args):
        warnings.warn("first line\nsecond line", RuntimeWarning, stacklevel=1)

    assert main(["w"], commands=[Command("w", "h", lambda p: None, run)]) == 0
    assert capsys.readouterr().err == "refrig: warning: first line second line\n"


def test_ctrl_c_during_the_plant_compile(tmp_path):
    """The issue's reproduction: Ctrl-C while the plant's C code compiles (a fresh cache) was
    lost. Now: exit 130, one error line (after the compile's own one-line notice), no output,
    nothing left of the build in the cache."""
    import glob

    import refrig.plant.properties as props

    props.r404a()  # the fits exist in the user's cache; copy them so only the compile is new
    cache = tmp_path / "cache"
    cache.mkdir()
    shutil.copy(props.fit_cache_path(), cache / props.fit_cache_path().name)
    out = tmp_path / "s.csv"
    proc = popen_like_a_terminal(
        [sys.executable, "-m", "refrig", "step-response", "--input", "n", "--step", "1",
         "--duration", "60", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        env={**os.environ, "REFRIG_CACHE": str(cache)})
    deadline = time.monotonic() + 300
    while not glob.glob(str(cache / "plant" / ".build-*" / "*.c")) and proc.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)  # the compilers are running
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert _error_lines(err) == ["refrig step-response: interrupted (Ctrl-C); nothing written"]
    assert "Traceback" not in err
    assert not out.exists()
    assert sorted(p.name for p in cache.iterdir()) == sorted([props.fit_cache_path().name, "plant"])
    assert list((cache / "plant").iterdir()) == []


def test_tiny_sampling_period_is_refused(tmp_path, capsys):
    """Found by tests/test_fuzz.py: Ts_s = 1e-320 made duration_s / Ts_s infinite and the
    on-grid check crashed (OverflowError, exit 1)."""
    text = Path(SHORT).read_text().replace("Ts_s = 1.0", "Ts_s = 1e-320")
    bad = tmp_path / "tiny.toml"
    bad.write_text(text)
    code = main(["simulate", "--scenario", str(bad), "--controller", "open-loop", *FAKE,
                 "--out", str(tmp_path / "x.csv")])
    line = _one_line_error(capsys, code)
    assert f"{bad}: duration_s: duration_s / Ts_s must be at most" in line
