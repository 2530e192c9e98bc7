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
    The training scenarios of seeds 2001-2004 (``refrig.benchmark.scenario.TRAINING_SEEDS``),
    each clean, under the ``sensor`` noise at seeds 5001 and 5002, and clean on the variants of
    seeds 101 and 102 (20 runs per controller).
``selection`` (what chooses among a search's best candidates)
    The training-family scenarios of seeds 2009-2012 in the same pattern, with noise seeds 6001
    and 6002 and the variants of seeds 201 and 202.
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
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from refrig.benchmark.noise import NOISE_LEVELS, NOISE_MAX
from refrig.benchmark.scenario import TRAINING_SEEDS, VALIDATION_SEEDS, validation_scenarios
from refrig.benchmark.sweeps import DEFAULT_PLANT, RunOutcome, RunSpec, run_many
from refrig.paths import PLANT_VARIANTS_DIR, TRAINING_SCENARIOS_DIR
from refrig.plant.variants import check_seed

__all__ = [
    "CONDITION_KINDS",
    "NOISE_SEEDS",
    "SCENARIO_SEEDS",
    "SETS",
    "VARIANT_SEEDS",
    "Condition",
    "check_noise_pair",
    "check_variant_files",
    "condition_of_row",
    "condition_product",
    "run_conditions",
    "set_conditions",
    "set_scenarios",
    "summarize",
    "variant_file",
    "write_variant_files",
]

#: The kinds of condition: clean nominal, sensor noise, 4x sensor noise, a variant (clean).
CONDITION_KINDS = ("clean", "sensor", "sensor-4x", "variant")
#: The sets, in the order they are used.
SETS = ("training", "selection", "test")
#: Noise seeds of each set (the test set's validation scenarios add one seed each: their own).
#: The training and selection seeds are above every seed a judged set can use
#: (:data:`refrig.tuning.conditions.RESERVED_NOISE_SEEDS`).
NOISE_SEEDS = {"training": (5001, 5002), "selection": (6001, 6002), "test": (1, 2, 3, 4, 5)}
#: Variant seeds of each set.
VARIANT_SEEDS = {"training": (101, 102), "selection": (201, 202), "test": tuple(range(1, 51))}
#: Scenario seeds of the training and selection sets (training-family files); the test set runs
#: ``pid2018`` and the validation family.
SCENARIO_SEEDS = {"training": TRAINING_SEEDS[:4], "selection": TRAINING_SEEDS[-4:]}


@dataclass(frozen=True)
class Condition:
    """One setting a parameter set is run in.

    Parameters
    ----------
    scenario : str
        A scenario name or file.
    noise_std : tuple of 2 floats, optional
        Measurement noise σ on (y1 °C, y2 K); None for a clean run.
    seed : int, optional
        The noise seed (required with ``noise_std``, absent without it).
    plant_params : str, optional
        A plant parameter file the run's plant is built from; None: the nominal plant.
    """

    scenario: str
    noise_std: tuple | None = None
    seed: int | None = None
    plant_params: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "scenario", str(self.scenario))
        if self.noise_std is not None:
            object.__setattr__(self, "noise_std", check_noise_pair(self.noise_std, "noise_std"))
        if (self.noise_std is None) != (self.seed is None):
            raise ValueError("a condition has a noise seed exactly when it has a noise σ "
                             f"(noise_std = {self.noise_std!r}, seed = {self.seed!r})")
        if self.seed is not None:
            object.__setattr__(self, "seed", check_seed(self.seed, "seed"))
        if self.plant_params is not None:
            object.__setattr__(self, "plant_params", str(self.plant_params))

    @property
    def label(self) -> str:
        """The scenario, then ``noise seed S`` and ``on FILE`` where they apply (messages)."""
        parts = [self.scenario]
        if self.seed is not None:
            parts.append(f"noise seed {self.seed}")
        if self.plant_params is not None:
            parts.append(f"on {self.plant_params}")
        return ", ".join(parts)

    def spec(self, controller: str, plant: str = DEFAULT_PLANT, **params) -> RunSpec:
        """The run of ``controller`` in this condition (a reference's run has the same noise
        seed and plant: common random numbers)."""
        return RunSpec.make(controller, scenario=self.scenario, plant=plant,
                            noise_std=self.noise_std, seed=self.seed,
                            plant_params=self.plant_params, **params)

    def row(self) -> dict:
        """``scenario``, ``noise_seed``, ``plant_file`` (None where it does not apply)."""
        return {"scenario": self.scenario, "noise_seed": self.seed,
                "plant_file": self.plant_params}

    @property
    def kind(self) -> str:
        """``'clean'``, the name of the noise level (``'sensor'``, ``'sensor-4x'``; ``'noise'``
        for another σ), or ``'variant'`` on a plant file."""
        if self.plant_params is not None:
            return "variant"
        if self.seed is None:
            return "clean"
        return next((name for name, level in NOISE_LEVELS.items()
                     if tuple(level.sigma) == tuple(self.noise_std)), "noise")

    @property
    def variant(self) -> int | None:
        """The seed of the study's variant file the condition runs on (``variant-0007.toml``),
        or None."""
        if self.plant_params is None:
            return None
        m = re.fullmatch(r"variant-(\d+)\.toml", Path(self.plant_params).name)
        return None if m is None else int(m[1])

    @property
    def scenario_name(self) -> str:
        """The scenario's name (a file's stem)."""
        return Path(self.scenario).stem if self.scenario.endswith(".toml") else self.scenario


def check_noise_pair(noise, field: str = "noise") -> tuple[float, float]:
    """``noise`` (one σ or two, °C and K) as a pair of floats in [0, NOISE_MAX], not both 0.

    Raises
    ------
    ValueError
        Naming ``field`` and the allowed range.
    """
    values = list(noise) if isinstance(noise, list | tuple) else [noise]
    try:
        pair = tuple(float(v) for v in (values * 2 if len(values) == 1 else values))
    except (TypeError, ValueError):
        raise ValueError(f"{field} = {noise!r}: expected one or two numbers (°C, K)") from None
    if len(pair) != 2 or not all(math.isfinite(v) and 0 <= v <= NOISE_MAX for v in pair) \
            or not any(pair):
        raise ValueError(f"{field} = {noise!r}: expected one or two σ in the allowed range "
                         f"[0, {NOISE_MAX:g}] (°C, K), not both 0 (a clean run has no noise)")
    return pair



def condition_product(scenarios: Sequence[str], noise=None, noise_seeds: Sequence[int] = (),
                      plant_files: Sequence[str | Path] = (),
                      plant_params: str | Path | None = None) -> tuple[Condition, ...]:
    """The conditions of a search, in this order: every scenario clean on the base plant
    (``plant_params``, else the nominal one); every scenario under ``noise`` at every seed of
    ``noise_seeds`` (seed by seed), on the base plant; every scenario clean on every plant file
    (file by file).

    The first condition is the first scenario clean: the benchmark of the ``balanced`` and
    ``guarded`` aggregates (:func:`refrig.tuning.evaluation.aggregate`).

    Examples
    --------
    >>> [c.label for c in condition_product(["a", "b"], 0.1, [5001], ["v.toml"])]
    ['a', 'b', 'a, noise seed 5001', 'b, noise seed 5001', 'a, on v.toml', 'b, on v.toml']
    """
    scenarios = [str(s) for s in scenarios]
    if not scenarios:
        raise ValueError("a set of conditions needs at least one scenario")
    if (noise is None) != (not noise_seeds):
        raise ValueError("noise and noise seeds go together: a noise σ needs at least one "
                         "noise seed, and noise seeds need a σ")
    base = None if plant_params is None else str(plant_params)
    out = [Condition(s, plant_params=base) for s in scenarios]
    if noise is not None:
        sigma = check_noise_pair(noise)
        out += [Condition(s, sigma, seed, base) for seed in noise_seeds for s in scenarios]
    out += [Condition(s, plant_params=str(f)) for f in plant_files for s in scenarios]
    return tuple(out)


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


def set_scenarios(name: str) -> list[str]:
    """The scenarios of set ``name``: files of the training family, or ``pid2018`` for the test
    set (whose validation scenarios :func:`set_conditions` adds)."""
    if name not in SETS:
        raise ValueError(f"set must be one of {SETS}, got {name!r}")
    if name == "test":
        return ["pid2018"]
    return [str(TRAINING_SCENARIOS_DIR / f"seed-{s}.toml") for s in SCENARIO_SEEDS[name]]


def set_conditions(name: str, kinds: Sequence[str] = CONDITION_KINDS,
                   validation: bool = True) -> list[Condition]:
    """The conditions of set ``name`` (:data:`SETS`), in a fixed order.

    The training and selection sets are the product a search uses
    (:func:`condition_product`: ``refrig tune`` with their scenarios, ``--noise sensor``,
    ``--noise-seeds`` and one ``--plant-params`` per variant file gives the same conditions).
    The test set is ``pid2018`` clean, under ``sensor`` and ``sensor-4x`` at its noise seeds
    and on its 50 variants, then the validation scenarios under ``sensor``, each at the noise
    seed equal to its scenario seed. ``kinds`` keeps only some kinds; ``validation=False``
    leaves the validation scenarios out (they are the bulk of the test set's runs).
    """
    scenarios = set_scenarios(name)
    files = [str(variant_file(v)) for v in VARIANT_SEEDS[name]]
    sensor = NOISE_LEVELS["sensor"].sigma
    out = list(condition_product(scenarios, sensor, NOISE_SEEDS[name], files))
    if name == "test":
        four = NOISE_LEVELS["sensor-4x"].sigma
        out[1 + len(NOISE_SEEDS[name]):1 + len(NOISE_SEEDS[name])] = [
            Condition("pid2018", four, s) for s in NOISE_SEEDS[name]]
        if validation:
            out += [Condition(str(path), sensor, seed) for seed, path in
                    zip(VALIDATION_SEEDS, validation_scenarios(), strict=True)]
    return [c for c in out if c.kind in kinds]


def _relative(path: str | None) -> str | None:
    """A file under the repository as a path relative to it (tables stay valid in a clone
    elsewhere); a name or another path as it is."""
    from refrig.paths import REPO_ROOT

    if path is None or not str(path).endswith(".toml"):
        return path
    try:
        return str(Path(path).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def condition_of_row(row: Mapping) -> Condition:
    """The condition of a row of :func:`run_conditions` (files relative to the repository
    resolved against it)."""
    from refrig.paths import REPO_ROOT

    def here(value):
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return None
        value = str(value)
        return str(REPO_ROOT / value) if value.endswith(".toml") else value

    seed = row.get("seed")
    noisy = seed is not None and not (isinstance(seed, float) and math.isnan(seed))
    noise = (float(row["noise_std_1"]), float(row["noise_std_2"])) if noisy else None
    return Condition(here(row["scenario_file"]), noise, int(seed) if noisy else None,
                     here(row.get("plant_file")))


_OUTPUT_KINDS = ("true", "measured")


def _judged_scenario(cond: Condition):
    """The scenario as the runs of ``cond`` ran it: on a plant file, from that plant's start."""
    from refrig.benchmark.scenario import load_scenario

    scenario = load_scenario(cond.scenario)
    if cond.plant_params is not None:
        from refrig.benchmark.mismatch import PlantFile

        scenario = PlantFile(cond.plant_params).start(scenario)
    return scenario


def _row(label: str, cond: Condition, outcome: RunOutcome, scenario, ref_raw) -> dict:
    """One table row; ``ref_raw`` is ``{outputs: {ref: raw indices}}`` of the condition's
    references, or None when a reference run failed."""
    from refrig.benchmark.indices import raw_indices, relative_indices

    row = {"controller": label, "name": outcome.spec.controller, "kind": cond.kind,
           "scenario": cond.scenario_name, "seed": cond.seed, "variant": cond.variant,
           "scenario_file": _relative(cond.scenario), "plant_file": _relative(cond.plant_params),
           "noise_std_1": None if cond.noise_std is None else cond.noise_std[0],
           "noise_std_2": None if cond.noise_std is None else cond.noise_std[1],
           "ok": outcome.ok, "unreachable": outcome.unreachable,
           "error": None if outcome.ok else (outcome.error or "").splitlines()[0],
           "solver_failures": outcome.stats.get("failures", 0 if outcome.ok else math.nan)}
    if not outcome.ok or ref_raw is None:
        return row
    for outputs in _OUTPUT_KINDS:
        raw = raw_indices(outcome.data, scenario, outputs)
        suffix = "" if outputs == "true" else "_measured"
        for ref, ref_indices in ref_raw[outputs].items():
            rel = relative_indices(raw, ref_indices)
            row[f"J_{ref}{suffix}"] = rel["J"]
            if outputs == "true" and ref == "c1":
                row.update({f"{k}_c1": v for k, v in rel.items() if k != "J"})
        if outputs == "true":
            row.update(raw)
    return row


def run_conditions(controllers: Mapping[str, tuple[str, Mapping]],
                   conditions: Sequence[Condition], *, executor=None, cache_dir=None,
                   cache: bool = True, progress: bool = True) -> pd.DataFrame:
    """Run every controller in every condition, C1 and C2 with them, and tabulate.

    Parameters
    ----------
    controllers : mapping
        ``{label: (registered name, parameters)}``; ``c1`` and ``c2`` are added when absent
        (labels ``c1``, ``c2``).
    conditions : sequence of Condition
    executor, cache_dir, cache, progress
        As for :func:`refrig.benchmark.sweeps.run_many`.

    Returns
    -------
    pandas.DataFrame
        One row per controller and condition: the condition (``kind``, ``scenario``, ``seed``,
        ``variant``; ``scenario_file``, ``plant_file`` and ``noise_std_1``, ``noise_std_2`` to
        rebuild it, :func:`condition_of_row`), ``ok``, ``unreachable``, ``error``, ``solver_failures``, ``J_c1`` and
        ``J_c2`` on the true outputs (the headline under noise), ``J_c1_measured`` and
        ``J_c2_measured``, the relative entries against C1 (``RIAE1_c1`` ...) and the raw
        indices on the true outputs (``IAE1`` ... ``IAVU2``). A condition whose variant cannot
        hold the scenario's initial references has ``unreachable`` True and no J.
    """
    entries = {"c1": ("c1", {}), "c2": ("c2", {}), **dict(controllers)}
    specs = [c.spec(name, **dict(params)) for c in conditions
             for name, params in entries.values()]
    out = run_many(specs, cache_dir=cache_dir, cache=cache, executor=executor,
                   progress=progress, desc="conditions")
    n = len(entries)
    rows = []
    for i, cond in enumerate(conditions):
        block = dict(zip(entries, out[i * n:(i + 1) * n], strict=True))
        scenario, ref_raw = None, None
        if block["c1"].ok and block["c2"].ok and any(o.ok for o in block.values()):
            # the scenario (a variant's start) and the references' indices, once per condition
            from refrig.benchmark.indices import raw_indices

            scenario = _judged_scenario(cond)
            ref_raw = {outputs: {k: raw_indices(block[k].data, scenario, outputs)
                                 for k in ("c1", "c2")} for outputs in _OUTPUT_KINDS}
        rows += [_row(label, cond, block[label], scenario, ref_raw) for label in entries]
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
