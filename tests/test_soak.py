"""The soak script's classification of run endings (bench/soak.py), on the fake plant.

The soak itself runs every controller on the real plant for tens of minutes and is not part of
``make test``; this checks, in milliseconds, that a run that ends, one that leaves the valid
region and one that crashes are told apart, and that the table counts them.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
from fakes import FakeFOPDTPlant, FakeFragilePlant

from refrig.benchmark.scenario import load_scenario

HERE = Path(__file__).resolve().parent
SHORT = HERE / "data" / "short_two_events.toml"


@pytest.fixture
def soak(monkeypatch):
    spec = importlib.util.spec_from_file_location("soak", HERE.parent / "bench" / "soak.py")
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "soak", module)  # dataclasses look their module up
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "_scenario", lambda seed: load_scenario(SHORT))
    monkeypatch.setattr(module, "_plant", FakeFOPDTPlant)
    return module


def test_endings_are_classified_and_counted(soak, monkeypatch):
    ok = soak.run_one("open-loop", 5001, 0.05)
    crash = soak.run_one("faulty:StepRuntimeError", 5002, 0.05)
    monkeypatch.setattr(soak, "_plant", FakeFragilePlant)
    region = soak.run_one("fakes:FullValve", 5003, 0.0)
    assert ok.status == "ok" and ok.t_end_s == 300.0 and ok.step_max_s > 0
    assert crash.status == "crash" and "StepRuntimeError.step failed at t = 7 s" in crash.message
    assert region.status == "valid-region exit" and region.t_end_s == 2.0
    table = soak.report([ok, crash, region], ["open-loop", "faulty:StepRuntimeError",
                                              "fakes:FullValve"])
    rows = {line.split()[0]: line.split()[1:7] for line in table.splitlines()[2:]}
    assert rows["open-loop"] == ["1", "1", "0", "0", "0", "0"]
    assert rows["faulty:StepRuntimeError"] == ["1", "0", "0", "0", "1", "0"]
    assert rows["fakes:FullValve"] == ["1", "0", "1", "0", "0", "0"]


def test_seeds_of_the_validation_set_are_refused(soak):
    with pytest.raises(SystemExit):
        soak.main(["--first-seed", "1000", "--scenarios", "3"])


def test_runs_cycle_through_the_test_set_variants(soak):
    from refrig.benchmark.uncertainty import VARIANT_SEEDS

    test = VARIANT_SEEDS["test"]
    assert [soak.variant_of_run(i, "test") for i in (0, 1, len(test))] == [test[0], test[1],
                                                                           test[0]]
    assert soak.variant_of_run(3, "none") is None


def test_a_variant_run_starts_on_the_variant_and_an_unreachable_start_is_its_own_ending(
        soak, monkeypatch):
    from refrig.benchmark.mismatch import UnreachableStart

    started = []

    class Variant:
        def __init__(self, reachable):
            self.reachable = reachable

        def start(self, scenario):
            if not self.reachable:
                raise UnreachableStart("no steady state holds the initial references")
            started.append(scenario.name)
            return scenario

        def simulator(self):
            return FakeFOPDTPlant()

    monkeypatch.setattr(soak, "_variant", lambda seed: Variant(seed == 7))
    ok = soak.run_one("open-loop", 5001, 0.05, variant=7)
    unreachable = soak.run_one("open-loop", 5002, 0.05, variant=8)
    assert ok.status == "ok" and ok.variant == 7 and started
    assert unreachable.status == "unreachable start" and "no steady state" in unreachable.message
