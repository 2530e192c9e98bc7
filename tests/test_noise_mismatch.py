"""The stored noise-and-mismatch study's tables, figures and re-check
(refrig.report.noise_mismatch), on a small table of real runs of the 300-s test scenario."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.noise import NOISE_LEVELS
from refrig.benchmark.uncertainty import Condition, condition_of_row, run_conditions
from refrig.report import noise_mismatch as nm

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
SENSOR = NOISE_LEVELS["sensor"].sigma


@pytest.fixture(scope="module")
def table():
    conds = [Condition(SCENARIO), Condition(SCENARIO, SENSOR, 11), Condition(SCENARIO, SENSOR, 12)]
    return run_conditions({"rmpc": ("rmpc", {"N_u": 3})}, conds, progress=False)


def test_rows_rebuild_their_condition(table):
    for _, row in table.iterrows():
        cond = condition_of_row(row.to_dict())
        assert Path(cond.scenario) == Path(SCENARIO).resolve() or cond.scenario == SCENARIO
        assert cond.seed == (None if pd.isna(row["seed"]) else int(row["seed"]))
        assert cond.kind == row["kind"]


def test_j_table_is_mean_and_spread_over_the_seeds(table):
    jt = nm.j_table(table, "J_c2", scenario=None)
    assert list(jt.index) == ["c1", "c2", "rmpc"] and list(jt.columns) == ["clean", "sensor"]
    noisy = table[(table["controller"] == "rmpc") & (table["kind"] == "sensor")]["J_c2"]
    assert jt.loc["rmpc", "sensor"] == f"{noisy.mean():.3f} ± {noisy.std(ddof=0):.3f}"
    # one clean run: no spread shown; C2 against itself is 1
    assert jt.loc["c2", "clean"] == "1.000"


def test_j_contributions_are_the_entries_whose_weighted_mean_is_j(table):
    scenario = table["scenario"].iloc[0]
    parts = nm.j_contributions(table, ["rmpc", "c1"], kind="clean", scenario=scenario)
    clean = table[table["kind"] == "clean"].set_index("controller")
    # the shares add up to the J the runs stored, against C2 (C1's too)
    for label in ("rmpc", "c1"):
        assert parts[f"{label}: share"].sum() == pytest.approx(clean.loc[label, "J_c2"],
                                                               rel=1e-12)
        assert parts.loc["RIAE1", label] == pytest.approx(
            clean.loc[label, "IAE1"] / clean.loc["c2", "IAE1"], rel=1e-12)
    # the entries are the scenario's: IAE, one ITAE per window, IAVU, with their weights
    assert parts.index[0] == "RIAE1" and parts.index[-1] == "RIAVU2"
    assert set(parts["weight"]) == {1.0, 0.75, 0.25}
    with pytest.raises(ValueError, match="'c2' has 2 runs of kind 'sensor'"):
        nm.j_contributions(table, ["rmpc"], kind="sensor", scenario=scenario)


def test_recheck_agrees_with_the_table_and_catches_a_change(table, tmp_path):
    stored = pd.read_csv(_csv(table, tmp_path))
    i = int(stored.index[(stored["controller"] == "rmpc") & (stored["kind"] == "sensor")][0])
    entries = {"rmpc": ("rmpc", {"N_u": 3})}
    ok = nm.recheck(stored, [("rmpc", i)], controllers=entries)
    assert ok["agree"].all() and set(ok["column"]) == set(nm.RECHECK_COLUMNS)
    stored.loc[i, "J_c2"] *= 1.001
    bad = nm.recheck(stored, [("rmpc", i)], controllers=entries)
    assert not bad.set_index("column").loc["J_c2", "agree"]
    with pytest.raises(ValueError, match="is 'c1', not 'rmpc'"):
        nm.recheck(stored, [("rmpc", 0)], controllers=entries)


def _csv(table, tmp_path):
    path = tmp_path / "runs.csv"
    table.to_csv(path, index=False, float_format="%.10g")
    return path


def test_figures_draw(table):
    runs = table.assign(scenario="pid2018")
    fig = nm.plot_j_distributions(runs, "J_c2", labels=["c1", "rmpc"])
    assert len(fig.axes) == 5
    rec = pd.DataFrame({"t": np.arange(10.0), "u2": np.linspace(30, 40, 10)})
    fig2 = nm.plot_input_activity({"a": rec, "b": rec.assign(u2=rec["u2"] + 1)})
    assert len(fig2.axes[0].lines) == 2


def test_study_controllers_read_their_files():
    name, params = nm.controller_params("rmpc tuned")
    assert name == "rmpc" and "W_du" in params
    assert nm.controller_params("c1") == ("c1", {})


def test_mechanism_table_means_per_kind():
    rows = []
    for i, label in enumerate(nm.MECHANISMS):
        rows += [{"controller": label, "kind": "clean", "J_c2": 1.0 + i, "J_c1": 9.0,
                  "RIAVU2_c1": 9.0}]
        rows += [{"controller": label, "kind": "sensor", "J_c2": j, "J_c1": 2 * j,
                  "RIAVU2_c1": 3 * j} for j in (0.5 + i, 0.7 + i)]
    rows.append({"controller": "other", "kind": "sensor", "J_c2": 99.0, "J_c1": 99.0,
                 "RIAVU2_c1": 99.0})
    # the variant rows: one run ended early (no J), one variant unreachable (left out)
    for label in nm.VARIANT_MECHANISMS:
        rows += [{"controller": label, "kind": "variant", "J_c2": j, "ok": ok,
                  "unreachable": unreach}
                 for j, ok, unreach in ((0.4, True, False), (0.8, True, False),
                                        (np.nan, False, False), (np.nan, False, True))]
    table = pd.DataFrame(rows)
    table["ok"] = table["ok"].fillna(True).astype(bool)
    table["unreachable"] = table["unreachable"].fillna(False).astype(bool)
    table = nm.mechanism_table(table)
    assert list(table.index) == list(nm.MECHANISMS)
    first = table.iloc[0]
    assert first["J vs C2, clean"] == 1.0
    assert first["J vs C2, noise"] == pytest.approx(0.6)
    assert first["J vs C1, noise"] == pytest.approx(1.2)
    assert first["IAVU of N / C1's, noise"] == pytest.approx(1.8)
    assert np.isnan(first["J vs C2, variants"]) and first["variants ended early"] is None
    on_variants = table.loc[nm.VARIANT_MECHANISMS[1]]
    assert on_variants["J vs C2, variants"] == pytest.approx(0.6)
    assert on_variants["variants ended early"] == 1


def test_ended_at_reads_the_time_of_the_runs_that_ended_early():
    rows = pd.DataFrame({"ok": [True, False, False], "error": [
        "", "PartialRunError: plant left its valid region in the step from t = 844 s (...)",
        "PartialRunError: plant left its valid region in the step from t = 13.5 s (...)"]})
    assert nm.ended_at_s(rows).tolist() == [844.0, 13.5]
    assert nm.ended_at_s(rows.iloc[:1]).empty


def test_validation_clean_runs_the_test_sets_validation_scenarios_clean():
    from refrig.benchmark.uncertainty import set_conditions

    clean = nm.validation_clean_conditions()
    noisy = [c for c in set_conditions("test", kinds=("sensor",)) if c.scenario != "pid2018"]
    assert len(clean) == 50
    assert [c.scenario for c in clean] == [c.scenario for c in noisy]
    assert {c.kind for c in clean} == {"clean"}
    assert all(c.plant_params is None and c.seed is None for c in clean)
    # the controllers run there clean are the noise study's and no other study has them clean
    from refrig.report.conclusions import CLEAN_VALIDATION

    assert set(nm.VALIDATION_CLEAN) <= set(nm.CONTROLLERS)
    assert all(CLEAN_VALIDATION[lab][0] == "noise" for lab in nm.VALIDATION_CLEAN)


def test_stored_clean_validation_runs_are_whole_and_of_the_stored_parameter_files():
    from refrig.files import file_sha256
    from refrig.paths import REPO_ROOT

    study = nm.load_stored()
    clean, meta = study["validation_clean"], study["meta"]
    assert meta["clean_on_validation"] == list(nm.VALIDATION_CLEAN)
    for label in nm.VALIDATION_CLEAN:
        rows = clean[clean["controller"] == label]
        assert len(rows) == 50 and rows["ok"].all() and (rows["kind"] == "clean").all()
        assert rows["solver_failures"].fillna(0).sum() == 0
    # the study is of the parameter files stored beside it (a file edited after the study, even
    # by its comments, is caught here and asks for `refrig data noise`)
    for label, (_, path) in nm.CONTROLLERS.items():
        want = None if path is None else file_sha256(REPO_ROOT / path)
        assert meta["controllers"][label]["sha256"] == want, label
    # C2, the reference of J, is 1 on every schedule
    assert np.allclose(clean[clean["controller"] == "c2"]["J_c2"], 1.0)


def test_the_best_controller_is_the_design_chosen_on_the_selection_set():
    from refrig.paths import REPO_ROOT
    from refrig.report import noise_designs as nd

    designs = nd.design_table()
    chosen = designs["selection: mean"].idxmin()
    name, path = nm.CONTROLLERS[nm.BEST]
    assert name == designs.loc[chosen, "controller"]
    assert REPO_ROOT / path == nd.design_files(chosen)["best"]
    # its mechanisms are taken away from it, the first of them its integral
    assert nm.MECHANISMS[nm.BEST] == (nm.BEST, {})
    assert nm.MECHANISMS["  no superheat integral"] == (nm.BEST, {"K_I": (0.0, 0.0)})
    assert nm.BEST in nm.VALIDATION_CLEAN
