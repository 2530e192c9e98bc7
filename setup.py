"""The build step that puts the data files a run reads into the wheel.

Everything else is declared in ``pyproject.toml``. The repository's ``data/`` is the one source
of the data files (nothing is copied in git): building a wheel (``pip wheel .``, ``python -m
build``, or a wheel from the sdist, which ``MANIFEST.in`` gives the same folders) copies the
folders of :data:`refrig.paths.PACKAGED_DATA_DIRS` (``data/input``, ``data/generated``) into the
package as ``refrig/_data/`` (:data:`refrig.paths.PACKAGED_DATA`), which an installed refrig
reads through ``importlib.resources``. An editable install copies nothing: it reads the
checkout's ``data/``.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def _paths():
    """``refrig/paths.py`` of this tree, loaded on its own (the build imports no other module of
    refrig, whose dependencies the build environment does not have)."""
    spec = importlib.util.spec_from_file_location("_refrig_paths", ROOT / "refrig" / "paths.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def packaged_files() -> dict[str, Path]:
    """The data files of the wheel: ``{path inside the package: source file}``, e.g.
    ``{"_data/input/plant/parameters.toml": .../data/input/plant/parameters.toml}``.

    Raises
    ------
    SystemExit
        If the tree has no ``data/`` (an sdist made without ``MANIFEST.in``).
    """
    paths = _paths()
    if not paths.SOURCE_CHECKOUT:
        raise SystemExit(f"setup.py: {paths.SOURCE_DATA_DIR} is missing; a wheel is built from "
                         "a source tree that has data/ (the repository or its sdist)")
    out = {}
    for folder in paths.PACKAGED_DATA_DIRS:
        for source in sorted(folder.rglob("*")):
            if source.is_file() and "__pycache__" not in source.parts:
                rel = source.relative_to(paths.DATA_DIR).as_posix()
                out[f"{paths.PACKAGED_DATA}/{rel}"] = source
    if not out:
        raise SystemExit(f"setup.py: no data file under {paths.SOURCE_DATA_DIR}")
    return out


class BuildPyWithData(build_py):
    """``build_py`` that also copies :func:`packaged_files` into the built package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the checkout's data/
        package = Path(self.build_lib) / "refrig"
        shutil.rmtree(package / _paths().PACKAGED_DATA, ignore_errors=True)  # no stale file
        for rel, source in packaged_files().items():
            target = package / rel
            self.mkpath(str(target.parent))
            self.copy_file(str(source), str(target), preserve_mode=False)


setup(cmdclass={"build_py": BuildPyWithData})
