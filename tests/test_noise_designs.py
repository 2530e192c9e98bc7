"""The designs for noise side by side (refrig.report.noise_designs): the table is the stored
searches' and selections', a chosen trial that is not the selection's is refused, and a search's
best trial re-run on a training condition gives its stored J (and a changed J is caught)."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from refrig.control.parameters import read_provenance
from refrig.report import noise_designs as nd


def test_design_table_is_the_stored_searches_and_selections():
    table = nd.design_table()
    assert list(table.index) == list(nd.DESIGNS)
    for controller in nd.DESIGNS:
        files = nd.design_files(controller)
        best, search = read_provenance(files["best"]), read_provenance(files["search"])
        row = table.loc[controller]
        assert row["chosen trial"] == int(best["trial"])
        assert row["selection: mean"] == pytest.approx(best["selection_mean_J_c2"], rel=1e-9)
        assert row["selection: worst"] == pytest.approx(best["selection_max_J_c2"], rel=1e-9)
        assert row["training: best J"] == search["J_c2"] and row["trials"] == search["trials"]
        # the per-kind means average to the mean when every kind has as many conditions
        kinds = row[["selection: clean", "selection: noise", "selection: variants"]]
        assert kinds.min() <= row["selection: mean"] <= kinds.max()


def test_a_chosen_trial_that_is_not_the_selections_is_refused(tmp_path):
    for controller in nd.DESIGNS:
        for path in nd.design_files(controller).values():
            shutil.copy(path, tmp_path)
    files = nd.design_files("rmpc-sci-kalman", tmp_path)
    sel = pd.read_csv(files["selection"])
    chosen = int(read_provenance(files["best"])["trial"])
    other = sel.index[sel["trial"] != chosen][0]
    sel.loc[other, "mean_J_c2"] = sel["mean_J_c2"].min() / 2
    sel.to_csv(files["selection"], index=False)
    with pytest.raises(ValueError, match=f"trial {chosen} is not the one"):
        nd.design_table(tmp_path)


def test_unknown_design_and_condition_are_refused():
    with pytest.raises(ValueError, match="is not a design for noise .designs: ofmpc-adaptive"):
        nd.design_files("rmpc-sci")
    with pytest.raises(ValueError, match=r"index = 99: must be an integer in \[0, 19\]"):
        nd.recheck_training("ofmpc-adaptive", 99)


def test_recheck_training_reproduces_the_stored_J_and_catches_a_change(tmp_path):
    check = nd.recheck_training("rmpc-sci-kalman", 0)
    assert check["agree"], check
    # the adaptive design on a noisy condition: its filter switches during the run
    check = nd.recheck_training("rmpc-sci-adaptive", 4)
    assert check["agree"] and check["condition"]["noise_seed"] is not None, check
    # the same search file with its first stored J changed by one part in a thousand
    for controller in nd.DESIGNS:
        for path in nd.design_files(controller).values():
            shutil.copy(path, tmp_path)
    path = nd.design_files("rmpc-sci-kalman", tmp_path)["search"]
    stored = read_provenance(path)["per_condition"][0]["J_c2"]
    text = path.read_text()
    assert text.count(f"J_c2 = {stored!r}") == 1
    path.write_text(text.replace(f"J_c2 = {stored!r}", f"J_c2 = {stored * 1.001!r}"))
    assert not nd.recheck_training("rmpc-sci-kalman", 0, folder=tmp_path)["agree"]


def _copy_searches(tmp_path):
    for path in [*nd.design_files("ofmpc-adaptive").values(), *nd.clean_search_files().values()]:
        shutil.copy(path, tmp_path)


def test_the_clean_search_is_the_designs_search_without_noise_or_variants():
    clean = nd.clean_search_check()
    design = read_provenance(nd.design_files("ofmpc-adaptive")["search"])
    assert clean["scenarios"] == design["scenarios"] and len(clean["scenarios"]) == 4
    assert "noise" not in clean and not clean.get("plant_files")
    # one clean nominal condition per schedule, whose mean is the search's J
    assert "per_condition" not in clean and len(clean["per_scenario_J_c2"]) == 4
    assert sum(clean["per_scenario_J_c2"]) / 4 == pytest.approx(clean["J_c2"], rel=1e-12)
    # its best trial is in its trials table, with the J it stores
    trials = pd.read_csv(nd.clean_search_files()["trials"])
    best = trials.set_index("number").loc[int(clean["trial"])]
    assert best["J_c2"] == pytest.approx(clean["J_c2"], rel=1e-12)
    assert best["J_c2"] == trials.loc[trials["state"] == "COMPLETE", "J_c2"].min()


@pytest.mark.parametrize(("old", "new", "field"), [
    ("seed = 0", "seed = 1", "seed"),
    ("trials = 100", "trials = 50", "trials"),
    ("[provenance]", "[provenance]\nnoise = [0.05, 0.1]", "noise"),
])
def test_a_clean_search_that_differs_from_the_designs_is_refused(tmp_path, old, new, field):
    _copy_searches(tmp_path)
    path = nd.clean_search_files(tmp_path)["search"]
    text = path.read_text()
    assert text.count(f"\n{old}\n") == 1, old
    path.write_text(text.replace(f"\n{old}\n", f"\n{new}\n"))
    with pytest.raises(ValueError, match=f"provenance {field} = "):
        nd.clean_search_check(tmp_path)


def test_reachable_means_leave_out_the_unreachable_variants():
    table = pd.DataFrame({
        "controller": ["a", "a", "a", "a", "b"],
        "kind": ["clean", "sensor", "variant", "variant", "clean"],
        "unreachable": [False, False, False, True, False],
        "J_c2": [0.5, 0.3, 0.7, None, 9.0]})
    means = nd._reachable_means(table, "a")
    assert means == pytest.approx({"clean": 0.5, "sensor": 0.3, "variant": 0.7, "mean": 0.5})


def test_the_staged_design_fixes_the_chosen_ofmpc_adaptive():
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import read_params

    staged = nd.design_files("ofmpc-adaptive-ci-superheat")
    chosen = nd.design_files("ofmpc-adaptive")["best"]
    prov = read_provenance(staged["search"])
    assert prov["base_params"]["path"] == "data/results/noise/ofmpc-adaptive_best.toml"
    base = read_params(chosen, "ofmpc-adaptive", controller_options("ofmpc-adaptive"))
    for which in ("search", "best"):
        params = read_params(staged[which], "ofmpc-adaptive-ci",
                             controller_options("ofmpc-adaptive-ci"))
        assert {k: params[k] for k in base} == base
        assert set(params) == set(base) | {"K_I", "e_th", "ci_filter_s"}
    row = nd.design_table().loc["ofmpc-adaptive-ci-superheat"]
    assert row["controller"] == "ofmpc-adaptive-ci"
    assert (row["searched quantities"], row["fixed quantities"]) == (3, 8)
    # the search ran on the same training conditions as the design it builds on
    design = read_provenance(nd.design_files("ofmpc-adaptive")["search"])
    for key in ("scenarios", "noise", "noise_seeds", "plant_files", "seed", "batch_size"):
        assert prov[key] == design[key], key
