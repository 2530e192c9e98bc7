"""The public API is declared: ``__all__`` in each public module, and complete export maps.

Each public module of ``plant/``, ``identification/``, ``benchmark/``, ``gym/`` and the top-level
modules lists its public names in ``__all__`` (what the API reference, ``book/api.md``,
documents), each name there exists, and the subpackage's ``__init__`` re-exports every one of them, each from its
own module.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "refrig"
#: Subpackages whose export maps are checked.
SUBPACKAGES = ("plant", "identification", "benchmark", "gym")
TOP_LEVEL = ("errors", "extras", "files", "paths", "processes", "published")


def _modules(subpackage: str) -> list[str]:
    return sorted(p.stem for p in (PACKAGE / subpackage).glob("*.py")
                  if not p.name.startswith("_"))


PUBLIC = [f"refrig.{s}.{m}" for s in SUBPACKAGES for m in _modules(s)] + [
    f"refrig.{m}" for m in TOP_LEVEL]


def _needs_optional(name: str) -> None:
    """Skip a module of ``refrig.gym`` when Gymnasium, its extra (``refrig[gym]``), is absent
    (it is pinned in environment/, so the book's environment always checks them)."""
    if name.split(".")[1] == "gym":
        pytest.importorskip("gymnasium")


@pytest.mark.parametrize("name", PUBLIC)
def test_every_public_module_declares_all(name):
    _needs_optional(name)
    module = importlib.import_module(name)
    declared = getattr(module, "__all__", None)
    assert declared is not None, f"{name} has no __all__"
    missing = [n for n in declared if not hasattr(module, n)]
    assert not missing, f"{name}.__all__ names what the module does not define: {missing}"
    assert len(set(declared)) == len(declared), f"{name}.__all__ repeats a name"


@pytest.mark.parametrize("subpackage", SUBPACKAGES)
def test_the_export_map_is_complete(subpackage):
    _needs_optional(f"refrig.{subpackage}")
    package = importlib.import_module(f"refrig.{subpackage}")
    for module in _modules(subpackage):
        full = f"refrig.{subpackage}.{module}"
        names = importlib.import_module(full).__all__
        absent = [n for n in names if n not in package.__all__]
        assert not absent, f"refrig.{subpackage} does not re-export {full}: {absent}"
        for n in names:
            assert getattr(package, n) is getattr(importlib.import_module(full), n), (
                f"refrig.{subpackage}.{n} is not {full}.{n}")


def test_the_api_reference_documents_every_public_module():
    # the book's API page lists its modules by hand (one automodule each); a module added to the
    # package and not to the page would be public but undocumented
    page = (PACKAGE.parent / "book" / "api.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^\.\. automodule:: (\S+)$", page, flags=re.MULTILINE))
    layers = ("plant", "control", "identification", "benchmark", "gym", "tuning",
              "report")  # not cli
    public = {f"refrig.{s}.{m}" for s in layers for m in _modules(s)} | {
        f"refrig.{m}" for m in TOP_LEVEL}
    missing = sorted(public - documented)
    assert not missing, f"book/api.md has no automodule for {missing}"
