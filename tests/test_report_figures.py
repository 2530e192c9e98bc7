"""The plant chapter's failure kinds and the tuning chapter's grid heat map (refrig.report)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from refrig.report.guideline_figures import plot_grid_heat
from refrig.report.plant_figures import failure_kind, failure_kinds


def test_failure_kinds_counts_each_kind_once():
    msgs = ["h leaves the property fits", "zone 2 vanishes", "the zone vanishes", "diverged"]
    assert [failure_kind(m) for m in msgs] == [
        "a state leaves the property fits", "a zone vanishes", "a zone vanishes",
        "no convergence / the dynamics leave the valid region"]
    kinds = failure_kinds(msgs)
    assert kinds.iloc[0] == 2 and kinds.index[0] == "a zone vanishes" and kinds.sum() == 4
    assert failure_kinds([]).empty


def test_grid_heat_outlines_identity_and_best_cell():
    values = [0.5, 1.0, 2.0]
    rows = [{"W_y_1": a, "W_y_2": b, "ok": True, "J_c2": 1.0 + a - 0.1 * b}
            for a in values for b in values]
    table = pd.DataFrame(rows)
    fig, ax = plt.subplots()
    im = plot_grid_heat(ax, table, "W_y", "J_c2")
    np.testing.assert_allclose(im.get_array(), table.pivot(index="W_y_1", columns="W_y_2",
                                                            values="J_c2").to_numpy())
    edges = {p.get_edgecolor()[:3]: p.get_xy() for p in ax.patches}
    assert edges[(0.0, 0.0, 0.0)] == (0.5, 0.5)  # identity (1, 1): row 1, column 1
    assert edges[(1.0, 1.0, 1.0)] == (1.5, -0.5)  # best: W_y = (0.5, 2), row 0, column 2
    assert ax.get_title() == "J vs C2 over the W_y grid" and len(ax.texts) == 9
    plt.close(fig)


def test_step_table_ends_at_the_new_steady_states():
    from refrig.plant.model import default_plant
    from refrig.plant.signals import D0, U0
    from refrig.report.plant_figures import step_table

    plant = default_plant()
    ss = plant.steady_state(U0, D0)
    responses, table = step_table(plant, ss, {"av": [2.0], "n": [-1.0]})
    assert list(responses) == [("av", 2.0), ("n", -1.0)]
    assert table[["input", "step"]].values.tolist() == [["av", 2.0], ["n", -1.0]]
    for (name, s), df in responses.items():
        row = table[(table["input"] == name) & (table["step"] == s)].iloc[0]
        assert row["ΔTSH (K)"] == df["TSH_K"].iloc[-1] - ss.y[1]
    # opening the valve lowers the superheat; slowing the compressor warms the glycol outlet
    assert table["ΔTSH (K)"].iloc[0] < 0 and table["ΔTsec_evap_out (K)"].iloc[1] > 0
    # a response too short to settle is refused
    with pytest.raises(ValueError, match="has not settled"):
        step_table(plant, ss, {"av": [5.0]}, duration_s=80.0)


@pytest.mark.parametrize("stacked", [False, True])
def test_plot_runs_draws_every_run_with_references_and_limits(stacked):
    from refrig.plant.signals import U_MAX, U_MIN
    from refrig.report.benchmark_figures import plot_runs

    t = np.arange(5.0)
    run = pd.DataFrame({"t": t, "r1": 1.0, "r2": 2.0, "y1": t, "y2": 2 * t, "u1": 50.0,
                        "u2": 40.0})
    fig = plot_runs({"a": run, "b": run.assign(y1=-t)}, stacked=stacked)
    axes = fig.axes
    assert len(axes) == 4
    # stacked: one column (every panel spans the width); grid: two columns
    lefts = {round(ax.get_position().x0, 3) for ax in axes}
    assert len(lefts) == (1 if stacked else 2)
    outputs = [ax for ax in axes if ax.get_ylabel() and len(ax.get_lines()) >= 3]
    assert len(outputs) >= 2  # reference + both runs on each output panel
    limits = sorted(line.get_ydata()[0] for ax in axes for line in ax.get_lines()
                    if line.get_linestyle() == "--")
    assert limits == sorted([U_MIN[0], U_MAX[0], U_MIN[1], U_MAX[1]])
    plt.close(fig)


def test_plot_fits_draws_each_response_with_its_fit():
    from fakes import FakeFOPDTPlant

    from refrig.benchmark.baselines import TuningRule, tune_c1
    from refrig.report.benchmark_figures import plot_step_fits

    b = tune_c1(FakeFOPDTPlant(), TuningRule(c1_loop1_model="loop2-closed"))
    fig = plot_step_fits(b, [("Tsec_evap_out_C <- N_Hz", "N_Hz", 0),
                        ("Tsec_evap_out_C <- N_Hz, TSH loop closed", "N_Hz, TSH loop closed", 0)],
                    t_max_s=100.0)
    assert len(fig.axes) == 2
    for ax in fig.axes:
        plant, fit = ax.get_lines()
        assert len(plant.get_xdata()) == 101  # the samples up to t_max_s
        # the fake plant is exactly FOPDT: the fit passes through the samples at the end
        assert fit.get_ydata()[-1] == pytest.approx(plant.get_ydata()[-1], rel=1e-3)
        assert "R² = 1.00" in ax.get_legend().get_texts()[1].get_text()
    plt.close(fig)


def test_baseline_rules_summary_reads_each_comparison():
    from refrig.report import baseline_rules

    raw = {"IAE1": 2.0, "IAE2": 4.0, "ITAE1": 8.0, "ITAE2_540": 1.0, "IAVU1": 3.0, "IAVU2": 5.0}
    rows = []
    for scenario, scale in (("pid2018", 1.0), ("seed-1001", 2.0), ("seed-1002", 0.5)):
        for controller, j_c1, j_c2, f in (("c1", 1.0, 2.0, 1.0), ("c2", 0.5, 1.0, scale),
                                          ("c1-open-loop", 0.9 * scale, 1.8, 2.0)):
            rows.append({"controller": controller, "scenario": scenario, "ok": True,
                         "J_c1": j_c1, "J_c2": j_c2, **{k: v * f for k, v in raw.items()},
                         "ITAE2_840": np.nan})
    table = baseline_rules.summary(pd.DataFrame(rows))
    other = table.loc["c1-open-loop vs C1"]
    assert other["pid2018"] == pytest.approx(0.9)
    assert other["validation: median"] == pytest.approx((1.8 + 0.45) / 2)
    assert other["validation: < 1"] == 1 and other["validation: runs"] == 2
    assert table.loc["C2 vs C1", "validation: median"] == pytest.approx(0.5)
    # C2 against the open-loop C1 from the raw indices: every entry of C2 is scale / 2 times
    # the open-loop C1's (the NaN window is not an index of that scenario), so J is scale / 2
    assert table.loc["C2 vs c1-open-loop", "pid2018"] == pytest.approx(0.5)
    assert table.loc["C2 vs c1-open-loop", "validation: median"] == pytest.approx(
        (2.0 / 2 + 0.5 / 2) / 2)
    with pytest.raises(ValueError, match="'seed-9999' is not in the stored comparison"):
        baseline_rules.recheck(pd.DataFrame(rows), "seed-9999")
