"""refrig.published is the one source of the paper's numbers.

The controllers' defaults must be the paper's values as ``data/input/published/`` stores them, and no
file of the package, the tests, the book or the speed scripts (``bench/``) may spell a value of
the paper's Table 2 or of its controller parameters: they read them from :mod:`refrig.published`.
"""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest

from refrig import published
from refrig.control.conditional_integral import ConditionalIntegral
from refrig.control.observer import LuenbergerObserver
from refrig.control.rmpc import RMPC
from refrig.paths import REPO_ROOT
from refrig.plant.signals import INPUTS, OUTPUTS, U0, U_MAX, U_MIN
from refrig.report.results import TABLE2_KEYS, published_table2
from refrig.tuning.guideline import PAPER_PARAMS

PAPER = published.PAPER_CONTROLLER


def test_the_files_hold_the_expected_structure():
    assert [row.label for row in published.TABLE2][-1] == "J" == TABLE2_KEYS[-1]
    assert len(published.TABLE2) == 9 and len(set(TABLE2_KEYS)) == 9
    assert all("Dehghan et al. 2018" in row.source for row in published.TABLE2)
    assert PAPER.model_order == len(PAPER.observer_poles)
    assert len(PAPER.W_y) == len(PAPER.K_I) == len(PAPER.e_th) == 2
    assert all(p < 0 for p in PAPER.observer_poles)
    assert set(published.OPERATING_POINT) == {*INPUTS, *OUTPUTS}
    assert np.all(U_MIN < U0) and np.all(U0 < U_MAX)
    pub = published_table2()
    assert list(pub.index) == list(TABLE2_KEYS)
    assert pub["vs_c1"].tolist() == [row.vs_c1 for row in published.TABLE2]
    assert {r.against for r in published.OTHER_J} <= {"C1", "C2", "the benchmark's baseline"}


def test_controller_defaults_are_the_papers_values():
    defaults = {f.name: f.default for f in RMPC.__dataclass_fields__.values()}
    assert defaults["W_y"] == PAPER.W_y and defaults["W_end"] is None  # W_end = W_y
    assert defaults["N_p_s"] == PAPER.N_p_s
    assert defaults["K_I"] == PAPER.K_I and defaults["e_th"] == PAPER.e_th
    assert defaults["observer_poles"] == PAPER.observer_poles
    ci = ConditionalIntegral()
    np.testing.assert_array_equal(ci.K_I, PAPER.K_I)
    np.testing.assert_array_equal(ci.e_th, PAPER.e_th)
    poles = inspect.signature(LuenbergerObserver).parameters["poles"].default
    assert tuple(poles) == PAPER.observer_poles
    for name in ("W_y", "K_I", "e_th", "N_p_s", "observer_poles"):
        assert PAPER_PARAMS[name] == getattr(PAPER, name), name


# --- no copies ------------------------------------------------------------------------------

#: Folders whose text files must not spell the paper's numbers, and the suffixes searched.
SEARCHED = ("refrig", "tests", "book", "bench")
SUFFIXES = {".py", ".md", ".toml", ".csv", ".json", ".txt", ".ipynb", ".yml", ".cfg"}


def _number(v: float) -> str:
    """A regex for ``v`` as code or prose writes it: for 2.5 ``2.5`` or ``2.50``, for 2 ``2``,
    ``2.`` or ``2.0``."""
    text = repr(float(v))
    whole, _, frac = text.partition(".")
    frac = frac.rstrip("0")
    body = re.escape(whole) + (rf"\.{frac}0*" if frac else r"(?:\.0*)?")
    return rf"(?<![\d.]){body}(?![\d])"


def _sequence(values) -> str:
    """A regex for the values written as a list: ``(a, b)``, ``[a, b.0]``, ``diag(a, b)``."""
    return r"\s*,\s*".join(_number(v) for v in values)


#: How code and prose name each parameter: a single (non-integer) value of it counts as a copy
#: when it is assigned to one of these names, whole or one entry (``name[0] = v``,
#: ``name_1 = v``, ``name,1 = v``, ``"name": (v``, ``name = diag(v``).
NAMES = {
    "W_y": r"(?:W_y|Wy|W_end|W_\{?y\}?)",
    "K_I": r"(?:K_I|KI|K_\{?I\}?)",
    "e_th": r"(?:e_th|e_\{?th\}?)",
}


def patterns() -> dict[str, re.Pattern]:
    """What counts as a copy: each Table 2 number (and each other published J) as printed, with
    its four decimals (a shorter form, e.g. 0.2, is too common to search for); each of the
    paper's parameter tuples as a comma-separated sequence; and each value of a parameter within
    a few characters after its name (one number alone, e.g. 0.3, is too common)."""
    found = {}
    for row in published.TABLE2:
        for ref, v in (("C1", row.vs_c1), ("C2", row.vs_c2)):
            found[f"Table 2 {row.key} vs {ref}"] = rf"(?<![\d.]){v:.4f}(?![\d])"
    for other in published.OTHER_J:
        found[f"J of {other.method}"] = rf"(?<![\d.]){other.J:.4f}(?![\d])"
    for name in ("W_y", "K_I", "e_th", "observer_poles"):
        found[f"the paper's {name}"] = _sequence(getattr(PAPER, name))
    for name, spelled in NAMES.items():
        for i, v in enumerate(getattr(PAPER, name)):
            if float(v).is_integer():
                continue  # an integer (W_y's 2) is too common a value to search for
            found[f"the paper's {name}[{i}]"] = (
                rf"{spelled}(?:\[\d\]|_\{{?\d\}}?|,\s*\d)?\"?\s*[=:]\s*"
                rf"(?:diag|\\mathrm\{{diag\}})?[(\[\s]*{_number(v)}")
    return {k: re.compile(v) for k, v in found.items()}


def test_the_patterns_find_what_they_should_and_only_that():
    pat = patterns()
    w, k, e = (", ".join(f"{x:g}" for x in getattr(PAPER, n)) for n in ("W_y", "K_I", "e_th"))
    assert pat["the paper's W_y"].search(f"Q = np.diag([{w}])")
    assert pat["the paper's K_I"].search(f"K_I=({k})") and pat["the paper's e_th"].search(e)
    j1 = published.TABLE2_BY_KEY["J"].vs_c1
    assert pat["Table 2 J vs C1"].search(f"a J of {j1:.4f} against C1")
    assert not pat["Table 2 J vs C1"].search(f"{j1:.4f}1 or 1{j1:.4f}")
    assert not pat["the paper's K_I"].search(f"({k}1)")
    e1 = PAPER.e_th[0]
    assert pat["the paper's e_th[0]"].search(f"e_th[0] = {e1:g}")
    assert pat["the paper's e_th[0]"].search(f"$e_{{th}} = ({e1:g}")
    assert not pat["the paper's e_th[0]"].search(f"e_th = {e1:g}5")
    assert not pat["the paper's e_th[0]"].search(f"e_th = (0.5, {e1:g})")  # not that entry


def _searched_files():
    for folder in SEARCHED:
        for path in sorted((REPO_ROOT / folder).rglob("*")):
            if (path.is_file() and path.suffix in SUFFIXES and "__pycache__" not in path.parts
                    and path != REPO_ROOT / "refrig" / "published.py"):
                yield path


@pytest.mark.parametrize("folder", SEARCHED)
def test_no_file_spells_the_papers_numbers(folder):
    pat = patterns()
    hits = []
    for path in _searched_files():
        if path.relative_to(REPO_ROOT).parts[0] != folder:
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            hits += [f"{path.relative_to(REPO_ROOT)}:{n}: {name}: {line.strip()}"
                     for name, p in pat.items() if p.search(line)]
    assert not hits, "read these from refrig.published instead:\n" + "\n".join(hits)


def test_published_entries_hold_the_papers_j_and_every_other_entry():
    table = published.published_entries()
    assert list(table.columns) == ["method", "J", "against", "source"]
    assert len(table) == 2 + len(published.OTHER_J)
    paper = table.iloc[:2].set_index("against")["J"]
    assert paper["C1"] == published.TABLE2_BY_KEY["J"].vs_c1
    assert paper["C2"] == published.TABLE2_BY_KEY["J"].vs_c2
    assert table.iloc[2:]["J"].tolist() == [r.J for r in published.OTHER_J]
    # relative indices: a published J below 0 or a missing baseline would be a misread entry
    assert (table["J"] > 0).all() and table["against"].notna().all()
