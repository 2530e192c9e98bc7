"""Controller options, each declared once: default, allowed range, unit, doc and search range.

One :class:`Option` per keyword argument a controller takes from a parameter file. From its
declaration come

* the default of the controller's dataclass field (``RMPC.W_y = RMPC_OPTIONS["W_y"].default``);
* its entry of the ``--params`` schema (:meth:`Option.check`, :meth:`Option.describe`, used by
  :mod:`refrig.control.parameters`);
* when it has a :class:`Search`, its dimensions of the tuning search space
  (:mod:`refrig.tuning.space`): their Optuna names, ranges and log flags, and how a point of the
  space maps to the option's value (:meth:`Option.point_to_value`) and back
  (:meth:`Option.value_to_point`).

The options of the project's controllers are the :class:`Options` below (``RMPC_OPTIONS``,
``RMPC_SCI_OPTIONS``, ``RMPC_FCI_OPTIONS``, ``OFMPC_OPTIONS``, ``NMPC_OPTIONS``); the registry
(:mod:`refrig.benchmark.registry`) gives each controller name its set. A controller of one's own
declares its options with the same classes, next to its code.

The allowed ranges are what the controller can be built with, not what is sensible: a search
range (:class:`Search`) is narrower.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from typing import Any

from refrig.plant.sensors import SENSOR_SIGMA
from refrig.published import PAPER_CONTROLLER

__all__ = [
    "BOUND_OPTIONS",
    "ESTIMATORS",
    "FORMS",
    "KINDS",
    "NMPC_OF_OPTIONS",
    "NMPC_OF_SIGMA_DY",
    "NMPC_OPTIONS",
    "NO_MOVE_WEIGHT",
    "OFMPC_ADAPTIVE_CI_OPTIONS",
    "OFMPC_ADAPTIVE_OPTIONS",
    "OFMPC_OPTIONS",
    "RMPC_FCI_OPTIONS",
    "RMPC_OPTIONS",
    "RMPC_SCI_ADAPTIVE_OPTIONS",
    "RMPC_SCI_KALMAN_OPTIONS",
    "RMPC_SCI_OPTIONS",
    "SCI_TOL_RATIO",
    "Option",
    "OptionError",
    "Options",
    "Search",
]

#: Kinds of option values: ``vector`` is ``size`` floats.
KINDS = ("float", "int", "vector", "choice", "bool")

#: How the dimensions of a :class:`Search` set an option (see :class:`Search`).
FORMS = ("value", "entries", "ratio", "scale", "relative")

#: ``rmpc-sci``'s default tolerance of a settled error, as a fraction of ``e_th``.
SCI_TOL_RATIO = 0.4

#: ``nmpc-of``'s default random walk of its output biases per sample (°C, K): a fifth of the
#: sensor classes' σ (:data:`refrig.plant.sensors.SENSOR_SIGMA`), so that one sample's noise
#: moves the bias little while a model error of 0.5 °C is taken up within a minute or two.
NMPC_OF_SIGMA_DY = (0.01, 0.02)

#: The move weight that stands for "none" in a search point (the lower end of its range).
NO_MOVE_WEIGHT = 1e-6

#: The RMPC's state estimators: the paper's Luenberger observer
#: (:class:`refrig.control.observer.LuenbergerObserver`) or a steady-state Kalman filter
#: (:class:`refrig.control.kalman.SteadyStateKalmanFilter`).
ESTIMATORS = ("luenberger", "kalman")


class OptionError(ValueError):
    """A value outside an option's allowed range (the message names where it came from)."""


@dataclass(frozen=True)
class Search:
    """How an option is searched by ``refrig tune``: its dimensions and their ranges.

    Parameters
    ----------
    low, high : float or tuple
        Range searched (both ends included); a tuple gives one range per entry (``entries``).
    log : bool
        Searched on a log scale.
    form : {'value', 'entries', 'ratio', 'scale', 'relative'}
        How the dimensions set the option: ``value``, one dimension named as the option;
        ``entries``, one per entry of a vector, named ``<name>_1``, ``<name>_2``, ...;
        ``ratio``, one dimension ``<name>_ratio`` with the vector ``(ratio, 1)``; ``scale``,
        ``<dimension>`` times ``base``; ``relative``, ``<dimension>`` times the value of the
        option ``of`` (entry by entry).
    dimension : str
        Name of the one dimension of ``scale`` and ``relative`` (default ``<name>_ratio``).
    base : tuple
        What the scale of ``scale`` multiplies.
    of : str
        The option a ``relative`` value is a multiple of (searched before this one).
    start : optional
        The option's value in a search's warm-start trial (default: the option's default);
        for ``relative``, the multiple.
    units, meanings : tuple of str
        Per dimension, for the documentation.
    """

    low: float | tuple
    high: float | tuple
    log: bool = False
    form: str = "value"
    dimension: str = ""
    base: tuple = ()
    of: str = ""
    start: Any = None
    units: tuple = ()
    meanings: tuple = ()

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"search form must be one of {FORMS}, got {self.form!r}")


@dataclass(frozen=True)
class Option:
    """One keyword argument of a controller: kind, default, allowed range, unit, doc, search.

    Parameters
    ----------
    name : str
        Keyword argument of the controller's factory.
    kind : {'float', 'int', 'vector', 'choice', 'bool'}
    default : optional
        The controller's default (None: computed by the controller, see ``doc``).
    low, high : float
        Allowed range (both ends included unless ``low_open``), per entry for a vector.
    size : int
        Number of entries of a vector.
    low_open : bool
        The lower end is excluded (``low < value``).
    choices : tuple of str
        Allowed values of a ``choice``.
    unit : str
        Unit, for the messages.
    doc : str
        What the option sets, in one line.
    search : Search, optional
        Its search range, if ``refrig tune`` may search it.
    """

    name: str
    kind: str
    default: Any = None
    low: float = -math.inf
    high: float = math.inf
    size: int = 1
    low_open: bool = False
    choices: tuple = ()
    unit: str = ""
    doc: str = ""
    search: Search | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"option {self.name}: kind must be one of {KINDS}, got "
                             f"{self.kind!r}")

    # --- the --params schema ----------------------------------------------------------------

    def describe(self) -> str:
        """The allowed values, in words (used in error messages).

        Examples
        --------
        >>> Option("N_u", "int", 10, 1, 200).describe()
        'an integer in [1, 200]'
        """
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        lo = "(" if self.low_open else "["
        rng = f"{lo}{self.low:g}, {self.high:g}]"
        unit = f" {self.unit}" if self.unit else ""
        if self.kind == "int":
            return f"an integer in {rng}{unit}"
        if self.kind == "vector":
            return f"{self.size} numbers, each in {rng}{unit}"
        return f"a number in {rng}{unit}"

    def check(self, value: Any, where: str) -> Any:
        """The value in the form the factory takes (tuples for vectors), or raise
        :class:`OptionError` naming ``where``."""
        def bad(problem: str = "") -> OptionError:
            extra = f" ({problem})" if problem else ""
            return OptionError(f"{where} = {value!r}{extra}: expected {self.describe()}")

        if self.kind == "bool":
            if not isinstance(value, bool):
                raise bad()
            return value
        if self.kind == "choice":
            if value not in self.choices:
                raise bad()
            return value
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad("not an integer")
            if not self._in_range(value):
                raise bad("out of range")
            return int(value)
        entries = value if self.kind == "vector" else [value]
        if self.kind == "vector" and (not isinstance(value, list) or len(value) != self.size):
            raise bad()
        out = []
        for x in entries:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise bad("not a number")
            if math.isnan(x) or not self._in_range(float(x)):
                raise bad("out of range")
            out.append(float(x))
        return tuple(out) if self.kind == "vector" else out[0]

    def _in_range(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        return above and x <= self.high

    # --- the search space -------------------------------------------------------------------

    def dimensions(self) -> list[tuple[str, float, float, bool, bool]]:
        """``(name, low, high, log, integer)`` of each searched dimension, in order.

        Examples
        --------
        >>> RMPC_OPTIONS["e_th"].dimensions()
        [('e_th_1', 0.005, 1.0, True, False), ('e_th_2', 0.01, 3.0, True, False)]
        """
        s = self.search
        if s is None:
            return []
        integer = self.kind == "int"
        if s.form == "entries":
            lows = s.low if isinstance(s.low, tuple) else (s.low,) * self.size
            highs = s.high if isinstance(s.high, tuple) else (s.high,) * self.size
            return [(f"{self.name}_{i + 1}", lows[i], highs[i], s.log, integer)
                    for i in range(self.size)]
        return [(self.dimension_names()[0], s.low, s.high, s.log, integer)]

    def dimension_names(self) -> list[str]:
        """The names of the searched dimensions (empty if the option is not searched)."""
        s = self.search
        if s is None:
            return []
        if s.form == "entries":
            return [f"{self.name}_{i + 1}" for i in range(self.size)]
        if s.form == "value":
            return [self.name]
        return [s.dimension or f"{self.name}_ratio"]

    def point_to_value(self, point: Mapping[str, float], params: Mapping[str, Any]) -> Any:
        """The option's value at a search point (``params``: the options set before it, for
        ``relative``)."""
        s = self.search
        names = self.dimension_names()
        if s.form == "value":
            return int(point[names[0]]) if self.kind == "int" else float(point[names[0]])
        if s.form == "entries":
            return tuple(float(point[n]) for n in names)
        x = float(point[names[0]])
        if s.form == "ratio":
            return (x, 1.0)
        if s.form == "scale":
            return tuple(x * b for b in s.base)
        return tuple(x * e for e in params[s.of])

    def value_to_point(self, value: Any, params: Mapping[str, Any]) -> dict:
        """The search point's coordinates of a value (the inverse of :meth:`point_to_value`).

        Raises
        ------
        ValueError
            If a ``scale`` value is not a common multiple of ``base``, or a ``relative`` one of
            the option it is relative to.
        """
        import numpy as np

        s = self.search
        names = self.dimension_names()
        if s.form == "value":
            return {names[0]: int(value) if self.kind == "int" else float(value)}
        if s.form == "entries":
            return dict(zip(names, (float(v) for v in value), strict=True))
        if s.form == "ratio":
            return {names[0]: float(value[0]) / float(value[1])}
        v = np.asarray(value, dtype=float)
        base = np.asarray(s.base if s.form == "scale" else params[s.of], dtype=float)
        # the first entry that can be divided by (a base may hold zeros: K_I = (0, 1) x scale)
        i = int(np.flatnonzero(base)[0]) if np.any(base) else 0
        scale = float(v[i] / base[i])
        if not np.allclose(v, scale * base, rtol=1e-12, atol=0):
            what = tuple(s.base) if s.form == "scale" else f"{s.of} {base.tolist()}"
            raise ValueError(f"{self.name} {v.tolist()} is not a multiple of {what}")
        return {names[0]: scale}

    def start_value(self, params: Mapping[str, Any]) -> Any:
        """The option's value in a search's warm-start trial."""
        s = self.search
        if s is not None and s.form == "relative":
            return tuple(s.start * float(e) for e in params[s.of])
        return self.default if s is None or s.start is None else s.start


class Options(Mapping):
    """A controller's options, by name, in declaration order (the ``--params`` schema).

    Parameters
    ----------
    *options : Option or Options
        Options, or sets of them, in order; a later option of the same name replaces an
        earlier one in its place.
    """

    def __init__(self, *options: Option | Options):
        self._by_name: dict[str, Option] = {}
        for o in options:
            for opt in (o.values() if isinstance(o, Options) else (o,)):
                self._by_name[opt.name] = opt

    def __getitem__(self, name: str) -> Option:
        return self._by_name[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._by_name)

    def __len__(self) -> int:
        return len(self._by_name)

    def __repr__(self) -> str:
        return f"Options({', '.join(self._by_name)})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Options) and list(self.values()) == list(other.values())

    def __hash__(self) -> int:
        return hash(tuple(self.values()))

    def defaults(self) -> dict:
        """``{name: default}`` of every option."""
        return {k: o.default for k, o in self.items()}

    def select(self, names: Iterable[str]) -> tuple[Option, ...]:
        """The options named, in the order named (a search space's options).

        Raises
        ------
        KeyError
            Naming an option the set does not have.
        """
        out = []
        for n in names:
            if n not in self._by_name:
                raise KeyError(f"no option {n!r} (options: {', '.join(self._by_name)})")
            out.append(self._by_name[n])
        return tuple(out)

    def searched(self) -> tuple[Option, ...]:
        """The options with a search range, in declaration order."""
        return tuple(o for o in self.values() if o.search is not None)

    def table(self) -> list[dict]:
        """One row per option for the documentation: ``name``, ``default``, ``allowed`` (in
        words), ``doc`` and ``searched`` (its dimensions and ranges, empty if not searched).

        Examples
        --------
        >>> RMPC_OPTIONS.table()[3]["allowed"], RMPC_OPTIONS.table()[3]["searched"]
        ('an integer in [1, 200]', 'N_u in [1, 15]')
        """
        def searched(o: Option) -> str:
            return ", ".join(f"{n} in [{lo:g}, {hi:g}]" + (" (log)" if log else "")
                             for n, lo, hi, log, _ in o.dimensions())

        return [{"name": o.name, "default": o.default, "allowed": o.describe(), "doc": o.doc,
                 "searched": searched(o)} for o in self.values()]


# --- the project's controllers --------------------------------------------------------------

_POLES = tuple(float(p) for p in PAPER_CONTROLLER.observer_poles)

#: Options of ``rmpc`` (:class:`refrig.control.rmpc.RMPC`) that a parameter file may set.
RMPC_OPTIONS = Options(
    Option("W_y", "vector", PAPER_CONTROLLER.W_y, 0.0, 1e6, size=2,
           doc="output weight of the integral term (Tsec_evap_out, TSH); the paper's",
           search=Search(0.05, 20.0, log=True, form="ratio", meanings=("W_y = (ratio, 1)",))),
    Option("W_end", "vector", None, 0.0, 1e6, size=2,
           doc="output weight of the end-point term; None: W_y (the paper's choice)"),
    # from one sample (the first control is held a whole sample: a shorter horizon predicts
    # less than one applied move) to an hour; over [1, 3600] s x N_u in [1, 200] the condensed
    # QP is finite with cond(H) below 1e10 (tests/test_qp_bounds.py)
    Option("N_p_s", "float", PAPER_CONTROLLER.N_p_s, 1.0, 3600.0, unit="s",
           doc="prediction horizon N_p; the paper's",
           search=Search(4.0, 30.0, units=("s",), meanings=("prediction horizon N_p",))),
    Option("N_u", "int", 10, 1, 200,
           doc="control intervals on the horizon (1-s intervals, the sampling period)",
           search=Search(1, 15, meanings=("control intervals on the horizon",))),
    Option("control", "choice", "constant", choices=("constant", "linear"),
           doc="control parametrization on the intervals"),
    Option("K_I", "vector", PAPER_CONTROLLER.K_I, 0.0, 1e3, size=2,
           doc="conditional-integral gains; the paper's",
           search=Search(0.01, 3.0, log=True, form="entries",
                         meanings=("K_I entry 1 (Tsec_evap_out)", "K_I entry 2 (TSH)"))),
    Option("e_th", "vector", PAPER_CONTROLLER.e_th, 0.0, math.inf, size=2, unit="(°C, K)",
           doc="conditional-integral thresholds; the paper's",
           search=Search((0.005, 0.01), (1.0, 3.0), log=True, form="entries",
                         units=("°C", "K"), meanings=("e_th entry 1", "e_th entry 2"))),
    Option("observer_poles", "vector", PAPER_CONTROLLER.observer_poles, -1e3, 0.0, size=4,
           unit="1/s", doc="eigenvalues of the observer's A - G C; the paper's",
           search=Search(0.25, 4.0, log=True, form="scale", dimension="pole_scale",
                         base=_POLES,
                         meanings=("observer poles = scale x the paper's poles, 1/s",))),
    Option("W_du", "vector", None, 0.0, 1e6, size=2, unit="(1/%², 1/Hz²)",
           doc="weight of the input moves (QP path only); None: no such term, the paper's cost",
           search=Search(NO_MOVE_WEIGHT, 1e-2, log=True, form="entries",
                         start=(NO_MOVE_WEIGHT, NO_MOVE_WEIGHT), units=("1/%²", "1/Hz²"),
                         meanings=("weight of the valve moves",
                                   "weight of the compressor-speed moves"))),
    Option("observer_discretization", "choice", "foh", choices=("foh", "zoh", "predictor"),
           doc="how the continuous observer runs at the sampling"),
    Option("solver", "choice", "qp", choices=("qp", "ipopt"),
           doc="'qp': the condensed QP; 'ipopt': multiple shooting with IPOPT"),
    Option("reference_preview", "bool", False,
           doc="use the scenario's reference at t_k+1 as r_d(k+1)"),
    # estimation and a condition designed for the sensors' noise; the defaults are the paper's
    # controller, and no named search space of refrig.tuning.space lists them
    Option("estimator", "choice", "luenberger", choices=ESTIMATORS,
           doc="state estimator: the paper's Luenberger observer or a steady-state Kalman "
               "filter (its form follows observer_discretization)"),
    Option("kalman_shape", "choice", "modal", choices=("modal", "input"),
           doc="shape of the Kalman filter's process noise: each mode's drift in output units, "
               "or an input disturbance (refrig.control.kalman)"),
    Option("kalman_q", "float", 1e-3, 0.0, 1e6, low_open=True,
           doc="Kalman filter's process noise Q = q G_w G_w': K² per sample ('modal'), or the "
               "input disturbance's variance as a fraction of each input's range squared "
               "('input')",
           search=Search(1e-5, 1e-1, log=True,
                         meanings=("Kalman process noise q ('modal': K² per sample)",))),
    Option("kalman_sigma", "vector", SENSOR_SIGMA, 0.0, 10.0, size=2, low_open=True,
           unit="(°C, K)",
           doc="Kalman filter's measurement noise σ (R = diag σ²); the sensor level's"),
    Option("kalman_noise_window", "int", 0, 0, 100000, unit="samples",
           doc="second differences over which the measurement noise σ is estimated online "
               "and the Kalman filter redesigned for it (refrig.control.kalman."
               "AdaptiveKalmanFilter); 0: the fixed design kalman_sigma"),
    Option("kalman_sigma_floor", "vector", (0.01, 0.01), 0.0, 10.0, size=2, low_open=True,
           unit="(°C, K)", doc="smallest σ the adaptive Kalman filter is designed for"),
    Option("ci_filter_s", "float", 0.0, 0.0, 3600.0, unit="s",
           doc="time constant of the low-pass on the measured output in the error that decides "
               "the conditional integral's condition; 0: the paper's law (raw error)",
           search=Search(0.0, 30.0, units=("s",),
                         meanings=("time constant of the condition's output filter",))),
)

def _unsearched(name: str, **changes) -> Option:
    """``rmpc``'s option ``name`` without its search range (and with ``changes``)."""
    return replace(RMPC_OPTIONS[name], search=None, **changes)


#: Options of ``rmpc-sci``: ``rmpc``'s and those of its settled condition.
RMPC_SCI_OPTIONS = Options(
    RMPC_OPTIONS,
    Option("settle_window", "int", 15, 2, 100000, unit="samples",
           doc="samples over which a settled error must stay within settle_tol",
           search=Search(5, 60, units=("samples",),
                         meanings=("samples over which a settled error stays within settle_tol",))),
    Option("settle_tol", "vector", None, 0.0, math.inf, size=2, unit="(°C, K)",
           doc=f"largest range of a settled error; None: {SCI_TOL_RATIO:g} e_th",
           search=Search(0.05, 2.0, log=True, form="relative", of="e_th",
                         start=SCI_TOL_RATIO, meanings=("settle_tol = ratio x e_th",))),
)

#: Options of ``rmpc-sci-kalman``: ``rmpc-sci`` designed for a bench's noise, the rmpc family's
#: counterpart of ``ofmpc-adaptive``. Its estimator is the steady-state Kalman filter
#: (:mod:`refrig.control.kalman`) for the sensor classes' σ, and besides ``rmpc-sci``'s options
#: its process noise ``kalman_q`` and the time constant of the filter on the error its condition
#: reads, ``ci_filter_s``, are searched (``refrig tune --controller rmpc-sci-kalman``). The
#: observer poles are neither used nor searched.
RMPC_SCI_KALMAN_OPTIONS = Options(
    RMPC_SCI_OPTIONS,
    replace(RMPC_SCI_OPTIONS["estimator"], default="kalman",
            doc="state estimator: the steady-state Kalman filter (default) or the paper's "
                "Luenberger observer"),
    _unsearched("observer_poles", doc="eigenvalues of a Luenberger observer's A - G C "
                                      "(estimator = 'luenberger' only); the paper's"),
)

def _floor_search(option: str) -> Search:
    """The search of an adaptive filter's floor ``option``: one scale of (0.01 °C, 0.01 K), the
    resolution the indices are read at, from 1 down to 0.01 (a floor of 1e-4, far below the
    sensor classes' 0.05 °C and 0.1 K)."""
    return Search(0.01, 1.0, log=True, form="scale", dimension="floor_scale", base=(0.01, 0.01),
                  meanings=((f"{option} = scale x (0.01 °C, 0.01 K), the resolution the indices "
                             "are read at"),))


#: Options of ``rmpc-sci-adaptive``: ``rmpc-sci-kalman`` whose Kalman filter adapts to the noise
#: it measures, by the rule and with the one-minute window of ``ofmpc-adaptive``'s filter
#: (:class:`refrig.control.kalman.AdaptiveKalmanFilter`). Its floor is searched as
#: ``ofmpc-adaptive``'s is, with ``rmpc-sci-kalman``'s quantities.
RMPC_SCI_ADAPTIVE_OPTIONS = Options(
    RMPC_SCI_KALMAN_OPTIONS,
    replace(RMPC_SCI_KALMAN_OPTIONS["kalman_noise_window"], default=60),
    replace(RMPC_SCI_KALMAN_OPTIONS["kalman_sigma_floor"],
            search=_floor_search("kalman_sigma_floor")),
)

#: Options of ``rmpc-fci``: ``rmpc``'s (not searched: no search space has them) and the order of
#: its Grünwald-Letnikov sum.
RMPC_FCI_OPTIONS = Options(
    *(_unsearched(name) for name in RMPC_OPTIONS),
    Option("alpha", "float", 0.5, 0.0, 1.0, low_open=True,
           doc="order of the Grünwald-Letnikov sum of the conditional integral"),
)



#: Options of ``ofmpc`` (:class:`refrig.control.ofmpc.OffsetFreeMPC`): the paper's problem as
#: ``rmpc``'s, not searched, and its estimator's and target's design values.
OFMPC_OPTIONS = Options(
    Option("disturbance", "choice", "input", choices=("input", "output"),
           doc="the disturbance model"),
    _unsearched("W_y", doc="output weight (also the end-point weight); the paper's"),
    _unsearched("N_p_s"),
    _unsearched("N_u"),
    _unsearched("control"),
    Option("sigma_y", "vector", (0.01, 0.01), 0.0, math.inf, size=2, low_open=True,
           unit="(°C, K)", doc="measurement noise of the Kalman design"),
    Option("sigma_x", "float", 1e-4, 0.0, math.inf, low_open=True,
           doc="process noise of the model's states per sample"),
    Option("sigma_d", "vector", (0.05, 0.05), 0.0, math.inf, size=2, low_open=True,
           doc="random-walk noise of the disturbances per sample (their units)"),
    Option("W_target", "vector", (1.0, 1e4), 0.0, 1e12, size=2, low_open=True,
           doc="output weight of the steady-state target problem"),
    # designed for the sensors' noise; the defaults are the controller of the comparison
    # chapters (a fixed filter, no move weight)
    Option("noise_window", "int", 0, 0, 100000, unit="samples",
           doc="second differences over which the measurement noise σ is estimated online "
               "and the filter redesigned for it (refrig.control.noise_scale); 0: the fixed "
               "design sigma_y"),
    Option("sigma_y_floor", "vector", (0.01, 0.01), 0.0, math.inf, size=2, low_open=True,
           unit="(°C, K)", doc="smallest σ the adaptive filter is designed for"),
    Option("W_du", "vector", None, 0.0, 1e6, size=2, unit="(1/%², 1/Hz²)",
           doc="weight of the input moves; None: no such term, the paper's cost"),
    replace(RMPC_OPTIONS["K_I"], default=(0.0, 0.0), search=None,
            doc="gains of the paper's conditional integral on the reference; (0, 0): none"),
    replace(RMPC_OPTIONS["e_th"], search=None),
    replace(RMPC_OPTIONS["ci_filter_s"], search=None),
)

#: Options of ``ofmpc-adaptive``: ``ofmpc`` designed for a bench's noise. Its filter starts from
#: the sensor level's σ and adapts to the σ it measures (a one-minute window: an estimate within
#: 18 %, one quarter-octave gain step, and short against the five minutes between a schedule's
#: changes); the output weight, horizon, intervals, the disturbances' noise, the filter's floor
#: and the move weights are searched (``refrig tune --controller ofmpc-adaptive``). The defaults
#: of the searched options are ``ofmpc``'s, the design before any search.
OFMPC_ADAPTIVE_OPTIONS = Options(
    OFMPC_OPTIONS["disturbance"],
    replace(OFMPC_OPTIONS["W_y"], search=RMPC_OPTIONS["W_y"].search),
    replace(OFMPC_OPTIONS["N_p_s"],
            search=Search(4.0, 40.0, units=("s",), meanings=("prediction horizon N_p",))),
    replace(OFMPC_OPTIONS["N_u"], search=RMPC_OPTIONS["N_u"].search),
    OFMPC_OPTIONS["control"],
    replace(OFMPC_OPTIONS["sigma_y"], default=SENSOR_SIGMA,
            doc="measurement noise the filter starts from; the sensor level's"),
    OFMPC_OPTIONS["sigma_x"],
    replace(OFMPC_OPTIONS["sigma_d"],
            search=Search(0.005, 0.5, log=True, form="entries", units=("%", "Hz"),
                          meanings=("random walk of the valve disturbance per sample",
                                    "random walk of the compressor disturbance per sample"))),
    OFMPC_OPTIONS["W_target"],
    replace(OFMPC_OPTIONS["noise_window"], default=60),
    # the floor matters where the measured noise is below it: on a clean bench, or on a
    # quieter one than the sensor classes; searched from the indices' resolution (0.01, the
    # default) down to a hundredth of it, 1e-4, far below the sensor classes' 0.05 °C and 0.1 K
    replace(OFMPC_OPTIONS["sigma_y_floor"], search=_floor_search("sigma_y_floor")),
    replace(OFMPC_OPTIONS["W_du"], search=RMPC_OPTIONS["W_du"].search),
)

#: Options of ``ofmpc-adaptive-ci``: ``ofmpc-adaptive`` with the paper's conditional integral on
#: its reference, its gains, thresholds and the condition's filter searched with the rest. The
#: gains' range reaches ten times below rmpc's (1e-3), where the integral does nothing over a
#: run, so that the search can switch it off output by output; the thresholds' and the filter's
#: ranges are rmpc-sci-kalman's.
OFMPC_ADAPTIVE_CI_OPTIONS = Options(
    OFMPC_ADAPTIVE_OPTIONS,
    replace(OFMPC_OPTIONS["K_I"], default=(1e-3, 1e-3),
            search=Search(1e-3, 3.0, log=True, form="entries",
                          meanings=("K_I entry 1 (Tsec_evap_out)", "K_I entry 2 (TSH)"))),
    replace(OFMPC_OPTIONS["e_th"], search=RMPC_OPTIONS["e_th"].search),
    replace(OFMPC_OPTIONS["ci_filter_s"], search=RMPC_OPTIONS["ci_filter_s"].search),
)

#: Options of ``nmpc`` (:class:`refrig.control.nmpc.NonlinearMPC`). Its defaults are the
#: offset-free form: output-bias states in its EKF (``sigma_dy``), whose measurement noise is the
#: sensor classes' (:data:`refrig.plant.sensors.SENSOR_SIGMA`). Without the biases
#: (``sigma_dy = (0, 0)``, the plain form) the EKF can explain a plant's mismatch with its model
#: only by moving the states, and the plain form left the valid region on 18 of the 50 test
#: variants within the first minute (the noise-and-mismatch study); on the nominal plant, clean,
#: both forms give the same runs to the last bit (the EKF's innovations are 0).
NMPC_OPTIONS = Options(
    OFMPC_OPTIONS["W_y"],
    _unsearched("N_p_s", doc="horizon, a multiple of the plant's Ts (one interval per sample)"),
    Option("lm", "float", 1e-4, 0.0, 1e6,
           doc="Levenberg-Marquardt weight on the control moves of an iteration"),
    Option("ekf_q", "float", 1e-4, 0.0, math.inf, low_open=True,
           doc="EKF process noise per sample, a fraction of each state's scale"),
    Option("ekf_r", "vector", SENSOR_SIGMA, 0.0, math.inf, size=2, low_open=True,
           unit="(°C, K)", doc="EKF measurement noise; the sensor classes'"),
    Option("sigma_dy", "vector", NMPC_OF_SIGMA_DY, 0.0, math.inf, size=2, unit="(°C, K)",
           doc="random walk per sample of the estimated output biases; (0, 0): no bias "
               "states, the plain form"),
)

#: Options of ``nmpc-of``: the same controller as ``nmpc`` under the name the
#: noise-and-mismatch study's tables use.
NMPC_OF_OPTIONS = NMPC_OPTIONS

#: Options of ``bound`` (the benchmark's estimate of the best J, a subclass of nmpc): nmpc's
#: estimator and damping,
#: its own horizon, passes and preview; its output weights come from J, not from ``W_y``.
BOUND_OPTIONS = Options(
    replace(NMPC_OPTIONS["N_p_s"], default=30.0),
    NMPC_OPTIONS["lm"], NMPC_OPTIONS["ekf_q"], NMPC_OPTIONS["ekf_r"], NMPC_OPTIONS["sigma_dy"],
    Option("passes", "int", 2, 1, 10,
           doc="runs that fix the J-matched cost's magnitudes (the last is the run itself)"),
    Option("preview", "bool", True,
           doc="read the references and disturbances over the horizon from the schedule"),
    Option("reference", "choice", "c2", choices=("c2", "c1"),
           doc="the baseline whose indices J divides by"),
)
