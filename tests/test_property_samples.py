"""The R404A fits are made of stored CoolProp values (data/generated/properties), so the plant
is the same whatever CoolProp is installed; the file is what `refrig data properties` writes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import refrig.paths
from refrig.paths import PROPERTY_SAMPLES_FILE
from refrig.plant import properties as props


def _recorded_coolprop() -> str:
    import json

    with np.load(PROPERTY_SAMPLES_FILE) as data:
        return json.loads(str(data["_meta"]))["coolprop"]


@pytest.fixture(scope="module")
def sampled_now():
    """CoolProp's values sampled now (about 5 s), with the CoolProp that made the file."""
    if props.coolprop_version() != _recorded_coolprop():
        pytest.skip(f"CoolProp {props.coolprop_version()} is installed, the samples are of "
                    f"{_recorded_coolprop()} (the pinned one)")
    return props.sample_coolprop()


def test_refrig_data_properties_writes_the_stored_file_byte_for_byte(sampled_now):
    assert props.samples_bytes(sampled_now) == PROPERTY_SAMPLES_FILE.read_bytes()


def test_the_fits_of_the_stored_samples_are_those_of_coolprop_bit_for_bit(sampled_now):
    stored, now = props.fit_samples(props.stored_samples()), props.fit_samples(sampled_now)
    assert set(stored) == set(now) and all(np.array_equal(stored[k], now[k]) for k in now)


def test_another_coolprop_gives_the_same_fits_and_cache_key(monkeypatch):
    key, fits = props.fit_cache_path(), props._build_arrays()
    monkeypatch.setattr(props, "coolprop_version", lambda: "99.0.0")
    monkeypatch.setattr(props, "sample_coolprop", lambda: pytest.fail("CoolProp sampled"))
    assert props.fit_cache_path() == key
    again = props._build_arrays()
    assert all(np.array_equal(fits[k], again[k]) for k in fits)


def test_without_the_file_the_installed_coolprop_is_the_source(monkeypatch, tmp_path):
    monkeypatch.setattr(refrig.paths, "PROPERTY_SAMPLES_FILE", tmp_path / "none.npz")
    assert props.stored_samples() is None
    assert props.samples_source() == f"CoolProp {props.coolprop_version()}"


def test_a_damaged_file_is_one_warning_and_not_used(monkeypatch, tmp_path):
    with np.load(PROPERTY_SAMPLES_FILE) as data:
        content = {k: np.array(data[k]) for k in data.files}  # the metadata and its hash too
    content["vhi_T"][3, 4] += 1e-3  # one value changed: the content no longer matches the hash
    altered = tmp_path / "altered.npz"
    np.savez(altered, **content)
    with pytest.raises(props.CacheDamaged, match="altered"):
        props.read_samples(altered)
    monkeypatch.setattr(refrig.paths, "PROPERTY_SAMPLES_FILE", altered)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert props.stored_samples() is None
    assert len(caught) == 1 and "altered" in str(caught[0].message)
    assert "refrig data properties" in str(caught[0].message)


def test_samples_of_other_settings_are_refused(monkeypatch):
    monkeypatch.setattr(props, "_N_2D", 33)  # the fits' grids changed in the code
    with pytest.raises(props.CacheDamaged, match="other settings"):
        props.read_samples(PROPERTY_SAMPLES_FILE)
