#!/usr/bin/env bash
# The package as a user outside the repository gets it: build the sdist and, from it, the wheel;
# check the wheel's contents (check-wheel-contents); install it into a fresh virtual environment
# on the newest Python this machine has, with its dependencies from the registry (unpinned: the
# R404A property fits are made of the CoolProp values the wheel carries, so a newer CoolProp
# changes nothing); then, from an empty folder, run simulate, benchmark (J equal to the
# repository's to 1e-9), scenario check, a user's controller `mine:Ctl` (a file in that folder)
# through `refrig evaluate` on pid2018 and the 50 validation scenarios, the one-line errors of a
# missing extra and of a write into the installed data, and, with the `tune` extra installed, a
# 2-trial `refrig tune`. Prints the time of every step; exits non-zero on any failure or mismatch.
#   .ci/wheel_smoke.sh            (called by .ci/run after the book's browser check)
# REFRIG_PYTHON: the repository's Python (default .venv/bin/python), which builds the wheel and
# runs the reference commands. The user's runs get their own HOME (so refrig's caches start
# empty, as on a user's first run) and no PYTHONPATH.
set -euo pipefail

repo="$(cd "$(dirname "$0")/.." && pwd)"
py="${REFRIG_PYTHON:-$repo/.venv/bin/python}"
work="$(mktemp -d "${TMPDIR:-/tmp}/refrig-wheel.XXXXXX")"
trap 'rm -rf "$work"' EXIT
SECONDS=0
say() { echo ".ci/wheel_smoke.sh: $* (${SECONDS} s)"; }
fail() { echo ".ci/wheel_smoke.sh: FAILED: $*" >&2; exit 1; }

# --- the wheel, built from the sdist (so the sdist is checked to carry the data too) -----------
"$py" -m build --outdir "$work/dist" "$repo" > "$work/build.log" 2>&1 \
    || { cat "$work/build.log"; fail "python -m build"; }
wheels=("$work"/dist/refrig-*.whl)
[ "${#wheels[@]}" -eq 1 ] && [ -f "${wheels[0]}" ] || fail "expected one wheel in $work/dist"
wheel="${wheels[0]}"
"$py" -m check_wheel_contents "$wheel"
say "built and checked $(basename "$wheel")"

# --- a fresh virtual environment on the newest Python here ------------------------------------
# nothing of the repository's environment leaks into it (a PYTHONPATH naming the checkout would
# make pip see refrig as installed already)
outside() { env -u PYTHONPATH -u PYTHONHOME -u VIRTUAL_ENV "$@"; }
newest=""
for minor in 3.13 3.12 3.11; do
    # pyenv's shims run python3.X only when PYENV_VERSION names an installed 3.X
    pv="$(pyenv versions --bare 2>/dev/null | grep -E "^${minor//./\\.}(\.[0-9]+)?$" \
          | sort -V | tail -n 1 || true)"
    if outside ${pv:+PYENV_VERSION="$pv"} "python$minor" -c "" 2>/dev/null; then
        outside ${pv:+PYENV_VERSION="$pv"} "python$minor" -m venv "$work/venv"
        newest="$minor"
        break
    fi
done
[ -n "$newest" ] || fail "no python3.13, python3.12 or python3.11 on this machine"
user_py="$work/venv/bin/python"
outside "$user_py" -m pip install -q --disable-pip-version-check "$wheel" > "$work/pip.log" 2>&1 \
    || { cat "$work/pip.log"; fail "pip install the wheel"; }
say "installed the wheel: $(outside "$user_py" -c 'import platform, casadi, numpy, scipy, CoolProp
print(f"Python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
      f"casadi {casadi.__version__}, CoolProp {CoolProp.__version__}")')"

# --- the user's runs: an empty folder, a new HOME, no PYTHONPATH --------------------------------
mkdir "$work/empty" "$work/home"
user() { (cd "$work/empty" && outside -u REFRIG_CACHE HOME="$work/home" \
          "$work/venv/bin/refrig" "$@"); }
# the repository's own run, for the numbers to compare with
repo_refrig() { (cd "$repo" && "$py" -m refrig "$@"); }

[ -z "$(ls -A "$work/empty")" ] || fail "the folder is not empty"
user simulate --controller c2 --out "$work/empty/c2.csv"
repo_refrig simulate --controller c2 --out "$work/repo_c2.csv" > /dev/null
say "refrig simulate --controller c2"

user benchmark --controller rmpc --json "$work/empty/rmpc.json"
repo_refrig benchmark --controller rmpc --json "$work/repo_rmpc.json" > /dev/null
outside "$user_py" - "$work/empty/c2.csv" "$work/repo_c2.csv" "$work/empty/rmpc.json" \
    "$work/repo_rmpc.json" <<'PY'
import csv, json, sys
mine, theirs = (list(csv.reader(open(p))) for p in sys.argv[1:3])
assert mine[0] == theirs[0] and len(mine) == len(theirs), "the c2 records differ in shape"
a, b = (json.load(open(p)) for p in sys.argv[3:5])
for ref in ("c1", "c2"):
    ja, jb = a["relative"][ref]["J"], b["relative"][ref]["J"]
    assert abs(ja - jb) <= 1e-9, f"rmpc J against {ref}: installed {ja!r}, repository {jb!r}"
    print(f"rmpc J against {ref}: installed {ja:.12f}, repository {jb:.12f}, "
          f"difference {ja - jb:+.1e}")
PY
say "refrig benchmark --controller rmpc: J equal to the repository's to 1e-9"

user scenario check pid2018
say "refrig scenario check pid2018"

# a user's controller, in a module of the folder: two PI loops (book/own_controller.md's)
cat > "$work/empty/mine.py" <<'PY'
import numpy as np


class Ctl:
    """Two PI loops: Av (%) on TSH (K), N (Hz) on Tsec_evap_out (°C), with clamping."""

    kp = np.array([-3.0, -8.0])
    ti_s = np.array([3.0, 15.0])
    u_min, u_max = np.array([10.0, 30.0]), np.array([100.0, 50.0])

    def reset(self, y0, u0, scenario=None):
        self.u0 = np.asarray(u0, dtype=float)
        self.integral = np.zeros(2)

    def step(self, t_s, y, r):
        e = (np.asarray(r, dtype=float) - np.asarray(y, dtype=float))[::-1]
        u = self.u0 + self.kp * (e + self.integral / self.ti_s)
        if np.all((u > self.u_min) & (u < self.u_max)):
            self.integral += e
        return np.clip(u, self.u_min, self.u_max)
PY
user evaluate --controller mine:Ctl --scenarios pid2018 validation --workers 2 --no-progress \
    --json "$work/empty/mine.json"
(cd "$work/empty" && outside "$user_py" - "$work/empty/mine.json") <<'PY'
import json, sys
from refrig.paths import SOURCE_CHECKOUT, VALIDATION_SCENARIOS_DIR
assert not SOURCE_CHECKOUT, "not the installed package"  # its data, from its resources
doc = json.load(open(sys.argv[1]))
expected = 1 + len(list(VALIDATION_SCENARIOS_DIR.glob("seed-*.toml")))  # pid2018 + validation
assert expected > 1 and doc["conditions"] == expected, (doc["conditions"], expected)
assert doc["summary"], "no summary"
print(f"mine:Ctl on {doc['conditions']} conditions")
PY
say "refrig evaluate --controller mine:Ctl --scenarios pid2018 validation --workers 2"

# the one-line errors: a missing extra, a write into the installed data
set +e
user tune --trials 2 --out "$work/empty/tuned.toml" 2> "$work/tune.err"; code=$?
user data baselines 2> "$work/data.err"; code_data=$?
set -e
[ "$code" -eq 2 ] && grep -q "needs the 'tune' extra: pip install 'refrig\[tune\]'" \
    "$work/tune.err" || { cat "$work/tune.err"; fail "refrig tune without the tune extra"; }
[ "$code_data" -eq 2 ] && grep -q "needs a source checkout" "$work/data.err" \
    || { cat "$work/data.err"; fail "refrig data baselines in an installed package"; }
[ ! -e "$work/empty/tuned.toml" ] || fail "refrig tune wrote a file"
say "without the tune extra: $(cat "$work/tune.err")"
say "in the installed package: $(cat "$work/data.err")"

outside "$user_py" -m pip install -q --disable-pip-version-check "$wheel[tune]" \
    > "$work/pip.log" 2>&1 || { cat "$work/pip.log"; fail "pip install [tune]"; }
say "installed the tune extra"
user tune --controller rmpc --trials 2 --workers 2 --no-progress --out "$work/empty/tuned.toml"
[ -s "$work/empty/tuned.toml" ] || fail "refrig tune wrote no parameters"
say "refrig tune --trials 2"
echo ".ci/wheel_smoke.sh: passed on Python $newest in ${SECONDS} s"
