"""Tables of the plant variants for the book: the stated ranges, and where variants start.

Thin helpers over :mod:`refrig.plant.variants` and :mod:`refrig.benchmark.mismatch`.
"""

from __future__ import annotations

__all__ = ["variant_starts_table", "variation_table"]

import pandas as pd


def variation_table(params=None) -> pd.DataFrame:
    """One row per parameter with a stated ``variation`` range: its nominal value, the range
    of factors and the reason, read from the parameter file.

    Parameters
    ----------
    params : PlantParameters or path, optional
        Default: the project's parameter file.
    """
    from refrig.plant.equations import PlantParameters

    if params is None or not isinstance(params, PlantParameters):
        params = PlantParameters.load(*([] if params is None else [params]))
    rows = []
    for name, (lo, hi) in params.variations.items():
        value = getattr(params, name)
        rows.append({"parameter": name, "nominal": value, "factor, low": lo, "factor, high": hi,
                     "reason": params.variation_reasons[name]})
    return pd.DataFrame(rows).set_index("parameter")


def variant_starts_table(scenario, seeds, jit: bool = False, margin: bool = True
                         ) -> pd.DataFrame:
    """Where the variants of ``seeds`` start on ``scenario``: the steady inputs that hold its
    initial references, the outputs there, the energy balance's relative error; or why not.

    The first row is the nominal plant (its scenario's own initial inputs). ``jit=False``
    builds the variants without compiling them (the same numbers, no compile per variant).
    ``margin`` adds the number of segments in which the plant breaks the margin rule
    (:func:`refrig.benchmark.margin.check_margin`, a few seconds per plant) and the largest
    steady compressor speed the held segments need.
    """
    from refrig.benchmark.margin import check_margin
    from refrig.benchmark.mismatch import UnreachableStart, start_on_plant
    from refrig.plant.analysis import energy_balance_error
    from refrig.plant.equations import PlantParameters
    from refrig.plant.model import Plant
    from refrig.plant.variants import sample_variant

    nominal = PlantParameters.load()
    rows = []
    for seed in [None, *seeds]:
        params = nominal if seed is None else sample_variant(seed, nominal)
        plant = Plant(params, jit=jit)
        row = {"plant": "nominal" if seed is None else f"variant {seed}"}
        try:
            started = start_on_plant(plant, scenario)
        except UnreachableStart as exc:
            rows.append({**row, "reachable": False, "note": str(exc)})
            continue
        ss = plant.steady_state(started.u0, started.d0)
        rows.append({**row, "reachable": True, "Av (%)": started.u0[0], "N (Hz)": started.u0[1],
                     "y1 - r1 (°C)": ss.y[0] - scenario.r0[0],
                     "y2 - r2 (K)": ss.y[1] - scenario.r0[1],
                     "energy balance error": energy_balance_error(ss.cycle),
                     "COP": ss.cycle["COP"], "note": ""})
        if margin:
            report = check_margin(scenario, plant)
            speeds = [s.u[1] for s in report.segments if s.u is not None]
            rows[-1].update({"segments breaking the margin rule": len(report.failures),
                             "largest steady N (Hz)": max(speeds) if speeds else float("nan")})
    return pd.DataFrame(rows).set_index("plant")
