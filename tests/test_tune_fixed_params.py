"""A staged search (``refrig tune|tune-select --params``): the options a parameter file sets are
fixed in every trial, the space's are searched on top, the study records the file (path and
SHA-256), the best file holds both, and a parameter fixed and searched at once is refused.

The runs are real, on the first 160 s of pid2018 (its first event, the r1 step at 100 s, and 60 s
after it), as in tests/test_tune_plant_params.py.
"""

from __future__ import annotations

import tomllib
from concurrent.futures import ThreadPoolExecutor

import optuna
import pandas as pd
import pytest

from refrig.benchmark.registry import controller_options
from refrig.benchmark.scenario import load_scenario, write_scenario
from refrig.cli.main import main
from refrig.control.parameters import params_toml
from refrig.tuning.evaluation import Evaluator
from refrig.tuning.search import run_search
from refrig.tuning.space import SearchError, from_params, space_dimensions, to_params
from refrig.tuning.storage import SearchSettings

CONTROLLER, SPACE = "ofmpc-adaptive-ci", "ofmpc-adaptive-ci-superheat"

#: A point of ofmpc-adaptive's space (not its defaults), written as ofmpc-adaptive's file: the
#: fixed part of the staged search.
BASE = {"W_y": (0.2, 1.0), "N_p_s": 15.0, "N_u": 8, "sigma_d": (0.05, 0.08),
        "sigma_y_floor": (1e-3, 1e-3), "W_du": (1e-3, 1e-4)}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("staged")
    short = write_scenario(load_scenario("pid2018").head(160.0), root / "short.toml")
    base = root / "base.toml"
    base.write_text(params_toml("ofmpc-adaptive", BASE, controller_options("ofmpc-adaptive"),
                                {"note": "a test's fixed part"}))
    return {"short": str(short), "base": base, "root": root}


def settings(files, **kw):
    return SearchSettings(controller=CONTROLLER, space=SPACE, scenarios=(files["short"],),
                          batch_size=2, seed=3, **kw)


def test_the_superheat_space_is_its_conditional_integral_alone():
    assert [d.name for d in space_dimensions(SPACE)] == ["K_I_2", "e_th_2", "ci_filter_s"]
    params = to_params({"K_I_2": 0.1, "e_th_2": 0.5, "ci_filter_s": 5.0}, SPACE)
    # a threshold of 0 sums nothing: the temperature has neither gain nor sum
    assert params == {"K_I": (0.0, 0.1), "e_th": (0.0, 0.5), "ci_filter_s": 5.0}
    assert from_params(params, SPACE) == {"K_I_2": 0.1, "e_th_2": 0.5, "ci_filter_s": 5.0}
    # the controller's own space keeps its search of both entries
    assert [d.name for d in space_dimensions(CONTROLLER)][-5:] == [
        "K_I_1", "K_I_2", "e_th_1", "e_th_2", "ci_filter_s"]


def test_the_superheat_integral_sums_the_superheat_only():
    from refrig.control.conditional_integral import ConditionalIntegral

    ci = ConditionalIntegral(K_I=(0.0, 0.1), e_th=(0.0, 0.5))
    for _ in range(5):
        r = ci.update((1.0, 5.0), (0.9, 4.8))  # both errors small: only the superheat's sums
    assert ci.error_sum[0] == 0.0 and ci.error_sum[1] == pytest.approx(1.0)
    assert r == pytest.approx((1.0, 5.1))


def test_settings_record_the_fixed_file_and_only_then(files):
    plain, staged = settings(files), settings(files, base_params=str(files["base"]))
    assert "base_params" not in plain.attrs() and plain.base() == {}
    attrs = staged.attrs()
    assert attrs.pop("base_params") == {"path": str(files["base"]),
                                        "sha256": staged.base_params_sha256}
    assert attrs == plain.attrs() and len(staged.base_params_sha256) == 64
    assert staged.base() == BASE


def test_a_fixed_parameter_that_is_searched_is_refused(files):
    # ofmpc-adaptive's file fixes W_y, which ofmpc-adaptive-ci's own space searches
    with pytest.raises(SearchError, match=r"params\.W_y is searched in space 'ofmpc-adaptive-ci'"):
        SearchSettings(controller=CONTROLLER, scenarios=(files["short"],),
                       base_params=str(files["base"]))


def test_a_file_whose_parameters_the_controller_lacks_is_refused(files):
    rmpc = files["root"] / "rmpc.toml"
    rmpc.write_text(params_toml("rmpc", {"observer_poles": (-1.5, -2.5, -3.5, -4.5)},
                                controller_options("rmpc")))
    with pytest.raises(SearchError, match=r"unknown field params\.observer_poles for "
                                          "ofmpc-adaptive-ci"):
        settings(files, base_params=str(rmpc))
    with pytest.raises(SearchError, match=r"--params .*missing\.toml"):
        settings(files, base_params=str(files["root"] / "missing.toml"))


def test_a_fixed_file_edited_after_the_settings_is_refused(files, tmp_path):
    copy = tmp_path / "base.toml"
    copy.write_bytes(files["base"].read_bytes())
    staged = settings(files, base_params=str(copy))
    copy.write_text(copy.read_text().replace("N_u = 8", "N_u = 9"))
    with pytest.raises(SearchError, match="changed since the search's settings were made"):
        staged.base()


def test_every_trial_runs_the_fixed_parameters_with_its_point(files):
    staged = settings(files, base_params=str(files["base"]))
    # one thread, as tests/test_tune_plant_params.py: in CI, two threads' first runs (each
    # building its own plant, on a cold cache) ended with a non-finite plant state; the runs
    # are the same in any executor
    pool = ThreadPoolExecutor(1)
    study = run_search(staged, 2, executor=pool, cache=False, progress=False)
    done = [t for t in study.get_trials() if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 2
    direct = Evaluator(scenarios=[files["short"]], controller=CONTROLLER, executor=pool,
                       cache=False)
    for t in done:
        params = {**BASE, **to_params(t.params, SPACE)}
        assert direct.evaluate([params])[0].J["J_c2"] == pytest.approx(t.value, rel=1e-12)
    # the same points without the fixed part are another controller: other J
    bare = direct.evaluate([to_params(done[0].params, SPACE)])[0].J["J_c2"]
    assert bare != pytest.approx(done[0].value, rel=1e-6)


def test_cli_tune_writes_both_parts_and_resumes_only_with_the_file(files, tmp_path, capsys):
    args = ["tune", "--controller", CONTROLLER, "--space", SPACE, "--params", str(files["base"]),
            "--trials", "2", "--workers", "1", "--batch-size", "2", "--seed", "3",
            "--scenario", files["short"], "--no-cache", "--no-progress",
            "--storage", str(tmp_path / "study.journal"), "--out", str(tmp_path / "best.toml"),
            "--trials-csv", str(tmp_path / "trials.csv")]
    assert main(args) == 0
    best = tomllib.loads((tmp_path / "best.toml").read_text())
    trials = pd.read_csv(tmp_path / "trials.csv")
    row = trials.loc[trials["value"].idxmin()]
    point = to_params({d.name: row[d.name] for d in space_dimensions(SPACE)}, SPACE)
    assert best["controller"] == CONTROLLER
    assert set(best["params"]) == set(BASE) | set(point)
    assert best["params"]["N_u"] == BASE["N_u"]
    assert best["params"]["K_I"] == pytest.approx(list(point["K_I"]), rel=1e-15)
    sha = settings(files, base_params=str(files["base"])).base_params_sha256
    assert best["provenance"]["base_params"] == {"path": str(files["base"]), "sha256": sha}
    capsys.readouterr()
    # the same storage without the file is another search: refused in one line, nothing written
    before = (tmp_path / "best.toml").read_bytes()
    i = args.index("--params")
    assert main(args[:i] + args[i + 2:]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "base_params" in err and "differ" in err
    assert (tmp_path / "best.toml").read_bytes() == before


def test_cli_tune_select_runs_the_fixed_parameters_with_each_candidate(files, tmp_path,
                                                                       monkeypatch, capsys):
    from refrig.tuning import selection

    csv = tmp_path / "trials.csv"
    points = [{"K_I_2": 0.1, "e_th_2": 1.0, "ci_filter_s": 5.0},
              {"K_I_2": 0.35, "e_th_2": 0.5, "ci_filter_s": 0.0}]
    pd.DataFrame([{"number": n, "state": "COMPLETE", **p, "value": 0.5 + n}
                  for n, p in enumerate(points)]).to_csv(csv, index=False)
    seen = []

    def fake_select(controller, candidates, **kw):
        # the selection set's runs are the selection tests'; here only what they would run
        seen.extend(candidates)
        return pd.DataFrame([{"trial": n, "mean_J_c2": 0.6 - 0.1 * n, "median_J_c2": 0.5,
                              "max_J_c2": 0.9, "failed": 0, "solver_failures": 0}
                             for n, _ in candidates])

    monkeypatch.setattr(selection, "select_candidates", fake_select)
    args = ["tune-select", "--controller", CONTROLLER, "--space", SPACE, "--trials-csv",
            str(csv), "--top", "2", "--workers", "1", "--table", str(tmp_path / "sel.csv"),
            "--out", str(tmp_path / "best.toml")]
    assert main([*args, "--params", str(files["base"])]) == 0
    assert [n for n, _ in seen] == [0, 1]
    for n, params in seen:
        assert params == {**BASE, **to_params(points[n], SPACE)}
    best = tomllib.loads((tmp_path / "best.toml").read_text())
    assert best["provenance"]["trial"] == 1 and best["params"]["N_u"] == BASE["N_u"]
    assert best["params"]["K_I"] == [0.0, 0.35]
    assert best["provenance"]["base_params"]["path"] == str(files["base"])
    # a fixed file that fixes a searched parameter: one line, nothing written
    (tmp_path / "best.toml").unlink()
    (tmp_path / "sel.csv").unlink()
    capsys.readouterr()
    clash = tmp_path / "clash.toml"
    clash.write_text(params_toml(CONTROLLER, {"K_I": (0.1, 0.1)}, controller_options(CONTROLLER)))
    assert main([*args, "--params", str(clash)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "params.K_I is searched in space" in err
    assert not (tmp_path / "best.toml").exists() and not (tmp_path / "sel.csv").exists()
