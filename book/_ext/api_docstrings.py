"""Sphinx extension of the book: NumPy-style docstrings for the API reference (``book/api.md``).

It loads :mod:`sphinx.ext.napoleon` and keeps it away from the docstrings of data, attributes
and properties. Napoleon reads the first line of such a docstring as ``type: description`` (its
Google-style rule for attributes, which it applies to NumPy docstrings as well), so that a
comment such as ``#: Operating point: inputs and outputs`` would be shown as an attribute of type
"Operating point" and, under ``-n``, warn that no class "Operating point" exists. This project
writes those docstrings as prose (the type is in the value), so they are passed on unchanged;
functions, classes, methods and modules still go through napoleon.

It also shows the value of a constant that holds a path under the repository (``DATA_DIR``) as
``<repository>/data``: the value is computed where the package is, and the book must not print
the folder of the clone that built it.
"""

from __future__ import annotations

from pathlib import Path

from sphinx.ext import autodoc, napoleon

#: The repository's root (this file is ``book/_ext/api_docstrings.py``).
REPOSITORY = Path(__file__).resolve().parents[2]

#: Kinds of object whose docstring is prose, not ``type: description``.
PROSE = ("data", "attribute", "property")


def process_docstring(app, what, name, obj, options, lines) -> None:
    """Napoleon's conversion, except for :data:`PROSE` docstrings."""
    if what not in PROSE:
        napoleon._process_docstring(app, what, name, obj, options, lines)


def _describe(describe):
    """``describe`` (autodoc's ``object_description``) with the repository's root replaced."""
    def description(obj, *args, **kwargs) -> str:
        return describe(obj, *args, **kwargs).replace(str(REPOSITORY), "<repository>")

    return description


def setup(app):
    app.setup_extension("sphinx.ext.napoleon")
    for listener in list(app.events.listeners.get("autodoc-process-docstring", ())):
        if listener.handler is napoleon._process_docstring:
            app.disconnect(listener.id)
    app.connect("autodoc-process-docstring", process_docstring)
    if not getattr(autodoc.object_description, "_repository_relative", False):
        autodoc.object_description = _describe(autodoc.object_description)
        autodoc.object_description._repository_relative = True
    return {"parallel_read_safe": True, "parallel_write_safe": True}
