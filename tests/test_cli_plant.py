"""``refrig steady-state`` and ``refrig step-response``: outputs, files and error handling.

The CLI runs in-process through :func:`refrig.cli.main`, so the plant is built once per test
session (:func:`refrig.plant.default_plant` is cached per process).
"""

import json

import pandas as pd
import pytest

from refrig.cli.main import main
from refrig.cli.plant import format_table, unit_of
from refrig.plant.model import default_plant
from refrig.plant.signals import D0, DISTURBANCES, INPUTS, OUTPUTS, U0, Y0

REQUIRED = [
    "Av_pct", "N_Hz", *DISTURBANCES, "Tsec_evap_out_C", "TSH_K", "P_evap_Pa", "P_cond_Pa",
    "T_evap_sat_C", "T_cond_sat_C", "h_evap_out_J_kg", "h_comp_out_J_kg", "h_cond_out_J_kg",
    "m_dot_ref_kg_s", "Q_evap_W", "W_comp_W", "Q_cond_W", "COP", "L_evap_two_phase_m",
    "L_evap_superheated_m", "L_cond_superheated_m", "L_cond_two_phase_m", "L_cond_subcooled_m",
]


def test_steady_state_json_at_the_nominal_point(tmp_path, capsys):
    out = tmp_path / "ss.json"
    assert main(["steady-state", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(REQUIRED) <= set(data)
    # the calibration's tolerance (the book's plant chapter): each output within 0.01 of the paper's
    assert data["Tsec_evap_out_C"] == pytest.approx(Y0[0], abs=0.01)
    assert data["TSH_K"] == pytest.approx(Y0[1], abs=0.01)
    assert (data["Av_pct"], data["N_Hz"]) == tuple(U0)
    assert data["Tsec_evap_in_C"] == -20.0 and data["msec_cond_kg_s"] == 0.15
    # the model has no losses, so the energy balance closes to round-off
    assert data["Q_evap_W"] + data["W_comp_W"] == pytest.approx(data["Q_cond_W"], rel=1e-6)
    assert data["COP"] == pytest.approx(data["Q_evap_W"] / data["W_comp_W"], rel=1e-12)
    assert data["L_evap_two_phase_m"] + data["L_evap_superheated_m"] == pytest.approx(
        default_plant().params.evap_length_m)
    printed = capsys.readouterr().out
    assert "Tsec_evap_out_C" in printed and "°C" in printed and "kg/s" in printed


def test_steady_state_other_inputs_move_the_outputs(tmp_path):
    out = tmp_path / "ss.json"
    assert main(["steady-state", "--av", "55", "--n", "40", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert (data["Av_pct"], data["N_Hz"]) == (55.0, 40.0)
    # a wider valve lowers the superheat (the linearization's sign, tested in test_plant)
    assert data["TSH_K"] < Y0[1] - 0.5


@pytest.mark.parametrize("args, words", [
    (["--av", "5"], ["--av", "[10, 100] %"]),
    (["--av", "100.5"], ["--av", "[10, 100] %"]),
    (["--n", "29"], ["--n", "[30, 50] Hz"]),
    (["--n", "nan"], ["--n", "[30, 50] Hz"]),
    (["--av", "inf"], ["--av", "[10, 100] %"]),
])
def test_steady_state_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "ss.json"
    assert main(["steady-state", *args, "--json", str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert list(tmp_path.iterdir()) == []


def test_steady_state_unwritable_json_exits_2(tmp_path, capsys):
    out = tmp_path / "missing" / "ss.json"
    assert main(["steady-state", "--json", str(out)]) == 2
    assert "--json" in capsys.readouterr().err
    assert not out.parent.exists()


def test_step_response_csv_columns_and_length(tmp_path):
    out = tmp_path / "step.csv"
    assert main(["step-response", "--input", "av", "--step", "2", "--duration", "60",
                 "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert len(df) == 61  # samples t = 0 .. 60 s
    assert df["t"].iloc[0] == 0.0 and df["t"].iloc[-1] == 60.0
    for name in ("t", *INPUTS, *DISTURBANCES, *OUTPUTS, "P_evap_Pa", "Q_cond_W",
                 "COP", "L_cond_subcooled_m"):
        assert name in df.columns, name
    assert set(default_plant().cycle_names) <= set(df.columns)
    # the step is at t = 10 s: before it the nominal inputs and outputs, after it the new opening
    assert (df.loc[df["t"] < 10, "Av_pct"] == U0[0]).all()
    assert df.loc[df["t"] >= 10, "Av_pct"].to_numpy() == pytest.approx(U0[0] + 2)
    assert df["TSH_K"].iloc[0] == pytest.approx(Y0[1], abs=0.01)
    assert df["TSH_K"].iloc[-1] < df["TSH_K"].iloc[0]  # opening the valve lowers the superheat


@pytest.mark.parametrize("args, words", [
    (["--input", "n", "--step", "20"], ["--step", "[30, 50] Hz"]),
    (["--input", "av", "--step", "-40"], ["--step", "[10, 100] %"]),
    (["--input", "av", "--step", "nan"], ["--step", "finite"]),
    (["--input", "n", "--step", "1", "--duration", "-5"], ["--duration", "s"]),
    (["--input", "n", "--step", "1", "--duration", "inf"], ["--duration", "s"]),
])
def test_step_response_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "step.csv"
    assert main(["step-response", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert list(tmp_path.iterdir()) == []


def test_step_response_unknown_input_is_a_usage_error(tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["step-response", "--input", "x", "--step", "1", "--out", str(tmp_path / "a.csv")])
    assert exc.value.code == 2


def test_table_units_and_alignment():
    assert unit_of("P_evap_Pa") == "Pa" and unit_of("s_suction_J_kgK") == "J/(kg K)"
    assert unit_of("h_evap_out_J_kg") == "J/kg" and unit_of("m_dot_ref_kg_s") == "kg/s"
    assert unit_of("TSH_K") == "K" and unit_of("COP") == "-" and unit_of("charge_kg") == "kg"
    lines = format_table({"a": 1.0, "long_name_W": 2.5}).splitlines()
    assert len({len(line.rsplit(" ", 1)[0]) for line in lines}) == 1  # value column aligned


def test_calibrate_reproduces_the_frozen_parameters(tmp_path, capsys):
    # the file's calibrated entries are `refrig calibrate`'s output: re-running it on the file
    # gives them again (Newton converges to 1e-10, so 1e-6 relative is far above solver noise),
    # and the written copy differs from the file only in those three values
    from refrig.paths import PLANT_PARAMETERS_FILE
    from refrig.plant.calibration import CALIBRATED
    from refrig.plant.equations import PlantParameters

    out = tmp_path / "parameters.toml"
    assert main(["calibrate", "--out", str(out)]) == 0
    frozen, written = PlantParameters.load(PLANT_PARAMETERS_FILE), PlantParameters.load(out)
    for name in CALIBRATED:
        assert getattr(written, name) == pytest.approx(getattr(frozen, name), rel=1e-6), name
    old, new = PLANT_PARAMETERS_FILE.read_text().splitlines(), out.read_text().splitlines()
    changed = [a.split(" = ")[0] for a, b in zip(old, new, strict=True) if a != b]
    assert set(changed) <= set(CALIBRATED.values())
    assert "wrote" in capsys.readouterr().out


def test_calibrate_rejects_a_missing_file_writing_nothing(tmp_path, capsys):
    out = tmp_path / "p.toml"
    assert main(["calibrate", "--parameters", str(tmp_path / "none.toml"), "--out", str(out)]) == 2
    assert "--parameters" in capsys.readouterr().err and not out.exists()


# --- a variant's plant (--plant-params) -----------------------------------------------------

VARIANT = "data/generated/plants/variant-0001.toml"


def test_steady_state_and_step_response_of_a_variant(tmp_path):
    from refrig.benchmark.mismatch import PlantFile
    from refrig.paths import REPO_ROOT

    variant = str(REPO_ROOT / VARIANT)
    out = tmp_path / "ss.json"
    assert main(["steady-state", "--plant-params", variant, "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    # the variant's own steady state at the nominal inputs and fluxes, as its plant gives it
    ss = PlantFile(variant).plant.steady_state(U0, D0)
    assert data["Tsec_evap_out_C"] == pytest.approx(float(ss.y[0]), abs=1e-9)
    assert data["TSH_K"] == pytest.approx(float(ss.y[1]), abs=1e-9)
    # a variant is another plant: at the same inputs its condensing pressure is not the
    # nominal one (by 3 % for this variant; the nominal point holds P_cond to 1e-10)
    nominal = default_plant().steady_state(U0, D0)
    assert abs(data["P_cond_Pa"] / nominal.cycle["P_cond_Pa"] - 1) > 0.01
    assert data["Q_evap_W"] + data["W_comp_W"] == pytest.approx(data["Q_cond_W"], rel=1e-6)
    csv = tmp_path / "step.csv"
    assert main(["step-response", "--input", "n", "--step", "1", "--duration", "30",
                 "--plant-params", variant, "--out", str(csv)]) == 0
    df = pd.read_csv(csv)
    # it starts from the variant's steady state
    assert df["TSH_K"].iloc[0] == pytest.approx(data["TSH_K"], abs=1e-6)


@pytest.mark.parametrize("command", [["steady-state"],
                                     ["step-response", "--input", "av", "--step", "1"]])
def test_a_missing_plant_file_exits_2_and_writes_nothing(tmp_path, capsys, command):
    out = tmp_path / "out.csv"
    flag = "--json" if command[0] == "steady-state" else "--out"
    assert main([*command, "--plant-params", str(tmp_path / "none.toml"), flag, str(out)]) == 2
    err = capsys.readouterr().err
    assert "--plant-params" in err and "none.toml" in err
    assert not out.exists()
