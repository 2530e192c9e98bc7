"""What the book was built with: package versions, the machine, and chapter wall times."""

from __future__ import annotations

__all__ = ["chapter_wall_times", "machine", "pinned_packages"]

import os
import platform
import re
from importlib import metadata
from pathlib import Path

import pandas as pd

from refrig.paths import REPO_ROOT


def pinned_packages(requirements: str | Path = REPO_ROOT / "environment" / "requirements.txt"
                    ) -> pd.DataFrame:
    """Each pinned requirement with its pinned and its installed version."""
    rows = []
    for line in Path(requirements).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([^\s;]+)", line)
        if not m:
            continue
        name, pinned = m.groups()
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = "not installed"
        rows.append({"package": name, "pinned": pinned, "installed": installed,
                     "matches": installed == pinned})
    return pd.DataFrame(rows).set_index("package")


def machine() -> dict[str, str]:
    """Python, operating system, processor and memory of this machine."""
    info = {
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "system": f"{platform.system()} {platform.release()}",
        "machine": platform.machine(),
        "logical cores": str(os.cpu_count()),
    }
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        m = re.search(r"^model name\s*:\s*(.+)$", cpuinfo.read_text(), re.MULTILINE)
        if m:
            info["processor"] = m.group(1).strip()
    meminfo = Path("/proc/meminfo")
    if meminfo.exists():
        m = re.search(r"^MemTotal:\s*(\d+) kB", meminfo.read_text(), re.MULTILINE)
        if m:
            info["memory"] = f"{int(m.group(1)) / 2**20:.1f} GiB"
    return info


def chapter_wall_times(cache_dir: str | Path = REPO_ROOT / "_build" / ".jupyter_cache"
                       ) -> pd.DataFrame:
    """Execution time of each chapter, from jupyter-book's execution cache.

    The cache (``execute_notebooks: cache``) keeps, per chapter, the wall time of the execution
    that produced its stored outputs. Returns an empty table when there is no cache (a checkout
    whose book has not been built).
    """
    cache_dir = Path(cache_dir)
    columns = ["chapter", "executed at (UTC)", "wall time (s)"]
    if not (cache_dir / "global.db").exists():
        return pd.DataFrame(columns=columns).set_index("chapter")
    from jupyter_cache import get_cache

    rows = []
    for rec in get_cache(str(cache_dir)).list_cache_records():
        path = Path(rec.uri)
        try:
            name = str(path.relative_to(REPO_ROOT))
        except ValueError:
            name = str(path)
        rows.append({"chapter": name, "executed at (UTC)": rec.created.strftime("%Y-%m-%d %H:%M"),
                     "wall time (s)": (rec.data or {}).get("execution_seconds")})
    df = pd.DataFrame(rows, columns=columns)
    # the newest record per chapter is the one the book shows
    return df.sort_values("executed at (UTC)").groupby("chapter").last().sort_index()
