"""refrig.paths finds the repository's data folder from the installed package."""

from __future__ import annotations

import tomllib

import pytest

from refrig.paths import DATA_DIR, REPO_ROOT, data_path


def test_repo_root_holds_the_project_files():
    assert (REPO_ROOT / "pyproject.toml").is_file()
    assert (REPO_ROOT / "_toc.yml").is_file()
    assert DATA_DIR == REPO_ROOT / "data"
    assert DATA_DIR.is_dir()


def test_known_facts_load():
    with data_path("published", "known_facts.toml").open("rb") as f:
        facts = tomllib.load(f)
    assert set(facts) >= {"operating_point", "input_limits", "paper_controller", "other_results"}
    assert "table2" not in facts  # Table 2 is stored once, in dehghan2018_table2.csv


def test_missing_data_names_the_path():
    with pytest.raises(FileNotFoundError, match="no-such-file.csv"):
        data_path("no-such-file.csv")


def test_named_data_paths_exist_under_data():
    from refrig import paths

    for name in ("SCENARIOS_DIR", "BASELINES_DIR", "PUBLISHED_DIR", "PLANT_PARAMETERS_FILE",
                 "IDENTIFIED_MODEL_FILE"):
        path = getattr(paths, name)
        assert path.is_relative_to(DATA_DIR) and paths.existing(path) == path, name
