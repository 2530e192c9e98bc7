"""The command line answers --help and --version, both as a console script and as a module."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import refrig
from refrig.cli.main import Command, main

# The console script sits next to the interpreter in a virtual environment; fall back to PATH.
_SCRIPT = Path(sys.executable).with_name("refrig")
REFRIG = str(_SCRIPT) if _SCRIPT.exists() else shutil.which("refrig")

ENTRY_POINTS = {
    "console script": [REFRIG],
    "python -m refrig": [sys.executable, "-m", "refrig"],
}


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=120)


@pytest.fixture(params=sorted(ENTRY_POINTS), ids=sorted(ENTRY_POINTS))
def entry(request) -> list[str]:
    cmd = ENTRY_POINTS[request.param]
    assert cmd[0] is not None, "the `refrig` console script is not installed (pip install -e .)"
    return cmd


def test_help(entry):
    result = _run([*entry, "--help"])
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: refrig")
    assert "--version" in result.stdout


def test_version_equals_package_version(entry):
    result = _run([*entry, "--version"])
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"refrig {refrig.__version__}"


def test_version_equals_installed_metadata():
    from importlib.metadata import version

    assert version("refrig") == refrig.__version__


def test_unknown_option_is_a_usage_error(entry):
    result = _run([*entry, "--no-such-option"])
    assert result.returncode == 2
    assert "error" in result.stderr


# In-process tests of the dispatcher with a command made up for the test.
def _add(parser):
    parser.add_argument("--x", type=float, required=True)


def _run_x(args):
    if args.x < 0:
        raise ValueError(f"--x must be >= 0, got {args.x}")
    print(f"x={args.x}")
    return 0


TEST_COMMANDS = [Command("echo-x", "print x", _add, _run_x)]


def test_command_runs(capsys):
    assert main(["echo-x", "--x", "1.5"], commands=TEST_COMMANDS) == 0
    assert capsys.readouterr().out == "x=1.5\n"


def test_value_error_is_one_line_and_exit_2(capsys):
    assert main(["echo-x", "--x", "-1"], commands=TEST_COMMANDS) == 2
    captured = capsys.readouterr()
    assert captured.err == "refrig echo-x: error: --x must be >= 0, got -1.0\n"
    assert "Traceback" not in captured.err


def test_missing_command_is_a_usage_error(capsys):
    assert main([], commands=TEST_COMMANDS) == 2
    assert "a command is required" in capsys.readouterr().err


def test_bad_argument_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["echo-x", "--x", "not-a-number"], commands=TEST_COMMANDS)
    assert exc.value.code == 2
