"""Plant variants: the parameters a real plant may differ by, sampled from their stated ranges.

The nominal parameter file (``data/input/plant/parameters.toml``) gives some entries a
``variation = [lo, hi]``: the factors, relative to the nominal value, that a built plant's value
may take, each with its ``variation_reason`` (fouling, manufacturing tolerance, ageing, charge
loss, the scatter of a correlation). A *variant* multiplies each of them by its own factor.

Distribution: the factors are independent and **log-uniform** in their ranges,
``f = lo * (hi / lo) ** U`` with ``U`` uniform on [0, 1): a spread of a physical coefficient is
multiplicative (a factor 1.3 and a factor 1/1.3 are equally far from the nominal), so equal
intervals of ``log f`` are equally likely. The draws come from
``numpy.random.default_rng(seed)``, one per varied parameter in the order of the file, so a
seed gives the same variant in every process and on every machine. Seeds are integers in
:data:`SEED_RANGE`.

:func:`write_parameter_file` writes a variant as a full parameter file (read back identically
by :meth:`~refrig.plant.equations.PlantParameters.load`), its header naming the seed, the
command and the parameters that differ from the nominal.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from refrig.files import write_text_atomic
from refrig.paths import PLANT_PARAMETERS_FILE
from refrig.plant.equations import _NOT_VALUES, _SECTIONS, PlantParameters

__all__ = ["SEED_RANGE", "check_seed", "differences", "parameter_file_text", "sample_variant",
           "write_parameter_file"]

#: Seeds accepted by :func:`sample_variant` and by the noise generator of a run (NumPy's generator
#: refuses negative seeds; ``refrig simulate|benchmark --seed`` checks it with :func:`check_seed`).
SEED_RANGE = (0, 2**32 - 1)


def check_seed(seed, option: str = "seed") -> int:
    """``seed`` as an int in :data:`SEED_RANGE`, else a ValueError naming ``option``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(  # noqa: TRY004 - bad input is a ValueError (the CLI's one-line exit 2)
            f"{option} = {seed!r} must be an integer in [{SEED_RANGE[0]}, {SEED_RANGE[1]}]")
    if not SEED_RANGE[0] <= int(seed) <= SEED_RANGE[1]:
        raise ValueError(f"{option} = {seed} is outside the allowed range [{SEED_RANGE[0]}, "
                         f"{SEED_RANGE[1]}]")
    return int(seed)


def sample_variant(seed: int, base: PlantParameters | str | Path | None = None
                   ) -> PlantParameters:
    """The plant variant of ``seed``: each varied parameter of ``base`` times its own factor.

    Parameters
    ----------
    seed : int
        In :data:`SEED_RANGE`; the same seed gives the same variant.
    base : PlantParameters or path, optional
        The nominal parameters with their ``variation`` ranges (default: the project's file).

    Returns
    -------
    PlantParameters
        The variant (no ``variation`` ranges of its own: they are relative to the nominal).

    Examples
    --------
    >>> from refrig.plant.variants import sample_variant
    >>> a, b = sample_variant(7), sample_variant(7)
    >>> a == b, a == sample_variant(8)
    (True, False)
    """
    seed = check_seed(seed)
    if base is None or isinstance(base, (str, Path)):
        base = PlantParameters.load(base or PLANT_PARAMETERS_FILE)
    if not base.variations:
        raise ValueError("the base parameters state no variation ranges: nothing to sample")
    names = list(base.variations)
    lo = np.log([base.variations[n][0] for n in names])
    hi = np.log([base.variations[n][1] for n in names])
    factors = np.exp(lo + np.random.default_rng(seed).random(len(names)) * (hi - lo))
    values = {n: float(getattr(base, n) * f) for n, f in zip(names, factors, strict=True)}
    return replace(base, **values, reasons=dict(base.reasons), variations={},
                   variation_reasons={})


def differences(params: PlantParameters, base: PlantParameters) -> dict[str, tuple]:
    """name -> (nominal value, variant value, factor) for every parameter that differs."""
    out = {}
    for name, value in params.as_dict().items():
        nominal = getattr(base, name)
        if value != nominal:
            out[name] = (nominal, value, value / nominal if nominal else math.inf)
    return out


def _section_of(name: str) -> tuple[str, str]:
    """(section, key) of a PlantParameters field in the parameter file."""
    for section, prefix in _SECTIONS.items():
        if prefix and name.startswith(prefix):
            return section, name[len(prefix):]
    return "cycle", name


def parameter_file_text(params: PlantParameters, header: list[str] = ()) -> str:
    """A full parameter file holding ``params`` (values written exactly, with their reasons).

    ``header`` lines become the file's opening comments. Every value is written as Python's
    shortest round-trip ``repr``, so :meth:`~refrig.plant.equations.PlantParameters.load` reads back equal numbers.
    """
    sections: dict[str, list[str]] = {s: [] for s in _SECTIONS}
    for f in fields(params):
        if f.name in _NOT_VALUES:
            continue
        section, key = _section_of(f.name)
        value = float(getattr(params, f.name))
        entry = f"value = {value!r}, reason = {json.dumps(params.reasons.get(f.name, ''), ensure_ascii=False)}"
        if f.name in params.variations:
            lo, hi = params.variations[f.name]
            why = json.dumps(params.variation_reasons[f.name], ensure_ascii=False)
            entry += f", variation = [{lo!r}, {hi!r}], variation_reason = {why}"
        sections[section].append(f"{key} = {{ {entry} }}")
    lines = [f"# {h}" if h else "#" for h in header]
    for section, entries in sections.items():
        lines += ["", f"[{section}]", *entries]
    return "\n".join(lines).lstrip("\n") + "\n"


def write_parameter_file(seed: int, path: str | Path, command: str | None = None,
                         base: str | Path = PLANT_PARAMETERS_FILE) -> tuple[Path, PlantParameters]:
    """Sample the variant of ``seed`` from ``base`` and write it as a parameter file at ``path``.

    The header names the base file, the seed, the command and every parameter that differs
    (nominal value, variant value, factor); each varied entry's reason says it is a variant.
    Written atomically. Returns the path and the variant.
    """
    seed = check_seed(seed)
    nominal = PlantParameters.load(base)
    variant = sample_variant(seed, nominal)
    diff = differences(variant, nominal)
    reasons = dict(variant.reasons)
    for name, (v0, _v, f) in diff.items():
        reasons[name] = (f"plant variant of seed {seed}: the nominal {v0!r} times {f:.6f}; "
                         f"nominal: {nominal.reasons.get(name, '')}; range: "
                         f"{nominal.variation_reasons[name]}")
    variant = replace(variant, reasons=reasons)
    header = [
        f"A plant variant of {Path(base).name} (refrig.plant.variants.sample_variant), seed {seed}.",
        f"Command: {command or f'refrig plant sample --seed {seed} --out {Path(path).name}'}",
        "Each parameter with a variation range in the nominal file is its nominal value times a",
        "factor drawn log-uniformly in that range; every other value is the nominal one.",
        f"Parameters that differ from the nominal ({len(diff)}):",
        *(f"  {name}: {v0!r} -> {v!r} (x {f:.4f})" for name, (v0, v, f) in diff.items()),
    ]
    text = parameter_file_text(variant, header)
    return write_text_atomic(text, path), variant
