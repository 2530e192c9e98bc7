"""The publishing set-up: the GitHub Pages workflow, the book's buttons, Binder, offline math.

The workflow runs on GitHub only, so here its YAML is parsed and its structure checked: it builds
with the README's command, checks the pages in a browser, and deploys ``_build/html``.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest
import yaml

from refrig.paths import REPO_ROOT

WORKFLOW = REPO_ROOT / ".github" / "workflows" / "book.yml"


def _workflow() -> dict:
    return yaml.safe_load(WORKFLOW.read_text(encoding="utf-8"))


def _config() -> dict:
    return yaml.safe_load((REPO_ROOT / "_config.yml").read_text(encoding="utf-8"))


def _readme_book_command() -> str:
    """The command the README gives for building the book (its first ``make book`` line)."""
    readme = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(r"^(make book)\b", readme, flags=re.MULTILINE)
    assert match, "README.md gives no `make book` command"
    return match.group(1)


def _steps(job: dict) -> list[dict]:
    steps = job["steps"]
    assert isinstance(steps, list) and steps, "a job without steps"
    return steps


def test_workflow_triggers_on_pushes_to_main():
    workflow = _workflow()
    # PyYAML reads the bare key `on` as the boolean True (YAML 1.1).
    triggers = workflow.get("on", workflow.get(True))
    assert triggers["push"]["branches"] == ["main"]
    assert "workflow_dispatch" in triggers


def test_workflow_may_deploy_pages():
    permissions = _workflow()["permissions"]
    assert permissions["pages"] == "write"
    assert permissions["id-token"] == "write"
    assert permissions["contents"] == "read"


def test_build_job_runs_the_readme_command_on_python_311():
    build = _workflow()["jobs"]["build"]
    steps = _steps(build)
    uses = [step.get("uses", "") for step in steps]
    assert any(u.startswith("actions/checkout@") for u in uses)
    setup = next(step for step in steps if step.get("uses", "").startswith("actions/setup-python@"))
    assert str(setup["with"]["python-version"]) == "3.11"
    runs = [step.get("run", "").strip() for step in steps]
    assert _readme_book_command() in runs, f"no step runs {_readme_book_command()!r}: {runs}"
    # The browser check runs on the built pages, after the build and before the upload.
    check = next(i for i, run in enumerate(runs) if ".ci/browser_check.py _build/html" in run)
    assert runs.index(_readme_book_command()) < check
    upload = next(i for i, step in enumerate(steps)
                  if step.get("uses", "").startswith("actions/upload-pages-artifact@"))
    assert check < upload
    assert steps[upload]["with"]["path"] == "_build/html"


def test_deploy_job_deploys_the_uploaded_site():
    deploy = _workflow()["jobs"]["deploy"]
    assert deploy["needs"] == "build"
    assert deploy["environment"]["name"] == "github-pages"
    step = _steps(deploy)[0]
    assert step["uses"].startswith("actions/deploy-pages@")
    assert step["id"] in deploy["environment"]["url"]


def test_every_action_is_pinned_to_a_major_version():
    for job in _workflow()["jobs"].values():
        for step in _steps(job):
            if "uses" in step:
                assert re.fullmatch(r"[\w.-]+/[\w.-]+@v\d+", step["uses"]), step["uses"]


def test_repository_url_is_one_github_setting():
    config = _config()
    url = config["repository"]["url"]
    assert re.fullmatch(r"https://github\.com/[\w.-]+/[\w.-]+", url), url
    assert config["repository"]["branch"] == "main"
    # Set once: no other configuration file repeats the address.
    for path in (WORKFLOW, REPO_ROOT / "_toc.yml", *sorted((REPO_ROOT / ".binder").iterdir())):
        assert url not in path.read_text(encoding="utf-8"), f"{path.name} repeats {url}"


def test_book_has_repository_download_and_binder_buttons():
    config = _config()
    assert config["html"]["use_repository_button"] is True
    assert config["html"].get("use_download_button", True) is True
    assert config["launch_buttons"]["binderhub_url"].startswith("https://")


def test_binder_installs_the_pinned_environment_and_refrig():
    binder = REPO_ROOT / ".binder"
    requirements = (binder / "requirements.txt").read_text(encoding="utf-8")
    assert "-r ../environment/requirements.txt" in requirements.splitlines()
    assert (binder / "runtime.txt").read_text(encoding="utf-8").strip() == "python-3.11"
    assert "pip install --no-deps -e ." in (binder / "postBuild").read_text(encoding="utf-8")


@pytest.mark.book_environment  # the book's build tools, pinned in environment/
def test_math_is_served_from_the_built_site():
    extensions = _config()["sphinx"]["extra_extensions"]
    assert "sphinx-mathjax-offline" in extensions
    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    assert spec is not None and spec.origin, "sphinx-mathjax-offline is not installed"
    static = Path(spec.origin).parent / "static" / "mathjax"
    assert (static / "tex-chtml.js").is_file()
    assert any((static / "output" / "chtml" / "fonts").rglob("*.woff")), "no MathJax fonts"


def _page_scripts():
    path = REPO_ROOT / "book" / "_ext" / "page_scripts.py"
    spec = importlib.util.spec_from_file_location("page_scripts", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("page_scripts", module)
    spec.loader.exec_module(module)
    return module


@pytest.mark.book_environment  # the book's extension on the Sphinx that jupyter-book pins
def test_page_scripts_keeps_each_inline_script_once():
    from sphinx.builders.html._assets import _JavaScript

    scripts = [
        _JavaScript("_static/doctools.js", priority=200),
        _JavaScript(None, body="const A = 1"),
        _JavaScript("_static/thebe.js", **{"async": "async"}),
        _JavaScript("", body="const A = 1"),  # the repeat Sphinx 7.4 writes
        _JavaScript(None, body="const B = 2"),
        _JavaScript("_static/doctools.js", priority=200),
    ]
    context = {"script_files": list(scripts)}
    _page_scripts().drop_repeated_scripts(None, "page", "page.html", context, None)
    assert context["script_files"] == [scripts[0], scripts[1], scripts[2], scripts[4]]
