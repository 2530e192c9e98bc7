"""Where ``refrig evaluate`` runs and how it resumes: the same table on a Dask LocalCluster as on
the process pool, and after Ctrl-C a rerun that computes only the missing runs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from terminal import popen_like_a_terminal

import refrig
from refrig.cli.main import main

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
#: A user's controller that holds the initial inputs; ``reset`` waits so that an evaluation
#: lasts long enough to be interrupted between runs (it changes no result).
HOLD = ("import time\n\nimport numpy as np\n\n\nclass Hold:\n"
        "    def reset(self, y0, u0, scenario=None):\n        time.sleep(0.4)\n"
        "        self.u = np.asarray(u0, float)\n\n    def step(self, t_s, y, r):\n"
        "        return self.u\n")


def _args(cache: Path, csv: str, *extra: str, seeds: int = 1) -> list[str]:
    return ["evaluate", "--controller", "mine_slow:Hold", "--scenarios", SCENARIO, "--noise",
            "sensor", "--noise-seeds", str(seeds), "--no-progress", "--cache-dir", str(cache),
            "--csv", csv, *extra]


def test_cli_evaluate_on_a_dask_local_cluster_gives_the_process_pool_table(tmp_path,
                                                                          monkeypatch):
    pytest.importorskip("distributed")  # pinned in environment/ and in the extra refrig[tune]
    (tmp_path / "mine_slow.py").write_text(HOLD)
    monkeypatch.chdir(tmp_path)
    # separate caches: each executor computes every run (the user's class in Dask's workers too)
    assert main(_args(tmp_path / "pool", "pool.csv", "--workers", "2")) == 0
    assert main(_args(tmp_path / "dask", "dask.csv", "--workers", "2", "--dask")) == 0
    pool = pd.read_csv(tmp_path / "pool.csv")
    assert len(pool) == 2 * 3 and pool["ok"].all()  # clean + 1 noise seed, x (mine, C1, C2)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "dask.csv"), pool)
    assert len(list((tmp_path / "dask").glob("*.entry"))) == len(pool)


def _entries(cache: Path) -> dict[str, tuple[int, bytes]]:
    """The complete entries (not a write's temporary, ``.KEY.entry.pidN.XXXXXXXX.tmp.entry``,
    which the glob matches too: counted, one interrupted write had made the count one short)."""
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in cache.glob("*.entry")
            if not p.name.startswith(".")}


@pytest.mark.parametrize("where", [("--workers", "1"), ("--workers", "2", "--dask")],
                         ids=["pool", "dask"])
def test_cli_evaluate_interrupted_by_ctrl_c_resumes_from_the_cache(tmp_path, where):
    if "--dask" in where:
        pytest.importorskip("distributed")
    (tmp_path / "mine_slow.py").write_text(HOLD)
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([str(Path(refrig.__file__).parents[1]),
                                          os.environ.get("PYTHONPATH", "")])}
    seeds = 6  # 7 conditions x 3 controllers = 21 runs, at least 2.8 s of the controller's
    cache = tmp_path / "cache"
    command = [sys.executable, "-m", "refrig", *_args(cache, "out.csv", *where, seeds=seeds)]
    proc = popen_like_a_terminal(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while len([p for p in cache.glob("*.entry") if not p.name.startswith(".")]) < 4 \
            and proc.poll() is None:
        assert time.monotonic() < deadline, "no run finished in 120 s"
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    # one line (after Dask's line naming the scheduler): no traceback, no warning of a worker
    assert [line for line in err.strip().splitlines() if not line.startswith("Dask: ")] == [
        "refrig evaluate: interrupted (Ctrl-C); nothing written"]
    assert not (tmp_path / "out.csv").exists()
    assert not [p for p in cache.iterdir() if p.suffix != ".entry"]  # no half-written entry
    done = _entries(cache)
    total = (seeds + 1) * 3
    assert 4 <= len(done) < total  # it stopped between runs

    rerun = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=300, check=False)
    assert rerun.returncode == 0, rerun.stderr
    after = _entries(cache)
    assert len(after) == total
    # the finished runs were cache hits: their entries were read, not computed and written again
    assert {k: after[k] for k in done} == done
    # ... and the table is the one of an uninterrupted evaluation
    fresh = subprocess.run([sys.executable, "-m", "refrig",
                            *_args(tmp_path / "fresh", "fresh.csv", "--workers", "1",
                                   seeds=seeds)],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
                           check=False)
    assert fresh.returncode == 0, fresh.stderr
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "out.csv"),
                                  pd.read_csv(tmp_path / "fresh.csv"))
