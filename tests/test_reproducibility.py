"""Tests of refrig.report.reproducibility."""

import pytest

from refrig.report.reproducibility import chapter_wall_times, machine, pinned_packages


def test_pinned_packages_match_this_environment(tmp_path):
    req = tmp_path / "r.txt"
    req.write_text("# comment\nnumpy==0.0.1\nnot-a-real-package-xyz==1.0\n\n")
    df = pinned_packages(req)
    assert list(df.index) == ["numpy", "not-a-real-package-xyz"]
    assert not df.loc["numpy", "matches"]
    assert df.loc["not-a-real-package-xyz", "installed"] == "not installed"


@pytest.mark.book_environment
def test_the_projects_pins_are_installed():
    # the test environment is built from environment/requirements.txt
    df = pinned_packages()
    assert df["matches"].all(), df[~df["matches"]]


def test_machine_reports_python():
    info = machine()
    assert info["python"].startswith("3.")
    assert int(info["logical cores"]) >= 1


def test_no_cache_gives_an_empty_table(tmp_path):
    df = chapter_wall_times(tmp_path)
    assert df.empty and list(df.columns) == ["executed at (UTC)", "wall time (s)"]
