"""Ending cleanly: SIGTERM as Ctrl-C, pool workers that die with their parent.

A command stopped by SIGTERM (``kill``, a batch system's time limit, ``systemctl stop``) must
clean up as after Ctrl-C: no temporary file, no lock, no worker process left behind.
:func:`handle_termination` (installed by the command line's entry point,
``refrig.cli.main.main``) makes SIGTERM raise :class:`Terminated` in the main thread. It is
a :class:`KeyboardInterrupt`, so every clean-up written for Ctrl-C runs unchanged (the atomic
writes remove their temporary, a pool's workers are stopped, a lock's ``finally`` releases it);
the command line reports it in one line with exit code 143 (128 + SIGTERM).

SIGKILL cannot be handled: a process killed so leaves its workers orphaned, and its temporary
files behind. :func:`die_with_parent` (called in each pool worker at its start) makes a worker
end when its parent does: on Linux the kernel sends it SIGKILL when the parent dies
(``prctl(PR_SET_PDEATHSIG)``), and on every system a watchdog thread polls the parent's pid and
ends the worker once it changed (the parent died and the worker was handed to another). The
temporary files are swept by :func:`refrig.files.write_atomic`: their names carry the writer's
pid, so a later write tells a dead writer's temporary (removed) from a live one's (kept).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Iterator

__all__ = [
    "EXIT_TERMINATED",
    "Terminated",
    "die_with_parent",
    "handle_termination",
    "pid_alive",
    "signals_deferred",
]

#: Exit code after SIGTERM (128 + 15, the shell's convention).
EXIT_TERMINATED = 128 + signal.SIGTERM

#: How often the watchdog of :func:`die_with_parent` looks at its parent (s): a worker outlives
#: a killed parent by at most this long where the kernel does not end it at once.
WATCHDOG_PERIOD_S = 0.5

#: ``PR_SET_PDEATHSIG`` of Linux's ``<sys/prctl.h>``.
_PR_SET_PDEATHSIG = 1


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread by :func:`handle_termination`'s handler.

    A :class:`KeyboardInterrupt`, so that the clean-up of Ctrl-C serves it too.
    """


def _raise_terminated(signum, frame):
    raise Terminated(f"signal {signum}")


@contextlib.contextmanager
def handle_termination() -> Iterator[bool]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (as SIGINT
    raises :class:`KeyboardInterrupt`); the previous handler is restored after it.

    Yields
    ------
    bool
        Whether the handler was installed: only the main thread can install one, and a SIGTERM
        that the process inherited as ignored (``nohup``-like launchers) stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        yield False
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is signal.SIG_IGN:
        yield False
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield True
    finally:
        signal.signal(signal.SIGTERM, previous)


#: Whether the main thread is in a :func:`signals_deferred` block (an inner one adds nothing).
_deferring = False


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Within the block, Ctrl-C and SIGTERM wait: they are delivered when it ends.

    For a step that must not be cut in its middle, such as an append to a study's journal
    under its lock (an exception raised between taking the lock and the ``try`` that releases
    it leaves the lock, or a half-written record). In the main thread only (elsewhere signals
    are not delivered anyway); a signal received is raised again, with the handler it had,
    once the block is left.
    """
    global _deferring
    if threading.current_thread() is not threading.main_thread() or _deferring:
        yield
        return
    pending: list[int] = []
    previous = {}
    _deferring = True
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(signum)
            if handler is not signal.SIG_IGN and handler is not None:
                previous[signum] = handler
                signal.signal(signum, lambda s, f: pending.append(s))
        yield
    finally:
        _deferring = False
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum in dict.fromkeys(pending):
            signal.raise_signal(signum)


def pid_alive(pid: int) -> bool:
    """Whether a process of that pid exists (one of another user's counts: it may be a writer)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def die_with_parent(parent_pid: int, kernel: bool = True, signum: int = signal.SIGKILL) -> None:
    """End this process when the process ``parent_pid`` (its parent) ends.

    For a pool worker (called first in its initializer) or a build process. Everywhere, a
    daemon thread checks every ``WATCHDOG_PERIOD_S`` that the parent is still the parent and
    ends the process when it is not: exit code 1 at once for SIGKILL, else by sending
    ``signum`` to itself (a handler of SIGTERM can then clean up). With ``kernel`` on Linux,
    the kernel also sends ``signum`` to this process at once when the *thread* that started it
    ends (``prctl(PR_SET_PDEATHSIG)``): pass it only for a process started from a thread that
    ends only with its parent, or that waits for it (a worker started by another thread of a
    pool would die with that thread).
    """
    if os.getppid() != parent_pid:  # the parent died before this worker started
        os._exit(1)
    if kernel and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the watchdog alone
            pass
        if os.getppid() != parent_pid:  # died between the check and prctl
            os._exit(1)

    def watch() -> None:
        while True:
            threading.Event().wait(WATCHDOG_PERIOD_S)
            if os.getppid() != parent_pid:
                if signum == signal.SIGKILL:
                    os._exit(1)
                os.kill(os.getpid(), signum)
                return

    threading.Thread(target=watch, name="refrig-parent-watchdog", daemon=True).start()
