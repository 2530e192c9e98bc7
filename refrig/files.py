"""Writing files safely: check the destination first, never leave a half-written file; and a
small TOML writer (:func:`~refrig.files.dumps_toml`: the standard library reads TOML but does not write it).

Every write that replaces a file in place (results, caches, models, parameter files) goes through
:func:`write_atomic`: the content is written to a temporary file in the destination's folder, which
is then renamed over the destination (a rename within one folder is atomic), so a reader sees the
old file or the new one, never a part of it, and a failed write leaves no temporary behind.
Commands check their outputs with :func:`check_writable_file` before any computation. The rules:

* nothing is written until the work succeeded; the temporary is removed on any failure, Ctrl-C
  included;
* a new file gets the permissions of the umask (``0666 & ~umask``, like ``open`` and the shell);
  a file that is replaced keeps its own permissions;
* a destination that exists but is not writable (read-only) is refused, not replaced; a file or
  folder without any write permission bit counts as read-only for root too;
* a destination that is a symbolic link is written *through*: the file the link points to is
  replaced atomically and the link stays a link (as the shell's ``>`` does); a link whose target
  folder does not exist is refused;
* a destination that is one of the command's input files (compared after resolving links, and
  as the same inode for hard links) is refused.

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

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

__all__ = [
    "check_writable_dir",
    "check_writable_file",
    "dumps_toml",
    "file_sha256",
    "write_atomic",
    "write_bytes_atomic",
    "write_text_atomic",
]


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, read in chunks (hex digest); ``OSError`` if unreadable.

    The one hash of a file's content that cache keys and stored settings use.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _umask() -> int:
    """The process umask, read without changing it where the system allows it."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # the portable way sets it; put it straight back
    os.umask(mask)
    return mask


def _target(path: Path) -> Path:
    """The file actually written for ``path``: the end of its chain of symbolic links."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _writable(path: Path) -> bool:
    """Writable by this process, and not made read-only with ``chmod a-w``.

    The mode bits are read as well as ``os.access``, because ``os.access`` says yes to root for
    everything: a file or folder without any write bit is read-only by intent, for root too.
    """
    try:
        return os.access(path, os.W_OK) and bool(path.stat().st_mode & 0o222)
    except OSError:
        return False


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def check_writable_file(path: str | Path, option: str,
                        inputs: Iterable[str | Path | None] = ()) -> Path:
    """Fail early, before any computation, when ``path`` cannot or must not be written.

    Parameters
    ----------
    path : str or Path
        The output file.
    option : str
        The command-line option (or field) named in the error message.
    inputs : iterable of paths, optional
        The command's input files; ``path`` must be none of them (``None`` entries are skipped).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``path`` is a folder, its folder does not exist or is not writable, it exists and is
        not writable, or it is one of ``inputs``.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a directory, expected a file name")
    target = _target(path)
    if target.is_dir():
        raise ValueError(f"{option} {path}: links to the directory {target}, expected a file")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        what = f"links to {target}, whose folder" if target != path else "folder"
        raise ValueError(f"{option} {path}: {what} {parent} does not exist")
    if not _writable(parent):
        raise ValueError(f"{option} {path}: folder {parent} is not writable")
    if target.exists() and not _writable(target):
        raise ValueError(f"{option} {path}: the file is not writable (read-only); refusing to "
                         "replace it")
    for source in inputs:
        if source is not None and _same_file(path, Path(source)):
            raise ValueError(f"{option} {path}: is the input file {source}; writing it would "
                             "destroy the input, choose another name")
    return path


def check_writable_dir(path: str | Path, option: str) -> Path:
    """Fail early when ``path`` is not an existing folder that can be written into."""
    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"{option} {path}: no such folder")
    if not (_writable(path) and os.access(path, os.X_OK)):
        raise ValueError(f"{option} {path}: folder is not writable")
    return path


def write_atomic(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary path next to ``path``, then rename it into place.

    Follows the rules of the module docstring (umask, kept permissions, symbolic links written
    through, read-only files refused).

    Parameters
    ----------
    path : str or pathlib.Path
        The destination; its folder (or, for a link, its target's folder) must exist.
    write : callable
        Writes the whole content to the path it is given (e.g. ``lambda p: df.to_csv(p)``).
        The temporary path ends in ``path``'s suffix, so writers that add a suffix when it is
        missing (``numpy.savez``) write exactly there.

    Returns
    -------
    pathlib.Path
        ``path``. If ``write`` raises, ``path`` is left as it was and the temporary is removed.

    Raises
    ------
    ValueError
        If ``path`` exists and is not writable.
    """
    path = Path(path)
    target = _target(path)
    if target.exists():
        if not _writable(target):
            raise ValueError(f"{path}: the file is not writable (read-only); refusing to "
                             "replace it")
        mode = target.stat().st_mode & 0o7777
    else:
        mode = 0o666 & ~_umask()
    folder = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{target.suffix}",
                               dir=folder)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(text: str, path: str | Path, newline: str | None = None) -> Path:
    """Write ``text`` to ``path`` through :func:`write_atomic` (``newline`` as in ``open``)."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline=newline, encoding="utf-8") as fh:
            fh.write(text)

    return write_atomic(path, write)


def write_bytes_atomic(data: bytes, path: str | Path) -> Path:
    """Write ``data`` to ``path`` through :func:`write_atomic` (cache files: all or nothing;
    two processes writing the same path at once each write their own temporary, the last
    rename wins and both leave a complete file)."""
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
