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
    with data_path("input", "published", "known_facts.toml").open("rb") as f:
        facts = tomllib.load(f)
    assert set(facts) >= {"operating_point", "input_limits", "paper_controller", "other_results"}
    assert "table2" not in facts  # Table 2 is stored once, in dehghan2018_table2.csv


def test_missing_data_names_the_path():
    with pytest.raises(FileNotFoundError, match="no-such-file.csv"):
        data_path("no-such-file.csv")


def test_named_data_paths_exist_under_data():
    from refrig import paths

    for name in ("SCENARIOS_DIR", "BASELINES_DIR", "PUBLISHED_DIR", "PLANT_PARAMETERS_FILE",
                 "IDENTIFIED_MODEL_FILE", "VALIDATION_SCENARIOS_DIR", "TRAINING_SCENARIOS_DIR",
                 "TUNING_RESULTS_DIR", "BEYOND_RESULTS_DIR", "PEERS_FILE", "MODELS_DIR",
                 "PLANT_DIR", "GENERATED_SCENARIOS_DIR", "PROPERTY_SAMPLES_FILE"):
        path = getattr(paths, name)
        assert path.is_relative_to(DATA_DIR) and paths.existing(path) == path, name


def test_each_data_place_is_in_the_folder_of_its_kind():
    from refrig import paths

    kinds = {paths.INPUT_DIR: ("SCENARIOS_DIR", "PUBLISHED_DIR", "PLANT_DIR"),
             paths.GENERATED_DIR: ("BASELINES_DIR", "MODELS_DIR", "VALIDATION_SCENARIOS_DIR",
                                   "TRAINING_SCENARIOS_DIR", "PROPERTY_SAMPLES_FILE"),
             paths.RESULTS_DIR: ("TUNING_RESULTS_DIR", "BEYOND_RESULTS_DIR", "PEERS_FILE")}
    for folder, names in kinds.items():
        for name in names:
            assert getattr(paths, name).is_relative_to(folder), name
    # the run cache's key covers the inputs a run reads, the validation set among them
    assert paths.VALIDATION_SCENARIOS_DIR in paths.RUN_INPUT_DIRS
    assert {paths.PLANT_DIR, paths.PROPERTIES_DIR, paths.BASELINES_DIR, paths.MODELS_DIR,
            paths.SCENARIOS_DIR} <= set(paths.RUN_INPUT_DIRS)


def test_data_readme_names_every_file_and_folder():
    """data/README.md is the index of data/: every entry two levels down is in it."""
    text = (DATA_DIR / "README.md").read_text()
    for kind in sorted(p for p in DATA_DIR.iterdir() if p.is_dir()):
        for entry in sorted(kind.iterdir()):
            assert f"{entry.relative_to(DATA_DIR).as_posix()}" in text, entry


@pytest.fixture
def installed(monkeypatch):
    """refrig.paths as in an installed package (its data read-only), on this checkout's data."""
    from refrig import paths

    monkeypatch.setattr(paths, "SOURCE_CHECKOUT", False)
    return paths


@pytest.mark.parametrize(("argv", "words"), [
    (["data", "baselines"], "refrig data: error: refrig data baselines writes into data/"),
    (["identify"], "refrig identify: error: --out "),
    (["calibrate"], "refrig calibrate: error: --out "),
])
def test_an_installed_package_refuses_to_write_its_data_in_one_line(installed, argv, words,
                                                                    capsys):
    from refrig.cli.main import main

    before = {p: p.stat().st_mtime_ns for p in DATA_DIR.rglob("*") if p.is_file()}
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(words) and "needs a source checkout" in err and "\n" not in err, err
    assert {p: p.stat().st_mtime_ns for p in DATA_DIR.rglob("*") if p.is_file()} == before


def test_the_write_check_is_only_for_the_installed_data(installed, tmp_path):
    installed.check_writable(tmp_path / "x.csv", "--out")  # anywhere else: fine
    with pytest.raises(installed.InstalledDataError, match="--out .*parameters.toml: is in the "
                       "data installed with refrig"):
        installed.check_writable(installed.PLANT_PARAMETERS_FILE, "--out")
    with pytest.raises(installed.InstalledDataError, match="needs a source checkout"):
        installed.require_source_checkout("refrig data model")


def test_a_source_checkout_writes_its_data():
    from refrig import paths

    assert paths.SOURCE_CHECKOUT
    paths.check_writable(paths.PLANT_PARAMETERS_FILE, "--out")  # no error
    paths.require_source_checkout("refrig data model")
