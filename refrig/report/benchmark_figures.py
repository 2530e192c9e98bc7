"""Figures and tables of the benchmark chapter: the scenario, closed-loop runs, C2 against C1.

Thin helpers over :mod:`refrig.benchmark.scenario`, :mod:`refrig.benchmark.runner` and :mod:`refrig.benchmark.indices`, so that
the book's chapter stays narrative and a user can draw the same figures for their own runs.
"""

from __future__ import annotations

__all__ = ["baseline_loops_table", "comparison_table", "plot_runs", "plot_scenario",
           "plot_step_fits"]

import numpy as np
import pandas as pd

from refrig.benchmark.indices import raw_indices, relative_indices, weight_of
from refrig.plant.signals import (
    DISTURBANCE_DISPLAY_SCALE,
    DISTURBANCE_LABELS,
    DISTURBANCES,
    INPUT_LABELS,
    OUTPUT_LABELS,
    U_MAX,
    U_MIN,
)


def plot_scenario(scenario, fig=None):
    """References (top two axes) and the four disturbances of a scenario, against time."""
    import matplotlib.pyplot as plt

    fig = fig or plt.figure(figsize=(9, 7))
    axes = fig.subplots(3, 2, sharex=True).ravel()
    t, R, D = scenario.t, scenario.references(), scenario.disturbances()
    for i in range(2):
        axes[i].step(t, R[:, i], where="post", color="k")
        axes[i].set_ylabel(f"r{i + 1}: {OUTPUT_LABELS[i]}")
    for j, name in enumerate(DISTURBANCES):
        axes[2 + j].step(t, D[:, j] * DISTURBANCE_DISPLAY_SCALE[j], where="post", color="C3")
        axes[2 + j].set_ylabel(DISTURBANCE_LABELS[j])
        axes[2 + j].set_title(name, fontsize=8)
    for ax in axes[-2:]:
        ax.set_xlabel("t (s)")
    for w in scenario.ritae:
        axes[w.output - 1].axvspan(w.t_c_s, w.t_c_s + scenario.ritae_window_s, color="C0",
                                   alpha=0.1)
    fig.tight_layout()
    return fig


def plot_runs(runs: dict, fig=None, stacked: bool = False):
    """Outputs with their references (top) and inputs with their limits (bottom) of runs.

    Parameters
    ----------
    runs : dict
        Label -> recorded run (a :class:`pandas.DataFrame` with the runner's columns).
    fig : matplotlib.figure.Figure, optional
        The figure to draw in (a new one if omitted).
    stacked : bool
        One column of four panels (y1, y2, u1, u2) instead of a 2×2 grid: on a narrow screen
        each panel keeps the page's width, so its labels stay readable.
    """
    import matplotlib.pyplot as plt

    fig = fig or plt.figure(figsize=(8, 10) if stacked else (9, 7))
    if stacked:
        column = fig.subplots(4, 1, sharex=True)
        axes = np.array([[column[0], column[1]], [column[2], column[3]]])
    else:
        axes = fig.subplots(2, 2, sharex=True)
    first = next(iter(runs.values()))
    for i in range(2):
        ax = axes[0, i]
        ax.step(first["t"], first[f"r{i + 1}"], where="post", color="k", lw=1, label="reference")
        for k, (label, data) in enumerate(runs.items()):
            ax.plot(data["t"], data[f"y{i + 1}"], color=f"C{k}", lw=1, label=label)
        ax.set_ylabel(OUTPUT_LABELS[i])
        ax = axes[1, i]
        for k, (label, data) in enumerate(runs.items()):
            ax.step(data["t"], data[f"u{i + 1}"], where="post", color=f"C{k}", lw=1, label=label)
        for limit in (U_MIN[i], U_MAX[i]):
            ax.axhline(limit, color="grey", ls="--", lw=0.8)
        ax.set_ylabel(INPUT_LABELS[i])
        if not stacked or i == 1:
            ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8, ncol=3 if stacked else 1)
    fig.tight_layout()
    return fig


def comparison_table(test: pd.DataFrame, reference: pd.DataFrame, scenario) -> pd.DataFrame:
    """Raw indices of both runs, their ratios and weights, and J in the last row."""
    raw_t, raw_r = raw_indices(test, scenario), raw_indices(reference, scenario)
    rel = relative_indices(raw_t, raw_r)
    rows = [{"index": f"R{k}", "test": raw_t[k], "reference": raw_r[k], "ratio": rel[f"R{k}"],
             "weight": weight_of(f"R{k}")} for k in raw_t]
    rows.append({"index": "J", "test": np.nan, "reference": np.nan, "ratio": rel["J"],
                 "weight": np.nan})
    return pd.DataFrame(rows).set_index("index")


def baseline_loops_table(baselines) -> pd.DataFrame:
    """The PI loops of frozen baselines (:class:`refrig.benchmark.baselines.Baseline`), one row
    per baseline and loop: the model the loop is tuned on, ``theta_eff (s)``, ``tau_c (s)``,
    ``Kc`` and ``Ti (s)``; indexed by ``(baseline, loop)``."""
    rows = []
    for b in baselines:
        for i, (g, d) in enumerate(zip(b.gains, b.loop_design, strict=True)):
            rows.append({"baseline": b.name.upper(), "loop": f"{i + 1}",
                         "tuned on": b.loop_models[i], "theta_eff (s)": d["theta_eff_s"],
                         "tau_c (s)": d["tau_c_s"], "Kc": g.Kc, "Ti (s)": g.Ti_s})
    return pd.DataFrame(rows).set_index(["baseline", "loop"])


def plot_step_fits(baseline, panels, t_max_s: float = 60.0, fig=None):
    """Step tests of a baseline with the FOPDT fits made of them, one panel per fit, stacked.

    Parameters
    ----------
    baseline : refrig.benchmark.baselines.Baseline
    panels : sequence of (str, str, int)
        ``(model, test, output)``: the key of ``baseline.models``, the name of the step test
        it was fitted to and the output's index (0: Tsec_evap_out, 1: TSH).
    t_max_s : float
        Time shown after the step, s (the fits differ from the responses in the first
        seconds; both are settled well before 600 s).
    """
    import matplotlib.pyplot as plt

    tests = {st.name: st for st in baseline.step_tests}
    fig = fig or plt.figure(figsize=(7, 2.6 * len(panels)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
    for ax, (key, test, i) in zip(axes, panels, strict=True):
        st, fit = tests[test], baseline.models[key]
        keep = st.t_s <= t_max_s
        t = st.t_s[keep]
        ax.plot(t, st.y[keep, i] - st.y[0, i], "o", ms=3, color="k", label="plant")
        fine = np.linspace(0.0, t_max_s, 600)
        ax.plot(fine, fit.model.step_response(fine, st.size), color="C1",
                label=f"FOPDT fit, R² = {fit.r2:.2f}")
        ax.set_ylabel(f"Δ {OUTPUT_LABELS[i]}")
        ax.set_title(key, fontsize=9)
        ax.legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("time after the step (s)")
    return fig
