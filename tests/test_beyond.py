"""The study helpers of 'Beyond the paper': segment end errors, the distribution table, the long
index table, the argument checks of ``refrig data beyond`` and the stored result's shape."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from refrig.benchmark.scenario import load_scenario
from refrig.report import beyond

SHORT = Path(__file__).parent / "data" / "short_two_events.toml"


def test_segment_end_errors_by_hand():
    scenario = load_scenario(SHORT)  # events at 50 and 150 s, 300 s long
    t = np.arange(0.0, 301.0)
    e1 = np.where(t < 50, 0.0, np.where(t < 150, 1.0, 2.0))
    e1[40:50] = 0.5  # the last 10 samples of segment 0
    run = pd.DataFrame({"t": t, "r1": e1, "y1": 0.0, "r2": 0.0, "y2": -t / 100})
    ends = beyond.segment_end_errors(run, scenario)
    assert ends["segment"].tolist() == [0, 1, 2]
    np.testing.assert_allclose(ends["e1"], [0.5, 1.0, 2.0])
    # e2 = t / 100: mean over samples 40..49, 140..149 and 291..300 (the run's end included)
    np.testing.assert_allclose(ends["e2"], [0.445, 1.445, 2.955])


def test_distribution_counts():
    runs = pd.DataFrame({
        "scenario": ["a", "b", "c", "a"], "controller": ["x", "x", "x", "y"],
        "ok": [True, True, False, True], "J_vs_C2": [0.5, 1.5, np.nan, 0.9],
        "solver_failures": [0, 2, 1, 0], "median_step_ms": [1.0, 3.0, np.nan, 2.0],
        "max_step_ms": [5.0, 7.0, np.nan, 4.0]})
    d = beyond.distribution(runs)
    assert d.loc["x", "runs"] == 3 and d.loc["x", "crashes"] == 1
    assert d.loc["x", "solver failures"] == 3 and d.loc["x", "J < 1"] == 1
    assert d.loc["x", "median J"] == 1.0 and d.loc["x", "worst J"] == 1.5
    assert d.loc["x", "worst step (ms)"] == 7.0 and d.loc["y", "median J"] == 0.9
    assert beyond.distribution(runs, ["a"]).loc["x", "runs"] == 1


@pytest.mark.parametrize("argv, match", [
    (["--seeds", "0"], "--seeds"), (["--seeds", "5", "--nmpc-seeds", "6"], "--nmpc-seeds"),
    (["--workers", "0"], "--workers"), (["--validation-controllers", "pid"], "pid"),
])
def test_cli_refuses_bad_arguments(argv, match, capsys):
    from refrig.cli.main import main

    assert main(["data", "beyond", *argv]) == 2
    assert match in capsys.readouterr().err


def test_stored_command_is_given_without_the_cache_folder():
    from refrig.cli.data import _beyond_command

    argv = ["data", "beyond", "--workers", "2", "--cache-dir", "/tmp/x", "--seeds", "3"]
    assert _beyond_command(argv) == "refrig data beyond --workers 2 --seeds 3"


def _wide_and_long():
    runs = pd.DataFrame({"scenario": ["a", "a", "b"], "controller": ["x", "y", "x"],
                         "ok": [True, False, True], "J_vs_C2": [0.5, np.nan, 2.0]})
    indices = pd.DataFrame({"scenario": ["a", "a", "b", "b"], "controller": ["x", "x", "x", "x"],
                            "index": ["RIAE1", "RITAE2_540", "RIAE1", "RITAE2_100"],
                            "vs_C2": [0.25, 3.0, 1.5, 0.125]})
    return runs, indices


def test_wide_indices_one_column_per_index_nan_where_a_run_has_none():
    runs, indices = _wide_and_long()
    wide = beyond.wide_indices(runs, indices)
    assert wide.columns.tolist() == ["scenario", "controller", "ok", "J_vs_C2", "RIAE1_vs_C2",
                                     "RITAE2_540_vs_C2", "RITAE2_100_vs_C2"]
    np.testing.assert_array_equal(wide["RIAE1_vs_C2"], [0.25, np.nan, 1.5])
    np.testing.assert_array_equal(wide["RITAE2_100_vs_C2"], [np.nan, np.nan, 0.125])
    with pytest.raises(ValueError, match="twice"):
        beyond.wide_indices(runs, pd.concat([indices, indices.iloc[:1]]))


def test_long_indices_inverts_wide_indices_in_the_scenarios_order():
    runs, _ = _wide_and_long()
    scenario = load_scenario(SHORT)
    keys = ["RIAE1", "RIAE2", *(f"R{k}" for k in scenario.ritae_keys()), "RIAVU1", "RIAVU2"]
    indices = pd.DataFrame({"scenario": "a", "controller": "x", "index": keys[::-1],
                            "vs_C2": np.arange(len(keys), dtype=float)})
    wide = beyond.wide_indices(runs[runs["scenario"] == "a"], indices)
    back = beyond.long_indices(wide, {"a": SHORT})
    assert back["index"].tolist() == keys  # the order run_study writes
    pd.testing.assert_frame_equal(back.set_index("index").loc[keys[::-1]].reset_index()[
        list(beyond.INDEX_COLUMNS)], indices)
    wide.loc[0, "RIAE2_vs_C2"] = np.nan  # a run with a part of its scenario's indices
    with pytest.raises(ValueError, match="not those of its scenario"):
        beyond.long_indices(wide, {"a": SHORT})


def test_convert_wide_runs_round_trip(tmp_path):
    runs, _ = _wide_and_long()
    scenario = load_scenario(SHORT)
    keys = ["RIAE1", "RIAE2", *(f"R{k}" for k in scenario.ritae_keys()), "RIAVU1", "RIAVU2"]
    runs = runs.assign(scenario="short_two_events", controller=["x", "y", "z"])
    wide = runs.copy()
    for i, k in enumerate(keys):
        wide[f"{k}_vs_C2"] = [0.1 * (i + 1) / 3, np.nan, 7.0 + i]
    text = wide.to_csv(index=False, float_format="%.10g")
    (tmp_path / "beyond_runs.csv").write_text(text)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(beyond, "_scenario_paths", lambda labels: dict.fromkeys(labels, SHORT))
        new_runs, indices = beyond.convert_wide_runs(tmp_path)
        assert len(indices) == 2 * len(keys) and "RIAE1_vs_C2" not in new_runs
        stored = pd.read_csv(tmp_path / "beyond_runs.csv", keep_default_na=False, na_values=[""])
        assert stored.columns.tolist() == runs.columns.tolist()
        back = beyond.wide_indices(stored, pd.read_csv(tmp_path / "beyond_indices.csv"))
        assert back.to_csv(index=False, float_format="%.10g") == text
        with pytest.raises(ValueError, match="already in the long format"):
            beyond.convert_wide_runs(tmp_path)


def test_index_medians_by_outcome_groups_the_windows():
    runs, indices = _wide_and_long()
    table = beyond.index_medians_by_outcome(runs, indices, ["x"], ["a", "b"])
    assert table.index.tolist() == [("x", "J >= 1 (1)"), ("x", "J < 1 (1)")]
    assert table.loc[("x", "J < 1 (1)"), "RITAE2 (all windows)"] == 3.0
    assert table.loc[("x", "J >= 1 (1)"), "RIAE1"] == 1.5


def test_store_study_writes_every_file_and_names_the_study(tmp_path):
    runs, indices = _wide_and_long()
    segments = pd.DataFrame({"scenario": ["a"], "controller": ["x"], "segment": [0]})
    run = pd.DataFrame({c: [0.0] for c in beyond.RUN_COLUMNS})
    written = beyond.store_study(runs, indices, segments, {"command": "c"}, run, tmp_path)
    assert {p.name for p in written} == {f.name for f in (
        beyond.RUNS_FILE, beyond.INDICES_FILE, beyond.SEGMENTS_FILE, beyond.META_FILE,
        beyond.NMPC_RUN_FILE)}
    r, i, s, meta = beyond.load_stored(tmp_path)
    assert meta == {"study": beyond.STUDY, "command": "c"}
    pd.testing.assert_frame_equal(i, indices)
    assert len(r) == len(runs) and len(s) == 1


def test_stored_study_is_complete():
    runs, indices, segments, meta = beyond.load_stored()
    assert meta["study"] == beyond.STUDY and meta["command"].startswith("refrig data beyond")
    assert meta["validation_seeds"] == list(beyond.VALIDATION_SEEDS)
    expected = {"pid2018", "capacity-stress", *(f"seed-{s}" for s in beyond.VALIDATION_SEEDS)}
    assert set(runs["scenario"]) == expected
    for c in beyond.LINEAR_CONTROLLERS:
        assert (runs["controller"] == c).sum() == len(expected)
    nmpc = set(runs.loc[runs["controller"] == "nmpc", "scenario"])
    assert nmpc == {"pid2018", "capacity-stress",
                    *(f"seed-{s}" for s in meta["nmpc_validation_seeds"])}
    assert set(segments["controller"]) == set(beyond.CONTROLLERS)
    # one row per run and index: every completed run has its scenario's indices
    ok = runs[runs["ok"].astype(bool)]
    per_run = indices.groupby(["scenario", "controller"]).size()
    assert len(per_run) == len(ok) and not indices.duplicated(
        ["scenario", "controller", "index"]).any()
    assert (per_run.loc[list(zip(ok["scenario"], ok["controller"]))] >= 8).all()
    assert beyond.NMPC_RUN_FILE.exists()
    # every controller ran every scenario of the stored study to the end
    crashed = runs.loc[~runs["ok"].astype(bool), ["scenario", "controller"]]
    assert crashed.empty, crashed


def test_sci_defaults_are_the_stored_comparisons_choice():
    from refrig.control.options import SCI_TOL_RATIO
    from refrig.control.rmpc_variants import make_rmpc_sci

    table = pd.read_csv(beyond.SCI_CANDIDATES_FILE)
    names = [beyond.sci_candidate_name(w, r) for w, r in beyond.SCI_CANDIDATES]
    assert list(dict.fromkeys(table["params"])) == names
    from refrig.benchmark.scenario import training_scenarios

    training = {p.stem for p in training_scenarios()}
    assert set(table["scenario"]) == {"pid2018", *training}
    assert not any(s.startswith("seed-10") for s in table["scenario"])  # no validation seed
    assert table["J_c2"].notna().all()
    default = make_rmpc_sci()
    assert beyond.choose_sci_candidate(table) == beyond.sci_candidate_name(
        default.settle_window, SCI_TOL_RATIO)


def test_compare_sci_candidates_runs_rmpc_sci_with_each_setting():
    scenario = str(Path(__file__).parent / "data" / "short_two_events.toml")
    cands = ((15, 0.4), (5, 0.0))  # the second: tolerance 0, the paper's law
    table = beyond.compare_sci_candidates([scenario], cands, plant="fakes:FakeFOPDTPlant",
                                          cache=False)
    assert list(table["params"]) == ["15 s, 0.4 e_th", "5 s, 0 e_th"]
    assert table["J_c2"].notna().all() and (table["fail_reason"] == "").all()


def test_compare_runs_tolerance_nan_and_missing_pairs():
    stored = pd.DataFrame({"scenario": ["s", "s"], "controller": ["a", "b"],
                           "J_vs_C1": [np.nan, 1.0], "J_vs_C2": [0.5, 2.0]})
    fresh = stored.assign(J_vs_C2=[0.5 * (1 + 1e-7), 2.0 * (1 + 1e-5)])
    table = beyond.compare_runs([("s", "a"), ("s", "b")], stored, fresh, ["J_vs_C1", "J_vs_C2"])
    assert table["agrees"].tolist() == [True, True, True, False]  # NaN = NaN; 1e-5 > 1e-6
    with pytest.raises(ValueError, match="exactly once"):
        beyond.compare_runs([("s", "c")], stored, fresh)


def test_cli_needs_an_out_folder_for_a_plant_file(capsys):
    from refrig.cli.main import main

    variant = Path(__file__).parents[1] / "data" / "generated" / "plants" / "variant-0101.toml"
    assert main(["data", "beyond", "--plant-params", str(variant)]) == 2
    assert "--out" in capsys.readouterr().err
    with pytest.raises(ValueError, match="nominal plant's"):
        beyond.run_and_store(1, 0, ("c1",), plant_params=variant)


def test_study_on_a_plant_file_is_the_conditions_runs_on_it():
    """run_study on a plant file gives J against C2 as run_conditions does on the same file
    (the two paths start the variant and run the references each their own way)."""
    from refrig.benchmark.uncertainty import Condition, run_conditions

    variant = Path(__file__).parents[1] / "data" / "generated" / "plants" / "variant-0101.toml"
    runs, _, segments = beyond.run_study([SHORT], ["c1"], plant_params=variant, progress=False)
    other = run_conditions({}, [Condition(str(SHORT), plant_params=str(variant))],
                           progress=False)
    j = runs.set_index("controller")["J_vs_C2"]
    ref = other.set_index("controller")["J_c2"]
    assert j["c2"] == 1.0
    assert j["c1"] == pytest.approx(ref["c1"], rel=1e-12)
    nominal, _, _ = beyond.run_study([SHORT], ["c1"], progress=False)
    # the variant is another plant: C1 against C2 differs from the nominal plant's
    assert abs(nominal.set_index("controller")["J_vs_C2"]["c1"] - j["c1"]) > 1e-3
    assert segments["reachable"].all()
