"""Tests of refrig.tuning (space, storage, evaluation, search, validation) and ``refrig tune``: the search space, determinism,
resumption after an interruption, failed trials, the Dask executor, the parameter file.

The searches run on the fake FOPDT plant of tests/fakes.py and the 300-s test scenario (each run
well under a second), with few trials in small batches, so that the whole file takes about a
minute on two cores; the Dask test starts a real 2-worker LocalCluster of processes.
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import refrig.tuning as ot
from refrig.benchmark.registry import controller_options
from refrig.benchmark.sweeps import LazyProcessPool, RunOutcome, run_spec
from refrig.cli.main import main
from refrig.control.options import NO_MOVE_WEIGHT
from refrig.control.parameters import read_params, read_provenance
from refrig.report.tuning_figures import plot_search_history
from refrig.tuning.guideline import PAPER_PARAMS

SCENARIO = str(Path(__file__).parent / "data" / "short_two_events.toml")
FAKE_PLANT = "fakes:FakeFOPDTPlant"


def settings(**kw) -> ot.SearchSettings:
    base = {"seed": 7, "batch_size": 2, "scenarios": (SCENARIO,), "plant": FAKE_PLANT}
    return ot.SearchSettings(**{**base, **kw})


def search(n, executor, **kw):
    return ot.run_search(kw.pop("settings", settings()), n, executor=executor, cache=False,
                         progress=False, **kw)


def table(study) -> pd.DataFrame:
    return ot.trials_table(study)


def test_a_search_records_its_objective_only_and_another_c1_changes_none_of_it(monkeypatch):
    """The searches minimize J against C2: re-freezing C1 must leave every trial, value and
    best set as it is, and no J against the old C1 may stay in the record."""
    from refrig.benchmark import registry

    params = ot.to_params(ot.from_params(PAPER_PARAMS))
    with ThreadPoolExecutor(2) as pool:  # in this process: the registry patch reaches the runs
        first = table(search(4, pool))
        j_first = ot.Evaluator(scenarios=(SCENARIO,), plant=FAKE_PLANT, executor=pool,
                               cache=False).evaluate([params])[0].J
        monkeypatch.setitem(registry._REGISTRY, "c1", registry._REGISTRY["c1-open-loop"])
        second = table(search(4, pool))
        j_second = ot.Evaluator(scenarios=(SCENARIO,), plant=FAKE_PLANT, executor=pool,
                                cache=False).evaluate([params])[0].J
    # the other C1 is seen by the runs (J against C1 moves), not by the search
    assert j_first["J_c1"] != pytest.approx(j_second["J_c1"], rel=1e-3)
    assert j_first["J_c2"] == j_second["J_c2"]
    pd.testing.assert_frame_equal(first, second)
    assert "J_c2" in first.columns and "J_c1" not in first.columns


# --- the search space -----------------------------------------------------------------------


def test_space_round_trip_and_paper_point():
    point = ot.from_params(PAPER_PARAMS)
    assert point["W_y_ratio"] == pytest.approx(1.25) and point["pole_scale"] == 1.0
    back = ot.to_params(point)
    for k in ("K_I", "e_th", "N_p_s", "N_u", "observer_poles"):
        assert back[k] == pytest.approx(PAPER_PARAMS[k])
    assert back["W_y"] == (1.25, 1.0)  # the ratio: the cost has no input weight
    for d in ot.RMPC_SPACE:  # the paper's parameters are a point of the space (warm start)
        assert d.low <= point[d.name] <= d.high, d.name
    with pytest.raises(ValueError, match="not a multiple"):
        ot.from_params({**PAPER_PARAMS, "observer_poles": (-1.0, -2.0, -3.0, -5.0)})


def test_rmpc_sci_space_round_trip_and_its_defaults_are_the_warm_start():
    from refrig.control.rmpc_variants import make_rmpc_sci

    start = ot.warm_start_params("rmpc-sci")
    point = ot.from_params(start)
    assert point["settle_window"] == 15 and point["settle_tol_ratio"] == pytest.approx(0.4)
    for d in ot.RMPC_SCI_SPACE:  # rmpc-sci's defaults are a point of its space
        assert d.low <= point[d.name] <= d.high, d.name
    assert point["W_du_1"] == point["W_du_2"] == NO_MOVE_WEIGHT
    back = ot.to_params(point)
    assert back["W_du"] == (NO_MOVE_WEIGHT, NO_MOVE_WEIGHT)
    default = make_rmpc_sci()  # the registered controller with no parameters given
    assert back["settle_window"] == default.settle_window
    assert back["settle_tol"] == pytest.approx(default.settle_tol, rel=1e-12)
    assert back["e_th"] == pytest.approx(default.e_th, rel=1e-12)
    with pytest.raises(ValueError, match="not a multiple of e_th"):
        ot.from_params({**start, "settle_tol": (0.02, 0.5)})
    assert [d.name for d in ot.space_of("rmpc-sci")][:len(ot.RMPC_SPACE)] == \
        [d.name for d in ot.RMPC_SPACE]


def test_aggregates():
    j = [0.7, 1.2, 0.8, 1.0]
    assert ot.aggregate(j, "mean") == pytest.approx(0.925)
    assert ot.aggregate(j, "worst") == 1.2
    assert ot.aggregate(j, "balanced") == pytest.approx(1.0)  # max(0.7, mean(1.2, 0.8, 1.0))
    assert ot.aggregate([1.3, 0.9, 0.9], "balanced") == 1.3  # the benchmark dominates
    assert math.isnan(ot.aggregate([0.7, math.nan], "worst"))  # a failed run is not hidden
    # guarded: the benchmark's J unless the others' median exceeds 1.25 times it
    assert ot.aggregate([0.7, 0.8, 0.9, 5.0], "guarded") == 0.72
    assert ot.aggregate([0.9, 0.8, 0.9, 5.0], "guarded") == 0.9
    assert math.isnan(ot.aggregate([0.7, 0.8, math.nan, 0.9], "guarded"))
    with pytest.raises(ot.SearchError, match="aggregate must be one of"):
        ot.aggregate(j, "median")
    # a mean study on the controller's own space keeps the settings stored before the
    # choices existed (resumable)
    assert "aggregate" not in settings().attrs() and "space_name" not in settings().attrs()
    moves = settings(space="rmpc-moves")
    assert moves.attrs()["space_name"] == "rmpc-moves"
    assert moves.study_name.startswith("rmpc-moves-")
    assert [d[0] for d in moves.attrs()["space"]][-2:] == ["W_du_1", "W_du_2"]
    assert ot.warm_start_params("rmpc-moves")["W_du"] == (NO_MOVE_WEIGHT,) * 2
    assert settings(aggregate="worst").attrs()["aggregate"] == "worst"


def test_trial_seeds_differ_per_trial_and_repeat():
    seeds = [ot.trial_seed(0, n) for n in range(50)]
    assert len(set(seeds)) == 50 and seeds == [ot.trial_seed(0, n) for n in range(50)]
    assert ot.trial_seed(1, 0) != ot.trial_seed(0, 0)


@pytest.mark.parametrize("kw, match", [
    ({"sampler": "grid"}, "sampler must be one of"),
    ({"seed": -1}, "--seed must be an integer >= 0"),
    ({"batch_size": 0}, "batch size must be an integer"),
    ({"sampler": "cmaes", "batch_size": 3}, "CMA-ES needs a batch"),
    ({"controller": "c2"},
         ("no search space .controllers with one: ofmpc-adaptive, ofmpc-adaptive-ci, rmpc, rmpc-sci, "
          "rmpc-sci-adaptive, rmpc-sci-kalman")),
    ({"aggregate": "median"}, "--aggregate must be one of"),
    ({"space": "rmpc-sci"}, "not a search space of rmpc .those that are: rmpc, rmpc-moves"),
    ({"scenarios": ()}, "at least one training scenario"),
])
def test_bad_settings(kw, match):
    with pytest.raises(ot.SearchError, match=match):
        settings(**kw)


def test_validation_scenarios_are_refused():
    for s in ("seed-1001", "data/generated/scenarios/validation/seed-1050.toml", "seed-01017"):
        with pytest.raises(ot.SearchError, match="validation scenario"):
            ot.check_training_scenarios([s])
    ot.check_training_scenarios(["pid2018", "seed-2001", "seed-1000"])


# --- determinism and resumption -------------------------------------------------------------


def test_same_seed_same_trials_and_resumption_mid_batch(tmp_path):
    with ThreadPoolExecutor(2) as pool:
        direct = table(search(5, pool))
        path = tmp_path / "study.journal"
        # 3 trials (the second batch half asked), then on to 5: the same trials as in one go
        first = table(search(3, pool, storage=path))
        assert len(first) == 3
        resumed = table(search(5, pool, storage=path))
        again = table(search(5, pool, storage=path))  # nothing left to do
    pd.testing.assert_frame_equal(direct, resumed)
    pd.testing.assert_frame_equal(direct, again)
    assert direct["origin"].iloc[0] == "paper"  # the warm start
    # the trials CSV (as refrig tune writes it) reads back exactly, and gives the importances
    csv = tmp_path / "trials.csv"
    direct.to_csv(csv, index=False, float_format="%.17g")
    back = pd.read_csv(csv)
    names = [d.name for d in ot.RMPC_SPACE]
    assert (back[names].to_numpy() == direct[names].to_numpy()).all()
    imp = ot.importances(ot.study_from_table(back))
    assert sorted(imp.index) == sorted(names) and imp.sum() == pytest.approx(1.0)
    assert direct["number"].tolist() == list(range(5))
    # different trials come from a different seed
    with ThreadPoolExecutor(2) as pool:
        other = table(search(3, pool, settings=settings(seed=8)))
    assert not np.allclose(other["K_I_1"].iloc[1:], direct["K_I_1"].iloc[1:3])


def test_cma_es_option_is_deterministic_and_stays_in_the_space():
    s = settings(sampler="cmaes", batch_size=4, seed=4)
    with ThreadPoolExecutor(2) as pool:
        a = table(search(6, pool, settings=s))
        b = table(search(6, pool, settings=s))
    pd.testing.assert_frame_equal(a, b)
    assert (a["state"] == "COMPLETE").all() and a["origin"].iloc[0] == "paper"
    for d in ot.RMPC_SPACE:
        assert a[d.name].between(d.low, d.high).all(), d.name


class BreakingExecutor(ThreadPoolExecutor):
    """A thread pool whose tasks fail like a killed process pool after ``ok`` submissions."""

    def __init__(self, ok: int):
        super().__init__(2)
        self.ok = ok

    def submit(self, fn, /, *args, **kwargs):
        self.ok -= 1
        if self.ok >= 0:
            return super().submit(fn, *args, **kwargs)
        from concurrent.futures.process import BrokenProcessPool

        fut = Future()
        fut.set_exception(BrokenProcessPool("a worker died"))
        return fut


def test_a_broken_executor_leaves_the_batch_running_and_resumption_finishes_it(tmp_path):
    path = tmp_path / "study.sqlite3"  # the SQLite storage this time
    with ThreadPoolExecutor(2) as pool:
        direct = table(search(4, pool))
    # references (2 runs) and the first batch (2 runs) complete, the second batch breaks
    with BreakingExecutor(ok=4) as broken, pytest.raises(RuntimeError, match="executor failed"):
        search(4, broken, storage=path)
    import optuna

    stored = optuna.load_study(study_name=settings().study_name, storage=ot.open_storage(path))
    states = [t.state.name for t in stored.get_trials()]
    assert states == ["COMPLETE", "COMPLETE", "RUNNING", "RUNNING"]
    with ThreadPoolExecutor(2) as pool:
        resumed = table(search(4, pool, storage=path))
    pd.testing.assert_frame_equal(direct, resumed)


def test_other_settings_on_the_same_storage_are_refused(tmp_path):
    path = tmp_path / "s.journal"
    with ThreadPoolExecutor(2) as pool:
        search(1, pool, storage=path)
        with pytest.raises(ot.SearchError, match="batch_size differ"):
            search(2, pool, storage=path, settings=settings(batch_size=3))


# --- failed trials --------------------------------------------------------------------------


def failing_worker(spec):
    """run_spec, except that an RMPC with N_u <= 7 "leaves the valid region" and one with
    N_u >= 13 has "QP failures"."""
    if spec.controller == "rmpc" and spec.kwargs["N_u"] <= 7:
        return RunOutcome(spec=spec, ok=False, error="ValidRegionError: superheat lost")
    out = run_spec(spec)
    if spec.controller == "rmpc" and spec.kwargs["N_u"] >= 13:
        out.stats["failures"] = 3
    return out


def test_failed_runs_are_failed_trials_never_good_values():
    with ThreadPoolExecutor(2) as pool:
        study = search(8, pool, worker=failing_worker)
    t = table(study)
    failed = t[t["state"] == "FAIL"]
    assert len(failed) >= 2 and len(failed) < len(t)
    assert failed["value"].isna().all() and failed["J_c2"].isna().all()
    small = failed["N_u"] <= 7
    assert failed.loc[small, "fail_reason"].str.contains("superheat lost").all()
    assert failed.loc[~small, "fail_reason"].str.contains("QP solver failed at 3 steps").all()
    ok = t[t["state"] == "COMPLETE"]
    assert ((ok["N_u"] > 7) & (ok["N_u"] < 13)).all()
    best = ot.best_trial(study)
    assert best.value == ok["value"].min() and 7 < best.params["N_u"] < 13
    assert t["best_so_far"].dropna().is_monotonic_decreasing


# --- Dask: the same search on a LocalCluster of processes -----------------------------------


def test_dask_local_cluster_gives_the_process_pool_results():
    distributed = pytest.importorskip("distributed")  # pinned in environment/: always there
    s = settings(seed=11)
    with LazyProcessPool(2) as pool:
        expected = table(search(4, pool, settings=s))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        got = table(search(4, client.get_executor(), settings=s))
    pd.testing.assert_frame_equal(expected, got)
    assert (got["state"] == "COMPLETE").all()


# --- distribution ---------------------------------------------------------------------------


def test_distribution_median_p90_worst_and_failures():
    j = np.arange(1.0, 11.0)
    rows = [{"params": "a", "scenario": f"s{i}", "J_c2": v} for i, v in enumerate(j)]
    rows += [{"params": "b", "scenario": f"s{i}", "J_c2": (math.nan if i == 9 else v)}
             for i, v in enumerate(j)]
    d = ot.distribution(pd.DataFrame(rows))
    assert d.loc["a", "median"] == 5.5 and d.loc["a", "p90"] == pytest.approx(9.1)
    assert d.loc["a", "worst"] == 10.0 and d.loc["a", "failed"] == 0
    assert d.loc["b", "failed"] == 1 and d.loc["b", "worst"] == math.inf
    assert d.loc["b", "p90"] == math.inf  # the failed run is the worst, 90 % is above 9


# --- the command line -----------------------------------------------------------------------


def tune_args(tmp_path, trials, *extra):
    return ["tune", "--controller", "rmpc", "--trials", str(trials), "--workers", "2",
            "--batch-size", "2", "--seed", "5", "--scenario", SCENARIO, "--plant", FAKE_PLANT,
            "--no-cache", "--no-progress", "--storage", str(tmp_path / "study.journal"),
            "--out", str(tmp_path / "best.toml"), "--trials-csv", str(tmp_path / "trials.csv"),
            *extra]


def test_cli_tune_resumes_to_the_trial_count_and_benchmark_reads_the_result(tmp_path, capsys):
    one_go = tmp_path / "one_go"
    one_go.mkdir()
    assert main(tune_args(one_go, 4)) == 0
    assert main(tune_args(tmp_path, 2)) == 0  # stopped after 2 trials ...
    assert len(pd.read_csv(tmp_path / "trials.csv")) == 2
    assert main(tune_args(tmp_path, 4)) == 0  # ... and resumed to 4
    out = capsys.readouterr().out
    assert "4 trials" in out and "best trial" in out
    trials = pd.read_csv(tmp_path / "trials.csv")
    pd.testing.assert_frame_equal(trials, pd.read_csv(one_go / "trials.csv"))
    assert (tmp_path / "best.toml").read_text() != ""
    params = read_params(tmp_path / "best.toml", "rmpc", controller_options("rmpc"))
    prov = read_provenance(tmp_path / "best.toml")
    assert prov["trials"] == 4 and prov["objective"] == "J_c2"
    best = trials.loc[trials["value"].idxmin()]
    assert prov["trial"] == best["number"] and prov["J_c2"] == pytest.approx(best["J_c2"],
                                                                             rel=1e-12)
    assert params["N_u"] == best["N_u"]
    # refrig benchmark --params reproduces the stored J (same plant, scenario, controller)
    js = tmp_path / "bench.json"
    assert main(["benchmark", "--controller", "rmpc", "--params", str(tmp_path / "best.toml"),
                 "--scenario", SCENARIO, "--plant", FAKE_PLANT, "--json", str(js)]) == 0
    import json

    report = json.loads(js.read_text())
    assert report["relative"]["c2"]["J"] == pytest.approx(prov["J_c2"], abs=1e-9)
    assert "J_c1" not in prov and "J_c1" not in trials  # only the objective's J is recorded
    assert report["params"]["N_u"] == params["N_u"]


def test_cli_tune_rmpc_sci_balanced_writes_what_benchmark_reads(tmp_path):
    import json

    second = tmp_path / "second.toml"  # a second training scenario: another schedule
    second.write_text(Path(SCENARIO).read_text().replace('"short_two_events"', '"second"')
                      .replace("t_s = 50.0", "t_s = 90.0", 1))
    out = tmp_path / "sci.toml"
    args = ["tune", "--controller", "rmpc-sci", "--trials", "3", "--workers", "2",
            "--batch-size", "2", "--seed", "3", "--aggregate", "balanced", "--scenario",
            SCENARIO, "--scenario", str(second), "--plant", FAKE_PLANT, "--no-cache",
            "--no-progress", "--out", str(out), "--trials-csv", str(tmp_path / "t.csv")]
    assert main(args) == 0
    params = read_params(out, "rmpc-sci", controller_options("rmpc-sci"))
    prov = read_provenance(out)
    assert prov["aggregate"] == "balanced" and prov["search_space"].endswith("RMPC_SCI_SPACE")
    per = prov["per_scenario_J_c2"]
    assert len(per) == 2 and prov["J_c2"] == pytest.approx(max(per[0], per[1]), rel=1e-12)
    trials = pd.read_csv(tmp_path / "t.csv")
    assert {"settle_window", "settle_tol_ratio"} <= set(trials.columns)
    ratio = trials.loc[trials.number == prov["trial"], "settle_tol_ratio"].item()
    assert params["settle_tol"] == pytest.approx(tuple(ratio * e for e in params["e_th"]),
                                                 rel=1e-12)
    # the stored objective is reproduced by recheck_stored, and a changed one is caught
    res = ot.recheck_stored(out, cache=False, plant=FAKE_PLANT)
    assert [r["J_c2"] for r in res.per_scenario] == pytest.approx(per, abs=1e-9)
    text = out.read_text()
    stored_line = next(line for line in text.splitlines() if line.startswith("J_c2 = "))
    out.write_text(text.replace(stored_line, f"J_c2 = {prov['J_c2'] + 1e-5!r}"))
    with pytest.raises(ot.SearchError, match="J_c2 is now"):
        ot.recheck_stored(out, cache=False, plant=FAKE_PLANT)
    out.write_text(text)
    js = tmp_path / "bench.json"
    assert main(["benchmark", "--controller", "rmpc-sci", "--params", str(out),
                 "--scenario", SCENARIO, "--plant", FAKE_PLANT, "--json", str(js)]) == 0
    report = json.loads(js.read_text())
    assert report["relative"]["c2"]["J"] == pytest.approx(per[0], abs=1e-9)


@pytest.mark.parametrize("text, match", [
    ('controller = "rmpc"\n[params]\nN_u = 0\n', r"params.N_u = 0 .*integer in \[1, 200\]"),
    ('controller = "rmpc"\n[params]\nW_z = [1.0, 1.0]\n', "unknown field params.W_z"),
    ('controller = "rmpc"\n[params]\nK_I = [0.7]\n', r"params.K_I = \[0.7\]: expected 2"),
    ('controller = "rmpc"\n[params]\nobserver_poles = [-1.0, -2.0, -3.0, 1.0]\n',
     "observer_poles .*out of range"),
    ('controller = "c2"\n[params]\nN_u = 3\n', "controller = 'c2'"),
    ('controller = "rmpc"\ncolour = 1\n[params]\n', "unknown top-level key 'colour'"),
    ('controller = "rmpc"\n[params\n', "not valid TOML"),
])
def test_bad_params_file_is_one_line_exit_2(tmp_path, capsys, text, match):
    f = tmp_path / "p.toml"
    f.write_text(text)
    out = tmp_path / "run.csv"
    code = main(["simulate", "--controller", "rmpc", "--params", str(f), "--scenario", SCENARIO,
                 "--plant", FAKE_PLANT, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert len(err.strip().splitlines()) == 1 and str(f) in err
    import re

    assert re.search(match, err), err


def test_params_file_round_trip(tmp_path):
    from refrig.control.parameters import params_toml

    f = tmp_path / "p.toml"
    params = {**PAPER_PARAMS, "e_th": (0.1, math.inf), "reference_preview": True}
    f.write_text(params_toml("rmpc", params, controller_options("rmpc"),
                             {"note": 'a "quoted" text', "J": 0.1 + 0.2}))
    back = read_params(f, "rmpc", controller_options("rmpc"))
    assert back == {k: (tuple(v) if isinstance(v, list | tuple) else v)
                    for k, v in params.items()}
    assert read_provenance(f)["J"] == 0.1 + 0.2  # floats read back exactly


def test_cli_tune_bad_input(tmp_path, capsys):
    assert main(tune_args(tmp_path, 0)) == 2
    assert "--trials must be >= 1" in capsys.readouterr().err
    assert main(tune_args(tmp_path, 2, "--scenario", "seed-1003")) == 2
    assert "validation scenario" in capsys.readouterr().err
    assert main(tune_args(tmp_path / "missing", 2)) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_tune_validate_runs_the_three_sets_on_every_scenario(tmp_path, capsys):
    from refrig.control.parameters import params_toml

    scen = tmp_path / "validation"
    scen.mkdir()
    text = Path(SCENARIO).read_text()
    for seed in (1001, 1002):
        (scen / f"seed-{seed}.toml").write_text(text.replace('"short_two_events"',
                                                             f'"seed-{seed}"'))
    tuned = tmp_path / "tuned.toml"
    tuned.write_text(params_toml("rmpc", {**PAPER_PARAMS, "N_u": 3}, controller_options("rmpc")))
    guideline = tmp_path / "guideline.toml"  # given: the procedure itself needs the real plant
    guideline.write_text(params_toml("rmpc", {**PAPER_PARAMS, "K_I": (0.5, 0.5)},
                                     controller_options("rmpc")))
    out = tmp_path / "validation.csv"
    args = ["tune-validate", "--tuned", str(tuned), "--guideline", str(guideline),
            "--scenario-dir", str(scen), "--workers", "2", "--plant", FAKE_PLANT, "--out",
            str(out)]
    assert main(args) == 0
    table = pd.read_csv(out)
    assert sorted(table.params.unique()) == ["guideline", "paper", "tuned"]
    assert sorted(table.scenario.unique()) == ["seed-1001", "seed-1002"]
    assert len(table) == 6 and table.J_c2.notna().all()
    # the two scenario files are the same schedule: the same J on both
    for _, g in table.groupby("params"):
        assert g.J_c2.iloc[0] == g.J_c2.iloc[1]
    assert "median" in capsys.readouterr().out
    assert main([*args[:-2], "--scenario-dir", str(tmp_path / "none"), "--out", str(out)]) == 2


def test_cli_tune_front_runs_the_good_trials_elsewhere(tmp_path, capsys):
    assert main(tune_args(tmp_path, 4)) == 0
    trials = pd.read_csv(tmp_path / "trials.csv")
    done = trials[trials.state == "COMPLETE"]
    cut = float(done.J_c2.median())
    second = tmp_path / "second.toml"
    second.write_text(Path(SCENARIO).read_text().replace('"short_two_events"', '"second"')
                      .replace("t_s = 50.0", "t_s = 90.0", 1))
    out = tmp_path / "front.csv"
    args = ["tune-front", "--trials-csv", str(tmp_path / "trials.csv"), "--max-J", repr(cut),
            "--scenario", str(second), "--workers", "2", "--plant", FAKE_PLANT, "--out",
            str(out)]
    assert main(args) == 0
    front = pd.read_csv(out)
    assert sorted(front.number) == sorted(done.number[done.J_c2 <= cut])
    assert (front.J_c2 <= cut).all() and list(front.J_c2) == sorted(front.J_c2)
    # the median elsewhere is that set's J on the second scenario (one scenario: its J)
    best = read_params(tmp_path / "best.toml", "rmpc", controller_options("rmpc"))
    again = ot.evaluate_on({"b": best}, [str(second)], plant=FAKE_PLANT, cache=False)
    row = front[front.number == read_provenance(tmp_path / "best.toml")["trial"]]
    assert row["median"].item() == pytest.approx(again.J_c2.item(), rel=1e-12)
    assert "trials with J_c2 <=" in capsys.readouterr().out
    assert main([*args[:4], "-1", *args[5:]]) == 2
    assert "--max-J must be a positive number" in capsys.readouterr().err
    assert main([*args[:6], "seed-1001", *args[7:]]) == 2
    assert "validation scenario" in capsys.readouterr().err


def test_plot_search_history_draws_the_trials_the_running_best_and_the_failures():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = pd.DataFrame({"number": [0, 1, 2, 3, 4],
                           "state": ["COMPLETE", "FAIL", "COMPLETE", "COMPLETE", "FAIL"],
                           "value": [3.0, math.nan, 5.0, 1.5, math.nan]})
    trials["best_so_far"] = trials["value"].where(trials["state"] == "COMPLETE").cummin()
    fig, ax = plt.subplots()
    plot_search_history(trials, ax)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert list(lines["trial"].get_xdata()) == [0, 2, 3]
    assert list(lines["trial"].get_ydata()) == [3.0, 5.0, 1.5]
    # as trials_table makes it: the running minimum, undefined on the failed rows
    assert np.array_equal(lines["best so far"].get_ydata(), [3.0, np.nan, 3.0, 1.5, np.nan],
                          equal_nan=True)
    assert list(lines["failed trial"].get_xdata()) == [1, 4]
    assert list(lines["failed trial"].get_ydata()) == [5.0 * 1.3] * 2  # above every dot
    assert ax.get_yscale() == "log" and ax.get_xlabel() == "trial"
    plot_search_history(trials, ax, failed_at=42.0)
    assert list(ax.get_lines()[-1].get_ydata()) == [42.0, 42.0]
    plt.close(fig)
