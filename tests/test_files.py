"""Tests of refrig.files."""

import pytest

from refrig.files import check_writable_file, write_atomic, write_bytes_atomic, write_text_atomic


def test_write_text_atomic_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a.json"
    target.write_text("old")
    write_text_atomic("new\n", target)
    assert target.read_text() == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_check_writable_file_names_the_option(tmp_path):
    assert check_writable_file(tmp_path / "x.csv", "--out") == tmp_path / "x.csv"
    with pytest.raises(ValueError, match="--out .*is a directory"):
        check_writable_file(tmp_path, "--out")
    with pytest.raises(ValueError, match="--json .*does not exist"):
        check_writable_file(tmp_path / "missing" / "x.json", "--json")


def test_write_atomic_failure_keeps_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "a.npz"
    target.write_bytes(b"old")

    def fail(tmp):
        assert tmp.parent == tmp_path and tmp.name.endswith(".npz")
        tmp.write_bytes(b"half")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        write_atomic(target, fail)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]


def test_write_bytes_atomic(tmp_path):
    assert write_bytes_atomic(b"\x00\x01", tmp_path / "b.bin").read_bytes() == b"\x00\x01"
