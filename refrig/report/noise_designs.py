"""Designs for a noisy bench, searched the same way and compared where a choice among them
would be made: the selection set, never the test set.

``ofmpc-adaptive`` (the offset-free MPC with a filter that adapts to the noise it measures and a
move weight), ``rmpc-sci-kalman`` (the paper's RMPC with the settled conditional integral, a
steady-state Kalman filter for the sensor classes' σ and a condition on a filtered error) and
``rmpc-sci-adaptive`` (the same RMPC with ``ofmpc-adaptive``'s filter that adapts to the noise)
are each searched by ``refrig tune`` on the training set of :mod:`refrig.benchmark.uncertainty`,
and their five best trials run on the selection set by ``refrig tune-select`` (``make
noise-tuning``, ``make noise-tuning-kalman`` and ``make noise-tuning-adaptive-rmpc``).
:func:`design_table` sets the stored results side by side; :func:`recheck_training` runs a
search's best trial again on one of its training conditions and compares J with the stored one.
"""

from __future__ import annotations

__all__ = ["DESIGNS", "RECHECK_RTOL", "design_files", "design_table", "recheck_training"]

import math
from pathlib import Path

import pandas as pd

from refrig.paths import NOISE_RESULTS_DIR, REPO_ROOT
from refrig.report import _stored

#: The designs for noise, as registered controllers (see the module's description); each was
#: searched in its own space (the controller's name) and has its files under
#: :data:`refrig.paths.NOISE_RESULTS_DIR`.
DESIGNS: tuple[str, ...] = ("ofmpc-adaptive", "rmpc-sci-kalman", "rmpc-sci-adaptive")

#: Relative tolerance of :func:`recheck_training`: the runs are deterministic, and the stored J
#: is written with every digit, so a re-run agrees to rounding.
RECHECK_RTOL = 1e-9


def design_files(controller: str, folder: str | Path = NOISE_RESULTS_DIR) -> dict[str, Path]:
    """The stored files of one design's search and selection: ``search`` (the search's best
    trial, ``refrig tune --out``), ``trials``, ``selection`` (the five best on the selection
    set) and ``best`` (the one chosen).

    Raises
    ------
    ValueError
        If ``controller`` is not one of :data:`DESIGNS`.
    """
    if controller not in DESIGNS:
        raise ValueError(f"controller {controller!r} is not a design for noise (designs: "
                         f"{', '.join(DESIGNS)})")
    folder = Path(folder)
    return {"search": folder / f"{controller}_search.toml",
            "trials": folder / f"{controller}_trials.csv",
            "selection": folder / f"{controller}_selection.csv",
            "best": folder / f"{controller}_best.toml"}


def design_table(folder: str | Path = NOISE_RESULTS_DIR) -> pd.DataFrame:
    """Every design's search and selection, from the stored files (nothing is run).

    Returns
    -------
    pandas.DataFrame
        Indexed by the designs' controllers; columns ``searched quantities``, ``trials``,
        ``training: best J`` (the search's best mean J against C2 over its training
        conditions), ``chosen trial``, and the chosen trial's J against C2 on the selection
        set: ``selection: mean``, ``selection: worst``, and the mean ``selection: clean``,
        ``selection: noise``, ``selection: variants``.

    Raises
    ------
    ValueError
        If the chosen trial of a design is not the lowest mean of its selection table among
        the candidates without a failure (the files are not of one selection).
    """
    from refrig.control.parameters import read_provenance
    from refrig.tuning.selection import choose
    from refrig.tuning.space import space_dimensions

    rows = {}
    for controller in DESIGNS:
        files = design_files(controller, folder)
        search, best = read_provenance(files["search"]), read_provenance(files["best"])
        selection = pd.read_csv(files["selection"])
        chosen = int(best["trial"])
        if choose(selection) != chosen:
            raise ValueError(f"{files['best']}: trial {chosen} is not the one "
                             f"{files['selection'].name} chooses ({choose(selection)})")
        row = selection.set_index("trial").loc[chosen]
        rows[controller] = {
            "searched quantities": len(space_dimensions(best["space"])),
            "trials": int(search["trials"]), "training: best J": float(search["J_c2"]),
            "chosen trial": chosen, "selection: mean": float(row["mean_J_c2"]),
            "selection: worst": float(row["max_J_c2"]),
            "selection: clean": float(row["mean_J_c2_clean"]),
            "selection: noise": float(row["mean_J_c2_sensor"]),
            "selection: variants": float(row["mean_J_c2_variant"])}
    return pd.DataFrame.from_dict(rows, orient="index")


def recheck_training(controller: str, index: int = 0,
                     folder: str | Path = NOISE_RESULTS_DIR) -> dict:
    """Run a design's search-best parameters again on one of its training conditions.

    Parameters
    ----------
    controller : str
        One of :data:`DESIGNS`.
    index : int
        Which entry of the search file's ``per_condition`` list (in the search's order).

    Returns
    -------
    dict
        ``condition`` (the entry), ``stored`` and ``fresh`` J against C2, and ``agree``
        (within :data:`RECHECK_RTOL`).

    Raises
    ------
    ValueError
        If ``index`` is not an entry of the list.
    """
    from refrig.benchmark.registry import controller_options
    from refrig.benchmark.uncertainty import Condition
    from refrig.control.parameters import read_params, read_provenance

    path = design_files(controller, folder)["search"]
    prov = read_provenance(path)
    entries = prov["per_condition"]
    if not (isinstance(index, int) and 0 <= index < len(entries)):
        raise ValueError(f"index = {index!r}: must be an integer in [0, {len(entries) - 1}] "
                         f"(the training conditions of {path.name})")
    entry = entries[index]
    seed = entry.get("noise_seed")
    plant = entry.get("plant_file")
    cond = Condition(str(REPO_ROOT / entry["scenario"]),
                     tuple(prov["noise"]) if seed is not None else None, seed,
                     str(REPO_ROOT / plant) if plant is not None else None)
    params = read_params(path, controller, controller_options(controller))
    fresh = float(_stored.rerun(controller, (controller, params), cond)["J_c2"])
    stored = float(entry["J_c2"])
    return {"condition": entry, "stored": stored, "fresh": fresh,
            "agree": math.isclose(stored, fresh, rel_tol=RECHECK_RTOL, abs_tol=1e-12)}
