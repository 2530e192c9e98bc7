"""The closing chapter's table (refrig.report.conclusions) against the studies it reads.

Two stored studies ran the paper's ``rmpc`` on the 50 validation scenarios independently (the
tuning study and the beyond study): the table's number must be both. The noise study's numbers
must be those of its own summary. A setting a controller was not run in stays empty.
"""

import math
import shutil

import numpy as np
import pandas as pd
import pytest

from refrig.report import beyond, noise_mismatch
from refrig.report.conclusions import HEADLINE, HEADLINE_COLUMNS, headline_table


@pytest.fixture(scope="module")
def table():
    return headline_table()


def test_every_headline_controller_and_setting_is_there(table):
    assert list(table.index) == list(HEADLINE)
    assert list(table.columns) == list(HEADLINE_COLUMNS)
    # counts are of 50 scenarios or variants
    for col in ("validation clean: < 1", "validation noise: < 1", "variants: < 1"):
        counts = table[col].dropna()
        assert ((counts >= 0) & (counts <= 50)).all()


def test_two_independent_studies_give_the_papers_validation_median(table):
    runs, _, _, meta = beyond.load_stored()
    dist = beyond.distribution(runs, [f"seed-{s}" for s in meta["validation_seeds"]])
    row = table.loc["rmpc, the paper's parameters"]
    # the tuning study and the beyond study ran the same runs: same J to the CSV's digits
    assert row["validation clean: median"] == pytest.approx(dist.loc["rmpc", "median J"],
                                                            rel=1e-9)
    assert row["validation clean: < 1"] == dist.loc["rmpc", "J < 1"]


def test_the_noise_numbers_are_the_noise_studys(table):
    stored = noise_mismatch.load_stored()["runs"]
    pid = stored[(stored["scenario"] == "pid2018") & (stored["kind"] == "sensor")]
    for label, (name, _) in HEADLINE.items():
        mean = pid.loc[pid["controller"] == name, "J_c2"].mean()
        assert table.loc[label, "pid2018 noise: mean"] == pytest.approx(mean, rel=1e-12)


def test_a_setting_not_run_is_empty_and_an_early_end_is_not_below_one(tmp_path, table):
    stored = pd.read_csv(noise_mismatch.RUNS_FILE)
    # nmpc-of was not run on the validation scenarios
    assert math.isnan(table.loc["nmpc-of", "validation noise: median"])
    # a copy of the study where one ofmpc-adaptive variant run ended early (no J)
    pick = stored.index[(stored["controller"] == "ofmpc-adaptive")
                        & (stored["kind"] == "variant")][0]
    edited = stored.copy()
    edited.loc[pick, ["J_c2", "J_c1"]] = np.nan
    edited.loc[pick, "ok"] = False
    edited.to_csv(tmp_path / "noise_test_runs.csv", index=False)
    shutil.copy(noise_mismatch.VALIDATION_CLEAN_FILE, tmp_path)  # the rest of the study
    fewer = headline_table(noise_dir=tmp_path)
    before = table.loc["ofmpc-adaptive", "variants: < 1"]
    was_below = stored.loc[pick, "J_c2"] < 1
    assert fewer.loc["ofmpc-adaptive", "variants: < 1"] == before - was_below


def test_against_bound_divides_by_the_bound_and_by_the_causal_bound():
    from refrig.report.conclusions import BOUND_FORMS, against_bound

    bound_J = dict(zip(BOUND_FORMS, (0.3, 0.375, 0.6, 0.75), strict=True))
    t = against_bound({"C1": 3.0, "rmpc": 1.2}, bound_J)
    assert list(t.index) == [*BOUND_FORMS, "C1", "rmpc"]
    assert t.loc["bound", "÷ bound"] == 1.0
    assert t.loc["rmpc", "÷ bound"] == pytest.approx(4.0)
    assert t.loc["rmpc", "÷ bound without preview"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="lacks the form"):
        against_bound({"C1": 2.0}, {"bound": 0.2})


def test_validation_j_is_the_headline_tables_and_the_beyond_studys(table):
    from refrig.report.conclusions import validation_j

    for label, (name, source) in HEADLINE.items():
        if source is None:
            continue
        v = validation_j(source)
        assert v.runs == 50
        assert v.median == table.loc[label, "validation clean: median"]
        assert v.below_1 == table.loc[label, "validation clean: < 1"]
        noisy = validation_j(("noise", name))
        assert noisy.median == pytest.approx(table.loc[label, "validation noise: median"],
                                             rel=1e-12)
        assert noisy.below_1 == table.loc[label, "validation noise: < 1"]
    # against C1: the beyond study's own distribution of J_vs_C1 for the paper's rmpc
    runs, _, _, meta = beyond.load_stored()
    val = runs[(runs["controller"] == "rmpc")
               & runs["scenario"].isin([f"seed-{s}" for s in meta["validation_seeds"]])]
    v1 = validation_j(("beyond", "rmpc"), against="C1")
    assert v1.median == pytest.approx(float(np.nanmedian(val["J_vs_C1"])), rel=1e-12)
    assert v1.below_1 == int((val["J_vs_C1"] < 1).sum())
    # and the tuning study's C1 column for the same runs
    assert validation_j(("tuning", "validation.csv", "paper"), against="C1").median == (
        pytest.approx(v1.median, rel=1e-9))


def test_validation_j_tells_a_controller_not_run_from_a_name_it_does_not_know():
    from refrig.report.conclusions import validation_j

    # nmpc-of ran under noise on pid2018 only
    v = validation_j(("noise", "nmpc-of"))
    assert v.runs == 0 and v.below_1 == 0 and math.isnan(v.median)
    with pytest.raises(ValueError, match="no run of 'nmpc-off'"):
        validation_j(("noise", "nmpc-off"))
    with pytest.raises(ValueError, match="source must be"):
        validation_j(("tuning", "validation.csv"))
    with pytest.raises(ValueError, match="source must be"):
        validation_j(("noise", "ofmpc-adaptive", "4x"))
    # the noise study's own clean validation runs are of VALIDATION_CLEAN only
    with pytest.raises(ValueError, match="no run of 'rmpc tuned'"):
        validation_j(("noise", "rmpc tuned", "clean"))
    with pytest.raises(ValueError, match="against must be"):
        validation_j(("beyond", "rmpc"), against="c3")


def test_validation_table_covers_the_noise_study_and_leaves_unrun_settings_empty(table):
    from refrig.report.conclusions import CLEAN_VALIDATION, validation_table

    # every controller of the noise study has a clean source or an explicit None
    assert list(CLEAN_VALIDATION) == list(noise_mismatch.CONTROLLERS)
    t = validation_table(list(CLEAN_VALIDATION))
    for label, (name, _) in HEADLINE.items():
        for col in ("validation clean: median", "validation noise: median",
                    "validation clean: < 1", "validation noise: < 1"):
            want, got = table.loc[label, col], t.loc[name, col]
            assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(want,
                                                                                 rel=1e-12)
    # C2 against itself: J = 1 on every schedule, so none below 1
    assert t.loc["c2", "validation clean: median"] == pytest.approx(1.0)
    assert t.loc["c2", "validation clean: < 1"] == 0
    # nmpc-of: run on neither; ofmpc-adaptive: clean by the noise study itself
    assert t.loc["nmpc-of"].isna().all()
    clean = noise_mismatch.load_stored()["validation_clean"]
    own = clean[clean["controller"] == "ofmpc-adaptive"]["J_c2"]
    assert len(own) == 50
    assert t.loc["ofmpc-adaptive", "validation clean: median"] == pytest.approx(own.median(),
                                                                                rel=1e-12)
    assert t.loc["ofmpc-adaptive", "validation clean: < 1"] == int((own < 1).sum())
    assert t.loc["ofmpc-adaptive", "validation noise: < 1"] >= 0
    with pytest.raises(ValueError, match="not controllers of the noise study"):
        validation_table(["rmpc", "rmpc-tuned"])
