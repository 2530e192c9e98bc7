"""The paper's conditional integral compensator on the MPC's reference.

The paper (its equation for ``r_MPC``) modifies the reference given to the optimal control
problem::

    r_MPC(k+1) = r_d(k+1) + K_I Σ_i (r_d(i+1) - y(i)),

where the sum runs over the samples ``i`` up to the current one whose error
``r_d(i+1) - y(i)`` is below the threshold ``e_th``, output by output, so that the large errors
of transients are left out and only the steady-state error is integrated. The paper says
"less than some threshold"; this module reads it as the magnitude: a sample counts for output
``j`` when ``|r_d,j(i+1) - y_j(i)| < e_th,j`` (strict), an error of either sign. ``K_I`` is
diagonal, one gain per output. The defaults are the paper's ``K_I`` and ``e_th`` (°C and K for
the benchmark's outputs), from :data:`refrig.published.PAPER_CONTROLLER`.

**A condition that reads a filtered error** (``filter_s``, not the paper's). The condition
compares one sample of a measured error with ``e_th``. Under the sensors' noise (σ per sample)
that comparison is a coin toss while the true error is within a few σ of ``e_th``: with the
sensor level, σ = 0.05 °C on Tsec_evap_out equals the paper's ``e_th,1`` = 0.05 °C, so a sample
of a settled output counts or not at random, and the condition chatters. With ``filter_s = τ >
0`` the condition reads ``e_f(k) = r_d(k+1) - y_f(k)``, where ``y_f`` is the measured output
through the first-order low-pass of time constant τ, sampled exactly with ``y(t_k)`` held over
the interval that ends at ``t_k``::

    y_f(k) = a y_f(k-1) + (1 - a) y(k),   a = exp(-Ts / τ),   y_f(0) = y(0),

whose noise has the standard deviation ``σ sqrt((1 - a) / (1 + a))`` (about ``σ sqrt(Ts/(2τ))``
for τ >> Ts). Only the output is filtered, not the reference: the reference is exact, so a step
of the reference still leaves the sum at once; a step of the output (a load) reaches ``e_f``
with the lag τ, and a jump of the error from 0 to ``e0 > e_th`` is still counted for
``τ ln(e0 / (e0 - e_th))`` (the time ``e0 (1 - exp(-t/τ))`` takes to reach ``e_th``). ``filter_s =
0`` is the paper's law exactly (the default).

What is summed stays the raw error ``r_d(k+1) - y(k)``: the sum is itself a low-pass, whose
noise grows as σ sqrt(n) against n times an offset, and in steady state a low-pass of unit gain
would sum the same thing; summing the filtered error would only add the filter's lag inside the
integral's loop.
"""

from __future__ import annotations

import numpy as np

from refrig.control._common import all_finite
from refrig.published import PAPER_CONTROLLER

__all__ = ["ConditionalIntegral"]


class ConditionalIntegral:
    """Per-output conditional sum of tracking errors, added to the reference.

    Parameters
    ----------
    K_I : array_like
        The diagonal of the integral gain (one entry per output), dimensionless.
    e_th : array_like
        Error thresholds (one per output, in the output's unit), ``>= 0``; a sample is summed
        for an output when its error magnitude is strictly below the threshold (``inf``: always).
    filter_s : float
        Time constant τ (s, ``>= 0``) of the low-pass on the measured output in the error that
        decides the condition (see the module docstring); 0, the paper's law.
    Ts_s : float
        Sampling period, s (used only when ``filter_s > 0``).

    Attributes
    ----------
    error_sum : ndarray
        The conditional sum ``Σ_i (r_d(i+1) - y(i))`` so far.
    last_included : ndarray of bool
        Which outputs the last update summed.
    last_condition_error : ndarray
        The error the last condition read (the raw error when ``filter_s = 0``).
    """

    def __init__(self, K_I=PAPER_CONTROLLER.K_I, e_th=PAPER_CONTROLLER.e_th,
                 filter_s: float = 0.0, Ts_s: float = 1.0):
        K_I = np.asarray(K_I, dtype=float)
        if K_I.ndim == 2:
            if not np.allclose(K_I, np.diag(np.diag(K_I))):
                raise ValueError(f"K_I must be diagonal (the paper's form), got {K_I.tolist()}")
            K_I = np.diag(K_I).copy()
        e_th = np.asarray(e_th, dtype=float).ravel()
        if K_I.ndim != 1 or K_I.shape != e_th.shape:
            raise ValueError(
                f"K_I and e_th need one entry per output, got {K_I.shape} and {e_th.shape}"
            )
        if not np.all(np.isfinite(K_I)):
            raise ValueError(f"K_I must be finite, got {K_I}")
        if np.any(np.isnan(e_th)) or np.any(e_th < 0):
            raise ValueError(f"e_th must be >= 0 (inf allowed), got {e_th}")
        if not (np.isfinite(filter_s) and filter_s >= 0):
            raise ValueError(f"filter_s = {filter_s!r}: expected a finite time constant >= 0 s")
        if not (np.isfinite(Ts_s) and Ts_s > 0):
            raise ValueError(f"Ts_s = {Ts_s!r}: expected a positive number of seconds")
        self.K_I = K_I
        self.e_th = e_th
        self.filter_s = float(filter_s)
        self.Ts_s = float(Ts_s)
        #: pole of the sampled low-pass (unused when filter_s = 0)
        self._a = float(np.exp(-self.Ts_s / self.filter_s)) if self.filter_s > 0 else 0.0
        ConditionalIntegral.reset(self)

    @property
    def n_outputs(self) -> int:
        return self.K_I.size

    def reset(self) -> None:
        """Empty the sum."""
        self.error_sum = np.zeros_like(self.K_I)
        self.last_included = np.zeros(self.K_I.shape, dtype=bool)
        self.last_condition_error = np.zeros_like(self.K_I)
        self._y_f = None

    def update(self, r_d_next, y) -> np.ndarray:
        """Add the current sample (if below threshold) and return ``r_MPC(k+1)``.

        Parameters
        ----------
        r_d_next : array_like
            The desired reference ``r_d(k+1)``.
        y : array_like
            The measured output ``y(k)``.

        Returns
        -------
        ndarray
            ``r_d(k+1) + K_I Σ_i (r_d(i+1) - y(i))`` over the summed samples, this one included.
        """
        r, e, e_c = self._errors(r_d_next, y)
        self.last_included = np.abs(e_c) < self.e_th
        self.error_sum = self.error_sum + np.where(self.last_included, e, 0.0)
        return r + self.K_I * self.error_sum

    def _errors(self, r_d_next, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(r_d(k+1), r_d(k+1) - y(k), r_d(k+1) - y_f(k))`` as arrays, after checking shapes
        and finiteness: the reference, the error summed and the error the condition reads (the
        same array as the second when ``filter_s = 0``)."""
        r = np.asarray(r_d_next, dtype=float).ravel()
        y = np.asarray(y, dtype=float).ravel()
        n = self.K_I.size
        if r.shape != (n,) or y.shape != (n,):
            raise ValueError(
                f"r_d_next and y need {n} entries, got shapes {r.shape} and {y.shape}"
            )
        e = r - y
        # r - y is finite only if both are (inf - x is inf, inf - inf and nan - x are nan); a
        # difference that overflows is refused too
        if not all_finite(e):
            raise ValueError(f"r_d_next and y must be finite, got {r} and {y}")
        if self.filter_s == 0:
            e_c = e
        else:
            self._y_f = y.copy() if self._y_f is None else self._a * self._y_f + (1 - self._a) * y
            e_c = r - self._y_f
        self.last_condition_error = e_c  # a new array at every update, never changed after
        return r, e, e_c
