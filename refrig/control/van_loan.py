"""Van Loan's formula: a matrix exponential and the integral of a quadratic form along it.

:func:`van_loan_gramian` gives ``exp(F h)`` and ``integral_0^h exp(F' s) W exp(F s) ds``, the
two matrices of one interval of the exact condensing (:func:`refrig.control.ocp.condense`), for
any interval length: beyond :data:`VAN_LOAN_MAX_RHO_H` the interval is halved and the results
doubled back.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["VAN_LOAN_MAX_RHO_H", "van_loan_gramian"]

#: Largest ``ρ(F) h`` (spectral radius times interval) that :func:`van_loan_gramian` takes in
#: one matrix exponential. The integral comes out of a cancellation between ``exp(-F' h)``,
#: which grows like ``e^(ρ h)``, and ``exp(F h)``: its relative error is about
#: ``eps e^(2 ρ h)``, 3e-13 at ``ρ h = 4`` (measured on the identified model: 1e-14 at 2.8,
#: 2e-12 at 6.9, 1e-7 at 14, and no correct digit from 28 on). Longer intervals are halved
#: until they are below it and the results doubled back.
VAN_LOAN_MAX_RHO_H = 4.0


def van_loan_gramian(F: np.ndarray, W: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``exp(F h)`` and ``integral_0^h exp(F' s) W exp(F s) ds`` (Van Loan, 1978).

    Both come from one matrix exponential of ``[[-F', W], [0, F]] h``: its lower-right block
    is ``exp(F h)`` and, with ``E12`` the upper-right block, the integral is
    ``exp(F h)' E12``. When ``ρ(F) h`` exceeds :data:`VAN_LOAN_MAX_RHO_H` that is done on
    ``h / 2^k`` and doubled ``k`` times (``G(2h) = G(h) + Phi(h)' G(h) Phi(h)``,
    ``Phi(2h) = Phi(h)^2``): sums of positive semidefinite terms, accurate for any ``h``.
    """
    F = np.asarray(F, dtype=float)
    rho_h = float(np.max(np.abs(np.linalg.eigvals(F)), initial=0.0)) * h
    k = 0 if not rho_h > VAN_LOAN_MAX_RHO_H else int(np.ceil(np.log2(rho_h /
                                                                       VAN_LOAN_MAX_RHO_H)))
    Phi, G = _van_loan_once(F, W, h / 2 ** k)
    for _ in range(k):
        G = G + Phi.T @ G @ Phi
        Phi = Phi @ Phi
    return Phi, (G + G.T) / 2 if k else G


def _van_loan_once(F: np.ndarray, W: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n = F.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -F.T
    big[:n, n:] = W
    big[n:, n:] = F
    E = sla.expm(big * h)
    Phi = E[n:, n:]
    G = Phi.T @ E[:n, n:]
    return Phi, (G + G.T) / 2
