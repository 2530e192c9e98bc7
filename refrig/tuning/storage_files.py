"""The file of a study: one search at a time, and checked before Optuna reads it.

:func:`study_lock` holds a lock on a storage file for the whole of a search
(:func:`refrig.tuning.search.run_search`): a second ``refrig tune`` on the same ``--storage``
is refused in one line naming the lock and the process that holds it, instead of both
writing trials into one study (and one of them dying with ``KeyError``,
``DuplicatedStudyError`` or ``UpdateFinishedTrialError``). The lock is an ``flock`` on
``<storage>.search-lock``: the system releases it when its holder ends, however it ends
(SIGKILL too), so a lock is never stale; the file is removed when the search ends. A
journal is written by one search at a time, then: the lock of Optuna's journal that a killed
search left (``<journal>.lock``) is removed when the next search takes the study, instead of
delaying its first append by Optuna's 30-s grace period.

:func:`check_storage_file` looks at the file before Optuna opens it:

* a journal (``*.journal``, Optuna's ``JournalFileBackend``: one JSON object per line) whose
  last line is cut short, as a process killed while appending leaves it, is repaired: the cut
  line is removed (with one warning line) and the search resumes from the last complete
  record; before, the next append glued its record to the cut one and the journal could no
  longer be read;
* any other damage (a line that is not a JSON object, bytes that are not UTF-8, NUL bytes) is
  refused in one line naming the file and the line;
* an SQLite storage (``*.db``) must be an SQLite database (its 16-byte header).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path

from refrig.errors import warn
from refrig.tuning.space import SearchError

__all__ = ["SQLITE_SUFFIXES", "check_storage_file", "repair_journal", "study_lock"]

#: Suffixes of an SQLite storage (any other name is a journal file).
SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")

#: The first bytes of every SQLite 3 database file.
_SQLITE_HEADER = b"SQLite format 3\x00"


@contextlib.contextmanager
def study_lock(storage: str | Path) -> Iterator[Path]:
    """Hold the lock of the study in ``storage`` (a file) for the block.

    Raises
    ------
    SearchError
        If another process holds it (one line: the lock file and the holder's pid).
    """
    lock = Path(f"{storage}.search-lock")
    try:
        import fcntl
    except ImportError:  # not a POSIX system: no flock, the search runs unlocked as before
        yield lock
        return
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise SearchError(
                f"--storage {storage}: another search is using this study (lock {lock} held "
                f"by process {holder}); wait for it to end or use another --storage") from None
        except BaseException:
            os.close(fd)
            raise
        # the file may have been removed by its last holder between open and flock: then the
        # lock is on a file nobody else sees, and is taken again on the new one
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        _clear_journal_lock(storage)  # left by a search killed while appending
        yield lock
    finally:
        _clear_journal_lock(storage)  # (SIGTERM between its taking and its try)
        with contextlib.suppress(OSError):
            lock.unlink()
        os.close(fd)


def _clear_journal_lock(storage: str | Path) -> None:
    """Remove the lock of Optuna's journal (``<journal>.lock``, a symbolic link to the journal)
    while holding the study's lock: no other search can be appending, so one that is there was
    left by a search that was killed (the next append would wait 30 s for it to go stale)."""
    optuna_lock = Path(f"{storage}.lock")
    with contextlib.suppress(OSError):
        if optuna_lock.is_symlink():
            optuna_lock.unlink()


def _holder(fd: int) -> str:
    try:
        return os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
    except OSError:
        return "unknown"


def check_storage_file(path: str | Path) -> None:
    """Check (and repair, for a journal cut short) a storage file before Optuna opens it.

    Nothing is done for a file that does not exist or is empty (a new study). See the module
    docstring.

    Raises
    ------
    SearchError
        If the file is not a storage of its kind (one line naming it and why).
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return
    if size == 0:
        return
    if path.suffix in SQLITE_SUFFIXES:
        with open(path, "rb") as fh:
            if fh.read(len(_SQLITE_HEADER)) != _SQLITE_HEADER:
                raise SearchError(f"--storage {path}: not an SQLite database (use another "
                                  "file, or a name not ending in .db for a journal)")
        return
    cut = repair_journal(path)
    if cut:
        warn(f"--storage {path}: its last record was cut short (a write that was interrupted); "
             f"removed its {cut} bytes, resuming from the last complete record")


def repair_journal(path: str | Path) -> int:
    """Remove the cut-short last line of an Optuna journal; return the bytes removed (0 if
    none was cut).

    Every complete line must be a JSON object and the cut one must start as one.

    Raises
    ------
    SearchError
        If the file is not an Optuna journal (the first bad line named).
    """
    path = Path(path)
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1  # the complete lines are data[:end]
    for number, line in enumerate(data[:end].splitlines(), start=1):
        _check_record(path, number, line)
    tail = data[end:]
    if not tail:
        return 0
    if not tail.startswith(b"{") or b"\x00" in tail:
        number = data[:end].count(b"\n") + 1
        raise SearchError(f"--storage {path}: not an Optuna journal (line {number} is not a "
                          "JSON record)")
    with open(path, "r+b") as fh:
        fh.truncate(end)
        fh.flush()
        os.fsync(fh.fileno())
    return len(tail)


def _check_record(path: Path, number: int, line: bytes) -> None:
    try:
        record = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        record = None
    if not isinstance(record, dict):
        raise SearchError(f"--storage {path}: not an Optuna journal (line {number} is not a "
                          "JSON record)")
