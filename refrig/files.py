"""Writing files safely: check the destination first, never leave a half-written file; and a
small TOML writer (:func:`dumps_toml`: the standard library reads TOML but does not write it).

Every write that replaces a file in place (results, caches, models, parameter files) goes through
:func:`write_atomic`: the content is written to a temporary file in the destination's folder, which
is then renamed over the destination (a rename within one folder is atomic), so a reader sees the
old file or the new one, never a part of it, and a failed write leaves no temporary behind.

Examples
--------
>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> write_text_atomic("a = 1\\n", folder / "x.toml").read_text()
'a = 1\\n'
>>> write_atomic(folder / "y.txt", lambda tmp: tmp.write_text("from a callback")).read_text()
'from a callback'
>>> sorted(p.name for p in folder.iterdir())
['x.toml', 'y.txt']
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np


def check_writable_file(path: str | Path, option: str) -> Path:
    """Fail early, before any computation, when ``path`` cannot be written.

    ``option`` names the command-line option (or field) in the error message.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a directory, expected a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"{option} {path}: folder {parent} is not writable")
    return path


def write_atomic(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary path next to ``path``, then rename it into place.

    Parameters
    ----------
    path : str or pathlib.Path
        The destination; its folder must exist.
    write : callable
        Writes the whole content to the path it is given (e.g. ``lambda p: df.to_csv(p)``).
        The temporary path ends in ``path``'s suffix, so writers that add a suffix when it is
        missing (``numpy.savez``) write exactly there.

    Returns
    -------
    pathlib.Path
        ``path``. If ``write`` raises, ``path`` is left as it was and the temporary is removed.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(text: str, path: str | Path, newline: str | None = None) -> Path:
    """Write ``text`` to ``path`` through :func:`write_atomic` (``newline`` as in ``open``)."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline=newline) as fh:
            fh.write(text)

    return write_atomic(path, write)


def write_bytes_atomic(data: bytes, path: str | Path) -> Path:
    """Write ``data`` to ``path`` through :func:`write_atomic`."""
    return write_atomic(path, lambda tmp: tmp.write_bytes(data))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # shortest round-trip form; valid TOML (e.g. 1e-05, 0.1)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # JSON string escapes are valid TOML
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(data: dict, _prefix: str = "") -> str:
    """Write a mapping of scalars, lists, tables and arrays of tables as TOML text."""
    lines, tables, arrays = [], [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            arrays.append((key, value))
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for key, value in tables:
        name = f"{_prefix}{key}"
        out += f"\n[{name}]\n" + dumps_toml(value, name + ".")
    for key, items in arrays:
        name = f"{_prefix}{key}"
        for item in items:
            out += f"\n[[{name}]]\n" + dumps_toml(item, name + ".")
    return out
