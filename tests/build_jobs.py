"""Jobs that run in other processes in the tests (a build process of
:func:`refrig.plant.compiled.build_in_child`, a worker of a sweep's pool): module-level
functions that those processes import (this folder is on the tests' ``sys.path``)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import warnings
from pathlib import Path

from refrig.errors import CacheWarning
from refrig.plant import compiled


def doubled_with_a_warning(x: float) -> tuple[float, int, bool]:
    """``2 x``, the process id and whether this is a build process; warns once."""
    warnings.warn("made in the build process", CacheWarning)
    return 2 * x, os.getpid(), compiled._IN_BUILD_PROCESS


def no_compiler() -> None:
    raise RuntimeError("no C compiler here")


def dies() -> None:
    os._exit(3)


def _folder(root: str, key: str) -> Path:
    """Where a build process of this pid keeps its work under ``root``."""
    return Path(root) / f".build-{key[:12]}-{os.getpid()}-x"


def stuck(root: str, key: str, marker: str) -> None:
    """Like a build process inside a long call of a C++ library: SIGTERM is held off (blocked)
    and the build folder is never removed by this process; its 'compiler' (a ``sleep`` whose
    command line carries ``marker``) is in its process group."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    _folder(root, key).mkdir(parents=True)
    subprocess.Popen(["sleep", marker])
    time.sleep(60)


def cleans_up(root: str, key: str, marker: str) -> None:
    """Like a build process waiting for its compilers: acts on SIGTERM (SystemExit) at once and
    removes its build folder (made with SIGTERM held off, so that no signal comes between the
    folder and the clean-up that removes it)."""
    folder = _folder(root, key)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    folder.mkdir(parents=True)
    try:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
        subprocess.Popen(["sleep", marker])
        time.sleep(60)
    finally:
        folder.rmdir()


def cache_warning_action() -> str:
    """What this process does with a CacheWarning: 'ignored', 'raised' or 'shown'."""
    with warnings.catch_warnings(record=True) as caught:
        try:
            warnings.warn("a notice", CacheWarning)
        except CacheWarning:
            return "raised"
    return "shown" if caught else "ignored"
