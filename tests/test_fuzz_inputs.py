"""Property-based tests of the input files other than scenarios: parameter files and trial tables.

* Parameter files (``--params``) are generated from their grammar (``controller``, ``[params]``
  of the controller's options, ``[provenance]``), with values of every TOML type and beyond
  what TOML or a float holds (integers of hundreds of digits, arrays nested thousands deep,
  NaN, infinities, booleans where numbers belong, text with control characters), then cut
  short. :func:`refrig.control.parameters.read_params` either returns checked parameters,
  which :func:`~refrig.control.parameters.params_toml` writes and reads back unchanged, or
  raises one ``ValueError`` of one line naming the file.
* Entries of the plant's parameter file get the same values: the file loads or is refused in
  one line naming it.
* Trial tables (``refrig tune-front --trials-csv``) are generated with columns left out or
  added, values that are not numbers, NaN, repeated trial numbers and other states; they give
  a search space and the kept parameter sets, or one ``ValueError`` of one line.
* Any text (every Unicode scalar value) written as a TOML string reads back as the same text.

Determinism as in ``tests/test_fuzz.py``: ``derandomize=True``, no example database, fixed
counts multiplied by ``REFRIG_FUZZ_EXAMPLES``.
"""

from __future__ import annotations

import io
import json
import math
import os
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from test_fuzz import _toml_value

from refrig.benchmark.registry import controller_options
from refrig.control.parameters import params_toml, read_params
from refrig.files import dumps_toml, toml_string

#: Examples per test; ``REFRIG_FUZZ_EXAMPLES`` multiplies them.
EXAMPLES = {"params": 150, "plant": 60, "trials": 120, "text": 300}
_SCALE = max(1, int(os.environ.get("REFRIG_FUZZ_EXAMPLES", "1")))
PLANT_FILE = Path(__file__).resolve().parent.parent / "data" / "input" / "plant" / "parameters.toml"
SPACE = "rmpc-moves"


def _settings(kind: str):
    return settings(max_examples=EXAMPLES[kind] * _SCALE, derandomize=True, database=None,
                    deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                          HealthCheck.function_scoped_fixture])


# --- TOML text of any value, including what TOML cannot hold -----------------------------------


def _raw(v) -> str:
    """TOML text of ``v`` without any check (so that huge integers get through): the scenario
    fuzzer's writer, and arrays nested thousands deep."""
    return v.text if isinstance(v, _Deep) else _toml_value(v)


class _Deep:
    """Arrays nested ``n`` deep (a value no dict or list strategy makes fast)."""

    def __init__(self, n: int):
        self.text = "[" * n + "]" * n


scalars = st.one_of(
    st.integers(-(2**70), 2**70),
    st.integers(0, 600).map(lambda d: 10**d),  # up to 601 digits
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=12),
)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=4),
    st.recursive(scalars, lambda inner: st.lists(inner, max_size=3), max_leaves=6),
    st.integers(1, 3000).map(_Deep),
    st.dictionaries(st.text(max_size=5), scalars, max_size=2),
)
OPTIONS = list(controller_options("rmpc"))


@st.composite
def params_files(draw) -> str:
    lines = []
    if draw(st.booleans()):
        lines.append(f"controller = {_raw(draw(st.sampled_from(['rmpc', 'rmpc', 'c1', 3])))}")
    if draw(st.integers(0, 9)):
        lines.append("[params]")
        keys = draw(st.lists(st.one_of(st.sampled_from(OPTIONS), st.text("abcxyz_", min_size=1,
                                                                         max_size=6)),
                             max_size=5, unique=True))
        lines += [f"{json.dumps(k)} = {_raw(draw(values))}" for k in keys]
    if draw(st.booleans()):
        lines.append("[provenance]")
        lines.append(f"scenarios = {_raw(draw(st.lists(st.text(max_size=8), max_size=3)))}")
        lines.append(f"note = {_raw(draw(values))}")
    text = "\n".join(lines) + "\n"
    if draw(st.integers(0, 4)) == 0:
        text = text[: draw(st.integers(0, len(text)))]
    return text


def _refused_in_one_line(exc: BaseException, path: Path) -> None:
    message = str(exc)
    assert isinstance(exc, ValueError), repr(exc)
    assert "\n" not in message and str(path) in message, message


@_settings("params")
@given(text=params_files())
def test_a_parameter_file_is_read_or_refused_in_one_line(text, tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(text, encoding="utf-8")
    options = controller_options("rmpc")
    try:
        params = read_params(path, "rmpc", options)
    except Exception as exc:  # noqa: BLE001 - the property: a ValueError, one line, the file
        _refused_in_one_line(exc, path)
        event(f"refused: {type(exc).__name__}")
        return
    event("read")
    # what is read back is what is written: the writer holds every value the reader accepts
    again = tmp_path / "again.toml"
    again.write_text(params_toml("rmpc", params, options, {"note": text[:40]}), encoding="utf-8")
    assert read_params(again, "rmpc", options) == params


@_settings("plant")
@given(value=values, key=st.sampled_from(["value", "variation"]))
def test_a_plant_file_entry_of_any_value_loads_or_is_refused_in_one_line(value, key, tmp_path):
    from refrig.plant.equations import PlantParameters

    text = PLANT_FILE.read_text()
    entry = "length_m = { value = 6.0,"
    assert text.count(entry) == 1
    new = (f"length_m = {{ value = {_raw(value)}," if key == "value" else
           f"length_m = {{ value = 6.0, variation = {_raw(value)}, variation_reason = \"x\",")
    path = tmp_path / "plant.toml"
    path.write_text(text.replace(entry, new), encoding="utf-8")
    try:
        loaded = PlantParameters.load(path)
    except Exception as exc:  # noqa: BLE001 - the property: a ValueError, one line, the file
        _refused_in_one_line(exc, path)
        event("refused")
        return
    event("loaded")
    assert all(math.isfinite(v) and v >= 0 for v in loaded.as_dict().values())


# --- trial tables ------------------------------------------------------------------------------


def _dimensions() -> list[str]:
    from refrig.tuning.space import space_dimensions

    return [d.name for d in space_dimensions(SPACE)]


bad_cells = st.one_of(st.just(float("nan")), st.sampled_from(["abc", "", "1e999", "-inf",
                                                               "0x10", "1,5"]))


@st.composite
def trial_tables(draw) -> bytes:
    """A table of the space's trials (numbers in the space's ranges), then 0 to 3 mutations:
    a column left out or added, a cell that is no number, a trial number repeated, a state
    other than COMPLETE."""
    from refrig.tuning.space import space_dimensions

    dims = space_dimensions(SPACE)
    n = draw(st.integers(1, 5))
    table = {"number": list(range(n)),
             "state": draw(st.lists(st.sampled_from(["COMPLETE", "COMPLETE", "FAIL"]),
                                    min_size=n, max_size=n)),
             "J_c2": draw(st.lists(st.floats(0.1, 3.0), min_size=n, max_size=n)),
             "J_c1": [1.0] * n, "value": [1.0] * n}
    for d in dims:
        lo, hi = float(d.low), float(d.high)
        table[d.name] = draw(st.lists(st.floats(lo, hi), min_size=n, max_size=n))
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["drop", "add", "cell", "repeat", "state"]))
        column = draw(st.sampled_from(sorted(table)))
        if kind == "drop" and len(table) > 1:
            del table[column]
        elif kind == "add":
            table[draw(st.sampled_from(["W_y", "extra", "K_I"]))] = [1.0] * n
        elif kind == "cell":
            table[column] = list(table[column])
            table[column][draw(st.integers(0, n - 1))] = draw(bad_cells)
        elif kind == "repeat" and "number" in table and n > 1:
            table["number"] = [0] * n
        elif kind == "state" and "state" in table:
            table["state"] = [draw(st.sampled_from(["RUNNING", 7, ""]))] * n
    return pd.DataFrame(table).to_csv(index=False).encode()


@_settings("trials")
@given(data=trial_tables(), max_J=st.sampled_from([0.5, 2.0, 1e9]))
def test_a_trials_table_gives_parameter_sets_or_one_line(data, max_J, tmp_path):
    from refrig.cli.tune import read_trials_csv
    from refrig.tuning.selection import top_trials
    from refrig.tuning.space import trials_space
    from refrig.tuning.validation import front_sets

    path = tmp_path / "t.csv"
    path.write_bytes(data)
    try:
        top_trials(read_trials_csv(path), SPACE, 2)  # tune-select: its candidates, or one line
    except Exception as exc:  # noqa: BLE001 - the property: a ValueError of one line
        assert isinstance(exc, ValueError), repr(exc)
        assert "\n" not in str(exc), str(exc)
    try:
        trials = read_trials_csv(path)
        space = trials_space(trials)
        kept, sets = front_sets(trials, max_J, space)
    except Exception as exc:  # noqa: BLE001 - the property: a ValueError of one line
        assert isinstance(exc, ValueError), repr(exc)
        assert "\n" not in str(exc), str(exc)
        event(f"refused: {str(exc).split(' ')[0]}")
        return
    event("kept sets")
    assert space == SPACE and len(sets) == len(kept) > 0
    if "value" in trials:  # tune-select reads the same table (it ranks by the objective)
        assert top_trials(trials, SPACE, 2)
    else:  # tune-front needs J only; tune-select refuses a table without the objective
        with pytest.raises(ValueError, match="no column 'value'"):
            top_trials(trials, SPACE, 2)
    assert (pd.to_numeric(kept["J_c2"]) <= max_J).all()
    for params in sets.values():
        assert all(math.isfinite(float(x)) for v in params.values()
                   for x in (v if isinstance(v, (list, tuple)) else [v]))


def test_the_trial_table_strategy_reaches_both_outcomes():
    """The strategy is not all refusals: a table of one good trial of the space keeps it."""
    from refrig.tuning.space import trials_space
    from refrig.tuning.validation import front_sets

    row = {"number": 0, "state": "COMPLETE", "J_c2": 1.0, "J_c1": 1.0, "value": 1.0}
    row |= {d: 1.0 for d in _dimensions()}
    table = pd.read_csv(io.StringIO(pd.DataFrame([row]).to_csv(index=False)))
    _, sets = front_sets(table, 2.0, trials_space(table))
    assert list(sets) == ["0"]


# --- TOML strings ----------------------------------------------------------------------------


unicode_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=40)


@_settings("text")
@given(text=unicode_text, key=unicode_text.filter(bool))
def test_any_text_written_as_toml_reads_back(text, key):
    assert tomllib.loads(f"a = {toml_string(text)}") == {"a": text}
    assert tomllib.loads(dumps_toml({key: text, "t": {key: [text]}})) == \
        {key: text, "t": {key: [text]}}


@pytest.mark.parametrize("code", [0xD800, 0xDBFF, 0xDC80, 0xDFFF])
def test_a_surrogate_is_no_toml_text(code):
    with pytest.raises(ValueError, match="lone surrogate"):
        toml_string(f"a{chr(code)}b")
