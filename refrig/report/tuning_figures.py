"""Figures of the tuning search: a search's history (its trials, the running best, failures)."""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["plot_search_history"]


def plot_search_history(trials: pd.DataFrame, ax, column: str = "value",
                        failed_at: float | None = None):
    """A search's history on a log axis: every completed trial's ``column``, the best so far,
    and the failed trials as crosses at the height ``failed_at``.

    Parameters
    ----------
    trials : pandas.DataFrame
        A :func:`refrig.tuning.search.trials_table` (e.g. read back from a study's trials
        CSV).
    ax : matplotlib.axes.Axes
    column : str
        What the dots show (default the minimized objective, ``value``).
    failed_at : float, optional
        Height of the crosses; default 1.3 times the largest completed ``column``, above every
        dot.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``, with the x label "trial" and a log-scaled y axis; the caller labels y and adds
        its reference lines and legend.
    """
    done = trials[trials["state"] == "COMPLETE"]
    failed = trials[trials["state"] == "FAIL"]
    if failed_at is None:
        failed_at = float(done[column].max()) * 1.3
    ax.semilogy(done["number"], done[column], ".", color="0.6", label="trial")
    ax.semilogy(trials["number"], trials["best_so_far"], "-", color="C0", lw=2,
                label="best so far")
    ax.plot(failed["number"], np.full(len(failed), failed_at), "x", color="C3",
            label="failed trial")
    ax.set_xlabel("trial")
    ax.grid(alpha=0.3, which="both")
    return ax
