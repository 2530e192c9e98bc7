"""The chapters' reading flow, checked on their sources (the browser check looks at the pages).

- Prose lives in Markdown: a computed number enters it through myst-nb's glue, never through a
  ``display(Markdown(...))`` paragraph written by a code cell.
- Every glued name that the Markdown uses is glued by a code cell of the same chapter.
- The set-up cell (the first code cell, the imports) is hidden behind a toggle or removed.
"""

from __future__ import annotations

import re

import jupytext
import pytest
import yaml

from refrig.paths import REPO_ROOT


def _toc_files(node) -> list[str]:
    found: list[str] = []
    if isinstance(node, dict):
        found += [node[k] for k in ("root", "file") if k in node]
        for value in node.values():
            if isinstance(value, (list, dict)):
                found += _toc_files(value)
    elif isinstance(node, list):
        for item in node:
            found += _toc_files(item)
    return found


def _chapters() -> list[str]:
    toc = yaml.safe_load((REPO_ROOT / "_toc.yml").read_text(encoding="utf-8"))
    out = []
    for entry in _toc_files(toc):
        path = REPO_ROOT / f"{entry}.md"
        if path.is_file() and "jupytext:" in path.read_text(encoding="utf-8")[:400]:
            out.append(entry)
    assert out, "no chapter in _toc.yml"
    return out


# The chapters whose prose has been moved into Markdown. A new chapter joins this list when its
# prose is converted; test_every_chapter_is_converted keeps it equal to _chapters().
CONVERTED = ("book/intro", "book/plant", "book/benchmark", "book/identification", "book/mpc",
             "book/conditional_integral", "book/results", "book/tuning", "book/optimized_tuning",
             "book/beyond", "book/noise_mismatch", "book/conclusions", "book/own_controller",
             "book/z_performance", "book/z_reproducibility")

GLUE_USE = re.compile(r"\{glue:(?:text|md|any|)\}`([A-Za-z_][A-Za-z0-9_]*)(?::[^`]*)?`"
                      r"|```\{glue:(?:figure|md|any|)\}\s+([A-Za-z_][A-Za-z0-9_]*)")
GLUE_DEF = re.compile(r"""glue\(\s*(?:f?["'])([A-Za-z_][A-Za-z0-9_{}]*)["']""")


def test_converted_chapters_are_chapters():
    assert set(CONVERTED) <= set(_chapters())


def test_every_chapter_is_converted():
    missing = sorted(set(_chapters()) - set(CONVERTED))
    assert not missing, (f"chapters whose prose is not yet in Markdown (convert them and add them "
                         f"to CONVERTED): {missing}")


@pytest.mark.parametrize("chapter", CONVERTED)
def test_no_prose_written_by_code_cells(chapter):
    nb = jupytext.read(REPO_ROOT / f"{chapter}.md")
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert "display(Markdown(" not in cell.source.replace(" ", ""), (
                f"{chapter}: a code cell writes prose with display(Markdown(...)); put the sentence "
                f"in Markdown and glue its numbers:\n{cell.source[:300]}")


@pytest.mark.parametrize("chapter", _chapters())
def test_every_glued_name_used_is_glued_in_the_chapter(chapter):
    nb = jupytext.read(REPO_ROOT / f"{chapter}.md")
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    defined = set(GLUE_DEF.findall(code))
    prefixes = {d.split("{", 1)[0] for d in defined if "{" in d}  # glue(f"name_{key}", ...)
    markdown = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    used = {a or b for a, b in GLUE_USE.findall(markdown)}
    missing = {u for u in used - defined if not any(u.startswith(p) for p in prefixes)}
    assert not missing, f"{chapter}: glued names used but never glued: {sorted(missing)}"


@pytest.mark.parametrize("chapter", CONVERTED)
def test_set_up_cell_is_hidden(chapter):
    nb = jupytext.read(REPO_ROOT / f"{chapter}.md")
    first = next(c for c in nb.cells if c.cell_type == "code")
    tags = set(first.metadata.get("tags", []))
    assert tags & {"hide-input", "remove-input", "remove-cell"}, (
        f"{chapter}: its first code cell (the set-up) is shown in full; tag it hide-input")


def test_intro_plan_names_every_chapter_in_order():
    """The introduction's chapter plan lists each chapter of _toc.yml (but itself and the
    references), in the table of contents' order, so that it cannot fall behind the book."""
    toc = yaml.safe_load((REPO_ROOT / "_toc.yml").read_text(encoding="utf-8"))
    expected = [e.split("/")[-1] for e in _toc_files(toc)
                if e not in (toc["root"], "book/references")]
    intro = (REPO_ROOT / "book" / "intro.md").read_text(encoding="utf-8")
    plan = intro.split("## Chapter plan", 1)[1].split("\n## ", 1)[0]
    named = re.findall(r"^\d+\. \*\*(?:Appendix: )?\{doc\}`([a-z_]+)`\*\*", plan,
                       flags=re.MULTILINE)
    assert named == expected, f"the intro's plan {named} is not the book's chapters {expected}"
