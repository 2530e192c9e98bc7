"""The nonlinear MPC: its interval map is the plant's own sample, its sensitivities are right,
and it tracks on a short scenario without solver failures. (Builds the compiled functions once:
about a minute of C compilation.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from refrig.benchmark.registry import make_controller
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.nmpc import NonlinearMPC, interval_functions
from refrig.plant.equations import X_SCALE
from refrig.plant.model import default_plant

SHORT = Path(__file__).parent / "data" / "short_two_events.toml"


@pytest.fixture(scope="module")
def funcs():
    return interval_functions(default_plant())


@pytest.fixture(scope="module")
def point():
    plant = default_plant()
    ss = plant.steady_state()
    return plant, ss.x, ss.u + np.array([3.0, 2.0]), ss.d


def test_interval_is_the_plants_sample(funcs, point):
    plant, x, u, d = point
    x_next, _ = funcs["G"](x, u, d)
    expected = plant.step_state(x, u, d)
    # the same RK4 with the same steps; the right-hand side compiled twice, so equal to rounding
    np.testing.assert_allclose(np.asarray(x_next).ravel(), expected, rtol=1e-10,
                               atol=1e-10 * X_SCALE.min())


def test_sensitivities_match_finite_differences(funcs, point):
    plant, x, u, d = point
    _, S = funcs["G"](x, u, d)
    S = np.asarray(S)
    z = np.concatenate([x, u])
    scale = np.concatenate([X_SCALE, [1.0, 1.0]])
    fd = np.zeros_like(S)
    for j in range(z.size):
        h = 1e-6 * scale[j]
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        fp = np.asarray(funcs["G"](zp[:14], zp[14:], d)[0]).ravel()
        fm = np.asarray(funcs["G"](zm[:14], zm[14:], d)[0]).ravel()
        fd[:, j] = (fp - fm) / (2 * h)
    # compare in scaled units (states by their scales); central differences: error ~1e-6
    Ss = S * scale[None, :] / X_SCALE[:, None]
    fds = fd * scale[None, :] / X_SCALE[:, None]
    np.testing.assert_allclose(Ss, fds, rtol=0, atol=1e-5 * max(1.0, np.abs(Ss).max()))
    # the output map and its Jacobian
    YJ = np.asarray(funcs["Y"](x))
    np.testing.assert_allclose(YJ[:, 0], plant.outputs(x), rtol=1e-12)


def test_needs_the_scenario():
    c = NonlinearMPC()
    with pytest.raises(ValueError, match="scenario"):
        c.reset(np.zeros(2), np.array([48.79, 36.45]), None)
    with pytest.raises(ValueError, match="multiple of Ts"):
        NonlinearMPC(N_p_s=2.5)


def test_tracks_a_short_scenario():
    scenario = load_scenario(SHORT)
    c = make_controller("nmpc")
    run = run_closed_loop(c, scenario).data
    s = c.summary()
    assert s["failures"] == 0 and s["steps"] == len(run)
    # model-exact, disturbances measured: both references held at the end of each segment
    for t_end in (49.0, 149.0, 300.0):
        tail = run[(run["t"] > t_end - 10) & (run["t"] <= t_end)]
        assert abs((tail["r1"] - tail["y1"]).mean()) < 0.01
        assert abs((tail["r2"] - tail["y2"]).mean()) < 0.01
