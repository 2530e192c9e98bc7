"""Parameter sets on scenarios a search never saw, and the re-check of the stored studies.

:func:`evaluate_on` runs named parameter sets on scenarios (the validation scenarios, say),
:func:`distribution` summarizes them, :func:`relative_tables` gives their Table 2 on one
scenario; :func:`benchmark_front` asks whether what is good on the benchmark holds elsewhere;
:func:`recheck_stored` runs a stored ``*_best.toml`` again and checks its J;
:func:`guideline_tuning` is the paper's procedure with the tuning chapter's settings, for the
comparison; :func:`check_training_scenarios` keeps the validation scenarios out of a search.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.benchmark.scenario import VALIDATION_SEEDS
from refrig.benchmark.sweeps import DEFAULT_PLANT
from refrig.benchmark.uncertainty import condition_product
from refrig.tuning.evaluation import Evaluation, Evaluator, run_failure
from refrig.tuning.guideline import j_values
from refrig.tuning.space import (
    SearchError,
    space_controller,
    space_dimensions,
    to_params,
    trials_space,
)

__all__ = [
    "benchmark_front",
    "check_training_scenarios",
    "distribution",
    "evaluate_on",
    "front_sets",
    "guideline_tuning",
    "numeric_column",
    "recheck_stored",
    "relative_tables",
]


def check_training_scenarios(scenarios: Sequence[str]) -> None:
    """Refuse a judged scenario as a training scenario: a validation scenario (it chooses among
    searches) or a final test scenario (nothing is chosen on it).

    A scenario is of a judged set if its file is in that set's folder
    (``data/generated/scenarios/validation/`` or ``.../final_test/``; a link to one included),
    its name is ``seed-XXXX`` with XXXX among the set's seeds
    (:data:`~refrig.benchmark.scenario.VALIDATION_SEEDS`,
    :data:`~refrig.benchmark.final_test.FINAL_TEST_SEEDS`), or its schedule (everything but its
    name and description) is one of the set's: a renamed or edited copy is refused too. A
    scenario that does not load is left to the loader's message.

    Raises
    ------
    SearchError
    """
    import re

    from refrig.benchmark.final_test import FINAL_TEST_SEEDS
    from refrig.paths import FINAL_TEST_SCENARIOS_DIR, VALIDATION_SCENARIOS_DIR

    sets = (("a validation scenario", VALIDATION_SCENARIOS_DIR.resolve(), VALIDATION_SEEDS),
            ("a final test scenario", FINAL_TEST_SCENARIOS_DIR.resolve(), FINAL_TEST_SEEDS))
    schedules: dict[Path, dict] = {}
    for s in scenarios:
        p = Path(s)
        m = re.fullmatch(r"seed-0*(\d+)", p.stem)
        for what, folder, seeds in sets:
            in_folder = p.suffix == ".toml" and p.resolve().parent == folder
            copy_of = None
            if not in_folder:
                if folder not in schedules:
                    schedules[folder] = _validation_schedules(folder)
                copy_of = schedules[folder].get(_schedule_of(s))
            if in_folder or (m and int(m.group(1)) in seeds) or copy_of:
                raise SearchError(f"--scenario {s}: {what} (seeds {seeds[0]}-{seeds[-1]}"
                                  + (f"; the schedule of {copy_of}" if copy_of else "")
                                  + ") cannot be used by a search")


def _schedule_of(scenario: str | Path) -> str | None:
    """What makes a scenario's runs (its mapping without name and description), as canonical
    JSON; None if it does not load."""
    import json

    from refrig.benchmark.scenario import ScenarioError, load_scenario

    try:
        mapping = load_scenario(scenario).to_mapping()
    except (ScenarioError, OSError):
        return None
    mapping.pop("name")
    mapping.pop("description")
    return json.dumps(mapping, sort_keys=True)


def _validation_schedules(folder: Path) -> dict[str | None, str]:
    """``{schedule: file name}`` of the scenarios of a judged set in ``folder`` (none if the
    folder does not exist)."""
    found = {_schedule_of(p): p.name for p in sorted(folder.glob("seed-*.toml"))}
    found.pop(None, None)
    return found


def evaluate_on(param_sets: Mapping[str, Mapping], scenarios: Sequence[str | Path],
                plant: str = DEFAULT_PLANT, executor: Executor | None = None,
                cache_dir=None, cache: bool = True, progress: bool = False,
                controllers: Mapping[str, str] | None = None,
                plant_params: str | Path | None = None) -> pd.DataFrame:
    """J of named parameter sets on every scenario (one :func:`~refrig.benchmark.sweeps.run_many` call for all runs).

    ``controllers`` names the controller of a parameter set (``{name: controller}``); the sets
    it does not name are ``rmpc``'s. With ``plant_params`` (a plant parameter file) every run,
    C1's and C2's included, is on the plant built from it; a scenario it cannot hold gives
    NaN J and the ``fail_reason`` ``UnreachableStart: ...`` for every set.

    Returns
    -------
    pandas.DataFrame
        Tidy: ``params`` (the name), ``scenario`` (file stem), ``J_c1``, ``J_c2`` (NaN for a
        failed run), ``fail_reason``.
    """
    scen = [str(s) for s in scenarios]
    ev = Evaluator(scenarios=scen, plant=plant, executor=executor, cache_dir=cache_dir,
                   cache=cache, progress=progress,
                   plant_params=None if plant_params is None else str(plant_params))
    names = list(param_sets)
    refs = ev.references()
    controllers = controllers or {}
    specs = [ev.spec(param_sets[n], s, controllers.get(n)) for n in names for s in scen]
    out = ev._run(specs, "validation")
    rows = []
    for k, o in enumerate(out):
        name, s = names[k // len(scen)], scen[k % len(scen)]
        why = run_failure(o)
        j = j_values(o, refs[s]) if why is None else {"J_c1": math.nan, "J_c2": math.nan}
        rows.append({"params": name, "scenario": Path(s).stem, **j,
                     "fail_reason": why or ""})
    return pd.DataFrame(rows)


def distribution(table: pd.DataFrame, value: str = "J_c2") -> pd.DataFrame:
    """Median, 90th percentile and worst of ``value`` per parameter set, with the number of
    failed runs.

    A failed run counts as infinite J (the worst). The percentile interpolates linearly
    between order statistics (numpy's default), or takes the next higher one when a run failed
    (interpolating towards an infinite J has no meaning).
    """
    rows = []
    for name, g in table.groupby("params", sort=False):
        v = g[value].to_numpy(dtype=float)
        v = np.where(np.isfinite(v), v, np.inf)
        failed = int(np.isinf(v).sum())
        rows.append({"params": name, "scenarios": len(v), "failed": failed,
                     "median": float(np.median(v)),
                     "p90": float(np.percentile(v, 90, method="higher" if failed else "linear")),
                     "worst": float(v.max())})
    return pd.DataFrame(rows).set_index("params")


def relative_tables(param_sets: Mapping[str, Mapping], scenario: str = "pid2018",
                    plant: str = DEFAULT_PLANT, executor: Executor | None = None,
                    cache_dir=None, cache: bool = True,
                    controllers: Mapping[str, str] | None = None) -> dict[str, pd.DataFrame]:
    """The relative entries and J (rows ``RIAE1`` .. ``J``, columns ``c1``, ``c2``) of named
    parameter sets on one scenario, as in the paper's Table 2 (``controllers`` as for
    :func:`evaluate_on`).

    Raises
    ------
    RuntimeError
        If a run fails.
    """
    from refrig.benchmark.indices import relative_indices

    ev = Evaluator(scenarios=[scenario], plant=plant, executor=executor, cache_dir=cache_dir,
                   cache=cache)
    refs = ev.references()[scenario]
    names = list(param_sets)
    controllers = controllers or {}
    out = ev._run([ev.spec(param_sets[n], scenario, controllers.get(n)) for n in names],
                  "Table 2")
    tables = {}
    for name, o in zip(names, out, strict=True):
        why = run_failure(o)
        if why is not None:
            raise RuntimeError(f"the run of {name} on {scenario} failed: {why}")
        tables[name] = pd.DataFrame({k: relative_indices(o.indices, refs[k]) for k in refs})
    return tables


def guideline_tuning(scenario: str = "pid2018", executor: Executor | None = None,
                     cache_dir=None, cache: bool = True, progress: bool = False):
    """The paper's guideline procedure (:func:`refrig.tuning.guideline.guideline_tune`) with the
    settings of the tuning chapter (:data:`refrig.tuning.guideline.GUIDELINE_SETTINGS`), on the
    project's plant, without the sensitivity sweeps and solve-time replays (they change no
    parameter).

    Returns
    -------
    refrig.tuning.guideline.TuningResult
    """
    from refrig.benchmark.scenario import load_scenario
    from refrig.plant.model import default_plant
    from refrig.tuning.guideline import (
        GUIDELINE_SETTINGS,
        Study,
        controllable_outputs,
        guideline_tune,
    )

    study = Study(scenario=scenario, executor=executor, cache_dir=cache_dir, cache=cache,
                  progress=progress)
    include = controllable_outputs(default_plant(), load_scenario(scenario))
    s = GUIDELINE_SETTINGS
    return guideline_tune(study, s["W_y_values"], s["K_I_values"], s["N_u_values"],
                settle_s=s["settle_s"], include=include, nu_tol=s["nu_tol"], replay=False)
def recheck_stored(params_file: str | Path, executor: Executor | None = None,
                   cache_dir=None, cache: bool = True, tol: float = 1e-6,
                   plant: str | None = None) -> Evaluation:
    """Run the best parameters stored by ``refrig tune`` again on the study's own training
    scenarios, and check that they give the stored objective.

    The file names the controller; its provenance the scenarios (paths relative to the
    repository or absolute), the plant, the plant files and the noise of its conditions (each
    plant file must still have the SHA-256 stored) and the aggregate (nothing is imported from it: its
    ``search_space`` is a note for the reader); J against the objective's baseline (the one
    J a search records) must agree with the stored one to ``tol``. The runs are deterministic,
    so a difference means that the plant, the controller or its solver changed since the study
    was made.

    A file is data: no module it names is imported on its word. A study on another plant than
    the project's (provenance ``plant = "module:attr"``) is re-checked only if the caller names
    that plant too (``plant``), as a user names the code to run on the command line.

    Returns
    -------
    Evaluation

    Raises
    ------
    SearchError
        If a run fails or a J differs from the stored one by more than ``tol``, or the study's
        plant is not the project's and ``plant`` does not name it.
    """
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import read_params
    from refrig.files import loads_toml, read_input_text
    from refrig.paths import REPO_ROOT

    path = Path(params_file)
    data = loads_toml(read_input_text(path))
    controller = data.get("controller", "rmpc")
    prov = data.get("provenance", {})
    params = read_params(path, controller, controller_options(controller))
    # a name (pid2018) as it is; a file relative to the repository, where the study ran
    def here(name: str) -> str:
        return str(REPO_ROOT / name) if name.endswith(".toml") else name

    scenarios = [here(s) for s in prov["scenarios"]]
    base = _stored_plant_file(path, prov.get("plant_params"), here)
    files = [_stored_plant_file(path, f, here) for f in prov.get("plant_files", ())]
    noise = prov.get("noise")
    conditions = condition_product(scenarios, None if noise is None else tuple(noise),
                                   tuple(prov.get("noise_seeds", ())), files, base)
    stored_plant = prov.get("plant", DEFAULT_PLANT)
    if stored_plant != DEFAULT_PLANT and plant != stored_plant:
        raise SearchError(f"{path}: the study ran on plant {stored_plant!r}, named by the file; "
                          "a data file's name is not imported: pass plant="
                          f"{stored_plant!r} to run that code")
    ev = Evaluator(conditions=conditions, plant=stored_plant,
                   executor=executor, cache_dir=cache_dir, cache=cache, controller=controller,
                   aggregate=prov.get("aggregate", "mean"))
    res = ev.evaluate([params], desc=f"re-check {path.name}")[0]
    if res.fail_reason is not None:
        raise SearchError(f"{path}: the stored parameters now fail: {res.fail_reason}")
    k = prov.get("objective", "J_c2")
    if not abs(res.J[k] - float(prov[k])) <= tol:
        raise SearchError(f"{path}: {k} is now {res.J[k]:.9g}, stored {prov[k]:.9g} "
                          f"(more than {tol:g} apart): regenerate the study")
    return res


def _stored_plant_file(params_file: Path, entry, here) -> str | None:
    """The plant file of a stored study's provenance (``{path, sha256}``), resolved like its
    scenarios and checked to be the file the study ran on."""
    from refrig.files import file_sha256

    if entry is None:
        return None
    plant = Path(here(entry["path"]))
    if not plant.is_file():
        raise SearchError(f"{params_file}: the study's plant file {entry['path']} does not exist")
    if file_sha256(plant) != entry["sha256"]:
        raise SearchError(f"{params_file}: the plant file {entry['path']} changed since the "
                          "study ran on it (its SHA-256 differs): regenerate the study")
    return str(plant)


def front_sets(trials: pd.DataFrame, max_J: float, space: str
               ) -> tuple[pd.DataFrame, dict[str, dict]]:
    """The completed trials of a table with J against C2 at most ``max_J`` (best first) and
    their parameters as points of ``space``: ``(kept rows, {trial number: parameters})``.

    Raises
    ------
    SearchError
        If a column is missing, a J, trial number or searched value is not a number, or no
        completed trial has J_c2 <= ``max_J``.
    """
    names = [d.name for d in space_dimensions(space)]
    missing = [c for c in ("number", "state", "J_c2", *names) if c not in trials.columns]
    if missing:
        raise SearchError(f"not a trials table of space {space!r} (no column {missing[0]!r})")
    trials = trials.assign(J_c2=numeric_column(trials, "J_c2"), number=numeric_column(trials, "number"))
    bad = trials["number"].isna() | (trials["number"] % 1 != 0)
    if bad.any():
        raise SearchError(f"row {int(np.flatnonzero(bad)[0]) + 1}: number = "
                          f"{trials['number'][bad].iloc[0]!r} is not a trial number")
    twice = trials["number"].duplicated()
    if twice.any():
        raise SearchError(f"trial {int(trials['number'][twice].iloc[0])} is in the table twice")
    kept = trials[(trials["state"] == "COMPLETE") & (trials["J_c2"] <= max_J)]
    kept = kept.sort_values(["J_c2", "number"])
    for n in names:
        v = numeric_column(kept, n)
        if not np.isfinite(v.to_numpy(dtype=float)).all():
            row = kept[~np.isfinite(v.to_numpy(dtype=float))].iloc[0]
            raise SearchError(f"trial {int(row['number'])}: {n} = {row[n]!r} is not a finite "
                              "number")
        if kept[n].dtype == object:
            kept = kept.assign(**{n: v})
    sets = {str(int(r["number"])): to_params({k: r[k] for k in names}, space)
            for _, r in kept.iterrows()}
    if not sets:
        raise SearchError(f"no completed trial has J_c2 <= {max_J:g}")
    return kept, sets


def numeric_column(table: pd.DataFrame, column: str) -> pd.Series:
    """A column of a trials table as numbers (itself if it is numeric; NaN stays NaN).

    Raises
    ------
    SearchError
        If an entry is not a number.
    """
    col = table[column]
    if pd.api.types.is_numeric_dtype(col) and not pd.api.types.is_bool_dtype(col):
        return col
    out = pd.to_numeric(col.where(~col.map(lambda v: isinstance(v, bool | np.bool_)), "x"),
                        errors="coerce")
    bad = out.isna() & col.notna() & (col.astype(str).str.strip() != "")
    if bad.any():
        where = table.loc[bad].iloc[0]
        number = where["number"] if "number" in table else None
        whole = isinstance(number, int | float | np.number) and float(number) % 1 == 0
        what = "a row" if number is None else (
            f"trial {int(number)}" if whole else f"trial {number!r}")
        raise SearchError(f"{what}: {column} = {where[column]!r} is not a number")
    return out.astype(float)


def benchmark_front(trials: pd.DataFrame, max_J: float, scenarios: Sequence[str | Path],
                    plant: str = DEFAULT_PLANT, executor: Executor | None = None,
                    cache_dir=None, cache: bool = True, progress: bool = False,
                    plant_params: str | Path | None = None,
                    space: str | None = None) -> pd.DataFrame:
    """Every completed trial of a single-scenario study with J against C2 at most ``max_J``
    there, run on other scenarios: does what is good on the benchmark hold elsewhere?

    Parameters
    ----------
    trials : pandas.DataFrame
        A :func:`~refrig.tuning.search.trials_table` (e.g. read back from
        ``rmpc_pid2018_trials.csv``) of a study.
    max_J : float
        Largest J against C2 on the study's scenario kept.
    scenarios : sequence
        Where the kept sets run (not the validation scenarios).
    plant_params : str or Path, optional
        A plant parameter file every run (C1 and C2 included) is on (:func:`evaluate_on`).
    space : str, optional
        The search space of the trials (default: :func:`~refrig.tuning.space.trials_space`
        finds it from the columns); the kept sets run on its controller, with all its
        dimensions (``rmpc-moves``'s move weights, ``rmpc-sci``'s settled condition).

    Returns
    -------
    pandas.DataFrame
        One row per kept trial, best first: ``number``, ``J_c2`` (the study's), ``median``
        and ``worst`` J against C2 over ``scenarios``, ``median_over_J``.
    """
    check_training_scenarios([str(s) for s in scenarios])
    space = trials_space(trials, space)
    kept, sets = front_sets(trials, max_J, space)
    controller = space_controller(space)
    table = evaluate_on(sets, scenarios, plant=plant, executor=executor, cache_dir=cache_dir,
                        cache=cache, progress=progress, plant_params=plant_params,
                        controllers=None if controller == "rmpc" else dict.fromkeys(sets,
                                                                                   controller))
    v = table["J_c2"].to_numpy(dtype=float)
    table = table.assign(J_c2=np.where(np.isfinite(v), v, np.inf))  # a failed run: the worst
    g = table.groupby("params", sort=False)["J_c2"]
    out = pd.DataFrame({"number": [int(k) for k in sets],
                        "J_c2": kept["J_c2"].to_numpy(dtype=float),
                        "median": g.median().reindex(list(sets)).to_numpy(),
                        "worst": g.max().reindex(list(sets)).to_numpy()})
    out["median_over_J"] = out["median"] / out["J_c2"]
    return out
