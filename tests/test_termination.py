"""SIGTERM ends a command as Ctrl-C does, and SIGKILL leaves no worker running.

``refrig tune --workers 2`` is stopped in the middle of a batch (its references are in the run
cache, the trials' runs are in the pool's two workers). The processes of the command are read
from the process table (``/proc``: every process whose parent chain leads to the command)
while it runs; after the signal none of them may be left (the workers and the resource
tracker had been left running with PPID 1), and neither may the journal's lock or a
temporary file. The signal is sent as a terminal sends it (:mod:`terminal`).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from terminal import popen_like_a_terminal

from refrig import files
from refrig.files import write_text_atomic

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
SCENARIO = str(TESTS / "data" / "short_two_events.toml")
#: A plant whose reset waits, so that a batch lasts long enough to be stopped in its middle
#: (it changes no result).
SLOW_PLANT = ("import time\n\nfrom fakes import FakeFOPDTPlant\n\n\nclass P(FakeFOPDTPlant):\n"
              "    def reset(self, u0, d0):\n        time.sleep(0.5)\n"
              "        return super().reset(u0, d0)\n")

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="reads the process table from /proc")


def _process_table() -> dict[int, tuple[int, str]]:
    """``{pid: (ppid, start time)}`` of every process (the start time tells a reused pid)."""
    table = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if fields[0] == "Z":  # a zombie is dead (its parent has not reaped it yet)
            continue
        table[int(entry.name)] = (int(fields[1]), fields[19])
    return table


def _descendants(root: int) -> dict[int, str]:
    table = _process_table()
    found, todo = {}, [root]
    while todo:
        parent = todo.pop()
        for pid, (ppid, start) in table.items():
            if ppid == parent and pid not in found:
                found[pid] = start
                todo.append(pid)
    return found


def _alive(processes: dict[int, str]) -> dict[int, str]:
    table = _process_table()
    return {pid: start for pid, start in processes.items()
            if pid in table and table[pid][1] == start}


def _start_tune(tmp_path: Path, group: bool = False) -> tuple[subprocess.Popen, Path]:
    """``refrig tune --workers 2`` on the slow plant, returned in the middle of a batch."""
    (tmp_path / "slow_plant.py").write_text(SLOW_PLANT)
    cache = tmp_path / "cache"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS), str(tmp_path)])}
    command = [sys.executable, "-m", "refrig", "tune", "--controller", "rmpc", "--trials", "8",
               "--batch-size", "8", "--workers", "2", "--scenario", SCENARIO, "--plant",
               "slow_plant:P", "--cache-dir", str(cache), "--no-progress",
               "--out", str(tmp_path / "best.toml"), "--trials-csv", str(tmp_path / "t.csv")]
    proc = popen_like_a_terminal(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, start_new_session=group)
    deadline = time.monotonic() + 180
    # the references C1 and C2 are made and cached; the batch of trials is then running
    while proc.poll() is None and (not cache.is_dir() or len(
            [p for p in cache.iterdir() if not p.name.startswith(".")]) < 2):
        assert time.monotonic() < deadline, "the references were not made in 180 s"
        time.sleep(0.02)
    time.sleep(0.5)  # into the batch: its 8 runs take at least 2 s on the 2 workers
    assert proc.poll() is None, proc.communicate()
    return proc, cache


def _wait_gone(processes: dict[int, str], seconds: float) -> dict[int, str]:
    deadline = time.monotonic() + seconds
    while _alive(processes) and time.monotonic() < deadline:
        time.sleep(0.05)
    return _alive(processes)


def _end(proc: subprocess.Popen, children: dict[int, str]) -> None:
    """After a failed check: end the command and what it left, so no test leaks them."""
    if proc.poll() is None:
        proc.kill()
    for pid in _alive(children):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.communicate()


@pytest.mark.parametrize("signum, group, code, line", [
    (signal.SIGTERM, False, 143, "refrig tune: terminated (SIGTERM); nothing written"),
    (signal.SIGTERM, True, 143, "refrig tune: terminated (SIGTERM); nothing written"),
    (signal.SIGINT, False, 130, "refrig tune: interrupted (Ctrl-C); nothing written"),
    (signal.SIGINT, True, 130, "refrig tune: interrupted (Ctrl-C); nothing written"),
])
def test_sigterm_mid_batch_ends_tune_as_ctrl_c_does(signum, group, code, line, tmp_path):
    # one line and nothing left after either, sent to the command alone (kill PID) or to its
    # process group as a terminal's Ctrl-C is (no warning of the resource tracker after it)
    proc, _ = _start_tune(tmp_path, group)
    children = _descendants(proc.pid)
    try:
        assert len(children) >= 3  # two pool workers and the resource tracker at least
        if group:
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        # (the workers left running kept the pipes open: this waited for ever)
        out, err = proc.communicate(timeout=60)
        # no worker, tracker or other child left: given their parent's clean-up, not forever
        assert not _wait_gone(children, 5.0)
    finally:
        _end(proc, children)
    assert proc.returncode == code, (out, err)
    assert err.strip().splitlines() == [line]
    assert not list(tmp_path.rglob("*.lock")) and not list(tmp_path.rglob("*.lock*"))
    assert not [p for p in tmp_path.rglob(".*") if ".tmp" in p.name]
    assert not (tmp_path / "best.toml").exists() and not (tmp_path / "t.csv").exists()
    assert (tmp_path / "best.journal").exists()  # the study, to resume


def test_sigkill_leaves_no_worker_running(tmp_path):
    proc, _ = _start_tune(tmp_path)
    children = _descendants(proc.pid)
    try:
        assert len(children) >= 3
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        # the kernel ends the workers with their parent (PR_SET_PDEATHSIG), the resource
        # tracker when its last client is gone; the watchdog would within 0.5 s
        assert not _wait_gone(children, 5.0)
    finally:
        _end(proc, children)
    assert proc.returncode == -signal.SIGKILL


def _dead_pid() -> int:
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(done.stdout)


def test_a_dead_writers_temporary_is_swept_and_a_live_ones_kept(tmp_path, monkeypatch):
    # what SIGKILL during an output write leaves: the temporary of write_atomic, named with its
    # writer's pid (before, such files stayed for ever: nothing could tell them from a live one)
    dead = tmp_path / f".out.csv.pid{_dead_pid()}.abcd_123.tmp.csv"
    live = tmp_path / f".out.csv.pid{os.getpid()}.abcd_124.tmp.csv"
    other = tmp_path / ".notes.pid1.txt"  # not a temporary of write_atomic
    for p in (dead, live, other):
        p.write_text("partial")
    write_text_atomic("a,b\n1,2\n", tmp_path / "out.csv")
    assert not dead.exists() and live.exists() and other.exists()
    assert (tmp_path / "out.csv").read_text() == "a,b\n1,2\n"
    # the temporary of a write is named so: its writer's pid, then mkstemp's 8 characters
    seen = []
    replace = os.replace

    def spy(src, dst):
        seen.append(Path(src).name)
        return replace(src, dst)

    monkeypatch.setattr(files.os, "replace", spy)
    write_text_atomic("x\n", tmp_path / "y.csv")
    assert files._TEMPORARY.match(seen[0]) and f".pid{os.getpid()}." in seen[0]
    assert files.sweep_stale_temporaries(tmp_path) == []  # the live one stays


def test_a_signal_in_a_deferred_block_waits_for_its_end():
    # an append to a journal is such a block: SIGTERM (or Ctrl-C) in its middle had left
    # Optuna's lock taken or made its release fail ("...lock<uuid>.rename: No such file")
    from refrig.processes import Terminated, handle_termination, signals_deferred

    done = []
    with handle_termination(), pytest.raises(Terminated):
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler would have run here
            done.append("block")
        done.append("after")  # not reached: raised as the block ends
    assert done == ["block"]
    # Ctrl-C at its default, as in a terminal (a backgrounded test run inherits it ignored)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            done.append("again")
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, before)
    assert done == ["block", "again"]
