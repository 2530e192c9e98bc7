"""The property-fit cache heals itself: a damaged file is detected, rebuilt with one warning.

Building the fits from CoolProp takes 10-30 s, so most tests replace the build by a copy of the
genuine arrays (counting the calls); one end-to-end test rebuilds for real from an altered file
and checks the nominal steady state through the command line.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest

import refrig.plant.properties as props
from refrig.errors import CacheWarning


@pytest.fixture(scope="module")
def genuine():
    """The fits (from the user's cache, built once if needed) and a verified cache file."""
    arrays = props._load_arrays()
    return {k: v.copy() for k, v in arrays.items()}


@pytest.fixture
def cache(tmp_path, monkeypatch, genuine):
    """An empty cache folder, and a build that returns the genuine fits and counts its calls."""
    monkeypatch.setenv("REFRIG_CACHE", str(tmp_path))
    calls = []

    def build():
        calls.append(1)
        time.sleep(0.05)  # long enough for two threads to overlap
        return {k: v.copy() for k, v in genuine.items()}

    monkeypatch.setattr(props, "_build_arrays", build)
    return calls


def _load_with_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        arrays = props._load_arrays()
    return arrays, [w for w in caught if issubclass(w.category, CacheWarning)]


def _same(a, b):
    assert set(a) == set(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_missing_cache_is_built_with_one_warning_and_then_read(cache, genuine):
    arrays, caught = _load_with_warnings()
    assert cache == [1] and len(caught) == 1
    assert str(caught[0].message).startswith(f"no property-fit cache {props.fit_cache_path()} "
                                             "yet; building it")
    _same(arrays, genuine)
    arrays, caught = _load_with_warnings()
    assert cache == [1] and caught == []  # read back, verified, not rebuilt
    _same(arrays, genuine)


def _alter_one_coefficient(path):
    with np.load(path) as data:
        content = {k: np.array(data[k]) for k in data.files}
    content["vlo_T"][10] *= 1.01  # a valid file, one coefficient changed by 1 %
    np.savez(path, **content)


def _drop_metadata(path):
    with np.load(path) as data:
        content = {k: np.array(data[k]) for k in data.files if k != "_meta"}
    np.savez(path, **content)


def _drop_one_fit(path):
    with np.load(path) as data:
        content = {k: np.array(data[k]) for k in data.files if k != "sat_T_dew"}
    np.savez(path, **content)


@pytest.mark.parametrize("damage, reason", [
    (lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]), "unreadable"),
    (lambda p: p.write_bytes(b""), "unreadable"),
    (lambda p: p.write_bytes(np.random.default_rng(0).bytes(5000)), "unreadable"),
    (_alter_one_coefficient, "altered (its content does not match its hash)"),
    (_drop_metadata, "without its metadata"),
    (_drop_one_fit, "incomplete"),
])
def test_damaged_cache_is_rebuilt_with_one_warning(damage, reason, cache, genuine):
    _load_with_warnings()  # the first build
    path = props.fit_cache_path()
    damage(path)
    arrays, caught = _load_with_warnings()
    assert len(caught) == 1
    message = str(caught[0].message)
    assert str(path) in message and reason in message and "rebuilding it" in message
    assert "\n" not in message
    _same(arrays, genuine)
    assert cache == [1, 1]
    _same(props._read_fits(path, props._settings()), genuine)  # the rewritten file verifies
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary left


def test_refrig_cache_pointing_at_a_file_is_one_clear_error(tmp_path, monkeypatch):
    target = tmp_path / "not-a-folder"
    target.write_text("x")
    monkeypatch.setenv("REFRIG_CACHE", str(target))
    with pytest.raises(ValueError, match=f"REFRIG_CACHE={target}: is a file, expected a folder"):
        props._load_arrays()


def test_refrig_cache_file_on_the_command_line(tmp_path):
    target = tmp_path / "not-a-folder"
    target.write_text("x")
    result = subprocess.run([sys.executable, "-m", "refrig", "steady-state"],
                            env={**os.environ, "REFRIG_CACHE": str(target)},
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 2
    assert result.stderr.strip() == (f"refrig steady-state: error: REFRIG_CACHE={target}: is a "
                                     "file, expected a folder (point REFRIG_CACHE at a folder, "
                                     "or unset it to use ~/.cache/refrig)")


def test_two_builders_at_once_both_end_with_a_good_file(cache, genuine):
    results = []
    threads = [threading.Thread(target=lambda: results.append(props._load_arrays()))
               for _ in range(2)]
    with warnings.catch_warnings():  # once, around both threads (it is not thread-safe)
        warnings.simplefilter("ignore", CacheWarning)
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert len(results) == 2 and cache == [1, 1]
    for arrays in results:
        _same(arrays, genuine)
    path = props.fit_cache_path()
    _same(props._read_fits(path, props._settings()), genuine)
    assert [p.name for p in path.parent.iterdir()] == [path.name]


def test_altered_coefficient_end_to_end(tmp_path, genuine):
    """The issue's reproduction: an altered coefficient gave TSH 12.84 K at the nominal point.

    A real rebuild from CoolProp (10-30 s) and a real plant build, through the command line.
    """
    env = {**os.environ, "REFRIG_CACHE": str(tmp_path)}
    # a verified cache file of the genuine fits, then one coefficient altered
    path = tmp_path / props.fit_cache_path().name
    path.write_bytes(props._encode(genuine, props._settings()))
    _alter_one_coefficient(path)
    result = subprocess.run([sys.executable, "-m", "refrig", "steady-state"], env=env,
                            capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stderr
    warnings_ = [line for line in result.stderr.splitlines() if "property-fit cache" in line]
    assert len(warnings_) == 1 and "altered" in warnings_[0]
    table = {line.split()[0]: float(line.split()[1]) for line in result.stdout.splitlines()}
    assert table["Tsec_evap_out_C"] == pytest.approx(-22.15, abs=0.005)
    assert table["TSH_K"] == pytest.approx(14.65, abs=0.005)
    _same(props._read_fits(path, props._settings()), genuine)
    shutil.rmtree(tmp_path / "jit", ignore_errors=True)
