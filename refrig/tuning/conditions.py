"""The conditions a tuning search judges a parameter set on: scenarios, noise seeds, plant files.

A :class:`~refrig.benchmark.uncertainty.Condition` (defined in the benchmark layer, where the
noise-and-mismatch study's sets use it too) is one closed-loop setting: a scenario, optionally under measurement noise
of a given σ and seed, optionally on a plant built from a parameter file (a variant of
``refrig plant sample``). :func:`~refrig.benchmark.uncertainty.condition_product` builds the set a search uses, so that the
minimized J asks a controller to be good clean, under sensor noise and on plant variants at once:

* every scenario clean on the base plant (the nominal one, or ``plant_params``);
* every scenario under the noise σ at every noise seed, on the base plant;
* every scenario clean on every plant file.

**Common random numbers.** The references C1 and C2 of a condition run under the same noise
seed as the controller (:meth:`~refrig.benchmark.uncertainty.Condition.spec` gives the three
runs the same seed and plant),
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

import re
from collections.abc import Sequence
from pathlib import Path

from refrig.benchmark.final_test import FINAL_TEST_SEEDS
from refrig.benchmark.noise import NOISE_SEEDS_MAX
from refrig.benchmark.scenario import VALIDATION_SEEDS
from refrig.plant.variants import check_seed

__all__ = [
    "JUDGED_VARIANT_SEEDS",
    "MAX_NOISE_SEEDS",
    "RESERVED_NOISE_SEEDS",
    "check_training_noise_seeds",
    "check_training_plant_files",
    "parse_seed_list",
]

#: Noise seeds a search may not train on: the benchmark's 1..NOISE_SEEDS_MAX (what
#: ``refrig benchmark --noise-seeds N`` can run), the validation family's and the final test
#: set's (one noise seed per scenario, its scenario seed).
RESERVED_NOISE_SEEDS = (frozenset(range(1, NOISE_SEEDS_MAX + 1)) | frozenset(VALIDATION_SEEDS)
                        | frozenset(FINAL_TEST_SEEDS))

#: The plant variants the controllers are judged on (``refrig plant sample --seed S`` for these
#: S): a search's plant files must be other variants.
JUDGED_VARIANT_SEEDS = range(1, 51)

#: Most noise seeds of one search: each seed multiplies the runs of a trial by one per
#: scenario; past a few dozen the mean J over the seeds moves by less than its trial-to-trial
#: differences (the spread of a mean falls as 1/sqrt(n)), so more is a typing error.
MAX_NOISE_SEEDS = 100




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
            f"{VALIDATION_SEEDS[-1]}, the final test set's {FINAL_TEST_SEEDS[0]}-"
            f"{FINAL_TEST_SEEDS[-1]}); a search trains on other draws, e.g. 5001-5005")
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
