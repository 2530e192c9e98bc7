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
"""

from __future__ import annotations

import numpy as np

from refrig.published import PAPER_CONTROLLER


class ConditionalIntegral:
    """Per-output conditional sum of tracking errors, added to the reference.

    Parameters
    ----------
    K_I : array_like
        The diagonal of the integral gain (one entry per output), dimensionless.
    e_th : array_like
        Error thresholds (one per output, in the output's unit), ``>= 0``; a sample is summed
        for an output when its error magnitude is strictly below the threshold (``inf``: always).

    Attributes
    ----------
    error_sum : ndarray
        The conditional sum ``Σ_i (r_d(i+1) - y(i))`` so far.
    last_included : ndarray of bool
        Which outputs the last update summed.
    """

    def __init__(self, K_I=PAPER_CONTROLLER.K_I, e_th=PAPER_CONTROLLER.e_th):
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
        self.K_I = K_I
        self.e_th = e_th
        self.error_sum = np.zeros_like(K_I)
        self.last_included = np.zeros(K_I.shape, dtype=bool)

    @property
    def n_outputs(self) -> int:
        return self.K_I.size

    def reset(self) -> None:
        """Empty the sum."""
        self.error_sum = np.zeros_like(self.K_I)
        self.last_included = np.zeros(self.K_I.shape, dtype=bool)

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
        r, e = self._error(r_d_next, y)
        self.last_included = np.abs(e) < self.e_th
        self.error_sum = self.error_sum + np.where(self.last_included, e, 0.0)
        return r + self.K_I * self.error_sum

    def _error(self, r_d_next, y) -> tuple[np.ndarray, np.ndarray]:
        """``(r_d(k+1), r_d(k+1) - y(k))`` as arrays, after checking shapes and finiteness."""
        r = np.asarray(r_d_next, dtype=float).ravel()
        y = np.asarray(y, dtype=float).ravel()
        n = self.n_outputs
        if r.shape != (n,) or y.shape != (n,):
            raise ValueError(
                f"r_d_next and y need {n} entries, got shapes {r.shape} and {y.shape}"
            )
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(y))):
            raise ValueError(f"r_d_next and y must be finite, got {r} and {y}")
        return r, r - y
