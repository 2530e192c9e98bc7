"""Analyses of the plant: steady-state maps, relative gains, time constants, reachability.

Small helpers on top of :mod:`refrig.plant.model` that the chapter "The plant" (and anyone studying
the re-creation) uses:

* :func:`relative_gain_array` and :func:`time_constants_s`: closed forms on a gain matrix and on
  poles;
* :func:`energy_balance_error`: how well cooling + compressor power = heat rejected closes;
* :func:`steady_state_grid`: the outputs over a grid of inputs, solved with continuation (each
  point starts Newton's method from a solved neighbour), blank where no valid steady state exists;
* :func:`settling_check`: has an open-loop response settled, and on which value;
* :func:`valve_for_superheat`: the valve opening that holds a superheat at a given speed;
* :func:`scenario_segments` and :func:`reachability`: the references and disturbances of each
  segment of a scenario, and the steady-state inputs that would hold them (if any).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from refrig.errors import ValidRegionError
from refrig.plant.model import Plant, SteadyState
from refrig.plant.responses import inputs_for_outputs
from refrig.plant.signals import D0, U0, U_MAX, U_MIN

__all__ = [
    "Reachability",
    "Segment",
    "SteadyStateGrid",
    "energy_balance_error",
    "reachability",
    "relative_gain_array",
    "saturated_steady_state",
    "scenario_segments",
    "settling_check",
    "steady_state_grid",
    "time_constants_s",
    "valve_for_superheat",
]

# --- closed forms ------------------------------------------------------------------------------


def relative_gain_array(G) -> np.ndarray:
    """Bristol's relative gain array ``G * inv(G).T`` (element-wise product).

    Parameters
    ----------
    G : array (n, n)
        Steady-state gain matrix, outputs by inputs.

    Returns
    -------
    numpy.ndarray (n, n)
        Relative gains; every row and every column sums to 1.

    Raises
    ------
    ValueError
        If ``G`` is not square or is singular (no relative gains exist).
    """
    G = np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[0] != G.shape[1]:
        raise ValueError(f"G must be a square matrix, got shape {G.shape}")
    if not np.all(np.isfinite(G)):
        raise ValueError("G must be finite")
    # a singular G has no inverse; the condition number tells more reliably than det == 0
    if np.linalg.cond(G) > 1e12:
        raise ValueError("G is singular (condition number above 1e12): no relative gain array")
    return G * np.linalg.inv(G).T


def time_constants_s(poles) -> np.ndarray:
    """Time constants ``-1/Re(p)`` (s) of stable poles, slowest first.

    Parameters
    ----------
    poles : array of complex
        Poles in 1/s.

    Raises
    ------
    ValueError
        If a pole has a non-negative real part (no time constant).
    """
    p = np.asarray(poles, dtype=complex).ravel()
    if np.any(p.real >= 0):
        raise ValueError(f"poles with non-negative real part have no time constant: "
                         f"{p[p.real >= 0]}")
    return np.sort(-1.0 / p.real)[::-1]


def energy_balance_error(cycle: dict) -> float:
    """Relative error of the cycle's energy balance, ``(Q_evap + W_comp - Q_cond) / Q_cond``.

    Parameters
    ----------
    cycle : dict
        Cycle variables (:meth:`refrig.plant.model.Plant.cycle_variables`) with ``Q_evap_W``,
        ``W_comp_W`` and ``Q_cond_W``.
    """
    return (cycle["Q_evap_W"] + cycle["W_comp_W"] - cycle["Q_cond_W"]) / cycle["Q_cond_W"]


# --- steady-state maps -------------------------------------------------------------------------


@dataclass
class SteadyStateGrid:
    """Steady states over a grid of inputs.

    ``y[i, j, :]`` are the outputs (Tsec_evap_out °C, TSH K) at ``Av_pct[i]``, ``N_Hz[j]``, NaN
    where no valid steady state was found; ``errors`` maps such points ``(i, j)`` to the reason.
    ``cycle[i][j]`` holds the cycle variables of solved points (None elsewhere).
    """

    Av_pct: np.ndarray
    N_Hz: np.ndarray
    y: np.ndarray
    cycle: list
    errors: dict = field(default_factory=dict)

    @property
    def n_missing(self) -> int:
        """Number of grid points without a valid steady state."""
        return int(np.isnan(self.y[:, :, 0]).sum())

    def output(self, k: int) -> np.ndarray:
        """Output ``k`` (0: Tsec_evap_out °C, 1: TSH K) over the grid, shape (n_Av, n_N)."""
        return self.y[:, :, k]


def steady_state_grid(plant: Plant, av_pct, n_hz, d=D0) -> SteadyStateGrid:
    """Steady states over the grid ``av_pct`` x ``n_hz`` by continuation.

    The grid point nearest the nominal inputs is solved first, from the nominal steady state;
    the others are visited breadth-first, each starting Newton's method from the states of its
    already solved grid neighbours in turn. A solve that converged to a state outside the valid
    region (a zone vanishes, a property fit is left) is not retried, since another start finds
    the same state; one that did not converge is retried from the next neighbour. Points where
    every start fails are left blank (NaN) with the plant's reason. (A failed solve costs about
    a second: the plant falls back to simulating towards the steady state.)

    Parameters
    ----------
    plant : Plant
    av_pct, n_hz : array
        Grid values of the valve opening (%) and compressor speed (Hz), inside the input box.
    d : array (4,)
        Disturbances held over the whole grid.

    Returns
    -------
    SteadyStateGrid
    """
    av = np.asarray(av_pct, dtype=float).ravel()
    nn = np.asarray(n_hz, dtype=float).ravel()
    for name, v, j in (("av_pct", av, 0), ("n_hz", nn, 1)):
        if v.size == 0 or not np.all(np.isfinite(v)) or v.min() < U_MIN[j] or v.max() > U_MAX[j]:
            raise ValueError(f"{name} must be finite values in [{U_MIN[j]}, {U_MAX[j]}]")
    d = np.asarray(d, dtype=float)
    y = np.full((av.size, nn.size, 2), np.nan)
    cycle = [[None] * nn.size for _ in av]
    states: dict[tuple[int, int], np.ndarray] = {}
    errors: dict[tuple[int, int], str] = {}

    # relative distance, so that % and Hz weigh alike
    span = U_MAX - U_MIN
    dist = ((av[:, None] - U0[0]) / span[0]) ** 2 + ((nn[None, :] - U0[1]) / span[1]) ** 2
    start = tuple(int(k) for k in np.unravel_index(np.argmin(dist), dist.shape))
    nominal_x = plant.steady_state(U0, d).x

    queue = deque([start])
    seen = {start}
    while queue:
        i, j = queue.popleft()
        neighbours = [(i + a, j + b) for a, b in ((-1, 0), (1, 0), (0, -1), (0, 1))
                      if 0 <= i + a < av.size and 0 <= j + b < nn.size]
        starts = [states[p] for p in neighbours if p in states] or [nominal_x]
        for x0 in starts:
            try:
                ss = plant.steady_state(np.array([av[i], nn[j]]), d, x0=x0)
            except ValidRegionError as err:
                errors[(i, j)] = str(err)
                if not _did_not_converge(str(err)):
                    break
                continue
            states[(i, j)] = ss.x
            y[i, j] = ss.y
            cycle[i][j] = ss.cycle
            errors.pop((i, j), None)
            break
        for p in neighbours:
            if p not in seen:
                seen.add(p)
                queue.append(p)
    return SteadyStateGrid(Av_pct=av, N_Hz=nn, y=y, cycle=cycle, errors=errors)


def _did_not_converge(message: str) -> bool:
    # the plant's messages for a solve that found no state, as opposed to one that found a state
    # outside the valid region (refrig.plant.Plant.steady_state and Plant._newton)
    return message.startswith(("no steady state found", "Newton's method"))


# --- responses ---------------------------------------------------------------------------------


def settling_check(t, y, window_s: float, rel_tol: float = 0.01, abs_tol: float = 1e-4):
    """Whether a response has settled over its last ``window_s`` seconds.

    The response has settled when, over the last window, it stays within
    ``rel_tol * |y_end - y_0| + abs_tol`` of its final value (the change itself sets the scale;
    ``abs_tol`` covers responses that barely move).

    Parameters
    ----------
    t, y : array
        Times (s, increasing) and values of the response.
    window_s : float
        Length of the final window (s).

    Returns
    -------
    (bool, float)
        Settled or not, and the largest deviation from the final value over the window.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.size < 2:
        raise ValueError("t and y must be arrays of the same length, at least 2")
    if not (window_s > 0 and window_s < t[-1] - t[0]):
        raise ValueError(f"window_s must be in (0, {t[-1] - t[0]}), got {window_s}")
    last = t >= t[-1] - window_s
    dev = float(np.max(np.abs(y[last] - y[-1])))
    return dev <= rel_tol * abs(y[-1] - y[0]) + abs_tol, dev


def valve_for_superheat(plant: Plant, n_hz: float, tsh_K: float, d=D0,
                        n_continuation: int = 10, tol_K: float = 1e-6,
                        max_iter: int = 20) -> SteadyState:
    """The steady state at compressor speed ``n_hz`` whose superheat is ``tsh_K``.

    The speed is moved from the nominal one to ``n_hz`` in ``n_continuation`` steps; at each,
    the valve opening is corrected by Newton's method on the superheat, with the slope dTSH/dAv
    from the exact linearization.

    Raises
    ------
    ValidRegionError
        If the valve opening needed leaves [10, 100] % or no steady state is found.
    """
    if not (U_MIN[1] <= n_hz <= U_MAX[1]):
        raise ValueError(f"n_hz = {n_hz} is outside [{U_MIN[1]}, {U_MAX[1]}] Hz")
    ss = plant.steady_state(U0, d)
    av = float(U0[0])
    for n in np.linspace(U0[1], n_hz, n_continuation + 1)[1:]:
        for _ in range(max_iter):
            ss = plant.steady_state(np.array([av, n]), d, x0=ss.x)
            err = ss.y[1] - tsh_K
            if abs(err) < tol_K:
                break
            slope = plant.linearize(ss).dc_gain_u()[1, 0]
            av -= err / slope
            if not (U_MIN[0] <= av <= U_MAX[0]):
                raise ValidRegionError(f"holding TSH = {tsh_K} K at N = {n:.3f} Hz needs a valve "
                                       f"opening of {av:.2f} %, outside [{U_MIN[0]}, {U_MAX[0]}] %")
        else:
            raise ValidRegionError(f"no valve opening found that holds TSH = {tsh_K} K at "
                                   f"N = {n:.3f} Hz (error {err:.3g} K)")
    return ss


# --- reachability of a scenario's references ---------------------------------------------------


@dataclass(frozen=True)
class Segment:
    """A time interval of a scenario over which references and disturbances are constant."""

    t_start_s: float
    t_end_s: float
    r: np.ndarray
    d: np.ndarray


def scenario_segments(scenario) -> list[Segment]:
    """Split a scenario into intervals of constant references and disturbances.

    Parameters
    ----------
    scenario : refrig.benchmark.scenario.Scenario

    Returns
    -------
    list of Segment
        In time order; events at the same time make one boundary.
    """
    times = sorted({0.0, *(e.t_s for e in scenario.events if e.t_s < scenario.duration_s)})
    ends = times[1:] + [scenario.duration_s]
    out = []
    for t0, t1 in zip(times, ends):
        r, d = scenario.signals_at(t0)
        out.append(Segment(t_start_s=t0, t_end_s=t1, r=r, d=d))
    return out


@dataclass
class Reachability:
    """The outcome of :func:`reachability` for one segment."""

    segment: Segment
    steady_state: SteadyState | None
    reason: str = ""

    @property
    def reachable(self) -> bool:
        """A steady state holds the references with the inputs inside the input box."""
        ss = self.steady_state
        return ss is not None and bool(np.all(ss.u >= U_MIN) and np.all(ss.u <= U_MAX))


def reachability(plant: Plant, segments, tol: float = 0.01) -> list[Reachability]:
    """For each segment, the steady state whose outputs equal the references, if one exists.

    Uses :func:`refrig.plant.responses.inputs_for_outputs` with the segment's disturbances. A segment has
    no steady state when that raises; a solution whose outputs miss the references by more than
    ``tol`` is reported as none too.
    """
    out = []
    for seg in segments:
        try:
            ss = inputs_for_outputs(plant, seg.r, seg.d)
        except ValueError as err:  # ValidRegionError included
            out.append(Reachability(seg, None, str(err)))
            continue
        miss = float(np.max(np.abs(ss.y - seg.r)))
        if miss > tol:
            out.append(Reachability(seg, None, f"outputs miss the references by {miss:.3g}"))
        else:
            out.append(Reachability(seg, ss))
    return out


def saturated_steady_state(plant, segment: Segment, n_hz: float = float(U_MAX[1])):
    """The steady state of a segment with N at ``n_hz`` and the valve holding ``r2``.

    On a segment whose references have no steady state (``r1`` colder than the plant can
    reach), a controller that keeps the superheat and runs the compressor flat out ends here:
    its ``y[0]`` is the closest ``Tsec_evap_out`` to ``r1`` with TSH at ``r2``, since the
    cooling capacity at a given superheat grows with N (the plant chapter).

    Returns
    -------
    refrig.plant.model.SteadyState or None
        None if no valve opening in the box holds ``r2`` at that speed.
    """
    try:
        return valve_for_superheat(plant, n_hz, float(segment.r[1]), segment.d)
    except ValidRegionError:
        return None
