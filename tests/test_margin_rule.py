"""The margin rule (refrig.benchmark.margin) on the plant: pid2018 obeys it, capacity-stress does
not. These tests fail if a plant change breaks the rule for the benchmark schedule; the fix is
then to re-size the schedule's steps by the same rule (the book's benchmark chapter), never to
loosen the rule.

One plant per process (a few seconds); each segment costs a steady-state solve (about 0.3 s)
and, where no steady state exists, a capacity solve at 50 Hz (about a second).
"""

from types import SimpleNamespace

import numpy as np
import pytest

from refrig.benchmark.margin import DEFAULT_RULE, MarginRule, check_margin, check_segment
from refrig.benchmark.scenario import Scenario, load_scenario
from refrig.plant.analysis import Reachability, Segment
from refrig.plant.model import default_plant
from refrig.plant.signals import D0, Y0


@pytest.fixture(scope="module")
def plant():
    return default_plant()


@pytest.fixture(scope="module")
def pid2018_report(plant):
    return check_margin(load_scenario("pid2018"), plant)


def test_the_rule_is_the_benchmark_chapters():
    # N in [31, 48] Hz and Av in [15, 90] %, the capacity measured at the speed limit
    assert DEFAULT_RULE == MarginRule(N_Hz=(31.0, 48.0), Av_pct=(15.0, 90.0),
                                      N_saturation_Hz=50.0)


def test_pid2018_obeys_the_margin_rule(pid2018_report):
    rep = pid2018_report
    assert rep.ok, rep.failures
    table = rep.table
    assert list(table["from (s)"]) == [0, 100, 300, 540, 700, 840, 1000, 1140, 1300]
    margin = table[table["rule"] == "margin"]
    assert len(margin) == 8
    # a steady state that meets both references, inside the margin box
    assert margin["N (Hz)"].between(31.0, 48.0).all() and margin["Av (%)"].between(15, 90).all()
    assert (margin["N margin (Hz)"] >= 0).all() and (margin["Av margin (%)"] >= 0).all()
    for s in rep.segments:
        if not s.saturation:
            assert s.u is not None and s.ok


def test_pid2018_540_to_700_cannot_be_held_with_N_at_most_50_Hz(pid2018_report):
    rep = pid2018_report
    sat = [s for s in rep.segments if s.saturation]
    assert [s.segment.t_start_s for s in sat] == [540.0]
    s = sat[0]
    assert s.ok and s.u is None  # no steady state meets both references
    # at 50 Hz, with the valve holding r2 = 16.15 K, the glycol stays warmer than r1
    assert s.y_capacity is not None
    assert abs(s.y_capacity[1] - s.segment.r[1]) < 0.01
    assert s.y_capacity[0] > s.segment.r[0]
    # and the next segment (less glycol flow from 700 s) is held with margin again
    after = rep.segments[rep.segments.index(s) + 1]
    assert after.segment.t_start_s == 700.0 and after.ok and not after.saturation


def test_capacity_stress_fails_and_names_its_segments(plant):
    rep = check_margin(load_scenario("capacity-stress"), plant)
    assert not rep.ok
    failing = [s.segment.t_start_s for s in rep.segments if not s.ok]
    assert failing == [100.0, 300.0, 540.0, 840.0, 1000.0, 1140.0, 1300.0]
    assert len(rep.failures) == 7
    assert rep.failures[0].startswith("[100, 300): no steady state meets both references")
    for s in rep.segments:
        if not s.ok:  # each says how far full speed gets
            assert s.y_capacity is not None and s.y_capacity[0] > s.segment.r[0]


def _segment():
    return Segment(t_start_s=100.0, t_end_s=200.0, r=Y0.copy(), d=D0.copy())


@pytest.mark.parametrize("u, ok, words", [
    ((50.0, 40.0), True, ""),
    ((50.0, 48.5), False, "N = 48.50 Hz outside [31, 48] Hz"),
    ((50.0, 30.5), False, "N = 30.50 Hz outside [31, 48] Hz"),
    ((92.0, 40.0), False, "Av = 92.00 % outside [15, 90] %"),
    ((12.0, 49.0), False, "Av = 12.00 % outside [15, 90] % and N = 49.00 Hz"),
])
def test_margin_box_of_a_found_steady_state(u, ok, words):
    seg = _segment()
    reach = Reachability(seg, SimpleNamespace(u=np.array(u), y=seg.r.copy()))
    res = check_segment(None, seg, reach=reach)  # no plant needed: the steady state is given
    assert res.ok is ok and words in res.reason
    m_av, m_n = res.margins(DEFAULT_RULE)
    assert m_n == pytest.approx(min(u[1] - 31.0, 48.0 - u[1]))
    assert m_av == pytest.approx(min(u[0] - 15.0, 90.0 - u[0]))


def test_a_reachable_segment_declared_saturation_fails():
    seg = _segment()
    reach = Reachability(seg, SimpleNamespace(u=np.array([50.0, 40.0]), y=seg.r.copy()))
    res = check_segment(None, seg, saturation=True, reach=reach)
    assert not res.ok and "declared a saturation segment" in res.reason


def test_a_saturation_segment_must_not_be_the_last(plant):
    data = load_scenario("pid2018").to_mapping()
    data.update(duration_s=300.0, events=data["events"][:1], ritae=[],
                saturation_segments_s=[100.0])  # r1 -> -22.45 °C at 100 s, the last segment
    rep = check_margin(Scenario.from_mapping(data), plant)
    assert not rep.ok
    assert any("is the last segment" in f for f in rep.failures)
    assert any(f.startswith("[100, 300): declared a saturation segment, but") for f in rep.failures)
