"""The two environment files pin the same set, and the set is the one installed."""

from __future__ import annotations

import re
from importlib.metadata import PackageNotFoundError, version

import pytest
import yaml

from refrig.paths import REPO_ROOT

ENV_DIR = REPO_ROOT / "environment"
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)$")


def _normalise(name: str) -> str:
    """Package names compare case-insensitively with ``-``, ``_`` and ``.`` alike (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _parse_pins(lines: list[str], source: str) -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in lines:
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        match = PIN.match(line)
        assert match, f"{source}: {line!r} is not an exact pin `name==version`"
        name = _normalise(match.group(1))
        assert name not in pins, f"{source}: {name} pinned twice"
        pins[name] = match.group(2)
    return pins


def requirements_pins() -> dict[str, str]:
    text = (ENV_DIR / "requirements.txt").read_text(encoding="utf-8")
    return _parse_pins(text.splitlines(), "requirements.txt")


def environment_yml() -> dict:
    return yaml.safe_load((ENV_DIR / "environment.yml").read_text(encoding="utf-8"))


def conda_pip_pins() -> dict[str, str]:
    deps = environment_yml()["dependencies"]
    pip_sections = [d["pip"] for d in deps if isinstance(d, dict) and "pip" in d]
    assert len(pip_sections) == 1, "environment.yml needs exactly one pip: section"
    return _parse_pins(pip_sections[0], "environment.yml")


def test_requirements_and_environment_yml_pin_the_same_set():
    assert requirements_pins() == conda_pip_pins()


def test_environment_yml_uses_python_311():
    deps = environment_yml()["dependencies"]
    assert "python=3.11" in deps
    assert "pip" in deps


def test_core_dependencies_are_pinned():
    core = {
        "numpy", "scipy", "pandas", "matplotlib", "control", "casadi", "coolprop",
        "jupyter-book", "jupytext", "nbclient", "nbval", "pytest", "tqdm",
        "nfoursid", "ipykernel", "ruff", "sphinx-mathjax-offline", "playwright",
    }
    pins = requirements_pins()
    assert core <= set(pins), f"not pinned: {sorted(core - set(pins))}"
    assert pins["jupyter-book"].startswith("1."), "the book is written for Jupyter Book 1"


@pytest.mark.book_environment
@pytest.mark.parametrize("name, pinned", sorted(requirements_pins().items()))
def test_installed_version_is_the_pinned_one(name, pinned):
    try:
        installed = version(name)
    except PackageNotFoundError:
        pytest.fail(f"{name} is pinned but not installed")
    assert installed == pinned, f"{name}: installed {installed}, pinned {pinned}"
