"""Private copies of refrig's cache for the tests that start a new process on them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from refrig.plant import compiled
from refrig.plant.properties import cache_dir

REPO = Path(__file__).resolve().parent.parent


def copy_cache(dest: Path, plant=None, kind_keys: dict | None = None) -> Path:
    """``dest`` (made private) holding the property fits, the compiled ``plant``'s artefact
    if given, and the artefacts ``{kind: key}`` of other kinds."""
    dest.mkdir(mode=0o700, exist_ok=True)
    for npz in cache_dir().glob("r404a-fits-*.npz"):
        shutil.copy(npz, dest / npz.name)
    artefacts = {**({compiled.PLANT: plant.compiled_key} if plant is not None else {}),
                 **(kind_keys or {})}
    for kind, key in artefacts.items():
        compiled.private_folder(dest / kind.folder)
        shutil.copytree(compiled.cache_root(kind) / key, dest / kind.folder / key)
    return dest


def run_python(code: str, cache: Path) -> subprocess.CompletedProcess:
    """``code`` run by a new Python process with ``REFRIG_CACHE=cache``."""
    env = {**os.environ, "REFRIG_CACHE": str(cache), "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120, check=False)
