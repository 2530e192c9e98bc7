"""The live processes a test looks for in the process table (``/proc``): those that carry a
marker in their environment (``REFRIG_CACHE=<the test's cache>``: a command's children and
compilers inherit it) or in their command line."""

from __future__ import annotations

import os
import time
from pathlib import Path


def processes_with(marker: str, where: str = "environ") -> dict[int, str]:
    """``{pid: command line}`` of the other processes whose ``where`` (``"environ"`` or
    ``"cmdline"``) holds ``marker``. A zombie has neither any more, so it is not found."""
    found = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            if marker.encode() in (proc / where).read_bytes():
                found[int(proc.name)] = (proc / "cmdline").read_bytes().replace(
                    b"\0", b" ").decode()
        except OSError:  # ended meanwhile, or another user's
            continue
    return found


def gone(marker: str, within_s: float, where: str = "environ") -> list[str]:
    """The command lines of :func:`processes_with` still there after at most ``within_s``
    seconds (a killed process's children are torn down by the kernel a moment later)."""
    deadline = time.monotonic() + within_s
    while (left := processes_with(marker, where)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return list(left.values())
