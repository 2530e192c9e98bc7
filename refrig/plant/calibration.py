"""Calibration of the plant: the valve coefficient, displacement and charge that put its
steady state on the paper's operating point, and the parameter file written with them.
"""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca
import numpy as np

from refrig.errors import ValidRegionError
from refrig.files import write_text_atomic
from refrig.paths import PLANT_PARAMETERS_FILE
from refrig.plant.equations import N_STATES, X_SCALE
from refrig.plant.model import Plant
from refrig.plant.signals import D0, U0, Y0

__all__ = ["CALIBRATED", "calibrate", "write_calibration"]

#: The calibrated parameters, by name in :func:`calibrate`'s result -> key in the parameter file.
CALIBRATED = {"valve_flow_coefficient_m2": "flow_coefficient_m2",
              "comp_displacement_m3": "displacement_m3", "charge_kg": "charge_kg"}


def calibrate(plant: Plant, u=U0, d=D0, y_target=Y0,
              subcooling_K: float | None = None, n_homotopy: int = 10) -> dict[str, float]:
    """Valve coefficient, displacement and charge that put the steady state on the target.

    Solves, for the state x and theta = (valve flow coefficient, displacement), the steady-state
    equations together with y(x) = y_target and a subcooling of ``subcooling_K`` (default: the
    parameter file's ``nominal_subcooling_K``) by damped Gauss-Newton; the charge is then the
    refrigerant mass of that state. Returns the three values (SI) and the resulting state.
    """
    sc = plant.params.nominal_subcooling_K if subcooling_K is None else float(subcooling_K)
    u = np.asarray(u, dtype=float)
    d = np.asarray(d, dtype=float)
    x_sym = ca.SX.sym("x", N_STATES)
    th = ca.SX.sym("theta", 2)
    target = ca.SX.sym("target", 3)
    sym = plant.symbolic
    f = sym["f_theta"](x_sym, u, d, th) / X_SCALE
    res = ca.vertcat(f, sym["y_theta"](x_sym, u, th) - target[:2],
                     sym["subcool_theta"](x_sym, u, th) - target[2])
    z = ca.vertcat(x_sym, th)
    fun = ca.Function("calib", [z, target], [res, ca.jacobian(res, z)])
    theta0 = plant.theta

    # start from the steady state that holds the charge of the rough initial guess, and move
    # the targets there in steps (homotopy): Newton from far away is not reliable
    ss = plant.steady_state(u, d, charge_kg=plant.charge_kg(plant.initial_guess(u, d)))
    start = np.r_[ss.y, ss.cycle["TSC_K"]]
    goal = np.r_[np.asarray(y_target, dtype=float), sc]
    zsol = np.r_[ss.x, 0.0, 0.0]
    for lam in np.linspace(0.0, 1.0, n_homotopy + 1)[1:]:
        tgt = start + lam * (goal - start)

        def rj(zz, tgt=tgt):
            # theta in log form, relative to its initial value: positive and of unit scale
            zz = np.asarray(zz)
            r, J = fun(np.r_[zz[:N_STATES], theta0 * np.exp(zz[N_STATES:])], tgt)
            J = np.asarray(J)
            J[:, N_STATES:] = J[:, N_STATES:] * (theta0 * np.exp(zz[N_STATES:]))
            return np.asarray(r).ravel(), J

        try:
            zsol, _norm = plant._newton(rj, zsol, np.r_[X_SCALE, 1.0, 1.0])
        except ValidRegionError as err:
            raise ValidRegionError(f"calibration failed at target {tgt} (on the way from "
                                   f"{start} to {goal}): {err}") from None
    x = zsol[:N_STATES]
    theta = theta0 * np.exp(zsol[N_STATES:])
    charge = float(plant._charge(x))
    return {"valve_flow_coefficient_m2": float(theta[0]), "comp_displacement_m3": float(theta[1]),
            "charge_kg": charge, "x": x}


def write_calibration(values: dict[str, float], source: str | Path = PLANT_PARAMETERS_FILE,
                      path: str | Path | None = None) -> Path:
    """Write a parameter file: ``source`` with the :data:`CALIBRATED` values replaced.

    Everything else in ``source`` (comments, reasons, the other values) is kept as it is.
    ``path`` defaults to ``source`` (in place); the file is written atomically, and not at all if
    ``source`` does not have exactly one entry of each calibrated key.
    """
    source = Path(source)
    text = source.read_text()
    for name, key in CALIBRATED.items():
        pattern = re.compile(rf"^({key} = \{{ value = )([^,]+)(,)", re.MULTILINE)
        text, n = pattern.subn(rf"\g<1>{values[name]!r}\g<3>", text)
        if n != 1:
            raise ValueError(f"{source}: expected one entry '{key}', found {n}")
    return write_text_atomic(text, source if path is None else path)

