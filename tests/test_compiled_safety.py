"""What the cache of compiled code (refrig.plant.compiled) refuses and cleans up: edited
manifests, planted libraries, folders that others can change, interrupted and killed builds."""

import json
import os
import signal
import stat
import subprocess
import sys
import time
import warnings

import casadi as ca
import pytest
from cache_copies import REPO, copy_cache
from process_table import gone, processes_with
from terminal import popen_like_a_terminal

from refrig.errors import CacheWarning
from refrig.files import file_sha256
from refrig.plant import compiled

NAMES = ("twice", "norm2")


def tiny_groups(scale: float = 2.0) -> dict:
    """Two small functions per library: quick to compile."""
    s, x = ca.SX.sym("s"), ca.SX.sym("x", 3)
    return {"fast": [ca.Function("twice", [s], [scale * s])],
            "jacobians": [ca.Function("norm2", [x], [ca.dot(x, x)])]}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("REFRIG_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / "plant"


def _built(cache, label, extra=None):
    key = compiled.artefact_key({"test": label})
    compiled.build(key, tiny_groups(), extra or {}, {})
    return key, cache / key


def _refused(key, reason):
    """load refuses the artefact with one warning line naming ``reason``, loading nothing."""
    with pytest.warns(CacheWarning) as record:
        assert compiled.load(key, NAMES) is None
    assert len(record) == 1
    message = str(record[0].message)
    assert reason in message and "\n" not in message, message


# --- the manifest is covered by its hash ---------------------------------------------------

def test_an_edited_manifest_is_refused_and_rebuilt(cache):
    """Editing any value the manifest carries (here the stored result, as the plant's nominal
    steady state) is found out; the rebuilt artefact carries the right value again."""
    key, folder = _built(cache, "edit", extra={"nominal": {"x": [(0.1208).hex()]}})
    manifest = folder / "manifest.json"
    data = json.loads(manifest.read_text())
    data["extra"]["nominal"]["x"] = [(0.1171).hex()]
    manifest.write_text(json.dumps(data, indent=1))
    _refused(key, "changed")
    _, extra = compiled.build(key, tiny_groups(), {"nominal": {"x": [(0.1208).hex()]}}, {})
    assert extra["nominal"]["x"] == [(0.1208).hex()]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.load(key, NAMES)[1] == extra


def test_the_plants_manifest_with_an_edited_nominal_steady_state_is_refused(tmp_path,
                                                                           monkeypatch):
    """The plant's own artefact: its stored nominal steady state, edited (the charge that
    follows from it moves by 3 %), is found out instead of starting every run from it."""
    from refrig.plant import model

    plant = model.default_plant()
    cache = copy_cache(tmp_path / "cache", plant)
    monkeypatch.setenv("REFRIG_CACHE", str(cache))
    manifest = cache / "plant" / plant.compiled_key / "manifest.json"
    data = json.loads(manifest.read_text())
    x = data["extra"]["nominal_steady_state"]["x"]
    x[0] = (0.97 * float.fromhex(x[0])).hex()
    manifest.write_text(json.dumps(data, indent=1))
    with pytest.warns(CacheWarning, match="changed") as record:
        assert compiled.load(plant.compiled_key, model._NUMERIC) is None
    assert len(record) == 1


def test_a_planted_library_with_its_hash_in_the_manifest_is_refused(cache, monkeypatch):
    """A library of other code put in place, with the manifest's entry for it updated to its
    hash: the manifest no longer matches its own hash, and no library is loaded."""
    key, folder = _built(cache, "plant")
    other_key = compiled.artefact_key({"test": "other"})
    planted = compiled.build(other_key, tiny_groups(scale=3.0), {}, {})  # other code
    other = cache / other_key
    assert float(planted[0]["twice"](1.0)) == 3.0
    manifest = json.loads((folder / "manifest.json").read_text())
    lib = manifest["libraries"]["fast"]
    evil = next(other.glob("fast-*.so"))
    (folder / lib["file"]).write_bytes(evil.read_bytes())
    lib["sha256"] = file_sha256(folder / lib["file"])
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1))

    def no_loading(*args):
        raise AssertionError("a library was loaded")

    monkeypatch.setattr(ca, "external", no_loading)
    _refused(key, "changed")


def test_changed_library_bytes_are_refused(cache):
    key, folder = _built(cache, "bytes")
    lib = next(folder.glob("fast-*.so"))
    data = bytearray(lib.read_bytes())
    data[len(data) // 3] ^= 0x01
    lib.write_bytes(bytes(data))
    _refused(key, "content hash")


# --- only private folders ------------------------------------------------------------------

@pytest.mark.parametrize("what", ["folder", "library", "manifest"])
def test_an_artefact_others_can_change_is_refused_and_rebuilt_private(cache, what):
    key, folder = _built(cache, f"mode-{what}")
    target = {"folder": folder, "library": next(folder.glob("jacobians-*.so")),
              "manifest": folder / "manifest.json"}[what]
    os.chmod(target, 0o777 if what == "folder" else 0o666)
    _refused(key, "writable by group and others")
    funcs, _ = compiled.build(key, tiny_groups(), {}, {})
    assert float(funcs["twice"](1.0)) == 2.0
    assert stat.S_IMODE(os.stat(cache / key).st_mode) == 0o700
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.load(key, NAMES) is not None


def test_a_cache_folder_others_can_change_is_not_used(cache):
    """A world-writable cache: nothing is loaded from it, and nothing is compiled into it (the
    plant then falls back to the interpreter, saying why)."""
    key, _ = _built(cache, "world")
    os.chmod(cache.parent, 0o777)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.load(key, NAMES) is None  # build says why
    with pytest.raises(compiled.UnsafeCache, match=r"writable by group and others \(mode 777"):
        compiled.build(compiled.artefact_key({"test": "new"}), tiny_groups(), {}, {})
    assert sorted(p.name for p in cache.iterdir()) == [key]
    # a new cache that others can change: no warning that it is compiling, nothing made in it
    other_kind = compiled.Kind("other", {"fast": "-O1", "jacobians": "-O0"}, "test", "test")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.load(key, NAMES, other_kind) is None
    with pytest.raises(compiled.UnsafeCache):
        compiled.build(key, tiny_groups(), {}, {}, kind=other_kind)
    assert not (cache.parent / "other").exists()


@pytest.mark.skipif(os.getuid() != 0, reason="giving a file to another user needs root")
def test_a_library_owned_by_someone_else_is_refused(cache):
    key, folder = _built(cache, "owner")
    os.chown(next(folder.glob("fast-*.so")), 12345, 12345)
    _refused(key, "owned by user id 12345")


def test_a_symbolic_link_in_the_cache_is_refused(cache, tmp_path):
    key, folder = _built(cache, "link")
    away = tmp_path / "away"
    folder.rename(away)
    folder.symlink_to(away)
    _refused(key, "symbolic link")


def test_folders_are_created_private_whatever_the_umask(tmp_path):
    old = os.umask(0o002)
    try:
        made = compiled.private_folder(tmp_path / "a" / "b")
    finally:
        os.umask(old)
    for p in (made, made.parent):
        assert stat.S_IMODE(os.stat(p).st_mode) == 0o700


# --- interrupted and killed builds ---------------------------------------------------------

@pytest.mark.parametrize("exc", [KeyboardInterrupt, SystemExit])
def test_any_exit_from_a_build_leaves_nothing(cache, monkeypatch, exc):
    def interrupt(self, *args, **kwargs):
        raise exc(143)

    monkeypatch.setattr(subprocess.Popen, "communicate", interrupt)
    with pytest.raises(exc):
        compiled.build(compiled.artefact_key({"test": "exit"}), tiny_groups(), {}, {})
    assert list(cache.iterdir()) == []


def test_build_folders_of_dead_processes_are_swept(cache):
    key, _ = _built(cache, "sweep")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    dead_pid = int(dead.stdout)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stale = [cache / f".build-{key[:12]}-{dead_pid}-abc_123",
                 cache / f".bad-{key[:12]}-{dead_pid}-xyz"]
        running = cache / f".build-{key[:12]}-{live.pid}-def"
        for p in (*stale, running):
            (p / "artefact").mkdir(parents=True)
            (p / "artefact" / "fast.c").write_text("/* half written */")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert compiled.load(key, NAMES) is not None
        assert not any(p.exists() for p in stale)
        assert running.exists()  # its process may still finish it
    finally:
        live.kill()
        live.wait()


#: A build whose compiler (a driver that starts a child, as gcc starts cc1) takes a minute;
#: with an argument, SIGTERM is handled as the command line does, by raising SystemExit(143).
_SLOW_BUILD = """
import signal, sys
if len(sys.argv) > 1:
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))
import casadi as ca, refrig.plant.compiled as c
s, x = ca.SX.sym("s"), ca.SX.sym("x", 3)
groups = {"fast": [ca.Function("twice", [s], [2.0 * s])],
          "jacobians": [ca.Function("norm2", [x], [ca.dot(x, x)])]}
try:
    c.build(c.artefact_key({"slow": 1}), groups, {}, {})
except KeyboardInterrupt:
    sys.exit(130)
"""


@pytest.mark.parametrize("sig, code, handler", [(signal.SIGINT, 130, []),
                                               (signal.SIGTERM, 143, []),
                                               (signal.SIGTERM, 143, ["handled"])])
def test_a_signal_during_the_compile_stops_the_compiler_and_removes_the_build(tmp_path, sig,
                                                                              code, handler):
    """Ctrl-C, and SIGTERM (whether the program handles it or not), during the compile."""
    cc = tmp_path / "slowcc"
    cc.write_text("#!/bin/sh\nsleep 60\n")
    cc.chmod(0o755)
    cache = tmp_path / "cache"
    env = {**os.environ, "REFRIG_CACHE": str(cache), "CC": str(cc),
           "PYTHONPATH": str(REPO)}
    proc = popen_like_a_terminal([sys.executable, "-c", _SLOW_BUILD, *handler], env=env,
                                 stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not [c for c in processes_with(str(cache)).values() if c.startswith("sleep")]:
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.05)
    proc.send_signal(sig)
    sent = time.monotonic()
    err = proc.communicate(timeout=30)[1]
    took = time.monotonic() - sent
    assert proc.returncode == code, err
    assert took < 5.0, took  # at once: the wait for the compiler is interruptible
    assert list((cache / "plant").iterdir()) == []  # no .build-* folder
    # no compiler driver, no child of it: the group was sent SIGKILL and the driver reaped
    # before the exit; its child (here `sleep`) is torn down by the kernel a moment later, which
    # on a loaded machine can be after this process looks (once seen in CI), so look for up to 2 s
    assert gone(str(cache), 2.0) == []


def test_ctrl_c_to_the_process_group_of_tune_from_an_empty_cache_leaves_no_build(tmp_path):
    """The pool's workers ignore Ctrl-C and are ended by their parent (SIGTERM) while each
    compiles the plant: their builds are cleaned up as after Ctrl-C, compilers included."""
    cache = copy_cache(tmp_path / "cache")
    env = {**os.environ, "REFRIG_CACHE": str(cache), "PYTHONPATH": str(REPO)}
    proc = popen_like_a_terminal(
        [sys.executable, "-m", "refrig", "tune", "--trials", "2", "--workers", "2",
         "--cache-dir", str(tmp_path / "runs"), "--out", str(tmp_path / "tuned.toml"),
         "--no-progress"], cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True,
        start_new_session=True)  # a job of its own, which the "terminal" signals as a whole
    deadline = time.monotonic() + 120
    while len(list(cache.glob("plant/.build-*"))) < 2:
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.1)
    time.sleep(1.0)  # the workers' compilers run
    os.killpg(proc.pid, signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "refrig tune: interrupted (Ctrl-C); nothing written"
    deadline = time.monotonic() + 10  # the workers end just after their parent
    while (list(cache.glob("plant/.build-*")) or processes_with(str(cache))) \
            and time.monotonic() < deadline:
        time.sleep(0.1)
    assert list(cache.glob("plant/.build-*")) == []
    assert processes_with(str(cache)) == {}


def _interrupted_here():
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.2)  # the handler runs at the next bytecode


def test_a_ctrl_c_a_library_swallows_or_rewraps_still_ends_the_block():
    from refrig.plant.compiled import keep_interrupts

    with pytest.raises(KeyboardInterrupt), keep_interrupts():
        try:  # a library that clears the interruption it receives
            _interrupted_here()
        except KeyboardInterrupt:
            pass
    with pytest.raises(KeyboardInterrupt), keep_interrupts():
        try:  # a library that turns it into its own error (CasADi's RuntimeError)
            _interrupted_here()
        except KeyboardInterrupt:
            raise RuntimeError("interrupted by the user") from None
    with keep_interrupts():  # no signal: nothing happens, the handler is restored
        pass
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(ValueError), keep_interrupts():  # other errors go through unchanged
        raise ValueError("not an interruption")
