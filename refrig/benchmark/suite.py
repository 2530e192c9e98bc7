"""The benchmark suite for any controller: the study's scenarios, noise seeds and plant variants,
against C1 and C2, summarized (``refrig evaluate``).

A suite is a list of conditions (:class:`refrig.benchmark.uncertainty.Condition`), built by
:func:`suite_conditions` from

* scenario sets: ``pid2018``, ``capacity-stress``, ``validation`` (the 50 validation scenarios,
  seeds 1001-1050) or scenario files;
* a noise level and a number N of noise seeds: every scenario also runs under that noise at the
  seeds 1..N (the seeds of ``refrig benchmark --noise-seeds N``);
* a number V of plant variants: every scenario also runs clean on the variants of seeds 1..V
  (the stored files of the noise-and-mismatch study's test set, ``refrig data variants``).

:func:`evaluate` runs the controller and C1 and C2 in every condition (common random numbers:
the same noise and plant for all three) through the run cache, so an interrupted evaluation
resumes where it stopped; :func:`summarize_suite` gives, per kind of condition and reference,
the median J with a bootstrap interval, the 90th percentile, the worst, and the count below 1.
"""

from __future__ import annotations

__all__ = ["BOOTSTRAP_RESAMPLES", "MAX_VARIANTS", "SCENARIO_SETS", "evaluate",
           "expand_scenarios", "suite_conditions", "summarize_suite"]

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from refrig.benchmark.noise import NOISE_SEEDS_MAX, parse_noise
from refrig.benchmark.uncertainty import Condition, check_noise_pair, run_conditions, variant_file

#: The named scenario sets (a scenario file is accepted too).
SCENARIO_SETS = ("pid2018", "capacity-stress", "validation")
#: Most plant variants: the stored variant files of seeds 1..50.
MAX_VARIANTS = 50
#: Resamples of the bootstrap interval of the median (its 2.5 and 97.5 percentiles move by
#: less than 1 % of the interval's width between seeds of the resampling at this count).
BOOTSTRAP_RESAMPLES = 2000


def expand_scenarios(names: Sequence[str], field: str = "--scenarios") -> list[str]:
    """The scenarios of the named sets and files, in order, without repeats.

    Raises
    ------
    ValueError
        Naming ``field`` for an empty list or a name that is neither a set nor a file.
    """
    from refrig.benchmark.scenario import validation_scenarios

    if not names:
        raise ValueError(f"{field}: expected at least one of {', '.join(SCENARIO_SETS)} or a "
                         "scenario file")
    out: list[str] = []
    for name in names:
        if name == "validation":
            out += [str(p) for p in validation_scenarios()]
        elif name in SCENARIO_SETS:
            out.append(name)
        elif Path(name).is_file():
            out.append(str(Path(name).resolve()))
        else:
            raise ValueError(f"{field} {name!r}: not a scenario set ({', '.join(SCENARIO_SETS)}) "
                             "and no such scenario file")
    return list(dict.fromkeys(out))


def suite_conditions(scenarios: Sequence[str], noise=None, noise_seeds: int = 0,
                     plant_variants: int = 0) -> list[Condition]:
    """The conditions of a suite: every scenario clean, then under ``noise`` at the seeds
    1..``noise_seeds``, then clean on the variants 1..``plant_variants``.

    Raises
    ------
    ValueError
        For noise without seeds (or the reverse), or counts out of range.
    """
    if (noise is None) != (not noise_seeds):
        raise ValueError("--noise and --noise-seeds go together (a σ and at least one seed)")
    if not (isinstance(noise_seeds, int) and 0 <= noise_seeds <= NOISE_SEEDS_MAX):
        raise ValueError(f"--noise-seeds must be an integer in [0, {NOISE_SEEDS_MAX}], "
                         f"got {noise_seeds!r}")
    if not (isinstance(plant_variants, int) and 0 <= plant_variants <= MAX_VARIANTS):
        raise ValueError(f"--plant-variants must be an integer in [0, {MAX_VARIANTS}], got "
                         f"{plant_variants!r}")
    sigma = None
    if noise is not None:
        sigma = check_noise_pair(parse_noise(noise) if isinstance(noise, str) else noise,
                                 "--noise")
    out = [Condition(s) for s in scenarios]
    out += [Condition(s, sigma, seed) for seed in range(1, noise_seeds + 1) for s in scenarios]
    out += [Condition(s, plant_params=str(variant_file(v)))
            for v in range(1, plant_variants + 1) for s in scenarios]
    missing = sorted({c.plant_params for c in out if c.plant_params is not None
                      and not Path(c.plant_params).is_file()})
    if missing:
        raise ValueError(f"--plant-variants: {missing[0]} does not exist (run `refrig data "
                         "variants`)")
    return out


def summarize_suite(table: pd.DataFrame, label: str, seed: int = 0,
                    resamples: int = BOOTSTRAP_RESAMPLES) -> pd.DataFrame:
    """Per kind of condition (and ``all``) and reference: runs, failed, unreachable, the median
    J with its 95 % bootstrap interval (percentile method, ``resamples`` resamples of the runs,
    seeded), the 90th percentile, the worst and the count below 1."""
    mine = table[table["controller"] == label]
    rows = []
    groups = [("all", mine)] + [(k, g) for k, g in mine.groupby("kind", sort=False)]
    for kind, g in groups:
        held = g[~g["unreachable"]]
        for ref in ("c1", "c2"):
            j = held.loc[held["ok"], f"J_{ref}"].astype(float).to_numpy()
            row = {"kind": kind, "against": ref.upper(), "runs": len(g),
                   "failed": int((~held["ok"]).sum()), "unreachable": int(g["unreachable"].sum())}
            if j.size:
                # the same resamples for every group of the same size, so that one set of runs
                # gets one interval whichever rows were summarized before it, and the intervals
                # against C1 and C2 resample the same runs
                rng = np.random.default_rng(seed)
                idx = rng.integers(0, j.size, size=(resamples, j.size))
                boot = np.median(j[idx], axis=1)
                lo, hi = np.percentile(boot, [2.5, 97.5])
                row.update({"median": float(np.median(j)), "median_low": float(lo),
                            "median_high": float(hi), "p90": float(np.percentile(j, 90)),
                            "worst": float(j.max()), "below_1": int((j < 1).sum())})
            rows.append(row)
    return pd.DataFrame(rows)


def evaluate(controller: str, params: Mapping | None, conditions: Sequence[Condition], *,
             label: str | None = None, executor=None, cache_dir=None, cache: bool = True,
             progress: bool = True) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a registered controller on a suite: ``(per-run table, summary)``.

    The table is :func:`refrig.benchmark.uncertainty.run_conditions`'s (C1 and C2 rows
    included); the summary is :func:`summarize_suite`'s for the controller. ``cache=False``
    runs everything again (the run cache keys a controller by its registered name and
    parameters, not by the code of a class that changed under the same name).
    """
    label = label or controller
    table = run_conditions({label: (controller, dict(params or {}))}, conditions,
                           executor=executor, cache_dir=cache_dir, cache=cache,
                           progress=progress)
    return table, summarize_suite(table, label)
