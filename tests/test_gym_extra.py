"""Gymnasium is optional (the extra ``refrig[gym]``): the package runs without it and
``import refrig.gym`` names the extra. Runs whether Gymnasium is installed or not (it is hidden
from a child interpreter)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_package_imports_without_gymnasium_and_refrig_gym_names_the_extra():
    code = ("import sys; sys.modules['gymnasium'] = None  # as if not installed\n"
            "import refrig, refrig.benchmark, refrig.benchmark.runner, refrig.cli.main\n"
            "refrig.benchmark.run_closed_loop\n"
            "try:\n    import refrig.gym\nexcept ImportError as e:\n    print(e)\n"
            "else:\n    print('imported')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert "refrig.gym needs the 'gym' extra: pip install 'refrig[gym]'" in out.stdout, (
        out.stdout + out.stderr)
