"""Baseline tuning pipeline (step tests, FOPDT fits, SIMC, static decoupler), on the fake plant."""

import tomllib

import numpy as np
import pandas as pd
import pytest
from fakes import K_FAKE, FakeFOPDTPlant, fake_simc_gains

from refrig.benchmark.baselines import (
    Baseline,
    TuningRule,
    dumps_toml,
    gain_matrix,
    load_baseline,
    tune_c1,
    tune_c2,
)
from refrig.benchmark.runner import run_closed_loop
from refrig.benchmark.scenario import load_scenario
from refrig.control.pid import static_decoupler
from refrig.control.protocol import ControllerError

RULE = TuningRule(tau_c_factor=3.0)


@pytest.fixture(scope="module")
def c1():
    return tune_c1(FakeFOPDTPlant(), RULE)


@pytest.fixture(scope="module")
def c2():
    return tune_c2(FakeFOPDTPlant(), RULE)


def test_c1_tuning_reproduces_simc_on_exact_models(c1):
    # The fake plant is exactly FOPDT, so the fitted models are its own and the gains are the
    # SIMC numbers computed from the true parameters (tests/fakes.py), up to the fit's tolerance.
    np.testing.assert_allclose(gain_matrix(c1.models), K_FAKE, rtol=1e-9)
    for ours, expected in zip(c1.gains, fake_simc_gains(3.0), strict=True):
        assert ours.Kc == pytest.approx(expected.Kc, rel=1e-9)
        assert ours.Ti_s == pytest.approx(expected.Ti_s, rel=1e-9)
    np.testing.assert_array_equal(c1.M, [[0, 1], [1, 0]])
    assert c1.loop_models == ("Tsec_evap_out_C <- N_Hz", "TSH_K <- Av_pct")


def test_c2_decoupler_and_retuned_loops(c2):
    np.testing.assert_allclose(c2.M, static_decoupler(K_FAKE), rtol=1e-9)
    # The decoupled loops see, at steady state, the gains of their paired elements; 600 s of
    # step test leave at most exp(-600/80) ~ 6e-4 of the slowest transient unsettled.
    assert c2.models["loop1"].model.K == pytest.approx(K_FAKE[0, 1], rel=2e-3)
    assert c2.models["loop2"].model.K == pytest.approx(K_FAKE[1, 0], rel=2e-3)
    # The decoupled step test moves the paired input by the rule's step size.
    tests = {st.name: st for st in c2.step_tests}
    assert tests["loop1"].du[1] == pytest.approx(RULE.step_N_Hz)
    assert tests["loop2"].du[0] == pytest.approx(RULE.step_Av_pct)


def test_save_and_load_round_trip(c2, tmp_path):
    toml_path, csv_path = c2.save(tmp_path)
    assert toml_path.name == "c2.toml" and csv_path.name == "c2_step_tests.csv"
    back = Baseline.load(toml_path)
    assert [g.to_dict() for g in back.gains] == [g.to_dict() for g in c2.gains]
    np.testing.assert_array_equal(back.M, c2.M)
    assert back.rule == c2.rule
    assert {k: v.model for k, v in back.models.items()} == {
        k: v.model for k, v in c2.models.items()}
    assert [st.name for st in back.step_tests] == ["Av_pct", "N_Hz", "loop1", "loop2"]
    np.testing.assert_array_equal(back.step_tests[2].y, c2.step_tests[2].y)
    # The frozen controller behaves exactly as the tuned one.
    sc = load_scenario("pid2018")
    a = run_closed_loop(c2.controller(), sc, plant=FakeFOPDTPlant()).data
    b = run_closed_loop(load_baseline("c2", tmp_path).controller(), sc,
                        plant=FakeFOPDTPlant()).data
    pd.testing.assert_frame_equal(a, b)
    text = toml_path.read_text()
    assert "SIMC PI (Skogestad 2003)" in text and "theta_eff = theta + Ts/2" in text


def test_missing_baseline_is_a_controller_error(tmp_path):
    with pytest.raises(ControllerError, match="not frozen yet"):
        load_baseline("c1", tmp_path)


def test_toml_writer_round_trip():
    data = {"a": 1.5e-05, "b": "x \"q\" °C", "c": [[1.0, -2.0], [3.0, 4.0]], "n": 3,
            "inf": float("inf"), "t": {"x": 1.0, "u": {"deep": True}},
            "arr": [{"k": 1.0, "sub": {"z": 2}}, {"k": 2.0}]}
    assert tomllib.loads(dumps_toml(data)) == data


def test_decoupled_step_size_and_rga():
    from refrig.benchmark.baselines import decoupled_step_size, rga

    # The input moving most relative to its step (N: 0.84 / 2 > 0.115 / 5) moves by its step.
    dv = decoupled_step_size([0.115, -0.84], [5.0, 2.0])
    assert dv == pytest.approx(2.0 / 0.84)
    with pytest.raises(ValueError, match="does not move"):
        decoupled_step_size([0.0, 0.0], [5.0, 2.0])
    G = np.array([[-0.038, -0.0053], [-0.34, 0.35]])
    lam = rga(G)
    np.testing.assert_allclose(lam.sum(axis=0), 1.0)  # rows and columns of an RGA sum to 1
    g11g22 = G[0, 0] * G[1, 1]
    assert lam[0, 0] == pytest.approx(g11g22 / (g11g22 - G[0, 1] * G[1, 0]))


def test_tuning_rule_checks_and_round_trip(tmp_path):
    from refrig.benchmark.baselines import C1_OPEN_LOOP_RULE, C1_RULE, C2_RULE

    with pytest.raises(ValueError, match="tau_c_min_s"):
        TuningRule(tau_c_min_s=(1.0, -1.0))
    with pytest.raises(ValueError, match="c2_loop_models"):
        TuningRule(c2_loop_models=("decoupled", "other"))
    with pytest.raises(ValueError, match="duration_s"):
        TuningRule(duration_s=0.0)
    assert TuningRule(tau_c_min_s=3.0).tau_c_min_s == (3.0, 3.0)
    for rule in (C1_RULE, C2_RULE, C1_OPEN_LOOP_RULE):
        back = tomllib.loads(dumps_toml({"r": __import__("dataclasses").asdict(rule)}))["r"]
        assert TuningRule(**back) == rule


def test_c2_can_tune_a_loop_on_its_paired_model():
    rule = TuningRule(tau_c_factor=3.0, c2_loop_models=("decoupled", "paired"))
    b = tune_c2(FakeFOPDTPlant(), rule)
    assert b.loop_models == ("loop1", "TSH_K <- Av_pct")
    # Loop 2 has the SIMC gains of the fake plant's TSH <- Av element (as in C1).
    assert b.gains[1].Kc == pytest.approx(fake_simc_gains(3.0)[1].Kc, rel=1e-9)
    assert b.gains[1].Ti_s == pytest.approx(fake_simc_gains(3.0)[1].Ti_s, rel=1e-9)


def test_baseline_loops_table_one_row_per_loop():
    from refrig.benchmark.baselines import load_baseline
    from refrig.report.benchmark_figures import baseline_loops_table

    c1, c2 = load_baseline("c1"), load_baseline("c2")
    table = baseline_loops_table((c1, c2))
    assert table.index.tolist() == [("C1", "1"), ("C1", "2"), ("C2", "1"), ("C2", "2")]
    assert table.loc[("C2", "2"), "Kc"] == c2.gains[1].Kc
    assert table.loc[("C1", "1"), "tau_c (s)"] == c1.loop_design[0]["tau_c_s"]
    assert table.loc[("C2", "1"), "tuned on"] == c2.loop_models[0]


def test_sequential_rule_tunes_loop_1_on_the_closed_tsh_loop():
    # On a linear plant with integral action in the TSH loop, TSH returns to its operating
    # point and the step of N moves Tsec_evap_out, at steady state, by the closed form of the
    # loop-2-closed gain g11 - g12 g21 / g22 of the pairing (N on Tsec, Av on TSH). 600 s leave
    # at most exp(-600/80) ~ 6e-4 of the fake plant's slowest transient unsettled.
    from refrig.benchmark.baselines import SEQUENTIAL_MODEL

    rule = TuningRule(tau_c_factor=3.0, c1_loop1_model="loop2-closed")
    b = tune_c1(FakeFOPDTPlant(), rule)
    st = next(t for t in b.step_tests if t.name == "N_Hz, TSH loop closed")
    K = K_FAKE
    closed_form = K[0, 1] - K[0, 0] * K[1, 1] / K[1, 0]
    assert st.final_gain[0] == pytest.approx(closed_form, rel=2e-3)
    assert abs(st.y[-1, 1] - st.y[0, 1]) < 1e-3 * abs(K[1, 1] * rule.step_N_Hz)
    assert b.loop_models == (SEQUENTIAL_MODEL, "TSH_K <- Av_pct")
    # loop 2 is the open-loop rule's; loop 1 is SIMC on the fit of the closed-loop test
    open_rule = TuningRule(tau_c_factor=3.0)
    assert b.gains[1] == tune_c1(FakeFOPDTPlant(), open_rule).gains[1]
    g, _, _ = rule.loop_gains(b.models[SEQUENTIAL_MODEL].model, 1.0, 0)
    assert b.gains[0] == g
    assert b.models[SEQUENTIAL_MODEL].model.K == pytest.approx(closed_form, rel=2e-3)


def test_sequential_rule_is_checked_and_written_only_when_used(tmp_path):
    with pytest.raises(ValueError, match=r"c1_loop1_model must be one of \('open-loop', "
                                         r"'loop2-closed'\); got 'closed'"):
        TuningRule(c1_loop1_model="closed")
    rule = TuningRule(c1_loop1_model="loop2-closed")
    b = tune_c1(FakeFOPDTPlant(), rule)
    b.save(tmp_path)
    assert Baseline.load(tmp_path / "c1.toml").rule == rule
    # the open-loop rule's files carry no such entry (they were frozen before it existed)
    tune_c1(FakeFOPDTPlant(), TuningRule()).save(tmp_path)
    assert "c1_loop1_model" not in (tmp_path / "c1.toml").read_text()
    assert Baseline.load(tmp_path / "c1.toml").rule == TuningRule()
