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


#: Relative tolerance of the baselines made with other versions of the numerical libraries than
#: the pins that wrote the committed files: they move the plant's steady state and the step
#: tests' fits in the 8th digit (at worst 1.2e-7 relative, numpy 2.5.5, scipy 1.18.1 and
#: CoolProp 8.1.0 on Python 3.13); 1e-6 keeps two digits of margin and still fails on any change
#: of the plant, the step tests or the tuning rule, which move these numbers by 1e-3 or more.
OTHER_LIBRARIES_RTOL = 1e-6


def _numbers_close(got, want, where: str) -> None:
    """The same structure, equal strings and booleans, numbers within OTHER_LIBRARIES_RTOL."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), where
        for k in want:
            _numbers_close(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _numbers_close(g, w, f"{where}[{i}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=OTHER_LIBRARIES_RTOL, abs=1e-12), where
    else:
        assert got == want, where


def test_baselines_regenerate_byte_identical(tmp_path):
    """What `refrig data baselines` writes (the plant's step tests, SIMC): the committed files,
    byte for byte in the pinned environment that wrote them; with other library versions
    (a newer Python, unpinned), the same file with every number within OTHER_LIBRARIES_RTOL."""
    import io
    import sys
    import tomllib

    import pandas as pd

    from refrig.benchmark.baselines import freeze_baselines
    from refrig.paths import BASELINES_DIR
    from refrig.report.reproducibility import pinned_packages

    freeze_baselines(folder=tmp_path)
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(p.name for p in BASELINES_DIR.iterdir())
    pinned = sys.version_info[:2] == (3, 11) and bool(pinned_packages()["matches"].all())
    for name in written:
        got, want = (tmp_path / name).read_bytes(), (BASELINES_DIR / name).read_bytes()
        if pinned:
            assert got == want, name
        elif name.endswith(".toml"):
            _numbers_close(tomllib.loads(got.decode()), tomllib.loads(want.decode()), name)
        else:  # the step tests' records
            pd.testing.assert_frame_equal(pd.read_csv(io.BytesIO(got)),
                                          pd.read_csv(io.BytesIO(want)), check_exact=False,
                                          rtol=OTHER_LIBRARIES_RTOL, atol=1e-12)
