"""The layers of the package: a module names only modules of its own layer or of lower ones.

Layers, low to high::

    top-level modules (errors, files, paths, published, _exports, __init__)
    < plant < control < identification < benchmark < gym < tuning < report (= study) < cli

Every module of ``refrig/`` is parsed (nothing is imported) and each name it gives of another
module counts, wherever it is written:

* ``import refrig.x.y`` and ``from refrig.x import y`` (relative imports resolved), at module
  level or inside a function (a lazy import is a dependency all the same), and inside
  ``if TYPE_CHECKING:`` too: no exception is made for it, because an annotation that names a
  higher layer is a dependency of the API (the reader and Sphinx follow it), and no module needs
  one today;
* a string constant that is exactly a dotted name ``"refrig.x.y"`` or an object reference
  ``"refrig.x.y:attr"`` (registries, default ``--plant``/``--controller`` names, lazy export
  maps): such a string is imported later by :func:`importlib.import_module` and is an import
  that no import statement shows.

``refrig/study/`` is the layer of ``refrig/report/`` (the package that replaces it), so that the
test holds before and after that move. ``refrig/__main__.py`` is the entry point of
``python -m refrig`` and belongs with the command line (it only calls :func:`refrig.cli.main.main`).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "refrig"

#: Layer of each subpackage (and of the top-level modules, ``""``), low to high.
LAYERS = {
    "": 0,
    "plant": 1,
    "control": 2,
    "identification": 3,
    "benchmark": 4,
    "gym": 5,  # the Gymnasium environment: the benchmark stepped by a policy
    "tuning": 6,
    "report": 7,
    "study": 7,  # replaced by report/; the same layer, so the test holds before and after
    "cli": 8,
}
#: Top-level modules that sit in a subpackage's layer instead of layer 0, and why.
TOP_LEVEL_EXCEPTIONS = {
    "__main__": "cli",  # ``python -m refrig``: the command line's entry point
}
LAYER_NAMES = {0: "top-level"} | {v: k for k, v in LAYERS.items() if k and k != "study"}

#: A string that names a module (``refrig.x.y``) or an object in one (``refrig.x.y:attr``).
REFERENCE = re.compile(r"refrig(?:\.[A-Za-z_]\w*)+(?::[A-Za-z_][\w.]*)?")


def module_name(path: Path) -> str:
    """``refrig/plant/model.py`` -> ``refrig.plant.model``; a package's ``__init__`` -> the
    package."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(name: str) -> str:
    """The layer (a key of :data:`LAYERS`) of the module ``name`` (``refrig...``).

    A top-level name that is not a module (``refrig.__version__``) is in the top layer.
    """
    parts = name.split(".")
    if len(parts) == 1:
        return ""
    first = parts[1]
    if first in LAYERS:
        return first
    if (PACKAGE / first).is_dir():
        raise AssertionError(f"refrig/{first}/ has no layer: add it to LAYERS in "
                             f"{Path(__file__).name}")
    return TOP_LEVEL_EXCEPTIONS.get(first, "")


def _resolve(module: str | None, level: int, here: str, is_package: bool) -> str:
    """The absolute name of ``from <level dots><module> import ...`` written in ``here``."""
    if level == 0:
        return module or ""
    base = here.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def references(path: Path, source: str | None = None) -> list[tuple[int, str, str]]:
    """Every ``(line, name of a refrig module, how it is named)`` that the module at ``path``
    gives (its text, or ``source`` if given)."""
    here = module_name(path)
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text() if source is None else source, filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "refrig":
                    found.append((node.lineno, alias.name, f"import {alias.name}"))
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module, node.level, here, is_package)
            if base.split(".")[0] != "refrig":
                continue
            for alias in node.names:
                # ``from refrig import plant`` names the subpackage, ``from refrig.plant
                # import model`` the module; ``from x import name`` names x
                sub = f"{base}.{alias.name}"
                target = sub if _is_module(sub) else base
                found.append((node.lineno, target, f"from {base} import {alias.name}"))
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and REFERENCE.fullmatch(node.value)):
            target = node.value.split(":")[0]
            found.append((node.lineno, target, f"the string {node.value!r}"))
    return found


def _is_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:])
    return (PACKAGE / rel).is_dir() or (PACKAGE / rel).with_suffix(".py").is_file()


def modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def violations(sources: dict[Path, str | None] | None = None) -> list[str]:
    """One line per reference from a lower layer to a higher one, e.g. ``refrig/control/x.py:12:
    layer control names the higher layer benchmark (refrig.benchmark.baselines, how)``.

    ``sources`` maps module paths to their text (None: read the file); default every module.
    """
    if sources is None:
        sources = dict.fromkeys(modules())
    out = []
    for path, source in sources.items():
        own = layer_of(module_name(path))
        for line, target, how in references(path, source):
            other = layer_of(target)
            if LAYERS[other] > LAYERS[own]:
                rel = path.relative_to(PACKAGE.parent)
                out.append(f"{rel}:{line}: layer {LAYER_NAMES[LAYERS[own]]} names the higher "
                           f"layer {LAYER_NAMES[LAYERS[other]]} ({target}, {how})")
    return out


def test_every_subpackage_has_a_layer():
    for folder in sorted(p for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()):
        layer_of(f"refrig.{folder.name}")


def test_no_lower_layer_names_a_higher_one():
    found = violations()
    assert not found, ("a lower layer names a higher one (layers, low to high: top-level < "
                       "plant < control < identification < benchmark < gym < tuning < report "
                       "< cli):\n"
                       + "\n".join(found))


# --- the checker itself -------------------------------------------------------------------------


@pytest.mark.parametrize(("rel", "text", "expected"), [
    ("control/x.py", "from refrig.benchmark.baselines import make_c1\n",
     "layer control names the higher layer benchmark"),
    ("control/x.py", "def f():\n    import refrig.tuning.search\n",
     "layer control names the higher layer tuning"),
    ("plant/x.py", "REGISTRY = {'c1': 'refrig.benchmark.baselines:make_c1'}\n",
     "the string 'refrig.benchmark.baselines:make_c1'"),
    ("errors.py", "from refrig import plant\n", "layer top-level names the higher layer plant"),
    ("plant/x.py", "from ..control import rmpc\n", "from refrig.control import rmpc"),
    ("benchmark/x.py", ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                        "    from refrig.report.results import x\n"), "higher layer report"),
])
def test_the_checker_finds_upward_references(rel, text, expected):
    found = violations({PACKAGE / rel: text})
    assert len(found) == 1 and expected in found[0], found
    assert found[0].startswith(f"refrig/{rel}:")


@pytest.mark.parametrize(("rel", "text"), [
    ("benchmark/x.py", "from refrig.control.protocol import Controller\nimport refrig.plant\n"),
    ("cli/x.py", "PLANT = 'refrig.plant.model:PlantSimulator'\n"),
    ("control/x.py", "\"\"\"Uses refrig.benchmark.runner (prose, not a reference).\"\"\"\n"),
    ("study/x.py", "from refrig.report import tables\n"),  # the same layer
    ("__main__.py", "from refrig.cli.main import main\n"),
])
def test_the_checker_allows_references_downwards_and_prose(rel, text):
    assert violations({PACKAGE / rel: text}) == []
