"""Scenario files: the project's schedule (the book's benchmark chapter, data/input/scenarios/pid2018.toml),
the capacity stress case, the loader and its error messages, and written scenarios."""

import copy
import tomllib

import numpy as np
import pytest

from refrig.benchmark.scenario import Scenario, ScenarioError, load_scenario
from refrig.paths import SCENARIOS_DIR
from refrig.plant.signals import D0, RANGES, U0, Y0

# The benchmark schedule (second version), t (s), signal, value, written out here independently
# of the file so that an edit of the file is caught.
PID2018_EVENTS = [
    (100.0, "r1", -22.45),
    (300.0, "Tsec_cond_in_C", 32.0),
    (540.0, "r2", 16.15),
    (700.0, "msec_evap_kg_s", 0.05805),
    (840.0, "r2", 12.65),
    (1000.0, "Tsec_evap_in_C", -19.7),
    (1140.0, "r2", 14.65),
    (1300.0, "msec_cond_kg_s", 0.140),
]
# The first schedule, kept as the capacity stress case.
CAPACITY_STRESS_EVENTS = [
    (100.0, "r1", -23.15),
    (300.0, "Tsec_cond_in_C", 33.0),
    (540.0, "r2", 10.65),
    (700.0, "msec_evap_kg_s", 0.05805),
    (840.0, "r2", 12.65),
    (1000.0, "Tsec_evap_in_C", -18.5),
    (1140.0, "r2", 14.65),
    (1300.0, "msec_cond_kg_s", 0.135),
]


@pytest.fixture(scope="module")
def pid2018():
    return load_scenario("pid2018")


@pytest.fixture
def mapping():
    with (SCENARIOS_DIR / "pid2018.toml").open("rb") as fh:
        return tomllib.load(fh)


@pytest.mark.parametrize("name, events, saturation", [
    ("pid2018", PID2018_EVENTS, (540.0,)),
    ("capacity-stress", CAPACITY_STRESS_EVENTS, ()),
])
def test_named_schedules(name, events, saturation):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.duration_s == 1400.0 and sc.Ts_s == 1.0 and sc.n_steps == 1400
    np.testing.assert_array_equal(sc.r0, Y0)
    np.testing.assert_array_equal(sc.u0, U0)
    np.testing.assert_array_equal(sc.d0, D0)
    assert [(e.t_s, e.signal, e.value) for e in sc.events] == events
    assert sc.saturation_segments_s == saturation
    assert [(w.output, w.t_c_s) for w in sc.ritae] == [(1, 100), (2, 540), (2, 840), (2, 1140)]
    assert sc.ritae_window_s == 150.0
    assert sc.ritae_keys() == ("ITAE1", "ITAE2_540", "ITAE2_840", "ITAE2_1140")


def test_event_takes_effect_from_its_sample_on(pid2018):
    R = pid2018.references()
    D = pid2018.disturbances()
    assert R.shape == (1401, 2) and D.shape == (1401, 4)
    assert R[99, 0] == -22.15 and R[100, 0] == -22.45
    assert D[299, 2] == 30.0 and D[300, 2] == 32.0
    assert D[1299, 3] == 0.15 and D[1300, 3] == 0.14 and D[1400, 3] == 0.14
    assert R[1139, 1] == 12.65 and R[1140, 1] == 14.65
    r, d = pid2018.signals_at(100.0)
    assert r[0] == -22.45
    r, d = pid2018.signals_at(99.999)
    assert r[0] == -22.15
    for k in (0, 100, 299, 300, 700, 1400):
        r, d = pid2018.signals_at(float(k))
        np.testing.assert_array_equal(r, R[k])
        np.testing.assert_array_equal(d, D[k])
    with pytest.raises(ValueError):
        pid2018.signals_at(1401.0)
    with pytest.raises(ValueError):  # the arrays are read-only: nobody can alter the schedule
        R[0, 0] = 0.0


def test_load_by_path_equals_by_name(pid2018):
    by_path = load_scenario(SCENARIOS_DIR / "pid2018.toml")
    assert by_path == pid2018


def test_round_trip_and_with_event_value(pid2018):
    again = Scenario.from_mapping(pid2018.to_mapping(), source="x")
    assert again == pid2018
    event = next(e for e in pid2018.events if e.signal == "r2")
    k = round(event.t_s / pid2018.Ts_s)
    assert event.value != 7.65 and pid2018.references()[k, 1] == event.value
    other = pid2018.with_event_value(event.t_s, "r2", 7.65)
    assert other.references()[k, 1] == 7.65
    assert pid2018.references()[k, 1] == event.value  # the original is unchanged
    with pytest.raises(ScenarioError, match=f"no event of r2 at t = {event.t_s + 1:g}"):
        pid2018.with_event_value(event.t_s + 1, "r2", 7.65)
    with pytest.raises(ScenarioError, match=r"\[3, 25\] K"):
        pid2018.with_event_value(event.t_s, "r2", 1.0)


def _error(data, source="bad.toml"):
    with pytest.raises(ScenarioError) as info:
        Scenario.from_mapping(data, source=source)
    return str(info.value)


def test_unknown_signal(mapping):
    mapping["events"][2]["signal"] = "TSH"
    msg = _error(mapping)
    assert msg.startswith("bad.toml: events entry 3")
    assert "unknown signal 'TSH'" in msg and "r2" in msg and "msec_cond_kg_s" in msg


def test_times_not_increasing(mapping):
    mapping["events"][3]["t_s"] = 200.0
    msg = _error(mapping)
    assert "events entry 4" in msg and "must not decrease" in msg and "540" in msg


def test_time_outside_run(mapping):
    mapping["events"][-1]["t_s"] = 1500.0
    msg = _error(mapping)
    assert "events entry 8" in msg and "outside the run" in msg and "(0, 1400] s" in msg
    mapping["events"][-1]["t_s"] = 1300.0
    mapping["events"][0]["t_s"] = 0.0
    assert "outside the run" in _error(mapping)
    mapping["events"][0]["t_s"] = -5.0
    assert "outside the run" in _error(mapping)


def test_time_off_grid(mapping):
    mapping["events"][0]["t_s"] = 100.5
    assert "not on the sampling grid" in _error(mapping)


def test_value_outside_physical_range(mapping):
    mapping["events"][1]["value"] = 55.0  # Tsec_cond_in
    msg = _error(mapping)
    assert "events entry 2" in msg and "Tsec_cond_in_C" in msg
    assert RANGES["Tsec_cond_in_C"].describe() in msg and "[20, 40] °C" in msg
    mapping["events"][1]["value"] = 33.0
    mapping["initial"]["N_Hz"] = 55.0
    msg = _error(mapping)
    assert "initial.N_Hz" in msg and "[30, 50] Hz" in msg


def test_missing_fields(mapping):
    del mapping["events"][4]["value"]
    msg = _error(mapping)
    assert "events entry 5" in msg and "missing field(s) value" in msg
    m2 = copy.deepcopy(mapping)
    del m2["duration_s"]
    assert "top level: missing field(s) duration_s" in _error(m2)
    m3 = copy.deepcopy(mapping)
    del m3["initial"]["msec_evap_kg_s"]
    assert "initial: missing field(s) msec_evap_kg_s" in _error(m3)


def test_unknown_field_and_wrong_types(mapping):
    m = copy.deepcopy(mapping)
    m["events"][0]["when"] = 3
    assert "unknown field(s) when" in _error(m)
    m = copy.deepcopy(mapping)
    m["duration_s"] = "1400"
    assert "duration_s: expected a number" in _error(m)
    m = copy.deepcopy(mapping)
    m["ritae"][0]["output"] = 1.0
    assert "ritae entry 1: output must be the integer 1 or 2" in _error(m)


def test_duration_and_windows(mapping):
    m = copy.deepcopy(mapping)
    m["duration_s"] = 1400.5
    assert "not a multiple of Ts_s" in _error(m)
    m = copy.deepcopy(mapping)
    m["ritae"][3]["t_c_s"] = 1300.0
    msg = _error(m)
    assert "ritae entry 4" in msg and "allowed t_c_s in [0, 1250] s" in msg
    m = copy.deepcopy(mapping)
    m["ritae"][0]["output"] = 3
    assert "output must be 1 or 2" in _error(m)
    m = copy.deepcopy(mapping)
    m["Ts_s"] = 0.0
    assert "Ts_s: must be > 0" in _error(m)


def test_file_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match="nope.toml: file: no such scenario file"):
        load_scenario(missing)
    with pytest.raises(ScenarioError, match="named scenarios: .*pid2018"):
        load_scenario("not-a-scenario")
    broken = tmp_path / "broken.toml"
    broken.write_text("duration_s = = 3\n")
    with pytest.raises(ScenarioError, match="broken.toml: file: not valid TOML"):
        load_scenario(broken)
    bad = tmp_path / "bad.toml"
    text = (SCENARIOS_DIR / "pid2018.toml").read_text()
    bad.write_text(text.replace('signal = "r1"', 'signal = "r3"'))
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert str(info.value).startswith(f"{bad}: events entry 1")
    assert isinstance(info.value, ValueError)


def test_user_file_same_format(tmp_path):
    user = tmp_path / "short.toml"
    user.write_text(
        """
duration_s = 60.0
Ts_s = 0.5
ritae_window_s = 20.0
[initial]
r1 = -22.15
r2 = 14.65
Av_pct = 48.79
N_Hz = 36.45
Tsec_evap_in_C = -20.0
msec_evap_kg_s = 0.064503
Tsec_cond_in_C = 30.0
msec_cond_kg_s = 0.150
[[events]]
t_s = 10.0
signal = "r2"
value = 12.0
[[events]]
t_s = 10.0
signal = "r1"
value = -23.0
[[ritae]]
output = 2
t_c_s = 10.0
"""
    )
    sc = load_scenario(user)
    assert sc.name == "short" and sc.n_steps == 120
    assert sc.ritae_keys() == ("ITAE2",)
    R = sc.references()
    assert R[19, 1] == 14.65 and R[20, 1] == 12.0 and R[20, 0] == -23.0
    # Two events of the same signal at the same time are ambiguous.
    user.write_text(user.read_text().replace('signal = "r1"', 'signal = "r2"'))
    with pytest.raises(ScenarioError, match="a second event of r2 at the same time"):
        load_scenario(user)


def test_head_keeps_the_events_and_windows_inside(pid2018):
    t_end = pid2018.events[1].t_s
    short = pid2018.head(t_end)
    assert short.duration_s == t_end and short.n_steps == round(t_end / pid2018.Ts_s)
    assert short.events == tuple(e for e in pid2018.events if e.t_s <= t_end)
    assert all(w.t_c_s + pid2018.ritae_window_s <= t_end for w in short.ritae)
    np.testing.assert_array_equal(short.references(), pid2018.references()[:short.n_steps + 1])
    with pytest.raises(ValueError, match="duration_s"):
        pid2018.head(pid2018.duration_s + 1)


def test_saturation_segments_field(mapping):
    m = copy.deepcopy(mapping)
    m["saturation_segments_s"] = [541.0]
    msg = _error(m)
    assert "saturation_segments_s entry 1 (541 s)" in msg and "time of an event" in msg
    m["saturation_segments_s"] = [540.0, 540.0]
    assert "the same segment twice" in _error(m)
    m["saturation_segments_s"] = 540.0
    assert "saturation_segments_s: expected an array" in _error(m)
    m["saturation_segments_s"] = ["540"]
    assert "saturation_segments_s entry 1: expected a number" in _error(m)
    del m["saturation_segments_s"]
    assert Scenario.from_mapping(m).saturation_segments_s == ()


def test_write_scenario_round_trip(tmp_path, pid2018):
    from refrig.benchmark.scenario import write_scenario

    path = write_scenario(pid2018, tmp_path / "copy.toml", header="a copy\nof pid2018")
    text = path.read_text()
    assert text.startswith("# a copy\n# of pid2018\n")
    again = load_scenario(path)
    assert again == pid2018 and again.saturation_segments_s == (540.0,)
    with pytest.raises(ValueError, match="folder .* does not exist"):
        write_scenario(pid2018, tmp_path / "no" / "x.toml")
    assert not (tmp_path / "no").exists()
