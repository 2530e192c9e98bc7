"""The conditions a controller is judged on beyond the clean nominal plant, in three disjoint sets.

A condition is one closed-loop run's circumstances: a scenario, the measurement noise (none, or a
level at a seed) and the plant (the nominal one, or the variant of a seed,
:mod:`refrig.plant.variants`). Every controller of a comparison runs every condition, C1 and C2
included, so the noise of a seed is the same for all of them (common random numbers) and a
variant is the same plant for all of them; J of a condition divides by C1's or C2's run of the
same condition.

**Three sets**, disjoint in scenarios, noise seeds and variant seeds, so that nothing is judged on
what it was chosen on:

``training`` (what a search minimizes over)
    The training scenarios of seeds 2001-2004 (:data:`~refrig.benchmark.scenario.TRAINING_SEEDS`),
    each clean and under the ``sensor`` noise at seeds 101 and 102, and the i-th of them clean
    on the variant of seed 100 + i (16 runs per controller).
``selection`` (what chooses among a search's best candidates)
    The training-family scenarios of seeds 2009-2012 in the same pattern, with noise seeds 201
    and 202 and the variants of seeds 201-204.
``test`` (what the book reports; nothing is chosen on it)
    ``pid2018`` clean, under the ``sensor`` noise and under 4 times that noise at seeds 1-5, on
    the variants of seeds 1-50 (clean), and the 50 validation scenarios (seeds 1001-1050) under
    the ``sensor`` noise, each at the noise seed equal to its scenario's seed.

The variants are files (``refrig data variants`` writes them to
:data:`refrig.paths.PLANT_VARIANTS_DIR`, one per seed of the three sets), since a run names its
plant by a parameter file (:attr:`refrig.benchmark.sweeps.RunSpec.plant_params`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from refrig.benchmark.noise import NOISE_LEVELS
from refrig.benchmark.scenario import TRAINING_SEEDS, VALIDATION_SEEDS, validation_scenarios
from refrig.benchmark.sweeps import DEFAULT_PLANT, RunOutcome, RunSpec, run_many
from refrig.paths import PLANT_VARIANTS_DIR, TRAINING_SCENARIOS_DIR

__all__ = [
    "CONDITION_KINDS",
    "NOISE_SEEDS",
    "SCENARIO_SEEDS",
    "SETS",
    "VARIANT_SEEDS",
    "Condition",
    "check_variant_files",
    "run_conditions",
    "set_conditions",
    "summarize",
    "variant_file",
    "write_variant_files",
]

#: The kinds of condition: clean nominal, sensor noise, 4x sensor noise, a variant (clean).
CONDITION_KINDS = ("clean", "sensor", "sensor-4x", "variant")
#: The sets, in the order they are used.
SETS = ("training", "selection", "test")
#: Noise seeds of each set (the test set's validation scenarios add one seed each: their own).
NOISE_SEEDS = {"training": (101, 102), "selection": (201, 202), "test": (1, 2, 3, 4, 5)}
#: Variant seeds of each set.
VARIANT_SEEDS = {"training": (101, 102, 103, 104), "selection": (201, 202, 203, 204),
                 "test": tuple(range(1, 51))}
#: Scenario seeds of the training and selection sets (training-family files); the test set runs
#: ``pid2018`` and the validation family.
SCENARIO_SEEDS = {"training": TRAINING_SEEDS[:4], "selection": TRAINING_SEEDS[-4:]}


@dataclass(frozen=True)
class Condition:
    """One run's circumstances.

    Attributes
    ----------
    kind : str
        One of :data:`CONDITION_KINDS`.
    scenario : str
        A scenario name or file.
    seed : int, optional
        The noise seed (noisy kinds).
    variant : int, optional
        The variant seed (kind ``'variant'``).
    """

    kind: str
    scenario: str
    seed: int | None = None
    variant: int | None = None

    def __post_init__(self):
        if self.kind not in CONDITION_KINDS:
            raise ValueError(f"kind must be one of {CONDITION_KINDS}, got {self.kind!r}")
        noisy = self.kind in ("sensor", "sensor-4x")
        if noisy != (self.seed is not None):
            raise ValueError(f"a {self.kind} condition {'needs' if noisy else 'takes no'} "
                             "noise seed")
        if (self.kind == "variant") != (self.variant is not None):
            raise ValueError(f"a {self.kind} condition "
                             f"{'needs' if self.kind == 'variant' else 'takes no'} variant seed")

    @property
    def noise_std(self) -> tuple[float, float] | None:
        """σ of the measurement noise (°C, K), or None."""
        return None if self.seed is None else tuple(NOISE_LEVELS[self.kind].sigma)

    @property
    def plant_params(self) -> str | None:
        """The variant's parameter file, or None for the nominal plant."""
        return None if self.variant is None else str(variant_file(self.variant))

    def spec(self, controller: str, params: Mapping | None = None) -> RunSpec:
        """The run of ``controller`` with ``params`` in this condition."""
        return RunSpec.make(controller, scenario=self.scenario, plant=DEFAULT_PLANT,
                            noise_std=self.noise_std, seed=self.seed,
                            plant_params=self.plant_params, **dict(params or {}))

    @property
    def scenario_name(self) -> str:
        """The scenario's name (a file's stem)."""
        return Path(self.scenario).stem if self.scenario.endswith(".toml") else self.scenario


def variant_file(seed: int, folder: str | Path | None = None) -> Path:
    """The parameter file of the variant of ``seed`` (``variant-0007.toml``)."""
    return Path(folder or PLANT_VARIANTS_DIR) / f"variant-{int(seed):04d}.toml"


def _all_variant_seeds() -> list[int]:
    return sorted({s for seeds in VARIANT_SEEDS.values() for s in seeds})


def write_variant_files(seeds: Iterable[int] | None = None, folder: str | Path | None = None
                        ) -> list[Path]:
    """Write the variants of ``seeds`` (default: those of every set) as parameter files."""
    from refrig.plant.variants import write_parameter_file

    folder = Path(folder or PLANT_VARIANTS_DIR)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for seed in (_all_variant_seeds() if seeds is None else seeds):
        path = variant_file(seed, folder)
        out.append(write_parameter_file(seed, path, command="refrig data variants")[0])
    return out


def check_variant_files(seeds: Iterable[int] | None = None, folder: str | Path | None = None
                        ) -> list[str]:
    """The stored variant files that are missing or differ from what their seed gives now
    (empty when every file is as ``refrig data variants`` writes it)."""
    import tempfile

    seeds = _all_variant_seeds() if seeds is None else list(seeds)
    bad = []
    with tempfile.TemporaryDirectory() as tmp:
        fresh = write_variant_files(seeds, tmp)
        for seed, new in zip(seeds, fresh, strict=True):
            stored = variant_file(seed, folder)
            if not stored.is_file():
                bad.append(f"{stored}: missing")
            elif stored.read_text() != new.read_text():
                bad.append(f"{stored}: differs from the variant of seed {seed}")
    return bad


def set_conditions(name: str, kinds: Sequence[str] = CONDITION_KINDS,
                   validation: bool = True) -> list[Condition]:
    """The conditions of set ``name`` (:data:`SETS`), in a fixed order.

    ``kinds`` keeps only some kinds; ``validation=False`` leaves the test set's 50 validation
    scenarios out (they are the bulk of its runs).
    """
    if name not in SETS:
        raise ValueError(f"set must be one of {SETS}, got {name!r}")
    out: list[Condition] = []
    if name == "test":
        scenarios = ["pid2018"]
    else:
        scenarios = [str(TRAINING_SCENARIOS_DIR / f"seed-{s}.toml") for s in SCENARIO_SEEDS[name]]
    for i, sc in enumerate(scenarios):
        out.append(Condition("clean", sc))
        for s in NOISE_SEEDS[name]:
            out.append(Condition("sensor", sc, seed=s))
        if name == "test":
            for s in NOISE_SEEDS[name]:
                out.append(Condition("sensor-4x", sc, seed=s))
        # the test set runs every variant on pid2018; the others pair the i-th variant with the
        # i-th scenario (each variant and each scenario once: a quarter of the runs)
        variants = VARIANT_SEEDS[name] if name == "test" else VARIANT_SEEDS[name][i:i + 1]
        out += [Condition("variant", sc, variant=v) for v in variants]
    if name == "test" and validation:
        for seed, path in zip(VALIDATION_SEEDS, validation_scenarios(), strict=True):
            out.append(Condition("sensor", str(path), seed=seed))
    return [c for c in out if c.kind in kinds]


def _row(label: str, cond: Condition, outcome: RunOutcome, refs: Mapping) -> dict:
    from refrig.benchmark.indices import raw_indices, relative_indices
    from refrig.benchmark.scenario import load_scenario

    row = {"controller": label, "name": outcome.spec.controller, "kind": cond.kind,
           "scenario": cond.scenario_name, "seed": cond.seed, "variant": cond.variant,
           "ok": outcome.ok, "unreachable": outcome.unreachable,
           "error": None if outcome.ok else (outcome.error or "").splitlines()[0],
           "solver_failures": outcome.stats.get("failures", 0 if outcome.ok else math.nan)}
    if not outcome.ok or any(r is None for r in refs.values()):
        return row
    scenario = load_scenario(cond.scenario)
    if cond.variant is not None:
        from refrig.benchmark.mismatch import PlantFile

        scenario = PlantFile(cond.plant_params).start(scenario)
    for outputs in ("true", "measured"):
        raw = raw_indices(outcome.data, scenario, outputs)
        for ref, ref_data in refs.items():
            rel = relative_indices(raw, raw_indices(ref_data, scenario, outputs))
            suffix = "" if outputs == "true" else "_measured"
            row[f"J_{ref}{suffix}"] = rel["J"]
            if outputs == "true" and ref == "c1":
                row.update({f"{k}_c1": v for k, v in rel.items() if k != "J"})
        if outputs == "true":
            row.update({k: v for k, v in raw.items()})
    return row


def run_conditions(controllers: Mapping[str, tuple[str, Mapping]],
                   conditions: Sequence[Condition], *, executor=None, cache_dir=None,
                   progress: bool = True) -> pd.DataFrame:
    """Run every controller in every condition, C1 and C2 with them, and tabulate.

    Parameters
    ----------
    controllers : mapping
        ``{label: (registered name, parameters)}``; ``c1`` and ``c2`` are added when absent
        (labels ``c1``, ``c2``).
    conditions : sequence of Condition
    executor, cache_dir, progress
        As for :func:`refrig.benchmark.sweeps.run_many`.

    Returns
    -------
    pandas.DataFrame
        One row per controller and condition: the condition (``kind``, ``scenario``, ``seed``,
        ``variant``), ``ok``, ``unreachable``, ``error``, ``solver_failures``, ``J_c1`` and
        ``J_c2`` on the true outputs (the headline under noise), ``J_c1_measured`` and
        ``J_c2_measured``, the relative entries against C1 (``RIAE1_c1`` ...) and the raw
        indices on the true outputs (``IAE1`` ... ``IAVU2``). A condition whose variant cannot
        hold the scenario's initial references has ``unreachable`` True and no J.
    """
    entries = {"c1": ("c1", {}), "c2": ("c2", {}), **dict(controllers)}
    specs = [c.spec(name, params) for c in conditions for name, params in entries.values()]
    out = run_many(specs, cache_dir=cache_dir, executor=executor, progress=progress,
                   desc="conditions")
    n = len(entries)
    rows = []
    for i, cond in enumerate(conditions):
        block = dict(zip(entries, out[i * n:(i + 1) * n], strict=True))
        refs = {k: (block[k].data if block[k].ok else None) for k in ("c1", "c2")}
        rows += [_row(label, cond, block[label], refs) for label in entries]
    return pd.DataFrame(rows)


def summarize(table: pd.DataFrame, value: str = "J_c2") -> pd.DataFrame:
    """Per controller and kind: runs, reachable runs, failed runs, solver failures, and the
    mean, std, median, min and max of ``value`` over the reachable runs, with the number of
    them below 1."""
    rows = []
    for (label, kind), g in table.groupby(["controller", "kind"], sort=False):
        ok = g[~g["unreachable"]]
        v = ok[value].astype(float)
        rows.append({"controller": label, "kind": kind, "runs": len(g),
                     "unreachable": int(g["unreachable"].sum()),
                     "failed": int((~ok["ok"]).sum()),
                     "solver_failures": int(ok["solver_failures"].fillna(0).sum()),
                     "mean": v.mean(), "std": v.std(ddof=0), "median": v.median(),
                     "min": v.min(), "max": v.max(), "below_1": int((v < 1).sum())})
    return pd.DataFrame(rows)
