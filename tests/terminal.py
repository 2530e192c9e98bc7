"""What the tests that interrupt a command need of the process they start.

A shell without job control starts a background job with SIGINT ignored, and a child inherits
an ignored signal; Python then never turns SIGINT into KeyboardInterrupt, so a test run in such
a job (a CI runner's, ``make test &``) would send a Ctrl-C that nothing receives. A terminal's
foreground command has SIGINT at its default: :func:`popen_like_a_terminal` starts the command
so. (While the parent catches SIGINT, the child starts with it at its default: a caught signal's
handler is reset by ``exec``. A ``preexec_fn`` would do the same but is unsafe with threads.)
"""

from __future__ import annotations

import signal
import subprocess


def popen_like_a_terminal(*args, **kwargs) -> subprocess.Popen:
    """:class:`subprocess.Popen` of a command that the test interrupts, with SIGINT at its
    default in the command, as in a terminal's foreground job."""
    old = signal.getsignal(signal.SIGINT)
    if old is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(*args, **kwargs)
    finally:
        if old is signal.SIG_IGN:
            signal.signal(signal.SIGINT, old)
