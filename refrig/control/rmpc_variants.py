"""The paper's RMPC with the conditional integrals of :mod:`refrig.control.integrals`.

Everything but the conditional integral is the paper's controller (:class:`refrig.control.rmpc.RMPC`:
the identified model, the Luenberger observer, the QP, the bounds, Ts). Two registered variants:

``rmpc-sci`` (settled conditional integral)
    Sums an error sample when it is below ``e_th`` (the paper's condition), or below a threshold
    raised to 1.5 times a settled error: one whose range over the last ``settle_window``
    samples is below ``settle_tol`` while no input was at a bound (see
    :mod:`refrig.control.integrals`). Defaults: a window of 15 samples (15 s, one and a half
    prediction horizons) and a tolerance of two fifths of the paper's threshold (0.02 °C,
    0.12 K), the one of four candidates (windows of 15, 30 and 60 s with the tolerance
    e_th / 5, and 15 s with 2 e_th / 5; :data:`refrig.report.beyond.SCI_CANDIDATES`) with the
    lowest median J against C2 on pid2018 and the twelve training scenarios of
    ``data/generated/scenarios/training/`` (:func:`refrig.report.beyond.choose_sci_candidate`;
    stored in ``data/results/beyond/beyond_sci_candidates.csv`` by ``refrig data beyond
    --sci-candidates``). The validation scenarios were not looked at. ``settle_tol = 0`` is
    the paper's law.
``rmpc-sci-kalman`` (settled conditional integral, designed for noise)
    ``rmpc-sci`` with the steady-state Kalman filter of :mod:`refrig.control.kalman` for the
    sensor classes' σ as its estimator; its condition reads a filtered error when
    ``ci_filter_s > 0``. Its defaults are ``rmpc-sci``'s otherwise; its process noise and
    filter are searched with the rest (:data:`~refrig.control.options.RMPC_SCI_KALMAN_OPTIONS`).
``rmpc-sci-adaptive`` (settled conditional integral, a filter that adapts to the noise)
    ``rmpc-sci-kalman`` whose Kalman filter is redesigned for the noise σ it measures
    (:class:`refrig.control.kalman.AdaptiveKalmanFilter`, ``ofmpc-adaptive``'s rule); the
    filter's floor is searched with the rest
    (:data:`~refrig.control.options.RMPC_SCI_ADAPTIVE_OPTIONS`).
``rmpc-fci`` (fractional conditional integral)
    The paper's condition with the Grünwald-Letnikov sum of order ``alpha`` (default 0.5, the
    middle of the range; the chapter "Beyond the paper" sweeps it) over the whole run
    (``memory=None``). ``alpha = 1`` is the paper's law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from refrig.control.integrals import GeneralizedConditionalIntegral
from refrig.control.options import (
    RMPC_FCI_OPTIONS,
    RMPC_SCI_ADAPTIVE_OPTIONS,
    RMPC_SCI_KALMAN_OPTIONS,
    RMPC_SCI_OPTIONS,
    SCI_TOL_RATIO,
)
from refrig.control.rmpc import RMPC

__all__ = ["RMPCGeneralizedCI", "make_rmpc_fci", "make_rmpc_sci", "make_rmpc_sci_adaptive",
           "make_rmpc_sci_kalman"]


@dataclass
class RMPCGeneralizedCI(RMPC):
    """:class:`~refrig.control.rmpc.RMPC` with a :class:`~refrig.control.integrals.GeneralizedConditionalIntegral`.

    Parameters
    ----------
    settle_window : int
        Samples over which the error must have settled (``>= 2``).
    settle_tol : tuple
        Largest range of a settled error per output (°C, K); 0 switches the condition off.
    alpha : float
        Order of the Grünwald-Letnikov sum, in (0, 1].
    memory : int or None
        Samples in the Grünwald-Letnikov sum; None: the whole run.
    **rmpc_parameters
        As :class:`~refrig.control.rmpc.RMPC` (``K_I``, ``e_th``, weights, horizon, ...).
    """

    settle_window: int = RMPC_SCI_OPTIONS["settle_window"].default
    settle_tol: tuple = (0.0, 0.0)
    alpha: float = 1.0
    memory: int | None = None
    name: str = "rmpc-gci"

    def __post_init__(self):
        super().__post_init__()
        self.ci = GeneralizedConditionalIntegral(
            K_I=self.K_I, e_th=self.e_th, settle_window=self.settle_window,
            settle_tol=self.settle_tol, alpha=self.alpha, memory=self.memory,
            filter_s=self.ci_filter_s, Ts_s=self.Ts_s,
        )

    def step(self, t_s: float, y, r) -> np.ndarray:
        """The paper's step, then the applied input is noted for the anti-windup clause."""
        u = super().step(t_s, y, r)
        self.ci.note_input(u, self.u_min, self.u_max)
        return u


def make_rmpc_sci(**kwargs) -> RMPCGeneralizedCI:
    """``rmpc-sci``: settled condition on (window 15 samples, tolerance
    :data:`~refrig.control.options.SCI_TOL_RATIO` e_th = 2 e_th / 5), alpha 1."""
    e_th = np.asarray(kwargs.get("e_th", RMPC.e_th), dtype=float)
    kwargs.setdefault("settle_tol", tuple(SCI_TOL_RATIO * e_th))
    kwargs.setdefault("name", "rmpc-sci")
    return RMPCGeneralizedCI(**kwargs)


def make_rmpc_sci_kalman(**kwargs) -> RMPCGeneralizedCI:
    """``rmpc-sci-kalman``: ``rmpc-sci`` (:func:`make_rmpc_sci`) whose estimator is the
    steady-state Kalman filter unless ``estimator`` says otherwise."""
    kwargs.setdefault("estimator", RMPC_SCI_KALMAN_OPTIONS["estimator"].default)
    kwargs.setdefault("name", "rmpc-sci-kalman")
    return make_rmpc_sci(**kwargs)


def make_rmpc_sci_adaptive(**kwargs) -> RMPCGeneralizedCI:
    """``rmpc-sci-adaptive``: ``rmpc-sci-kalman`` (:func:`make_rmpc_sci_kalman`) whose Kalman
    filter adapts to the noise it measures (a one-minute window unless
    ``kalman_noise_window`` says otherwise)."""
    kwargs.setdefault("kalman_noise_window",
                      RMPC_SCI_ADAPTIVE_OPTIONS["kalman_noise_window"].default)
    kwargs.setdefault("name", "rmpc-sci-adaptive")
    return make_rmpc_sci_kalman(**kwargs)


def make_rmpc_fci(**kwargs) -> RMPCGeneralizedCI:
    """``rmpc-fci``: the paper's condition, Grünwald-Letnikov sum of order 0.5, full memory."""
    kwargs.setdefault("alpha", RMPC_FCI_OPTIONS["alpha"].default)
    kwargs.setdefault("name", "rmpc-fci")
    return RMPCGeneralizedCI(**kwargs)
