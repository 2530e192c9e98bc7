"""``refrig tune`` and its study file: inputs checked before the file is made, one search at a
time, a journal cut short resumed, a damaged file refused in one line.

Before: a missing scenario, ``Ts_s = 0.5`` or ``--plant nope:X`` crashed with "internal error:
RuntimeError: reference run c1 ..." and left a journal holding the study, so that the
corrected command failed with "made with other settings"; two searches on one journal broke
each other; a journal whose last line was cut (kill -9 during an append) could not be resumed;
garbage as ``--storage`` gave a ``DatabaseError`` or a codec error.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from refrig.cli.main import main

pytest.importorskip("optuna")

TESTS = Path(__file__).resolve().parent
SCENARIO = str(TESTS / "data" / "short_two_events.toml")
FAKE_PLANT = "fakes:FakeFOPDTPlant"


def _tune(tmp_path: Path, *extra: str, trials: int = 2, scenario: str = SCENARIO,
          plant: str = FAKE_PLANT, storage: str = "s.journal") -> list[str]:
    return ["tune", "--controller", "rmpc", "--trials", str(trials), "--workers", "1",
            "--batch-size", "1", "--scenario", scenario, "--plant", plant, "--no-cache",
            "--no-progress", "--storage", str(tmp_path / storage),
            "--out", str(tmp_path / "best.toml"), "--trials-csv", str(tmp_path / "t.csv"),
            *extra]


def _error(capsys) -> str:
    """The one error line on stderr (a progress bar's redrawn lines aside), no traceback."""
    text = capsys.readouterr().err
    err = [line for line in re.split(r"[\r\n]", text)
           if line.startswith("refrig ") and not line.startswith("refrig: warning: ")]
    assert len(err) == 1 and "Traceback" not in text, text
    return err[0]


@pytest.mark.parametrize("case", ["missing scenario", "Ts_s = 0.5", "unknown plant"])
def test_bad_inputs_are_one_line_and_leave_no_storage(case, tmp_path, capsys):
    scenario, plant = SCENARIO, FAKE_PLANT
    if case == "missing scenario":
        scenario = str(tmp_path / "nope.toml")
    elif case == "Ts_s = 0.5":
        scenario = str(tmp_path / "half.toml")
        Path(scenario).write_text(Path(SCENARIO).read_text().replace("Ts_s = 1.0", "Ts_s = 0.5"))
    else:
        plant = "nope:X"
    assert main(_tune(tmp_path, scenario=scenario, plant=plant, trials=1)) == 2
    line = _error(capsys)
    assert "internal error" not in line and line.startswith("refrig tune: error: ")
    expected = {"missing scenario": "no such scenario file", "Ts_s = 0.5": "reference run c1",
                "unknown plant": "--plant nope:X"}[case]
    assert expected in line
    made = sorted(p.name for p in tmp_path.iterdir() if p.name != "half.toml")
    assert made == []  # no journal, no lock, no output


def test_a_second_search_on_a_study_in_use_is_refused_in_one_line(tmp_path, capsys):
    # another process holds the study's lock, as a running `refrig tune` does
    journal = tmp_path / "s.journal"
    code = ("import sys\nfrom refrig.tuning.storage_files import study_lock\n"
            f"with study_lock({str(journal)!r}):\n    print('held', flush=True)\n"
            "    sys.stdin.read()\n")
    holder = subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(TESTS.parent)})
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(_tune(tmp_path, trials=1)) == 2
        line = _error(capsys)
        assert f"lock {journal}.search-lock held by process {holder.pid}" in line
        assert not journal.exists()
    finally:
        holder.communicate("", timeout=30)
    assert not (tmp_path / "s.journal.search-lock").exists()  # removed by its holder
    # a lock file left by a holder killed outright (SIGKILL) holds no lock: it is taken
    (tmp_path / "s.journal.search-lock").write_text("999999\n")
    assert main(_tune(tmp_path, trials=1)) == 0  # free again
    assert not (tmp_path / "s.journal.search-lock").exists()


def test_a_journal_cut_in_its_last_line_is_resumed(tmp_path, capsys):
    assert main(_tune(tmp_path, trials=2)) == 0
    journal = tmp_path / "s.journal"
    data = journal.read_bytes()
    assert data.endswith(b"\n")
    journal.write_bytes(data[:-25])  # what kill -9 in the middle of an append leaves
    capsys.readouterr()
    assert main(_tune(tmp_path, trials=4)) == 0
    err = capsys.readouterr().err
    assert "its last record was cut short" in err
    table = pd.read_csv(tmp_path / "t.csv")
    assert list(table["number"]) == [0, 1, 2, 3] and (table["state"] == "COMPLETE").all()
    # and it reads back again (before, the next append was glued to the cut record)
    assert main(_tune(tmp_path, trials=4)) == 0


UNREADABLE = "not a storage of Optuna studies that can be read"


@pytest.mark.parametrize("storage, content, reason", [
    ("g.db", b"this is not a database\n" * 20, "not an SQLite database"),
    ("n.journal", b"\x00" * 4096, "not an Optuna journal (line 1"),
    ("x.journal", b'{"op_code": 0}\nnot json\n{"op_code": 1}\n', "not an Optuna journal (line 2"),
    ("u.journal", b'{"op_code": 0}\n\xff\xfe\n', "not an Optuna journal (line 2"),
    # records of JSON that are not Optuna's, an SQLite header on garbage
    ("r.journal", b'{"op_code": 0}\n{"a": 1}\n', UNREADABLE + " (KeyError"),
    ("h.db", b"SQLite format 3\x00" + b"garbage " * 100, UNREADABLE + " (DatabaseError"),
])
def test_a_damaged_storage_file_is_refused_in_one_line(storage, content, reason, tmp_path,
                                                       capsys):
    path = tmp_path / storage
    path.write_bytes(content)
    assert main(_tune(tmp_path, trials=1, storage=storage)) == 2
    line = _error(capsys)
    assert f"--storage {path}: {reason}" in line
    assert path.read_bytes() == content  # left as it was
    assert sorted(p.name for p in tmp_path.iterdir()) == [storage]


#: A plant whose reset waits, so that a search lasts while a second one starts (no result
#: changes).
SLOW_PLANT = ("import time\n\nfrom fakes import FakeFOPDTPlant\n\n\nclass P(FakeFOPDTPlant):\n"
              "    def reset(self, u0, d0):\n        time.sleep(1.0)\n"
              "        return super().reset(u0, d0)\n")


def test_two_searches_at_once_on_one_journal(tmp_path):
    # the second is refused in one line naming the lock; the first ends as if alone
    (tmp_path / "slow_plant.py").write_text(SLOW_PLANT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS.parent), str(TESTS),
                                                        str(tmp_path)])}

    def command(out: str) -> list[str]:
        args = _tune(tmp_path, trials=4, plant="slow_plant:P", storage="cc.journal")
        args[args.index("--out") + 1] = str(tmp_path / out)
        args[args.index("--trials-csv") + 1] = str(tmp_path / f"{out}.csv")
        return [sys.executable, "-m", "refrig", *args]

    first = subprocess.Popen(command("a.toml"), cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        journal = tmp_path / "cc.journal"
        deadline = time.monotonic() + 120
        while not (journal.exists() and journal.stat().st_size) and first.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        second = subprocess.run(command("b.toml"), cwd=tmp_path, env=env, capture_output=True,
                                text=True, timeout=120, check=False)
        assert first.poll() is None, "the first search ended before the second started"
        _, err = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert second.returncode == 2, second.stderr
    assert second.stderr.strip().splitlines() == [(
        f"refrig tune: error: --storage {journal}: another search is using this study (lock "
        f"{journal}.search-lock held by process {first.pid}); wait for it to end or use "
        "another --storage")]
    assert first.returncode == 0, err
    assert not (tmp_path / "b.toml").exists()
    assert len(pd.read_csv(tmp_path / "a.toml.csv")) == 4
    assert not (tmp_path / "cc.journal.search-lock").exists()


TRIALS = TESTS.parent / "data" / "results" / "tuning" / "rmpc-sci_trials.csv"
TUNED = TESTS.parent / "data" / "results" / "tuning" / "rmpc-sci_best.toml"
GUIDELINE = TESTS.parent / "data" / "results" / "tuning" / "guideline_best.toml"


@pytest.mark.parametrize("command, case, expected", [
    ("tune-front", "unknown plant", "--plant nope:X: cannot import module 'nope'"),
    ("tune-front", "missing scenario", "no such scenario file"),
    ("tune-front", "Ts_s = 0.5", "reference run c1 on"),
    ("tune-validate", "unknown plant", "--plant nope:X: cannot import module 'nope'"),
])
def test_tune_front_and_validate_refuse_bad_inputs_in_one_line(command, case, expected,
                                                               tmp_path, capsys):
    # before: "internal error: RuntimeError: reference run c1 ..." with its traceback
    scenario, plant = SCENARIO, FAKE_PLANT
    if case == "unknown plant":
        plant = "nope:X"
    elif case == "missing scenario":
        scenario = str(tmp_path / "nope.toml")
    else:
        scenario = str(tmp_path / "half.toml")
        Path(scenario).write_text(Path(SCENARIO).read_text().replace("Ts_s = 1.0", "Ts_s = 0.5"))
    out = tmp_path / "out.csv"
    if command == "tune-front":
        args = ["tune-front", "--trials-csv", str(TRIALS), "--max-J", "0.8773", "--scenario",
                scenario, "--plant", plant]
    else:
        args = ["tune-validate", "--tuned", str(TUNED), "--guideline", str(GUIDELINE),
                "--plant", plant]
    assert main([*args, "--workers", "1", "--cache-dir", str(tmp_path / "cache"),
                 "--out", str(out)]) == 2
    line = _error(capsys)
    assert line.startswith(f"refrig {command}: error: ") and expected in line
    assert "internal error" not in line and not out.exists()


def test_a_journal_lock_left_by_a_killed_search_does_not_delay_the_resume(tmp_path):
    # Optuna's journal lock (a symbolic link) as kill -9 during an append leaves it: Optuna would
    # wait its 30-s grace period before its first append; the search holding the study removes it
    assert main(_tune(tmp_path, trials=1)) == 0
    stale = tmp_path / "s.journal.lock"
    stale.symlink_to(tmp_path / "s.journal")
    t0 = time.monotonic()
    assert main(_tune(tmp_path, trials=2)) == 0
    assert time.monotonic() - t0 < 25.0  # less than the grace period it would have waited
    assert not stale.is_symlink()
    assert len(pd.read_csv(tmp_path / "t.csv")) == 2
