"""Tests of refrig.benchmark.sweeps: run specs, the parallel sweep, the on-disk cache, failures.

Most tests use a counting fake worker (no plant at all) or the fake FOPDT plant of
tests/fakes.py on a 300-s test scenario with a thread pool, so that they stay fast; one test
goes through the default spawn process pool.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fakes import FakeFOPDTPlant

from refrig.benchmark.indices import raw_indices
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.benchmark.sweeps import (
    LazyProcessPool,
    RunOutcome,
    RunSpec,
    cache_key,
    code_version,
    default_cache_dir,
    indices_table,
    run_many,
    run_spec,
)
from refrig.errors import CacheWarning

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
FAKE_PLANT = "fakes:FakeFOPDTPlant"


def fragile_plant():
    """The fake plant, made to leave its 'valid region' when the superheat drops 0.05 K."""
    return FakeFOPDTPlant(y2_min=14.60)


class CountingWorker:
    """A stand-in for run_spec: counts calls per spec, fails on request, sleeps to reorder."""

    def __init__(self, fail=(), plant_fail=(), delay=None):
        self.calls: dict[RunSpec, int] = {}
        self.fail, self.plant_fail, self.delay = set(fail), set(plant_fail), delay
        self._lock = threading.Lock()

    def __call__(self, spec: RunSpec) -> RunOutcome:
        with self._lock:
            self.calls[spec] = self.calls.get(spec, 0) + 1
        x = spec.kwargs.get("x", 0.0)
        if self.delay is not None:
            time.sleep(self.delay(x))
        if x in self.fail:
            raise RuntimeError(f"worker bug at x = {x}")
        if x in self.plant_fail:
            return RunOutcome(spec=spec, ok=False, error="ValidRegionError: superheat lost",
                              cacheable=True)
        return RunOutcome(spec=spec, ok=True, indices={"IAE1": 2.0 * x})

    @property
    def total(self) -> int:
        return sum(self.calls.values())


class InlineExecutor(Executor):
    """Runs each task at submit time (a fake executor: anything with submit must do)."""

    def submit(self, fn, /, *args, **kwargs):
        fut = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the future, as executors do
            fut.set_exception(exc)
        return fut


def _opts(**kw):
    """Keyword arguments shared by several run_many calls of one test."""
    return {"progress": False, **kw}


def specs_x(values):
    return [RunSpec.make("rmpc", x=float(v)) for v in values]


# --- specs ----------------------------------------------------------------------------------


def test_spec_is_canonical():
    a = RunSpec.make("rmpc", W_y=[1, 1], N_u=5, K_I=np.array([0.5, 0.75]))
    b = RunSpec.make("rmpc", K_I=(0.5, 0.75), N_u=5, W_y=(1.0, 1.0))
    assert a == b and hash(a) == hash(b) and a.to_json() == b.to_json()
    assert a.params == (("K_I", (0.5, 0.75)), ("N_u", 5), ("W_y", (1.0, 1.0)))
    assert isinstance(a.kwargs["N_u"], int)  # a count stays an integer for the controller
    assert a.replace(N_u=3).kwargs["N_u"] == 3 and a.kwargs["N_u"] == 5


@pytest.mark.parametrize("kwargs, match", [
    ({"controller": "pid"}, "controller must be one of"),
    ({"controller": "rmpc", "W_y": (1.0, float("nan"))}, "parameter W_y must be finite"),
    ({"controller": "rmpc", "model": object()}, "parameter model"),
    ({"controller": "rmpc", "plant": "no_colon"}, "plant must be 'module:attribute'"),
])
def test_bad_spec_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RunSpec.make(**kwargs)


def test_unsorted_params_rejected():
    with pytest.raises(ValueError, match="sorted"):
        RunSpec(controller="rmpc", params=(("b", 1), ("a", 2)))


# --- run_many: order, duplicates, executors -------------------------------------------------


def test_order_preserved_when_runs_finish_out_of_order(tmp_path):
    values = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    # later specs finish first
    worker = CountingWorker(delay=lambda x: 0.02 * (5 - x))
    with ThreadPoolExecutor(max_workers=6) as pool:
        out = run_many(specs_x(values), executor=pool, cache_dir=tmp_path, progress=False,
                       worker=worker)
    assert [o.spec.kwargs["x"] for o in out] == values
    assert [o.indices["IAE1"] for o in out] == [2 * v for v in values]


def test_duplicates_run_once(tmp_path):
    worker = CountingWorker()
    specs = specs_x([1, 2, 1, 1])
    out = run_many(specs, executor=InlineExecutor(), cache_dir=tmp_path, progress=False,
                   worker=worker)
    assert worker.total == 2
    assert [o.indices["IAE1"] for o in out] == [2.0, 4.0, 2.0, 2.0]


def test_non_spec_rejected(tmp_path):
    with pytest.raises(TypeError, match=r"specs\[1\] is a dict"):
        run_many([RunSpec.make("c1"), {"controller": "c1"}], cache_dir=tmp_path)


def test_user_executor_is_not_shut_down(tmp_path):
    pool = ThreadPoolExecutor(max_workers=2)
    run_many(specs_x([1]), executor=pool, cache_dir=tmp_path, progress=False,
             worker=CountingWorker())
    assert pool.submit(lambda: 7).result() == 7  # still usable
    pool.shutdown()


# --- the cache ------------------------------------------------------------------------------


def test_cache_hit_does_not_run_the_worker(tmp_path):
    worker = CountingWorker()
    first = run_many(specs_x([1, 2]), executor=InlineExecutor(), cache_dir=tmp_path,
                     progress=False, worker=worker, version="v1")
    assert worker.total == 2 and not any(o.cached for o in first)
    second = run_many(specs_x([2, 1, 3]), executor=InlineExecutor(), cache_dir=tmp_path,
                      progress=False, worker=worker, version="v1")
    assert worker.total == 3  # only x = 3 was new
    assert [o.cached for o in second] == [True, True, False]
    assert [o.indices for o in second[:2]] == [first[1].indices, first[0].indices]
    assert not list(tmp_path.glob("*.tmp"))  # atomic writes leave no temporary file


def test_cache_invalidated_by_version(tmp_path):
    worker = CountingWorker()
    kw = _opts(executor=InlineExecutor(), cache_dir=tmp_path, progress=False, worker=worker)
    run_many(specs_x([1]), version="v1", **kw)
    run_many(specs_x([1]), version="v2", **kw)
    assert worker.total == 2
    run_many(specs_x([1]), version="v1", **kw)  # the old entry is still valid for v1
    assert worker.total == 2


def test_cache_off_always_runs(tmp_path):
    worker = CountingWorker()
    kw = _opts(executor=InlineExecutor(), cache_dir=tmp_path, progress=False, worker=worker)
    run_many(specs_x([1]), cache=False, **kw)
    run_many(specs_x([1]), cache=False, **kw)
    assert worker.total == 2 and not list(tmp_path.iterdir())


def test_corrupt_entry_is_a_miss_and_is_rewritten(tmp_path):
    worker = CountingWorker()
    kw = _opts(executor=InlineExecutor(), cache_dir=tmp_path, progress=False, worker=worker,
              version="v1")
    run_many(specs_x([1]), **kw)
    (entry,) = tmp_path.glob("*.entry")
    entry.write_bytes(b"not a pickle")
    with pytest.warns(CacheWarning, match="not a cache entry"):
        out = run_many(specs_x([1]), **kw)
    assert worker.total == 2 and out[0].ok and not out[0].cached
    assert run_many(specs_x([1]), **kw)[0].cached


@pytest.mark.parametrize("damage, reason", [
    (lambda b: b[: len(b) - 10], "incomplete (truncated)"),
    (lambda b: b[:-1] + bytes([b[-1] ^ 0xFF]), "altered (its content does not match its hash)"),
    (lambda b: b"", "not a cache entry"),
    (lambda b: b"\x80\x05junk", "not a cache entry"),  # a bare pickle: the format before
])
def test_damaged_entry_is_recomputed_with_one_warning(damage, reason, tmp_path):
    worker = CountingWorker()
    kw = _opts(executor=InlineExecutor(), cache_dir=tmp_path, progress=False, worker=worker,
              version="v1")
    first = run_many(specs_x([1]), **kw)
    (entry,) = tmp_path.glob("*.entry")
    entry.write_bytes(damage(entry.read_bytes()))
    with pytest.warns(CacheWarning) as caught:
        out = run_many(specs_x([1]), **kw)
    assert len(caught) == 1
    message = str(caught[0].message)
    assert str(entry) in message and reason in message and "recomputing the run" in message
    assert worker.total == 2 and out[0].ok and not out[0].cached
    assert out[0].indices == first[0].indices
    again = run_many(specs_x([1]), **kw)[0]
    assert again.cached and worker.total == 2  # the rewritten entry verifies
    assert sorted(p.name for p in tmp_path.iterdir()) == [entry.name]


def test_key_depends_on_spec_version_and_scenario_contents(tmp_path):
    s = RunSpec.make("c1", scenario=SCENARIO)
    assert cache_key(s, "v") == cache_key(RunSpec.make("c1", scenario=SCENARIO), "v")
    assert cache_key(s, "v") != cache_key(s, "w")
    assert cache_key(s, "v") != cache_key(RunSpec.make("c2", scenario=SCENARIO), "v")
    assert cache_key(s, "v") != cache_key(RunSpec.make("c1", scenario=SCENARIO, seed=1), "v")
    # the same file name with another content is another run
    copy = tmp_path / "scn.toml"
    text = Path(SCENARIO).read_text()
    copy.write_text(text)
    k1 = cache_key(RunSpec.make("c1", scenario=str(copy)), "v")
    copy.write_text(text.replace("value = 31.0", "value = 32.0"))
    assert cache_key(RunSpec.make("c1", scenario=str(copy)), "v") != k1


def test_code_version_is_stable_and_default_dir_is_runs_in_the_cache_root(tmp_path,
                                                                         monkeypatch):
    # one root for every cache, set by REFRIG_CACHE (the run cache ignored it before)
    assert code_version() == code_version() and len(code_version()) == 16
    monkeypatch.setenv("REFRIG_CACHE", str(tmp_path))
    assert default_cache_dir() == tmp_path / "runs"
    monkeypatch.delenv("REFRIG_CACHE")
    assert default_cache_dir() == Path.home() / ".cache" / "refrig" / "runs"


# --- failures -------------------------------------------------------------------------------


def test_worker_error_recorded_not_cached(tmp_path):
    worker = CountingWorker(fail={2.0})
    kw = _opts(executor=ThreadPoolExecutor(max_workers=2), cache_dir=tmp_path, progress=False,
              worker=worker, version="v1")
    out = run_many(specs_x([1, 2, 3]), **kw)
    assert [o.ok for o in out] == [True, False, True]
    assert "RuntimeError: worker bug at x = 2.0" in out[1].error
    again = run_many(specs_x([1, 2, 3]), **kw)
    assert worker.calls[specs_x([2])[0]] == 2  # retried: an error is never cached
    assert [o.cached for o in again] == [True, False, True]


def test_plant_failure_cached_as_failure(tmp_path):
    worker = CountingWorker(plant_fail={2.0})
    kw = _opts(executor=InlineExecutor(), cache_dir=tmp_path, progress=False, worker=worker,
              version="v1")
    run_many(specs_x([2]), **kw)
    (again,) = run_many(specs_x([2]), **kw)
    assert worker.total == 1 and again.cached and not again.ok
    assert again.error.startswith("ValidRegionError")


def test_run_spec_on_fragile_plant_records_partial_run(tmp_path):
    spec = RunSpec.make("c1", scenario=SCENARIO, plant="test_sweeps:fragile_plant")
    (out,) = run_many([spec], executor=ThreadPoolExecutor(1), cache_dir=tmp_path,
                      progress=False, version="v1")
    assert not out.ok and out.cacheable and "left its valid region" in out.error
    assert out.data is not None and 0 < len(out.data) < 301  # the samples up to the failure
    assert out.indices is None


def test_run_spec_bad_parameter_is_a_failure():
    out = run_spec(RunSpec.make("rmpc", scenario=SCENARIO, plant=FAKE_PLANT, N_p_s=-1.0))
    assert not out.ok and not out.cacheable and "N_p_s must be a positive horizon" in out.error


# --- real worker on the fake plant ----------------------------------------------------------


def test_run_spec_matches_a_direct_run_and_is_deterministic(tmp_path):
    scenario = load_scenario(SCENARIO)
    from refrig.benchmark.baselines import make_c1

    direct = run_closed_loop(make_c1(), scenario, plant=FakeFOPDTPlant()).data
    specs = [RunSpec.make("c1", scenario=SCENARIO, plant=FAKE_PLANT),
             RunSpec.make("rmpc", scenario=SCENARIO, plant=FAKE_PLANT, N_u=3,
                          keep_predictions=False)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        a = run_many(specs, executor=pool, cache=False, progress=False)
        b = run_many(specs, executor=pool, cache=False, progress=False)
    assert all(o.ok for o in a + b)
    pd.testing.assert_frame_equal(a[0].data, direct)
    assert a[0].indices == raw_indices(direct, scenario)
    for x, y in zip(a, b, strict=True):
        pd.testing.assert_frame_equal(x.data, y.data)  # exactly the same numbers
        assert x.indices == y.indices
    assert a[1].stats["median_solve_time_s"] > 0 and a[1].stats["failures"] == 0
    table = indices_table(a)
    assert list(table["controller"]) == ["c1", "rmpc"] and table["ok"].all()


def test_default_process_pool_and_lazy_pool(tmp_path):
    specs = [RunSpec.make("c1", scenario=SCENARIO, plant=FAKE_PLANT),
             RunSpec.make("c2", scenario=SCENARIO, plant=FAKE_PLANT)]
    out = run_many(specs, cache_dir=tmp_path, progress=False)  # spawn pool, created here
    assert [o.ok for o in out] == [True, True]
    lazy = LazyProcessPool(max_workers=1)
    again = run_many(specs, executor=lazy, cache_dir=tmp_path, progress=False)
    assert all(o.cached for o in again) and lazy._pool is None  # nothing to run: no process
    fresh = run_many(specs, executor=lazy, cache=False, progress=False)
    lazy.shutdown()
    for x, y in zip(out, fresh, strict=True):
        assert x.indices == y.indices  # another process, the same numbers


def test_ctrl_c_ends_the_pool_workers(tmp_path, monkeypatch):
    """Ctrl-C in the parent (here raised while it waits for results) ends the worker processes
    at once and propagates, writing no cache entry; the workers ignore SIGINT themselves."""
    from refrig.benchmark import sweeps

    lazy = LazyProcessPool(max_workers=1)
    lazy.submit(time.sleep, 0).result()  # start the worker
    (proc,) = lazy._pool._processes.values()
    os.kill(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends to the whole group
    time.sleep(0.5)
    assert proc.is_alive()  # ignored by the worker: the parent decides

    def interrupted(futures):
        raise KeyboardInterrupt
        yield  # pragma: no cover

    monkeypatch.setattr(sweeps, "as_completed", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_many([RunSpec.make("c1", scenario=SCENARIO, plant=FAKE_PLANT)], executor=lazy,
                 cache_dir=tmp_path, progress=False)
    # The executor's manager thread reaps the worker too: if it wins the race for waitpid, the
    # Process object reads "alive" until that thread has stored the exit code, so wait for the
    # exit code itself rather than trusting one join().
    deadline = time.monotonic() + 30
    while proc.exitcode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.exitcode is not None and lazy._pool is None
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("action, expected", [("ignore", "ignored"), ("error", "raised")])
def test_the_workers_take_the_parents_warning_filters(action, expected):
    """A warning silenced (or made an error) where the runs are started, in a notebook say, is
    silenced in the pool's workers too, which are spawned with Python's defaults."""
    import warnings

    import build_jobs

    from refrig.benchmark.sweeps import default_executor
    from refrig.errors import CacheWarning

    with warnings.catch_warnings():
        warnings.filterwarnings(action, category=CacheWarning)
        pool = default_executor(1)
    try:
        assert pool.submit(build_jobs.cache_warning_action).result(timeout=120) == expected
    finally:
        pool.shutdown()
