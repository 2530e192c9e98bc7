"""The stored tuning studies on thirteen schedules (refrig.report.tuning_studies): their files,
the chapter's table of them (re-check replaced by the stored J) and the targets."""

from __future__ import annotations

from types import SimpleNamespace

import pandas as pd
import pytest

from refrig.control.parameters import read_provenance
from refrig.report import tuning_studies as ts


def test_every_study_has_its_files():
    for study in ts.THIRTEEN_SCHEDULE_STUDIES:
        for path in (study.best_file(), study.trials_file(), study.validation_file()):
            assert path.is_file(), path
    assert len({s.key for s in ts.THIRTEEN_SCHEDULE_STUDIES}) == 5


def _stored_recheck(best_file, executor=None, cache_dir=None):
    """The re-check without running: fixed J on pid2018."""
    return SimpleNamespace(per_scenario=[{"scenario": "pid2018", "J_c1": 0.5,
                                          "J_c2": 0.25}])


def test_table_rows_ratios_and_validation():
    paper = {"J vs C2": 0.5, "J vs C1": 1.0}
    table, validation, dist = ts.thirteen_schedule_table(paper, recheck=_stored_recheck)
    labels = [s.label for s in ts.THIRTEEN_SCHEDULE_STUDIES]
    assert table.index.tolist() == labels and table.index.name == "search"
    assert (table["pid2018 / paper, vs C2"] == 0.5).all()
    assert (table["pid2018 / paper, vs C1"] == 0.5).all()
    for study in ts.THIRTEEN_SCHEDULE_STUDIES:
        prov = read_provenance(study.best_file())
        row = table.loc[study.label]
        assert row["trials"] == prov["trials"] and row["objective"] == prov["J_c2"]
        val = pd.read_csv(study.validation_file())
        tuned = val[val.params == "tuned"].J_c2
        assert row["J < 1"] == int((tuned < 1).sum())
        assert row["validation median"] == pytest.approx(tuned.median())
        assert row["median / own pid2018"] == pytest.approx(tuned.median() / 0.25)
    assert set(validation.params) == {*labels, "rmpc-sci default"}
    assert set(dist.index) == set(validation.params)


def test_a_study_with_a_validation_scenario_is_refused(tmp_path):
    study = ts.THIRTEEN_SCHEDULE_STUDIES[0]
    for path in (study.best_file(), study.trials_file(), study.validation_file()):
        (tmp_path / path.name).write_bytes(path.read_bytes())
    best = tmp_path / study.best_file().name
    best.write_text(best.read_text().replace("data/generated/scenarios/training/seed-2001",
                                             "data/generated/scenarios/validation/seed-1001"))
    with pytest.raises(ValueError, match="validation scenario"):
        ts.thirteen_schedule_table({"J vs C2": 1, "J vs C1": 1}, studies=[study],
                                   folder=tmp_path, recheck=_stored_recheck)
    trials = tmp_path / study.trials_file().name
    trials.write_text("\n".join(trials.read_text().splitlines()[:-1]) + "\n")  # one trial less
    with pytest.raises(ValueError, match="trials stored"):
        ts.thirteen_schedule_table({"J vs C2": 1, "J vs C1": 1}, studies=[study],
                                   folder=tmp_path, recheck=_stored_recheck)


@pytest.mark.parametrize("change, met", [
    ({}, True), ({"pid2018 / paper, vs C2": 0.81}, False), ({"pid2018 / paper, vs C1": 0.9}, False),
    ({"validation median": 1.0}, False), ({"median / own pid2018": 1.26}, False),
    ({"pid2018 / paper, vs C2": 0.8, "median / own pid2018": 1.25}, True),
])
def test_targets_met_each_target(change, met):
    row = {"pid2018 / paper, vs C2": 0.5, "pid2018 / paper, vs C1": 0.5,
           "validation median": 0.9, "median / own pid2018": 1.0, **change}
    assert ts.targets_met(row, paper_median=1.0) is met


def test_study_values_names_every_quantity():
    table, _, _ = ts.thirteen_schedule_table({"J vs C2": 0.5, "J vs C1": 1.0},
                                             recheck=_stored_recheck)
    values = ts.study_values(table.loc["rmpc + moves, guarded"])
    assert set(values) == {"pid_c2", "pid_c1", "ratio_c2", "ratio_c1", "med", "med_over_pid",
                           "below1"}
    assert values["pid_c2"] == 0.25 and values["ratio_c1"] == 0.5
    assert isinstance(values["below1"], int)


def test_report_export_map_is_every_modules_public_names():
    import importlib
    import pkgutil

    from refrig import report

    # every module of the package, found on disk, so that a new module cannot be forgotten
    modules = [m.name for m in pkgutil.iter_modules(report.__path__) if not m.name.startswith("_")]
    assert {"results", "beyond", "tuning_studies", "tuning_figures"} <= set(modules)
    public = set()
    for m in modules:
        public |= set(importlib.import_module(f"refrig.report.{m}").__all__)
    beyond = importlib.import_module("refrig.report.beyond")
    final = importlib.import_module("refrig.report.final_test")
    rules = importlib.import_module("refrig.report.baseline_rules")
    sens = importlib.import_module("refrig.report.noise_sensitivity")
    # the beyond study's, the final test's, the C1 comparison's and the sensitivity study's file
    # names and constants are reached as beyond.RUNS_FILE, final_test.RUNS_FILE, ...
    kept_in_module = ({n for n in beyond.__all__ if n.isupper()} - {
        "CONTROLLERS", "LINEAR_CONTROLLERS", "SCI_CANDIDATES"}) | {
        n for n in final.__all__ if n.isupper() and n != "CONTROLLERS"} | {
        n for n in rules.__all__ if n.isupper()} | {n for n in sens.__all__ if n.isupper()}
    assert set(report.__all__) == public - kept_in_module
    for name in set(report.__all__) - {"plot_search_history"}:
        assert getattr(report, name) is not None, name
