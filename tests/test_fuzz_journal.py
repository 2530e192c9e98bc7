"""Property-based tests of a study's journal file: cut short, garbled, or random bytes.

Journals are generated as Optuna writes them (one JSON object per line), then damaged: the
last line cut at any byte (what kill -9 during an append leaves), a line garbled, bytes that
are not UTF-8 or NUL bytes added. :func:`refrig.tuning.storage_files.check_storage_file` must
either accept the file (repairing a cut last line: the file is then its complete lines, every
one a record) or refuse it with one line naming the file, leaving it unchanged; nothing else
(no other exception, no other change). A real Optuna journal cut in its last line is resumed:
the study loads with the trials of the complete records, takes a new trial and reads back.

Determinism as in :mod:`test_fuzz`: ``derandomize=True``, no example database, fixed counts
(multiplied by ``REFRIG_FUZZ_EXAMPLES``).
"""

from __future__ import annotations

import json
import os
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from refrig.errors import RefrigWarning
from refrig.tuning.space import SearchError
from refrig.tuning.storage_files import check_storage_file

optuna = pytest.importorskip("optuna")

#: Examples per test; ``REFRIG_FUZZ_EXAMPLES`` multiplies them.
EXAMPLES = {"journal": 150, "optuna": 25}
_SCALE = max(1, int(os.environ.get("REFRIG_FUZZ_EXAMPLES", "1")))


def _settings(kind: str):
    return settings(max_examples=EXAMPLES[kind] * _SCALE, derandomize=True, database=None,
                    deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                          HealthCheck.function_scoped_fixture])


_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                                max_size=3),
    max_leaves=6)
_records = st.dictionaries(st.sampled_from(["op_code", "worker_id", "study_id", "trial_id",
                                            "value", "key", "name"]), _values, min_size=1,
                           max_size=5)


@st.composite
def journals(draw) -> tuple[bytes, str]:
    """``(bytes, damage)``: a journal of JSON records, damaged one way (or not at all)."""
    lines = [json.dumps(r, separators=(",", ":")).encode() + b"\n"
             for r in draw(st.lists(_records, min_size=1, max_size=6))]
    data = b"".join(lines)
    damage = draw(st.sampled_from(["none", "cut", "garble", "bytes", "nul", "append"]))
    if damage == "cut":  # the last line cut at any byte (after its first, before its newline)
        keep = draw(st.integers(1, len(lines[-1]) - 1))
        data = b"".join(lines[:-1]) + lines[-1][:keep]
    elif damage == "garble":  # one line replaced by text that is not a record
        i = draw(st.integers(0, len(lines) - 1))
        bad = draw(st.sampled_from([b"not json", b"[1, 2]", b"42", b'"text"', b"{", b""]))
        data = b"".join(lines[:i]) + bad + b"\n" + b"".join(lines[i + 1:])
    elif damage == "bytes":  # arbitrary bytes after the records
        data += draw(st.binary(min_size=1, max_size=40))
    elif damage == "nul":
        data = draw(st.sampled_from([b"\x00" * draw(st.integers(1, 300)),
                                     data + b"\x00" * draw(st.integers(1, 50))]))
    elif damage == "append":  # a record glued to a cut one, as an append after a kill did
        cut = lines[-1][:max(1, len(lines[-1]) // 2)]
        data = b"".join(lines[:-1]) + cut + lines[0]
    return data, damage


def _records_ok(data: bytes) -> bool:
    return all(isinstance(json.loads(line), dict) for line in data.splitlines())


@_settings("journal")
@given(case=journals())
def test_a_journal_is_accepted_repaired_or_refused_in_one_line(case, tmp_path):
    data, damage = case
    path = tmp_path / "study.journal"
    path.write_bytes(data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            check_storage_file(path)
        except SearchError as exc:
            message = str(exc)
            assert "\n" not in message and message.startswith(f"--storage {path}: ")
            assert path.read_bytes() == data  # a refused file is left as it was
            assert damage not in ("none", "cut")  # an intact or cut journal is never refused
            assert not caught
            return
    after = path.read_bytes()
    assert data.startswith(after) and (after == b"" or after.endswith(b"\n"))
    assert _records_ok(after)
    # one warning line exactly when the file was repaired
    assert [issubclass(w.category, RefrigWarning) for w in caught] == (
        [True] if after != data else [])
    if damage == "none":
        assert after == data
    elif damage == "cut":
        assert after == data[:data.rfind(b"\n") + 1]  # exactly the complete records


@pytest.fixture(scope="module")
def real_journal(tmp_path_factory) -> tuple[bytes, int]:
    """The journal of a real study of 4 trials, and the offset where its last line starts."""
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    path = tmp_path_factory.mktemp("journal") / "real.journal"
    storage = optuna.storages.JournalStorage(JournalFileBackend(str(path)))
    study = optuna.create_study(study_name="s", storage=storage,
                                sampler=optuna.samplers.RandomSampler(seed=1))
    study.optimize(lambda t: t.suggest_float("x", -1.0, 1.0) ** 2, n_trials=4)
    data = path.read_bytes()
    return data, data.rfind(b"\n", 0, len(data) - 1) + 1


@_settings("optuna")
@given(cut=st.integers(1, 10_000))
def test_a_real_journal_cut_in_its_last_line_resumes(cut, real_journal, tmp_path):
    from optuna.storages.journal import JournalFileBackend

    data, last = real_journal
    keep = last + (cut % (len(data) - last))  # a cut somewhere in the last line
    path = tmp_path / "cut.journal"
    path.write_bytes(data[:keep])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_storage_file(path)
    assert [str(w.message) for w in caught if "cut short" in str(w.message)] == (
        [str(caught[0].message)] if keep > last else [])
    assert path.read_bytes() == data[:last]

    def load():
        storage = optuna.storages.JournalStorage(JournalFileBackend(str(path)))
        return optuna.load_study(study_name="s", storage=storage)

    study = load()
    before = len(study.trials)
    study.optimize(lambda t: t.suggest_float("x", -1.0, 1.0) ** 2, n_trials=1)
    assert len(load().trials) == before + 1  # the appended trial reads back
