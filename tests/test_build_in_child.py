"""Cold builds in a child process (refrig.plant.compiled.build_in_child): the answer, warnings
and errors come back; a Ctrl-C stops the child at once, even one that holds off signals, with
its build folder and its compilers; a killed parent takes its child with it."""

import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import build_jobs
import pytest
from cache_copies import REPO
from process_table import gone, processes_with

from refrig.errors import CacheWarning
from refrig.plant import compiled

KEY = "0123456789abcdef" * 4


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("REFRIG_CACHE", str(tmp_path / "cache"))
    return compiled.cache_root()


def test_the_answer_and_the_warnings_come_back_from_another_process(root):
    with pytest.warns(CacheWarning, match="made in the build process"):
        doubled, pid, in_child = compiled.build_in_child(build_jobs.doubled_with_a_warning,
                                                         (21.0,))
    assert (doubled, in_child) == (42.0, True)
    assert pid != os.getpid()


def test_an_error_of_the_job_is_raised_here_with_the_childs_traceback(root):
    with pytest.raises(RuntimeError, match="no C compiler here") as info:
        compiled.build_in_child(build_jobs.no_compiler, ())
    assert any("in the build process" in note and "no_compiler" in note
               for note in info.value.__notes__)


def test_a_child_that_dies_is_an_error():
    with pytest.raises(RuntimeError, match="without an answer.*exit code 3"):
        compiled.build_in_child(build_jobs.dies, ())


def test_a_job_that_cannot_be_sent_runs_here(root, tmp_path):
    # a lambda does not pickle; a module the child cannot import does, but does not load there
    assert compiled.build_in_child(lambda: os.getpid(), ()) == os.getpid()
    source = tmp_path / "elsewhere" / "hidden_job.py"
    source.parent.mkdir()
    source.write_text("import os\n\ndef pid():\n    return os.getpid()\n")
    spec = importlib.util.spec_from_file_location("hidden_job", source)
    module = importlib.util.module_from_spec(spec)
    sys.modules["hidden_job"] = module
    try:
        spec.loader.exec_module(module)
        assert compiled.build_in_child(module.pid, ()) == os.getpid()
    finally:
        del sys.modules["hidden_job"]


@pytest.mark.parametrize("job", [build_jobs.stuck, build_jobs.cleans_up])
def test_ctrl_c_stops_the_child_at_once_with_its_folder_and_compilers(root, job):
    """A child is killed with its whole process group at once, whether it would act on SIGTERM
    or hold it off (as inside a long CasADi call); its build folder is removed for it."""
    marker = f"{61 + os.getpid() % 1000 / 1000:.3f}"
    sent = []

    def interrupt_when_started():
        deadline = time.monotonic() + 30
        while not (list(root.glob(".build-*")) and processes_with(marker, "cmdline")):
            if time.monotonic() > deadline:
                return
            time.sleep(0.02)
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_when_started, daemon=True).start()
    with pytest.raises(KeyboardInterrupt):
        compiled.build_in_child(job, (str(root), KEY, marker))
    took = time.monotonic() - sent[0]
    # a kill at once; 1.5 s for a loaded machine
    assert took < 1.5, took
    assert list(root.glob(".build-*")) == []
    assert gone(marker, 2.0, "cmdline") == []


_PARENT = """
import sys
sys.path[:0] = sys.argv[1:3]
import build_jobs
from refrig.plant import compiled
compiled.build_in_child(build_jobs.cleans_up, (sys.argv[3], "{key}", sys.argv[4]))
"""


def test_a_killed_parent_takes_its_build_process_with_it(root):
    marker = f"{62 + os.getpid() % 1000 / 1000:.3f}"
    parent = subprocess.Popen([sys.executable, "-c", _PARENT.format(key=KEY), str(REPO),
                               str(Path(build_jobs.__file__).parent), str(root), marker])
    deadline = time.monotonic() + 30
    while not (list(root.glob(".build-*")) and processes_with(marker, "cmdline")):
        assert parent.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    parent.kill()
    parent.wait()
    # the kernel sends the child SIGTERM: it removes its folder; its 'compiler' ends on its own
    deadline = time.monotonic() + 5
    while list(root.glob(".build-*")) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert list(root.glob(".build-*")) == []
    # the test's 'compiler', which would end by itself in a minute
    for pid in processes_with(marker, "cmdline"):
        os.kill(pid, signal.SIGKILL)
