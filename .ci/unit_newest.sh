#!/usr/bin/env bash
# The unit tests (tests/) on the newest Python this machine has, 3.13 or else 3.12, with the
# package's dependencies unpinned, as a user's `pip install` gets them from the registry (the
# pins of environment/ are the book's, on Python 3.11: `make test` runs the same tests there).
#
# A fresh virtual environment in a temporary folder (removed at the end) gets `pip install -e
# .[gym,tune]` and the test tools; refrig's own caches (REFRIG_CACHE: property fits, compiled plants)
# go to that folder too, so the run starts from nothing, as on a new machine. The tests marked
# book_environment, which check the pinned environment itself (its versions), are left out
# here; every other test runs, the ones comparing with files that the pinned environment wrote
# to the tolerance they state for other library versions.
#
# REFRIG_TEST_PYTHON=/path/to/python3.12 runs it on that Python instead.
# No Python 3.12 or 3.13 (on PATH or under pyenv): a note and exit 0, except under CI=true,
# where that is a failure (CI must not pass without the run).
set -euo pipefail

repo="$(cd "$(dirname "$0")/.." && pwd)"

newest_python() {
    local v p
    for v in 3.13 3.12; do
        if p="$(command -v "python$v")" && "$p" -c '' 2>/dev/null; then
            echo "$p"; return 0
        fi
        if command -v pyenv >/dev/null; then  # a pyenv shim answers only with PYENV_VERSION
            p="$(ls -d "$(pyenv root)"/versions/"$v".*/bin/"python$v" 2>/dev/null \
                | sort -V | tail -n 1)"
            if [ -n "$p" ] && "$p" -c '' 2>/dev/null; then echo "$p"; return 0; fi
        fi
    done
    return 1
}

if [ -n "${REFRIG_TEST_PYTHON:-}" ]; then  # another Python of the matrix, e.g. 3.12
    python="$REFRIG_TEST_PYTHON"
elif ! python="$(newest_python)"; then
    if [ "${CI:-}" = "true" ]; then
        echo "unit_newest: no Python 3.13 or 3.12 on this machine" >&2
        exit 1
    fi
    echo "unit_newest: no Python 3.13 or 3.12 found; the unit tests on it are not run"
    exit 0
fi

work="$(mktemp -d "${TMPDIR:-/tmp}/refrig-newest.XXXXXX")"
trap 'rm -rf "$work"' EXIT
SECONDS=0
echo "unit_newest: $("$python" -V) ($python), a fresh environment in $work"
"$python" -m venv "$work/venv"
# the extras gym and tune (Optuna, its CMA-ES sampler, Dask distributed) and the test tools:
# pytest, hypothesis; PyYAML and jupytext (the tests that read the book's configuration and
# chapters); setuptools and wheel (the test that builds a wheel, which a 3.12+ venv lacks)
if ! "$work/venv/bin/python" -m pip install -e "$repo[gym,tune]" pytest hypothesis \
        pyyaml jupytext setuptools wheel > "$work/pip.log" 2>&1; then
    cat "$work/pip.log" >&2
    echo "unit_newest: the installation failed" >&2
    exit 1
fi
echo "unit_newest: installed in ${SECONDS} s: $("$work/venv/bin/python" -m pip list \
    --format=freeze 2>/dev/null | grep -iE '^(numpy|scipy|pandas|casadi|coolprop|control|daqp|nfoursid|matplotlib|optuna|distributed|gymnasium)==' \
    | tr '\n' ' ')"
cd "$repo"
REFRIG_CACHE="$work/cache" "$work/venv/bin/python" -m pytest -q -p no:cacheprovider \
    -m "not book_environment" tests
echo "unit_newest: unit tests passed on $("$python" -V) in ${SECONDS} s in total"
