"""Indices as the book's benchmark chapter defines them: closed-form cases, relative indices,
J and the paper's Table 2."""

import math

import numpy as np
import pandas as pd
import pytest

from refrig import published
from refrig.benchmark.indices import (
    WEIGHTS,
    combined_index,
    iae,
    iavu,
    itae,
    ratio,
    raw_indices,
    relative_indices,
    relative_table,
    weight_of,
)
from refrig.benchmark.scenario import Scenario, load_scenario


def test_iae_constant_error():
    # |e| = c at N + 1 samples: IAE = c (N + 1) Ts.
    e = np.full(1401, -0.7)
    assert iae(e, 1.0) == pytest.approx(0.7 * 1401, rel=1e-14)
    assert iae(e, 0.5) == pytest.approx(0.7 * 1401 * 0.5, rel=1e-14)


def test_itae_constant_error_closed_form():
    # Samples t_c, t_c + Ts, ..., t_c + W: sum_{k=0}^{W/Ts} k Ts * c * Ts = c Ts^2 n (n + 1) / 2.
    Ts, tc, W, c = 1.0, 540.0, 150.0, 2.5
    t = np.arange(0, 1401) * Ts
    e = np.full_like(t, c)
    n = int(W / Ts)
    assert itae(t, e, tc, W, Ts) == pytest.approx(c * Ts**2 * n * (n + 1) / 2, rel=1e-14)
    Ts = 0.5
    t = np.arange(0, 2801) * Ts
    n = int(W / Ts)
    assert itae(t, np.full_like(t, c), tc, W, Ts) == pytest.approx(
        c * Ts**2 * n * (n + 1) / 2, rel=1e-14
    )


def test_itae_ramp_closed_form():
    # e(t) = a (t - t_c) inside the window: sum (k Ts)^2 a Ts = a Ts^3 n (n+1)(2n+1)/6.
    Ts, tc, W, a = 1.0, 100.0, 150.0, 0.01
    t = np.arange(0, 1401) * Ts
    e = a * (t - tc)  # negative before t_c: those samples are outside the window anyway
    n = int(W / Ts)
    expected = a * Ts**3 * n * (n + 1) * (2 * n + 1) / 6
    assert itae(t, e, tc, W, Ts) == pytest.approx(expected, rel=1e-13)


def test_itae_ignores_samples_outside_window():
    t = np.arange(0, 1401) * 1.0
    e = np.zeros_like(t)
    e[99] = 1e6
    e[251] = 1e6
    assert itae(t, e, 100.0, 150.0, 1.0) == 0.0
    e[250] = 1.0  # the window is closed: t_c + W is inside, with weight W
    assert itae(t, e, 100.0, 150.0, 1.0) == 150.0


def test_iavu_ramp_and_steps():
    # A ramp of slope s per sample over N samples varies by s N in total.
    assert iavu(np.arange(1401) * 0.2) == pytest.approx(0.2 * 1400, rel=1e-12)
    # Up by 3 then down by 3: 6, whatever the sign.
    assert iavu([1.0, 4.0, 4.0, 1.0]) == 6.0
    assert iavu(np.full(50, 36.45)) == 0.0


def _run_table(scenario, e1, e2, u1, u2):
    t = scenario.t
    R = scenario.references()
    return pd.DataFrame(
        {"t": t, "r1": R[:, 0], "r2": R[:, 1], "y1": R[:, 0] - e1, "y2": R[:, 1] - e2,
         "u1": u1, "u2": u2}
    )


def test_raw_indices_on_known_signals():
    sc = load_scenario("pid2018")
    n = sc.n_steps + 1
    t = sc.t
    assert sc.Ts_s == 1.0  # the closed forms below take Ts = 1 s
    run = _run_table(sc, np.full(n, 0.5), 0.001 * t, sc.u0[0] + 0.01 * t, np.full(n, sc.u0[1]))
    raw = raw_indices(run, sc)
    assert list(raw) == ["IAE1", "IAE2", *sc.ritae_keys(), "IAVU1", "IAVU2"]
    T, W = sc.duration_s, round(sc.ritae_window_s)
    assert raw["IAE1"] == pytest.approx(0.5 * n, rel=1e-12)
    assert raw["IAE2"] == pytest.approx(0.001 * T * (T + 1) / 2, rel=1e-12)
    # e1 = 0.5: ITAE1 = 0.5 sum_{j=0}^{W} j; e2 = 0.001 t: ITAE2(t_c) = 0.001 sum_j j (t_c + j)
    # = 0.001 (t_c S1 + S2).
    S1, S2 = W * (W + 1) / 2, W * (W + 1) * (2 * W + 1) / 6
    for key, w in zip(sc.ritae_keys(), sc.ritae):
        expected = 0.5 * S1 if w.output == 1 else 0.001 * (w.t_c_s * S1 + S2)
        assert raw[key] == pytest.approx(expected, rel=1e-12), key
    assert {w.output for w in sc.ritae} == {1, 2}
    assert raw["IAVU1"] == pytest.approx(0.01 * T, rel=1e-12)
    assert raw["IAVU2"] == 0.0


def test_raw_indices_rejects_bad_tables():
    sc = load_scenario("pid2018")
    n = sc.n_steps + 1
    run = _run_table(sc, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
    with pytest.raises(ValueError, match="lacks column"):
        raw_indices(run.drop(columns="u2"), sc)
    with pytest.raises(ValueError, match="do not match the scenario"):
        raw_indices(run.iloc[:-1], sc)
    bad = run.copy()
    bad.loc[5, "y1"] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        raw_indices(bad, sc)


def test_relative_indices_and_j():
    test = {"IAE1": 1.0, "IAE2": 2.0, "ITAE1": 3.0, "IAVU1": 4.0}
    ref = {"IAE1": 2.0, "IAE2": 2.0, "ITAE1": 6.0, "IAVU1": 1.0}
    rel = relative_indices(test, ref)
    assert rel["RIAE1"] == 0.5 and rel["RIAE2"] == 1.0
    assert rel["RITAE1"] == 0.5 and rel["RIAVU1"] == 4.0
    # (1 * 0.5 + 1 * 1 + 0.75 * 0.5 + 0.25 * 4) / (1 + 1 + 0.75 + 0.25)
    assert rel["J"] == pytest.approx((0.5 + 1.0 + 0.375 + 1.0) / 3.0, rel=1e-15)
    with pytest.raises(ValueError, match="different indices"):
        relative_indices(test, {"IAE1": 1.0})


def test_weights_by_kind():
    assert weight_of("RIAE1") == 1.0 and weight_of("RIAE2") == 1.0
    assert weight_of("RITAE1") == 0.75 and weight_of("RITAE2_1140") == 0.75
    assert weight_of("RIAVU1") == 0.25
    assert WEIGHTS == {"RIAE": 1.0, "RITAE": 0.75, "RIAVU": 0.25}
    with pytest.raises(ValueError):
        weight_of("IAE1")


def test_ratio_conventions():
    assert ratio(0.0, 0.0) == 1.0
    assert ratio(1.0, 0.0) == math.inf
    assert ratio(3.0, 4.0) == 0.75


def test_controller_against_itself_is_exactly_one():
    sc = load_scenario("pid2018")
    rng = np.random.default_rng(3)
    n = sc.n_steps + 1
    run = _run_table(sc, rng.normal(size=n), rng.normal(size=n), rng.normal(size=n).cumsum(),
                     np.full(n, sc.u0[1]))  # IAVU2 = 0: the 0/0 convention must give 1 as well
    table = relative_table(run, {"self": run}, sc)
    assert (table["self"] == 1.0).all(), table


def test_weights_reproduce_paper_j():
    # The weights, applied to the paper's eight entries, give 0.192 against C1 and 0.289 against
    # C2, within 0.015 of the J the paper prints (the official weights are unknown).
    table = published.table2()
    entries = table.drop(index="J")
    for column, ours in (("vs_c1", 0.192), ("vs_c2", 0.289)):
        j = combined_index(entries[column].to_dict())
        assert j == pytest.approx(ours, abs=5e-4)
        assert abs(j - table.loc["J", column]) < 0.015


def test_indices_on_a_custom_scenario_with_one_window_per_output():
    sc = Scenario(
        name="tiny", duration_s=20.0, Ts_s=0.5,
        initial={"r1": -22.15, "r2": 14.65, "Av_pct": 48.79, "N_Hz": 36.45,
                 "Tsec_evap_in_C": -20.0, "msec_evap_kg_s": 0.064503, "Tsec_cond_in_C": 30.0,
                 "msec_cond_kg_s": 0.15},
        ritae=(), ritae_window_s=5.0,
    )
    n = sc.n_steps + 1
    raw = raw_indices(_run_table(sc, np.ones(n), np.ones(n), np.zeros(n), np.zeros(n)), sc)
    assert list(raw) == ["IAE1", "IAE2", "IAVU1", "IAVU2"]
    assert raw["IAE1"] == pytest.approx(0.5 * 41)
