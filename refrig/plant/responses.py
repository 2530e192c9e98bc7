"""Open-loop runs of the plant: input sequences, step responses, and the steady inputs that
give wanted outputs (whether a reference is reachable).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from refrig.errors import ValidRegionError
from refrig.plant.equations import N_STATES, X_SCALE
from refrig.plant.model import Plant, SteadyState
from refrig.plant.signals import D0, DISTURBANCES, INPUTS, OUTPUTS, U0, U_MAX, U_MIN

__all__ = ["inputs_for_outputs", "simulate_open_loop", "step_response"]


def simulate_open_loop(plant: Plant, u_seq, d_seq=None, x0=None, cycle: bool = True):
    """Open-loop run: u_seq[k] and d_seq[k] held over [t_k, t_k+1).

    Parameters
    ----------
    u_seq : array (n, 2)
        Inputs (Av %, N Hz) for k = 0 .. n-1.
    d_seq : array (n, 4), optional
        Disturbances; default the nominal ones.
    x0 : array, optional
        Initial state; default the steady state for u_seq[0], d_seq[0].
    cycle : bool
        Also record every cycle variable.

    Returns
    -------
    pandas.DataFrame
        ``t`` (s) for k = 0 .. n, the inputs and disturbances applied from t_k on (the last
        row repeats the last ones), the outputs and (optionally) the cycle variables at t_k.
    """
    import pandas as pd

    u_seq = np.atleast_2d(np.asarray(u_seq, dtype=float))
    n = u_seq.shape[0]
    d_seq = np.tile(D0, (n, 1)) if d_seq is None else np.atleast_2d(np.asarray(d_seq, dtype=float))
    if d_seq.shape != (n, 4):
        raise ValueError(f"d_seq must have shape ({n}, 4), got {d_seq.shape}")
    x = plant.steady_state(u_seq[0], d_seq[0]).x if x0 is None else np.asarray(x0, dtype=float)
    rows = []
    for k in range(n + 1):
        uk = u_seq[min(k, n - 1)]
        dk = d_seq[min(k, n - 1)]
        row = {"t": k * plant.Ts_s}
        row.update(dict(zip(INPUTS, uk)))
        row.update(dict(zip(DISTURBANCES, dk)))
        if cycle:
            row.update(plant.cycle_variables(x, uk, dk))
        else:
            row.update(dict(zip(OUTPUTS, plant.outputs(x))))
        rows.append(row)
        if k < n:
            try:
                x = plant.step_state(x, uk, dk)
            except ValidRegionError as exc:
                raise ValidRegionError(f"plant left its valid region in the step from "
                                       f"t = {k * plant.Ts_s:g} s: {exc}") from exc
    return pd.DataFrame(rows)


def step_response(plant: Plant, input_name: str, step: float, duration_s: float = 600.0,
                  step_time_s: float = 10.0, u0=U0, d0=D0, cycle: bool = True):
    """Open-loop step on one input from the steady state at (u0, d0).

    ``input_name`` is ``"av"`` (step in %) or ``"n"`` (step in Hz). Returns the DataFrame of
    :func:`simulate_open_loop`.
    """
    keys = {"av": 0, "n": 1}
    if input_name not in keys:
        raise ValueError(f"input must be one of {sorted(keys)}, got {input_name!r}")
    if not (math.isfinite(step) and math.isfinite(duration_s) and duration_s > 0):
        raise ValueError("step and duration must be finite, duration positive")
    j = keys[input_name]
    u1 = np.asarray(u0, dtype=float).copy()
    u1[j] += step
    if not U_MIN[j] <= u1[j] <= U_MAX[j]:
        raise ValueError(f"{INPUTS[j]} after the step is {u1[j]}, outside "
                         f"[{U_MIN[j]}, {U_MAX[j]}]")
    n = round(duration_s / plant.Ts_s)
    k_step = round(step_time_s / plant.Ts_s)
    u_seq = np.tile(np.asarray(u0, dtype=float), (n, 1))
    u_seq[k_step:] = u1
    return simulate_open_loop(plant, u_seq, np.tile(np.asarray(d0, dtype=float), (n, 1)),
                              cycle=cycle)


def inputs_for_outputs(plant: Plant, y_target, d=D0, u_start=U0,
                       n_homotopy: int = 10) -> SteadyState:
    """The steady state whose outputs equal y_target, with the inputs as unknowns.

    Tells whether a reference is reachable at steady state. The plant saturates its inputs
    inside, so the search is confined to the input box: a ValidRegionError means that no
    steady state with the inputs in the box (and the plant in its valid region) holds
    y_target. Solved by Newton's method with a homotopy from the outputs at ``u_start``.
    """
    d = plant.check_disturbances(d)
    ss = plant.steady_state(u_start, d)
    x_sym, u_sym, tgt = ca.SX.sym("x", N_STATES), ca.SX.sym("u", 2), ca.SX.sym("y", 2)
    th = ca.DM(plant.theta)
    # f saturates u to the input box, so a u outside it acts as its saturated value: Newton
    # can only find steady states that the box allows (the docstring's "confined to the box")
    sym = plant.symbolic
    res = ca.vertcat(sym["f"](x_sym, u_sym, d) / X_SCALE,
                     sym["charge"](x_sym) - plant.params.charge_kg,
                     sym["y_theta"](x_sym, u_sym, th) - tgt)
    z = ca.vertcat(x_sym, u_sym)
    fun = ca.Function("io", [z, tgt], [res, ca.jacobian(res, z)])
    zz = np.r_[ss.x, ss.u]
    y0 = ss.y
    for lam in np.linspace(0, 1, n_homotopy + 1)[1:]:
        t = y0 + lam * (np.asarray(y_target, dtype=float) - y0)

        def rj(z_, t=t):
            r, J = fun(z_, t)
            return np.asarray(r).ravel(), np.asarray(J)

        zz, norm = plant._newton(rj, zz, np.r_[X_SCALE, 1.0, 1.0])
    x, u = zz[:N_STATES], zz[N_STATES:]
    return SteadyState(x=x, u=u, d=d, y=plant.outputs(x), cycle=plant.cycle_variables(x, u, d),
                       residual=float(norm))
