"""The study's answers: one table of every headline controller in every setting, from the stored studies.

The closing chapter asks four questions of the study (does the paper's controller beat the
baselines on an open plant; what it needs to generalize; what goes beyond it; what survives
noise and mismatch) and answers them from the numbers the earlier chapters computed and stored.
:func:`headline_table` gathers those numbers in one place, each from the study that made it:

- clean ``pid2018`` and, under the sensor noise, ``pid2018`` (five seeds), the 50 validation
  scenarios (one seed each) and the 50 plant variants: the noise-and-mismatch study
  (:mod:`refrig.report.noise_mismatch`, ``data/results/noise/``), its test set;
- the 50 validation scenarios clean: the tuning study's validation runs for the paper's, the
  tuned ``rmpc``'s and the tuned ``rmpc-sci``'s parameters (``data/results/tuning/``) and the
  beyond study for C1 and the controllers with their defaults (``data/results/beyond/``).

Nothing is recomputed here: each chapter that made a number re-checks its stored study at build
time, and the closing chapter re-checks that this table agrees with a fresh run of ``pid2018``.
A setting a controller was not run in is left empty (NaN), never filled.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from refrig.benchmark.scenario import VALIDATION_SEEDS
from refrig.paths import BEYOND_RESULTS_DIR, NOISE_RESULTS_DIR, TUNING_RESULTS_DIR

__all__ = ["BOUND_FORMS", "CLEAN_VALIDATION", "HEADLINE", "HEADLINE_COLUMNS", "QUESTIONS",
           "ValidationJ", "against_bound", "headline_table", "validation_j", "validation_runs",
           "validation_table"]

#: The study's questions, in the order the closing chapter answers them.
QUESTIONS = (
    "Does the paper's controller beat the baselines on an open re-creation of the plant?",
    "What does it need to keep its lead on schedules it was not tuned on?",
    "What do the controllers a control engineer would put beside it add?",
    "What survives sensor noise and a plant that differs from the model?",
)

#: Where each controller of the noise study (its labels) was run clean on the validation
#: scenarios: ``("tuning", file, params)`` (the tuning study's validation runs of that parameter
#: set), ``("beyond", controller)`` (the beyond study's, defaults) or ``("noise", label,
#: "clean")`` (the noise study's own clean runs there,
#: :data:`refrig.report.noise_mismatch.VALIDATION_CLEAN`); None: not run there clean.
CLEAN_VALIDATION: dict[str, tuple | None] = {
    "c1": ("beyond", "c1"),
    "c2": ("beyond", "c2"),
    "rmpc": ("tuning", "validation.csv", "paper"),
    "rmpc tuned": ("tuning", "validation.csv", "tuned"),
    "rmpc-sci tuned": ("tuning", "validation_sci.csv", "tuned"),
    "rmpc-fci": ("beyond", "rmpc-fci"),
    "ofmpc": ("beyond", "ofmpc"),
    "nmpc-of": None,
    "ofmpc-adaptive": ("noise", "ofmpc-adaptive", "clean"),
    "ofmpc-adaptive-sh": ("noise", "ofmpc-adaptive-sh", "clean"),
}

#: The headline controllers: ``{label: (label in the noise study, clean validation source)}``
#: (the source as in :data:`CLEAN_VALIDATION`).
HEADLINE: dict[str, tuple[str, tuple | None]] = {
    label: (name, CLEAN_VALIDATION[name]) for label, name in (
        ("C1", "c1"), ("rmpc, the paper's parameters", "rmpc"), ("rmpc, tuned", "rmpc tuned"),
        ("rmpc-sci, tuned", "rmpc-sci tuned"), ("ofmpc", "ofmpc"),
        ("ofmpc-adaptive", "ofmpc-adaptive"), ("ofmpc-adaptive-sh", "ofmpc-adaptive-sh"),
        ("nmpc-of", "nmpc-of"))
}

#: The columns of :func:`headline_table`: J against C2 unless said otherwise.
HEADLINE_COLUMNS = (
    "pid2018 clean", "pid2018 clean vs C1", "validation clean: median", "validation clean: < 1",
    "pid2018 noise: mean", "pid2018 noise vs C1: mean", "validation noise: median",
    "validation noise: < 1", "variants: median", "variants: < 1",
)


def _median_and_count(values: pd.Series) -> tuple[float, float]:
    """Median and count below 1 of the finite values; NaN, NaN if there are none."""
    v = values.astype(float).to_numpy()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    return float(np.median(v)), float(np.sum(v < 1))


class ValidationJ(NamedTuple):
    """A controller's J over the validation scenarios (no unit; below 1 is better).

    Attributes
    ----------
    median : float
        Median J over the runs that completed (NaN if none did).
    below_1 : int
        Number of runs with J < 1 (a run that ended early has no J and is not counted).
    runs : int
        Number of runs (the 50 validation scenarios, or fewer if the study ran fewer).
    """

    median: float
    below_1: int
    runs: int


def validation_runs(source: tuple, against: str = "C2", *,
                    tuning_dir: str | Path = TUNING_RESULTS_DIR,
                    beyond_dir: str | Path = BEYOND_RESULTS_DIR,
                    noise_dir: str | Path = NOISE_RESULTS_DIR) -> pd.Series:
    """A controller's J on each validation scenario, from a stored study (nothing is run).

    Parameters
    ----------
    source : tuple
        Which stored runs: ``("tuning", file, params)`` (a validation file of the tuning study,
        e.g. ``("tuning", "validation.csv", "paper")``), ``("beyond", controller)`` (the beyond
        study's runs with a controller's defaults), ``("noise", controller)`` (the noise
        study's runs under the sensor noise, its controller labels, e.g. ``"rmpc tuned"``) or
        ``("noise", controller, "clean")`` (its clean runs of the validation scenarios).
    against : {"C2", "C1"}
        The baseline J is relative to.
    tuning_dir, beyond_dir, noise_dir : str or Path
        Where the studies are stored.

    Returns
    -------
    pandas.Series
        J (no unit) indexed by scenario name (``seed-1001``, ...); NaN for a run that ended
        early; empty for a controller the study ran, but not on the validation scenarios.

    Raises
    ------
    ValueError
        If ``against`` is not C1 or C2, ``source`` names no study, or the study has no run at
        all of the controller or parameter set it names.
    """
    if against not in ("C1", "C2"):
        raise ValueError(f"against must be 'C1' or 'C2', not {against!r}")
    col = f"J_{against.lower()}"
    validation = [f"seed-{s}" for s in VALIDATION_SEEDS]
    kind = source[0] if source else None
    if kind == "tuning" and len(source) == 3:
        table = pd.read_csv(Path(tuning_dir) / source[1])
        named = table[table["params"] == source[2]]
        rows = named[named["scenario"].isin(validation)]
    elif kind == "beyond" and len(source) == 2:
        runs = pd.read_csv(Path(beyond_dir) / "beyond_runs.csv")
        named = runs[runs["controller"] == source[1]]
        rows = named[named["scenario"].isin(validation)]
        rows = rows.rename(columns={"J_vs_C2": "J_c2", "J_vs_C1": "J_c1"})
    elif kind == "noise" and (len(source) == 2 or tuple(source[2:]) == ("clean",)):
        # under noise: the test set's runs; clean: the study's own clean validation runs (the
        # names of noise_mismatch.RUNS_FILE and VALIDATION_CLEAN_FILE, spelled here so that
        # reading a table does not import the study's runner)
        setting, name = (("sensor", "noise_test_runs.csv") if len(source) == 2
                         else ("clean", "noise_validation_clean.csv"))
        runs = pd.read_csv(Path(noise_dir) / name)
        named = runs[runs["controller"] == source[1]]
        rows = named[(named["kind"] == setting) & named["scenario"].isin(validation)]
    else:
        raise ValueError(f"source must be ('tuning', file, params), ('beyond', controller), "
                         f"('noise', controller) or ('noise', controller, 'clean'), not "
                         f"{source!r}")
    if named.empty:
        what = source[2] if kind == "tuning" else source[1]
        raise ValueError(f"the stored study has no run of {what!r} (source {source!r})")
    if rows["scenario"].duplicated().any():
        raise ValueError(f"the stored study has two runs of one validation scenario (source "
                         f"{source!r})")
    return rows.set_index("scenario")[col].astype(float).rename(col)


def validation_j(source: tuple, against: str = "C2", **dirs) -> ValidationJ:
    """A controller's median J over the validation scenarios and its count below 1, from a
    stored study (nothing is run).

    Parameters
    ----------
    source, against, **dirs
        As for :func:`validation_runs`.

    Returns
    -------
    ValidationJ
        ``runs`` is 0 (and ``median`` NaN) for a controller the study ran, but not on the
        validation scenarios.

    Raises
    ------
    ValueError
        As :func:`validation_runs`.
    """
    j = validation_runs(source, against, **dirs)
    # a controller the study ran, but not on the validation scenarios: runs = 0, median NaN
    median, below = _median_and_count(j)
    return ValidationJ(median, int(below) if np.isfinite(below) else 0, len(j))


def validation_table(names: Sequence[str], against: str = "C2", **dirs) -> pd.DataFrame:
    """Median J and count below 1 over the validation scenarios, clean and under the sensor
    noise, of controllers of the noise study, to set beside their ``pid2018`` J.

    Parameters
    ----------
    names : sequence of str
        Labels of the noise study (keys of :data:`CLEAN_VALIDATION`).
    against : {"C2", "C1"}
        The baseline J is relative to.
    **dirs
        ``tuning_dir``, ``beyond_dir``, ``noise_dir`` as for :func:`validation_j`.

    Returns
    -------
    pandas.DataFrame
        Indexed by ``names``; columns ``validation clean: median``, ``validation clean: < 1``,
        ``validation noise: median``, ``validation noise: < 1``; NaN in a setting the
        controller was not run in (the counts are then NaN too, not 0).

    Raises
    ------
    ValueError
        If a name is not a controller of the noise study.
    """
    unknown = [n for n in names if n not in CLEAN_VALIDATION]
    if unknown:
        raise ValueError(f"names {unknown} are not controllers of the noise study "
                         f"({list(CLEAN_VALIDATION)})")
    rows = {}
    for name in names:
        row = {}
        for setting, source in (("clean", CLEAN_VALIDATION[name]), ("noise", ("noise", name))):
            v = validation_j(source, against, **dirs) if source is not None else None
            run = v is not None and v.runs > 0
            row[f"validation {setting}: median"] = v.median if run else np.nan
            row[f"validation {setting}: < 1"] = float(v.below_1) if run else np.nan
        rows[name] = row
    return pd.DataFrame.from_dict(rows, orient="index")


def _clean_validation(source: tuple | None, **dirs) -> tuple[float, float]:
    if source is None:
        return float("nan"), float("nan")
    v = validation_j(source, **dirs)
    return v.median, float(v.below_1)


def headline_table(noise_dir: str | Path = NOISE_RESULTS_DIR,
                   tuning_dir: str | Path = TUNING_RESULTS_DIR,
                   beyond_dir: str | Path = BEYOND_RESULTS_DIR) -> pd.DataFrame:
    """Every headline controller (:data:`HEADLINE`) in every setting (:data:`HEADLINE_COLUMNS`).

    Returns
    -------
    pandas.DataFrame
        Indexed by the labels of :data:`HEADLINE`; J against C2 unless a column says C1; the
        counts are of the 50 scenarios or variants (a variant that cannot hold the scenario
        is left out, a run that ended early counts as not below 1). NaN where the controller
        was not run in that setting.
    """
    noise_dir, tuning_dir, beyond_dir = Path(noise_dir), Path(tuning_dir), Path(beyond_dir)
    runs = pd.read_csv(noise_dir / "noise_test_runs.csv")
    rows = {}
    for label, (name, source) in HEADLINE.items():
        g = runs[runs["controller"] == name]
        pid = g[g["scenario"] == "pid2018"]
        clean = pid[pid["kind"] == "clean"]
        noise = pid[pid["kind"] == "sensor"]
        val_noise = g[(g["kind"] == "sensor") & (g["scenario"] != "pid2018")]
        variants = pid[(pid["kind"] == "variant") & ~pid["unreachable"].astype(bool)]
        # a run that ended early has no J: it is not below 1, and it is not in the median
        row = {"pid2018 clean": float(clean["J_c2"].iloc[0]) if len(clean) else np.nan,
               "pid2018 clean vs C1": float(clean["J_c1"].iloc[0]) if len(clean) else np.nan,
               "pid2018 noise: mean": float(noise["J_c2"].mean()) if len(noise) else np.nan,
               "pid2018 noise vs C1: mean": float(noise["J_c1"].mean()) if len(noise) else np.nan}
        row["validation clean: median"], row["validation clean: < 1"] = _clean_validation(
            source, tuning_dir=tuning_dir, beyond_dir=beyond_dir, noise_dir=noise_dir)
        row["validation noise: median"], row["validation noise: < 1"] = (
            _median_and_count(val_noise["J_c2"]) if len(val_noise) else (np.nan, np.nan))
        row["variants: median"], row["variants: < 1"] = _median_and_count(variants["J_c2"])
        rows[label] = row
    return pd.DataFrame.from_dict(rows, orient="index")[list(HEADLINE_COLUMNS)]


#: The forms of ``bound`` (:mod:`refrig.benchmark.bound`) the closing chapter runs on clean
#: ``pid2018``: label -> options. The first is the estimate of the best J; the others take away
#: its preview of the schedule, its long horizon, or both (the last is nmpc's knowledge and
#: horizon with a cost matched to J).
BOUND_FORMS: dict[str, dict] = {
    "bound": {},
    "bound, 10-s horizon": {"N_p_s": 10.0},
    "bound without preview": {"preview": False},
    "bound without preview, 10-s horizon": {"preview": False, "N_p_s": 10.0},
}


def against_bound(J: Mapping[str, float], bound_J: Mapping[str, float]) -> pd.DataFrame:
    """Controllers' J beside the bound's forms: J against C2, and J divided by the bound's J and
    by the J of the bound without preview (what a controller that sees only the present can
    hope for).

    Parameters
    ----------
    J : mapping
        Label -> J against C2 of each controller.
    bound_J : mapping
        Label -> J against C2 of each form of :data:`BOUND_FORMS` (all of them).

    Returns
    -------
    pandas.DataFrame
        The bound's forms first, then the controllers in the order given.
    """
    missing = [k for k in BOUND_FORMS if k not in bound_J]
    if missing:
        raise ValueError(f"bound_J lacks the form(s) {missing}")
    rows = {**{k: float(bound_J[k]) for k in BOUND_FORMS}, **{k: float(v) for k, v in J.items()}}
    best, causal = rows["bound"], rows["bound without preview"]
    return pd.DataFrame({"J against C2": rows,
                         "÷ bound": {k: v / best for k, v in rows.items()},
                         "÷ bound without preview": {k: v / causal for k, v in rows.items()}})
