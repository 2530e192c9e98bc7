"""The ``refrig identify`` subcommand: identify the 4th-order model from step experiments.

``refrig identify [--out FILE] [--av-step PCT] [--n-step HZ] [--duration S] [--no-progress]``
runs the step experiments of :mod:`refrig.identification.state_space` on the plant re-creation from the
nominal steady state, fits the model, prints the fits per output (identification and validation
experiments), the poles and the DC gains beside the plant's exact linearization, and writes the
model with its experiments and figures to ``FILE`` (default
``data/generated/models/identified_4th_order.json``). The file is written only after everything succeeded.

Bad options and a plant leaving its valid region are reported as one line with exit code 2.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``refrig identify``."""
    # the default from refrig.paths: importing the identification module (SciPy's signal and
    # optimize packages) here would cost every refrig command a second or more at start
    from refrig.paths import IDENTIFIED_MODEL_FILE

    parser.add_argument("--out", type=Path, default=IDENTIFIED_MODEL_FILE,
                        help="model file (JSON) to write (default: %(default)s)")
    parser.add_argument("--av-step", type=float, default=5.0, metavar="PCT",
                        help="size of the identification steps on Av, %% (default: %(default)s; "
                             "validation steps are 3/5 of it)")
    parser.add_argument("--n-step", type=float, default=2.0, metavar="HZ",
                        help="size of the identification steps on N, Hz (default: %(default)s; "
                             "validation steps are 3/4 of it)")
    parser.add_argument("--duration", type=float, default=600.0, metavar="S",
                        help="length of each identification experiment, s (default: %(default)s)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _check(name: str, value: float, lo: float, hi: float, unit: str) -> None:
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} = {value} is outside the allowed range [{lo:g}, {hi:g}] {unit}")


def _fmt_fits(fits: dict) -> list[str]:
    return [f"    {name:<12s} {f[0]:8.2f} {f[1]:8.2f}" for name, f in fits.items()]


def run(args: argparse.Namespace) -> int:
    """Run the experiments, identify, print the summary, write the model."""
    # The step sizes are checked here with their own names; the experiments check the input
    # limits again (they also know the operating point).
    _check("--av-step", args.av_step, 0.1, 20.0, "%")
    _check("--n-step", args.n_step, 0.1, 10.0, "Hz")
    _check("--duration", args.duration, 60.0, 7200.0, "s")
    out = Path(args.out)
    if out.is_dir():
        raise ValueError(f"--out {out} is a directory, not a file")
    from refrig.files import CommandFiles
    from refrig.paths import PLANT_PARAMETERS_FILE

    # as every command: the folder must exist and be writable (no folder is made silently),
    # checked before the experiments
    files = CommandFiles()
    files.input(PLANT_PARAMETERS_FILE, "the plant's parameter file")
    out = files.output(out, "--out")

    from refrig import identification as ide
    from refrig.plant.model import PlantSimulator

    id_exp = ide.default_identification_experiments(args.av_step, args.n_step, args.duration)
    val_exp = ide.default_validation_experiments(0.6 * args.av_step, 0.75 * args.n_step)
    res = ide.identify(PlantSimulator(), id_exp, val_exp, progress=not args.no_progress)
    ide.save_result(res, out)

    meta = res.model.meta
    lines = [f"identified model written to {args.out}",
             f"  start chosen: {meta['start_chosen']} (of {len(res.candidates)} tried)",
             "  fit % (Tsec_evap_out, TSH), identification experiments:"]
    lines += _fmt_fits(res.fit_identification)
    lines.append("  fit % (Tsec_evap_out, TSH), validation experiments:")
    lines += _fmt_fits(res.fit_validation)
    lines.append("  poles, 1/s: " + ", ".join(f"{z:.4g}" for z in res.model.poles()))
    g = res.model.dc_gain()
    lines.append("  DC gain (rows Tsec_evap_out °C, TSH K; columns Av %, N Hz):")
    lines.append(f"    identified     {np.array2string(g, precision=5)}".replace("\n", " "))
    if res.linearization is not None:
        lines.append(f"    linearization  "
                     f"{np.array2string(res.linearization.dc_gain(), precision=5)}".replace("\n", " "))
        cmp = meta["plant_linearization"]
        lines.append("  fit % of the plant's exact linearization on the validation experiments:")
        lines += _fmt_fits(cmp["fit_percent_validation"])
    print("\n".join(lines))
    return 0
