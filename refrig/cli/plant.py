"""The ``refrig steady-state``, ``refrig step-response`` and ``refrig calibrate`` subcommands.

``refrig steady-state [--av PCT] [--n HZ] [--plant-params FILE] [--json FILE]`` solves the
plant's steady state for the inputs (default: the nominal operating point) and the nominal
secondary fluxes, prints the outputs and the cycle variables as a table with units, and
optionally writes them to JSON.

``refrig calibrate [--parameters FILE] [--out FILE]`` recomputes the calibrated entries of the
parameter file (valve coefficient, displacement, charge: :func:`refrig.plant.calibration.calibrate`)
and writes them into it (or into a copy), leaving every other line as it is.

``refrig step-response --input {av,n} --step DELTA [--duration S] [--plant-params FILE] --out
FILE.csv`` runs an open-loop step of one input from the steady state at the nominal inputs (the
step at t = 10 s) and writes the record: ``t`` and every input, disturbance, output and cycle
variable at each sample.

Both take ``--plant-params FILE.toml``: the plant of that parameter file (a variant of ``refrig
plant sample``) instead of the nominal one, at the same inputs and secondary fluxes, so that a
variant's operating point and step response can be set beside the nominal plant's.

``refrig plant sample --seed S --out FILE.toml`` writes the plant variant of seed ``S``
(:func:`refrig.plant.variants.write_parameter_file`): a full parameter file, each parameter with
a ``variation`` range in the nominal file multiplied by a log-uniform factor in that range;
``--plant-params FILE.toml`` on ``simulate``, ``benchmark``, ``scenario check``, ``steady-state``
and ``step-response`` runs it.

Bad input (an input outside [10, 100] % or [30, 50] Hz, a non-finite number, an unwritable
file) and a plant leaving its valid region are reported as one line with exit code 2, and
nothing is written: the file is written only after the computation succeeded, atomically.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from refrig.files import CommandFiles, write_text_atomic
from refrig.plant.signals import D0, DISTURBANCES, OUTPUTS, U0, U_MAX, U_MIN

# refrig.plant.model imports CasADi, so it is imported inside the run functions (``refrig --help``
# stays quick); the limits and the operating point come from refrig.plant.signals, which is light
#: Time of the step in ``step-response`` (s): ten samples of the steady state before it.
STEP_TIME_S = 10.0
#: Sampling period of the default plant (s); ``--duration`` must be a whole number of them.
TS_S = 1.0
#: Longest ``--duration`` accepted (s): a day of samples at Ts = 1 s.
MAX_DURATION_S = 86400.0

#: Units by name suffix, longest first, for the printed table.
_UNITS = (
    ("_J_kgK", "J/(kg K)"), ("_J_kg", "J/kg"), ("_kg_s", "kg/s"), ("_pct", "%"), ("_Hz", "Hz"),
    ("_Pa", "Pa"), ("_kg", "kg"), ("_W", "W"), ("_C", "°C"), ("_K", "K"), ("_m", "m"),
)


# --- checks and files ---------------------------------------------------------------------------


def _check_range(option: str, value: float, lo: float, hi: float, unit: str) -> float:
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{option} = {value} is outside the allowed range [{lo:g}, {hi:g}] {unit}")
    return float(value)


def unit_of(name: str) -> str:
    """The unit of a signal from its name's suffix (``-`` for dimensionless ones)."""
    for suffix, unit in _UNITS:
        if name.endswith(suffix):
            return unit
    return "-"


def format_table(values: dict[str, float]) -> str:
    """An aligned three-column table: name, value, unit."""
    width = max(len(k) for k in values)
    lines = []
    for k, v in values.items():
        lines.append(f"{k:<{width}}  {v:>14.6g}  {unit_of(k)}")
    return "\n".join(lines)


# --- steady-state -------------------------------------------------------------------------------


def add_steady_state_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--av", type=float, default=float(U0[0]), metavar="PCT",
                        help=f"valve opening, %% in [{U_MIN[0]:g}, {U_MAX[0]:g}] "
                             f"(default {U0[0]:g})")
    parser.add_argument("--n", type=float, default=float(U0[1]), metavar="HZ",
                        help=f"compressor speed, Hz in [{U_MIN[1]:g}, {U_MAX[1]:g}] "
                             f"(default {U0[1]:g})")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="also write the inputs, disturbances, outputs and cycle variables "
                             "to this JSON file")
    _add_plant_params(parser)


def _add_plant_params(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plant-params", type=Path, default=None, metavar="FILE.toml",
                        help="the plant of this parameter file (format of "
                             "data/input/plant/parameters.toml, e.g. from `refrig plant "
                             "sample`) instead of the nominal one")


def _plant(plant_params: Path | None):
    """The nominal plant, or the one of the parameter file ``plant_params``."""
    if plant_params is None:
        from refrig.plant.model import default_plant

        return default_plant()
    from refrig.benchmark.mismatch import PlantFile

    return PlantFile(plant_params).plant


def steady_state_record(av_pct: float, n_hz: float,
                        plant_params: Path | None = None) -> dict[str, float]:
    """Inputs, nominal disturbances, outputs and cycle variables of the steady state, of the
    nominal plant or of the one of the parameter file ``plant_params``.

    Raises
    ------
    ValueError
        If an input is outside its range or not finite, the parameter file is missing or
        invalid, or the plant has no valid steady state.
    """
    av = _check_range("--av", av_pct, U_MIN[0], U_MAX[0], "%")
    n = _check_range("--n", n_hz, U_MIN[1], U_MAX[1], "Hz")
    plant = _plant(plant_params)
    try:
        ss = plant.steady_state(np.array([av, n]), D0)
    except ValueError as exc:  # ValidRegionError included
        raise ValueError(f"--av {av:g} %, --n {n:g} Hz: the plant has no valid steady state "
                         f"there: {exc}") from exc
    record = {"Av_pct": av, "N_Hz": n}
    record.update({k: float(v) for k, v in zip(DISTURBANCES, ss.d)})
    record.update({k: float(v) for k, v in zip(OUTPUTS, ss.y)})
    record.update({k: float(v) for k, v in ss.cycle.items() if k not in record})
    record["residual"] = float(ss.residual)
    return record


def _plant_files(plant_params: Path | None = None) -> CommandFiles:
    """The files of a command on a plant: its parameter file (the nominal one, or
    ``--plant-params``) is an input."""
    from refrig.paths import PLANT_PARAMETERS_FILE

    files = CommandFiles()
    if plant_params is None:
        files.input(PLANT_PARAMETERS_FILE, "the plant's parameter file")
    else:
        files.input(plant_params, "--plant-params")
    return files


def run_steady_state(args: argparse.Namespace) -> int:
    files = _plant_files(args.plant_params)
    out = None if args.json is None else files.output(args.json, "--json")
    record = steady_state_record(args.av, args.n, args.plant_params)
    print(format_table(record))
    if out is not None:
        write_text_atomic(json.dumps(record, indent=2, allow_nan=False) + "\n", out)
        print(f"wrote {args.json}")
    return 0


# --- step-response ------------------------------------------------------------------------------


def add_step_response_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--input", required=True, choices=("av", "n"),
                        help="the input stepped: av (valve opening, %%) or n (compressor speed, Hz)")
    parser.add_argument("--step", required=True, type=float, metavar="DELTA",
                        help="size of the step (%% for av, Hz for n); the input after the step "
                             "must stay in its range")
    parser.add_argument("--duration", type=float, default=600.0, metavar="S",
                        help=f"length of the run, s (default 600; the step is at "
                             f"t = {STEP_TIME_S:g} s)")
    parser.add_argument("--out", required=True, type=Path, metavar="FILE.csv",
                        help="CSV file of the record")
    _add_plant_params(parser)


def step_response_record(input_name: str, step: float, duration_s: float,
                         plant_params: Path | None = None):
    """The open-loop step response as a DataFrame (see :func:`refrig.plant.responses.step_response`),
    of the nominal plant or of the one of the parameter file ``plant_params``.

    Raises
    ------
    ValueError
        If the step is not finite or takes the input out of its range, if the duration is not
        in [STEP_TIME_S + TS_S, MAX_DURATION_S] or not a whole number of samples, or if the
        plant leaves its valid region (the message gives the time).
    """
    from refrig.plant.responses import step_response

    j = {"av": 0, "n": 1}[input_name]
    unit = ("%", "Hz")[j]
    if not math.isfinite(step):
        raise ValueError(f"--step = {step} must be a finite number ({unit})")
    after = float(U0[j]) + step
    if not U_MIN[j] <= after <= U_MAX[j]:
        raise ValueError(f"--step = {step:g} takes {('Av', 'N')[j]} from {U0[j]:g} to "
                         f"{after:g} {unit}, outside the allowed range [{U_MIN[j]:g}, "
                         f"{U_MAX[j]:g}] {unit}")
    lo = STEP_TIME_S + TS_S
    if not (math.isfinite(duration_s) and lo <= duration_s <= MAX_DURATION_S):
        raise ValueError(f"--duration = {duration_s} is outside the allowed range "
                         f"[{lo:g}, {MAX_DURATION_S:g}] s (the step is at t = {STEP_TIME_S:g} s)")
    samples = duration_s / TS_S
    if abs(samples - round(samples)) > 1e-9 * max(1.0, samples):
        raise ValueError(f"--duration = {duration_s:g} is not a whole number of samples "
                         f"(Ts = {TS_S:g} s); give e.g. {round(samples) * TS_S:g}")
    return step_response(_plant(plant_params), input_name, step, duration_s=duration_s,
                         step_time_s=STEP_TIME_S, cycle=True)


def run_step_response(args: argparse.Namespace) -> int:
    out = _plant_files(args.plant_params).output(args.out, "--out")
    df = step_response_record(args.input, args.step, args.duration, args.plant_params)
    write_text_atomic(df.to_csv(index=False), out)
    print(f"wrote {args.out}: {len(df)} samples, {df.shape[1]} columns")
    return 0


# --- calibrate ----------------------------------------------------------------------------------


def _add_parameters_option(parser: argparse.ArgumentParser, what: str) -> None:
    from refrig.paths import PLANT_PARAMETERS_FILE

    parser.add_argument("--parameters", type=Path, default=PLANT_PARAMETERS_FILE, metavar="FILE",
                        help=f"{what} (default: data/input/plant/parameters.toml)")


def _existing_parameters(args: argparse.Namespace) -> Path:
    if not args.parameters.is_file():
        raise ValueError(f"--parameters {args.parameters}: no such file")
    return args.parameters


def add_calibrate_arguments(parser: argparse.ArgumentParser) -> None:
    _add_parameters_option(parser, "the plant's parameter file")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="where to write the calibrated file (default: --parameters, "
                             "in place)")


def run_calibrate(args: argparse.Namespace) -> int:
    from refrig.plant.calibration import CALIBRATED, calibrate, write_calibration
    from refrig.plant.model import Plant

    files = CommandFiles()
    files.input(args.parameters, "--parameters")
    _existing_parameters(args)
    # in place (the default) is an update: the file is read in full before it is written
    out = files.output(args.parameters if args.out is None else args.out, "--out",
                       replaces=args.parameters)
    plant = Plant(args.parameters)
    values = calibrate(plant)
    for name in CALIBRATED:
        old = getattr(plant.params, name)
        print(f"{name:<26} {values[name]:.10g}  (was {old:.10g}, relative change "
              f"{values[name] / old - 1:+.2e})")
    write_calibration(values, args.parameters, out)
    print(f"wrote {args.parameters if args.out is None else args.out}")
    return 0


# --- plant sample -------------------------------------------------------------------------------


def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(title="plant commands", metavar="ACTION", dest="action")
    smp = sub.add_parser("sample", help="write the plant variant of a seed as a parameter file",
                         description="Write the plant variant of a seed (every parameter with a "
                                     "variation range drawn log-uniformly in it) as a parameter "
                                     "file.")
    smp.add_argument("--seed", type=int, required=True, metavar="S",
                     help="seed of the variant, an integer in [0, 2**32 - 1]")
    smp.add_argument("--out", required=True, type=Path, metavar="FILE.toml",
                     help="the parameter file to write")
    _add_parameters_option(smp, "the nominal parameter file with the ranges")


def run_plant(args: argparse.Namespace) -> int:
    if getattr(args, "action", None) != "sample":
        raise ValueError("an action is required: sample")
    from refrig.paths import PLANT_PARAMETERS_FILE
    from refrig.plant.variants import check_seed, write_parameter_file

    seed = check_seed(args.seed, "--seed")
    files = _plant_files()
    files.input(args.parameters, "--parameters")
    _existing_parameters(args)
    out = files.output(args.out, "--out")
    command = f"refrig plant sample --seed {seed} --out {args.out}"
    if args.parameters.resolve() != PLANT_PARAMETERS_FILE.resolve():
        command += f" --parameters {args.parameters}"
    _, variant = write_parameter_file(seed, out, command=command, base=args.parameters)
    n = len(variant.as_dict())
    print(f"wrote {args.out}: plant variant of seed {seed} ({n} parameters)")
    return 0
