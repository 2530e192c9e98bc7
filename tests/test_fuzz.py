"""Property-based tests of the one error path: generated scenario files and faulty controllers.

* Scenario files are generated from the grammar of ``data/input/scenarios/*.toml`` (valid ones), then
  mutated (wrong types, huge numbers, NaN and infinities, events reordered or duplicated,
  fields missing or added, the text cut short, random bytes). Each goes through
  ``refrig simulate``: it must either load and run to the end (the CSV written, every sample
  there) or be refused with exit code 2 and one line naming the file and the entry, with
  nothing written. On the real plant a valid schedule may also take the plant out of its valid
  region: one line with the time and the scenario, exit code 2, nothing written.
* Controllers are generated with random faults (exceptions in ``__init__``, ``reset`` or
  ``step``, NaN, infinities, wrong shapes, wrong types, out-of-range and slow returns). Each
  must give the attributed one-line error (class, method, the time of its first fault, the
  exception) or, when its faults are only out-of-range or slow returns, a saturated, valid run.

Determinism: every test is ``derandomize=True`` (the examples depend only on the test's code)
with no example database, and fixed example counts, so that ``make test`` is the same run every
time and takes about a minute. The counts (:data:`EXAMPLES`) are multiplied by the environment
variable ``REFRIG_FUZZ_EXAMPLES`` (default 1) for a longer search, e.g.
``REFRIG_FUZZ_EXAMPLES=20 pytest tests/test_fuzz.py``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import faulty
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from refrig.cli.main import main
from refrig.plant.signals import DISTURBANCES, RANGES, REFERENCES, U_MAX, U_MIN

#: Examples per test in ``make test``; ``REFRIG_FUZZ_EXAMPLES`` multiplies them.
EXAMPLES = {"scenario": 80, "bytes": 40, "controller": 80, "scenario_real_plant": 6}
_SCALE = max(1, int(os.environ.get("REFRIG_FUZZ_EXAMPLES", "1")))


def _error_lines(err: str) -> list[str]:
    """The lines of stderr that are not one-line warnings (``refrig: warning: ...``, e.g. the
    compiled plant announcing its first build)."""
    return [line for line in err.splitlines()
            if line.strip() and not line.startswith("refrig: warning: ")]


def _settings(kind: str):
    return settings(max_examples=EXAMPLES[kind] * _SCALE, derandomize=True, database=None,
                    deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                          HealthCheck.function_scoped_fixture])


# --- a TOML writer for the generated mappings ------------------------------------------------------


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(mapping: dict) -> str:
    """TOML text of a scenario mapping: scalars first, then tables and arrays of tables."""
    lines, tail = [], []
    for key, value in mapping.items():
        k = json.dumps(key)
        if isinstance(value, dict) and key == "initial":
            tail.append(f"\n[{k}]")
            tail.extend(f"{json.dumps(n)} = {_toml_value(x)}" for n, x in value.items())
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            for table in value:
                tail.append(f"\n[[{k}]]")
                tail.extend(f"{json.dumps(n)} = {_toml_value(x)}" for n, x in table.items())
        else:
            lines.append(f"{k} = {_toml_value(value)}")
    return "\n".join(lines + tail) + "\n"


# --- the grammar of valid scenarios --------------------------------------------------------------


def _in_range(name):
    r = RANGES[name]
    return st.floats(r.lo, r.hi, allow_nan=False).map(lambda x: round(x, 4))


@st.composite
def valid_scenarios(draw) -> dict:
    n = draw(st.integers(5, 30))  # samples; Ts = 1 s
    window = draw(st.integers(1, n))
    initial = {name: draw(_in_range(name)) for name in (*REFERENCES, "Av_pct", "N_Hz",
                                                        *DISTURBANCES)}
    times = sorted(draw(st.lists(st.integers(1, n), max_size=6)))
    events, seen = [], set()
    for t in times:
        signal = draw(st.sampled_from(REFERENCES + DISTURBANCES))
        if (t, signal) in seen:
            continue
        seen.add((t, signal))
        events.append({"t_s": float(t), "signal": signal, "value": draw(_in_range(signal))})
    ritae = [{"output": draw(st.sampled_from([1, 2])), "t_c_s": float(t)}
             for t in sorted(set(draw(st.lists(st.integers(0, n - window), max_size=3))))]
    mapping = {"name": "fuzz", "description": "generated", "duration_s": float(n), "Ts_s": 1.0,
               "ritae_window_s": float(window), "initial": initial}
    if events:
        mapping["events"] = events
    if ritae:
        mapping["ritae"] = ritae
    return mapping


_BAD_VALUES = st.sampled_from([
    "text", "", True, [1.0, 2.0], {"a": 1}, 10**400, -(10**400), 1e308, -1e308, 1e-320,
    float("nan"), float("inf"), float("-inf"), 0, -1, 0.5, 1e9,
])


def _paths(mapping: dict) -> list[tuple]:
    """Every (container, key) holding a value in the mapping."""
    out = [(mapping, k) for k in mapping]
    for k in ("initial",):
        if isinstance(mapping.get(k), dict):
            out += [(mapping[k], n) for n in mapping[k]]
    for k in ("events", "ritae"):
        for table in mapping.get(k, []) if isinstance(mapping.get(k), list) else []:
            if isinstance(table, dict):
                out += [(table, n) for n in table]
    return out


@st.composite
def mutated_scenarios(draw) -> dict:
    mapping = draw(valid_scenarios())
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.sampled_from(["value", "delete", "add", "reorder", "duplicate",
                                    "events_type"]))
        places = _paths(mapping)
        if how == "value" and places:
            container, key = draw(st.sampled_from(places))
            container[key] = draw(_BAD_VALUES)
        elif how == "delete" and places:
            container, key = draw(st.sampled_from(places))
            del container[key]
        elif how == "add":
            container, _ = draw(st.sampled_from(places)) if places else (mapping, None)
            container[draw(st.sampled_from(["extra", "Av_pct", "t_s", "signal"]))] = \
                draw(_BAD_VALUES)
        elif how in ("reorder", "duplicate") and isinstance(mapping.get("events"), list) \
                and mapping["events"]:
            events = mapping["events"]
            if how == "reorder":
                mapping["events"] = draw(st.permutations(events))
            else:
                mapping["events"] = [*events, dict(draw(st.sampled_from(events)))]
        elif how == "events_type":
            mapping["events"] = draw(st.sampled_from([[], "none", [1, 2], {"t_s": 1.0}]))
    return mapping


# --- the property ---------------------------------------------------------------------------------


def _check_simulate(path: Path, out: Path, capsys, plant=("--plant", "fakes:FakeFOPDTPlant")):
    code = main(["simulate", "--scenario", str(path), "--controller", "open-loop", *plant,
                 "--out", str(out)])
    err = capsys.readouterr().err
    if code == 0:
        from refrig.benchmark.scenario import load_scenario

        df = pd.read_csv(out)
        assert len(df) == load_scenario(path).n_steps + 1
        out.unlink()
        event("ran to the end")
        return "ran"
    assert code == 2, err
    lines = _error_lines(err)
    assert len(lines) == 1, err
    region = "refrig simulate: error: plant left its valid region in the step from t = "
    if lines[0].startswith(region):
        # a valid file whose schedule takes the real plant out of its valid region: a property
        # of the physics, reported with the time and the scenario
        assert "scenario 'fuzz'" in lines[0] and not out.exists()
        event("valid-region exit")
        return "valid-region exit"
    prefix = f"refrig simulate: error: {path}: "
    assert lines[0].startswith(prefix), lines[0]
    entry, sep, problem = lines[0][len(prefix):].partition(": ")
    assert entry and sep and problem, lines[0]
    assert not out.exists()
    event(f"refused: {entry.split(' (')[0]}")
    return "refused"


@pytest.fixture
def files(tmp_path):
    return tmp_path / "s.toml", tmp_path / "out.csv"


@_settings("scenario")
@given(mapping=st.one_of(valid_scenarios(), mutated_scenarios()))
def test_generated_scenario_runs_or_is_refused_in_one_line(mapping, files, capsys):
    path, out = files
    path.write_text(to_toml(mapping), encoding="utf-8")
    _check_simulate(path, out, capsys)


@_settings("scenario")
@given(mapping=valid_scenarios())
def test_valid_generated_scenario_runs(mapping, files, capsys):
    path, out = files
    path.write_text(to_toml(mapping), encoding="utf-8")
    assert _check_simulate(path, out, capsys) == "ran"


@_settings("bytes")
@given(data=st.one_of(st.binary(max_size=400),
                      valid_scenarios().map(to_toml).flatmap(
                          lambda text: st.integers(0, len(text)).map(
                              lambda i: text[:i].encode()))))
def test_random_bytes_and_cut_files_are_refused_in_one_line(data, files, capsys):
    path, out = files
    path.write_bytes(data)
    _check_simulate(path, out, capsys)


@_settings("scenario_real_plant")
@given(mapping=st.one_of(valid_scenarios(), mutated_scenarios()))
def test_generated_scenario_on_the_real_plant(mapping, files, capsys):
    """The real plant: a random [initial] may have no steady state, refused naming [initial]."""
    path, out = files
    path.write_text(to_toml(mapping), encoding="utf-8")
    _check_simulate(path, out, capsys, plant=())


# --- controllers with random faults --------------------------------------------------------------

#: Faults that end the run with the attributed error, and what the message says.
FATAL = {
    "raise RuntimeError": "RuntimeError: injected",
    "raise TypeError": "TypeError: injected",
    "raise ValueError": "ValueError: injected",
    "raise ZeroDivisionError": "ZeroDivisionError: injected",
    "raise KeyError": "KeyError: 'injected'",
    "nan": "expected two finite real numbers",
    "inf": "expected two finite real numbers",
    "shape 3": "shape (3,)",
    "shape 1": "shape (1,)",
    "shape 2x2": "shape (2, 2)",
    "scalar": "shape ()",
    "strings": "got text values",
    "dict": "expected two finite real numbers",
    "None": "expected two finite real numbers",
    "complex": "got complex values",
    "bool": "got boolean values",
    "object": "got object values",
}
#: Faults after which the run goes on: the runner saturates, the plant waits.
BENIGN = ("out of range", "slow", "ints", "float32", "tuple")
SCENARIO_SAMPLES = 20


def _returned(kind: str, u0: np.ndarray):
    if kind.startswith("raise "):
        exc = {"RuntimeError": RuntimeError, "TypeError": TypeError, "ValueError": ValueError,
               "ZeroDivisionError": ZeroDivisionError, "KeyError": KeyError}[kind[6:]]
        raise exc("injected")
    return {
        "nan": lambda: np.array([np.nan, u0[1]]),
        "inf": lambda: [u0[0], math.inf],
        "shape 3": lambda: np.r_[u0, 1.0],
        "shape 1": lambda: u0[:1],
        "shape 2x2": lambda: np.tile(u0, (2, 1)),
        "scalar": lambda: 48.0,
        "strings": lambda: [str(x) for x in u0],
        "dict": lambda: {"Av": u0[0], "N": u0[1]},
        "None": lambda: None,
        "complex": lambda: u0 + 0j,
        "bool": lambda: [True, False],
        "object": lambda: [object(), object()],
        "out of range": lambda: np.array([1e12, -1e12]),
        "slow": lambda: (__import__("time").sleep(0.002), u0.copy())[1],
        "ints": lambda: [50, 40],
        "float32": lambda: u0.astype(np.float32),
        "tuple": lambda: (float(u0[0]), float(u0[1])),
    }[kind]()


class Planned:
    """A controller that holds u0 except at the samples of :data:`PLAN`."""

    name = None

    def __init__(self):
        if PLAN.get("init"):
            raise RuntimeError("injected")

    def reset(self, y0, u0, scenario):
        self.u0 = np.array(u0, dtype=float)
        if PLAN.get("reset"):
            raise TypeError("injected")

    def step(self, t_s, y, r):
        kind = PLAN["steps"].get(round(t_s))
        return self.u0.copy() if kind is None else _returned(kind, self.u0)


PLAN: dict = {}
faulty.Planned = Planned  # reachable as --controller faulty:Planned


@st.composite
def plans(draw) -> dict:
    steps = draw(st.dictionaries(st.integers(0, SCENARIO_SAMPLES),
                                 st.sampled_from(sorted(FATAL) + list(BENIGN) * 3),
                                 max_size=4))
    return {"init": draw(st.booleans().filter(lambda b: True)) and draw(st.integers(0, 9)) == 0,
            "reset": draw(st.integers(0, 9)) == 0, "steps": steps}


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory):
    text = Path(__file__).with_name("data").joinpath("short_two_events.toml").read_text()
    text = text.replace("duration_s = 300.0", f"duration_s = {SCENARIO_SAMPLES}.0")
    text = text.replace("t_s = 50.0", "t_s = 5.0").replace("t_s = 150.0", "t_s = 15.0")
    text = text.replace("ritae_window_s = 100.0", "ritae_window_s = 4.0")
    text = text.replace("t_c_s = 50.0", "t_c_s = 5.0").replace("t_c_s = 150.0", "t_c_s = 15.0")
    path = tmp_path_factory.mktemp("fuzz") / "short.toml"
    path.write_text(text)
    return path


@_settings("controller")
@given(plan=plans())
def test_faulty_controller_gives_the_attributed_line_or_a_valid_run(plan, short_scenario,
                                                                    tmp_path, capsys):
    PLAN.clear()
    PLAN.update(plan)
    out = tmp_path / "out.csv"
    code = main(["simulate", "--scenario", str(short_scenario), "--controller", "faulty:Planned",
                 "--plant", "fakes:FakeFOPDTPlant", "--out", str(out)])
    err = capsys.readouterr().err
    fatal = sorted(k for k, kind in plan["steps"].items() if kind in FATAL)
    if plan["init"]:
        expected = ("Planned.__init__ failed before the run", "RuntimeError: injected")
    elif plan["reset"]:
        expected = ("Planned.reset failed at t = 0 s", "TypeError: injected")
    elif fatal:
        k = fatal[0]
        expected = (f"Planned.step failed at t = {k} s", FATAL[plan["steps"][k]])
    else:
        assert code == 0, err
        df = pd.read_csv(out)
        assert len(df) == SCENARIO_SAMPLES + 1
        assert (df[["u1", "u2"]].to_numpy() >= U_MIN).all()
        assert (df[["u1", "u2"]].to_numpy() <= U_MAX).all()
        out.unlink()
        event("valid, saturated run")
        return
    event(f"attributed error: {expected[0].split(' failed')[0]}")
    assert code == 2, err
    lines = _error_lines(err)
    assert len(lines) == 1, err
    assert lines[0].startswith("refrig simulate: error: controller 'faulty:Planned': "), lines[0]
    assert all(part in lines[0] for part in expected), (lines[0], expected)
    assert not out.exists()
