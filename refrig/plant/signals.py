"""Names, order, units, limits and validity ranges of the benchmark signals.

Every module that handles the benchmark's vectors uses the order fixed here:

* inputs ``u = (Av_pct, N_Hz)``: expansion valve opening (%), compressor speed (Hz);
* outputs ``y = (Tsec_evap_out_C, TSH_K)``: outlet temperature of the evaporator secondary flux
  (°C), degree of superheat at the evaporator outlet (K);
* disturbances ``d = (Tsec_evap_in_C, msec_evap_kg_s, Tsec_cond_in_C, msec_cond_kg_s)``: inlet
  temperature and mass flow of the evaporator secondary flux (glycol-water) and of the condenser
  secondary flux (air);
* references ``r = (r1, r2)``: the set-points of ``y1`` (°C) and ``y2`` (K).

The input limits and the operating point are the paper's (read from :mod:`refrig.published`). The validity ranges in
:data:`RANGES` are this project's choice (see :class:`SignalRange`): the region in which the plant
re-creation is meant to be used and in which scenarios may move the signals. A scenario value
outside them is rejected before anything runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from refrig import published

__all__ = [
    "D0",
    "DISTURBANCES",
    "DISTURBANCE_DISPLAY_SCALE",
    "DISTURBANCE_LABELS",
    "DISTURBANCE_SHORT_NAMES",
    "DISTURBANCE_UNITS",
    "EVENT_SIGNALS",
    "INPUTS",
    "INPUT_LABELS",
    "INPUT_SHORT_NAMES",
    "INPUT_UNITS",
    "OUTPUTS",
    "OUTPUT_LABELS",
    "OUTPUT_SHORT_NAMES",
    "OUTPUT_UNITS",
    "RANGES",
    "REFERENCES",
    "U0",
    "U_MAX",
    "U_MIN",
    "Y0",
    "ZERO_CELSIUS_K",
    "SignalRange",
]

#: Names of the inputs ``u``, in their order: valve opening (%), compressor speed (Hz).
INPUTS = ("Av_pct", "N_Hz")
#: Names of the outputs ``y``, in their order (°C, K).
OUTPUTS = ("Tsec_evap_out_C", "TSH_K")
#: Names of the disturbances ``d``, in their order (°C, kg/s, °C, kg/s).
DISTURBANCES = ("Tsec_evap_in_C", "msec_evap_kg_s", "Tsec_cond_in_C", "msec_cond_kg_s")
#: Names of the two references, in the order of OUTPUTS (r1 for y1, r2 for y2).
REFERENCES = ("r1", "r2")

#: Input limits (Av %, N Hz), the paper's (:data:`refrig.published.INPUT_LIMITS`); the plant
#: saturates its inputs to them.
U_MIN = np.array([published.INPUT_LIMITS[name][0] for name in INPUTS])
#: Upper input limits (Av %, N Hz); :data:`U_MIN` holds the lower ones.
U_MAX = np.array([published.INPUT_LIMITS[name][1] for name in INPUTS])

#: Operating point: the paper's inputs and outputs (Table 1,
#: :data:`refrig.published.OPERATING_POINT`), and the nominal secondary fluxes, this project's
#: choice for the re-created plant. The one name of the operating point in code, tests and book.
U0 = np.array([published.OPERATING_POINT[name] for name in INPUTS])
#: Outputs at the operating point (°C, K), the paper's; see :data:`U0`.
Y0 = np.array([published.OPERATING_POINT[name] for name in OUTPUTS])
#: Nominal disturbances (°C, kg/s, °C, kg/s), this project's choice; see :data:`U0`.
D0 = np.array([-20.0, 0.064503, 30.0, 0.150])


@dataclass(frozen=True)
class SignalRange:
    """The closed range ``[lo, hi]`` a signal may take, with its unit and the reason for it.

    Parameters
    ----------
    lo, hi : float
        Bounds, in ``unit``.
    unit : str
        Unit of the signal.
    reason : str
        Why these bounds (kept so that error messages and the book can quote it).
    """

    lo: float
    hi: float
    unit: str
    reason: str

    def contains(self, value: float) -> bool:
        """True if ``lo <= value <= hi`` (and ``value`` is a finite number)."""
        return bool(np.isfinite(value) and self.lo <= value <= self.hi)

    def describe(self) -> str:
        """The range as text, e.g. ``[-30, -10] °C``."""
        return f"[{self.lo:g}, {self.hi:g}] {self.unit}"


#: Validity ranges of every signal, keyed by its name (inputs, outputs, disturbances, references).
RANGES: dict[str, SignalRange] = {
    "Av_pct": SignalRange(10.0, 100.0, "%", "valve limits of the benchmark (paper)"),
    "N_Hz": SignalRange(30.0, 50.0, "Hz", "compressor speed limits of the benchmark (paper)"),
    "Tsec_evap_out_C": SignalRange(
        -35.0, -10.0, "°C",
        "glycol-water outlet of a low-temperature evaporator; -35 °C keeps a freezing margin",
    ),
    "TSH_K": SignalRange(
        0.5, 30.0, "K",
        "the superheated zone must exist (> 0 K); above 30 K the evaporator is starved",
    ),
    "Tsec_evap_in_C": SignalRange(
        -30.0, -10.0, "°C",
        "glycol-water inlet around the nominal -20 °C; -30 °C keeps a margin to freezing",
    ),
    "msec_evap_kg_s": SignalRange(
        0.03, 0.10, "kg/s", "about half to one and a half times the nominal 64.503 g/s",
    ),
    "Tsec_cond_in_C": SignalRange(
        20.0, 40.0, "°C", "ambient air around the nominal 30 °C",
    ),
    "msec_cond_kg_s": SignalRange(
        0.08, 0.25, "kg/s", "about half to one and a half times the nominal 150 g/s of air",
    ),
    "r1": SignalRange(
        -30.0, -15.0, "°C",
        f"set-points of Tsec_evap_out reachable around the operating point ({Y0[0]:g} °C)",
    ),
    "r2": SignalRange(
        3.0, 25.0, "K",
        "superheat set-points: at least 3 K to keep vapour at the compressor, at most 25 K",
    ),
}

#: Zero degrees Celsius in kelvin: the model works in K, the benchmark's signals are in °C.
ZERO_CELSIUS_K = 273.15

#: Short names of the signals in tables and figures, in the order of INPUTS, OUTPUTS, DISTURBANCES.
INPUT_SHORT_NAMES = ("Av", "N")
#: Short names of the outputs; see :data:`INPUT_SHORT_NAMES`.
OUTPUT_SHORT_NAMES = ("Tsec_evap_out", "TSH")
#: Short names of the disturbances; see :data:`INPUT_SHORT_NAMES`.
DISTURBANCE_SHORT_NAMES = ("Tsec_evap_in", "msec_evap", "Tsec_cond_in", "msec_cond")
#: Units in which tables and figures show them; mass flows are shown in g/s, so a disturbance
#: vector is multiplied by DISTURBANCE_DISPLAY_SCALE before it is drawn.
INPUT_UNITS = ("%", "Hz")
#: Display units of the outputs; see :data:`INPUT_UNITS`.
OUTPUT_UNITS = ("°C", "K")
#: Display units of the disturbances; see :data:`INPUT_UNITS`.
DISTURBANCE_UNITS = ("°C", "g/s", "°C", "g/s")
#: Factor from a disturbance in SI to its display unit (kg/s to g/s); see :data:`INPUT_UNITS`.
DISTURBANCE_DISPLAY_SCALE = (1.0, 1e3, 1.0, 1e3)
#: Axis labels, e.g. ``"TSH (K)"``: name and display unit.
INPUT_LABELS = tuple(f"{n} ({u})" for n, u in zip(INPUT_SHORT_NAMES, INPUT_UNITS))
#: Axis labels of the outputs; see :data:`INPUT_LABELS`.
OUTPUT_LABELS = tuple(f"{n} ({u})" for n, u in zip(OUTPUT_SHORT_NAMES, OUTPUT_UNITS))
#: Axis labels of the disturbances; see :data:`INPUT_LABELS`.
DISTURBANCE_LABELS = tuple(f"{n} ({u})" for n, u in zip(DISTURBANCE_SHORT_NAMES, DISTURBANCE_UNITS))

#: Signals a scenario event may change: the references and the disturbances.
EVENT_SIGNALS = REFERENCES + DISTURBANCES
