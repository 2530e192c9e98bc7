"""Measurement noise in the benchmark (refrig.benchmark.noise), on the fake plant of tests/fakes.py.

Named levels and their sensor budget, the parsing of ``--noise`` and ``--noise-seeds``, common
random numbers, the noise floor of the measured-output IAE against its closed form, and the
multi-seed summary.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest
from fakes import FakeC1, FakeC1Tight, FakeFOPDTPlant
from scipy.stats import norm

from refrig.benchmark.indices import raw_indices, relative_table
from refrig.benchmark.noise import (
    DTSAT_DP_K_PA,
    NOISE_LEVELS,
    NoiseBenchmark,
    noise_benchmark_from_records,
    noise_seeds,
    parse_noise,
    run_noise_seeds,
    summarize_seeds,
    superheat_sigma_K,
)
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import Scenario, load_scenario
from refrig.cli.main import main
from refrig.control.open_loop import OpenLoop

FAKE = ["--plant", "fakes:FakeFOPDTPlant"]
INITIAL = dict(load_scenario("pid2018").initial)
SHORT = load_scenario("pid2018").head(250.0)  # one r1 step and its ITAE window


def _flat(duration_s: float) -> Scenario:
    """No events: the fake plant stays at its steady state, which meets the references."""
    return Scenario(name="flat", duration_s=duration_s, Ts_s=1.0, initial=INITIAL)


def _make(name, **params):
    return {"tight": FakeC1Tight, "c1": FakeC1, "open": OpenLoop}[name](**params)


def _fake_plant():
    return FakeFOPDTPlant()


# --- levels and parsing ----------------------------------------------------------------------


def test_named_levels_parse_and_keep_the_numeric_form():
    assert parse_noise("sensor") == [0.05, 0.1]
    assert parse_noise("sensor-4x") == pytest.approx([0.2, 0.4])
    assert parse_noise("0.02") == 0.02  # one number for both outputs, as before
    assert parse_noise("0.05,0.2") == [0.05, 0.2]


@pytest.mark.parametrize("text, fragment", [
    ("sensr", "expected SIGMA or SIGMA1,SIGMA2 (numbers) or a level name (sensor, sensor-4x)"),
    ("0.1,0.2,0.3", "allowed range [0, 10] (°C, K), or a level name (sensor, sensor-4x)"),
    ("-0.1", "allowed range [0, 10]"),
    ("nan", "allowed range [0, 10]"),
])
def test_bad_noise_names_the_field_and_the_allowed_values(text, fragment):
    with pytest.raises(ValueError) as err:
        parse_noise(text)
    msg = str(err.value)
    assert msg.startswith(f"--noise {text!r}:") and fragment in msg and "\n" not in msg


@pytest.mark.parametrize("n", [0, -3, 1001, 2.5, True])
def test_bad_noise_seeds(n):
    with pytest.raises(ValueError, match=r"--noise-seeds = .* outside the allowed range \[1, 1000\]"):
        noise_seeds(n)


def test_noise_seeds_are_one_to_n():
    assert noise_seeds(5) == [1, 2, 3, 4, 5]


def test_superheat_budget_gives_the_level_and_its_slope_is_r404a():
    # The σ of TSH is the quadrature sum of the saturation temperature's and the surface
    # sensor's; the level is that sum rounded to 0.01 K.
    assert NOISE_LEVELS["sensor"].sigma[1] == pytest.approx(superheat_sigma_K(), abs=0.005)
    # dT_sat/dp is R404A's at the evaporating pressure of the operating point (from the plant),
    # to 2 %: the stated 14.2 K/bar has three digits, and 2 % of σ(T_sat) is 0.0014 K.
    CP = pytest.importorskip("CoolProp.CoolProp")
    from refrig.plant.model import PlantSimulator
    from refrig.plant.signals import D0, U0

    plant = PlantSimulator()
    plant.reset(U0, D0)
    p = plant.cycle_variables()["P_evap_Pa"]
    dp = 0.005 * p
    slope = (CP.PropsSI("T", "P", p + dp, "Q", 1, "R404A")
             - CP.PropsSI("T", "P", p - dp, "Q", 1, "R404A")) / (2 * dp)
    assert slope == pytest.approx(DTSAT_DP_K_PA, rel=0.02)


# --- common random numbers and determinism ---------------------------------------------------


def test_common_random_numbers_across_controllers():
    a = run_closed_loop(FakeC1(), SHORT, plant=FakeFOPDTPlant(), noise_std=[0.05, 0.1], seed=11)
    b = run_closed_loop(FakeC1Tight(), SHORT, plant=FakeFOPDTPlant(), noise_std=[0.05, 0.1],
                        seed=11)
    # different controllers, different true outputs ...
    assert not np.allclose(a.data["y1_true"], b.data["y1_true"])
    # ... the same noise sequence, sample by sample (exactly: y = y_true + n in floating point,
    # so y - y_true is n up to one rounding of y)
    for i in (1, 2):
        na = a.data[f"y{i}"] - a.data[f"y{i}_true"]
        nb = b.data[f"y{i}"] - b.data[f"y{i}_true"]
        np.testing.assert_allclose(na, nb, rtol=0, atol=1e-12)
        assert na.abs().max() > 0
    c = run_closed_loop(FakeC1(), SHORT, plant=FakeFOPDTPlant(), noise_std=[0.05, 0.1], seed=12)
    assert not np.allclose(a.data["y1"] - a.data["y1_true"], c.data["y1"] - c.data["y1_true"])


def test_run_noise_seeds_is_deterministic_and_uses_the_same_noise_per_seed():
    kw = {"make": _make, "plant_factory": _fake_plant}
    first = run_noise_seeds("tight", ["c1"], SHORT, (0.05, 0.1), [1, 2], **kw)
    again = run_noise_seeds("tight", ["c1"], SHORT, (0.05, 0.1), [1, 2], **kw)
    pd.testing.assert_frame_equal(first.per_seed, again.per_seed)
    pd.testing.assert_frame_equal(first.raw, again.raw)
    assert first.meta[("tight", 1)]["seed"] == 1 and first.meta[("c1", 2)]["seed"] == 2
    # seeds 1 and 2 differ
    j = first.per_seed.query("outputs == 'true' and index == 'J'")["value"].to_numpy()
    assert j[0] != j[1]


# --- indices on the true and on the measured outputs -----------------------------------------


def test_true_and_measured_indices_agree_without_noise():
    run = run_closed_loop(FakeC1Tight(), SHORT, plant=FakeFOPDTPlant()).data
    ref = run_closed_loop(FakeC1(), SHORT, plant=FakeFOPDTPlant()).data
    assert raw_indices(run, SHORT, "true") == raw_indices(run, SHORT, "measured")
    pd.testing.assert_frame_equal(relative_table(run, {"c1": ref}, SHORT, "true"),
                                  relative_table(run, {"c1": ref}, SHORT))
    clean = run_noise_seeds("tight", ["c1"], SHORT, None, [1, 2], make=_make,
                            plant_factory=_fake_plant)
    assert clean.seeds == (None,)
    s = clean.summary()
    np.testing.assert_array_equal(s.loc[("c1", "true"), "mean"], s.loc[("c1", "measured"), "mean"])


def test_outputs_must_be_a_known_kind():
    run = run_closed_loop(OpenLoop(), SHORT, plant=FakeFOPDTPlant()).data
    with pytest.raises(ValueError, match=r"outputs = 'noisy': expected one of 'measured', 'true'"):
        raw_indices(run, SHORT, "noisy")


@pytest.mark.parametrize("offset_over_sigma", [0.0, 1.0])
def test_noise_floor_of_the_measured_iae_matches_its_closed_form(offset_over_sigma):
    # Open loop on the fake plant at its steady state: the true error is a constant c (0, or
    # the plant shifted by c = σ), the measured one c + n with n ~ N(0, σ²) white. Then
    #   E[IAE_measured - IAE_true] / T = E|c + n| - |c| = 2σ φ(c/σ) - 2|c| Φ(-|c|/σ),
    # σ sqrt(2/π) = 0.798 σ at c = 0 and 0.167 σ at c = σ: a floor that ignores the error when
    # the error is small against σ, and shrinks as the error grows.
    sigma = np.array([0.05, 0.1])
    c = offset_over_sigma * sigma
    flat = _flat(3999.0)  # 4000 samples

    class Shifted(FakeFOPDTPlant):
        def _y(self):
            return super()._y() + c

    run = run_closed_loop(OpenLoop(), flat, plant=Shifted(), noise_std=sigma, seed=5).data
    meas, true = raw_indices(run, flat, "measured"), raw_indices(run, flat, "true")
    T = flat.n_steps + 1  # samples x Ts (1 s)
    for i, s in zip((1, 2), sigma, strict=True):
        a = c[i - 1] / s
        floor = s * (2 * norm.pdf(a) - 2 * abs(a) * norm.cdf(-abs(a))) * T
        assert true[f"IAE{i}"] == pytest.approx(abs(c[i - 1]) * T, rel=1e-9)
        # E|c+n| has a standard deviation of at most σ per sample, so the sum over 4000
        # independent samples is within 5 σ sqrt(4000) of its mean except with probability
        # below 1e-6; relative to the floor that is at most 15 % (c = σ) and 3 % (c = 0).
        tol = 5 * s * math.sqrt(T)
        assert meas[f"IAE{i}"] - true[f"IAE{i}"] == pytest.approx(floor, abs=tol)
    if offset_over_sigma == 0.0:  # the pure floor is σ sqrt(2/π) T
        assert meas["IAE1"] / (0.05 * math.sqrt(2 / math.pi) * T) == pytest.approx(1, abs=0.04)


# --- the multi-seed summary ------------------------------------------------------------------


def test_summary_over_seeds_is_computed_right():
    # Three seeds of hand-made records whose IAE1 ratio is 1, 2, 3 (the test run's error is k
    # times the reference's); every other entry is 1 (same records otherwise).
    n = SHORT.n_steps + 1
    base = pd.DataFrame({"t": SHORT.t, "r1": np.zeros(n), "r2": np.zeros(n),
                         "y1": np.full(n, -1.0), "y2": np.full(n, -1.0),
                         "y1_true": np.full(n, -1.0), "y2_true": np.full(n, -1.0),
                         "u1": np.linspace(0, 1, n), "u2": np.linspace(0, 2, n)})
    records = {}
    for k in (1, 2, 3):
        records[("ref", k)] = base
        test = base.copy()
        test["y1_true"] = -float(k)  # the true error of y1 is k: RIAE1, RITAE1 = k on true
        records[("test", k)] = test
    res = noise_benchmark_from_records(records, "test", ["ref"], SHORT, [1, 2, 3],
                                       noise_std=(0.05, 0.1))
    s = res.summary()
    row = s.loc[("ref", "true", "RIAE1")]
    assert (row["mean"], row["std"], row["min"], row["max"], row["n"]) == (2.0, 1.0, 1.0, 3.0, 3)
    # J per seed = (w_IAE k + w_ITAE k + the other six weights) / sum w
    w = {"IAE": 1.0, "ITAE": 0.75}
    total = 2 * 1.0 + 1 * 0.75 + 2 * 0.25  # RIAE1, RIAE2, RITAE1, RIAVU1, RIAVU2 on SHORT
    j = [(w["IAE"] * k + w["ITAE"] * k + (total - w["IAE"] - w["ITAE"])) / total
         for k in (1, 2, 3)]
    assert s.loc[("ref", "true", "J"), "mean"] == pytest.approx(np.mean(j), rel=1e-12)
    assert s.loc[("ref", "true", "J"), "std"] == pytest.approx(np.std(j, ddof=1), rel=1e-12)
    assert s.loc[("ref", "true", "J"), "max"] == pytest.approx(max(j), rel=1e-12)
    # the measured records have no difference: every measured ratio is exactly 1
    assert (s.loc[("ref", "measured"), ["mean", "min", "max"]] == 1.0).all(axis=None)
    assert res.headline("ref")["RIAE1"] == 2.0
    with pytest.raises(ValueError, match="records lack the runs"):
        noise_benchmark_from_records({("test", 1): base}, "test", ["ref"], SHORT, [1])


def test_one_seed_has_no_spread():
    per_seed = pd.DataFrame({"seed": [1], "reference": ["c2"], "outputs": ["true"],
                             "index": ["J"], "value": [0.7]})
    s = summarize_seeds(per_seed)
    assert s.loc[("c2", "true", "J"), "mean"] == 0.7 and np.isnan(s.loc[("c2", "true", "J"), "std"])


# --- the command line ------------------------------------------------------------------------


def _fake_benchmark(folder, capsys, *noise_args) -> tuple[str, dict]:
    """FakeC1Tight against FakeC1 on the short scenario: the printed text and the JSON."""
    out = folder / "r.json"
    code = main(["benchmark", "--controller", "fakes:FakeC1Tight", "--against", "fakes:FakeC1",
                 *FAKE, "--scenario", str(_short_file(folder)), *noise_args, "--json", str(out)])
    assert code == 0
    return capsys.readouterr().out, json.loads(out.read_text())


def test_benchmark_over_noise_seeds_prints_and_writes_both_outputs(tmp_path, capsys):
    text, report = _fake_benchmark(tmp_path, capsys, "--noise", "sensor", "--noise-seeds", "3")
    assert "σ = (0.05 °C, 0.1 K) ('sensor'), seeds 1..3" in text
    assert "true outputs" in text and "measured outputs" in text
    nz = report["noise"]
    assert nz["seeds"] == [1, 2, 3] and nz["headline_outputs"] == "true"
    assert "relative" not in report and len(report["runs"]["fakes:FakeC1"]) == 3
    # the summary is that of the per-seed values, which are the package's
    sc = load_scenario(_short_file(tmp_path))
    again = run_noise_seeds("tight", ["c1"], sc, (0.05, 0.1), [1, 2, 3], make=_make,
                            plant_factory=_fake_plant)
    for outputs in ("true", "measured"):
        j = nz["per_seed"]["fakes:FakeC1"][outputs]["J"]
        ours = again.per_seed.query(f"outputs == '{outputs}' and index == 'J'")["value"]
        np.testing.assert_allclose(j, ours, rtol=1e-12)
        summary = nz["summary"]["fakes:FakeC1"][outputs]["J"]
        assert summary["mean"] == pytest.approx(np.mean(j), rel=1e-12)
        assert summary["min"] == min(j) and summary["max"] == max(j) and summary["n"] == 3
    assert isinstance(again, NoiseBenchmark)


def _short_file(folder):
    path = folder / "short.toml"
    if not path.exists():
        from refrig.benchmark.scenario import write_scenario

        write_scenario(SHORT, path)
    return path


@pytest.mark.parametrize("argv, message", [
    (["--noise", "sensor"], "--noise needs --seed S or --noise-seeds N"),
    (["--noise-seeds", "3"], "--noise-seeds is given without --noise"),
    (["--noise", "sensor", "--seed", "1", "--noise-seeds", "3"], "exclude each other"),
    (["--noise", "sensor", "--noise-seeds", "0"], "--noise-seeds = 0 is outside the allowed range"),
    (["--noise", "loud", "--noise-seeds", "2"], "or a level name (sensor, sensor-4x)"),
    (["--noise", "sensor", "--noise-seeds", "2", "--csv-dir", "."], "use it with --seed S"),
])
def test_benchmark_noise_errors_are_one_line(argv, message, tmp_path, capsys):
    code = main(["benchmark", "--controller", "open-loop", "--against", "open-loop", *FAKE,
                 "--json", str(tmp_path / "x.json"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_one_seed_benchmark_keeps_its_plain_keys_and_adds_the_noise_section(tmp_path, capsys):
    text, report = _fake_benchmark(tmp_path, capsys, "--noise", "0.05,0.1", "--seed", "4")
    assert "seed 4, the same noise for every controller" in text and "measured" in text
    nz = report["noise"]
    assert nz["seeds"] == [4] and nz["level"] is None and report["seed"] == 4
    # the plain entries (measured outputs, as without noise) are the noise section's measured
    for key, value in report["relative"]["fakes:FakeC1"].items():
        assert nz["per_seed"]["fakes:FakeC1"]["measured"][key] == [value]
    # and the true-output entries differ from them (the noise floor)
    assert (nz["per_seed"]["fakes:FakeC1"]["true"]["RIAE1"]
            != nz["per_seed"]["fakes:FakeC1"]["measured"]["RIAE1"])


def test_run_noise_seeds_needs_a_seed_under_noise():
    with pytest.raises(ValueError, match="seeds: expected at least one noise seed"):
        run_noise_seeds("tight", ["c1"], SHORT, (0.05, 0.1), [], make=_make,
                        plant_factory=_fake_plant)
