"""The closed-loop runner, on the fake linear plant of tests/fakes.py."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fakes import FakeC1, FakeFOPDTPlant

from refrig.benchmark.indices import raw_indices
from refrig.benchmark.registry import make_controller, register_controller
from refrig.benchmark.runner import COLUMNS, PartialRunError, run_closed_loop, write_csv_atomic
from refrig.benchmark.scenario import load_scenario
from refrig.control.open_loop import OpenLoop
from refrig.control.protocol import ControllerError
from refrig.errors import ValidRegionError
from refrig.plant.signals import DISTURBANCES, U_MAX, U_MIN


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("pid2018")


class Recorder:
    """Returns a fixed, out-of-range input and records what it is given."""

    name = "recorder"

    def __init__(self, u=(120.0, 20.0)):
        self.u = np.array(u)
        self.calls = []

    def reset(self, y0, u0, scenario):
        self.reset_args = (y0.copy(), u0.copy(), scenario)

    def step(self, t_s, y, r):
        self.calls.append((t_s, y.copy(), r.copy()))
        return self.u


def test_record_layout_and_timing(scenario):
    ctl = Recorder()
    res = run_closed_loop(ctl, scenario, plant=FakeFOPDTPlant())
    df = res.data
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == 1401
    np.testing.assert_array_equal(df["t"], np.arange(1401.0))
    # The controller sees t_k, the samples and the references at t_k.
    assert [c[0] for c in ctl.calls] == list(np.arange(1401.0))
    np.testing.assert_array_equal(np.array([c[2] for c in ctl.calls]), scenario.references())
    np.testing.assert_array_equal(df[["r1", "r2"]].to_numpy(), scenario.references())
    # The inputs applied are saturated as the plant does; the commands are kept.
    assert (df["u1"] == U_MAX[0]).all() and (df["u2"] == U_MIN[1]).all()
    assert (df["u1_cmd"] == 120.0).all() and (df["u2_cmd"] == 20.0).all()
    # Disturbances recorded as scheduled; no noise: measured = true.
    np.testing.assert_array_equal(
        df[["Tsec_evap_in_C", "msec_evap_kg_s", "Tsec_cond_in_C", "msec_cond_kg_s"]].to_numpy(),
        scenario.disturbances(),
    )
    np.testing.assert_array_equal(df["y1"], df["y1_true"])
    y0, u0, sc = ctl.reset_args
    np.testing.assert_array_equal(y0, df[["y1_true", "y2_true"]].iloc[0])
    np.testing.assert_array_equal(u0, scenario.u0)
    assert sc is scenario
    assert res.meta["controller"] == "recorder" and res.meta["samples"] == 1401


def test_zero_order_hold_against_the_plant(scenario):
    # Replaying the recorded inputs and disturbances on a fresh plant gives the recorded
    # outputs: y(k+1) is the plant's response to u(k), d(k) held over [t_k, t_k+1).
    res = run_closed_loop(FakeC1(), scenario, plant=FakeFOPDTPlant())
    df = res.data
    plant = FakeFOPDTPlant()
    y = [plant.reset(scenario.u0, scenario.d0)]
    U = df[["u1", "u2"]].to_numpy()
    D = scenario.disturbances()
    for k in range(1400):
        y.append(plant.step(U[k], D[k]))
    np.testing.assert_array_equal(np.array(y), df[["y1_true", "y2_true"]].to_numpy())


def test_open_loop_holds_initial_inputs(scenario):
    df = run_closed_loop(make_controller("open-loop"), scenario, plant=FakeFOPDTPlant()).data
    assert (df["u1"] == scenario.u0[0]).all() and (df["u2"] == scenario.u0[1]).all()
    # The fake plant starts at rest on the scenario's initial references, and y1 stays there
    # until the first disturbance; if that comes after the ITAE1 window, the error of output 1
    # over the window is exactly the r1 step at its start: ITAE1 = |step| * sum_j j Ts.
    (window,) = [w for w in scenario.ritae if w.output == 1]
    first_disturbance = min(e.t_s for e in scenario.events if e.signal in DISTURBANCES)
    assert window.t_c_s + scenario.ritae_window_s < first_disturbance
    r1 = scenario.references()[:, 0]
    k_c = round(window.t_c_s / scenario.Ts_s)
    step = r1[k_c] - r1[0]
    assert step != 0 and np.all(r1[k_c:k_c + round(scenario.ritae_window_s / scenario.Ts_s) + 1]
                                == r1[k_c])
    n = round(scenario.ritae_window_s / scenario.Ts_s)
    raw = raw_indices(df, scenario)
    assert raw["ITAE1"] == pytest.approx(abs(step) * scenario.Ts_s**2 * n * (n + 1) / 2,
                                         rel=1e-12)
    assert raw["IAVU1"] == 0.0 and raw["IAVU2"] == 0.0


def test_deterministic_with_seed(scenario):
    a = run_closed_loop(FakeC1(), scenario, plant=FakeFOPDTPlant(), noise_std=0.05, seed=7)
    b = run_closed_loop(FakeC1(), scenario, plant=FakeFOPDTPlant(), noise_std=0.05, seed=7)
    c = run_closed_loop(FakeC1(), scenario, plant=FakeFOPDTPlant(), noise_std=0.05, seed=8)
    pd.testing.assert_frame_equal(a.data, b.data)
    assert not np.array_equal(a.data["y1"], c.data["y1"])
    noise = a.data["y1"] - a.data["y1_true"]
    # 1401 draws of N(0, 0.05^2): the sample std is within 10 % of 0.05 (about 4 sigma).
    assert abs(noise.std() / 0.05 - 1) < 0.1
    assert not np.array_equal(a.data["y1"], a.data["y1_true"])


def test_noise_per_output_and_needs_seed(scenario):
    res = run_closed_loop(OpenLoop(), scenario, plant=FakeFOPDTPlant(), noise_std=[0.0, 0.1],
                          seed=1)
    assert (res.data["y1"] == res.data["y1_true"]).all()
    assert (res.data["y2"] != res.data["y2_true"]).any()
    with pytest.raises(ValueError, match="needs a seed"):
        run_closed_loop(OpenLoop(), scenario, plant=FakeFOPDTPlant(), noise_std=0.1)
    with pytest.raises(ValueError, match="noise_std"):
        run_closed_loop(OpenLoop(), scenario, plant=FakeFOPDTPlant(), noise_std=-1, seed=1)


def test_valid_region_error_propagates_with_time(scenario):
    # Opening the valve fully drops the fake superheat below 5 K after a few samples.
    plant = FakeFOPDTPlant(y2_min=5.0)
    with pytest.raises(ValidRegionError) as info:
        run_closed_loop(Recorder(u=(100.0, 36.45)), scenario, plant=plant)
    err = info.value
    assert isinstance(err, PartialRunError)
    assert "superheat lost" in str(err) and f"t = {err.t_s:g} s" in str(err)
    assert 0 < err.t_s < 100
    assert len(err.partial.data) == int(err.t_s) + 1
    assert err.partial.data["t"].iloc[-1] == err.t_s


def test_bad_controller_output_is_an_error(scenario):
    class Bad(Recorder):
        def step(self, t_s, y, r):
            return np.array([np.nan, 40.0]) if t_s >= 3 else np.array([50.0, 40.0])

    # attributed: the controller's name, the class and method, the time and the value
    with pytest.raises(ValueError, match=r"controller 'recorder': .*Bad\.step failed at t = 3 s: "
                                         r"returned array\(\[nan, 40\.\]\); expected two finite"):
        run_closed_loop(Bad(), scenario, plant=FakeFOPDTPlant())


def test_plant_sampling_period_must_match(scenario):
    plant = FakeFOPDTPlant()
    plant.Ts_s = 0.5
    with pytest.raises(ValueError, match="plant samples every 0.5 s"):
        run_closed_loop(OpenLoop(), scenario, plant=plant)


def test_csv_round_trip_is_exact(scenario, tmp_path):
    res = run_closed_loop(FakeC1(), scenario, plant=FakeFOPDTPlant(), noise_std=0.02, seed=3)
    path = res.to_csv(tmp_path / "run.csv")
    back = pd.read_csv(path)
    pd.testing.assert_frame_equal(back, res.data, check_exact=True)
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]  # no temporary file left


def test_csv_write_is_atomic(tmp_path):
    class Boom(pd.DataFrame):
        def to_csv(self, *a, **k):
            Path(a[0]).write_text("t,r1\n1,")  # half written, then the failure
            raise RuntimeError("disk full")

    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        write_csv_atomic(Boom({"t": [1.0]}), target)
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_registry_and_module_class(monkeypatch):
    from refrig.benchmark import registry

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_ADDED", dict(registry._ADDED))
    ctl = make_controller("fakes:FakeC1")
    assert ctl.name == "fake-c1"
    register_controller("fake-tight", "fakes:FakeC1Tight")
    assert make_controller("fake-tight").name == "fake-c1-tight"
    with pytest.raises(ControllerError, match="unknown controller 'nope'"):
        make_controller("nope")
    with pytest.raises(ControllerError, match="cannot import module"):
        make_controller("no_such_module_xyz:Thing")
    with pytest.raises(ControllerError, match="has no attribute"):
        make_controller("fakes:NoSuchClass")
    with pytest.raises(ControllerError, match="without reset and step"):
        make_controller("fakes:fake_simc_gains")  # returns a list of gains, not a controller
    with pytest.raises(ControllerError):
        register_controller("a:b", OpenLoop)


def test_progress_bar_can_be_shown(scenario, capsys):
    run_closed_loop(OpenLoop(), scenario, plant=FakeFOPDTPlant(), progress=True)
    assert "open-loop on pid2018" in capsys.readouterr().err
