"""The bound: an estimate of the best J this plant allows on a scenario.

J (:mod:`refrig.benchmark.indices`) weighs each index of a controller by the reference
controller's (C2's) on the same scenario. No controller of the study minimizes it: the MPCs
minimize the paper's quadratic cost over 10 s and see only the two outputs. ``bound``
(:class:`BoundMPC`) is :class:`refrig.control.nmpc.NonlinearMPC` given everything a controller
could know, so that its J estimates what is achievable here and every other J can be read
against it:

* the plant's own equations and the measured disturbances (as ``nmpc``), and a *preview*: the
  scenario's references and disturbances over the horizon, from the schedule;
* a horizon of 30 s (``nmpc``: 10), a fifth of the ITAE windows' 150 s;
* a cost matched to J (:func:`j_matched_weights`). J's numerator is
  ``Σ_i w_IAE IAE_i/IAE_i^ref + Σ_c w_ITAE ITAE_c/ITAE_c^ref + Σ_j w_IAVU IAVU_j/IAVU_j^ref``,
  sums of absolute values. A quadratic cost stands for each ``|x|`` by its tangent parabola
  ``x²/(2x̄) + x̄/2`` at a typical magnitude ``x̄``, so each sample's error weighs
  ``Ts w_IAE / (2 ē_i IAE_i^ref)``, plus ``Ts w_ITAE (t - t_c) / (2 ē_c ITAE_c^ref)`` inside an
  ITAE window, and each move ``w_IAVU / (2 δ̄_j IAVU_j^ref)``.
* the typical magnitudes by *passes* (iteratively reweighted least squares over whole runs):
  the first pass takes them from the reference controller's run, every later one from the
  previous pass's own run on the nominal plant (``ē_i = IAE_i / T``, ``ē_c`` the window's mean
  error, ``δ̄_j = IAVU_j / n``), so that the parabolas touch the absolute values where the bound
  itself operates. :meth:`BoundMPC.reset` makes these passes (it simulates the scenario on the
  nominal plant it knows), and the run is the last pass. Two passes are the default: on
  ``pid2018`` J was 0.222 after one, 0.218 after two and 0.216 after three.

It is an estimate, not a proof: one real-time iteration per sample, a finite horizon and a
smooth stand-in for J leave some J on the table, and nothing guarantees that a cleverer
controller cannot go lower. It is meaningful clean, on the nominal plant; under noise or on a
plant variant it is not a bound of anything.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from refrig.benchmark.indices import WEIGHTS, in_window, raw_indices
from refrig.benchmark.runner import run_closed_loop
from refrig.control.nmpc import NonlinearMPC

__all__ = ["BOUND_FLOOR", "BoundMPC", "j_matched_weights", "make_bound", "typical_magnitudes"]

#: Smallest typical magnitude of an error (°C, K) or a move (%, Hz) a pass may take: a pass
#: whose error is near 0 on an index would otherwise give that index an unbounded weight.
#: A thousandth of a kelvin is a tenth of the smallest reference step's settled error that J can
#: still tell apart from zero at the indices' four digits.
BOUND_FLOOR = 1e-3


def typical_magnitudes(indices: dict, scenario) -> dict:
    """The magnitudes at which J's absolute values are approximated, from a run's raw indices
    (:func:`refrig.benchmark.indices.raw_indices`): the mean absolute error of each output over
    the run's samples, the mean absolute error of each ITAE window (its ITAE over ``Σ (t_k - t_c) Ts``),
    the mean absolute move of each input per sample; each at least :data:`BOUND_FLOOR`."""
    n = scenario.n_steps
    Ts = scenario.Ts_s
    T = (n + 1) * Ts  # the IAE sums n + 1 samples
    window_ts = np.arange(0.0, scenario.ritae_window_s + Ts / 2, Ts)
    moment = float(np.sum(window_ts) * Ts)  # Σ (t_k - t_c) Ts over a whole window
    out = {f"IAE{i}": indices[f"IAE{i}"] / T for i in (1, 2)}
    for key in scenario.ritae_keys():
        out[key] = indices[key] / moment
    for j in (1, 2):
        out[f"IAVU{j}"] = indices[f"IAVU{j}"] / n
    return {k: max(v, BOUND_FLOOR) for k, v in out.items()}


def j_matched_weights(reference: dict, typical: dict, scenario) -> tuple[np.ndarray, np.ndarray]:
    """The quadratic cost that stands for J's numerator on ``scenario``.

    Parameters
    ----------
    reference : dict
        The reference controller's raw indices on the scenario (J's denominators).
    typical : dict
        The magnitudes of :func:`typical_magnitudes`, same keys.
    scenario : Scenario

    Returns
    -------
    q : numpy.ndarray
        Shape (n + 1, 2). Weight of each output's squared error at every sample (per °C² and
        K²).
    rho : numpy.ndarray
        Shape (2,). Weight of each input's squared move (per %² and Hz²).
    """
    t = scenario.t
    Ts = scenario.Ts_s
    q = np.zeros((len(t), 2))
    for i in (1, 2):
        q[:, i - 1] = Ts * WEIGHTS["RIAE"] / (2 * typical[f"IAE{i}"] * reference[f"IAE{i}"])
    for key, w in zip(scenario.ritae_keys(), scenario.ritae, strict=True):
        inside = in_window(t, w.t_c_s, scenario.ritae_window_s)
        q[inside, w.output - 1] += (Ts * WEIGHTS["RITAE"] * (t[inside] - w.t_c_s)
                                    / (2 * typical[key] * reference[key]))
    rho = np.array([WEIGHTS["RIAVU"] / (2 * typical[f"IAVU{j}"] * reference[f"IAVU{j}"])
                    for j in (1, 2)])
    return q, rho


@dataclass
class BoundMPC(NonlinearMPC):
    """``bound``: nmpc with preview, a 30-s horizon and a cost matched to J (module docstring).

    Its other parameters are :class:`refrig.control.nmpc.NonlinearMPC`'s (``W_y`` unused).

    Parameters
    ----------
    N_p_s : float
        Horizon, s.
    passes : int
        Runs that fix the cost's typical magnitudes (the first from the reference controller's
        run, each next from the previous one's); the last is the run itself.
    reference : str
        The controller J is relative to (a registered name).
    preview : bool
        Read the references and disturbances over the horizon from the schedule; False: the
        measured ones held, as ``nmpc`` (the cost's weights still follow the schedule's ITAE
        windows).
    weights : tuple, optional
        ``(q, rho)`` of :func:`j_matched_weights` for the scenario, to skip the passes (what a
        pass hands to the next).
    """

    N_p_s: float = 30.0
    passes: int = 2
    reference: str = "c2"
    preview: bool = True
    weights: tuple | None = None
    name: str = "bound"

    def __post_init__(self):
        if not (isinstance(self.passes, (int, np.integer)) and 1 <= self.passes <= 10):
            raise ValueError(f"passes must be an integer in [1, 10], got {self.passes!r}")
        super().__post_init__()
        N = self.N
        # the moves' rows: u_j - u_{j-1} for j = 0..N-1, u_{-1} the last applied input
        self._D = np.eye(2 * N) - np.eye(2 * N, k=-2)

    def reset(self, y0, u0, scenario=None) -> None:
        """Start as nmpc does, after the passes that fix the cost (unless ``weights`` is
        given): simulations of the scenario on the nominal plant, seconds each."""
        super().reset(y0, u0, scenario)
        self._refs = np.asarray(scenario.references(), dtype=float)
        q, rho = self.weights if self.weights is not None else self._passes(scenario)
        q = np.asarray(q, dtype=float)
        if q.shape != (scenario.n_steps + 1, 2) or np.shape(rho) != (2,):
            raise ValueError(f"weights must be q of shape ({scenario.n_steps + 1}, 2) and rho "
                             f"of shape (2,), got {q.shape} and {np.shape(rho)}")
        # the nodes' weights past the end of the schedule: the last sample's
        self._sqrt_q = np.sqrt(np.vstack([q, np.repeat(q[-1:], self.N, axis=0)]))
        self._sqrt_rho = np.tile(np.sqrt(np.asarray(rho, dtype=float)), self.N)

    def _passes(self, scenario) -> tuple[np.ndarray, np.ndarray]:
        from refrig.benchmark.registry import make_controller  # the registry names this module

        reference = raw_indices(run_closed_loop(make_controller(self.reference), scenario).data,
                                scenario)
        weights = j_matched_weights(reference, typical_magnitudes(reference, scenario),
                                    scenario)
        for _ in range(self.passes - 1):
            inner = replace(self, passes=1, weights=weights, plant=self.plant)
            own = raw_indices(run_closed_loop(inner, scenario).data, scenario)
            weights = j_matched_weights(reference, typical_magnitudes(own, scenario), scenario)
        return weights

    def _horizon(self, k: int, d, r) -> tuple[np.ndarray, np.ndarray]:
        """The schedule's disturbances over the intervals and references at the nodes (the
        last sample's past the end), the estimated output biases taken off as in ``nmpc``."""
        if not self.preview:
            return d, r
        last = len(self._refs) - 1
        idx = np.minimum(np.arange(k, k + self.N), last)
        bias = self._refs[min(k, last)] - r  # r is the measured reference less the biases
        return self._disturbances[idx], self._refs[np.minimum(idx + 1, last)] - bias

    def _node_scale(self) -> np.ndarray:
        s = self._sqrt_q[self._k + 1:self._k + 1 + self.N]
        out = np.zeros((self.N, 2, 2))
        out[:, 0, 0], out[:, 1, 1] = s[:, 0], s[:, 1]
        return out

    def _extra_rows(self, A_ls, b_ls) -> tuple[np.ndarray, np.ndarray]:
        Ubar = self._Ubar.ravel(order="F")
        before = np.zeros(2 * self.N)
        before[:2] = self._u_prev
        A_du = self._sqrt_rho[:, None] * self._D
        b_du = -self._sqrt_rho * (self._D @ Ubar - before)
        return np.vstack([A_ls, A_du]), np.concatenate([b_ls, b_du])


def make_bound(**kwargs) -> BoundMPC:
    """Factory for the controller registry (``make_controller('bound', ...)``)."""
    return BoundMPC(**kwargs)
