"""Unit tests of refrig.report.results on hand-made records."""

import numpy as np
import pandas as pd
import pytest

from refrig import published
from refrig.report.results import (
    TABLE2_KEYS,
    published_table2,
    saturation_episodes,
    saturation_summary,
    table2_beside,
    table2_side_by_side,
)


def _run(u1, u2, r1=None, y1=None):
    n = len(u1)
    t = np.arange(n, dtype=float)
    r1 = np.zeros(n) if r1 is None else np.asarray(r1, float)
    y1 = np.zeros(n) if y1 is None else np.asarray(y1, float)
    return pd.DataFrame({"t": t, "u1": u1, "u2": u2, "r1": r1, "y1": y1,
                         "r2": np.zeros(n), "y2": np.zeros(n)})


def test_published_table_has_the_papers_numbers():
    pub = published_table2()
    assert list(pub.index) == list(TABLE2_KEYS)
    paper_j = published.TABLE2_BY_KEY["J"]
    assert pub.loc["J", "vs_c1"] == paper_j.vs_c1 and pub.loc["J", "vs_c2"] == paper_j.vs_c2
    assert pub.loc["RITAE2_1140", "label"] == "RITAE2 (3rd)"


def test_side_by_side_differences():
    ours = pd.DataFrame({"c1": np.arange(9.0), "c2": np.ones(9)}, index=list(TABLE2_KEYS))
    table = table2_side_by_side(ours)
    pub = published_table2()
    assert table.loc["J", "difference vs C1"] == pytest.approx(8.0 - pub.loc["J", "vs_c1"])
    assert np.allclose(table["difference vs C2"], 1.0 - pub["vs_c2"].to_numpy())
    with pytest.raises(ValueError, match="missing rows"):
        table2_side_by_side(ours.drop(index="J"))


def test_table2_beside_keeps_each_set_and_the_published_numbers():
    a = pd.DataFrame({"c1": np.arange(9.0), "c2": np.ones(9)}, index=list(TABLE2_KEYS))
    b = pd.DataFrame({"c2": 2 * np.ones(9), "c1": -np.arange(9.0)},
                     index=list(reversed(TABLE2_KEYS)))  # other row and column order
    table = table2_beside({"a": a, "b": b})
    pub = published_table2()
    assert list(table.columns) == ["paper label", "a vs C1", "a vs C2", "b vs C1", "b vs C2",
                                   "published vs C1", "published vs C2"]
    assert table.loc["J", "a vs C1"] == 8.0 and table.loc["RIAE1", "b vs C2"] == 2.0
    assert table.loc["RIAE1", "b vs C1"] == -8.0  # matched by row key, not by position
    assert np.array_equal(table["published vs C2"], pub["vs_c2"].to_numpy(dtype=float))
    assert table.loc["RITAE2_1140", "paper label"] == "RITAE2 (3rd)"
    with pytest.raises(ValueError, match="b: the table needs rows"):
        table2_beside({"a": a, "b": b.drop(index="J")})
    with pytest.raises(ValueError, match="sets"):
        table2_beside({})


def test_saturation_episodes_closed_form():
    u2 = [36, 50, 50, 50, 40, 30, 30, 45]
    u1 = [50, 50, 100, 50, 50, 50, 10, 50]
    eps = saturation_episodes(_run(u1, u2))
    got = [(e.input, e.limit, e.start_s, e.end_s) for e in eps]
    assert got == [("u2", "upper", 1.0, 3.0), ("u1", "upper", 2.0, 2.0),
                   ("u2", "lower", 5.0, 6.0), ("u1", "lower", 6.0, 6.0)]
    assert eps[0].length_s(1.0) == 3.0
    late = saturation_episodes(_run(u1, u2), after_s=4.0)
    assert [(e.input, e.start_s) for e in late] == [("u2", 5.0), ("u1", 6.0)]


def test_saturation_summary_counts():
    run = _run([50] * 6, [50, 50, 36, 50, 36, 36])
    s = saturation_summary({"x": run}, Ts_s=1.0)
    assert s.loc[("x", "N"), "time at a limit (s)"] == 3.0
    assert s.loc[("x", "N"), "longest episode (s)"] == 2.0
    assert s.loc[("x", "N"), "first at a limit (s)"] == 0.0
    assert s.loc[("x", "Av"), "episodes"] == 0


def test_saturation_lines_and_segment():
    from refrig.report.results import saturated_in_segment, saturation_lines

    # N at 50 Hz from t = 2 to 4 s and at 30 Hz at t = 7 s; never for the second run
    u2 = [40, 40, 50, 50, 50, 40, 40, 30, 40, 40]
    runs = {"c2": _run([50] * 10, u2), "rmpc": _run([50] * 10, [40] * 10)}
    assert saturation_lines(runs, 1.0, 10.0) == [
        "- C2: N at a limit for 4 s of 10 s, first at t = 2 s (upper limit, 50 Hz).",
        "- RMPC: N at a limit for 0 s of 10 s."]
    assert saturated_in_segment(runs, 4.0, 6.0) == {"c2": True, "rmpc": False}
    assert saturated_in_segment(runs, 5.0, 7.0) == {"c2": False, "rmpc": False}  # end excluded
    assert saturated_in_segment(runs, 5.0, 7.5) == {"c2": True, "rmpc": False}


def test_step_response_of_a_first_order_answer_settles_at_its_closed_form_time():
    # y = r (1 - exp(-(t - t0) / tau)): inside a band b after tau ln(r / b), no overshoot
    from refrig.report.results import step_response

    tau, r, b, t0 = 5.0, 2.0, 0.1, 10.0
    t = np.arange(0.0, 100.0, 0.5)
    y = np.where(t >= t0, r * (1 - np.exp(-(t - t0) / tau)), 0.0)
    run = pd.DataFrame({"t": t, "r1": 0.0, "r2": np.where(t >= t0, r, 0.0), "y1": 0.0, "y2": y})
    out = step_response(run, t0, band=b, window_s=80.0)
    assert out["step"] == r
    expected = tau * np.log(r / b)  # 14.98 s
    assert expected <= out["settle_s"] <= expected + 0.5  # the first sample inside the band
    assert np.isnan(out["y_min"])  # never reaches the reference exactly: no swing around it


def test_step_response_refuses_what_it_cannot_measure():
    from refrig.report.results import step_response

    run = pd.DataFrame({"t": [0.0, 1.0], "r2": [0.0, 1.0], "y2": [0.0, 0.0]})
    with pytest.raises(ValueError, match="output must be 1 or 2"):
        step_response(run, 1.0, output=3)
    with pytest.raises(ValueError, match="needs a sample before it"):
        step_response(run, 0.0)
    assert np.isnan(step_response(run, 1.0)["settle_s"])  # never inside the band
