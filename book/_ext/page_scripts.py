"""Sphinx extension of the book: each inline script once per page.

sphinx-thebe and sphinx-togglebutton add inline scripts after the HTML builder exists; Sphinx 7.4
then lists each of them twice, once with the file name ``None`` and once with ``""``, which its own
de-duplication does not see as equal. So sphinx-thebe's ``const THEBE_JS_URL = ...`` is written
twice into every page, and a browser raises ``SyntaxError: Identifier 'THEBE_JS_URL' has already
been declared`` on the second copy. This extension drops exact repeats of a script from each page's
list before the page is written (the first copy, in its place, stays).
"""

from __future__ import annotations


def _key(script) -> tuple:
    """What makes two scripts the same: the file (``None`` and ``""`` both mean inline) and the
    attributes, the inline body among them."""
    attributes = getattr(script, "attributes", {}) or {}
    filename = getattr(script, "filename", script) or ""
    return (str(filename), tuple(sorted((k, str(v)) for k, v in attributes.items())))


def drop_repeated_scripts(app, pagename, templatename, context, doctree) -> None:
    """Keep the first of each identical script in ``context['script_files']``."""
    scripts = context.get("script_files")
    if not scripts:
        return
    seen: set[tuple] = set()
    kept = []
    for script in scripts:
        key = _key(script)
        if key not in seen:
            seen.add(key)
            kept.append(script)
    context["script_files"] = kept


def setup(app):
    # After every extension has added its scripts (they use the default priority, 500).
    app.connect("html-page-context", drop_repeated_scripts, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
