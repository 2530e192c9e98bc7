"""First-order-plus-dead-time (FOPDT) models and their least-squares fit to step responses.

``G(s) = K exp(-theta s) / (tau s + 1)``: gain ``K`` (output unit per input unit), time constant
``tau`` (s), delay ``theta`` (s). The response at time ``t`` to a step ``du`` applied at ``t0`` is
``K du (1 - exp(-(t - t0 - theta) / tau))`` for ``t > t0 + theta`` and 0 before. A sampled step
test (inputs held between samples) sees exactly this at the sample times, so the fit below is
exact on data from a true FOPDT system, whatever the sampling period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = ["FOPDT", "FOPDTFit", "fit_fopdt"]


@dataclass(frozen=True)
class FOPDT:
    """``K exp(-theta s) / (tau s + 1)``.

    Parameters
    ----------
    K : float
        Steady-state gain (output unit per input unit).
    tau_s : float
        Time constant, s (> 0).
    theta_s : float
        Delay, s (>= 0).
    """

    K: float
    tau_s: float
    theta_s: float

    def __post_init__(self):
        if not (np.isfinite(self.K) and self.tau_s > 0 and self.theta_s >= 0):
            raise ValueError(
                f"FOPDT needs a finite K, tau_s > 0 and theta_s >= 0; got K={self.K}, "
                f"tau_s={self.tau_s}, theta_s={self.theta_s}"
            )

    def step_response(self, t_s: np.ndarray, du: float = 1.0, t0_s: float = 0.0) -> np.ndarray:
        """Output deviation at times ``t_s`` after a step ``du`` at ``t0_s``."""
        lag = np.asarray(t_s, dtype=float) - t0_s - self.theta_s
        return self.K * du * np.where(lag > 0, -np.expm1(-np.maximum(lag, 0) / self.tau_s), 0.0)

    def to_dict(self) -> dict:
        return {"K": self.K, "tau_s": self.tau_s, "theta_s": self.theta_s}


@dataclass(frozen=True)
class FOPDTFit:
    """A fitted FOPDT model and how well it fits.

    Attributes
    ----------
    model : FOPDT
        The fitted model.
    rmse : float
        Root-mean-square residual, output unit.
    r2 : float
        Coefficient of determination of the fit on the response (1 is perfect).
    """

    model: FOPDT
    rmse: float
    r2: float


def _initial_guess(t: np.ndarray, dy: np.ndarray, du: float) -> tuple[float, float, float]:
    # Smith's two-point method (28.3 % and 63.2 % of the final change) as a starting point.
    final = dy[-max(1, len(dy) // 20):].mean()
    K = final / du
    if final == 0:
        return K, max(t[-1] / 5, 1e-3), 0.0
    frac = dy / final

    def crossing(level):
        idx = np.flatnonzero(frac >= level)
        return t[idx[0]] if idx.size else t[-1]

    t28, t63 = crossing(0.283), crossing(0.632)
    tau = max(1.5 * (t63 - t28), (t[1] - t[0]) if len(t) > 1 else 1.0)
    theta = max(t63 - tau, 0.0)
    return K, tau, theta


def fit_fopdt(
    t_s: np.ndarray, y: np.ndarray, du: float, t0_s: float = 0.0, y0: float | None = None
) -> FOPDTFit:
    """Fit an FOPDT model to a step response by least squares.

    Parameters
    ----------
    t_s : array_like
        Sample times, s (the step is applied at ``t0_s``; samples before it are ignored).
    y : array_like
        The output at those times.
    du : float
        Size of the input step (input unit), non-zero.
    t0_s : float
        Time of the step, s.
    y0 : float, optional
        Output before the step; the sample at ``t0_s`` if omitted (the step cannot have acted
        yet at that sample).

    Returns
    -------
    FOPDTFit

    Notes
    -----
    The residual is continuous in the delay, so a bounded trust-region least-squares solve
    (``scipy.optimize.least_squares``) from Smith's two-point estimate converges; it is started
    again from a few delays around that estimate and the best fit is kept, because the residual
    has a kink wherever the delay crosses a sample time.
    """
    if du == 0 or not np.isfinite(du):
        raise ValueError(f"step size du must be finite and non-zero, got {du}")
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    keep = t >= t0_s
    t, y = t[keep] - t0_s, y[keep]
    if len(t) < 4:
        raise ValueError("need at least 4 samples from the step on to fit a FOPDT model")
    y0 = y[0] if y0 is None else y0
    dy = y - y0

    def residual(p):
        return FOPDT(p[0], p[1], p[2]).step_response(t, du) - dy

    K0, tau0, theta0 = _initial_guess(t, dy, du)
    dt = t[1] - t[0]
    best = None
    for theta_start in {theta0, max(theta0 - dt, 0.0), theta0 + dt, theta0 + 0.5 * dt}:
        sol = least_squares(
            residual,
            x0=[K0, tau0, theta_start],
            bounds=([-np.inf, 1e-6, 0.0], [np.inf, np.inf, t[-1]]),
            x_scale=[abs(K0) or 1.0, tau0, max(dt, theta0)],
            xtol=1e-14,
            ftol=1e-14,
            gtol=1e-14,
        )
        if best is None or sol.cost < best.cost:
            best = sol
    model = FOPDT(*(float(p) for p in best.x))
    res = residual(best.x)
    ss_tot = np.sum((dy - dy.mean()) ** 2)
    return FOPDTFit(
        model=model,
        rmse=float(np.sqrt(np.mean(res**2))),
        r2=float(1 - np.sum(res**2) / ss_tot) if ss_tot > 0 else float("nan"),
    )
