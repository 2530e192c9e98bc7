"""The margin rule of the benchmark scenarios: what the plant can hold, segment by segment.

A scenario is a fair test of controllers only where the plant can hold its references at all.
The rule (the book's benchmark chapter states it as this project's decision):

* **margin:** every segment of a scenario (an interval of constant references and
  disturbances, :func:`refrig.plant.analysis.scenario_segments`) has a steady state that meets
  both references (:func:`refrig.plant.analysis.reachability`, which solves
  :func:`refrig.plant.responses.inputs_for_outputs`) with the inputs inside the margin box
  N in [31, 48] Hz and Av in [15, 90] % (:data:`DEFAULT_RULE`), so that each index measures the
  controller and not the plant's capacity;
* **saturation segments:** a segment the scenario declares a saturation episode (its
  ``saturation_segments_s``, e.g. [540, 700) of ``pid2018``, the paper's event at about 9 min)
  must instead have *no* steady state with N <= 50 Hz: the steady state with N at 50 Hz and the
  valve holding the superheat reference (:func:`refrig.plant.analysis.valve_for_superheat`) leaves
  Tsec_evap_out warmer than r1, so the compressor saturates under every controller (the cooling
  capacity at a given superheat grows with N; the book's plant chapter shows it). A saturation
  segment must not be the last one: the segment after it falls under the margin rule again.

:func:`check_margin` applies the rule to a scenario and returns a :class:`MarginReport`: one row
per segment with the steady state found (the inputs it needs and their margins to the box) or why
there is none, and the failing segments. ``refrig scenario check NAME_OR_FILE`` prints it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from refrig.errors import ValidRegionError
from refrig.plant.analysis import Segment, reachability, scenario_segments, valve_for_superheat
from refrig.plant.signals import DISTURBANCE_DISPLAY_SCALE, DISTURBANCE_LABELS, U_MAX

__all__ = [
    "DEFAULT_RULE",
    "MarginReport",
    "MarginRule",
    "SegmentMargin",
    "check_margin",
    "check_segment",
]


@dataclass(frozen=True)
class MarginRule:
    """The input box a steady state must lie in for a segment to count as held with margin.

    Parameters
    ----------
    N_Hz : pair of float
        Allowed compressor speeds, Hz: 1 Hz inside the lower limit of 30 Hz and 2 Hz inside the
        upper limit of 50 Hz, so that a controller has room to move N both ways.
    Av_pct : pair of float
        Allowed valve openings, %: 5 % inside the limits 10 and 100 % at the bottom, 10 % at the
        top.
    N_saturation_Hz : float
        The speed at which the capacity of a saturation segment is measured: the upper limit.
    """

    N_Hz: tuple[float, float] = (31.0, 48.0)
    Av_pct: tuple[float, float] = (15.0, 90.0)
    N_saturation_Hz: float = float(U_MAX[1])

    def describe(self) -> str:
        return (f"N in [{self.N_Hz[0]:g}, {self.N_Hz[1]:g}] Hz and Av in [{self.Av_pct[0]:g}, "
                f"{self.Av_pct[1]:g}] %")


#: The rule of this project's scenarios.
DEFAULT_RULE = MarginRule()


@dataclass
class SegmentMargin:
    """The margin rule applied to one segment.

    Attributes
    ----------
    segment : refrig.plant.analysis.Segment
    saturation : bool
        The scenario declares the segment a saturation episode.
    u : ndarray (2,) or None
        Inputs (Av %, N Hz) of the steady state that meets both references, if one was found.
    y_capacity : ndarray (2,) or None
        Outputs of the steady state with N at ``rule.N_saturation_Hz`` and the valve holding
        r2, computed where no steady state meets both references (None if none holds r2).
    ok : bool
        The segment obeys the rule.
    reason : str
        Why not (empty when ``ok``), or, for a saturation segment, the evidence.
    """

    segment: Segment
    saturation: bool
    u: np.ndarray | None
    y_capacity: np.ndarray | None
    ok: bool
    reason: str = ""

    def margins(self, rule: MarginRule) -> tuple[float, float]:
        """Distance of the inputs to the margin box (Av %, N Hz), negative outside; NaN if none."""
        if self.u is None:
            return float("nan"), float("nan")
        return (float(min(self.u[0] - rule.Av_pct[0], rule.Av_pct[1] - self.u[0])),
                float(min(self.u[1] - rule.N_Hz[0], rule.N_Hz[1] - self.u[1])))

    @property
    def label(self) -> str:
        return f"[{self.segment.t_start_s:g}, {self.segment.t_end_s:g})"


def check_segment(plant, segment: Segment, saturation: bool = False,
                  rule: MarginRule = DEFAULT_RULE, reach=None, explain: bool = True
                  ) -> SegmentMargin:
    """Apply the margin rule to one segment (see the module docstring).

    Parameters
    ----------
    plant : refrig.plant.model.Plant
    segment : refrig.plant.analysis.Segment
    saturation : bool
        The segment is declared a saturation episode.
    rule : MarginRule
    reach : refrig.plant.analysis.Reachability, optional
        The segment's reachability if already computed.
    explain : bool
        For a segment that is not a saturation segment and has no steady state, measure the
        capacity at full speed for the reason (about a second); False skips it (the verdict
        is the same).
    """
    if reach is None:
        reach = reachability(plant, [segment])[0]
    r1, r2 = (float(x) for x in segment.r)
    u = None if reach.steady_state is None else np.asarray(reach.steady_state.u, dtype=float)
    if reach.reachable:
        if saturation:
            return SegmentMargin(segment, True, u, None, False,
                                 f"declared a saturation segment, but Av = {u[0]:.2f} %, "
                                 f"N = {u[1]:.2f} Hz hold both references")
        problems = []
        if not rule.Av_pct[0] <= u[0] <= rule.Av_pct[1]:
            problems.append(f"Av = {u[0]:.2f} % outside [{rule.Av_pct[0]:g}, {rule.Av_pct[1]:g}] %")
        if not rule.N_Hz[0] <= u[1] <= rule.N_Hz[1]:
            problems.append(f"N = {u[1]:.2f} Hz outside [{rule.N_Hz[0]:g}, {rule.N_Hz[1]:g}] Hz")
        reason = f"the steady state needs {' and '.join(problems)}" if problems else ""
        return SegmentMargin(segment, False, u, None, not problems, reason)
    if not (saturation or explain):
        return SegmentMargin(segment, False, None, None, False,
                             f"no steady state meets both references ({reach.reason})")
    # no steady state meets both references: measure how far the plant gets at full speed
    n_max = rule.N_saturation_Hz
    try:
        cap = valve_for_superheat(plant, n_max, r2, segment.d)
    except ValidRegionError as err:
        y_cap, short = None, float("nan")
        evidence = f"no valve opening holds TSH = {r2:g} K at N = {n_max:g} Hz ({err})"
    else:
        y_cap = np.asarray(cap.y, dtype=float)
        short = y_cap[0] - r1
        evidence = (f"at N = {n_max:g} Hz with the valve holding TSH = {r2:g} K "
                    f"(Av = {cap.u[0]:.2f} %) Tsec_evap_out is {y_cap[0]:.3f} °C, "
                    f"{abs(short):.3f} K {'warmer' if short > 0 else 'colder'} than "
                    f"r1 = {r1:g} °C")
    if not saturation:
        if short > 0:
            why = f"no steady state meets both references with N <= {n_max:g} Hz: {evidence}"
        else:  # the capacity would suffice: the solve found none for another reason
            why = f"no steady state meets both references ({reach.reason}); {evidence}"
        return SegmentMargin(segment, False, None, y_cap, False, why)
    if not short > 0:
        return SegmentMargin(segment, True, None, y_cap, False,
                             f"declared a saturation segment, but {evidence}")
    return SegmentMargin(segment, True, None, y_cap, True, evidence)


@dataclass
class MarginReport:
    """The margin rule applied to every segment of a scenario.

    Attributes
    ----------
    scenario_name : str
    rule : MarginRule
    segments : list of SegmentMargin
    problems : list of str
        Failures that belong to no single segment (a saturation segment declared last).
    """

    scenario_name: str
    rule: MarginRule
    segments: list[SegmentMargin]
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Every segment obeys the rule."""
        return not self.failures

    @property
    def failures(self) -> list[str]:
        """One line per failing segment, ``"[t0, t1): why"``, then the other problems."""
        return [f"{s.label}: {s.reason}" for s in self.segments if not s.ok] + list(self.problems)

    @property
    def table(self) -> pd.DataFrame:
        """One row per segment: its references and disturbances, the role the scenario gives it
        (``margin`` or ``saturation``), the steady-state inputs and their margins to the box,
        the Tsec_evap_out reached at full speed where no steady state exists, and the verdict."""
        rows = []
        for s in self.segments:
            seg = s.segment
            m_av, m_n = s.margins(self.rule)
            rows.append({
                "from (s)": seg.t_start_s, "to (s)": seg.t_end_s,
                "r1 (°C)": seg.r[0], "r2 (K)": seg.r[1],
                **{label: v * scale for label, v, scale
                   in zip(DISTURBANCE_LABELS, seg.d, DISTURBANCE_DISPLAY_SCALE, strict=True)},
                "rule": "saturation" if s.saturation else "margin",
                "Av (%)": np.nan if s.u is None else s.u[0],
                "N (Hz)": np.nan if s.u is None else s.u[1],
                "Av margin (%)": m_av, "N margin (Hz)": m_n,
                f"y1 at {self.rule.N_saturation_Hz:g} Hz (°C)":
                    np.nan if s.y_capacity is None else s.y_capacity[0],
                "ok": s.ok,
                "note": s.reason,
            })
        return pd.DataFrame(rows)


def check_margin(scenario, plant=None, rule: MarginRule = DEFAULT_RULE) -> MarginReport:
    """Check a scenario against the margin rule on the plant (see the module docstring).

    Parameters
    ----------
    scenario : refrig.benchmark.scenario.Scenario
        Its ``saturation_segments_s`` (start times) name the declared saturation episodes.
    plant : refrig.plant.model.Plant or PlantSimulator, optional
        Default: the project's plant (:func:`refrig.plant.model.default_plant`).
    rule : MarginRule

    Returns
    -------
    MarginReport
    """
    if plant is None:
        from refrig.plant.model import default_plant

        plant = default_plant()
    plant = getattr(plant, "plant", plant)  # a PlantSimulator holds its model
    segments = scenario_segments(scenario)
    starts = [float(t) for t in getattr(scenario, "saturation_segments_s", ())]
    problems = []
    for t in starts:
        if not any(np.isclose(t, s.t_start_s) for s in segments):
            problems.append(f"saturation segment at {t:g} s: no segment starts there")
    if starts and np.isclose(max(starts), segments[-1].t_start_s):
        problems.append(f"saturation segment at {max(starts):g} s is the last segment: the rule "
                        "asks for a segment after it that is held with margin")
    results = []
    for seg, reach in zip(segments, reachability(plant, segments), strict=True):
        sat = any(np.isclose(t, seg.t_start_s) for t in starts)
        results.append(check_segment(plant, seg, sat, rule, reach=reach))
    return MarginReport(scenario_name=scenario.name, rule=rule, segments=results,
                        problems=problems)
