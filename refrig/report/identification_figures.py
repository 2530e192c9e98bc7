"""Tables and figures of an identification: fits, poles, model responses.

They work on any :class:`refrig.identification.state_space.IdentificationResult` (the book's
identification chapter draws with them).
"""

from __future__ import annotations

__all__ = ["OUTPUT_LABELS", "fit_table", "plot_fits", "plot_model_responses", "pole_table", "predict"]

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from refrig.control.lti import LinearModel
from refrig.identification.experiments import to_deviation
from refrig.identification.state_space import SubspaceStart, nrmse_fit, simulate_zoh
from refrig.plant.signals import INPUT_SHORT_NAMES, INPUT_UNITS, OUTPUT_UNITS
from refrig.plant.signals import OUTPUT_LABELS as _OUTPUT_AXIS_LABELS
from refrig.plant.signals import OUTPUT_SHORT_NAMES as OUTPUT_LABELS  # the tables' column labels

__all__ = ["OUTPUT_LABELS", "fit_table", "plot_fits", "plot_model_responses", "pole_table",
           "predict"]


def _response(model, u_dev: np.ndarray, Ts: float) -> np.ndarray:
    """Output deviations of a LinearModel (exact ZOH) or a SubspaceStart (its own discrete model)."""
    if isinstance(model, SubspaceStart):
        return model.simulate(u_dev)
    if isinstance(model, LinearModel):
        return simulate_zoh(model, u_dev, Ts)
    raise TypeError(f"expected a LinearModel or a SubspaceStart, got {type(model).__name__}")


def predict(model, df: pd.DataFrame, u_op: np.ndarray, y_op: np.ndarray,
            Ts: float = 1.0) -> np.ndarray:
    """A model's outputs for a recorded experiment, in absolute units (°C, K), one row per sample.

    Parameters
    ----------
    model : LinearModel or SubspaceStart
        Simulated from rest (``x = 0``), as the experiments start from steady state.
    df : DataFrame
        An experiment as from :func:`~refrig.identification.experiments.run_experiments`.
    u_op, y_op : ndarray (2,)
        The operating point the experiment starts from (the model's deviations are about it).
    Ts : float
        Sample time, s.
    """
    u, _ = to_deviation(df, u_op, y_op)
    return np.asarray(y_op, float) + _response(model, u, Ts)


def fit_table(models: dict, data: dict, u_op: np.ndarray, y_op: np.ndarray,
              Ts: float = 1.0) -> pd.DataFrame:
    """Fit in percent (:func:`~refrig.identification.state_space.nrmse_fit`) of several models on
    several sets of experiments.

    Parameters
    ----------
    models : dict
        Label -> LinearModel or SubspaceStart.
    data : dict
        Set name (e.g. ``"identification"``, ``"validation"``) -> list of experiment frames; each
        frame's ``attrs["experiment"]`` names its row.
    u_op, y_op : ndarray (2,)
        The operating point of the experiments.
    Ts : float
        Sample time, s.

    Returns
    -------
    DataFrame
        Rows ``(set, experiment)``, with a row ``(set, "all")`` for the set's experiments
        concatenated (as in the model's ``meta``); columns ``(model label, output)``.
    """
    if not models:
        raise ValueError("fit_table: no models given")
    rows, index = [], []
    for set_name, frames in data.items():
        if not frames:
            raise ValueError(f"fit_table: the set {set_name!r} has no experiments")
        devs = [to_deviation(df, u_op, y_op) for df in frames]
        names = [df.attrs.get("experiment", f"experiment_{i}") for i, df in enumerate(frames)]
        if len(set(names + ["all"])) != len(names) + 1:
            raise ValueError(f"fit_table: experiment names in {set_name!r} must be unique and "
                             f"not 'all', got {names}")
        preds = {label: [_response(m, u, Ts) for u, _ in devs] for label, m in models.items()}
        for i, name in enumerate(names + ["all"]):
            row = []
            for label in models:
                if i == len(names):
                    y = np.vstack([d[1] for d in devs])
                    y_hat = np.vstack(preds[label])
                else:
                    y, y_hat = devs[i][1], preds[label][i]
                row.extend(nrmse_fit(y, y_hat).tolist())
            rows.append(row)
            index.append((set_name, name))
    columns = pd.MultiIndex.from_product([list(models), list(OUTPUT_LABELS)],
                                         names=["model", "output"])
    return pd.DataFrame(rows, index=pd.MultiIndex.from_tuples(index, names=["set", "experiment"]),
                        columns=columns)


def pole_table(poles: np.ndarray) -> pd.DataFrame:
    """Poles (1/s) with their time constants ``-1/Re`` (s) and damping ratios ``-Re/|p|``.

    Rows in the given order; a complex pair gives two rows (the time constant of its envelope).
    """
    p = np.asarray(poles, complex).ravel()
    if np.any(p.real >= 0):
        raise ValueError(f"pole_table: poles {p[p.real >= 0].tolist()} are not in the open left "
                         "half-plane (no time constant)")
    return pd.DataFrame({"real (1/s)": p.real, "imag (1/s)": p.imag,
                         "time constant (s)": -1.0 / p.real, "damping": -p.real / np.abs(p)})


def plot_fits(frames: Sequence[pd.DataFrame], models: dict, u_op: np.ndarray, y_op: np.ndarray,
              Ts: float = 1.0, fig=None):
    """Measured outputs against the models' simulated outputs, one row per experiment.

    Each axis title gives the experiment, the output and each model's fit in percent.

    Parameters
    ----------
    frames : sequence of DataFrame
        Experiments as from :func:`~refrig.identification.experiments.run_experiments`.
    models : dict
        Label -> LinearModel or SubspaceStart (see :func:`predict`).
    u_op, y_op, Ts
        As in :func:`predict`.
    fig : matplotlib Figure, optional

    Returns
    -------
    matplotlib Figure
    """
    import matplotlib.pyplot as plt

    if not frames:
        raise ValueError("plot_fits: no experiments given")
    fig = fig or plt.figure(figsize=(9, 2.3 * len(frames) + 0.6))
    axes = np.atleast_2d(fig.subplots(len(frames), 2, sharex=False, squeeze=False))
    styles = ("-", "--", ":", "-.")
    for r, df in enumerate(frames):
        name = df.attrs.get("experiment", f"experiment_{r}")
        y = df[["y1", "y2"]].to_numpy(float)
        preds = {label: predict(m, df, u_op, y_op, Ts) for label, m in models.items()}
        for i in range(2):
            ax = axes[r, i]
            ax.plot(df["t"], y[:, i], color="k", lw=2.2, alpha=0.35, label="plant (data)")
            fits = []
            for c, (label, y_hat) in enumerate(preds.items()):
                ax.plot(df["t"], y_hat[:, i], ls=styles[c % len(styles)], color=f"C{c}", lw=1.2,
                        label=label)
                fits.append(f"{label} {nrmse_fit(y[:, i], y_hat[:, i]):.1f} %")
            ax.set_title(f"{name}: {OUTPUT_LABELS[i]}, fit " + ", ".join(fits), fontsize=8)
            ax.set_ylabel(_OUTPUT_AXIS_LABELS[i])
            if r == len(frames) - 1:
                ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_model_responses(models: dict, t_end_s: float = 400.0,
                         omega_rad_s: np.ndarray | None = None, fig=None):
    """Unit step responses (left) and gain against frequency (right) of each input-output pair.

    Computed by python-control (``step_response``, ``frequency_response``) on the continuous
    models, independently of this module's own simulation.

    Parameters
    ----------
    models : dict
        Label -> LinearModel (continuous, deviation variables).
    t_end_s : float
        Length of the step responses, s.
    omega_rad_s : ndarray, optional
        Frequencies, rad/s (default 1e-4 to 3 rad/s, up to the Nyquist frequency of Ts = 1 s).
    fig : matplotlib Figure, optional

    Returns
    -------
    matplotlib Figure
        A 4 x 2 grid: rows (Tsec_evap_out <- Av, Tsec_evap_out <- N, TSH <- Av, TSH <- N).
    """
    import control
    import matplotlib.pyplot as plt

    if not models:
        raise ValueError("plot_model_responses: no models given")
    if not (math.isfinite(t_end_s) and t_end_s > 0):
        raise ValueError(f"plot_model_responses: t_end_s = {t_end_s} must be a positive time in s")
    omega = np.logspace(-4, math.log10(3.0), 300) if omega_rad_s is None else np.asarray(omega_rad_s)
    t = np.linspace(0.0, t_end_s, 801)
    fig = fig or plt.figure(figsize=(9, 9))
    axes = fig.subplots(4, 2, squeeze=False)
    styles = ("-", "--", ":", "-.")
    for c, (label, m) in enumerate(models.items()):
        sys = control.ss(m.A, m.B, m.C, m.D)
        # plain arrays: python-control returns NamedSignal subclasses of ndarray
        step = np.asarray(control.step_response(sys, t).outputs)          # (p, m, len(t))
        mag = np.asarray(control.frequency_response(sys, omega).magnitude)  # (p, m, len(omega))
        for i in range(2):
            for j in range(2):
                row = 2 * i + j
                kw = {"ls": styles[c % len(styles)], "color": f"C{c}", "lw": 1.3, "label": label}
                axes[row, 0].plot(t, step[i, j], **kw)
                axes[row, 1].loglog(omega, mag[i, j], **kw)
    for i in range(2):
        for j in range(2):
            row = 2 * i + j
            pair = f"{OUTPUT_LABELS[i]} ← {INPUT_SHORT_NAMES[j]}"
            unit = f"{OUTPUT_UNITS[i]}/{INPUT_UNITS[j]}"
            axes[row, 0].set_ylabel(f"{pair}\n({unit})", fontsize=8)
            axes[row, 0].set_title(f"unit step: {pair}", fontsize=8)
            axes[row, 1].set_title(f"gain |G(jω)|: {pair}", fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("ω (rad/s)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig
