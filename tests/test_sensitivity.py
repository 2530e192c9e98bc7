"""A chosen point moved one dimension at a time (refrig.tuning.sensitivity) and the stored study
of the noise chapter built on it (refrig.report.noise_sensitivity)."""

from __future__ import annotations

import math
import tomllib

import pandas as pd
import pytest

from refrig.cli.main import main
from refrig.paths import NOISE_RESULTS_DIR
from refrig.tuning.sensitivity import BASE_LABEL, perturbations, run_sensitivity, summary
from refrig.tuning.space import space_dimensions

BEST = NOISE_RESULTS_DIR / "ofmpc-adaptive_best.toml"


def _best() -> dict:
    return tomllib.loads(BEST.read_text())["params"]


def _same(a, b) -> bool:
    return (list(a) if isinstance(a, (list, tuple)) else a) == (
        list(b) if isinstance(b, (list, tuple)) else b)


def test_each_dimension_is_halved_and_doubled_alone():
    params = _best()
    points = perturbations(params, "ofmpc-adaptive", factor=2.0)
    dims = space_dimensions("ofmpc-adaptive")
    assert points[0].label == BASE_LABEL and points[0].params == params
    assert len(points) == 1 + 2 * len(dims)
    for p in points[1:]:
        changed = {k for k in p.params if not _same(p.params[k], params[k])}
        assert len(changed) == 1, (p.label, changed)  # one option moves, the others are kept
        d = next(d for d in dims if d.name == p.dimension)
        if d.integer:
            assert p.value in (round(p.chosen_value / 2), p.chosen_value * 2), p.label
        else:
            ratio = p.value / p.chosen_value
            assert math.isclose(ratio, 0.5) or math.isclose(ratio, 2.0), p.label
        assert p.in_range == (d.low <= p.value <= d.high)
    # the floor's scale sets both entries of sigma_y_floor: its value is the option's, moved
    floor = next(p for p in points if p.label == "floor_scale x 2")
    assert floor.params["sigma_y_floor"] == pytest.approx(
        tuple(2 * v for v in params["sigma_y_floor"]))
    # N_u = 15 is the end of its range: doubled, it leaves it, and the table says so
    n_u = {p.label: p for p in points if p.dimension == "N_u"}
    assert n_u["N_u x 2"].value == 30 and not n_u["N_u x 2"].in_range
    assert n_u["N_u / 2"].value == 8 and n_u["N_u / 2"].in_range


def test_an_integer_dimension_moves_by_at_least_one_and_never_below_one():
    from refrig.tuning.guideline import PAPER_PARAMS

    params = {**PAPER_PARAMS, "N_u": 1}
    n_u = [p for p in perturbations(params, "rmpc", factor=1.2) if p.dimension == "N_u"]
    assert [(p.label, p.value) for p in n_u] == [("N_u x 1.2", 2)]


@pytest.mark.parametrize("factor", [1, 1.0, 0.5, -2, math.nan, math.inf, "2"])
def test_a_factor_that_does_not_move_up_and_down_is_refused(factor):
    with pytest.raises(ValueError, match=r"factor must be a number > 1"):
        perturbations(_best(), "ofmpc-adaptive", factor=factor)


def test_parameters_without_a_dimension_of_the_space_are_refused():
    params = {k: v for k, v in _best().items() if k != "N_u"}
    with pytest.raises(ValueError, match="'N_u', a dimension of space 'ofmpc-adaptive'"):
        perturbations(params, "ofmpc-adaptive")


@pytest.mark.parametrize("set_name", ["test", "validation", ""])
def test_a_judged_set_is_refused_before_any_run(set_name, monkeypatch):
    import refrig.benchmark.uncertainty as unc

    monkeypatch.setattr(unc, "run_conditions", lambda *a, **k: pytest.fail("ran"))
    with pytest.raises(ValueError, match="never on a set that is judged"):
        run_sensitivity(_best(), "ofmpc-adaptive", set_name)


def _runs(j_of: dict, failed: str | None = None) -> pd.DataFrame:
    rows = []
    for label, (dimension, js) in j_of.items():
        for kind, j in zip(("clean", "clean", "sensor"), js, strict=True):
            rows.append({"controller": label, "kind": kind, "scenario": "s", "J_c2": j,
                         "ok": label != failed, "unreachable": False, "solver_failures": 0,
                         "error": "boom" if label == failed else None, "dimension": dimension,
                         "value": 2.0, "chosen_value": 1.0, "in_range": label is not None})
    rows += [{**rows[0], "controller": "c2", "J_c2": 1.0, "dimension": None,
              "in_range": None}]
    return pd.DataFrame(rows)


def test_summary_gives_each_kinds_mean_and_its_change_from_the_chosen_point():
    runs = _runs({BASE_LABEL: (None, (0.5, 0.7, 0.4)), "a x 2": ("a", (0.4, 0.6, 0.7))})
    table = summary(runs)
    assert list(table.index) == [BASE_LABEL, "a x 2"]  # C2's rows are not a point
    assert table.loc[BASE_LABEL, "clean: mean"] == pytest.approx(0.6)
    assert table.loc["a x 2", "clean: change"] == pytest.approx(-0.1)
    assert table.loc["a x 2", "sensor: change"] == pytest.approx(0.3)
    assert table.loc["a x 2", "all: change"] == pytest.approx((1.7 - 1.6) / 3)
    assert table.loc[BASE_LABEL, "dimension"] == "" and table.loc["a x 2", "dimension"] == "a"


def test_summary_refuses_a_failed_run_and_a_table_without_the_chosen_point():
    with pytest.raises(ValueError, match="a x 2: the run on s .clean. failed: boom"):
        summary(_runs({BASE_LABEL: (None, (0.5, 0.7, 0.4)), "a x 2": ("a", (0.4, 0.6, 0.7))},
                      failed="a x 2"))
    with pytest.raises(ValueError, match="no row of the chosen point"):
        summary(_runs({"a x 2": ("a", (0.4, 0.6, 0.7))}))


def test_the_stored_study_is_of_the_stored_parameters_and_every_point_of_it():
    from refrig.report import noise_sensitivity as ns

    runs, meta = ns.load_stored()
    assert ns.is_current(meta), "refrig data noise-sensitivity: the parameter file changed"
    assert (meta["space"], meta["set"], meta["factor"]) == (ns.SPACE, ns.SET, ns.FACTOR)
    labels = [p.label for p in perturbations(_best(), ns.SPACE, ns.FACTOR)]
    assert set(runs["controller"]) == {*labels, "c1", "c2"}
    table = summary(runs)  # no failed run: it would raise
    assert list(table.index) == labels and (table["solver failures"] == 0).all()


def test_recheck_names_a_point_or_a_row_it_does_not_have():
    from refrig.report import noise_sensitivity as ns

    runs, _ = ns.load_stored()
    with pytest.raises(ValueError, match="no stored point 'nothing'"):
        ns.recheck(runs, "nothing")
    n = int((runs["controller"] == BASE_LABEL).sum())
    with pytest.raises(ValueError, match=rf"row = {n}: the point has {n} conditions"):
        ns.recheck(runs, BASE_LABEL, row=n)


def test_cli_refuses_no_workers_in_one_line(capsys):
    assert main(["data", "noise-sensitivity", "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "--workers = 0: must be >= 1" in err and "Traceback" not in err
