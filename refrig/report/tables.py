"""Tables of the book as Markdown, so that the book numbers and captions them as tables.

A chapter glues ``Markdown(markdown_table(df))`` and places it, with ``{glue:md}`` and
``:format: myst``, inside a ``{table}`` directive that gives the caption and the label: Sphinx then
sees a real table ("Table 3", referenced with ``{numref}``) instead of an HTML output, which it can
only number as a figure.
"""

from __future__ import annotations

__all__ = ["format_param", "markdown_table"]

import math
import numbers

import pandas as pd


def _cell(value, floatfmt: str) -> str:
    """One cell's text: numbers formatted with ``floatfmt``, missing values empty."""
    if isinstance(value, bool):
        text = str(value)
    elif isinstance(value, numbers.Integral):
        text = str(int(value))
    elif isinstance(value, numbers.Real):
        text = "" if math.isnan(value) else format(float(value), floatfmt)
    elif isinstance(value, numbers.Complex):
        z = complex(value)
        text = f"{format(z.real, floatfmt)} {'-' if z.imag < 0 else '+'} {format(abs(z.imag), floatfmt)}j"
    elif _is_missing(value):
        text = ""
    else:
        text = str(value)
    # A pipe would end the cell; a line break would end the row.
    return " ".join(text.split()).replace("|", "\\|")


def _is_missing(value) -> bool:
    """``None`` or a NaN (not a list or an array, which a cell may also hold)."""
    return value is None or (isinstance(value, float) and math.isnan(value))


def _is_number(value) -> bool:
    return isinstance(value, numbers.Number) and not isinstance(value, bool)


def markdown_table(table: pd.DataFrame, floatfmt: str = ".4g", index: bool = True) -> str:
    """A DataFrame as a (GitHub-flavoured / MyST) Markdown pipe table.

    Parameters
    ----------
    table : pandas.DataFrame
        The table; a MultiIndex on rows gives one column per level, a MultiIndex on columns one
        header per column with its levels joined by a space.
    floatfmt : str
        Format specification of real numbers (and of both parts of complex ones), e.g. ``".3f"``.
    index : bool
        Whether the row labels become the first column(s).

    Returns
    -------
    str
        The table, one line per row; numeric columns are right-aligned.

    Raises
    ------
    ValueError
        If the table has no columns (a Markdown table needs at least one).

    Examples
    --------
    >>> print(markdown_table(pd.DataFrame({"T (K)": [1.23456]}, index=["a"]), ".3f"))
    |  | T (K) |
    | --- | ---: |
    | a | 1.235 |
    """
    if len(table.columns) == 0:
        raise ValueError("markdown_table: the table has no columns")
    if isinstance(table.columns, pd.MultiIndex):
        headers = [" ".join(str(level) for level in col if str(level)) for col in table.columns]
    else:
        headers = [str(col) for col in table.columns]
    index_headers = ["" if n is None else str(n) for n in table.index.names] if index else []

    body: list[list[str]] = []
    numeric = [True] * (len(index_headers) + len(headers))
    for key, row in zip(table.index, table.itertuples(index=False, name=None)):
        keys = (key if isinstance(key, tuple) else (key,)) if index else ()
        values = list(keys) + list(row)
        for i, value in enumerate(values):
            numeric[i] = numeric[i] and (_is_number(value) or _is_missing(value))
        body.append([_cell(v, floatfmt) for v in values])
    if not body:
        numeric = [False] * len(numeric)
    header = index_headers + headers
    align = ["---:" if is_num and i >= len(index_headers) else "---"
             for i, is_num in enumerate(numeric)]
    lines = ["| " + " | ".join(_cell(h, floatfmt) for h in header) + " |",
             "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def format_param(value, scalar: str = ".4g") -> str:
    """A controller parameter as the book's tables show it: a tuple as ``(a, b)`` with four
    significant digits per entry, a number with the format ``scalar``.

    Examples
    --------
    >>> format_param((1.23456, 2.0)), format_param(12.3456), format_param(12.3456, "g")
    ('(1.235, 2)', '12.35', '12.3456')
    """
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{x:.4g}" for x in value) + ")"
    return format(value, scalar)
