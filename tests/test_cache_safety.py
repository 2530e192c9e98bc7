"""The run cache holds data, never code, and its keys see the user's code.

* A planted entry (a pickle that would make a folder when loaded, under the key and with the
  header the cache checks) runs nothing: it is a miss with one warning, and the run is made.
* A cached outcome is the computed one (indices, statistics, the recorded run to the bit).
* Editing a user plant's or a user controller's module gives new keys (a stale J was read
  back before), and a user module whose source cannot be found is not cached at all.
* ``recheck_stored`` imports no plant named in a parameter file unless the caller names it.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from concurrent.futures import Executor, Future
from pathlib import Path

import pytest

from refrig.benchmark import registry, sweeps
from refrig.benchmark.sweeps import RunOutcome, RunSpec, cache_key, run_many, run_spec
from refrig.errors import CacheWarning

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
FAKE_PLANT = "fakes:FakeFOPDTPlant"


class InlineExecutor(Executor):
    def submit(self, fn, /, *args, **kwargs):
        fut = Future()
        fut.set_result(fn(*args, **kwargs))
        return fut


class Counting:
    """A worker that counts its calls (the outcome: J = 2 x)."""

    def __init__(self):
        self.total = 0

    def __call__(self, spec):
        self.total += 1
        return RunOutcome(spec=spec, ok=True, indices={"IAE1": 2.0 * spec.kwargs["x"]})


class Plant:
    """A pickle payload that makes a folder when it is unpickled."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.mkdir, (str(self.marker),)


def test_a_planted_pickle_entry_runs_no_code_and_the_run_is_made(tmp_path):
    spec = RunSpec.make("rmpc", x=1.0)
    key = cache_key(spec, "v1")
    marker = tmp_path / "code-ran"
    payload = pickle.dumps(Plant(marker))
    # the header the cache checks, made to match (format, key, size, hash): only the content
    # is hostile, as an attacker who can write the folder would make it
    header = {"format": sweeps._CACHE_FORMAT, "key": key, "refrig": "x",
              "size": len(payload), "sha256": hashlib.sha256(payload).hexdigest()}
    cache = tmp_path / "cache"
    cache.mkdir()
    entry = sweeps._cache_file(cache, key)
    entry.write_bytes(sweeps._MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n"
                      + payload)
    worker = Counting()
    with pytest.warns(CacheWarning, match="recomputing the run"):
        (out,) = run_many([spec], executor=InlineExecutor(), cache_dir=cache, progress=False,
                          worker=worker, version="v1")
    assert not marker.exists()  # the pickle was never loaded
    assert worker.total == 1 and out.ok and not out.cached
    # the entry was rewritten as data, and reads back
    assert b"\x80" not in entry.read_bytes()
    (again,) = run_many([spec], executor=InlineExecutor(), cache_dir=cache, progress=False,
                        worker=worker, version="v1")
    assert again.cached and worker.total == 1 and again.indices == {"IAE1": 2.0}


def test_a_cached_run_is_the_computed_run_to_the_bit(tmp_path):
    spec = RunSpec.make("c1", scenario=SCENARIO, plant=FAKE_PLANT, noise_std=0.05, seed=3)
    computed = run_spec(spec)
    assert computed.ok
    sweeps._write_cache(tmp_path, "k", computed)
    cached = sweeps._read_cache(tmp_path, "k", spec)
    assert cached.cached and cached.spec == spec
    assert cached.data.equals(computed.data)
    assert list(cached.data.columns) == list(computed.data.columns)
    assert (cached.data.dtypes == computed.data.dtypes).all()
    assert cached.indices == computed.indices and list(cached.indices) == list(computed.indices)
    assert cached.indices_measured == computed.indices_measured
    assert cached.stats == computed.stats


def test_an_outcome_whose_statistics_are_not_data_is_not_cached(tmp_path):
    spec = RunSpec.make("rmpc", x=1.0)
    odd = RunOutcome(spec=spec, ok=True, indices={"IAE1": 1.0}, stats={"solver": object()})
    sweeps._write_cache(tmp_path, "k", odd)
    assert not list(tmp_path.iterdir())


PLANT_SOURCE = """
from fakes import FakeFOPDTPlant


class P(FakeFOPDTPlant):
    pass
"""


def test_editing_a_user_plant_changes_the_key(tmp_path, monkeypatch):
    # before, the key hashed the name 'uplant_edit:P' only: the edited plant's runs read the
    # old plant's J back
    (tmp_path / "uplant_edit.py").write_text(PLANT_SOURCE)
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = RunSpec.make("rmpc", plant="uplant_edit:P", x=1.0)
    worker = Counting()
    kw = {"executor": InlineExecutor(), "cache_dir": tmp_path / "cache", "progress": False,
          "worker": worker, "version": "v1"}
    key = cache_key(spec, "v1")
    assert run_many([spec], **kw)[0].cached is False
    assert run_many([spec], **kw)[0].cached and worker.total == 1
    (tmp_path / "uplant_edit.py").write_text(PLANT_SOURCE.replace("pass", "K = 2.0"))
    assert cache_key(spec, "v1") != key
    assert run_many([spec], **kw)[0].cached is False and worker.total == 2
    # refrig's own plant and controllers keep the keys they had (no user code in them)
    plain = RunSpec.make("rmpc", x=1.0)
    text = "\n".join([plain.to_json(), sweeps._scenario_digest(plain.scenario), "v1"])
    assert cache_key(plain, "v1") == hashlib.sha256(text.encode()).hexdigest()[:32]


def test_editing_a_user_controller_changes_the_key(tmp_path, monkeypatch):
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_ADDED", dict(registry._ADDED))
    (tmp_path / "uctl_edit.py").write_text("from fakes import FakeC1Tight as C\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.register_controller("mine-edit", "uctl_edit:C")
    spec = RunSpec.make("mine-edit")
    key = cache_key(spec, "v1")
    (tmp_path / "uctl_edit.py").write_text("from fakes import FakeC1Tight as C  # edited\n")
    assert cache_key(spec, "v1") != key


def test_a_user_module_without_a_source_file_is_not_cached(tmp_path):
    spec = RunSpec.make("rmpc", plant="no_such_module_here:P", x=1.0)
    assert cache_key(spec, "v1") is None
    worker = Counting()
    kw = {"executor": InlineExecutor(), "cache_dir": tmp_path, "progress": False,
          "worker": worker, "version": "v1"}
    run_many([spec], **kw)
    run_many([spec], **kw)
    assert worker.total == 2 and not list(tmp_path.iterdir())


def test_recheck_stored_imports_no_plant_named_by_the_file(tmp_path, monkeypatch):
    # a parameter file whose provenance names a module that makes a folder when imported:
    # re-checking it must not import it unless the caller names that plant
    from refrig.tuning.space import SearchError
    from refrig.tuning.validation import recheck_stored

    marker = tmp_path / "code-ran"
    (tmp_path / "hostile_plant.py").write_text(
        f"import os\nos.mkdir({str(marker)!r})\nP = object\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    stored = Path(__file__).parent.parent / "data" / "results" / "tuning" / "rmpc-sci_best.toml"
    text = stored.read_text().replace('plant = "refrig.plant.model:PlantSimulator"',
                                      'plant = "hostile_plant:P"')
    assert 'plant = "hostile_plant:P"' in text
    planted = tmp_path / "best.toml"
    planted.write_text(text)
    with pytest.raises(SearchError, match="the study ran on plant 'hostile_plant:P'.*pass "
                                          "plant='hostile_plant:P'"):
        recheck_stored(planted, cache=False)
    assert not marker.exists()
