"""Markdown tables for the book (refrig.report.tables)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from refrig.report.tables import markdown_table


def _rows(text: str) -> list[list[str]]:
    """Cells of each line, splitting on unescaped pipes."""
    out = []
    for line in text.splitlines():
        assert line.startswith("| ") and line.endswith(" |"), line
        cells, cell, escaped = [], "", False
        for ch in line[2:-2]:
            if ch == "|" and not escaped:
                cells.append(cell.strip())
                cell = ""
            else:
                cell += ch
            escaped = ch == "\\"
        cells.append(cell.strip())
        out.append(cells)
    return out


def test_simple_table_formats_numbers_and_aligns_them_right():
    df = pd.DataFrame({"T (°C)": [-22.15, 1.0], "name": ["a", "b"]}, index=["x", "y"])
    rows = _rows(markdown_table(df, ".2f"))
    assert rows[0] == ["", "T (°C)", "name"]
    assert rows[1] == ["---", "---:", "---"]
    assert rows[2] == ["x", "-22.15", "a"]
    assert rows[3] == ["y", "1.00", "b"]


def test_every_row_has_as_many_cells_as_the_header():
    df = pd.DataFrame(np.arange(6.0).reshape(3, 2), columns=["a", "b"])
    rows = _rows(markdown_table(df))
    assert {len(r) for r in rows} == {3}
    assert len(rows) == 2 + 3


def test_multiindex_rows_and_columns_are_flattened():
    index = pd.MultiIndex.from_tuples([("id", "up"), ("id", "down")], names=["set", "exp"])
    columns = pd.MultiIndex.from_tuples([("identified", "y1"), ("linearization", "y1")])
    df = pd.DataFrame([[1.0, 2.0], [3.0, 4.0]], index=index, columns=columns)
    rows = _rows(markdown_table(df, ".1f"))
    assert rows[0] == ["set", "exp", "identified y1", "linearization y1"]
    assert rows[1] == ["---", "---", "---:", "---:"]
    assert rows[2] == ["id", "up", "1.0", "2.0"]


def test_pipes_are_escaped_and_missing_values_empty():
    df = pd.DataFrame({"max |y - ŷ|": [np.nan, 0.5]}, index=["a", "b"])
    text = markdown_table(df, ".1f")
    assert "max \\|y - ŷ\\|" in text
    rows = _rows(text)
    assert rows[0] == ["", "max \\|y - ŷ\\|"]
    assert rows[2] == ["a", ""] and rows[3] == ["b", "0.5"]


def test_integers_booleans_and_complex_numbers():
    df = pd.DataFrame({"n": [3], "ok": [True], "pole": [complex(-1.367, -0.2434)]})
    rows = _rows(markdown_table(df, ".3f", index=False))
    assert rows[0] == ["n", "ok", "pole"]
    assert rows[1] == ["---:", "---", "---:"]
    assert rows[2] == ["3", "True", "-1.367 - 0.243j"]


def test_a_table_without_columns_is_refused():
    with pytest.raises(ValueError, match="no columns"):
        markdown_table(pd.DataFrame(index=["a"]))


def test_an_empty_table_keeps_its_header():
    rows = _rows(markdown_table(pd.DataFrame({"a": []}), index=False))
    assert rows == [["a"], ["---"]]


def test_cells_holding_lists_are_text():
    df = pd.DataFrame({"limits": [[10, 100], ""]}, index=["Av", "N"])
    rows = _rows(markdown_table(df))
    assert rows[1] == ["---", "---"]
    assert rows[2] == ["Av", "[10, 100]"] and rows[3] == ["N", ""]


def test_format_param_tuples_and_numbers():
    from refrig.report.tables import format_param

    assert format_param((0.123456, 10.0)) == "(0.1235, 10)"
    assert format_param(-0.000123456) == "-0.0001235"
    assert format_param(12.3456, "g") == "12.3456" and format_param(3, "g") == "3"
    assert format_param((1.0,), "g") == "(1)"  # the entries of a tuple always take .4g
