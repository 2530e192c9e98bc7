"""Test scenarios: the schedule of references and disturbances a closed-loop run follows.

A scenario is a TOML file (``data/input/scenarios/pid2018.toml`` is the project's own benchmark
schedule, stated in the book's benchmark chapter) with a run length ``duration_s``, a sampling period ``Ts_s``, the initial value of every
reference, input and disturbance, a list of events (time, signal, value) and the ITAE windows of
the indices. :func:`load_scenario` reads and checks one; a bad file raises :class:`ScenarioError`
whose message names the file, the entry and the allowed range.

Timing (the book's benchmark chapter): the samples are ``t_k = k Ts`` for ``k = 0 .. N`` with
``N = duration_s / Ts_s``. An event at time ``t`` takes effect from the sample at ``t`` on, so
:meth:`Scenario.references` and :meth:`Scenario.disturbances` give, for every sample, the value in
force at that sample; the runner holds the disturbance of sample ``k`` over ``[t_k, t_k+1)``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from refrig.benchmark._readonly import ReadOnlyDict
from refrig.plant.signals import DISTURBANCES, EVENT_SIGNALS, INPUTS, RANGES, REFERENCES

__all__ = [
    "DEFAULT_RITAE_WINDOW_S",
    "EVENT_KINDS",
    "INITIAL_SIGNALS",
    "MAX_SAMPLES",
    "RANDOM_BANDS",
    "RANDOM_DURATION_S",
    "RANDOM_LAST_SEGMENT_S",
    "RANDOM_MIN_GAP_S",
    "SATURATION_SHORTFALL_K",
    "STEP_SIZES",
    "VALIDATION_SEEDS",
    "Event",
    "RitaeWindow",
    "Scenario",
    "ScenarioError",
    "available_scenarios",
    "load_scenario",
    "random_command",
    "random_scenario",
    "scenario_dir",
    "scenario_path",
    "training_scenarios",
    "validation_dir",
    "validation_header",
    "validation_path",
    "validation_scenarios",
    "write_scenario",
    "write_validation_set",
]

#: Signals whose value at t = 0 a scenario must give, in this order.
INITIAL_SIGNALS = REFERENCES + INPUTS + DISTURBANCES

#: Top-level keys of a scenario file; the ones without a default are required.
_REQUIRED_KEYS = ("duration_s", "Ts_s", "initial")
_OPTIONAL_KEYS = ("name", "description", "ritae_window_s", "events", "ritae",
                  "saturation_segments_s")
_EVENT_KEYS = ("t_s", "signal", "value")
_RITAE_KEYS = ("output", "t_c_s")

#: Default ITAE window length, s (the indices of the book's benchmark chapter).
DEFAULT_RITAE_WINDOW_S = 150.0

#: Upper bound on the number of samples of a run, so that a typo (Ts_s = 1e-9) fails early
#: instead of allocating gigabytes.
MAX_SAMPLES = 10_000_000

# Times are compared with the sampling grid to this relative tolerance: TOML floats such as
# 0.1 * k are not exact multiples in binary, but anything closer than this is on the grid.
_GRID_RTOL = 1e-9


class ScenarioError(ValueError):
    """A scenario file or mapping that cannot be used; the message says where and why.

    Attributes
    ----------
    source : str
        The file (or ``<mapping>``) the scenario came from.
    entry : str
        The entry at fault, e.g. ``"events entry 3 (t_s = 540)"`` or ``"duration_s"``.
    """

    def __init__(self, source: str, entry: str, problem: str):
        self.source = source
        self.entry = entry
        super().__init__(f"{source}: {entry}: {problem}")


@dataclass(frozen=True)
class Event:
    """From the sample at ``t_s`` on, ``signal`` takes ``value`` (in the signal's unit)."""

    t_s: float
    signal: str
    value: float


@dataclass(frozen=True)
class RitaeWindow:
    """ITAE of output ``output`` (1 or 2) over ``[t_c_s, t_c_s + window]``."""

    output: int
    t_c_s: float


@dataclass(frozen=True)
class Scenario:
    """A checked test scenario.

    Build one with :func:`load_scenario` or :meth:`from_mapping`; the constructor checks the
    values too (ranges, grid, order), so a hand-made ``Scenario`` is as safe as a loaded one.

    Parameters
    ----------
    name : str
        Short name (the file stem if the file does not give one).
    duration_s : float
        Run length, s; a multiple of ``Ts_s``.
    Ts_s : float
        Sampling period, s.
    initial : dict
        Value at t = 0 of every signal in :data:`INITIAL_SIGNALS`.
    events : tuple of Event
        The schedule, in non-decreasing time.
    ritae : tuple of RitaeWindow
        The ITAE windows of the indices, in the order the indices list them.
    ritae_window_s : float
        Length of every ITAE window, s.
    description : str
        Free text.
    saturation_segments_s : tuple of float
        Start times (s, event times) of the segments the scenario means as saturation episodes:
        no steady state meets their references with N <= 50 Hz, so that N saturates under every
        controller. Every other segment must be held with margin (the margin rule,
        :func:`refrig.benchmark.margin.check_margin`).
    source : str
        Where the scenario came from (a file path or ``<mapping>``), quoted in error messages.
    """

    name: str
    duration_s: float
    Ts_s: float
    initial: dict[str, float]
    events: tuple[Event, ...] = ()
    ritae: tuple[RitaeWindow, ...] = ()
    ritae_window_s: float = DEFAULT_RITAE_WINDOW_S
    description: str = ""
    saturation_segments_s: tuple[float, ...] = ()
    source: str = field(default="<mapping>", compare=False)

    def __post_init__(self):
        # a private, read-only copy: neither the caller nor a controller's reset can change it
        object.__setattr__(self, "initial",
                           ReadOnlyDict({k: float(v) for k, v in self.initial.items()}))
        object.__setattr__(self, "events", tuple(self.events))
        object.__setattr__(self, "ritae", tuple(self.ritae))
        object.__setattr__(self, "saturation_segments_s",
                           tuple(float(t) for t in self.saturation_segments_s))
        _check_values(self)

    # --- construction -----------------------------------------------------------------------

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str = "<mapping>") -> Scenario:
        """Build a scenario from the mapping a scenario file parses to.

        Parameters
        ----------
        data : dict
            Keys as in the file format (see ``data/input/scenarios/pid2018.toml``).
        source : str
            Name quoted in error messages.

        Raises
        ------
        ScenarioError
            On a missing or unknown key, a value of the wrong type, or any value check of the
            constructor.
        """
        if not isinstance(data, dict):
            raise ScenarioError(source, "top level", "expected a table of keys")
        _check_keys(source, "top level", data, _REQUIRED_KEYS, _OPTIONAL_KEYS)
        duration_s = _number(source, "duration_s", data["duration_s"])
        Ts_s = _number(source, "Ts_s", data["Ts_s"])
        window = _number(
            source, "ritae_window_s", data.get("ritae_window_s", DEFAULT_RITAE_WINDOW_S)
        )

        initial_table = data["initial"]
        if not isinstance(initial_table, dict):
            raise ScenarioError(source, "initial", "expected a table of signal = value")
        _check_keys(source, "initial", initial_table, INITIAL_SIGNALS, ())
        initial = {
            name: _number(source, f"initial.{name}", initial_table[name])
            for name in INITIAL_SIGNALS
        }

        events = []
        for entry, raw in _array_of_tables(source, data, "events", _EVENT_KEYS):
            signal = raw["signal"]
            if not isinstance(signal, str):
                raise ScenarioError(source, entry, f"signal must be a string, got {signal!r}")
            events.append(
                Event(
                    t_s=_number(source, f"{entry} t_s", raw["t_s"]),
                    signal=signal,
                    value=_number(source, f"{entry} value", raw["value"]),
                )
            )

        windows = []
        for entry, raw in _array_of_tables(source, data, "ritae", _RITAE_KEYS):
            output = raw["output"]
            if isinstance(output, bool) or not isinstance(output, int):
                raise ScenarioError(
                    source, entry, f"output must be the integer 1 or 2, got {output!r}"
                )
            windows.append(
                RitaeWindow(output=output, t_c_s=_number(source, f"{entry} t_c_s", raw["t_c_s"]))
            )

        raw_sat = data.get("saturation_segments_s", [])
        if not isinstance(raw_sat, list):
            raise ScenarioError(source, "saturation_segments_s",
                                "expected an array of event times, e.g. [540.0]")
        saturation = tuple(
            _number(source, f"saturation_segments_s entry {i}", t)
            for i, t in enumerate(raw_sat, start=1)
        )

        name = data.get("name", Path(source).stem if source != "<mapping>" else "scenario")
        description = data.get("description", "")
        for key, value in (("name", name), ("description", description)):
            if not isinstance(value, str):
                raise ScenarioError(source, key, f"expected a string, got {value!r}")
        return cls(
            name=name,
            duration_s=duration_s,
            Ts_s=Ts_s,
            initial=initial,
            events=tuple(events),
            ritae=tuple(windows),
            saturation_segments_s=saturation,
            ritae_window_s=window,
            description=description,
            source=source,
        )

    def to_mapping(self) -> dict[str, Any]:
        """The scenario as the mapping :meth:`from_mapping` reads (round trip)."""
        return {
            "name": self.name,
            "description": self.description,
            "duration_s": self.duration_s,
            "Ts_s": self.Ts_s,
            "ritae_window_s": self.ritae_window_s,
            "initial": dict(self.initial),
            "events": [{"t_s": e.t_s, "signal": e.signal, "value": e.value} for e in self.events],
            "ritae": [{"output": w.output, "t_c_s": w.t_c_s} for w in self.ritae],
            "saturation_segments_s": list(self.saturation_segments_s),
        }

    def with_event_value(self, t_s: float, signal: str, value: float) -> Scenario:
        """A copy in which the event of ``signal`` at ``t_s`` takes ``value`` instead.

        Raises
        ------
        ScenarioError
            If there is no such event, or the new value is out of range.
        """
        data = self.to_mapping()
        matches = [
            e for e in data["events"] if e["signal"] == signal and _same_time(e["t_s"], t_s)
        ]
        if not matches:
            raise ScenarioError(self.source, "events", f"no event of {signal} at t = {t_s:g} s")
        matches[0]["value"] = value
        return Scenario.from_mapping(data, source=self.source)

    def head(self, duration_s: float) -> Scenario:
        """The first ``duration_s`` seconds: the events up to then, the ITAE windows that end by
        then (for short runs: examples, quick checks).

        Examples
        --------
        >>> from refrig.benchmark.scenario import load_scenario
        >>> full = load_scenario("pid2018")
        >>> short = full.head(full.ritae[0].t_c_s + full.ritae_window_s)
        >>> short.ritae == full.ritae[:1] and short.n_steps < full.n_steps
        True
        """
        if not (math.isfinite(duration_s) and 0 < duration_s <= self.duration_s):
            raise ValueError(f"duration_s = {duration_s} is outside (0, {self.duration_s:g}] s")
        data = self.to_mapping()
        data["duration_s"] = float(duration_s)
        data["events"] = [e for e in data["events"] if e["t_s"] <= duration_s]
        data["ritae"] = [w for w in data["ritae"]
                         if w["t_c_s"] + self.ritae_window_s <= duration_s]
        data["saturation_segments_s"] = [t for t in data["saturation_segments_s"]
                                         if t < duration_s and not _same_time(t, duration_s)]
        return Scenario.from_mapping(data, source=f"{self.source} (first {duration_s:g} s)")

    # --- sampled signals --------------------------------------------------------------------

    @property
    def n_steps(self) -> int:
        """N: the number of sampling periods; the samples are k = 0 .. N."""
        return round(self.duration_s / self.Ts_s)

    @property
    def r0(self) -> np.ndarray:
        """Initial references (r1 °C, r2 K)."""
        return np.array([self.initial[s] for s in REFERENCES])

    @property
    def u0(self) -> np.ndarray:
        """Initial inputs (Av %, N Hz): the operating point the plant starts in."""
        return np.array([self.initial[s] for s in INPUTS])

    @property
    def d0(self) -> np.ndarray:
        """Initial disturbances, in the order of :data:`refrig.plant.signals.DISTURBANCES`."""
        return np.array([self.initial[s] for s in DISTURBANCES])

    @cached_property
    def t(self) -> np.ndarray:
        """Sample times t_k = k Ts, k = 0 .. N (read-only)."""
        return _readonly(np.arange(self.n_steps + 1) * self.Ts_s)

    @cached_property
    def _sampled(self) -> dict[str, np.ndarray]:
        k_of = {name: [] for name in EVENT_SIGNALS}
        for e in self.events:
            k_of[e.signal].append((round(e.t_s / self.Ts_s), e.value))
        out = {}
        for name in EVENT_SIGNALS:
            x = np.full(self.n_steps + 1, self.initial[name])
            for k, value in k_of[name]:  # events are time-ordered: later ones overwrite
                x[k:] = value
            out[name] = x
        return out

    def references(self) -> np.ndarray:
        """References at every sample, shape (N+1, 2): columns r1 (°C), r2 (K); read-only."""
        return _readonly(np.column_stack([self._sampled[s] for s in REFERENCES]))

    def disturbances(self) -> np.ndarray:
        """Disturbances at every sample, shape (N+1, 4), columns as DISTURBANCES; read-only."""
        return _readonly(np.column_stack([self._sampled[s] for s in DISTURBANCES]))

    def signals_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """References (2,) and disturbances (4,) in force at time ``t_s``.

        The value in force is the one of the last event at or before ``t_s`` (an event at ``t``
        takes effect from ``t`` on), or the initial value.

        Raises
        ------
        ValueError
            If ``t_s`` is outside ``[0, duration_s]``.
        """
        if not (0.0 <= t_s <= self.duration_s * (1 + _GRID_RTOL)):
            raise ValueError(f"t = {t_s} s is outside the run [0, {self.duration_s:g}] s")
        values = dict(self.initial)
        for e in self.events:
            if e.t_s <= t_s or _same_time(e.t_s, t_s):
                values[e.signal] = e.value
        r = np.array([values[s] for s in REFERENCES])
        d = np.array([values[s] for s in DISTURBANCES])
        return r, d

    # --- index windows ----------------------------------------------------------------------

    def ritae_keys(self) -> tuple[str, ...]:
        """Names of the ITAE entries, in the order of :attr:`ritae`.

        An output with a single window gives ``ITAE1``-style names without a time (``RITAE1``
        once prefixed with R); an output with several windows gives one name per window with
        its t_c in seconds, e.g. ``ITAE2_540``.
        """
        counts = {o: sum(w.output == o for w in self.ritae) for o in (1, 2)}
        return tuple(
            f"ITAE{w.output}" if counts[w.output] == 1 else f"ITAE{w.output}_{w.t_c_s:g}"
            for w in self.ritae
        )


def scenario_dir() -> Path:
    """The folder of the project's named scenarios (``data/input/scenarios``)."""
    from refrig.paths import SCENARIOS_DIR

    return SCENARIOS_DIR


def available_scenarios() -> list[str]:
    """Names of the scenarios in :func:`scenario_dir` (file stems)."""
    folder = scenario_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def scenario_path(name_or_path: str | Path) -> Path:
    """The file :func:`load_scenario` reads for a name (``data/input/scenarios/NAME.toml``, if
    there is one) or a path."""
    text = str(name_or_path)
    named = scenario_dir() / f"{text}.toml"
    is_name = isinstance(name_or_path, str) and "/" not in text and not text.endswith(".toml")
    return named if is_name and named.is_file() else Path(name_or_path)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and check a scenario.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        The name of a scenario in ``data/input/scenarios`` (e.g. ``"pid2018"``) or the path of a
        TOML file in the same format.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        If the file does not exist, is not valid TOML, or fails a check; the message names the
        file, the entry and the allowed range.
    """
    from refrig.files import InputFileError, loads_toml, read_input_bytes

    path = scenario_path(name_or_path)
    source = str(path)
    if not path.exists():  # a folder or a FIFO is refused below, in its own words
        known = ", ".join(available_scenarios()) or "none"
        raise ScenarioError(
            source, "file", f"no such scenario file (named scenarios: {known})"
        )
    try:
        raw = read_input_bytes(path, source)
    except InputFileError as exc:
        raise ScenarioError(source, "file", str(exc).removeprefix(f"{source}: ")) from None
    except OSError as exc:
        raise ScenarioError(source, "file", f"cannot be read: {exc.strerror or exc}") from exc
    try:
        data = loads_toml(raw.decode())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "file", f"not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(source, "file", f"not UTF-8 text: {exc}") from exc
    except (ValueError, RecursionError) as exc:  # e.g. an integer beyond Python's digit limit
        raise ScenarioError(source, "file", f"not usable TOML: {exc}") from exc
    return Scenario.from_mapping(data, source=source)


# --- checks ---------------------------------------------------------------------------------


def _readonly(x: np.ndarray) -> np.ndarray:
    x.setflags(write=False)
    return x


def _same_time(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=_GRID_RTOL, abs_tol=1e-12)


def _digits(n: int) -> str:
    try:
        return str(len(str(abs(n))))
    except ValueError:  # beyond Python's limit on int -> str conversion
        return f"about {int(n.bit_length() * math.log10(2)) + 1}"


def _number(source: str, entry: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(source, entry, f"expected a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:  # a TOML integer too large for a float
        raise ScenarioError(source, entry, f"expected a finite number, got an integer of "
                            f"{_digits(value)} digits") from None
    if not math.isfinite(value):
        raise ScenarioError(source, entry, f"expected a finite number, got {value!r}")
    return value


def _array_of_tables(source, data, key, required):
    """``(entry name, table)`` for each table of the array ``data[key]`` (``[[key]]`` in TOML),
    each checked to have exactly the ``required`` fields; entries are numbered from 1."""
    tables = data.get(key, [])
    if not isinstance(tables, list):
        raise ScenarioError(source, key, f"expected an array of tables ([[{key}]])")
    for i, raw in enumerate(tables, start=1):
        entry = f"{key} entry {i}"
        if not isinstance(raw, dict):
            raise ScenarioError(source, entry, f"expected a table with {', '.join(required)}")
        _check_keys(source, entry, raw, required, ())
        yield entry, raw


def _check_keys(source, entry, table, required, optional):
    missing = [k for k in required if k not in table]
    if missing:
        raise ScenarioError(
            source, entry, f"missing field(s) {', '.join(missing)} (required: {', '.join(required)})"
        )
    unknown = [k for k in table if k not in required and k not in optional]
    if unknown:
        allowed = ", ".join(tuple(required) + tuple(optional))
        raise ScenarioError(
            source, entry, f"unknown field(s) {', '.join(unknown)} (allowed: {allowed})"
        )


def _on_grid(t_s: float, Ts_s: float) -> bool:
    if not math.isfinite(t_s / Ts_s):
        return False
    k = round(t_s / Ts_s)
    return math.isclose(k * Ts_s, t_s, rel_tol=_GRID_RTOL, abs_tol=1e-12)


def _check_range(source: str, entry: str, signal: str, value: float) -> None:
    rng = RANGES[signal]
    if not rng.contains(value):
        raise ScenarioError(
            source,
            entry,
            f"value {value:g} of {signal} is outside its allowed range {rng.describe()} "
            f"({rng.reason})",
        )


def _check_values(sc: Scenario) -> None:
    src = sc.source
    if not (sc.Ts_s > 0):
        raise ScenarioError(src, "Ts_s", f"must be > 0 s, got {sc.Ts_s:g}")
    if not (sc.duration_s > 0):
        raise ScenarioError(src, "duration_s", f"must be > 0 s, got {sc.duration_s:g}")
    # the number of samples first: a tiny Ts_s makes duration_s / Ts_s overflow to infinity
    if sc.duration_s / sc.Ts_s > MAX_SAMPLES:
        raise ScenarioError(
            src, "duration_s", f"duration_s / Ts_s must be at most {MAX_SAMPLES} samples"
        )
    if not _on_grid(sc.duration_s, sc.Ts_s):
        raise ScenarioError(
            src, "duration_s", f"{sc.duration_s:g} s is not a multiple of Ts_s = {sc.Ts_s:g} s"
        )
    # Only its sign is checked here: whether each window fits in the run is checked per window.
    if not (sc.ritae_window_s > 0):
        raise ScenarioError(src, "ritae_window_s", f"must be > 0 s, got {sc.ritae_window_s:g}")

    missing = [s for s in INITIAL_SIGNALS if s not in sc.initial]
    if missing:
        raise ScenarioError(src, "initial", f"missing field(s) {', '.join(missing)}")
    for name in INITIAL_SIGNALS:
        _check_range(src, f"initial.{name}", name, sc.initial[name])

    previous_t = 0.0
    seen = set()
    for i, e in enumerate(sc.events, start=1):
        entry = f"events entry {i} (t_s = {e.t_s:g}, signal {e.signal})"
        if e.signal not in EVENT_SIGNALS:
            raise ScenarioError(
                src, entry, f"unknown signal {e.signal!r} (allowed: {', '.join(EVENT_SIGNALS)})"
            )
        if not (0 < e.t_s <= sc.duration_s) or _same_time(e.t_s, 0.0):
            raise ScenarioError(
                src,
                entry,
                f"time {e.t_s:g} s is outside the run: allowed (0, {sc.duration_s:g}] s "
                "(values at t = 0 go in [initial])",
            )
        if not _on_grid(e.t_s, sc.Ts_s):
            raise ScenarioError(
                src, entry, f"time {e.t_s:g} s is not on the sampling grid k * {sc.Ts_s:g} s"
            )
        if e.t_s < previous_t and not _same_time(e.t_s, previous_t):
            raise ScenarioError(
                src,
                entry,
                f"times must not decrease: {e.t_s:g} s comes after an event at {previous_t:g} s",
            )
        key = (round(e.t_s / sc.Ts_s), e.signal)
        if key in seen:
            raise ScenarioError(src, entry, f"a second event of {e.signal} at the same time")
        seen.add(key)
        previous_t = max(previous_t, e.t_s)
        _check_range(src, entry, e.signal, e.value)

    seen_windows = set()
    for i, w in enumerate(sc.ritae, start=1):
        entry = f"ritae entry {i} (output {w.output}, t_c_s = {w.t_c_s:g})"
        if w.output not in (1, 2):
            raise ScenarioError(src, entry, f"output must be 1 or 2, got {w.output!r}")
        latest = sc.duration_s - sc.ritae_window_s
        if latest < 0:
            raise ScenarioError(
                src, entry, f"the window length ritae_window_s = {sc.ritae_window_s:g} s is "
                f"longer than the run ({sc.duration_s:g} s)"
            )
        if not (0 <= w.t_c_s <= latest * (1 + _GRID_RTOL)):
            raise ScenarioError(
                src,
                entry,
                f"window [t_c, t_c + {sc.ritae_window_s:g}] must lie in the run: "
                f"allowed t_c_s in [0, {latest:g}] s",
            )
        key = (w.output, round(w.t_c_s / sc.Ts_s, 6))
        if key in seen_windows:
            raise ScenarioError(src, entry, "the same window twice")
        seen_windows.add(key)

    event_times = [e.t_s for e in sc.events]
    for i, t in enumerate(sc.saturation_segments_s, start=1):
        entry = f"saturation_segments_s entry {i} ({t:g} s)"
        if not any(_same_time(t, te) for te in event_times) or _same_time(t, sc.duration_s):
            raise ScenarioError(src, entry, "must be the time of an event before the end of the "
                                "run (a saturation segment starts with an event)")
        if any(_same_time(t, u) for u in sc.saturation_segments_s[:i - 1]):
            raise ScenarioError(src, entry, "the same segment twice")


# --- random scenarios under the margin rule -------------------------------------------------

#: The eight kinds of event of the benchmark schedule (``pid2018``), in its order: a step of each
#: reference (r2 three times) and of each secondary-flux input. A random scenario has the same
#: eight, in a random order.
EVENT_KINDS = ("r1", "Tsec_cond_in_C", "r2", "msec_evap_kg_s", "r2", "Tsec_evap_in_C", "r2",
               "msec_cond_kg_s")

#: Size of a random step, (smallest, largest) magnitude, drawn uniformly with a random sign:
#: K for the temperatures and the superheat, a fraction of the value before the step for the
#: mass flows. Each range brackets the size of the same event in ``pid2018`` (r1: 0.3 K;
#: r2: 1.5, 3.5 and 2 K; Tsec_cond_in: 2 K; msec_evap: 10 %; Tsec_evap_in: 0.3 K; msec_cond:
#: 6.7 %).
STEP_SIZES = {
    "r1": (0.1, 0.5),
    "r2": (1.0, 3.5),
    "Tsec_cond_in_C": (1.0, 3.0),
    "msec_evap_kg_s": (0.05, 0.15),
    "Tsec_evap_in_C": (0.1, 0.5),
    "msec_cond_kg_s": (0.03, 0.10),
}
_RELATIVE_STEPS = ("msec_evap_kg_s", "msec_cond_kg_s")
#: Band each signal of a random scenario stays in, around the operating point of ``pid2018``
#: (r1 -22.15 °C, r2 14.65 K, Tsec_evap_in -20 °C, msec_evap 64.503 g/s, Tsec_cond_in 30 °C,
#: msec_cond 150 g/s), so that a validation scenario asks for moves of the size the benchmark
#: asks for, where the controllers' models were identified.
RANDOM_BANDS = {
    "r1": (-23.15, -21.15),
    "r2": (10.65, 18.65),
    "Tsec_cond_in_C": (26.0, 34.0),
    "msec_evap_kg_s": (0.050, 0.080),
    "Tsec_evap_in_C": (-21.0, -19.0),
    "msec_cond_kg_s": (0.120, 0.180),
}
#: Decimals a random value is rounded to before it is checked (0.01 K; 0.01 g/s).
_DECIMALS = {"r1": 2, "r2": 2, "Tsec_cond_in_C": 2, "Tsec_evap_in_C": 2, "msec_evap_kg_s": 5,
             "msec_cond_kg_s": 5}

#: Length of a random scenario, s: the run length of ``pid2018``.
RANDOM_DURATION_S = 1400.0
#: Smallest time between two events of a random scenario (and from t = 0 to the first), s.
RANDOM_MIN_GAP_S = 100.0
#: Shortest last segment of a random scenario, s, so that every ITAE window lies in the run.
RANDOM_LAST_SEGMENT_S = 150.0

#: Shortfall of a saturation episode, K: Tsec_evap_out at N = 50 Hz with the valve holding the
#: new r2 is warmer than r1 by an amount drawn from this range (0.076 K in ``pid2018``).
SATURATION_SHORTFALL_K = (0.03, 0.20)

#: Draws of one event's size before the scenario is started again with new times and order.
_MAX_DRAWS = 20
_MAX_RESTARTS = 25

#: The validation scenarios: generated with these seeds, stored in ``data/generated/scenarios/validation``
#: (never used by any tuning or search).
VALIDATION_SEEDS = tuple(range(1001, 1051))
#: The training scenarios of the tuning searches: these seeds (disjoint from the validation
#: seeds), stored in ``refrig.paths.TRAINING_SCENARIOS_DIR``.
TRAINING_SEEDS = tuple(range(2001, 2013))


def validation_dir() -> Path:
    """The folder of the stored validation scenarios (``data/generated/scenarios/validation``)."""
    from refrig.paths import VALIDATION_SCENARIOS_DIR

    return VALIDATION_SCENARIOS_DIR


def validation_path(seed: int, folder: str | Path | None = None) -> Path:
    """The file of the validation scenario of ``seed``: ``seed-<seed>.toml``."""
    return (validation_dir() if folder is None else Path(folder)) / f"seed-{seed}.toml"


def validation_scenarios(folder: str | Path | None = None) -> list[Path]:
    """The validation scenario files ``seed-XXXX.toml`` (default: :func:`validation_dir`), by seed.

    Raises
    ------
    FileNotFoundError
        If the folder has none.
    """
    return _seed_files(validation_dir() if folder is None else folder, "validation")


def training_scenarios(folder: str | Path | None = None) -> list[Path]:
    """The training scenario files ``seed-XXXX.toml`` of the tuning searches (seeds disjoint
    from :data:`VALIDATION_SEEDS`; default folder: ``refrig.paths.TRAINING_SCENARIOS_DIR``).

    Raises
    ------
    FileNotFoundError
        If the folder has none.
    """
    from refrig.paths import TRAINING_SCENARIOS_DIR

    return _seed_files(TRAINING_SCENARIOS_DIR if folder is None else folder, "training")


def _seed_files(folder: str | Path, kind: str) -> list[Path]:
    folder = Path(folder)
    files = sorted(folder.glob("seed-*.toml"))
    if not files:
        raise FileNotFoundError(f"no {kind} scenario (seed-*.toml) in {folder}")
    return files


def write_validation_set(folder: str | Path | None = None, seeds=VALIDATION_SEEDS,
                         progress: bool = False) -> list[Path]:
    """Generate the validation scenarios and write them as ``seed-<seed>.toml`` into ``folder``.

    The command ``refrig scenario validation`` calls this; each file's header also gives the
    command that writes that file alone. Every path is checked before anything is generated.

    Parameters
    ----------
    folder : str or pathlib.Path, optional
        Default: :func:`validation_dir`.
    seeds : iterable of int
        Default: :data:`VALIDATION_SEEDS`.
    progress : bool
        Show a progress bar.
    """
    return _write_seed_set(validation_dir() if folder is None else Path(folder), seeds,
                           "validation", validation_header, progress)


def write_training_set(folder: str | Path | None = None, seeds=TRAINING_SEEDS,
                       progress: bool = False) -> list[Path]:
    """Generate the training scenarios of the tuning searches as ``seed-<seed>.toml`` files.

    Each file is what ``refrig scenario random --seed S --out seed-S.toml`` writes (the command
    ``refrig data scenarios`` calls this). Every path is checked before anything is generated.

    Parameters
    ----------
    folder : str or pathlib.Path, optional
        Default: ``refrig.paths.TRAINING_SCENARIOS_DIR``.
    seeds : iterable of int
        Default: :data:`TRAINING_SEEDS`.
    progress : bool
        Show a progress bar.
    """
    from refrig.paths import TRAINING_SCENARIOS_DIR

    return _write_seed_set(TRAINING_SCENARIOS_DIR if folder is None else Path(folder), seeds,
                           "training", lambda seed: None, progress)


def _write_seed_set(folder: Path, seeds, kind: str, header_of, progress: bool) -> list[Path]:
    from tqdm.auto import tqdm

    from refrig.files import check_writable_file, text_writer, write_all_atomic

    if not folder.is_dir():
        raise ValueError(f"folder {folder} does not exist")
    seeds = [int(s) for s in seeds]
    paths = [check_writable_file(validation_path(s, folder), "folder") for s in seeds]
    # made in full first, then written in one transaction: Ctrl-C or a full disk writes none
    texts = [_scenario_text(random_scenario(seed), header_of(seed))
             for seed in tqdm(seeds, desc=f"{kind} scenarios", disable=not progress)]
    return write_all_atomic([(path, text_writer(text))
                             for path, text in zip(paths, texts, strict=True)])


def validation_header(seed: int) -> str:
    """The comment at the top of a stored validation scenario."""
    return (f"Validation scenario of seed {seed} (the validation set is seeds "
            f"{VALIDATION_SEEDS[0]} to {VALIDATION_SEEDS[-1]}; never used by any tuning).\n"
            "Written by `refrig scenario validation` (all of them); the same scenario, with a\n"
            f"shorter header, by `{random_command(seed, 'FILE.toml')}`.\n"
            "Every segment is held with margin (`refrig scenario check` on this file).\n"
            "Format: see data/input/scenarios/pid2018.toml; "
            "refrig.benchmark.scenario.load_scenario reads it.")


def random_command(seed: int, out: str | Path, saturation_episode: bool = False) -> str:
    """The command line that writes the random scenario of ``seed`` to ``out``."""
    flag = " --saturation-episode" if saturation_episode else ""
    return f"refrig scenario random --seed {seed}{flag} --out {out}"


def random_scenario(seed: int, *, saturation_episode: bool = False, plant=None) -> Scenario:
    """A random scenario that obeys the margin rule, reproducible from ``seed``.

    From the operating point of ``pid2018`` (its initial values, duration and sampling), the
    eight kinds of event of :data:`EVENT_KINDS` in a random order, at random integer times at
    least :data:`RANDOM_MIN_GAP_S` apart (the last segment at least
    :data:`RANDOM_LAST_SEGMENT_S` long), each a step of random size (:data:`STEP_SIZES`, random
    sign) from the value before it, inside :data:`RANDOM_BANDS`. Each step is drawn again until its segment is held with
    margin (:func:`refrig.benchmark.margin.check_segment`); after ``_MAX_DRAWS`` failures
    the scenario starts again with new times and order. The ITAE windows start at the reference
    changes (output 1 at the r1 step, output 2 at the three r2 steps), as in ``pid2018``.

    Parameters
    ----------
    seed : int
        Seed of the :class:`numpy.random.Generator`; the same seed gives the same scenario.
    saturation_episode : bool
        Make one of the r2 steps that are not the last event a step up to a superheat the
        plant cannot hold with N <= 50 Hz at r1 (a shortfall drawn from
        :data:`SATURATION_SHORTFALL_K`, found by the secant method), declared in
        ``saturation_segments_s``; the event after it must make the references reachable with
        margin again.
    plant : refrig.plant.model.Plant or PlantSimulator, optional
        Default: the project's plant.

    Returns
    -------
    Scenario
        Named ``seed-<seed>``; its description gives the command that writes it.

    Raises
    ------
    ValueError
        If ``seed`` is not an integer >= 0.
    RuntimeError
        If no scenario obeying the rule was found in ``_MAX_RESTARTS`` attempts.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    from refrig.benchmark.margin import DEFAULT_RULE, check_segment
    from refrig.plant.analysis import Segment

    if plant is None:
        from refrig.plant.model import default_plant

        plant = default_plant()
    plant = getattr(plant, "plant", plant)
    base = load_scenario("pid2018")
    rng = np.random.default_rng(int(seed))

    def segment(values, t0, t1):
        r = np.array([values[s] for s in REFERENCES])
        d = np.array([values[s] for s in DISTURBANCES])
        return Segment(t_start_s=t0, t_end_s=t1, r=r, d=d)

    def held(values, t0, t1):
        return check_segment(plant, segment(values, t0, t1), False, DEFAULT_RULE,
                             explain=False).ok

    for _ in range(_MAX_RESTARTS):
        order = [str(k) for k in rng.permutation(EVENT_KINDS)]
        slack = RANDOM_DURATION_S - len(order) * RANDOM_MIN_GAP_S - RANDOM_LAST_SEGMENT_S
        extra = np.floor(rng.dirichlet(np.ones(len(order) + 1)) * slack)
        times = [float(t) for t in np.cumsum(RANDOM_MIN_GAP_S + extra[:-1])]
        ends = times[1:] + [RANDOM_DURATION_S]
        r2_positions = [i for i, k in enumerate(order) if k == "r2" and i < len(order) - 1]
        sat_at = int(rng.choice(r2_positions)) if saturation_episode else -1
        values = dict(base.initial)
        events = []
        for i, (kind, t0, t1) in enumerate(zip(order, times, ends, strict=True)):
            value = None
            if i == sat_at:
                value = _saturating_r2(plant, values, t0, t1, rng, segment)
                later = [p for p in r2_positions if p > i]
                if value is None and later:  # not from here: the episode moves to a later r2
                    sat_at = later[0]
            if value is None and i != sat_at:
                for _draw in range(_MAX_DRAWS):
                    candidate = _random_step(kind, values[kind], rng)
                    if candidate is not None and held({**values, kind: candidate}, t0, t1):
                        value = candidate
                        break
            if value is None:
                break
            values[kind] = value
            events.append(Event(t_s=t0, signal=kind, value=value))
        else:
            windows = [RitaeWindow(output=1 if e.signal == "r1" else 2, t_c_s=e.t_s)
                       for e in events if e.signal in REFERENCES]
            windows.sort(key=lambda w: (w.output, w.t_c_s))
            command = random_command(seed, f"seed-{seed}.toml", saturation_episode)
            episode = " with one saturation episode" if saturation_episode else ""
            return Scenario(
                name=f"seed-{seed}",
                duration_s=RANDOM_DURATION_S,
                Ts_s=base.Ts_s,
                initial=dict(base.initial),
                events=tuple(events),
                ritae=tuple(windows),
                ritae_window_s=base.ritae_window_s,
                description=(f"Random scenario of seed {seed}{episode} under the margin rule: "
                             f"`{command}`"),
                saturation_segments_s=(times[sat_at],) if saturation_episode else (),
                source=f"<random seed {seed}>",
            )
    raise RuntimeError(f"no random scenario obeying the margin rule found for seed {seed} in "
                       f"{_MAX_RESTARTS} attempts")


def _random_step(kind: str, before: float, rng: np.random.Generator) -> float | None:
    """A step of random size and sign from ``before``, rounded; None if out of its band."""
    lo, hi = STEP_SIZES[kind]
    size = rng.uniform(lo, hi) * rng.choice((-1.0, 1.0))
    value = before * (1.0 + size) if kind in _RELATIVE_STEPS else before + size
    value = round(float(value), _DECIMALS[kind])
    lo, hi = RANDOM_BANDS[kind]
    return value if lo <= value <= hi else None


def _saturating_r2(plant, values, t0, t1, rng, segment) -> float | None:
    """The r2 of a saturation episode: a step up after which Tsec_evap_out at N = 50 Hz, with
    the valve holding r2, is warmer than r1 by a random shortfall; None if not found."""
    from refrig.benchmark.margin import DEFAULT_RULE, check_segment
    from refrig.errors import ValidRegionError
    from refrig.plant.analysis import valve_for_superheat

    target = rng.uniform(*SATURATION_SHORTFALL_K)
    r1, r2_before = values["r1"], values["r2"]
    d = np.array([values[s] for s in DISTURBANCES])

    def miss(r2):  # shortfall at r2 minus the target, K
        ss = valve_for_superheat(plant, DEFAULT_RULE.N_saturation_Hz, r2, d)
        return ss.y[0] - r1 - target

    lo_step, hi_step = 0.5, 6.0  # K: the step up must be a reference change, not a jump
    try:
        a, b = r2_before + 1.0, r2_before + 3.0
        fa, fb = miss(a), miss(b)
        for _ in range(6):
            if abs(fb) < 0.005 or fb == fa:
                break
            a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
            if not (r2_before + lo_step <= b <= r2_before + hi_step):
                return None
            fb = miss(b)
    except ValidRegionError:
        return None
    r2 = round(float(b), _DECIMALS["r2"])
    band = RANDOM_BANDS["r2"]
    if not (r2_before + lo_step <= r2 <= r2_before + hi_step and band[0] <= r2 <= band[1]):
        return None
    check = check_segment(plant, segment({**values, "r2": r2}, t0, t1), True, DEFAULT_RULE)
    return r2 if check.ok else None


def write_scenario(scenario: Scenario, path: str | Path, header: str | None = None) -> Path:
    """Write a scenario as a TOML file that :func:`load_scenario` reads back equal.

    Parameters
    ----------
    scenario : Scenario
    path : str or pathlib.Path
        The file to write; its folder must exist. Written atomically (never half-written).
    header : str, optional
        Comment lines for the top of the file (without ``#``); by default the scenario's name,
        its description and where the format is described.

    Returns
    -------
    pathlib.Path
    """
    from refrig.files import check_writable_file, write_text_atomic

    return write_text_atomic(_scenario_text(scenario, header), check_writable_file(path, "path"))


def _scenario_text(scenario: Scenario, header: str | None = None) -> str:
    """The text :func:`write_scenario` writes: the ``header`` as comments, then the TOML."""
    from refrig.files import dumps_toml

    if header is None:
        header = (f"Scenario {scenario.name}: {scenario.description}\n"
                  "Format: see data/input/scenarios/pid2018.toml; "
                  "refrig.benchmark.scenario.load_scenario reads it.")
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    return comment + "\n" + dumps_toml(scenario.to_mapping())
