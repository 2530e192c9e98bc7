"""A wheel carries the data a run reads: every file of data/input and data/generated, as
refrig/_data/..., beside every module; none of the stored studies. The wheel is built here from
a copy of the files the build reads (about 3 s, with the build tools of this environment, no
download); .ci/wheel_smoke.sh installs one and runs the commands from an empty folder."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest

from refrig import paths

#: What the build reads, copied into a scratch tree (the repository's data/results are left out
#: to show they are not needed; a build in place would also leave build/ in the checkout).
BUILD_FILES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> list[str]:
    # the build tools of this environment (no download): setuptools, and before 70.1 wheel
    setuptools = pytest.importorskip("setuptools")
    if tuple(int(v) for v in setuptools.__version__.split(".")[:2]) < (70, 1):
        pytest.importorskip("wheel")
    tree = tmp_path_factory.mktemp("tree")
    for name in BUILD_FILES:
        shutil.copy2(paths.REPO_ROOT / name, tree / name)
    shutil.copytree(paths.PACKAGE_DIR, tree / "refrig",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for folder in paths.PACKAGED_DATA_DIRS:
        shutil.copytree(folder, tree / folder.relative_to(paths.REPO_ROOT))
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "--disable-pip-version-check", "-w", str(out),
                    str(tree)], check=True, capture_output=True, text=True)
    (built,) = out.glob("refrig-*.whl")
    with zipfile.ZipFile(built) as z:
        return z.namelist()


def test_the_wheel_carries_every_data_file_a_run_reads(wheel):
    expected = set()
    for folder in paths.PACKAGED_DATA_DIRS:
        expected |= {f"refrig/{paths.PACKAGED_DATA}/{p.relative_to(paths.DATA_DIR).as_posix()}"
                     for p in folder.rglob("*") if p.is_file()}
    # the places the runs read, each in the wheel
    for place in (paths.PLANT_PARAMETERS_FILE, paths.IDENTIFIED_MODEL_FILE,
                  paths.SCENARIOS_DIR / "pid2018.toml", paths.BASELINES_DIR / "c2.toml",
                  paths.PUBLISHED_DIR / "known_facts.toml",
                  paths.VALIDATION_SCENARIOS_DIR / "seed-1001.toml"):
        assert f"refrig/_data/{place.relative_to(paths.DATA_DIR).as_posix()}" in expected, place
    data = {n for n in wheel if n.startswith("refrig/_data/")}
    assert data == expected


def test_the_wheel_carries_every_module_and_no_stored_study(wheel):
    modules = {f"refrig/{p.relative_to(paths.PACKAGE_DIR).as_posix()}"
               for p in paths.PACKAGE_DIR.rglob("*.py") if "__pycache__" not in p.parts}
    assert modules <= set(wheel), sorted(modules - set(wheel))
    assert not [n for n in wheel if "results" in n.split("/") or n.endswith(".pyc")]
    assert not [n for n in wheel if n.split("/")[0] not in ("refrig",)
                and not n.split("/")[0].endswith(".dist-info")]


def test_the_sdist_manifest_grafts_the_packaged_folders():
    # a wheel built from the sdist needs the same folders in it
    text = (paths.REPO_ROOT / "MANIFEST.in").read_text(encoding="utf-8")
    grafted = {line.split()[1] for line in text.splitlines() if line.startswith("graft ")}
    assert grafted == {f.relative_to(paths.REPO_ROOT).as_posix() for f in paths.PACKAGED_DATA_DIRS}


def test_an_editable_or_source_run_reads_the_checkout(tmp_path):
    assert paths.SOURCE_CHECKOUT and paths.DATA_DIR == paths.REPO_ROOT / "data"
    assert not (paths.PACKAGE_DIR / paths.PACKAGED_DATA).exists()  # nothing copied in git


def test_an_installed_package_reads_its_resources_and_writes_nothing_there(tmp_path):
    """The rule of refrig.paths, in a child interpreter on a package laid out as pip installs
    it: the package folder with _data/ in it, no pyproject.toml or data/ beside it."""
    site = tmp_path / "site-packages"
    shutil.copytree(paths.PACKAGE_DIR, site / "refrig",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(paths.SCENARIOS_DIR, site / "refrig" / "_data" / "input" / "scenarios")
    code = (
        "import refrig.paths as p\n"
        "from refrig.files import write_text_atomic\n"
        "print(p.SOURCE_CHECKOUT, p.DATA_DIR)\n"
        "print(p.existing(p.SCENARIOS_DIR / 'pid2018.toml').is_file())\n"
        "for f in (lambda: write_text_atomic('x', p.SCENARIOS_DIR / 'new.toml'),\n"
        "          lambda: p.require_source_checkout('refrig data scenarios')):\n"
        "    try:\n        f()\n    except p.InstalledDataError as e:\n        print(e)\n"
        "write_text_atomic('x', 'outside.txt')\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True, env={"PYTHONPATH": str(site), "PATH": ""})
    lines = out.stdout.splitlines()
    data = site / "refrig" / "_data"
    assert lines[0] == f"False {data}" and lines[1] == "True", out.stdout + out.stderr
    assert "writing data/ needs a source checkout" in lines[2] and str(data) in lines[2]
    assert lines[3].startswith("refrig data scenarios writes into data/") and (
        "needs a source checkout" in lines[3])
    assert not (data / "input" / "scenarios" / "new.toml").exists()
    assert (tmp_path / "outside.txt").read_text() == "x"
