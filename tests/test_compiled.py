"""The compiled-plant cache (refrig.plant.compiled) and its use by the plant."""

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from cache_copies import copy_cache, run_python

from refrig.errors import CacheWarning
from refrig.plant import compiled
from refrig.plant.model import Plant, default_plant
from refrig.plant.signals import D0, U0

REPO = Path(__file__).resolve().parent.parent


def tiny_groups(scale: float = 2.0) -> dict:
    """Two small functions per library: quick to compile."""
    s, x = ca.SX.sym("s"), ca.SX.sym("x", 3)
    return {"fast": [ca.Function("twice", [s], [scale * s])],
            "jacobians": [ca.Function("norm2", [x], [ca.dot(x, x)])]}


NAMES = ("twice", "norm2")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("REFRIG_CACHE", str(tmp_path))
    return tmp_path / "plant"


def test_build_installs_a_checked_artefact_and_load_finds_it(cache):
    key = compiled.artefact_key({"test": 1})
    funcs, extra = compiled.build(key, tiny_groups(), {"note": "x"}, {"test": 1},
                                  finish=lambda f: {"seen": float(f["twice"](1.5))})
    assert float(funcs["norm2"]([1.0, 2.0, 2.0])) == 9.0
    assert extra == {"note": "x", "seen": 3.0}
    manifest = json.loads((cache / key / "manifest.json").read_text())
    assert manifest["key"] == key and manifest["refrig_version"] and manifest["casadi_version"]
    assert set(manifest["libraries"]) == {"fast", "jacobians"}
    # nothing left behind but the artefact
    assert [p.name for p in cache.iterdir()] == [key]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = compiled.load(key, NAMES)
    assert loaded is not None and float(loaded[0]["twice"](2.0)) == 4.0


def test_missing_artefact_loads_as_none_with_one_warning(cache):
    with pytest.warns(CacheWarning, match="no compiled plant") as record:
        assert compiled.load(compiled.artefact_key({"never": "built"}), NAMES) is None
    assert len(record) == 1 and "\n" not in str(record[0].message)


def _damage_library(folder):
    lib = next(folder.glob("fast-*.so"))
    data = bytearray(lib.read_bytes())
    data[len(data) // 2] ^= 0xFF
    lib.write_bytes(bytes(data))


def _truncate_library(folder):
    lib = next(folder.glob("jacobians-*.so"))
    lib.write_bytes(lib.read_bytes()[:100])


def _drop_manifest(folder):
    (folder / "manifest.json").unlink()


def _garble_manifest(folder):
    (folder / "manifest.json").write_bytes(b"\x00\xff not json")


def _old_version(folder):
    """A whole artefact of another version (its manifest's own hash made anew)."""
    m = json.loads((folder / "manifest.json").read_text())
    m["refrig_version"] = "0.0.0"
    m["manifest_sha256"] = compiled._manifest_sha256(m)
    (folder / "manifest.json").write_text(json.dumps(m))


@pytest.mark.parametrize("damage, reason", [
    (_damage_library, "content hash"), (_truncate_library, "content hash"),
    (_drop_manifest, "incomplete"), (_garble_manifest, "unreadable"),
    (_old_version, "refrig_version"),
])
def test_damaged_artefact_is_detected_with_one_warning_and_rebuilt(cache, damage, reason):
    key = compiled.artefact_key({"test": reason})
    compiled.build(key, tiny_groups(), {}, {})
    damage(cache / key)
    with pytest.warns(CacheWarning) as record:
        assert compiled.load(key, NAMES) is None
    assert len(record) == 1
    message = str(record[0].message)
    assert reason in message and str(cache / key) in message and "\n" not in message
    funcs, _ = compiled.build(key, tiny_groups(), {}, {})
    assert float(funcs["twice"](1.0)) == 2.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.load(key, NAMES) is not None


def test_interrupted_compile_leaves_nothing_and_is_not_swallowed(cache, monkeypatch):
    def interrupt(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(subprocess.Popen, "communicate", interrupt)
    with pytest.raises(KeyboardInterrupt):
        compiled.build(compiled.artefact_key({"test": "interrupt"}), tiny_groups(), {}, {})
    assert list(cache.iterdir()) == []


def test_failing_compiler_raises_and_leaves_nothing(cache, monkeypatch):
    monkeypatch.setenv("CC", "false")
    with pytest.raises(RuntimeError, match="failed"):
        compiled.build(compiled.artefact_key({"test": "cc"}), tiny_groups(), {}, {})
    assert list(cache.iterdir()) == []


_BUILD_ONE = """
import sys, refrig.plant.compiled as c, casadi as ca
s, x = ca.SX.sym("s"), ca.SX.sym("x", 3)
groups = {"fast": [ca.Function("twice", [s], [2.0 * s])],
          "jacobians": [ca.Function("norm2", [x], [ca.dot(x, x)])]}
funcs, _ = c.build(sys.argv[1], groups, {}, {})
print(float(funcs["twice"](1.0)))
"""


def test_two_processes_building_at_once_both_end_with_a_good_artefact(cache):
    key = compiled.artefact_key({"test": "race"})
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [subprocess.Popen([sys.executable, "-c", _BUILD_ONE, key], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1] for o in outs]
    assert [o[0].strip() for o in outs] == ["2.0", "2.0"]
    assert [p.name for p in cache.iterdir()] == [key]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.load(key, NAMES) is not None


def test_key_changes_with_what_the_code_depends_on():
    plant = default_plant()
    parts = plant._key_parts()
    key = compiled.artefact_key(parts)
    assert plant.compiled_key == key
    for change in ({"Ts_s": 0.5}, {"substeps": 24},
                   {"parameters": {**parts["parameters"], "charge_kg": 1.0}}):
        assert compiled.artefact_key({**parts, **change}) != key


def test_a_new_process_takes_the_plant_from_the_cache(tmp_path):
    """A second process finds the compiled plant: it never builds the symbolic equations
    (which the first build needs), and it does not import CoolProp."""
    plant = default_plant()
    assert plant.compiled_key is not None
    # a private copy of the cache (property fits and this plant's artefact)
    copy_cache(tmp_path, plant)
    code = ("import sys, warnings; warnings.simplefilter('error')\n"
            "from refrig.plant.model import Plant\n"
            "p = Plant(); y = p.steady_state().y\n"
            "print(p.compiled_key, p._symbolic is None, p._eq is None, "
            "'CoolProp' in sys.modules, y[0], y[1])")
    out = run_python(code, tmp_path)
    assert out.returncode == 0, out.stderr
    key, no_symbolic, no_eq, coolprop, y1, y2 = out.stdout.split()
    assert key == plant.compiled_key
    assert (no_symbolic, no_eq, coolprop) == ("True", "True", "False")
    nominal = plant.steady_state().y
    assert (float(y1), float(y2)) == (nominal[0], nominal[1])  # the same numbers exactly


def test_compiled_step_equals_the_interpreter_bit_for_bit():
    compiled_plant = default_plant()
    interpreted = Plant(jit=False)
    x_c = x_i = compiled_plant.steady_state().x
    rng = np.random.default_rng(1)
    for _ in range(5):
        u = U0 + rng.uniform(-3.0, 3.0, 2)
        x_c, y_c = compiled_plant.step_state_outputs(x_c, u, D0)
        x_i, y_i = interpreted.step_state_outputs(x_i, u, D0)
        np.testing.assert_array_equal(x_c, x_i)
        np.testing.assert_array_equal(y_c, y_i)


def test_steady_states_do_not_depend_on_what_was_computed_before():
    """The default start of Newton's method is a fixed point (the nominal steady state): a
    point computed after others equals the same point computed first, to the last bit."""
    u, d = np.array([55.0, 40.0]), np.array([-18.0, 0.06, 25.0, 0.15])
    a = Plant()
    a.steady_state([40.0, 33.0], D0)
    a.steady_state(U0, [-22.0, 0.07, 32.0, 0.14])
    first = Plant().steady_state(u, d)
    np.testing.assert_array_equal(a.steady_state(u, d).x, first.x)
