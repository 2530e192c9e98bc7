"""Writing files safely: check the destination first, never leave a half-written file; and a
small TOML writer (:func:`~refrig.files.dumps_toml`: the standard library reads TOML but does not write it).

Every write that replaces a file in place (results, caches, models, parameter files) goes through
:func:`write_atomic`: the content is written to a temporary file in the destination's folder, which
is then renamed over the destination (a rename within one folder is atomic), so a reader sees the
old file or the new one, never a part of it, and a failed write leaves no temporary behind.
Commands check their outputs with :func:`check_writable_file` before any computation. The rules:

* nothing is written until the work succeeded; the temporary is removed on any failure, Ctrl-C
  and SIGTERM included; a temporary's name carries its writer's pid, and one left by a
  process killed outright (SIGKILL) is removed by the next write into its folder
  (:func:`sweep_stale_temporaries`);
* a new file gets the permissions of the umask (``0666 & ~umask``, like ``open`` and the shell);
  a file that is replaced keeps its own permissions;
* a destination that exists but is not writable (read-only) is refused, not replaced; a file or
  folder without any write permission bit counts as read-only for root too;
* a destination that is a symbolic link is written *through*: the file the link points to is
  replaced atomically and the link stays a link (as the shell's ``>`` does); a link whose target
  folder does not exist is refused;
* a destination that is one of the command's input files (compared after resolving links, and
  as the same inode for hard links) is refused;
* a destination inside the data of an installed package (``site-packages/refrig/_data``) is
  refused (:func:`refrig.paths.check_writable`): only a source checkout writes ``data/``;
* a destination that is a *stream* -- a character device (``/dev/null``, a terminal), a FIFO,
  or a file descriptor (``/dev/stdout``, ``/dev/fd/N``, ``/proc/...``) -- is written to as a
  stream, never replaced: the content is made in full in a private temporary folder first, then
  copied into the stream (so a failure writes nothing there; a reader that stops early, as
  ``| head`` does, ends the copy). A FIFO is opened as the shell's ``>`` does, waiting for its
  reader. Any other special file (a socket, a block device) is refused.

One check serves every command (:class:`CommandFiles`): a command declares each file it reads
(:meth:`CommandFiles.input`) and each it writes (:meth:`CommandFiles.output`) before any work,
and before any user code runs (a controller or plant module is imported only after). The rule:

* no output is the same file as an input (``os.path.samefile``: symbolic links and hard links
  included; for a file that does not exist yet, the same path after resolving links) or as
  another output, streams excepted (writing two outputs into ``/dev/null`` destroys nothing);
* an input is a regular file of at most :data:`MAX_INPUT_BYTES` (a FIFO, ``/dev/zero`` or a
  folder is refused in one line instead of blocking or filling the memory), and
  :func:`read_input_bytes` reads one without ever blocking on a special file;
* an output path is made absolute when it is declared, so that a controller that changes the
  working directory (``os.chdir``) cannot move it.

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
import math
import os
import re
import shutil
import stat
import sys
import tempfile
import tomllib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from refrig.paths import check_writable as _check_not_installed_data

__all__ = [
    "MAX_INPUT_BYTES",
    "MAX_TOML_DEPTH",
    "TOML_INT_RANGE",
    "CommandFiles",
    "InputFileError",
    "TOMLFileError",
    "check_input_file",
    "check_writable_dir",
    "check_writable_file",
    "dumps_toml",
    "file_sha256",
    "is_stream",
    "loads_toml",
    "module_file",
    "read_input_bytes",
    "read_input_text",
    "sweep_stale_temporaries",
    "text_writer",
    "toml_string",
    "write_all_atomic",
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


def _kind(mode: int) -> str | None:
    """What a special file is, in words (None for a regular file)."""
    for test, name in ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISDIR, "a folder")):
        if test(mode):
            return name
    return None if stat.S_ISREG(mode) else "not a regular file"


#: Where a path names an open file descriptor rather than a file (``/dev/stdout`` links there).
_DESCRIPTOR_ROOTS = ("/proc/", "/dev/fd/")


def _via_descriptor(path: Path) -> bool:
    """Whether ``path`` or a link on its way names a file descriptor (``/dev/stdout``)."""
    p = os.path.abspath(path)
    for _ in range(40):  # the kernel's limit on nested links
        if p.startswith(_DESCRIPTOR_ROOTS):
            return True
        if not os.path.islink(p):
            return False
        p = os.path.abspath(os.path.join(os.path.dirname(p), os.readlink(p)))
    return False


def is_stream(path: str | Path) -> bool:
    """Whether ``path`` is an existing stream (a character device, a FIFO, a file descriptor):
    written to, never replaced."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode) or (
        stat.S_ISREG(mode) and _via_descriptor(Path(path)))


def check_writable_file(path: str | Path, option: str,
                        inputs: Iterable[str | Path | None] = (), streams: bool = True) -> Path:
    """Fail early, before any computation, when ``path`` cannot or must not be written.

    Parameters
    ----------
    path : str or Path
        The output file.
    option : str
        The command-line option (or field) named in the error message.
    inputs : iterable of paths, optional
        The command's input files; ``path`` must be none of them (``None`` entries are skipped).
    streams : bool
        Accept a stream (a character device, a FIFO, ``/dev/stdout``), written to as a stream;
        False for a file that is read back (a study's storage).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``path`` is a folder or a special file that is not a stream, its folder does not
        exist or is not writable, it exists and is not writable, or it is one of ``inputs``.
    """
    path = Path(path)
    if is_stream(path):
        if not streams:
            raise ValueError(f"{option} {path}: is {_kind(os.stat(path).st_mode) or 'a stream'}"
                             ", not a regular file (this file is read back)")
        if not os.access(path, os.W_OK):
            raise ValueError(f"{option} {path}: the stream is not writable")
        return path
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a directory, expected a file name")
    target = _target(path)
    _check_not_installed_data(target, option)
    if target.is_dir():
        raise ValueError(f"{option} {path}: links to the directory {target}, expected a file")
    if target.exists() and _kind(target.stat().st_mode) is not None:
        raise ValueError(f"{option} {path}: is {_kind(target.stat().st_mode)}; refusing to "
                         "replace it (refrig writes regular files and streams)")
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


#: Largest input file refrig reads (bytes). The largest inputs are trial tables (about 350 bytes
#: a trial; the stored ones are below 150 kB) and parameter or scenario files (a few kB), so
#: 64 MiB is some 190 000 trials, far beyond any search, while a parser's copies of it stay far
#: below the memory of a laptop (``/dev/zero`` or a runaway file is refused, not read).
MAX_INPUT_BYTES = 64 * 2**20


class InputFileError(ValueError):
    """An input that is not a regular file, or is larger than :data:`MAX_INPUT_BYTES`."""


def _check_input_stat(st: os.stat_result, label: str, limit: int) -> None:
    kind = _kind(st.st_mode)
    if kind is not None:
        raise InputFileError(f"{label}: is {kind}, not a regular file; refrig reads its inputs "
                             "from regular files only")
    if st.st_size > limit:
        raise InputFileError(f"{label}: {st.st_size} bytes, more than the {limit} bytes an "
                             "input file may have")


def check_input_file(path: str | Path, option: str, limit: int = MAX_INPUT_BYTES) -> Path:
    """Fail early when an existing input ``path`` is not a regular file or is too large (a
    missing file is left to its reader's message). Never opens the file, so never blocks.

    Raises
    ------
    InputFileError
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError:
        return path
    _check_input_stat(st, f"{option} {path}", limit)
    return path


def read_input_bytes(path: str | Path, label: str | None = None,
                     limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file, refusing a special file or one over ``limit`` bytes.

    The file is opened without blocking (``O_NONBLOCK``: a FIFO without a writer does not hang
    the open) and checked on the open descriptor, so a file swapped for a FIFO after a check is
    refused too.

    Parameters
    ----------
    path : str or Path
    label : str, optional
        How the file is named in the message (e.g. ``"--params p.toml"``); default the path.
    limit : int
        Largest size read, bytes.

    Raises
    ------
    FileNotFoundError, OSError
        If it cannot be opened.
    InputFileError
        If it is not a regular file or is larger than ``limit``.
    """
    label = str(path) if label is None else label
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        _check_input_stat(os.fstat(fd), label, limit)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as fh:
            fd = -1  # closed by the file object
            data = fh.read(limit + 1)
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:
        raise InputFileError(f"{label}: more than the {limit} bytes an input file may have")
    return data


def read_input_text(path: str | Path, label: str | None = None, encoding: str = "utf-8",
                    limit: int = MAX_INPUT_BYTES) -> str:
    """:func:`read_input_bytes` decoded, with universal newlines (as ``Path.read_text``)."""
    text = read_input_bytes(path, label, limit).decode(encoding)
    return text.replace("\r\n", "\n").replace("\r", "\n")


def module_file(module: str) -> Path | None:
    """The file of an importable module, found without running any of its code (None for a
    built-in module or one that cannot be found: importing it reports that)."""
    from importlib.machinery import PathFinder

    loaded = sys.modules.get(module)
    if loaded is not None:
        origin = getattr(loaded, "__file__", None)
        return Path(origin) if origin else None
    search, spec = None, None
    for part in module.split("."):
        if spec is not None and search is None:
            return None  # a module's submodule: not a package
        try:
            spec = PathFinder.find_spec(part, search)
        except (ImportError, ValueError, OSError):
            return None
        if spec is None:
            return None
        search = spec.submodule_search_locations
    if spec is None or not spec.has_location or not spec.origin:
        return None
    return Path(spec.origin)


class CommandFiles:
    """The files one command reads and writes, checked together before any work starts.

    The rule of the module docstring: :meth:`input` and :meth:`output` may be called in any
    order, each new file is compared with every one declared before it.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "p.toml").write_text("[params]\\n")
    >>> files = CommandFiles()
    >>> files.input(folder / "p.toml", "--params") == folder / "p.toml"
    True
    >>> files.output(folder / "p.toml", "--out")
    Traceback (most recent call last):
    ...
    ValueError: --out .../p.toml: is the input file --params .../p.toml; writing it would destroy the input, choose another name
    """

    def __init__(self) -> None:
        self._inputs: list[tuple[str, Path]] = []
        self._outputs: list[tuple[str, Path, bool]] = []  # option, absolute path, is a stream

    def input(self, path: str | Path | None, option: str, read: bool = True) -> Path | None:
        """Declare an input file (``None`` is skipped); ``read=False`` for a file that is only
        protected (a user's module, which Python imports). Returns ``path`` as given.

        Raises
        ------
        ValueError
            If it is a declared output, or (``read``) a special file or too large.
        """
        if path is None:
            return None
        path = Path(path)
        if read:
            check_input_file(path, option)
        for out_option, out, stream in self._outputs:
            if not stream and _same_file(out, path):
                raise self._destroys(out_option, out, option, path)
        self._inputs.append((option, path))
        return path

    def inputs(self, paths: Iterable[str | Path | None], option: str) -> None:
        """Declare several inputs of one option."""
        for p in paths:
            self.input(p, option)

    def module(self, spec: str | None, option: str) -> None:
        """Declare the module file of a ``module:Class`` spec as an input (nothing for a
        registered name or a module that is not a file: nothing an output could destroy)."""
        if spec and ":" in spec:
            self.input(module_file(spec.partition(":")[0]), f"{option} {spec}: module",
                       read=False)

    def output(self, path: str | Path, option: str, replaces: str | Path | None = None,
               streams: bool = True) -> Path:
        """Declare an output file: checked (:func:`check_writable_file`) and compared with the
        declared files; returns its absolute path, what the command writes to.

        Parameters
        ----------
        replaces : path, optional
            An input this output may be, by intent (an update in place: the input is read in
            full before the output is written).
        streams : bool
            Accept a stream (False for a file read back, e.g. a study's storage).

        Raises
        ------
        ValueError
        """
        given = Path(path)
        check_writable_file(given, option, streams=streams)
        stream = is_stream(given)
        if not stream:
            for in_option, source in self._inputs:
                if replaces is not None and _same_file(source, Path(replaces)):
                    continue
                if _same_file(given, source):
                    raise self._destroys(option, given, in_option, source)
            for other_option, other, other_stream in self._outputs:
                if not other_stream and _same_file(given, other):
                    raise ValueError(f"{option} {given}: is also the output {other_option} "
                                     f"{other}; one would overwrite the other, choose another "
                                     "name")
        absolute = given.absolute()
        self._outputs.append((option, absolute, stream))
        return absolute

    def folder(self, path: str | Path | None, option: str) -> Path | None:
        """Declare a folder the command writes files into (a run cache, whose entries are
        named by a hash): its absolute path (None for None), made when first written.

        Raises
        ------
        ValueError
            If it exists and is not a folder (a declared file included), or it (or, when it
            does not exist yet, the nearest folder above it, where it will be made) cannot be
            written: found before the work, not at the first entry written after a run.
        """
        if path is None:
            return None
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise ValueError(f"{option} {path}: is not a folder")
        absolute = path.absolute()
        existing = absolute
        while not existing.is_dir():
            if existing.exists() or existing.is_symlink():  # a file (or dead link) on the way
                raise ValueError(f"{option} {path}: {existing} is not a folder")
            existing = existing.parent
        if not (_writable(existing) and os.access(existing, os.X_OK)):
            what = "folder" if existing == absolute else f"folder {existing}, where it is made,"
            raise ValueError(f"{option} {path}: {what} is not writable")
        return absolute

    @staticmethod
    def _destroys(out_option, out, in_option, source) -> ValueError:
        return ValueError(f"{out_option} {out}: is the input file {in_option} {source}; writing "
                          "it would destroy the input, choose another name")


def check_writable_dir(path: str | Path, option: str) -> Path:
    """Fail early when ``path`` is not an existing folder that can be written into."""
    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"{option} {path}: no such folder")
    _check_not_installed_data(path, option)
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
        If ``path`` exists and is not writable, or is in the data of an installed package
        (:func:`refrig.paths.check_writable`).
    """
    path = Path(path)
    _commit(_stage(path, write))
    return path


def write_all_atomic(items: Iterable[tuple[str | Path, Callable[[Path], object]]]
                     ) -> list[Path]:
    """Write several files as one transaction: all of them, or none.

    Every content is first written in full to its temporary (next to its destination, so that
    a full disk is found there; a stream's in a private folder); a failure in that phase (an
    error of a writer, a full disk, Ctrl-C) removes every temporary and writes nothing. Then
    each is renamed into place (or copied into its stream), which needs no space and takes
    microseconds; should that phase fail all the same, the error says exactly which files
    were written and which were not.

    Parameters
    ----------
    items : iterable of (path, write)
        As :func:`write_atomic` takes them.

    Returns
    -------
    list of Path
        The paths, in order.

    Raises
    ------
    ValueError
        As :func:`write_atomic`; or, when the move into place failed part way, naming the
        files written and those not written (chained to the cause).
    """
    staged: list[_Staged] = []
    try:
        for path, write in items:
            staged.append(_stage(Path(path), write))
    except BaseException:
        for item in staged:
            item.discard()
        raise
    done: list[Path] = []
    try:
        for item in staged:
            _commit(item)
            done.append(item.path)
    except BaseException as exc:
        for item in staged[len(done):]:
            item.discard()
        if not done:
            raise
        rest = [str(item.path) for item in staged[len(done):]]
        raise ValueError(f"writing the outputs stopped part way ({type(exc).__name__}: {exc}): "
                         f"written {', '.join(map(str, done))}; not written {', '.join(rest)}"
                         ) from exc
    return done


class _Staged:
    """A content written in full to a temporary, waiting to be moved to its destination."""

    def __init__(self, path: Path, tmp: Path, target: Path | None, mode: int,
                 folder: Path | None = None):
        self.path, self.tmp, self.target, self.mode, self.folder = path, tmp, target, mode, folder

    def discard(self) -> None:
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)
        else:
            self.tmp.unlink(missing_ok=True)


def _stage(path: Path, write: Callable[[Path], object]) -> _Staged:
    """``write`` the content of ``path`` to its temporary (the rules of :func:`write_atomic`);
    the temporary is removed if anything fails."""
    if is_stream(path):
        folder = Path(tempfile.mkdtemp(prefix=".refrig-stream-"))
        staged = _Staged(path, folder / f"out{path.suffix}", None, 0, folder)
    else:
        target = _target(path)
        _check_not_installed_data(target, "writing")
        if target.exists():
            if not _writable(target):
                raise ValueError(f"{path}: the file is not writable (read-only); refusing to "
                                 "replace it")
            mode = target.stat().st_mode & 0o7777
        else:
            mode = 0o666 & ~_umask()
        folder = target.parent if str(target.parent) else Path(".")
        _sweep_once(folder)
        # the writer's pid in the name: a later write tells a dead writer's temporary from a
        # live one
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.pid{os.getpid()}.",
                                   suffix=f".tmp{target.suffix}", dir=folder)
        os.close(fd)
        staged = _Staged(path, Path(tmp), target, mode)
    try:
        write(staged.tmp)
        if staged.target is not None:
            os.chmod(staged.tmp, staged.mode)
    except BaseException:
        staged.discard()
        raise
    return staged


#: A temporary of :func:`write_atomic`: ``.NAME.pidPID.XXXXXXXX.tmpSUFFIX``.
_TEMPORARY = re.compile(r"^\..+\.pid(\d+)\.[A-Za-z0-9_]{8}\.tmp[^/]*$")
#: The folders this process swept already (:func:`_sweep_once`).
_SWEPT: set[str] = set()


def sweep_stale_temporaries(folder: str | Path) -> list[Path]:
    """Remove the temporaries of :func:`write_atomic` in ``folder`` whose writer is dead.

    A process ended by SIGKILL (or by SIGTERM without refrig's handler) during a write leaves
    its temporary behind; its name carries the writer's pid, so a file of a process that no
    longer exists is removed, and one of a live process (a write in progress, or a pid taken
    again by another process) is kept. The first write of a process into a folder sweeps it.

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    from refrig.processes import pid_alive

    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        match = _TEMPORARY.match(entry.name)
        if match is None or pid_alive(int(match.group(1))):
            continue
        try:
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:  # removed by another sweep, or a folder we may not write
            pass
    return removed


def _sweep_once(folder: Path) -> None:
    key = os.path.abspath(folder)
    if key not in _SWEPT:
        _SWEPT.add(key)
        sweep_stale_temporaries(folder)


def _commit(staged: _Staged) -> None:
    """Move a staged content into place: rename it over its destination, or copy it into its
    stream (a reader that stops early, as ``| head`` does, ends the copy)."""
    try:
        if staged.target is None:
            with open(staged.tmp, "rb") as src, open(staged.path, "wb") as dst:
                shutil.copyfileobj(src, dst)
        else:
            os.replace(staged.tmp, staged.target)
    finally:
        staged.discard()


def write_text_atomic(text: str, path: str | Path, newline: str | None = None) -> Path:
    """Write ``text`` to ``path`` through :func:`write_atomic` (``newline`` as in ``open``)."""
    return write_atomic(path, text_writer(text, newline))


def text_writer(text: str, newline: str | None = None) -> Callable[[Path], None]:
    """A writer of ``text`` (UTF-8; ``newline`` as in ``open``) for :func:`write_atomic` and
    :func:`write_all_atomic`."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline=newline, encoding="utf-8") as fh:
            fh.write(text)

    return write


def write_bytes_atomic(data: bytes, path: str | Path) -> Path:
    """Write ``data`` to ``path`` through :func:`write_atomic` (cache files: all or nothing;
    two processes writing the same path at once each write their own temporary, the last
    rename wins and both leave a complete file)."""
    return write_atomic(path, lambda tmp: tmp.write_bytes(data))


#: Deepest nesting of arrays and tables :func:`loads_toml` accepts. refrig's files nest at most
#: three levels (``[[events]]`` in a file, a list in a table); 64 leaves room for any hand-written
#: file while a nesting that would exhaust Python's recursion is refused in words.
MAX_TOML_DEPTH = 64
#: The integers TOML holds losslessly (the specification: 64-bit signed); a larger one, which
#: no float can hold either, is refused instead of overflowing later.
TOML_INT_RANGE = (-(2**63), 2**63 - 1)


class TOMLFileError(tomllib.TOMLDecodeError):
    """Text that is not TOML refrig reads: invalid, nested deeper than :data:`MAX_TOML_DEPTH`
    or holding an integer outside :data:`TOML_INT_RANGE` (a ``tomllib.TOMLDecodeError``, so
    that every reader's message for invalid TOML covers it)."""

    def __init__(self, message: str):
        ValueError.__init__(self, message)  # the base's (msg, doc, pos) form is for the parser


def loads_toml(text: str) -> dict:
    """Parse TOML text as ``tomllib.loads`` does, refusing what would crash a reader later.

    Raises
    ------
    ValueError
        A ``tomllib.TOMLDecodeError``: invalid TOML, or (:class:`TOMLFileError`) nesting deeper than :data:`MAX_TOML_DEPTH`
        (the parser recurses once per level) or an integer outside :data:`TOML_INT_RANGE`
        (``10^400`` would raise ``OverflowError`` when used as a number).

    Examples
    --------
    >>> loads_toml("a = [1, [2]]")
    {'a': [1, [2]]}
    >>> loads_toml("a = 1" + "0" * 400)
    Traceback (most recent call last):
    ...
    refrig.files.TOMLFileError: a = 1000...000 (401 digits): outside the integers TOML holds (-2^63 to 2^63 - 1)
    """
    depth = _toml_depth(text)
    if depth > MAX_TOML_DEPTH:
        raise TOMLFileError(f"nested {depth} levels deep, more than the {MAX_TOML_DEPTH} "
                            "levels refrig reads")
    try:
        data = tomllib.loads(text)
    except RecursionError:  # a nesting of inline tables the bracket count did not see
        raise TOMLFileError(f"nested more than the {MAX_TOML_DEPTH} levels refrig reads"
                            ) from None
    except tomllib.TOMLDecodeError:
        raise
    except ValueError as exc:  # an integer beyond Python's digit limit
        raise TOMLFileError(str(exc)) from None
    stack: list[tuple[str, object]] = [("", data)]
    while stack:
        key, value = stack.pop()
        if isinstance(value, dict):
            stack.extend((f"{key}.{k}" if key else str(k), v) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((f"{key}[{i}]", v) for i, v in enumerate(value))
        elif (isinstance(value, int) and not isinstance(value, bool)
              and not TOML_INT_RANGE[0] <= value <= TOML_INT_RANGE[1]):
            digits = str(abs(value))
            shown = digits if len(digits) <= 12 else f"{digits[:4]}...{digits[-3:]}"
            raise TOMLFileError(f"{key} = {'-' if value < 0 else ''}{shown} ({len(digits)} "
                                "digits): outside the integers TOML holds (-2^63 to 2^63 - 1)")
    return data


def _toml_depth(text: str) -> int:
    """An upper bound of the nesting of ``[``/``{`` in ``text`` outside strings and comments
    (a cheap scan before the recursive parser)."""
    depth = deepest = 0
    quote, i, n = "", 0, len(text)
    while i < n:
        c = text[i]
        if quote:
            if c == "\\" and quote == '"':
                i += 1
            elif c == quote:
                quote = ""
        elif c in "\"'":
            quote = c
        elif c == "#":
            end = text.find("\n", i)
            i = n if end < 0 else end
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1
    return deepest


#: Escapes of TOML basic strings (the specification's short forms).
_TOML_ESCAPES = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r",
                 '"': '\\"', "\\": "\\\\"}


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string: quoted, escaped as the specification asks.

    A basic string may hold any Unicode scalar value except ``"``, ``\\`` and the control
    characters U+0000 to U+001F and U+007F (tab is escaped too, for clarity); those are written
    as escapes. A lone surrogate (U+D800 to U+DFFF, e.g. a file name of bytes that are not
    UTF-8) is no Unicode scalar value, so no TOML file can hold it.

    Raises
    ------
    ValueError
        If ``text`` holds a surrogate.

    Examples
    --------
    >>> print(toml_string('a "b"\\x7f'))
    "a \\"b\\"\\u007F"
    """
    out = []
    for c in text:
        code = ord(c)
        if c in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[c])
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:
            raise ValueError(f"cannot write {text!r} to TOML: U+{code:04X} is a lone surrogate "
                             "(not a character; text that was not UTF-8?)")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    """A key as written: bare if it is made of ``A-Za-z0-9_-``, else quoted."""
    bare = key and all(c.isascii() and (c.isalnum() or c in "_-") for c in key)
    return key if bare else toml_string(key)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        if not TOML_INT_RANGE[0] <= int(v) <= TOML_INT_RANGE[1]:
            raise ValueError(f"cannot write {int(v)} to TOML: outside -2^63 to 2^63 - 1")
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # shortest round-trip form; valid TOML (e.g. 1e-05, 0.1)
    if isinstance(v, str):
        return toml_string(v)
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
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for key, value in tables:
        name = f"{_prefix}{_toml_key(key)}"
        out += f"\n[{name}]\n" + dumps_toml(value, name + ".")
    for key, items in arrays:
        name = f"{_prefix}{_toml_key(key)}"
        for item in items:
            out += f"\n[[{name}]]\n" + dumps_toml(item, name + ".")
    return out
