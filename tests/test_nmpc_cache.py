"""nmpc's compiled functions come from refrig's cache of compiled code (refrig.plant.compiled):
built once, loaded by a later process without building the plant's equations, keyed by what
they are made of; a cold start is interruptible at any time."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from cache_copies import REPO, copy_cache, run_python
from process_table import processes_with
from terminal import popen_like_a_terminal

from refrig.control import nmpc
from refrig.plant import compiled
from refrig.plant.model import default_plant
from refrig.plant.signals import D0, U0


def _key(plant) -> str:
    return compiled.artefact_key(nmpc.functions_key_parts(plant), nmpc.NMPC_ARTEFACTS)


def test_the_key_changes_with_the_plant_and_with_the_code_of_the_functions(monkeypatch):
    plant = default_plant()
    key = _key(plant)
    assert _key(plant) == key  # the same in every process: made of files and numbers only
    parts = plant._key_parts()
    for change in ({"Ts_s": 0.5}, {"substeps": 24},
                   {"parameters": {**parts["parameters"], "charge_kg": 1.0}}):
        monkeypatch.setattr(plant, "_key_parts", lambda change=change: {**parts, **change})
        assert _key(plant) != key
    monkeypatch.undo()
    original = nmpc._nmpc_functions

    def other_functions(plant):  # other code writing the functions
        return original(plant)

    monkeypatch.setattr(nmpc, "_nmpc_functions", other_functions)
    assert _key(plant) != key


def test_the_compiled_functions_equal_the_interpreted_ones_bit_for_bit():
    plant = default_plant()
    cached = nmpc.compiled_functions(plant)
    assert all(f.class_name() == "External" for f in cached.values())
    symbolic = nmpc._nmpc_functions(plant)
    x = plant.steady_state().x
    rng = np.random.default_rng(3)
    for _ in range(3):
        u = U0 + rng.uniform(-3.0, 3.0, 2)
        for name, f in cached.items():
            got, want = f.call([x, u, D0]), symbolic[name].call([x, u, D0])
            assert len(got) == len(want) == f.n_out()
            for a, b in zip(got, want, strict=True):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_new_process_takes_nmpc_from_the_cache(tmp_path):
    """With the plant and nmpc compiled, a new process makes nmpc without compiling anything
    and without building the plant's equations (which compiling needs)."""
    plant = default_plant()
    nmpc.compiled_functions(plant)  # built here if it is not yet
    copy_cache(tmp_path, plant, {nmpc.NMPC_ARTEFACTS: _key(plant)})
    code = ("import sys, warnings; warnings.simplefilter('error')\n"
            "from refrig.control.nmpc import NonlinearMPC\n"
            "c = NonlinearMPC()\n"
            "print(c.plant._symbolic is None, 'CoolProp' in sys.modules)")
    out = run_python(code, tmp_path)
    assert out.returncode == 0, out.stderr
    no_symbolic, coolprop = out.stdout.split()
    assert (no_symbolic, coolprop) == ("True", "False")


@pytest.mark.parametrize("after_s", [3.0, 6.0, 10.0, 15.0])
@pytest.mark.parametrize("cached", ["fits", "fits and plant"])
def test_ctrl_c_during_a_cold_start_stops_at_once_and_leaves_nothing(tmp_path, after_s, cached):
    """Ctrl-C at any time of a first ``refrig simulate --controller nmpc`` (nothing compiled,
    or the plant compiled already, so that the signal comes while nmpc's functions are built
    and compiled; the property fits are there): exit 130 with the one line, no output, no
    build folder, no compiler or other child left."""
    cache = copy_cache(tmp_path / "cache", default_plant() if cached == "fits and plant" else None)
    env = {**os.environ, "REFRIG_CACHE": str(cache), "PYTHONPATH": str(REPO)}
    out = tmp_path / "x.csv"
    # pid2018 made 20 times longer: with nmpc at ~2 ms a step, a cold start and the whole
    # 1400-s run can end within 4 s on a quiet machine, and a signal after the end tests nothing;
    # 28000 s of schedule keep the process busy (compiling, then running) past every signal
    long = tmp_path / "long.toml"
    long.write_text((REPO / "data" / "input" / "scenarios" / "pid2018.toml").read_text()
                    .replace("duration_s = 1400.0", "duration_s = 28000.0"))
    proc = popen_like_a_terminal([sys.executable, "-m", "refrig", "simulate", "--controller",
                                  "nmpc", "--scenario", str(long), "--out", str(out)],
                                 env=env, stderr=subprocess.PIPE, text=True)
    time.sleep(after_s)
    assert proc.poll() is None, proc.stderr.read()  # still starting: a cold start is slower
    proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    err = proc.communicate(timeout=60)[1]
    took = time.monotonic() - sent
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    # the warnings that it was compiling, one line each, then the one line of the interruption
    assert lines[-1] == "refrig simulate: interrupted (Ctrl-C); nothing written", err
    assert all(line.startswith("refrig: warning: ") for line in lines[:-1]), err
    # a second is the aim (measured: 0.3 to 0.8 s on a loaded machine); 3 s leaves room for load
    assert took < 3.0, took
    assert not out.exists()
    assert [p for p in cache.rglob(".*") if p.name.startswith((".build-", ".bad-"))] == []
    assert processes_with(f"REFRIG_CACHE={cache}\0") == {}

