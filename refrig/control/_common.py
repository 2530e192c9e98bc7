"""What the MPC controllers share: the per-step record, weights, run summaries, the default model.

:mod:`~refrig.control.rmpc`, :mod:`~refrig.control.ofmpc` and :mod:`~refrig.control.nmpc`
import these; none of them is a controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from refrig.control.lti import LinearModel

__all__ = ["StepRecord", "all_finite", "diag_weight", "load_default_model", "run_summary"]


def all_finite(a: np.ndarray) -> bool:
    """Whether every entry of the float array ``a`` is finite.

    The same answer as ``bool(np.isfinite(a).all())``, in about a quarter of its time for the
    few entries a controller's step checks (a NumPy reduction costs about 1.5 µs, as much as
    a small QP's whole bookkeeping).
    """
    return all(map(math.isfinite, a.ravel().tolist()))


def load_default_model() -> LinearModel:
    """The identified 4th-order model from ``data/generated/models/identified_4th_order.json``.

    Raises
    ------
    FileNotFoundError
        If identification has not written it yet.
    """
    from refrig.paths import IDENTIFIED_MODEL_FILE, existing

    return LinearModel.load(existing(IDENTIFIED_MODEL_FILE))


def diag_weight(W, p: int, name: str) -> np.ndarray:
    """A weight as a ``p`` x ``p`` symmetric positive semi-definite matrix (diagonal entries or
    a matrix given); raises ``ValueError`` naming ``name`` otherwise."""
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = np.diag(W)
    if W.shape != (p, p):
        raise ValueError(f"{name} must be {p} diagonal entries or a {p}x{p} matrix, got {W.shape}")
    if not np.allclose(W, W.T) or np.linalg.eigvalsh(W).min() < 0:
        raise ValueError(f"{name} must be symmetric positive semi-definite, got {W.tolist()}")
    return W


def run_summary(history, failures, solver: str) -> dict:
    """Counts and timings of a run of an MPC-like controller, from its per-step records.

    Parameters
    ----------
    history : sequence of StepRecord
        One record per step (``step_time_s``, ``solve_time_s``).
    failures : sequence of (float, str)
        ``(t_s, status)`` of every step whose solve failed (the last input was held).
    solver : str
        Name of the solver, for the table.

    Returns
    -------
    dict
        ``steps``, ``failures``, ``failure_times_s``, ``median_step_time_s``,
        ``max_step_time_s``, ``median_solve_time_s`` (s) and ``solver``.
    """
    steps = np.array([h.step_time_s for h in history])
    solves = np.array([h.solve_time_s for h in history])
    return {
        "steps": len(history),
        "failures": len(failures),
        "failure_times_s": [t for t, _ in failures],
        "median_step_time_s": float(np.median(steps)) if steps.size else float("nan"),
        "max_step_time_s": float(np.max(steps)) if steps.size else float("nan"),
        "median_solve_time_s": (float(np.nanmedian(solves)) if np.isfinite(solves).any()
                                else float("nan")),
        "solver": solver,
    }


@dataclass
class StepRecord:
    """Diagnostics of one MPC step (kept per step in a controller's ``history``)."""

    t_s: float
    x_hat: np.ndarray
    r_mpc: np.ndarray
    u: np.ndarray
    success: bool
    status: str
    solve_time_s: float
    step_time_s: float
    t_pred_s: np.ndarray | None = None
    y_pred: np.ndarray | None = None
    u_plan: np.ndarray | None = None
    ci_included: np.ndarray | None = None
