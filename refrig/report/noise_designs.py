"""Designs for a noisy bench, searched the same way and compared where a choice among them
would be made: the selection set, never the test set.

``ofmpc-adaptive`` (the offset-free MPC with a filter that adapts to the noise it measures and a
move weight), ``ofmpc-adaptive-ci`` (the same with the paper's conditional integral on its
reference), ``rmpc-sci-kalman`` (the paper's RMPC with the settled conditional integral, a
steady-state Kalman filter for the sensor classes' σ and a condition on a filtered error) and
``rmpc-sci-adaptive`` (the same RMPC with ``ofmpc-adaptive``'s filter that adapts to the noise)
are each searched by ``refrig tune`` on the training set of :mod:`refrig.benchmark.uncertainty`,
and their five best trials run on the selection set by ``refrig tune-select`` (``make
noise-tuning``, ``make noise-tuning-ci``, ``make noise-tuning-kalman`` and ``make
noise-tuning-adaptive-rmpc``). A fifth, ``ofmpc-adaptive-ci-superheat``, is a staged search: the
integral of ``ofmpc-adaptive-ci`` alone searched with the chosen ``ofmpc-adaptive`` fixed
(``refrig tune --params``, ``make noise-tuning-ci-staged``).
:func:`design_table` sets the stored results side by side; :func:`recheck_training` runs a
search's best trial again on one of its training conditions and compares J with the stored one.

Whether designing for noise costs anything clean is asked of ``ofmpc-adaptive`` by a second
search of its space with the same budget and seed on the training schedules clean alone
(:data:`CLEAN_SEARCH`, ``make noise-tuning-clean``); :func:`clean_search_check` checks that the
stored search is that one and :func:`noise_design_cost` runs both parameter sets side by side.
"""

from __future__ import annotations

__all__ = ["CLEAN_SEARCH", "COST_ROWS", "DESIGNS", "RECHECK_RTOL", "clean_search_check",
           "clean_search_files", "design_files", "design_table", "noise_design_cost",
           "recheck_training"]

import math
from pathlib import Path

import pandas as pd

from refrig.paths import NOISE_RESULTS_DIR, REPO_ROOT, TUNING_RESULTS_DIR
from refrig.report import _stored

#: The designs for noise, by the search space each was searched in (see the module's
#: description): the first four are registered controllers searched in their own space; the last
#: is ``ofmpc-adaptive-ci``'s integral searched on top of the chosen ``ofmpc-adaptive``
#: (``make noise-tuning-ci-staged``). Each has its files under
#: :data:`refrig.paths.NOISE_RESULTS_DIR`, named after its space.
DESIGNS: tuple[str, ...] = ("ofmpc-adaptive", "ofmpc-adaptive-ci", "rmpc-sci-kalman",
                            "rmpc-sci-adaptive", "ofmpc-adaptive-ci-superheat")

#: The stem of the files of ``ofmpc-adaptive``'s search on the training schedules clean alone
#: (``make noise-tuning-clean``): its space, budget, seed and scenarios, without noise or plant
#: variants.
CLEAN_SEARCH = "ofmpc-adaptive-clean"

#: The rows of :func:`noise_design_cost`: the chosen design for noise, the best trial of the same
#: space searched clean, and the RMPC searched clean on the thirteen schedules of the tuning
#: study (``pid2018`` and training schedules 2001-2012, among them every schedule of the noise
#: study's training and selection sets).
COST_ROWS = ("ofmpc-adaptive (chosen)", "ofmpc-adaptive searched clean", "rmpc-sci tuned")

#: Relative tolerance of :func:`recheck_training`: the runs are deterministic, and the stored J
#: is written with every digit, so a re-run agrees to rounding.
RECHECK_RTOL = 1e-9


def design_files(design: str, folder: str | Path = NOISE_RESULTS_DIR) -> dict[str, Path]:
    """The stored files of one design's search and selection: ``search`` (the search's best
    trial, ``refrig tune --out``), ``trials``, ``selection`` (the five best on the selection
    set) and ``best`` (the one chosen).

    Parameters
    ----------
    design : str
        One of :data:`DESIGNS` (a search space; the first four are also the controllers').

    Raises
    ------
    ValueError
        If ``design`` is not one of :data:`DESIGNS`.
    """
    if design not in DESIGNS:
        raise ValueError(f"design {design!r} is not a design for noise (designs: "
                         f"{', '.join(DESIGNS)})")
    folder = Path(folder)
    return {"search": folder / f"{design}_search.toml",
            "trials": folder / f"{design}_trials.csv",
            "selection": folder / f"{design}_selection.csv",
            "best": folder / f"{design}_best.toml"}


def design_table(folder: str | Path = NOISE_RESULTS_DIR) -> pd.DataFrame:
    """Every design's search and selection, from the stored files (nothing is run).

    Returns
    -------
    pandas.DataFrame
        Indexed by the designs (:data:`DESIGNS`); columns ``controller``, ``searched
        quantities``, ``fixed quantities`` (those a staged search fixes), ``trials``,
        ``training: best J`` (the search's best mean J against C2 over its training
        conditions), ``chosen trial``, and the chosen trial's J against C2 on the selection
        set: ``selection: mean``, ``selection: worst``, and the mean ``selection: clean``,
        ``selection: noise``, ``selection: variants``.

    Raises
    ------
    ValueError
        If the chosen trial of a design is not the lowest mean of its selection table among
        the candidates without a failure (the files are not of one selection), or a staged
        search's fixed parameter file has changed since it ran.
    """
    from refrig.control.parameters import read_provenance
    from refrig.files import file_sha256
    from refrig.tuning.selection import choose
    from refrig.tuning.space import space_controller, space_dimensions

    rows = {}
    for design in DESIGNS:
        files = design_files(design, folder)
        search, best = read_provenance(files["search"]), read_provenance(files["best"])
        selection = pd.read_csv(files["selection"])
        chosen = int(best["trial"])
        if choose(selection) != chosen:
            raise ValueError(f"{files['best']}: trial {chosen} is not the one "
                             f"{files['selection'].name} chooses ({choose(selection)})")
        row = selection.set_index("trial").loc[chosen]
        fixed = search.get("base_params")
        # a staged search fixes the chosen point of another search: its space's dimensions
        fixed_n = 0
        if fixed is not None:
            base = REPO_ROOT / fixed["path"]
            if file_sha256(base) != fixed["sha256"]:
                raise ValueError(f"{files['search']}: its fixed parameters {fixed['path']} have "
                                 "changed since the search (SHA-256 differs): run it again")
            fixed_n = len(space_dimensions(read_provenance(base)["space"]))
        rows[design] = {
            "controller": space_controller(design),
            "searched quantities": len(space_dimensions(best["space"])),
            "fixed quantities": fixed_n,
            "trials": int(search["trials"]), "training: best J": float(search["J_c2"]),
            "chosen trial": chosen, "selection: mean": float(row["mean_J_c2"]),
            "selection: worst": float(row["max_J_c2"]),
            "selection: clean": float(row["mean_J_c2_clean"]),
            "selection: noise": float(row["mean_J_c2_sensor"]),
            "selection: variants": float(row["mean_J_c2_variant"])}
    return pd.DataFrame.from_dict(rows, orient="index")


def recheck_training(design: str, index: int = 0,
                     folder: str | Path = NOISE_RESULTS_DIR) -> dict:
    """Run a design's search-best parameters again on one of its training conditions.

    Parameters
    ----------
    design : str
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
    from refrig.tuning.space import space_controller

    path = design_files(design, folder)["search"]
    controller = space_controller(design)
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


def clean_search_files(folder: str | Path = NOISE_RESULTS_DIR) -> dict[str, Path]:
    """The stored files of the clean-only search (:data:`CLEAN_SEARCH`): ``search`` (its best
    trial, ``refrig tune --out``), ``trials`` and ``study`` (the Optuna journal)."""
    folder = Path(folder)
    return {"search": folder / f"{CLEAN_SEARCH}_search.toml",
            "trials": folder / f"{CLEAN_SEARCH}_trials.csv",
            "study": folder / f"{CLEAN_SEARCH}_study.journal"}


def clean_search_check(folder: str | Path = NOISE_RESULTS_DIR) -> dict:
    """The clean-only search's provenance, checked to differ from ``ofmpc-adaptive``'s search
    in nothing but its conditions: the same space, budget, sampler, seed, batches and training
    scenarios, no noise and no plant variant.

    Returns
    -------
    dict
        The search file's provenance.

    Raises
    ------
    ValueError
        If the stored clean search differs from the design's search in anything else, or has
        noise or plant variants; the message names the field.
    """
    from refrig.control.parameters import read_provenance

    clean = read_provenance(clean_search_files(folder)["search"])
    design = read_provenance(design_files("ofmpc-adaptive", folder)["search"])
    for key in ("search_space", "trials", "sampler", "seed", "batch_size", "objective",
                "aggregate", "scenarios", "plant"):
        if clean.get(key) != design.get(key):
            raise ValueError(f"{CLEAN_SEARCH}_search.toml: provenance {key} = "
                             f"{clean.get(key)!r}, but ofmpc-adaptive's search has "
                             f"{design.get(key)!r}")
    for key in ("noise", "noise_seeds", "plant_files"):
        if clean.get(key):
            raise ValueError(f"{CLEAN_SEARCH}_search.toml: provenance {key} = "
                             f"{clean[key]!r}; the clean search has none")
    return clean


def _reachable_means(table: pd.DataFrame, label: str) -> dict[str, float]:
    g = table[(table["controller"] == label) & ~table["unreachable"]]
    out = {kind: float(gk["J_c2"].astype(float).mean()) for kind, gk in g.groupby("kind")}
    out["mean"] = float(g["J_c2"].astype(float).mean())
    return out


def noise_design_cost(executor=None, cache_dir=None, progress: bool = False,
                      folder: str | Path = NOISE_RESULTS_DIR,
                      tuning_folder: str | Path = TUNING_RESULTS_DIR) -> pd.DataFrame:
    """Does designing for noise cost clean J? ``ofmpc-adaptive``'s chosen parameters beside the
    best trial of the same space searched on the training schedules clean alone, and beside the
    RMPC searched clean in the tuning study (``rmpc-sci_best.toml``).

    The three parameter sets are run on the training set's clean conditions, on the whole selection
    set (as ``refrig tune-select`` runs a candidate) and on ``pid2018``, clean and under the
    sensor noise at the test set's seeds. Nothing is chosen on any of it.

    Parameters
    ----------
    executor, cache_dir, progress
        As for :func:`refrig.benchmark.uncertainty.run_conditions`.
    folder, tuning_folder : path
        Where the stored searches of the noise study and of the tuning study are.

    Returns
    -------
    pandas.DataFrame
        Indexed by :data:`COST_ROWS`; the mean J against C2 over the reachable conditions:
        ``training: clean``, ``selection: clean``, ``selection: noise``,
        ``selection: variants``, ``selection: mean``, ``pid2018: clean`` and
        ``pid2018: noise`` (the mean over the seeds).

    Raises
    ------
    ValueError
        As :func:`clean_search_check`.
    """
    from refrig.benchmark.registry import controller_options
    from refrig.benchmark.uncertainty import run_conditions, set_conditions
    from refrig.control.parameters import read_params

    clean_search_check(folder)
    files = (("ofmpc-adaptive", design_files("ofmpc-adaptive", folder)["best"]),
             ("ofmpc-adaptive", clean_search_files(folder)["search"]),
             ("rmpc-sci", Path(tuning_folder) / "rmpc-sci_best.toml"))
    entries = {label: (name, read_params(path, name, controller_options(name)))
               for label, (name, path) in zip(COST_ROWS, files, strict=True)}
    parts = {"training": set_conditions("training", kinds=("clean",)),
             "selection": set_conditions("selection"),
             "pid2018": set_conditions("test", kinds=("clean", "sensor"), validation=False)}
    names = {"clean": "clean", "sensor": "noise", "variant": "variants"}
    rows: dict[str, dict[str, float]] = {label: {} for label in COST_ROWS}
    for part, conditions in parts.items():
        table = run_conditions(entries, conditions, executor=executor, cache_dir=cache_dir,
                               progress=progress)
        for label in COST_ROWS:
            means = _reachable_means(table, label)
            for kind, name in names.items():
                if kind in means:
                    rows[label][f"{part}: {name}"] = means[kind]
            if part == "selection":
                rows[label]["selection: mean"] = means["mean"]
    columns = ["training: clean", "selection: clean", "selection: noise", "selection: variants",
               "selection: mean", "pid2018: clean", "pid2018: noise"]
    return pd.DataFrame.from_dict(rows, orient="index")[columns]
