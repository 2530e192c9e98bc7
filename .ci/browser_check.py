"""Open every page of the built book in headless Chromium, offline, and check what a reader sees.

Usage: ``python .ci/browser_check.py [HTML_DIR] [--chromium PATH]`` (default ``_build/html`` and
``/usr/bin/chromium``, Debian's package). Each page is opened from ``file://`` with the browser's
network switched off, after MathJax has typeset it. A page fails when

- raw TeX is left in its text: ``\\(``, ``\\[`` or ``$$`` outside rendered math, code and scripts
  (the math did not render, e.g. MathJax did not load), or MathJax reports a TeX error;
- an image is broken (did not load, or has no size);
- a figure is missing: a ``<figure>`` with no loaded image (nor table) in it, or a matplotlib figure printed as
  text (``<Figure size 640x480 with 1 Axes>``) instead of drawn;
- an internal link is broken: its target file is not in the build, or its ``#anchor`` is not an
  id on the target page;
- code, a table or an image is wider than the text column at 1400 px (the reader would scroll
  sideways);
- JavaScript raises, logs an error to the console, or a resource fails to load;
- the page asks for anything on the network (the book must read offline);
- an output shows a Python warning, an error or a traceback (a stderr stream, or text such as
  ``RuntimeWarning:``, ``Traceback (most recent call last)``): the reader sees plumbing;
- a machine path (``/root/``, ``/tmp/``, ``/home/``) is in the text or an output;
- a table cell reads ``NaN`` (say what the missing value means instead);
- a table or an image of the study has no numbered caption (the API reference's generated
  tables and Sphinx's index pages are left out);
- at 400 px (a phone), a table reaches past the viewport outside a box that scrolls, or a caption
  reaches past it at all (the reader could not see its end).

``--self-test`` first proves the check can fail: it writes a small site with one good page and
one page for each fault above, and exits non-zero unless the good page passes and every faulty
page fails for its own reason. ``--screenshots DIR`` also saves each page's first screen.

It prints one line per failure and a closing ``N passed, N failed`` line (pages), and exits non-zero
if any page failed or if no page was found. It drives Chromium through the Chrome DevTools protocol
with playwright's Python client (``playwright`` in environment/requirements.txt), using the system's
Chromium: it never downloads a browser.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urldefrag, urljoin, urlparse

from playwright.sync_api import Error as PlaywrightError
from playwright.sync_api import sync_playwright

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

# Folders of the build that hold assets, not pages.
ASSET_DIRS = {"_static", "_sources", "_images", "_downloads", ".doctrees", "_panels_static"}

RAW_TEX = re.compile(r"\\\(|\\\[|\$\$")
WARNING_TEXT = re.compile(r"\b[A-Z][A-Za-z]*(?:Warning|Error):|Traceback \(most recent call last\)")
MACHINE_PATH = re.compile(r"/(?:root|tmp|home)/")
NARROW_PX = 400
# Sphinx's own index pages and the API reference: their tables are listings and docstrings,
# not the study's tables.
GENERATED_PAGES = {"genindex.html", "py-modindex.html", "search.html", "api.html"}
PRINTED_FIGURE = re.compile(r"<Figure size \d+x\d+ with \d+ Axes>")
REDIRECT = re.compile(r'<meta http-equiv="refresh" content="\d+;\s*url=([^"]+)"', re.IGNORECASE)

# Collected in the page after load. Text nodes inside these elements are not the page's prose:
# code (which may legitimately hold TeX, e.g. a matplotlib label), scripts, and rendered math.
PAGE_SCRIPT = r"""
async () => {
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    await MathJax.startup.promise;
  }
  const skip = new Set(["SCRIPT", "STYLE", "PRE", "CODE", "TEXTAREA", "NOSCRIPT",
                        "MJX-CONTAINER", "MJX-ASSISTIVE-MML"]);
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  const texts = [];
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    let el = node.parentElement, skipped = false;
    while (el) {
      if (skip.has(el.tagName)) { skipped = true; break; }
      el = el.parentElement;
    }
    if (!skipped) texts.push(node.nodeValue);
  }
  const outputText = Array.from(document.querySelectorAll(".cell_output, .output"))
    .map(el => el.innerText).join("\n");
  // Code, tables and images wider than their box, or reaching past the text column, make the
  // reader scroll sideways.
  const article = document.querySelector("article");
  const right = article ? article.getBoundingClientRect().right : window.innerWidth;
  const wide = Array.from(document.querySelectorAll("article pre, article table, article img"))
    .filter(el => el.offsetParent !== null && (el.scrollWidth > el.clientWidth + 1 ||
                                               el.getBoundingClientRect().right > right + 1))
    .map(el => el.tagName.toLowerCase() + (el.closest("[id]") ? " in #" + el.closest("[id]").id : "")
         + ": " + (el.innerText || el.getAttribute("alt") || "").slice(0, 60).replace(/\s+/g, " "));
  const images = Array.from(document.images).map(img => ({
    src: img.currentSrc || img.src,
    ok: img.complete && img.naturalWidth > 0 && img.naturalHeight > 0,
  }));
  const figures = Array.from(document.querySelectorAll("figure, div.figure")).map(fig => ({
    id: fig.id || (fig.querySelector("[id]") || {}).id || "",
    // a figure shows a loaded image, a drawing, or (a captioned table glued as a figure) a table
    drawn: Array.from(fig.querySelectorAll("img, svg, object, canvas, table"))
      .some(el => el.tagName !== "IMG" || (el.complete && el.naturalWidth > 0)),
  }));
  const links = Array.from(document.querySelectorAll("a[href]")).map(a => a.href);
  const ids = Array.from(document.querySelectorAll("[id], a[name]"))
    .map(el => el.id || el.getAttribute("name"));
  const stderr = Array.from(document.querySelectorAll(".output.stderr"))
    .map(el => el.innerText.slice(0, 80).replace(/\s+/g, " "));
  const nanCells = Array.from(document.querySelectorAll("article td, article th"))
    .filter(el => /^\s*(nan|NaN|<NA>)\s*$/.test(el.innerText))
    .map(el => (el.closest("table[id]") || {}).id || (el.closest("[id]") || {}).id || "");
  // a table or image of the study carries a numbered caption: its own <caption>, or the caption
  // of the figure it sits in; the API reference's generated tables (autodoc, autosummary) do not
  const generated = el => el.closest("dl.py, dl.class, dl.function, .autosummary, .field-list");
  const numbered = el => {
    const own = el.tagName === "TABLE" && el.querySelector(":scope > caption .caption-number");
    const fig = el.closest("figure, div.figure, table");
    return !!(own || (fig && fig !== el && fig.querySelector(".caption-number"))
              || (el.closest("figure") && el.closest("figure").querySelector(".caption-number")));
  };
  const uncaptioned = Array.from(document.querySelectorAll("article table, article img"))
    .filter(el => el.offsetParent !== null && !generated(el) && !numbered(el))
    .map(el => el.tagName.toLowerCase() + (el.closest("[id]") ? " in #" + el.closest("[id]").id : "")
         + ": " + (el.innerText || el.getAttribute("alt") || el.getAttribute("src") || "")
           .slice(0, 50).replace(/\s+/g, " "));
  const texErrors = Array.from(document.querySelectorAll("mjx-merror"))
    .map(el => el.getAttribute("data-mjx-error") || el.textContent);
  return {
    text: texts.join(" "), outputText, wide, images, figures, links, ids, texErrors, stderr,
    nanCells, uncaptioned,
    mathjax: !!(window.MathJax && MathJax.startup),
    rendered: document.querySelectorAll("mjx-container").length,
    width: document.documentElement.scrollWidth, viewport: window.innerWidth,
  };
}
"""


# Run at 400 px: tables that reach past the viewport outside a box that scrolls, and captions
# that reach past it at all.
NARROW_SCRIPT = r"""
() => {
  const vw = window.innerWidth;
  const scrolls = el => {
    for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) {
      const o = getComputedStyle(a).overflowX;
      if ((o === "auto" || o === "scroll") && a.getBoundingClientRect().right <= vw + 1) return true;
    }
    return false;
  };
  // a table may be wider inside a box that scrolls; a caption must wrap to the viewport, or the
  // reader sees it clipped at the edge of that box
  const captions = new Set(["CAPTION", "FIGCAPTION"]);
  return Array.from(document.querySelectorAll("article table, article caption, article figcaption"))
    .filter(el => el.offsetParent !== null && el.getBoundingClientRect().right > vw + 1
            && (captions.has(el.tagName) || !scrolls(el)))
    .map(el => el.tagName.toLowerCase() + (el.closest("[id]") ? " in #" + el.closest("[id]").id : "")
         + ": " + (el.innerText || "").slice(0, 50).replace(/\s+/g, " "));
}
"""


@dataclass
class PageResult:
    path: Path
    failures: list[str] = field(default_factory=list)
    links: list[str] = field(default_factory=list)
    ids: set[str] = field(default_factory=set)


def pages_of(html_dir: Path) -> list[Path]:
    """Every built HTML page, leaving out the asset folders."""
    return sorted(
        p for p in html_dir.rglob("*.html")
        if not ASSET_DIRS.intersection(p.relative_to(html_dir).parts[:-1])
    )


def snippet(text: str, match: re.Match, width: int = 40) -> str:
    start, end = max(0, match.start() - width), min(len(text), match.end() + width)
    return " ".join(text[start:end].split())


def check_page(context, path: Path, timeout_ms: int, screenshot: Path | None) -> PageResult:
    """Open one page and collect what is wrong with it (links are checked later, across pages)."""
    result = PageResult(path)
    redirect = REDIRECT.search(path.read_text(encoding="utf-8", errors="replace")[:2000])
    if redirect:  # a stub such as the root index.html: its target must exist, nothing to render
        result.links = [urljoin(path.as_uri(), redirect.group(1))]
        return result
    page = context.new_page()
    page.on("pageerror", lambda exc: result.failures.append(f"JavaScript error: {exc}"))
    page.on("console", lambda msg: result.failures.append(f"console error: {msg.text}")
            if msg.type == "error" else None)
    page.on("requestfailed", lambda req: result.failures.append(
        f"resource failed to load: {req.url} ({req.failure})"))
    page.on("request", lambda req: result.failures.append(f"network request: {req.url}")
            if urlparse(req.url).scheme not in ("file", "data", "blob", "about") else None)
    try:
        page.goto(path.as_uri(), wait_until="load", timeout=timeout_ms)
        data = page.evaluate(PAGE_SCRIPT)
        if screenshot is not None:
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(screenshot))  # the first screen, as a reader opens it
        page.set_viewport_size({"width": NARROW_PX, "height": 900})
        page.wait_for_timeout(50)  # let the layout follow the new width
        narrow = page.evaluate(NARROW_SCRIPT)
    except PlaywrightError as exc:  # a page that cannot be opened or read fails, with the reason
        result.failures.append(f"could not open the page: {exc}")
        page.close()
        return result
    page.close()

    for match in RAW_TEX.finditer(data["text"]):
        result.failures.append(f"raw TeX in the text: ...{snippet(data['text'], match)}...")
    for error in data["texErrors"]:
        result.failures.append(f"MathJax TeX error: {error}")
    for image in data["images"]:
        if not image["ok"]:
            result.failures.append(f"broken image: {image['src']}")
    for figure in data["figures"]:
        if not figure["drawn"]:
            result.failures.append(f"figure without a drawn image: #{figure['id']}")
    for match in PRINTED_FIGURE.finditer(data["outputText"]):
        result.failures.append(f"figure printed as text instead of drawn: {match.group(0)}")
    for wide in data["wide"]:
        result.failures.append(f"scrolls sideways at 1400 px: {wide}")
    for text in data["stderr"]:
        result.failures.append(f"warning or error in an output: {text}")
    for match in WARNING_TEXT.finditer(data["outputText"]):
        result.failures.append(
            f"warning or error in an output: ...{snippet(data['outputText'], match)}...")
    for source in (data["text"], data["outputText"]):
        for match in MACHINE_PATH.finditer(source):
            result.failures.append(f"machine path in the page: ...{snippet(source, match)}...")
    for where in dict.fromkeys(data["nanCells"]):
        result.failures.append(f"NaN in a table: #{where}")
    if path.name not in GENERATED_PAGES:
        for what in data["uncaptioned"]:
            result.failures.append(f"table or figure without a numbered caption: {what}")
    for what in narrow:
        result.failures.append(f"wider than the viewport at {NARROW_PX} px: {what}")
    result.links = data["links"]
    result.ids = set(data["ids"])
    return result


def check_links(results: dict[Path, PageResult], html_dir: Path) -> None:
    """Every file:// link must reach a file of the build, and its #anchor an id on that page."""
    root = html_dir.resolve()
    for result in results.values():
        for href in result.links:
            url, fragment = urldefrag(href)
            if urlparse(url).scheme != "file":
                continue  # http(s), mailto: outside the book; not checkable offline
            target = Path(unquote(urlparse(url).path))
            if not target.is_relative_to(root):
                result.failures.append(f"link leaves the book: {href}")
                continue
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                result.failures.append(f"broken link: {href} (no such file in the build)")
                continue
            if fragment and target in results and unquote(fragment) not in results[target].ids:
                result.failures.append(f"broken link: {href} (no #{fragment} on that page)")


def check_site(html_dir: Path, chromium: str, timeout_s: float,
               screenshots: Path | None = None) -> dict[Path, PageResult]:
    """Check every page under ``html_dir``; the result of each page, by its resolved path."""
    results: dict[Path, PageResult] = {}
    with tempfile.TemporaryDirectory(prefix="refrig-chromium-") as profile, sync_playwright() as pw:
        # A fresh profile each run; offline=True makes every network request fail, so a page that
        # still loads something from the internet is caught (and reported by the request hook).
        context = pw.chromium.launch_persistent_context(
            profile, executable_path=chromium, headless=True, args=CHROMIUM_ARGS,
            offline=True, viewport={"width": 1400, "height": 900},
        )
        try:
            for path in pages_of(html_dir):
                shot = None
                if screenshots is not None:
                    shot = screenshots / path.relative_to(html_dir).with_suffix(".png")
                results[path.resolve()] = check_page(context, path, int(timeout_s * 1000), shot)
        finally:
            context.close()
    check_links(results, html_dir)
    return results


# The self-test's site: MathJax from the installed sphinx-mathjax-offline, configured as Sphinx and
# MyST configure it (only elements of class "math" are typeset), and one page per fault.
_PNG_1PX = ("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5E"
            "rkJggg==")
_PAGE = """<!DOCTYPE html><html><head><meta charset="utf-8">
<script>window.MathJax = {{options: {{processHtmlClass: "math", ignoreHtmlClass: "document"}}}};
</script><style>caption {{ max-width: calc(100vw - 2.5rem); position: sticky; left: 0; }}</style><script defer src="{mathjax}"></script></head>
<body><div class="document"><article>
<h1 id="top">{name}</h1>
<p>Inline <span class="math notranslate nohighlight">\\(A_v\\)</span> and a display</p>
<div class="math notranslate nohighlight">\\[\\frac{{dM}}{{dt}} = \\dot m\\]</div>
<figure id="fig-dot"><img src="dot.png" alt="a dot">
<figcaption><span class="caption-number">Fig. 1 </span>A dot.</figcaption></figure>
<table id="tbl-one"><caption><span class="caption-number">Table 1 </span>A table.</caption>
<tr><td>1</td></tr></table>
<div style="overflow-x: auto"><table id="tbl-wide">
<caption><span class="caption-number">Table 2 </span>Wider than a phone, in a box that scrolls.</caption>
<tr><td style="font-family: monospace">{wide_cell}</td></tr></table></div>
<p><a href="good.html#top">a link</a></p>
{extra}
</article></div></body></html>
"""
_FAULTS = {
    "good": ("", None),
    "raw_tex": ("<p>A formula outside math mode: \\(T_{sh}\\).</p>", "raw TeX"),
    "tex_error": ('<p><span class="math">\\(\\frac{1}\\)</span></p>', "MathJax TeX error"),
    "broken_image": ('<p><img src="no-such-image.png" alt=""></p>', "broken image"),
    "missing_figure": ("<figure id=\"fig-empty\"><figcaption>Nothing.</figcaption></figure>",
                       "figure without a drawn image"),
    "printed_figure": ('<div class="cell_output"><pre>&lt;Figure size 6x4 with 1 Axes&gt;</pre></div>',
                       "figure printed as text"),
    "broken_link": ('<p><a href="no-such-page.html">x</a></p>', "broken link"),
    "broken_anchor": ('<p><a href="good.html#no-such-id">x</a></p>', "broken link"),
    "js_error": ("<script>undefinedFunction();</script>", "JavaScript error"),
    "too_wide": ('<pre style="white-space: pre">' + "x" * 400 + "</pre>", "scrolls sideways"),
    "network": ('<script src="http://127.0.0.1:9/x.js"></script>', "network request"),
    "stderr_output": (('<div class="cell_output"><div class="output stderr"><pre>x.py:3: '
                      'RuntimeWarning: bad</pre></div></div>'), "warning or error in an output"),
    "warning_text": (('<div class="cell_output"><div class="output text_plain"><pre>'
                     'UserWarning: something</pre></div></div>'), "warning or error in an output"),
    "machine_path": ("<p>Stored in /home/user/x.csv.</p>", "machine path"),
    "nan_cell": (('<table id="tbl-nan"><caption><span class="caption-number">Table 3 </span>'
                 "Missing.</caption><tr><td>NaN</td></tr></table>"), "NaN in a table"),
    "uncaptioned_table": ("<table><tr><td>1</td></tr></table>",
                          "table or figure without a numbered caption"),
    "uncaptioned_image": ('<p><img src="dot.png" alt="bare"></p>',
                          "table or figure without a numbered caption"),
    "narrow_overflow": ('<table id="tbl-n"><caption><span class="caption-number">Table 4 </span>'
                        'Wide, outside a box that scrolls.</caption><tr><td>' + "y" * 120
                        + "</td></tr></table>", "wider than the viewport"),
    "clipped_caption": ('<div style="overflow-x: auto"><table id="tbl-c"><caption style="max-width: none">'
                        '<span class="caption-number">Table 5 </span>' + "z" * 120
                        + "</caption><tr><td>1</td></tr></table></div>",
                        "wider than the viewport"),
}


def self_test(chromium: str, timeout_s: float) -> int:
    """Check a small site with a known fault per page; 0 if every verdict is the expected one."""
    import base64
    import importlib.util

    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    if spec is None or not spec.origin:
        print("browser_check --self-test: sphinx-mathjax-offline is not installed", file=sys.stderr)
        return 1
    mathjax = (Path(spec.origin).parent / "static" / "mathjax" / "tex-chtml.js").as_uri()
    wrong = 0
    with tempfile.TemporaryDirectory(prefix="refrig-browser-self-test-") as tmp:
        site = Path(tmp)
        (site / "dot.png").write_bytes(base64.b64decode(_PNG_1PX))
        for name, (extra, _) in _FAULTS.items():
            page = _PAGE.format(mathjax=mathjax, name=name, extra=extra, wide_cell="x" * 100)
            (site / f"{name}.html").write_text(page, encoding="utf-8")
        results = check_site(site, chromium, timeout_s)
        for name, (_, expected) in _FAULTS.items():
            failures = results[(site / f"{name}.html").resolve()].failures
            if expected is None:
                ok = not failures
            else:
                ok = any(f.startswith(expected) for f in failures)
            wrong += not ok
            verdict = "as expected" if ok else "WRONG"
            print(f"self-test {name}: {verdict}; expected {expected or 'no failure'}, "
                  f"got {failures or 'no failure'}")
    print(f"browser_check self-test: {len(_FAULTS) - wrong} passed, {wrong} failed")
    return 1 if wrong else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("html_dir", nargs="?", default="_build/html", type=Path)
    parser.add_argument("--chromium", default="/usr/bin/chromium",
                        help="the Chromium executable (default: Debian's /usr/bin/chromium)")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per page")
    parser.add_argument("--screenshots", type=Path, default=None, metavar="DIR",
                        help="also save each page's first screen (1400x900) as DIR/<page>.png")
    parser.add_argument("--self-test", action="store_true",
                        help="check a small site with known faults instead of the book")
    args = parser.parse_args(argv)
    if not Path(args.chromium).is_file():
        print(f"browser_check: no Chromium at {args.chromium} (apt-get install chromium)",
              file=sys.stderr)
        return 1
    if args.self_test:
        return self_test(args.chromium, args.timeout)

    html_dir = args.html_dir.resolve()
    pages = pages_of(html_dir) if html_dir.is_dir() else []
    if not pages:
        print(f"browser_check: no HTML page under {html_dir}; build the book first", file=sys.stderr)
        return 1
    results = check_site(html_dir, args.chromium, args.timeout, args.screenshots)

    failed = 0
    for path, result in results.items():
        rel = path.relative_to(html_dir)
        if result.failures:
            failed += 1
            for failure in dict.fromkeys(result.failures):  # each distinct failure once
                print(f"FAIL {rel}: {failure}")
        else:
            print(f"ok   {rel}")
    print(f"browser_check: {len(results) - failed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
