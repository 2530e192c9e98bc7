"""The conditions a tuning search judges a parameter set on: scenarios, noise seeds, plant files.

A :class:`Condition` is one closed-loop setting: a scenario, optionally under measurement noise
of a given σ and seed, optionally on a plant built from a parameter file (a variant of
``refrig plant sample``). :func:`condition_product` builds the set a search uses, so that the
minimized J asks a controller to be good clean, under sensor noise and on plant variants at once:

* every scenario clean on the base plant (the nominal one, or ``plant_params``);
* every scenario under the noise σ at every noise seed, on the base plant;
* every scenario clean on every plant file.

**Common random numbers.** The references C1 and C2 of a condition run under the same noise
seed as the controller (:meth:`Condition.spec` gives the three runs the same seed and plant),
so a ratio to a reference compares controllers on the same noise draw, not two draws.

**Disjoint from the judged sets.** A search must not see the noise draws it is judged on: the
benchmark under noise runs the seeds 1..N (:func:`refrig.benchmark.noise.noise_seeds`, N up to
:data:`~refrig.benchmark.noise.NOISE_SEEDS_MAX`), and the validation family under noise takes
one noise seed per scenario among :data:`~refrig.benchmark.scenario.VALIDATION_SEEDS`.
:func:`check_training_noise_seeds` refuses every seed of :data:`RESERVED_NOISE_SEEDS`; training
seeds are chosen above them (e.g. 5001-5005). In the same way the plant files of a search may
not be the judged plant variants (:data:`JUDGED_VARIANT_SEEDS`, refused by
:func:`check_training_plant_files` by their values, whatever the file is called).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from refrig.benchmark.noise import NOISE_MAX, NOISE_SEEDS_MAX
from refrig.benchmark.scenario import VALIDATION_SEEDS
from refrig.benchmark.sweeps import DEFAULT_PLANT, RunSpec
from refrig.plant.variants import check_seed
from refrig.tuning.space import SearchError

__all__ = [
    "JUDGED_VARIANT_SEEDS",
    "MAX_NOISE_SEEDS",
    "RESERVED_NOISE_SEEDS",
    "Condition",
    "check_noise_pair",
    "check_training_noise_seeds",
    "check_training_plant_files",
    "condition_product",
    "parse_seed_list",
]

#: Noise seeds a search may not train on: the benchmark's 1..NOISE_SEEDS_MAX (what
#: ``refrig benchmark --noise-seeds N`` can run) and the validation family's
#: (one noise seed per validation scenario, among its scenario seeds).
RESERVED_NOISE_SEEDS = frozenset(range(1, NOISE_SEEDS_MAX + 1)) | frozenset(VALIDATION_SEEDS)

#: The plant variants the controllers are judged on (``refrig plant sample --seed S`` for these
#: S): a search's plant files must be other variants.
JUDGED_VARIANT_SEEDS = range(1, 51)

#: Most noise seeds of one search: each seed multiplies the runs of a trial by one per
#: scenario; past a few dozen the mean J over the seeds moves by less than its trial-to-trial
#: differences (the spread of a mean falls as 1/sqrt(n)), so more is a typing error.
MAX_NOISE_SEEDS = 100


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


def check_training_noise_seeds(seeds: Sequence[int], field: str = "--noise-seeds"
                               ) -> tuple[int, ...]:
    """The noise seeds of a search, checked: at least one, at most :data:`MAX_NOISE_SEEDS`,
    distinct, integers in :data:`~refrig.plant.variants.SEED_RANGE`, none reserved for the
    judged sets (:data:`RESERVED_NOISE_SEEDS`).

    Raises
    ------
    ValueError
        Naming ``field``, the offending seeds and the allowed ones.
    """
    seeds = tuple(check_seed(s, field) for s in seeds)
    if not seeds:
        raise ValueError(f"{field}: expected at least one noise seed")
    if len(seeds) > MAX_NOISE_SEEDS:
        raise ValueError(f"{field}: {len(seeds)} seeds is outside the allowed range "
                         f"[1, {MAX_NOISE_SEEDS}]")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{field}: seed {next(s for s in seeds if seeds.count(s) > 1)} "
                         "appears twice")
    taken = sorted(s for s in seeds if s in RESERVED_NOISE_SEEDS)
    if taken:
        shown = ", ".join(map(str, taken[:5])) + (", ..." if len(taken) > 5 else "")
        raise ValueError(
            f"{field}: seed(s) {shown} are the noise seeds of the judged sets (the benchmark's "
            f"1-{NOISE_SEEDS_MAX}, the validation family's {VALIDATION_SEEDS[0]}-"
            f"{VALIDATION_SEEDS[-1]}); a search trains on other draws, e.g. 5001-5005")
    return seeds


def check_training_plant_files(files: Sequence[str | Path], field: str = "--plant-params"
                               ) -> None:
    """Refuse a plant file whose values are those of a judged variant
    (:data:`JUDGED_VARIANT_SEEDS`), whatever its name or comments.

    Raises
    ------
    ValueError
        Naming ``field``, the file and the variant's seed; also for a file that is not a
        plant parameter file.
    """
    from refrig.plant.equations import PlantParameters
    from refrig.plant.variants import sample_variant

    nominal = PlantParameters.load()
    judged = None
    for f in files:
        try:
            values = PlantParameters.load(f).as_dict()
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{field} {f}: not a plant parameter file: {exc}") from None
        if judged is None:
            judged = {s: sample_variant(s, nominal).as_dict() for s in JUDGED_VARIANT_SEEDS}
        seed = next((s for s, v in judged.items() if v == values), None)
        if seed is not None:
            raise ValueError(f"{field} {f}: the plant variant of seed {seed}, one of the judged "
                             f"variants (seeds {JUDGED_VARIANT_SEEDS[0]}-"
                             f"{JUDGED_VARIANT_SEEDS[-1]}); a search trains on other variants, "
                             "e.g. refrig plant sample --seed 5001")


def parse_seed_list(text: str, field: str = "--noise-seeds") -> tuple[int, ...]:
    """The seeds of a comma list of integers and ranges: ``"5001-5003,5010"``.

    Examples
    --------
    >>> parse_seed_list("5001-5003,5010")
    (5001, 5002, 5003, 5010)
    """
    seeds: list[int] = []
    for part in str(text).split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if m is None:
            raise ValueError(f"{field} {text!r}: expected a comma list of integers or ranges "
                             "A-B (e.g. 5001-5003,5010)")
        lo, hi = int(m[1]), int(m[2] or m[1])
        if hi < lo:
            raise ValueError(f"{field} {text!r}: range {lo}-{hi} is empty")
        if hi - lo >= MAX_NOISE_SEEDS:
            raise ValueError(f"{field} {text!r}: range {lo}-{hi} has more than "
                             f"{MAX_NOISE_SEEDS} seeds (the allowed range is [1, "
                             f"{MAX_NOISE_SEEDS}] seeds)")
        seeds.extend(range(lo, hi + 1))
    return tuple(seeds)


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
        raise SearchError("a search needs at least one scenario")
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
