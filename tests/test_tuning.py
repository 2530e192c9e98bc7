"""Tests of refrig.tuning.guideline: e_th from trajectories, the N_u rule, grid reading, the procedure.

The pure functions are checked on hand-made tables with known answers; the sweeps run reduced
(2x2 grids, two N_u values) on the fake FOPDT plant and the 300-s test scenario, in a thread
pool, so that the whole file takes seconds.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.scenario import load_scenario
from refrig.tuning import guideline as tuning
from refrig.tuning.guideline import (
    Study,
    best_cell,
    directions,
    e_th_from_trajectories,
    grid,
    guideline_tune,
    heat_table,
    lowest_nu_holding,
    replay_solve_times,
    settled_errors,
)

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
FAKE_PLANT = "fakes:FakeFOPDTPlant"


# --- e_th from trajectories -----------------------------------------------------------------


def synthetic_run(scenario, e1, e2):
    """A run table whose errors r - y are the given arrays (references from the scenario)."""
    r = scenario.references()
    return pd.DataFrame({"t": scenario.t, "r1": r[:, 0], "r2": r[:, 1],
                         "y1": r[:, 0] - e1, "y2": r[:, 1] - e2})


def test_e_th_is_the_largest_error_after_settling():
    sc = load_scenario(SCENARIO)  # events at 50 s and 150 s, end 300 s
    t = sc.t
    e1 = np.zeros_like(t)
    e2 = np.zeros_like(t)
    e1[(t >= 50) & (t < 60)] = 5.0       # transient of event 1, inside the settling time
    e1[t == 60] = 0.07                   # first settled sample of segment 50..150
    e1[t == 149] = -0.09                 # last sample before event 2: counts (sign ignored)
    e1[t == 150] = 3.0                   # event 2's own transient
    e2[t == 200] = 0.2                   # settled part of segment 150..300
    e2[t == 300] = 0.25                  # the run's last sample belongs to the last segment
    e2[t == 20] = 9.0                    # before any event: not looked at
    run = synthetic_run(sc, e1, e2)
    np.testing.assert_allclose(e_th_from_trajectories(run, sc, settle_s=10.0), [0.09, 0.25])
    table = settled_errors(run, sc, settle_s=10.0)
    assert list(table["from (s)"]) == [0.0, 50.0, 150.0]
    assert math.isnan(table["max |e1|"].iloc[0]) and not table["counts1"].iloc[0]
    # a shorter settling time takes in the transient of event 1 (5.0 from 51 s on) but never
    # the sample of an event itself (3.0 at 150 s)
    np.testing.assert_allclose(e_th_from_trajectories(run, sc, settle_s=1.0), [5.0, 0.25])
    e1[(t >= 50) & (t < 60)] = 0.0
    np.testing.assert_allclose(
        e_th_from_trajectories(synthetic_run(sc, e1, e2), sc, settle_s=1.0), [0.09, 0.25])


def test_e_th_include_mask_and_errors():
    sc = load_scenario(SCENARIO)
    t = sc.t
    e1 = np.where(t >= 160, 0.5, 0.01)
    e2 = np.full_like(t, 0.02)
    run = synthetic_run(sc, e1, e2)
    mask = np.array([[True, True], [True, True], [False, True]])  # output 1 not in seg 3
    np.testing.assert_allclose(e_th_from_trajectories(run, sc, 30.0, include=mask),
                               [0.01, 0.02])
    with pytest.raises(ValueError, match="output 1 has no settled segment"):
        e_th_from_trajectories(run, sc, 30.0, include=np.array([[1, 1], [0, 1], [0, 1]]))
    with pytest.raises(ValueError, match=r"include must have shape \(3, 2\)"):
        e_th_from_trajectories(run, sc, 30.0, include=np.ones((2, 2)))
    with pytest.raises(ValueError, match="settle_s must be a positive time"):
        settled_errors(run, sc, settle_s=0.0)
    # a settling time longer than every segment leaves nothing to measure
    with pytest.raises(ValueError, match="no settled segment"):
        e_th_from_trajectories(run, sc, settle_s=500.0)


# --- grid reading and the N_u rule ----------------------------------------------------------


def grid_table(name, values, J):
    rows = [{f"{name}_1": a, f"{name}_2": b, "J_c2": J(a, b), "J_c1": 2 * J(a, b), "ok": True}
            for a in values for b in values]
    return pd.DataFrame(rows)


def test_best_cell_ties_go_to_the_identity():
    # J depends on the ratio only (as for W_y without an input weight): the diagonal ties
    t = grid_table("W_y", [0.5, 1.0, 2.0], lambda a, b: abs(math.log2(a / b)))
    best = best_cell(t, "W_y")
    assert (best["W_y_1"], best["W_y_2"]) == (1.0, 1.0)
    t.loc[(t["W_y_1"] == 2.0) & (t["W_y_2"] == 0.5), "J_c2"] = -1.0
    best = best_cell(t, "W_y")
    assert (best["W_y_1"], best["W_y_2"]) == (2.0, 0.5)
    t["ok"] = False
    with pytest.raises(ValueError, match="no run of the W_y grid completed"):
        best_cell(t, "W_y")


def test_directions_one_sided():
    # J decreases with entry 1, has its minimum at 1 in entry 2
    t = grid_table("K_I", [0.5, 1.0, 2.0], lambda a, b: -math.log2(a) + abs(math.log2(b)))
    d = directions(t, "K_I").set_index("entry")
    assert d.loc["K_I_1", "lower J by"] == "raising it"
    assert d.loc["K_I_1", "J up"] == pytest.approx(-1.0)
    assert d.loc["K_I_2", "lower J by"] == "neither"
    t2 = grid_table("K_I", [0.5, 1.0, 2.0], lambda a, b: math.log2(b))
    assert directions(t2, "K_I").set_index("entry").loc["K_I_2", "lower J by"] == "lowering it"
    assert directions(t2, "K_I").set_index("entry").loc["K_I_1", "lower J by"] == "neither"


def test_heat_table_layout():
    t = grid_table("W_y", [1.0, 2.0], lambda a, b: 10 * a + b)
    h = heat_table(t, "W_y")
    assert h.loc[2.0, 1.0] == 21.0 and list(h.index) == [1.0, 2.0]


def test_lowest_nu_holding():
    t = pd.DataFrame({"N_u": [10, 5, 3, 2, 1], "J_c2": [1.0, 1.01, 1.019, 1.5, 1.0],
                      "ok": True})
    # 5 and 3 hold within 2 %; 2 breaks it; 1 is never reached even though J is good there
    assert lowest_nu_holding(t, tol=0.02) == 3
    assert lowest_nu_holding(t, tol=0.0) == 10
    t.loc[t["N_u"] == 5, "ok"] = False
    assert lowest_nu_holding(t, tol=0.02) == 10  # a failed run stops the descent
    with pytest.raises(ValueError, match="tol must be >= 0"):
        lowest_nu_holding(t, tol=-1)


# --- reduced sweeps on the fake plant -------------------------------------------------------


@pytest.fixture
def study(tmp_path):
    with ThreadPoolExecutor(max_workers=2) as pool:
        yield Study(scenario=SCENARIO, plant=FAKE_PLANT, executor=pool, cache_dir=tmp_path,
                    progress=False)


def test_references_made_once(study, monkeypatch):
    calls = []
    real = tuning.run_many

    def counting(specs, **kw):
        calls.append([s.controller for s in specs])
        return real(specs, **kw)

    monkeypatch.setattr(tuning, "run_many", counting)
    refs = study.references()
    assert study.references() is refs and calls == [["c1", "c2"]]
    study.evaluate([{"N_u": 2}])
    assert calls[-1] == ["rmpc"]  # the references were not run again


def test_grid_2x2_is_tidy_and_consistent(study):
    g = grid(study, "K_I", [0.5, 1.0], {**tuning.START_PARAMS, "N_u": 2})
    assert len(g) == 4 and g["ok"].all()
    assert list(zip(g["K_I_1"], g["K_I_2"], strict=True)) == [(0.5, 0.5), (0.5, 1.0),
                                                              (1.0, 0.5), (1.0, 1.0)]
    assert np.all(np.isfinite(g[["J_c1", "J_c2"]].to_numpy()))
    # the same point evaluated alone gives the same J (and comes from the cache)
    table, outcomes = study.evaluate([{**tuning.START_PARAMS, "N_u": 2, "K_I": (1.0, 0.5)}])
    assert outcomes[0].cached
    assert table["J_c2"].iloc[0] == g.loc[2, "J_c2"]
    with pytest.raises(ValueError, match="name must be 'W_y' or 'K_I'"):
        grid(study, "N_u", [1], {})
    with pytest.raises(ValueError, match="finite and >= 0"):
        grid(study, "W_y", [-1.0], {})


def test_replay_reproduces_the_run(study):
    params = {**tuning.START_PARAMS, "N_u": 3, "keep_predictions": False}
    _, (out,) = study.evaluate([params])
    rep = replay_solve_times(params, out.data, load_scenario(SCENARIO))
    assert rep["max_input_difference"] == 0.0  # the same problems, the same answers
    assert 0 < rep["median_solve_time_s"] <= rep["p90_solve_time_s"]


def test_tune_reduced(study):
    res = guideline_tune(study, W_y_values=[1.0, 2.0], K_I_values=[0.5, 1.0], N_u_values=[3, 2],
               N_p_values=[5.0], pole_factors=[2.0], walk_steps=1)
    p = res.params
    assert set(p) == set(tuning.START_PARAMS)
    assert p["N_u"] in (2, 3)
    assert np.all(np.array(p["e_th"]) > 0)
    # the result's J is the last step's and no worse than the start's
    assert res.J["J_c2"] == pytest.approx(res.steps["J_c2"].iloc[-1])
    assert res.J["J_c2"] <= res.steps["J_c2"].iloc[0] + 1e-12
    # the K_I walk starts from the K_I grid's best cell
    best = best_cell(res.tables["K_I grid"], "K_I")
    assert res.tables["K_I walk"]["value"].iloc[0] in (2 * best["K_I_1"], best["K_I_1"] / 2)
    assert set(res.tables["sensitivity"]["knob"]) == {"N_p_s", "pole factor"}
    assert (res.tables["N_u sweep"]["replay_max_input_difference"] == 0).all()
    assert set(res.directions) == {"W_y", "K_I"}
    with pytest.raises(ValueError, match="must contain 1"):
        guideline_tune(study, [2.0], [1.0], [2])
