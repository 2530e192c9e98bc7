"""Plant variants: the parameter file's ranges, the seeded sampler, the written file, the start of
a run on a variant (refrig.plant.variants, refrig.benchmark.mismatch) and the CLI around them.

Variant plants are built without compiling (``jit=False``: the same numbers as the compiled
code, and no compile per variant), so that these tests stay quick.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.baselines import make_c1
from refrig.benchmark.mismatch import START_TOLERANCE, PlantFile, UnreachableStart, start_on_plant
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import Scenario, load_scenario, write_scenario
from refrig.cli.main import main
from refrig.paths import PLANT_PARAMETERS_FILE
from refrig.plant.analysis import energy_balance_error
from refrig.plant.equations import VARIATION_MAX, PlantParameters
from refrig.plant.model import Plant, PlantSimulator
from refrig.plant.variants import (
    SEED_RANGE,
    differences,
    parameter_file_text,
    sample_variant,
    write_parameter_file,
)

#: The parameters the plant's mismatch is about; each must have a stated range with a reason.
VARIED = (
    "evap_alpha_two_phase_W_m2K", "evap_alpha_superheated_W_m2K", "evap_alpha_secondary_W_m2K",
    "evap_wall_heat_capacity_J_mK", "cond_alpha_superheated_W_m2K", "cond_alpha_two_phase_W_m2K",
    "cond_alpha_subcooled_W_m2K", "cond_alpha_air_W_m2K", "cond_wall_heat_capacity_J_mK",
    "comp_volumetric_loss", "comp_isentropic_efficiency_max", "valve_flow_coefficient_m2",
    "charge_kg",
)
#: The seed of the variant run in these tests (a reachable one).
SEED = 3


@pytest.fixture(scope="module")
def nominal():
    return PlantParameters.load()


@pytest.fixture(scope="module")
def variant_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("variant") / "plant.toml"
    write_parameter_file(SEED, path)
    return path


@pytest.fixture(scope="module")
def weak_file(tmp_path_factory, nominal):
    """A plant with 70 % of the displacement: it cannot hold pid2018's initial references with
    N <= 50 Hz (the nominal needs 36.45 Hz; the cooling scales with displacement times speed)."""
    path = tmp_path_factory.mktemp("weak") / "weak.toml"
    path.write_text(parameter_file_text(replace(
        nominal, comp_displacement_m3=0.7 * nominal.comp_displacement_m3)))
    return path


@pytest.fixture(scope="module")
def variant_plant(variant_file):
    return Plant(variant_file, jit=False)


def _edit_entry(text: str, key: str, new_fields: str) -> str:
    """The parameter file with the inline table of ``key`` given ``new_fields`` at its end."""
    lines = text.splitlines(keepends=True)
    hits = [i for i, line in enumerate(lines) if line.startswith(f"{key} = {{")]
    assert len(hits) == 1, key
    i = hits[0]
    lines[i] = lines[i].rstrip()[:-1].rstrip() + f", {new_fields} }}\n"
    return "".join(lines)


# --- the ranges in the parameter file -----------------------------------------------------------


def test_every_varied_parameter_states_a_range_and_its_reason(nominal):
    assert set(nominal.variations) == set(VARIED)
    for name, (lo, hi) in nominal.variations.items():
        assert 0 < lo <= 1 <= hi and lo < hi, name
        assert len(nominal.variation_reasons[name]) > 20, name  # a reason, not a placeholder


def test_the_ranges_only_add_fields_to_the_file(tmp_path, nominal):
    # the ranges are fields added at the end of their entries: without them the file reads as
    # before, with the same values (the calibration rewrites a value in place and keeps the rest:
    # tests/test_cli_plant.py runs it on this file)
    import re

    text = PLANT_PARAMETERS_FILE.read_text()
    stripped, n = re.subn(r', variation = \[[^\]]*\], variation_reason = "[^"]*" \}$', " }",
                          text, flags=re.MULTILINE)
    assert n == len(VARIED)
    plain = PlantParameters.load(_write(tmp_path / "plain.toml", stripped))
    assert plain.variations == {} and plain.as_dict() == nominal.as_dict()


@pytest.mark.parametrize(("fields", "message"), [
    ("variation = [0.8, 1.2]", "variation_reason"),
    ('variation_reason = "why"', "variation = None"),
    ('variation = [1.2, 0.8], variation_reason = "why"', "lo <= 1 <= hi"),
    ('variation = [0.9, 0.95], variation_reason = "why"', "lo <= 1 <= hi"),
    ('variation = [0.8], variation_reason = "why"', "[lo, hi]"),
    ('variation = ["0.8", 1.2], variation_reason = "why"', "[lo, hi]"),
    (f'variation = [0.8, {VARIATION_MAX * 2}], variation_reason = "why"', "hi <="),
    ('variation = [0.8, 1.2], variation_reason = ""', "variation_reason"),
    ('varation = [0.8, 1.2]', "unknown fields ['varation']"),
])
def test_a_malformed_range_is_refused_naming_the_field(tmp_path, fields, message):
    text = _edit_entry(PLANT_PARAMETERS_FILE.read_text(), "tube_outer_diameter_m", fields)
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"\[evaporator\] tube_outer_diameter_m") as err:
        PlantParameters.load(path)
    assert message in str(err.value)


def test_a_file_that_is_not_toml_is_refused_naming_it(tmp_path):
    path = _write(tmp_path / "broken.toml", "[evaporator\nlength_m = 6\n")
    with pytest.raises(ValueError, match="broken.toml: not a valid TOML file"):
        PlantParameters.load(path)


def test_the_calibration_keeps_the_ranges(tmp_path):
    # write_calibration rewrites the calibrated values only: the ranges survive it
    from refrig.plant.calibration import write_calibration

    nominal = PlantParameters.load()
    values = {"valve_flow_coefficient_m2": 2.2e-07, "comp_displacement_m3": 2.4e-05,
              "charge_kg": 0.12}
    out = write_calibration(values, PLANT_PARAMETERS_FILE, tmp_path / "p.toml")
    written = PlantParameters.load(out)
    assert written.variations == nominal.variations
    assert written.charge_kg == 0.12 and written.evap_length_m == nominal.evap_length_m


# --- the sampler --------------------------------------------------------------------------------


def test_sampling_is_deterministic_and_inside_the_ranges(nominal):
    for seed in (0, 1, 2, SEED_RANGE[1]):
        a, b = sample_variant(seed, nominal), sample_variant(seed, nominal)
        assert a == b
        for name, value in a.as_dict().items():
            if name in nominal.variations:
                lo, hi = nominal.variations[name]
                assert lo * getattr(nominal, name) <= value <= hi * getattr(nominal, name), name
            else:
                assert value == getattr(nominal, name), name
    assert sample_variant(1, nominal) != sample_variant(2, nominal)


def test_the_factors_are_log_uniform(nominal):
    # over 400 seeds, log(factor) normalized to its range has the mean and variance of a
    # uniform variable on [0, 1] (1/2 and 1/12); 400 draws give a standard error of the mean of
    # 0.014, so 0.05 is more than three of them
    name = "comp_volumetric_loss"
    lo, hi = nominal.variations[name]
    u = np.array([math.log(sample_variant(s, nominal).comp_volumetric_loss / nominal.comp_volumetric_loss
                           / lo) / math.log(hi / lo) for s in range(400)])
    assert abs(u.mean() - 0.5) < 0.05 and abs(u.var() - 1 / 12) < 0.02


@pytest.mark.parametrize("seed", [-1, SEED_RANGE[1] + 1, 1.5, True, "3"])
def test_a_seed_outside_the_range_is_refused(seed):
    with pytest.raises(ValueError, match="seed"):
        sample_variant(seed)


def test_a_file_without_ranges_cannot_be_sampled(nominal):
    with pytest.raises(ValueError, match="no variation ranges"):
        sample_variant(1, replace(nominal, variations={}))


def test_the_written_file_round_trips(variant_file, nominal):
    read = PlantParameters.load(variant_file)
    assert read.as_dict() == sample_variant(SEED, nominal).as_dict()
    text = variant_file.read_text()
    assert f"seed {SEED}" in text and "refrig plant sample" in text
    for name in differences(read, nominal):
        assert f"#   {name}: " in text  # the header names every parameter that differs
    # the writer is exact for any parameter set, the nominal one included
    again = PlantParameters.load(_write(variant_file.parent / "n.toml",
                                        parameter_file_text(nominal)))
    assert again.as_dict() == nominal.as_dict() and again.variations == nominal.variations


def _write(path, text):
    path.write_text(text)
    return path


# --- a run on a variant -------------------------------------------------------------------------


def test_a_variant_starts_from_its_own_steady_state(variant_plant):
    scenario = load_scenario("pid2018")
    started = start_on_plant(variant_plant, scenario)
    assert not np.array_equal(started.u0, scenario.u0)  # the variant needs other inputs
    ss = variant_plant.steady_state(started.u0, started.d0)
    assert np.max(np.abs(ss.y - scenario.r0)) < START_TOLERANCE
    assert ss.residual < 1e-8
    # the model has no losses: at steady state the cycle's energy balance closes to solver
    # precision on the variant as on the nominal plant (tests/test_plant.py)
    assert abs(energy_balance_error(ss.cycle)) < 1e-6
    assert started.events == scenario.events and started.r0.tolist() == scenario.r0.tolist()


def test_the_nominal_plant_keeps_the_scenarios_initial_inputs():
    scenario = load_scenario("pid2018")
    assert start_on_plant(Plant(PLANT_PARAMETERS_FILE), scenario) is scenario


def test_a_variant_run_differs_from_the_nominal_one(variant_plant):
    short = load_scenario("pid2018").head(120.0)
    nominal = run_closed_loop(make_c1(), short)
    variant = run_closed_loop(make_c1(), start_on_plant(variant_plant, short),
                              plant=PlantSimulator(variant_plant))
    # both start on the references; the variant needs other inputs to hold them
    assert np.allclose(variant.data[["y1_true", "y2_true"]].iloc[0], short.r0, atol=1e-6)
    diff = (variant.data["u2"] - nominal.data["u2"]).abs()
    assert diff.min() > 0.1  # N differs by more than 0.1 Hz all along


def test_the_controllers_keep_their_nominal_design_on_a_variant(variant_plant):
    # the MPC keeps the model identified on the nominal plant and C1 its frozen gains: a run on
    # a variant reads them from data/generated and changes nothing there
    from refrig.benchmark.baselines import load_baseline
    from refrig.benchmark.registry import make_controller
    from refrig.control.lti import LinearModel
    from refrig.paths import BASELINES_DIR, IDENTIFIED_MODEL_FILE

    stored = {p: p.read_bytes() for p in [IDENTIFIED_MODEL_FILE, *BASELINES_DIR.iterdir()]}
    short = start_on_plant(variant_plant, load_scenario("pid2018").head(30.0))
    rmpc, c1 = make_controller("rmpc"), make_controller("c1")
    for controller in (rmpc, c1):
        run_closed_loop(controller, short, plant=PlantSimulator(variant_plant))
    identified = LinearModel.load(IDENTIFIED_MODEL_FILE)
    for m in ("A", "B", "C", "D", "u_op", "y_op"):
        assert np.array_equal(getattr(rmpc.model, m), getattr(identified, m)), m
    frozen = load_baseline("c1")
    assert c1.gains == tuple(frozen.gains) and np.array_equal(c1.M, frozen.M)
    assert {p: p.read_bytes() for p in stored} == stored


def test_an_unreachable_variant_is_reported(weak_file):
    # the compressor cannot pull the glycol down to -22.15 °C: the report says by how much
    weak = PlantFile(weak_file, jit=False)
    for _ in range(2):  # the second answer comes from the plant file's memory, the same
        with pytest.raises(UnreachableStart, match="cannot hold the initial references") as err:
            weak.start(load_scenario("pid2018"))
        assert "warmer than r1 = -22.15" in str(err.value)


def test_a_plant_file_remembers_its_starts(variant_file):
    pf = PlantFile(variant_file, jit=False)
    scenario = load_scenario("pid2018")
    first = pf.start(scenario)
    assert pf.start(scenario) == first and len(pf._starts) == 1
    # another schedule from the same initial point starts there too, with its own events
    other = pf.start(scenario.head(100.0))
    assert other.u0.tolist() == first.u0.tolist() and other.events != first.events


# --- the command line ---------------------------------------------------------------------------


def test_plant_sample_writes_the_variant(tmp_path, capsys, nominal):
    out = tmp_path / "plant.toml"
    assert main(["plant", "sample", "--seed", "5", "--out", str(out)]) == 0
    assert PlantParameters.load(out).as_dict() == sample_variant(5, nominal).as_dict()
    assert "seed 5" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "message"), [
    (["--seed", "-1"], "--seed = -1 is outside"),
    (["--seed", "1", "--parameters", "missing.toml"], "--parameters"),
    (["--seed", "1", "--out", str(PLANT_PARAMETERS_FILE)], "is the input file"),
])
def test_plant_sample_errors(tmp_path, capsys, argv, message):
    if "--out" not in argv:
        argv = [*argv, "--out", str(tmp_path / "p.toml")]
    before = PLANT_PARAMETERS_FILE.read_bytes()
    assert main(["plant", "sample", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "p.toml").exists() and PLANT_PARAMETERS_FILE.read_bytes() == before


def test_simulate_on_the_nominal_file_gives_the_nominal_record(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["simulate", "--controller", "c1", "--out", str(a)]) == 0
    assert main(["simulate", "--controller", "c1", "--plant-params", str(PLANT_PARAMETERS_FILE),
                 "--out", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()


def test_an_unreachable_start_exits_3_writing_nothing(tmp_path, capsys):
    # the nominal plant cannot hold -26 °C at the initial disturbances (the same path as a
    # variant that cannot hold the scenario's references)
    data = load_scenario("pid2018").head(60.0).to_mapping()
    data["initial"]["r1"] = -26.0
    scenario = write_scenario(Scenario.from_mapping(data), tmp_path / "cold.toml")
    for command in (["simulate", "--out", str(tmp_path / "x.csv")],
                    ["benchmark", "--json", str(tmp_path / "x.json")]):
        argv = [*command, "--controller", "c1", "--scenario", str(scenario),
                "--plant-params", str(PLANT_PARAMETERS_FILE)]
        if command[0] == "benchmark":
            argv += ["--against", "c2"]
        assert main(argv) == 3
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "unreachable" in err[0] and "r1 = -26" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cold.toml"]


@pytest.mark.parametrize(("extra", "message"), [
    (["--plant-params", "missing.toml"], "--plant-params missing.toml: no such file"),
    (["--plant-params", str(PLANT_PARAMETERS_FILE), "--plant", "tests.fakes:FakeFOPDTPlant"],
     "cannot be combined with --plant"),
])
def test_plant_params_errors(tmp_path, capsys, extra, message):
    out = tmp_path / "x.csv"
    assert main(["simulate", "--controller", "c1", "--out", str(out), *extra]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_simulate_refuses_to_overwrite_the_plant_file(tmp_path, capsys, variant_file):
    before = variant_file.read_bytes()
    assert main(["simulate", "--controller", "c1", "--plant-params", str(variant_file),
                 "--out", str(variant_file)]) == 2
    assert "input file" in capsys.readouterr().err and variant_file.read_bytes() == before


def test_scenario_check_on_a_variant(tmp_path, capsys, weak_file):
    # a plant that needs more compressor speed fails the margin rule where the nominal holds it
    weak = weak_file
    short = write_scenario(load_scenario("pid2018").head(60.0), tmp_path / "short.toml")
    assert main(["scenario", "check", str(short)]) == 0
    capsys.readouterr()
    code = main(["scenario", "check", str(short), "--plant-params", str(weak)])
    out = capsys.readouterr().out
    assert f"plant {weak}" in out
    assert code == 4 and "the margin rule fails" in out  # refrig.cli.scenario.EXIT_RULE_FAILS


def test_a_run_spec_on_a_plant_file(tmp_path, variant_file):
    from refrig.benchmark.sweeps import RunSpec, cache_key

    plain = RunSpec.make("c1")
    spec = RunSpec.make("c1", plant_params=variant_file)
    assert "plant_params" not in plain.to_json() and spec.replace().plant_params == str(variant_file)
    copy = _write(tmp_path / "copy.toml", variant_file.read_text())
    edited = _write(tmp_path / "edited.toml", variant_file.read_text() + "\n# edited\n")
    key = cache_key(RunSpec.make("c1", plant_params=copy), version="v")
    assert key != cache_key(RunSpec.make("c1", plant_params=edited), version="v")
    with pytest.raises(ValueError, match="cannot be combined"):
        RunSpec.make("c1", plant="tests.fakes:FakeFOPDTPlant", plant_params=variant_file)


def test_a_run_spec_on_an_unreachable_plant_fails_as_such(weak_file):
    from refrig.benchmark.sweeps import RunSpec, run_spec

    outcome = run_spec(RunSpec.make("c1", scenario="pid2018", plant_params=weak_file))
    assert not outcome.ok and outcome.cacheable and outcome.unreachable
    assert not run_spec(RunSpec.make("c1", scenario="missing.toml")).unreachable


def test_plant_file_records_its_hash(variant_file):
    import hashlib

    pf = PlantFile(variant_file, jit=False)
    assert pf.describe()["sha256"] == hashlib.sha256(variant_file.read_bytes()).hexdigest()
    assert isinstance(pf.simulator(), PlantSimulator)
    assert pd.notna(pf.plant.params.charge_kg)


# --- the chapter's tables -----------------------------------------------------------------------


def test_the_report_tables(nominal):
    from refrig.report.plant_variants import variant_starts_table, variation_table

    ranges = variation_table()
    assert list(ranges.index) == list(nominal.variations)
    assert ranges.loc["charge_kg", "reason"] == nominal.variation_reasons["charge_kg"]
    short = load_scenario("pid2018").head(100.0)
    starts = variant_starts_table(short, seeds=(SEED,))
    assert list(starts.index) == ["nominal", f"variant {SEED}"] and starts["reachable"].all()
    assert starts.loc["nominal", "Av (%)"] == short.u0[0]  # the nominal keeps the scenario's
    assert starts.loc["nominal", "segments breaking the margin rule"] == 0
