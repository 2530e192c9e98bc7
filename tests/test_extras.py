"""The extras name the optional needs: refrig.extras agrees with pyproject.toml, and a command
whose extra is missing says which one to install, in one line, exit code 2, writing nothing."""

from __future__ import annotations

import re
import sys
import tomllib

import pytest

from refrig.cli.main import main
from refrig.extras import EXTRAS, MissingExtraError, install_hint, require
from refrig.paths import REPO_ROOT

PYPROJECT = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text(encoding="utf-8"))
DECLARED = PYPROJECT["project"]["optional-dependencies"]


def _name(requirement: str) -> str:
    """The distribution of a requirement (``"jupyter-book>=1,<2"`` -> ``jupyter-book``),
    normalised as PEP 503 does."""
    name = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", requirement).group(0)
    return re.sub(r"[-_.]+", "-", name).lower()


def _pins() -> set[str]:
    text = (REPO_ROOT / "environment" / "requirements.txt").read_text(encoding="utf-8")
    return {_name(line) for line in text.splitlines() if line.strip() and line[0] != "#"}


def test_every_extra_of_refrig_extras_is_declared_with_its_modules():
    assert set(EXTRAS) == {"tune", "bench", "gym", "book"} <= set(DECLARED)
    for extra, modules in EXTRAS.items():
        distributions = {_name(r) for r in DECLARED[extra]}
        for module in modules:  # each module's distribution has the module's name, - for _
            assert _name(module) in distributions, (extra, module, sorted(distributions))


@pytest.mark.parametrize("extra", ["tune", "gym", "book"])
def test_the_book_environment_pins_what_the_extras_bring(extra):
    # the book's pinned environment runs the search, the Gymnasium section and the book itself
    # (the peer tools of `bench` are not in it: bench/peers.py only, with `pip install .[bench]`)
    missing = {_name(r) for r in DECLARED[extra]} - _pins()
    assert not missing, f"refrig[{extra}] brings {sorted(missing)}, not pinned in environment/"


def test_require_names_the_extra_and_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # as if not installed
    with pytest.raises(MissingExtraError) as info:
        require("tune", "optuna", "refrig tune")
    message = str(info.value)
    assert message.startswith("refrig tune needs the 'tune' extra: pip install 'refrig[tune]'")
    assert "\n" not in message and info.value.name == "optuna"
    # an ImportError for Python, a ValueError for the command line (one line, exit 2)
    assert isinstance(info.value, ImportError) and isinstance(info.value, ValueError)
    assert install_hint("gym") == "pip install 'refrig[gym]'"


def test_require_returns_the_module_when_it_is_installed(monkeypatch):
    import json

    monkeypatch.setitem(EXTRAS, "book", ("json",))  # a module that is always there
    assert require("book", "json", "x") is json


def test_require_refuses_a_module_that_is_not_of_the_extra():
    with pytest.raises(ValueError, match="'numpy' is not a module of the extra 'tune'"):
        require("tune", "numpy", "refrig tune")


def test_refrig_tune_without_optuna_names_the_extra_exit_2_nothing_written(
        monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "optuna", None)
    out = tmp_path / "best.toml"
    assert main(["tune", "--trials", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("refrig tune: error: refrig tune needs the 'tune' extra: pip install "
                   "'refrig[tune]' (import of optuna halted; None in sys.modules)"), err
    assert list(tmp_path.iterdir()) == []


def test_refrig_tune_dask_without_distributed_names_the_extra(monkeypatch, tmp_path, capsys):
    pytest.importorskip("optuna")  # pinned in environment/: the check after Optuna's
    monkeypatch.setitem(sys.modules, "distributed", None)
    out = tmp_path / "best.toml"
    assert main(["tune", "--trials", "1", "--dask", "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "refrig tune --dask needs the 'tune' extra: pip install 'refrig[tune]'" in err, err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
