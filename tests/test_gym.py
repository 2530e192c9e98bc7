"""The Gymnasium environment: Gymnasium's own checks, and an episode driven by C2's actions is
C2's run of the benchmark runner (the same record, the same J), clean, under noise and on a plant
variant."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

gymnasium = pytest.importorskip("gymnasium")  # the extra refrig[gym]; pinned in environment/

from gymnasium.utils.env_checker import check_env

from refrig.benchmark.indices import relative_table
from refrig.benchmark.mismatch import START_TOLERANCE
from refrig.benchmark.registry import make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import ScenarioError, load_scenario
from refrig.benchmark.sweeps import RunSpec, run_spec
from refrig.benchmark.uncertainty import variant_file
from refrig.errors import ValidRegionError
from refrig.gym import ENV_ID, RefrigEnv, observation_names
from refrig.plant.signals import U_MAX, U_MIN

SHORT = str(Path(__file__).parent / "data" / "short_two_events.toml")  # 300 s, two events


def drive_with_c2(env, seed=None):
    """One episode with C2's actions (C2 reset and stepped on the environment's observations);
    the return and the record."""
    c2 = make_controller("c2")
    obs, info = env.reset(seed=seed)
    c2.reset(info["y_true"], info["u0"], env.scenario)
    k, total, done = 0, 0.0, False
    while not done:
        t_k = float(env.scenario.t[k])  # the sample's time, as the runner gives it
        obs, reward, terminated, truncated, info = env.step(c2.step(t_k, obs[:2], obs[2:4]))
        k += 1
        total += reward
        done = terminated or truncated
    assert truncated and not terminated
    return total, env.record()


def strict_check(env, allow=()):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for text in allow:
            warnings.filterwarnings("ignore", text)
        check_env(env)


def test_the_registered_environment_passes_gymnasiums_checks():
    env = gymnasium.make(ENV_ID, scenario=SHORT)
    assert env.spec.id == ENV_ID
    # the action space in physical units is what Gymnasium only recommends against
    strict_check(env.unwrapped, allow=[".*For Box action spaces"])
    strict_check(gymnasium.make(ENV_ID, scenario=SHORT, noise="sensor-4x",
                                normalize_actions=True, observe_disturbances=True).unwrapped)
    made = gymnasium.make("refrig.gym:refrig/PID2018-v0")  # Gymnasium imports the module
    assert made.unwrapped.scenario.name == "pid2018"


def test_c2_through_the_environment_is_c2_of_the_runner():
    scenario = load_scenario(SHORT)
    env = RefrigEnv(SHORT)
    total, record = drive_with_c2(env)
    runs = {name: run_closed_loop(make_controller(name), scenario).data for name in ("c1", "c2")}
    # the same code steps the plant (PlantLoop): equal to the last bit, stronger than 1e-9
    pd.testing.assert_frame_equal(record, runs["c2"], check_exact=True)
    score = env.score()
    pd.testing.assert_frame_equal(score, relative_table(runs["c2"], runs, scenario, "true"),
                                  check_exact=True)
    assert score.loc["J", "c2"] == 1.0 and 0 < score.loc["J", "c1"] < 1
    # the return is -J against the clean C2 run, summed sample by sample: rounding only
    assert total == pytest.approx(-1.0, abs=1e-12)


def test_under_noise_the_same_seed_gives_the_runners_record_and_j():
    scenario = load_scenario(SHORT)
    env = RefrigEnv(SHORT, noise="sensor", reward_per_seed=True)
    total, record = drive_with_c2(env, seed=7)
    runs = {name: run_closed_loop(make_controller(name), scenario, noise_std=(0.05, 0.1),
                                  seed=7).data for name in ("c1", "c2")}
    pd.testing.assert_frame_equal(record, runs["c2"], check_exact=True)
    assert not np.array_equal(record["y1"], record["y1_true"])  # the noise is there
    pd.testing.assert_frame_equal(env.score(), relative_table(runs["c2"], runs, scenario, "true"),
                                  check_exact=True)
    assert total == pytest.approx(-1.0, abs=1e-12)  # scaled by C2's run at the same seed
    # the clean scale: the same record, a return that is not J under noise (the module says why)
    clean_scaled = RefrigEnv(SHORT, noise="sensor")
    total_clean, again = drive_with_c2(clean_scaled, seed=7)
    pd.testing.assert_frame_equal(again, record, check_exact=True)
    assert total_clean < -1.5


def test_on_a_variant_the_episode_starts_on_its_own_steady_state():
    variant = variant_file(1)
    env = RefrigEnv(SHORT, plant_params=variant)
    nominal = load_scenario(SHORT)
    assert not np.allclose(env.scenario.u0, nominal.u0)  # the variant needs other inputs
    _, record = drive_with_c2(env)
    start = record[["y1_true", "y2_true"]].iloc[0].to_numpy()
    assert np.max(np.abs(start - nominal.r0)) <= START_TOLERANCE
    # the study's path for a run on a plant file
    study = run_spec(RunSpec.make("c2", scenario=SHORT, plant_params=variant))
    pd.testing.assert_frame_equal(record, study.data, check_exact=True)


def test_reset_with_a_seed_repeats_the_episode():
    env = RefrigEnv(SHORT, noise=0.1, normalize_actions=True, observe_disturbances=True)

    def episode(seed):
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(3)
        observations = [obs]
        for _ in range(40):  # small random moves around mid-range (full ones leave the region)
            obs, *_ = env.step(0.1 * env.action_space.sample())
            observations.append(obs)
        return np.array(observations), env.record()

    first, rec1 = episode(11)
    second, rec2 = episode(11)
    np.testing.assert_array_equal(first, second)
    pd.testing.assert_frame_equal(rec1, rec2, check_exact=True)
    other, _ = episode(12)
    assert not np.array_equal(first[:, :2], other[:, :2])  # another noise sequence
    assert first.shape[1] == len(observation_names(True)) == 8
    # reset() without a seed draws the noise seed from the generator seeded before
    env.reset(seed=5)
    _, info_a = env.reset()
    env.reset(seed=5)
    _, info_b = env.reset()
    assert info_a["noise_seed"] == info_b["noise_seed"] is not None


def test_normalized_actions_map_onto_the_input_limits():
    env = RefrigEnv(SHORT, normalize_actions=True)
    for action, expected in (([-1.0, -1.0], U_MIN), ([1.0, 1.0], U_MAX),
                             ([0.0, 0.0], (U_MIN + U_MAX) / 2)):
        env.reset()
        *_, info = env.step(action)
        np.testing.assert_allclose(info["u"], expected, rtol=1e-15)
    env.reset()
    *_, info = env.step([3.0, -3.0])  # outside: saturated, the record keeps what was asked
    np.testing.assert_array_equal(info["u"], [U_MAX[0], U_MIN[1]])
    assert env.record()["u1_cmd"].iloc[-1] > U_MAX[0]


class FailingPlant:
    """The project's plant, leaving its valid region in the step from t = 20 s."""

    def __init__(self):
        from refrig.benchmark.runner import new_simulator

        self.inner = new_simulator()
        self.Ts_s = self.inner.Ts_s
        self.n = 0

    def reset(self, u0, d0):
        self.n = 0
        return self.inner.reset(u0, d0)

    def step(self, u, d):
        self.n += 1
        if self.n == 21 and getattr(self, "armed", False):
            raise ValidRegionError("the evaporator superheated zone vanishes")
        return self.inner.step(u, d)


def test_leaving_the_valid_region_terminates_with_the_partial_record():
    plant = FailingPlant()
    env = RefrigEnv(SHORT, plant=plant, termination_penalty=2.0)
    _, info = env.reset()
    plant.armed = True  # after the reward's reference run
    for _ in range(21):
        _, reward, terminated, truncated, info = env.step(info["u0"] if "u0" in info
                                                          else info["u"])
    assert terminated and not truncated and "valid region" in info["error"]
    assert reward <= -2.0  # the penalty
    record = env.record()
    assert len(record) == 21 and record["t"].iloc[-1] == 20.0
    with pytest.raises(ValueError, match="ends at t = 20 s after 21 samples"):
        env.score()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(info["u"])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"noise": -0.1}, r"noise .*allowed range \[0, 10\]"),
    ({"noise": "loud"}, r"noise 'loud'.*sensor, sensor-4x"),
    ({"noise": [0.1, 0.2, 0.3]}, r"noise .*allowed range"),
    ({"noise": {"sigma": 1}}, r"noise = .*expected None, a level name"),
    ({"termination_penalty": -1.0}, r"termination_penalty = -1.0 .*\[0, 1e6\]"),
    ({"reward_reference": "c3"}, r"reward_reference = 'c3': expected one of"),
    ({"observe_disturbances": "yes"}, r"observe_disturbances = 'yes': expected True or False"),
    ({"render_mode": "human"}, r"render_mode = 'human'.*allowed: None"),
    ({"plant_params": "no/such.toml"}, r"plant_params = 'no/such.toml': no such file"),
    ({"scenario": 3}, r"scenario = 3: expected a scenario name or a TOML file"),
])
def test_bad_arguments_name_the_field_and_its_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RefrigEnv(**({"scenario": SHORT} | kwargs))


def test_a_bad_scenario_or_action_is_refused():
    with pytest.raises(ScenarioError):
        RefrigEnv("no-such-scenario")
    with pytest.raises(ValueError, match="cannot be combined"):
        RefrigEnv(SHORT, plant_params=variant_file(1), plant=FailingPlant())
    env = RefrigEnv(SHORT)
    env.reset()
    with pytest.raises(ValueError, match=r"action = .*finite .*\(Av %, N Hz\)"):
        env.step([np.nan, 40.0])
