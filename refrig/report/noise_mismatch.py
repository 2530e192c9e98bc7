"""The study of the chapter "Noise and model mismatch": every controller on the test conditions
of :mod:`refrig.benchmark.uncertainty`, stored under :data:`refrig.paths.NOISE_RESULTS_DIR` and
re-checked at build time.

Regenerate it (10 controllers on the 61 conditions of ``pid2018``, all but the nonlinear MPC on
the 50 validation scenarios under noise, the two stages of the noise design on them clean, and the
mechanism comparison, the nonlinear MPC's with and without its output biases also on the 50
variants; about 40 minutes, most of it the nonlinear MPC; run it in the background)::

    refrig data noise --workers 2

which writes ``noise_variants.csv`` (where each test variant starts on ``pid2018``, and the
segments in which it breaks the margin rule), ``noise_test_runs.csv`` (one row per controller
and condition, :func:`refrig.benchmark.uncertainty.run_conditions`),
``noise_validation_clean.csv`` (the controllers of :data:`VALIDATION_CLEAN` clean on the 50
validation scenarios), ``noise_mechanisms.csv`` (the mechanism comparison on ``pid2018``
clean and under the sensor noise at seeds 1-5) and ``noise_meta.json`` (the command, the
controllers and their parameter files with their SHA-256). :func:`recheck` re-runs a few stored
rows and compares them.
"""

from __future__ import annotations

__all__ = [
    "BEST",
    "CONTROLLERS",
    "MECHANISMS",
    "MECHANISMS_FILE",
    "META_FILE",
    "NO_VALIDATION",
    "RECHECK_COLUMNS",
    "RECHECK_RTOL",
    "RUNS_FILE",
    "VALIDATION_CLEAN",
    "VALIDATION_CLEAN_FILE",
    "VARIANTS_FILE",
    "VARIANT_MECHANISMS",
    "controller_params",
    "ended_at_s",
    "j_contributions",
    "j_table",
    "load_stored",
    "mechanism_conditions",
    "mechanism_table",
    "plot_input_activity",
    "plot_j_distributions",
    "recheck",
    "run_and_store",
    "validation_clean_conditions",
]

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.benchmark.uncertainty import (
    Condition,
    condition_of_row,
    run_conditions,
    set_conditions,
    summarize,
)
from refrig.paths import NOISE_RESULTS_DIR, REPO_ROOT, TUNING_RESULTS_DIR
from refrig.report import _stored

#: The controllers of the study, in table order: ``{label: (registered name, parameter file
#: relative to the repository or None for the defaults)}``.
CONTROLLERS: dict[str, tuple[str, str | None]] = {
    "c1": ("c1", None),
    "c2": ("c2", None),
    "rmpc": ("rmpc", None),
    "rmpc tuned": ("rmpc", str((TUNING_RESULTS_DIR / "rmpc_best.toml").relative_to(REPO_ROOT))),
    "rmpc-sci tuned": ("rmpc-sci",
                       str((TUNING_RESULTS_DIR / "rmpc-sci_best.toml").relative_to(REPO_ROOT))),
    "rmpc-fci": ("rmpc-fci", None),
    "ofmpc": ("ofmpc", None),
    "nmpc-of": ("nmpc-of", None),
    "ofmpc-adaptive": ("ofmpc-adaptive",
                       str((NOISE_RESULTS_DIR / "ofmpc-adaptive_best.toml").relative_to(REPO_ROOT))),
    # the two-stage design: ofmpc-adaptive's chosen parameters and the conditional integral on
    # the superheat searched on top of them (ofmpc-adaptive-ci, space ofmpc-adaptive-ci-superheat)
    "ofmpc-adaptive-sh": ("ofmpc-adaptive-ci", str(
        (NOISE_RESULTS_DIR / "ofmpc-adaptive-ci-superheat_best.toml").relative_to(REPO_ROOT))),
}

#: The study's best controller: the lowest mean J against C2 on the selection set among the
#: designs for noise (:func:`refrig.report.noise_designs.design_table`), a label of
#: :data:`CONTROLLERS`.
BEST = "ofmpc-adaptive-sh"

#: The controllers not run on the 50 validation scenarios under noise: the question of those
#: scenarios is whether the best linear controller's lead holds on schedules it was not chosen
#: on, and the nonlinear MPC, with the plant's equations and the measured disturbances, is the
#: reference, not a contender (its clean validation runs are in the beyond study).
NO_VALIDATION = ("nmpc-of",)

#: The controllers also run clean on the 50 validation scenarios: those whose clean runs there
#: no other stored study has (the other controllers' are the tuning and beyond studies',
#: :data:`refrig.report.conclusions.CLEAN_VALIDATION`): the noise design's two stages. Their
#: clean J on ``pid2018`` is one schedule; these runs say whether the clean price is that
#: schedule's.
VALIDATION_CLEAN = ("ofmpc-adaptive", "ofmpc-adaptive-sh")

#: What each mechanism buys: ``{label: (controller label of CONTROLLERS, changed options)}``,
#: run on :func:`mechanism_conditions`. The first group takes one mechanism away from the
#: noise-designed controller at a time (without the integral it is ``ofmpc-adaptive``'s chosen
#: parameters: ``K_I = (0, 0)`` gives its runs bit for bit); the second adds them to the tuned
#: RMPC one by one.
MECHANISMS: dict[str, tuple[str, dict]] = {
    "ofmpc-adaptive-sh": ("ofmpc-adaptive-sh", {}),
    "  no superheat integral": ("ofmpc-adaptive-sh", {"K_I": (0.0, 0.0)}),
    "  filter fixed at the sensor σ": ("ofmpc-adaptive-sh", {"noise_window": 0}),
    "  filter fixed at σ = 0.01": ("ofmpc-adaptive-sh",
                                   {"noise_window": 0, "sigma_y": (0.01, 0.01)}),
    "  no move weight": ("ofmpc-adaptive-sh", {"W_du": None}),
    "rmpc tuned": ("rmpc tuned", {}),
    "  + Kalman filter": ("rmpc tuned", {"estimator": "kalman"}),
    "  + Kalman filter, filtered condition": ("rmpc tuned",
                                              {"estimator": "kalman", "ci_filter_s": 5.0}),
    "nmpc-of": ("nmpc-of", {}),
    # the plain form: no bias states, the EKF designed for 0.01 (tests/test_nmpc.py: on the
    # nominal plant, clean, the same runs as nmpc's defaults)
    "  no output biases (nmpc)": ("nmpc-of", {"sigma_dy": (0.0, 0.0), "ekf_r": (0.01, 0.01)}),
}

#: The mechanisms also run on the test set's plant variants: what the nonlinear MPC's output
#: biases buy is seen on a plant that differs from its equations.
VARIANT_MECHANISMS = ("nmpc-of", "  no output biases (nmpc)")

RUNS_FILE = NOISE_RESULTS_DIR / "noise_test_runs.csv"
VALIDATION_CLEAN_FILE = NOISE_RESULTS_DIR / "noise_validation_clean.csv"
MECHANISMS_FILE = NOISE_RESULTS_DIR / "noise_mechanisms.csv"
META_FILE = NOISE_RESULTS_DIR / "noise_meta.json"
#: Where the test set's variants start on pid2018 and how many segments break the margin rule
#: on each (:func:`refrig.report.plant_variants.variant_starts_table`).
VARIANTS_FILE = NOISE_RESULTS_DIR / "noise_variants.csv"
#: Columns :func:`recheck` compares.
RECHECK_COLUMNS = ("J_c1", "J_c2", "J_c2_measured", "IAVU2", "solver_failures")
#: Relative tolerance of the re-check: the runs are deterministic, so a stored number and a
#: re-run agree to the last digits written; 1e-6 leaves room for the CSV's rounding only.
RECHECK_RTOL = 1e-6


def controller_params(label: str, controllers: Mapping = CONTROLLERS) -> tuple[str, dict]:
    """``(registered name, parameters)`` of a study controller (its file read and checked)."""
    from refrig.benchmark.registry import controller_options
    from refrig.control.parameters import read_params

    name, path = controllers[label]
    if path is None:
        return name, {}
    return name, read_params(REPO_ROOT / path, name, controller_options(name))


def ended_at_s(rows: pd.DataFrame) -> pd.Series:
    """When each run of ``rows`` that ended early stopped (s): the time its error names
    (``plant left its valid region in the step from t = 844 s``); only the failed runs."""
    failed = rows.loc[~rows["ok"].astype(bool), "error"].astype(str)
    return failed.str.extract(r"step from t = ([0-9.]+) s")[0].astype(float)


def mechanism_conditions(variants: bool = False) -> list[Condition]:
    """``pid2018`` clean and under the sensor noise at the test set's noise seeds; with
    ``variants``, on the test set's plant variants instead."""
    kinds = ("variant",) if variants else ("clean", "sensor")
    return set_conditions("test", kinds=kinds, validation=False)


def validation_clean_conditions() -> list[Condition]:
    """The 50 validation scenarios, clean, on the nominal plant (the scenarios the test set runs
    under the sensor noise, :func:`refrig.benchmark.uncertainty.set_conditions`)."""
    from refrig.benchmark.scenario import validation_scenarios

    return [Condition(str(path)) for path in validation_scenarios()]


def _mechanism_entries(labels: Sequence[str] = tuple(MECHANISMS)) -> dict[str, tuple[str, dict]]:
    out = {}
    for label in labels:
        base, changes = MECHANISMS[label]
        name, params = controller_params(base)
        out[label] = (name, {**params, **changes})
    return out


def run_and_store(workers: int = 2, labels: Sequence[str] | None = None, cache_dir=None,
                  folder: str | Path = NOISE_RESULTS_DIR, command: str = "") -> pd.DataFrame:
    """Run the study on the test set and the mechanism comparison, and store both.

    Returns the summary (:func:`refrig.benchmark.uncertainty.summarize`) of the test runs.
    """
    from refrig.benchmark.sweeps import LazyProcessPool
    from refrig.files import file_sha256, write_text_atomic

    labels = list(CONTROLLERS) if labels is None else list(labels)
    unknown = [lab for lab in labels if lab not in CONTROLLERS]
    if unknown:
        raise ValueError(f"controllers {unknown} are not in the study (allowed: "
                         f"{', '.join(CONTROLLERS)})")
    entries = {lab: controller_params(lab) for lab in labels}
    fast = {lab: e for lab, e in entries.items() if lab not in NO_VALIDATION}
    pool = LazyProcessPool(workers)
    try:
        runs = run_conditions(entries, set_conditions("test", validation=False),
                              executor=pool, cache_dir=cache_dir)
        val = run_conditions(fast, [c for c in set_conditions("test")
                                    if c.scenario != "pid2018"],
                             executor=pool, cache_dir=cache_dir)
        runs = pd.concat([runs, val], ignore_index=True)
        clean_val = run_conditions({lab: e for lab, e in entries.items()
                                    if lab in VALIDATION_CLEAN},
                                   validation_clean_conditions(), executor=pool,
                                   cache_dir=cache_dir)
        mech = run_conditions(_mechanism_entries(), mechanism_conditions(), executor=pool,
                              cache_dir=cache_dir)
        mech_var = run_conditions(_mechanism_entries(VARIANT_MECHANISMS),
                                  mechanism_conditions(variants=True), executor=pool,
                                  cache_dir=cache_dir)
    finally:
        pool.shutdown()
    mech = pd.concat([mech, mech_var], ignore_index=True)
    mech = mech[mech["controller"].isin(list(MECHANISMS))]
    from refrig.benchmark.scenario import load_scenario
    from refrig.benchmark.uncertainty import VARIANT_SEEDS
    from refrig.report.plant_variants import variant_starts_table

    variants = variant_starts_table(load_scenario("pid2018"), VARIANT_SEEDS["test"])
    files = {lab: path for lab, (_, path) in CONTROLLERS.items() if path and lab in labels}
    meta = {"study": "noise-and-mismatch", "command": command or "refrig data noise",
            "not_on_validation": [lab for lab in labels if lab in NO_VALIDATION],
            "clean_on_validation": [lab for lab in labels if lab in VALIDATION_CLEAN],
            "controllers": {lab: {"name": CONTROLLERS[lab][0], "params": CONTROLLERS[lab][1],
                                  "sha256": (file_sha256(REPO_ROOT / files[lab])
                                             if lab in files else None)}
                            for lab in labels},
            "mechanisms": {lab: {"base": b, "changes": {k: v for k, v in c.items()}}
                           for lab, (b, c) in MECHANISMS.items()}}
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    # every file is written after all the runs, so a failure leaves the stored study whole
    write_text_atomic(runs.to_csv(index=False, float_format="%.10g"), folder / RUNS_FILE.name)
    write_text_atomic(clean_val.to_csv(index=False, float_format="%.10g"),
                      folder / VALIDATION_CLEAN_FILE.name)
    write_text_atomic(mech.to_csv(index=False, float_format="%.10g"),
                      folder / MECHANISMS_FILE.name)
    write_text_atomic(variants.to_csv(float_format="%.10g"), folder / VARIANTS_FILE.name)
    write_text_atomic(json.dumps(meta, indent=2) + "\n", folder / META_FILE.name)
    return summarize(runs)


def load_stored(folder: str | Path = NOISE_RESULTS_DIR) -> dict:
    """The stored study: ``{"runs", "validation_clean", "mechanisms", "variants"}`` tables and
    its ``"meta"``."""
    folder = Path(folder)
    return {"runs": pd.read_csv(folder / RUNS_FILE.name),
            "validation_clean": pd.read_csv(folder / VALIDATION_CLEAN_FILE.name),
            "mechanisms": pd.read_csv(folder / MECHANISMS_FILE.name),
            "variants": pd.read_csv(folder / VARIANTS_FILE.name, index_col=0),
            "meta": json.loads((folder / META_FILE.name).read_text())}


def recheck(stored: pd.DataFrame, picks: Sequence[tuple[str, int]],
            controllers: Mapping | None = None) -> pd.DataFrame:
    """Re-run stored rows and compare them.

    Parameters
    ----------
    stored : DataFrame
        The stored runs (:func:`load_stored`) or mechanism rows.
    picks : sequence of (label, row index)
        The rows to re-run: a controller label and the index of the row in ``stored``.
    controllers : mapping, optional
        ``{label: (name, params)}`` for labels that are neither in :data:`CONTROLLERS` nor in
        :data:`MECHANISMS`.

    Returns
    -------
    DataFrame
        One row per pick and column of :data:`RECHECK_COLUMNS`: stored, fresh, and whether
        they agree to :data:`RECHECK_RTOL`.
    """
    rows = []
    for label, index in picks:
        row = stored.loc[index]
        if row["controller"] != label:
            raise ValueError(f"row {index} is {row['controller']!r}, not {label!r}")
        cond = condition_of_row(row.to_dict())
        entry = ((controllers or {}).get(label)
                 or (_mechanism_entries()[label] if label in MECHANISMS
                     else controller_params(label)))
        fresh = _stored.rerun(label, entry, cond)
        for col in RECHECK_COLUMNS:
            a, b = float(row[col]), float(fresh[col])
            same = (np.isnan(a) and np.isnan(b)) or bool(
                np.isclose(a, b, rtol=RECHECK_RTOL, atol=1e-12))
            rows.append({"controller": label, "kind": cond.kind, "scenario": row["scenario"],
                         "seed": cond.seed, "variant": cond.variant, "column": col,
                         "stored": a, "fresh": b, "agree": same})
    return pd.DataFrame(rows)


def mechanism_table(mech: pd.DataFrame) -> pd.DataFrame:
    """The mechanism comparison, one row per :data:`MECHANISMS` label: J against C2 clean and
    under the sensor noise, J against C1 under noise, and the compressor's variation relative to
    C1's under noise (means over the noise seeds); for the labels run on the variants
    (:data:`VARIANT_MECHANISMS`), the median J against C2 over the variants whose run ended
    (NaN for the others) and the number of runs that ended early (None for the others)."""
    rows = []
    for label in MECHANISMS:
        g = mech[mech["controller"] == label]
        clean, noisy = g[g["kind"] == "clean"], g[g["kind"] == "sensor"]
        var = g[(g["kind"] == "variant") & ~g["unreachable"].astype(bool)]
        rows.append({"controller": label, "J vs C2, clean": float(clean["J_c2"].mean()),
                     "J vs C2, noise": float(noisy["J_c2"].mean()),
                     "J vs C1, noise": float(noisy["J_c1"].mean()),
                     "IAVU of N / C1's, noise": float(noisy["RIAVU2_c1"].mean()),
                     "J vs C2, variants": (
                         float(var.loc[var["ok"].astype(bool), "J_c2"].median()) if len(var)
                         else np.nan),
                     "variants ended early": (int((~var["ok"].astype(bool)).sum())
                                              if len(var) else None)})
    table = pd.DataFrame(rows).set_index("controller")
    # a count, blank where the mechanism did not run on the variants (not a float column)
    table["variants ended early"] = pd.Series([r["variants ended early"] for r in rows],
                                              index=table.index, dtype=object)
    return table


def j_contributions(runs: pd.DataFrame, labels: Sequence[str], against: str = "c2",
                    kind: str = "clean", scenario: str = "pid2018") -> pd.DataFrame:
    """Where each controller's J of one condition comes from: its relative entries against
    ``against`` and each entry's share of J.

    Parameters
    ----------
    runs : pandas.DataFrame
        Rows of :func:`refrig.benchmark.uncertainty.run_conditions` (the raw indices
        ``IAE1`` ... ``IAVU2`` on the true outputs).
    labels : sequence of str
        The controllers (``controller`` column).
    against : str
        The reference controller's label.
    kind, scenario : str
        The condition: exactly one run of each controller must match it (a clean one, or a
        single noise seed or variant is not told apart here).

    Returns
    -------
    pandas.DataFrame
        Indexed by the relative entries (``RIAE1`` ... ``RIAVU2``); column ``weight`` (the
        entry's weight in J, :data:`refrig.benchmark.indices.WEIGHTS`), and per label the ratio
        (``label``) and the share of J, ``label: share`` = ``w_k R_k / sum w`` (the shares sum
        to J).

    Raises
    ------
    ValueError
        If a controller has not exactly one run of the condition.
    """
    from refrig.benchmark.indices import ratio, weight_of

    part = runs[(runs["kind"] == kind) & (runs["scenario"] == scenario)]

    def one(label):
        rows = part[part["controller"] == label]
        if len(rows) != 1:
            raise ValueError(f"{label!r} has {len(rows)} runs of kind {kind!r} on {scenario!r}; "
                             "expected exactly one")
        return rows.iloc[0]

    ref = one(against)
    keys = [k for k in runs.columns if k.startswith(("IAE", "ITAE", "IAVU"))
            and pd.notna(ref[k])]
    entries = [f"R{k}" for k in keys]
    weights = np.array([weight_of(e) for e in entries])
    out = pd.DataFrame({"weight": weights}, index=pd.Index(entries, name="entry"))
    for label in labels:
        row = one(label)
        rel = np.array([ratio(float(row[k]), float(ref[k])) for k in keys])
        out[label] = rel
        out[f"{label}: share"] = weights * rel / weights.sum()
    return out


def j_table(runs: pd.DataFrame, value: str = "J_c2", kinds: Sequence[str] | None = None,
            scenario: str | None = "pid2018") -> pd.DataFrame:
    """Controllers by kind of condition: mean ± std of ``value`` (text), over the reachable
    runs of ``scenario`` (None: every scenario)."""
    part = runs if scenario is None else runs[runs["scenario"] == scenario]
    summ = summarize(part, value)
    summ["cell"] = [f"{m:.3f} ± {s:.3f}" if n > 1 else f"{m:.3f}"
                    for m, s, n in zip(summ["mean"], summ["std"], summ["runs"] - summ["unreachable"],
                                       strict=True)]
    table = summ.pivot(index="controller", columns="kind", values="cell")
    order = [c for c in dict.fromkeys(runs["controller"]) if c in table.index]
    cols = [k for k in (kinds or ("clean", "sensor", "sensor-4x", "variant")) if k in table]
    return table.loc[order, cols]


def plot_j_distributions(runs: pd.DataFrame, value: str = "J_c2",
                         labels: Sequence[str] | None = None):
    """Box plots of ``value`` per controller: one panel per kind of condition (the validation
    scenarios under noise as a panel of their own). Returns the figure."""
    import matplotlib.pyplot as plt

    panels = [("clean", "pid2018", "clean pid2018"),
              ("sensor", "pid2018", "sensor noise, pid2018 (5 seeds)"),
              ("sensor-4x", "pid2018", "4× sensor noise, pid2018 (5 seeds)"),
              ("variant", "pid2018", "plant variants, pid2018 (50)"),
              ("sensor", "validation", "sensor noise, 50 validation scenarios")]
    labels = [c for c in dict.fromkeys(runs["controller"]) if c not in ("c2",)] \
        if labels is None else list(labels)
    fig, axes = plt.subplots(1, len(panels), figsize=(15, 4.2), sharey=True)
    for ax, (kind, where, title) in zip(axes, panels, strict=True):
        part = runs[(runs["kind"] == kind) & ~runs["unreachable"]]
        part = part[part["scenario"] == "pid2018"] if where == "pid2018" else \
            part[part["scenario"] != "pid2018"]
        data = [part.loc[part["controller"] == lab, value].dropna().to_numpy() for lab in labels]
        ax.boxplot(data, orientation="horizontal", whis=(0, 100), widths=0.6)
        ax.set_yticks(range(1, len(labels) + 1), labels)
        ax.axvline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(f"{value.replace('_', ' vs ').replace('c2', 'C2').replace('c1', 'C1')}")
    axes[0].invert_yaxis()
    fig.tight_layout()
    return fig


def plot_input_activity(records: Mapping[str, pd.DataFrame], window_s=(0.0, 1200.0)):
    """Compressor speed over time for the given records (``{label: record}``). Returns the
    figure."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.2))
    for label, rec in records.items():
        sel = (rec["t"] >= window_s[0]) & (rec["t"] <= window_s[1])
        ax.plot(rec.loc[sel, "t"], rec.loc[sel, "u2"], lw=0.8, label=label)
    ax.set_xlabel("t, s")
    ax.set_ylabel("N, Hz")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig
