"""Every registered controller survives the capacity stress case (data/input/scenarios/capacity-stress.toml):
the first schedule, beyond the plant's capacity in most of its segments. Each run ends with the
plant valid (the runner raises PartialRunError otherwise), and a controller that solves an
optimisation problem reports no solver failure.

One run per controller on one plant: about a second for the PI baselines, some ten seconds for
the RMPC.
"""

import numpy as np
import pytest

from refrig.benchmark.registry import controller_names, make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.plant.model import PlantSimulator, default_plant


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("capacity-stress")


@pytest.fixture(scope="module")
def sim():
    return PlantSimulator(default_plant())


@pytest.mark.parametrize("name", controller_names())
def test_every_controller_runs_capacity_stress_to_the_end(name, scenario, sim):
    ctrl = make_controller(name)
    data = run_closed_loop(ctrl, scenario, plant=sim).data
    assert len(data) == scenario.n_steps + 1
    assert np.all(np.isfinite(data[["y1_true", "y2_true", "u1", "u2"]].to_numpy()))
    assert data["y2_true"].min() > 0  # superheat kept: the evaporator's superheated zone exists
    n_failures = getattr(ctrl, "n_failures", 0)
    assert n_failures == 0, getattr(ctrl, "failures", [])[:5]
