"""The study helpers of 'Beyond the paper': segment end errors, the distribution table, the CLI's
argument checks and the stored result's shape."""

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
    (["--workers", "0"], "--workers"),
])
def test_cli_refuses_bad_arguments(argv, match, capsys):
    with pytest.raises(SystemExit):
        beyond.main(argv)
    assert match in capsys.readouterr().err


def test_stored_study_is_complete():
    runs, segments, meta = beyond.load_stored()
    assert meta["validation_seeds"] == list(beyond.VALIDATION_SEEDS)
    expected = {"pid2018", "capacity-stress", *(f"seed-{s}" for s in beyond.VALIDATION_SEEDS)}
    assert set(runs["scenario"]) == expected
    for c in beyond.LINEAR_CONTROLLERS:
        assert (runs["controller"] == c).sum() == len(expected)
    nmpc = set(runs.loc[runs["controller"] == "nmpc", "scenario"])
    assert nmpc == {"pid2018", "capacity-stress",
                    *(f"seed-{s}" for s in meta["nmpc_validation_seeds"])}
    assert set(segments["controller"]) == set(beyond.CONTROLLERS)
    assert beyond.NMPC_RUN_FILE.exists()
    # every controller ran every scenario of the stored study to the end
    crashed = runs.loc[~runs["ok"].astype(bool), ["scenario", "controller"]]
    assert crashed.empty, crashed


def test_sci_defaults_are_the_stored_comparisons_choice():
    from refrig.control.rmpc_variants import SCI_TOL_RATIO, make_rmpc_sci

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
