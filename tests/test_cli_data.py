"""``refrig data``: the generated files of data/ are what their commands write."""

from __future__ import annotations

import pytest

from refrig.benchmark.scenario import (
    VALIDATION_SEEDS,
    write_training_set,
    write_validation_set,
)
from refrig.cli.main import main
from refrig.paths import TRAINING_SCENARIOS_DIR, VALIDATION_SCENARIOS_DIR


def test_an_action_is_required(capsys):
    assert main(["data"]) == 2
    assert ("properties, baselines, model, scenarios, variants, beyond, noise"
            in capsys.readouterr().err)


def test_training_and_validation_scenarios_regenerate_byte_identical(tmp_path):
    # the first and the last seed of each set (all of them take about 90 s: `make data`)
    train = write_training_set(tmp_path, seeds=(2001, 2012))
    val = write_validation_set(tmp_path, seeds=(VALIDATION_SEEDS[0], VALIDATION_SEEDS[-1]))
    for path in train:
        assert path.read_bytes() == (TRAINING_SCENARIOS_DIR / path.name).read_bytes(), path.name
    for path in val:
        assert path.read_bytes() == (VALIDATION_SCENARIOS_DIR / path.name).read_bytes(), path.name


def test_training_set_refuses_a_missing_folder(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        write_training_set(tmp_path / "no", seeds=(2001,))


def test_data_model_takes_the_options_of_identify(capsys):
    assert main(["data", "model", "--av-step", "50"]) == 2
    assert "--av-step" in capsys.readouterr().err


def test_baselines_regenerate_byte_identical(tmp_path):
    """What `refrig data baselines` writes (the plant's step tests, SIMC): the committed files."""
    from refrig.benchmark.baselines import freeze_baselines
    from refrig.paths import BASELINES_DIR

    freeze_baselines(folder=tmp_path)
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(p.name for p in BASELINES_DIR.iterdir())
    for name in written:
        assert (tmp_path / name).read_bytes() == (BASELINES_DIR / name).read_bytes(), name
