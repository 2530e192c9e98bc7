"""Figures of the paper's guideline tuning procedure (:mod:`refrig.tuning.guideline`): J over its
parameter grids."""

from __future__ import annotations

__all__ = ["plot_grid_heat"]

import pandas as pd


def plot_grid_heat(ax, table: pd.DataFrame, name: str, value: str):
    """``value`` over the ``name`` grid of the procedure as a heat map on ``ax``.

    Log colour scale, the cell values printed, the identity outlined in black and the grid's
    best cell (:func:`refrig.tuning.guideline.best_cell`) in white.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    table : pandas.DataFrame
        The grid's runs (columns ``<name>_1``, ``<name>_2``, ``value``, ``ok``).
    name : str
        ``"W_y"`` or ``"K_I"``.
    value : str
        ``"J_c1"`` or ``"J_c2"``.

    Returns
    -------
    matplotlib.image.AxesImage
        The image, for a colour bar.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from refrig.tuning import guideline as tuning

    h = tuning.heat_table(table, name, value)
    im = ax.imshow(h.to_numpy(), origin="lower", norm=LogNorm(), cmap="viridis_r")
    ax.set_xticks(range(len(h.columns)), [f"{v:g}" for v in h.columns])
    ax.set_yticks(range(len(h.index)), [f"{v:g}" for v in h.index])
    ax.set_xlabel(f"{name}, entry 2 (TSH)")
    ax.set_ylabel(f"{name}, entry 1 (Tsec_evap_out)")
    for i in range(h.shape[0]):
        for j in range(h.shape[1]):
            x = h.iat[i, j]
            ax.text(j, i, f"{x:.2f}" if x < 10 else f"{x:.0f}", ha="center", va="center",
                    fontsize=7, color="w" if x > 2 else "k")
    best = tuning.best_cell(table, name, value)
    for point, color in (((1.0, 1.0), "k"), ((best[f"{name}_1"], best[f"{name}_2"]), "w")):
        i, j = list(h.index).index(point[0]), list(h.columns).index(point[1])
        ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec=color, lw=2))
    ax.set_title(f"{value.replace('_c', ' vs C')} over the {name} grid", fontsize=10)
    return im
