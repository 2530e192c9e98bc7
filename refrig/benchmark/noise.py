"""Measurement noise as part of the benchmark: named sensor levels, runs over noise seeds with
common random numbers, indices on the true outputs and their spread over the seeds.

**Named levels** (:data:`NOISE_LEVELS`). The noise is additive, white and Gaussian on each
output, with standard deviation σ per sample (the runner,
:func:`refrig.benchmark.runner.run_closed_loop`). A level stands for the sensors a
bench would read the two outputs with; σ is their *random* error, the part that changes from one
sample to the next. The accuracy class of a sensor bounds mostly *systematic* errors (an offset
that stays for the whole run, nonlinearity, hysteresis): those are a mismatch between the plant
and what the controller believes, not noise, and are left out of σ.

``sensor`` = (0.05 °C, 0.1 K):

* **y1 = Tsec_evap_out**, the secondary flux leaving the evaporator: a Pt100 of class A
  (IEC 60751; tolerance ±(0.15 + 0.002 abs(t)) °C, ±0.19 °C at -22 °C, a fixed offset of the
  individual sensor) immersed in the flux, read by a 4-20 mA head transmitter specified to
  ±0.1 % of a 100 K span (-50 to 50 °C), i.e. ±0.1 K. Taking that bound as two standard
  deviations (95 %) gives σ1 = :data:`~refrig.plant.sensors.PT100_SIGMA_C` = 0.05 °C.
* **y2 = TSH**, the superheat, is computed, ``TSH = T_surface - T_sat(p_evap)``, from two
  independent sensors whose errors add in quadrature:

  - a pressure transducer at the evaporator outlet, 0-10 bar, with a random error (repeatability
    and electrical noise) of 0.05 % of span, σp = :data:`~refrig.plant.sensors.PRESSURE_SIGMA_PA` = 500 Pa. Through
    R404A's saturation curve at the evaporating pressure of the operating point (1.62 bar,
    -35 °C), dT_sat/dp = :data:`~refrig.plant.sensors.DTSAT_DP_K_PA` (14.2 K/bar), so σ(T_sat) = 0.071 K;
  - a clamp-on surface sensor on the suction pipe (a Pt100 strapped to the pipe under
    insulation, with the same transmitter), σ = :data:`~refrig.plant.sensors.SURFACE_SIGMA_K` = 0.07 K: the
    transmitter's 0.05 K and the fluctuating contact between sensor and pipe wall, taken as
    large again (sqrt(0.05² + 0.05²)).

  So σ2 = sqrt(0.071² + 0.07²) = 0.0997 K, rounded to 0.1 K.

``sensor-4x`` = 4 × ``sensor`` = (0.2 °C, 0.4 K) stands for a cheap installation:
a class-B element with a coarse transmitter or a poorly coupled surface sensor, and
electrical noise on long cables. It is the stress level, on which every controller must still run
the scenario to the end.

**Common random numbers.** The runner draws the whole noise sequence from the seed before the run (``numpy.random.
default_rng(seed)``, one standard normal pair per sample, scaled by σ). It depends on the seed and
σ only, not on the controller or on when a run stops, so the controller under test and each
reference controller run with the same seed see the same noise at every sample. A ratio of
indices then compares controllers, not noise draws: its spread over the seeds is the spread of
the controllers' response to noise, without the extra variance of independent draws.

**Indices on the true outputs.** Under noise the record holds both the measured outputs ``y1, y2`` and the plant's outputs
``y1_true, y2_true``. The headline indices are read on the true outputs: the IAE of a measured
output is the IAE of the tracking error plus a noise floor that does not depend on the
controller. Where the tracking error e is small against σ, each sample adds
``E abs(n) = σ sqrt(2/π)``, so the floor is σ sqrt(2/π) T over a run of length T spent near the
references; a sample with a large error adds less (for white n,
``E abs(e + n) - abs(e) = 2σ φ(e/σ) - 2 abs(e) Φ(-abs(e)/σ)``, which falls to 0 as e/σ grows). Added to the numerator and the denominator of every RIAE and RITAE, it pulls
every ratio toward 1 and hides the differences the benchmark is there to show. The true outputs
measure what the plant did; the measured-output indices are kept beside them (the controller
acts on them, and a bench can only compute those). The IAVU entries read the inputs and are the
same in both.

**Results over several seeds.** :func:`run_noise_seeds` runs a controller and its references over a list of seeds, the same seed
for all of them, and returns a :class:`NoiseBenchmark`: per seed, every relative entry and J
against every reference on both kinds of output (:attr:`NoiseBenchmark.per_seed`, a tidy table),
the raw indices of every run, and :meth:`NoiseBenchmark.summary`, the mean, standard deviation,
minimum and maximum over the seeds. :func:`noise_benchmark_from_records` computes the same from
records made elsewhere (a process pool, a cache), so that studies can run the records their own
way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from refrig.benchmark.indices import raw_indices, relative_indices
from refrig.benchmark.scenario import Scenario
from refrig.plant.sensors import (  # the sensors' numbers, re-exported here with their reasoning
    DTSAT_DP_K_PA,
    PRESSURE_SIGMA_PA,
    PT100_SIGMA_C,
    SENSOR_SIGMA,
    SURFACE_SIGMA_K,
    superheat_sigma_K,
)

__all__ = [
    "DTSAT_DP_K_PA",
    "NOISE_LEVELS",
    "NOISE_MAX",
    "NOISE_SEEDS_MAX",
    "OUTPUT_KINDS",
    "PRESSURE_SIGMA_PA",
    "PT100_SIGMA_C",
    "SURFACE_SIGMA_K",
    "NoiseBenchmark",
    "NoiseLevel",
    "j_table",
    "noise_benchmark_from_records",
    "noise_seeds",
    "parse_noise",
    "run_noise_seeds",
    "summarize_seeds",
    "superheat_sigma_K",
]

#: Largest σ accepted in the numeric form, °C or K: the outputs move by a few kelvin over a
#: whole scenario, so a larger noise is a typing error, not an experiment.
NOISE_MAX = 10.0
#: Most noise seeds one benchmark runs: each seed is one run per controller (0.2-1 s each on
#: pid2018), and a spread over the seeds is settled long before 1000 (its relative error falls
#: as 1/sqrt(2(N-1)), 2 % at 1000), so a larger N is a typing error.
NOISE_SEEDS_MAX = 1000
#: The two kinds of output the indices are read on, headline first
#: (:data:`refrig.benchmark.indices.OUTPUT_COLUMNS`).
OUTPUT_KINDS = ("true", "measured")


@dataclass(frozen=True)
class NoiseLevel:
    """A named measurement-noise level.

    Attributes
    ----------
    name : str
        The name ``--noise`` accepts.
    sigma : tuple of 2 floats
        Standard deviation per sample on (Tsec_evap_out °C, TSH K).
    sensors : str
        The sensor classes it stands for (the module docstring gives the reasoning).
    """

    name: str
    sigma: tuple[float, float]
    sensors: str


_SENSOR = SENSOR_SIGMA

#: The named levels, by name.
NOISE_LEVELS = {
    "sensor": NoiseLevel(
        "sensor", _SENSOR,
        "Tsec_evap_out: Pt100 class A with a 4-20 mA transmitter; TSH: pressure transducer "
        "(saturation temperature) and clamp-on surface sensor, errors added in quadrature"),
    "sensor-4x": NoiseLevel(
        "sensor-4x", (4 * _SENSOR[0], 4 * _SENSOR[1]),
        "4 x sensor: a cheap installation (class-B element, coarse transmitter, poorly coupled "
        "surface sensor, long cables); the stress level"),
}


def parse_noise(text: str, field: str = "--noise") -> float | list[float]:
    """The σ a ``--noise`` text names: a level of :data:`NOISE_LEVELS` or the numeric form.

    Parameters
    ----------
    text : str
        ``sensor``, ``sensor-4x``, ``SIGMA`` (both outputs) or ``SIGMA1,SIGMA2`` (°C, K), each in
        [0, :data:`NOISE_MAX`].
    field : str
        The name of the option, for the messages.

    Returns
    -------
    float or list of 2 floats
        One number for ``SIGMA`` (as the runner takes it), two for the other forms.

    Raises
    ------
    ValueError
        One line naming ``field``, the text and the allowed names and range.

    Examples
    --------
    >>> parse_noise("sensor"), parse_noise("0.1"), parse_noise("0.05,0.1")
    ([0.05, 0.1], 0.1, [0.05, 0.1])
    """
    text = text.strip()
    if text in NOISE_LEVELS:
        return list(NOISE_LEVELS[text].sigma)
    names = ", ".join(NOISE_LEVELS)
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{field} {text!r}: expected SIGMA or SIGMA1,SIGMA2 (numbers) or a "
                         f"level name ({names})") from None
    if len(values) not in (1, 2) or not all(math.isfinite(v) and 0 <= v <= NOISE_MAX
                                            for v in values):
        raise ValueError(f"{field} {text!r}: expected one or two numbers in the allowed range "
                         f"[0, {NOISE_MAX:g}] (°C, K), or a level name ({names})")
    return values[0] if len(values) == 1 else values


def noise_seeds(n: int, field: str = "--noise-seeds") -> list[int]:
    """The seeds 1 .. n of a multi-seed benchmark.

    Raises
    ------
    ValueError
        If ``n`` is not an integer in [1, :data:`NOISE_SEEDS_MAX`].
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= NOISE_SEEDS_MAX:
        raise ValueError(f"{field} = {n!r} is outside the allowed range [1, {NOISE_SEEDS_MAX}]")
    return list(range(1, int(n) + 1))


def _sigma_pair(noise_std) -> tuple[float, float] | None:
    if noise_std is None:
        return None
    return tuple(float(x) for x in np.broadcast_to(np.asarray(noise_std, dtype=float), (2,)))


@dataclass
class NoiseBenchmark:
    """A controller against its references over noise seeds (common random numbers).

    Attributes
    ----------
    controller : str
        The controller under test.
    against : tuple of str
        The reference controllers.
    noise_std : tuple of 2 floats or None
        σ on (y1 °C, y2 K); None for clean runs (then ``seeds`` is ``(None,)``).
    seeds : tuple
        The noise seeds, one run per controller and seed.
    per_seed : pandas.DataFrame
        Tidy: one row per (seed, reference, outputs, index) with columns ``seed``,
        ``reference``, ``outputs`` (``"true"`` or ``"measured"``), ``index`` (``RIAE1`` ..
        ``RIAVU2``, ``J``) and ``value`` (inf for a ratio against a zero reference index).
    raw : pandas.DataFrame
        Tidy: one row per (controller, seed, outputs, index) with the raw index in ``value``.
    meta : dict
        ``(controller, seed) -> run metadata`` (:attr:`refrig.benchmark.runner.RunResult.meta`)
        when the runs were made here.
    """

    controller: str
    against: tuple[str, ...]
    noise_std: tuple[float, float] | None
    seeds: tuple
    per_seed: pd.DataFrame
    raw: pd.DataFrame
    meta: dict = field(default_factory=dict)

    def summary(self) -> pd.DataFrame:
        """Mean, standard deviation, minimum and maximum over the seeds.

        Returns
        -------
        pandas.DataFrame
            Indexed by (``reference``, ``outputs``, ``index``) in the order of
            :attr:`per_seed`, columns ``mean``, ``std`` (sample standard deviation, ddof = 1;
            NaN for one seed), ``min``, ``max`` and ``n`` (the number of seeds).
        """
        return summarize_seeds(self.per_seed)

    def headline(self, reference: str, outputs: str = "true") -> pd.Series:
        """The mean over the seeds of every relative entry and J against ``reference``."""
        return self.summary().loc[(reference, outputs), "mean"]


def summarize_seeds(per_seed: pd.DataFrame) -> pd.DataFrame:
    """Mean, std (ddof = 1), min, max and n of ``value`` over the seeds of a tidy table with
    columns ``reference, outputs, index, value`` (see :attr:`NoiseBenchmark.per_seed`)."""
    keys = ["reference", "outputs", "index"]
    grouped = per_seed.groupby(keys, sort=False)["value"]
    with np.errstate(invalid="ignore"):  # inf entries (a zero reference index) give NaN spreads
        out = pd.DataFrame({"mean": grouped.mean(), "std": grouped.std(ddof=1),
                            "min": grouped.min(), "max": grouped.max(), "n": grouped.size()})
    return out


def noise_benchmark_from_records(
    records: Mapping[tuple[str, object], pd.DataFrame],
    controller: str,
    against: Sequence[str],
    scenario: Scenario,
    seeds: Sequence,
    noise_std=None,
    meta: dict | None = None,
) -> NoiseBenchmark:
    """The comparison over seeds from recorded runs.

    Parameters
    ----------
    records : mapping
        ``(name, seed) -> record`` (:data:`refrig.benchmark.runner.COLUMNS`) for the controller
        under test and every reference at every seed; the records of one seed must have been
        run with that seed (the same noise for all: common random numbers).
    controller, against
        The controller under test and the references, as the keys of ``records`` name them.
    scenario : Scenario
        The scenario of every run.
    seeds : sequence
        The seeds, in the order of the tables.
    noise_std : float or pair, optional
        σ the records were run with (stored in the result only).
    meta : dict, optional
        Run metadata to keep in the result.

    Returns
    -------
    NoiseBenchmark
        Without run metadata unless ``meta`` gives it.

    Raises
    ------
    ValueError
        If a record is missing.
    """
    against = tuple(dict.fromkeys(against))
    names = list(dict.fromkeys([controller, *against]))
    missing = [(n, s) for s in seeds for n in names if (n, s) not in records]
    if missing:
        raise ValueError(f"records lack the runs {missing} (every controller at every seed)")
    rel_rows, raw_rows = [], []
    for seed in seeds:
        for outputs in OUTPUT_KINDS:
            raw = {n: raw_indices(records[(n, seed)], scenario, outputs) for n in names}
            for n in names:
                raw_rows += [{"controller": n, "seed": seed, "outputs": outputs, "index": k,
                              "value": v} for k, v in raw[n].items()]
            for ref in against:
                rel = relative_indices(raw[controller], raw[ref])
                rel_rows += [{"seed": seed, "reference": ref, "outputs": outputs, "index": k,
                              "value": v} for k, v in rel.items()]
    return NoiseBenchmark(controller=controller, against=against,
                          noise_std=_sigma_pair(noise_std), seeds=tuple(seeds),
                          per_seed=pd.DataFrame(rel_rows), raw=pd.DataFrame(raw_rows),
                          meta=dict(meta or {}))


def run_noise_seeds(
    controller: str,
    against: Sequence[str],
    scenario: Scenario,
    noise_std,
    seeds: Sequence[int],
    *,
    params: dict | None = None,
    make: Callable | None = None,
    plant_factory: Callable | None = None,
    progress: bool = False,
) -> NoiseBenchmark:
    """Run a controller and its references over noise seeds and compare them.

    At every seed each controller runs the scenario once with that seed: the same noise
    sequence for all of them (common random numbers, see the module docstring). The runs are
    made one after the other; :func:`noise_benchmark_from_records` takes records made any other
    way.

    Parameters
    ----------
    controller : str
        The controller under test (a name :func:`refrig.benchmark.registry.make_controller`
        knows, or ``module:Class``).
    against : sequence of str
        The reference controllers.
    scenario : Scenario
    noise_std : float, pair or None
        σ on (y1 °C, y2 K), e.g. ``NOISE_LEVELS["sensor"].sigma``; None runs every controller
        once without noise (the clean comparison, ``seeds`` ignored and recorded as ``(None,)``).
    seeds : sequence of int
        The noise seeds (e.g. :func:`noise_seeds`).
    params : dict, optional
        Keyword arguments of the controller under test.
    make : callable, optional
        ``make(name, **params) -> controller``; default
        :func:`refrig.benchmark.registry.make_controller`.
    plant_factory : callable, optional
        Makes the plant of a run; default one :func:`refrig.benchmark.runner.new_simulator`
        reused for every run (its ``reset`` goes to the same steady state every time).
    progress : bool
        Show a progress bar per run.

    Returns
    -------
    NoiseBenchmark
        Every entry on the true outputs (the headline: the measured-output IAE carries a noise
        floor common to every controller, which pulls every ratio toward 1; the module
        docstring) and on the measured outputs.

    Raises
    ------
    ValueError
        If ``params`` is given and the controller is also a reference, or as the runner raises.
    """
    from refrig.benchmark.runner import new_simulator, run_closed_loop

    if make is None:
        from refrig.benchmark.registry import make_controller as make
    against = tuple(dict.fromkeys(against))
    if params and controller in against:
        raise ValueError(f"params: {controller} is also a reference; the parameters would "
                         "apply to one of the two runs only")
    if plant_factory is None:
        shared = new_simulator()

        def plant_factory():
            return shared

    seeds = (None,) if noise_std is None else tuple(seeds)
    if not seeds:
        raise ValueError("seeds: expected at least one noise seed (e.g. noise_seeds(5))")
    names = list(dict.fromkeys([controller, *against]))
    records, meta = {}, {}
    for seed in seeds:
        for name in names:
            ctl = make(name, **(params or {})) if name == controller else make(name)
            run = run_closed_loop(ctl, scenario, plant=plant_factory(), noise_std=noise_std,
                                  seed=seed, progress=progress)
            records[(name, seed)] = run.data
            meta[(name, seed)] = run.meta
    return noise_benchmark_from_records(records, controller, against, scenario, seeds,
                                        noise_std=noise_std, meta=meta)


def j_table(results: Mapping[str, NoiseBenchmark], clean: Mapping[str, NoiseBenchmark],
            reference: str) -> pd.DataFrame:
    """J against ``reference`` of several controllers, clean and over noise seeds.

    Parameters
    ----------
    results : mapping
        ``label -> NoiseBenchmark`` under noise.
    clean : mapping
        ``label -> NoiseBenchmark`` without noise (the same labels).
    reference : str
        A reference controller of every result.

    Returns
    -------
    pandas.DataFrame
        One row per label; columns ``clean``, then ``true mean``, ``true std``, ``measured
        mean``, ``measured std`` over the seeds.
    """
    rows = {}
    for label, res in results.items():
        s = res.summary()
        row = {"clean": clean[label].headline(reference)["J"]}
        for outputs in OUTPUT_KINDS:
            row[f"{outputs} mean"] = s.loc[(reference, outputs, "J"), "mean"]
            row[f"{outputs} std"] = s.loc[(reference, outputs, "J"), "std"]
        rows[label] = row
    return pd.DataFrame.from_dict(rows, orient="index")
