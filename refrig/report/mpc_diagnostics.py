"""Diagnostics of RMPC runs for the "Observer and MPC" and "conditional integral" chapters.

Thin functions over a recorded run (the runner's table, :class:`refrig.benchmark.runner.RunResult.data`)
and the per-step ``RMPC.history`` (:class:`~refrig.control.rmpc.RMPC`), so that a user can draw the same figures and
tables for their own runs:

* :func:`output_estimates`: the observer's output ``ŷ`` against the measured ``y``;
* :func:`plan_vs_realised`: the plan of one MPC step against what the plant then did;
* :func:`solver_agreement`: the QP path against IPOPT on the MPC problem of one recorded step;
* :func:`window_end_errors` and :func:`segment_errors`: errors at the ends of the RITAE windows
  and over the last seconds of each constant segment of the scenario;
* :func:`refrig.plant.analysis.saturated_steady_state`: the best a controller can do on a segment with no steady
  state, N at its upper limit and the valve holding the superheat reference;
* :func:`run_variants`: runs of several controllers with their relative indices against
  reference runs (the ablation of the conditional integral).
"""

from __future__ import annotations

__all__ = [
    "SolverAgreement",
    "VariantRuns",
    "ci_segment_table",
    "ci_trace",
    "output_estimates",
    "plan_vs_realised",
    "run_variants",
    "segment_errors",
    "segment_of",
    "solver_agreement",
    "window_end_errors",
]

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from refrig.benchmark.indices import iae, relative_table
from refrig.benchmark.runner import run_closed_loop
from refrig.control.observer import zoh_discretize
from refrig.control.ocp import MultipleShootingSolver
from refrig.plant.analysis import scenario_segments

# Times in a recorded run are k * Ts in floating point: matched to the samples to this (s).
_T_ATOL_S = 1e-6


def _check_history(rmpc, run: pd.DataFrame) -> None:
    if len(rmpc.history) != len(run):
        raise ValueError(
            f"the controller's history has {len(rmpc.history)} steps but the run "
            f"{len(run)} rows: pass the controller of that run, right after it"
        )


def _row_of(run: pd.DataFrame, t_s: float) -> int:
    hits = np.flatnonzero(np.abs(run["t"].to_numpy(dtype=float) - t_s) <= _T_ATOL_S)
    if hits.size == 0:
        raise ValueError(
            f"t = {t_s} s is not a sample of the run ({run['t'].iloc[0]:g} to "
            f"{run['t'].iloc[-1]:g} s)"
        )
    return int(hits[0])


def output_estimates(rmpc, run: pd.DataFrame) -> pd.DataFrame:
    """The observer's output estimate at every sample of an RMPC run, with the measurement.

    Two estimates per output:

    * ``yj_hat``: ``y_op + C x̂(t_k) + D (u(t_k) - u_op)``, the output of the estimate the MPC
      started from at ``t_k`` (with the ``'foh'`` observer it has already used ``y(t_k)``);
    * ``yj_pred``: the model's one-step-ahead prediction ``C (A_d x̂(t_k-1) + B_d ũ(t_k-1))``
      (+ ``y_op`` and ``D ũ``), made before ``y(t_k)`` was measured (NaN at the first sample).

    Parameters
    ----------
    rmpc : refrig.control.rmpc.RMPC
        The controller of the run (its ``history`` has one record per row of ``run``).
    run : pandas.DataFrame
        The recorded run (columns ``t, y1, y2, u1, u2``).

    Returns
    -------
    pandas.DataFrame
        Columns ``t, y1, y2, y1_hat, y2_hat, y1_pred, y2_pred``.
    """
    _check_history(rmpc, run)
    m = rmpc.model
    X = np.array([h.x_hat for h in rmpc.history])
    U = run[["u1", "u2"]].to_numpy(dtype=float) - m.u_op
    Y_hat = m.y_op + X @ m.C.T + U @ m.D.T
    Ad, Bd = zoh_discretize(m.A, m.B, rmpc.Ts_s)
    Y_pred = np.full_like(Y_hat, np.nan)
    X_next = X[:-1] @ Ad.T + U[:-1] @ Bd.T
    Y_pred[1:] = m.y_op + X_next @ m.C.T + U[1:] @ m.D.T
    return pd.DataFrame({
        "t": run["t"].to_numpy(dtype=float),
        "y1": run["y1"].to_numpy(dtype=float), "y2": run["y2"].to_numpy(dtype=float),
        "y1_hat": Y_hat[:, 0], "y2_hat": Y_hat[:, 1],
        "y1_pred": Y_pred[:, 0], "y2_pred": Y_pred[:, 1],
    })


def plan_vs_realised(rmpc, run: pd.DataFrame, t_s: float) -> pd.DataFrame:
    """The plan the MPC made at ``t_s`` against what the plant then did, over the horizon.

    Parameters
    ----------
    rmpc : refrig.control.rmpc.RMPC
        The controller of the run, run with ``keep_predictions=True``.
    run : pandas.DataFrame
        The recorded run.
    t_s : float
        A sample time of the run whose step succeeded.

    Returns
    -------
    pandas.DataFrame
        One row per node of the horizon inside the run: ``t``, the predicted outputs
        ``y1_pred, y2_pred`` and planned inputs ``u1_plan, u2_plan`` (the control of the interval
        starting at the node; the last node keeps the last one), the realised ``y1, y2, u1, u2``,
        and ``r1_mpc, r2_mpc``, the reference the plan aimed at.
    """
    _check_history(rmpc, run)
    k = _row_of(run, t_s)
    rec = rmpc.history[k]
    if rec.y_pred is None:
        raise ValueError(f"no plan recorded at t = {t_s} s (failed step, or keep_predictions off)")
    nodes = rec.t_pred_s
    n_plan = rec.u_plan.shape[0]
    rows = []
    for j, t in enumerate(nodes):
        hits = np.flatnonzero(np.abs(run["t"].to_numpy(dtype=float) - t) <= _T_ATOL_S)
        if hits.size == 0:
            continue  # the horizon runs past the end of the run, or a node between samples
        i = int(hits[0])
        u_plan = rec.u_plan[min(j, n_plan - 1)]
        rows.append({
            "t": float(t), "y1_pred": rec.y_pred[j, 0], "y2_pred": rec.y_pred[j, 1],
            "u1_plan": u_plan[0], "u2_plan": u_plan[1],
            "y1": run["y1"].iloc[i], "y2": run["y2"].iloc[i],
            "u1": run["u1"].iloc[i], "u2": run["u2"].iloc[i],
            "r1_mpc": rec.r_mpc[0], "r2_mpc": rec.r_mpc[1],
        })
    return pd.DataFrame(rows)


@dataclass
class SolverAgreement:
    """The QP and IPOPT solutions of one recorded MPC problem (see :func:`solver_agreement`)."""

    t_s: float
    max_du: float
    cost_qp: float
    cost_ipopt: float
    u_qp: np.ndarray
    u_ipopt: np.ndarray
    n_active_bounds: int
    status_ipopt: str

    @property
    def cost_rel_diff(self) -> float:
        return abs(self.cost_ipopt - self.cost_qp) / max(1.0, abs(self.cost_qp))


def solver_agreement(rmpc, t_s: float, M: int = 80, tol: float = 1e-12) -> SolverAgreement:
    """Solve the MPC problem of the recorded step at ``t_s`` with both paths and compare.

    The problem is rebuilt from the record (the estimate ``x̂`` and ``r_MPC``): the condensed
    QP (exact, the controller's own path when ``solver='qp'``) and direct multiple shooting with
    ``M`` RK4 steps per interval and IPOPT at tolerance ``tol``. RK4's error falls as ``(h/M)^4``,
    and the cost's Hessian is ill-conditioned (the last intervals barely move the outputs), so
    small integration errors become larger control errors. Measured on problems of an rmpc run
    of the pid2018 scenario on the identified model: 40 steps per 1-s interval left up to 9e-6
    in the controls, 80 steps at most 5e-7, hence the default.
    """
    from refrig.control.ocp import CondensedQP

    k = int(np.argmin([abs(h.t_s - t_s) for h in rmpc.history]))
    rec = rmpc.history[k]
    if abs(rec.t_s - t_s) > _T_ATOL_S:
        raise ValueError(f"no recorded step at t = {t_s} s")
    m = rmpc.model
    r_dev = rec.r_mpc - m.y_op
    qp = CondensedQP(rmpc.lq, solver=rmpc.qp_solver if rmpc.solver == "qp" else "daqp")
    s_qp = qp.solve(rec.x_hat, r_dev)
    nlp = MultipleShootingSolver(rmpc.lq.to_ocp(), M=M, ipopt_options={"tol": tol})
    s_nlp = nlp.solve(rec.x_hat, r_dev)
    if not (s_qp.success and s_nlp.success):
        raise RuntimeError(f"a solver failed at t = {t_s} s: QP {s_qp.status}, "
                           f"IPOPT {s_nlp.status}")
    lo, hi = rmpc.lq.u_min, rmpc.lq.u_max
    n_active = int(np.sum(np.isclose(s_qp.u, lo, atol=1e-7) | np.isclose(s_qp.u, hi, atol=1e-7)))
    return SolverAgreement(
        t_s=float(rec.t_s), max_du=float(np.max(np.abs(s_qp.u - s_nlp.u))),
        cost_qp=float(s_qp.cost), cost_ipopt=float(s_nlp.cost),
        u_qp=m.u_op + s_qp.u, u_ipopt=m.u_op + s_nlp.u, n_active_bounds=n_active,
        status_ipopt=s_nlp.status,
    )


def segment_of(segments, t_s: float) -> int:
    """Index of the segment that holds the sample at ``t_s`` (``t_start <= t < t_end``; the
    run's last sample belongs to the last segment)."""
    for i, s in enumerate(segments):
        if s.t_start_s - _T_ATOL_S <= t_s < s.t_end_s - _T_ATOL_S:
            return i
    if segments and abs(t_s - segments[-1].t_end_s) <= _T_ATOL_S:
        return len(segments) - 1
    raise ValueError(f"t = {t_s} s is in no segment")


def window_end_errors(run: pd.DataFrame, scenario, e_th) -> pd.DataFrame:
    """Errors ``r - y`` on both outputs at the last sample of every RITAE window.

    Parameters
    ----------
    run : pandas.DataFrame
        The recorded run.
    scenario : refrig.benchmark.scenario.Scenario
        Its windows (``ritae``, ``ritae_window_s``) and segments.
    e_th : array_like
        Thresholds per output (°C, K), e.g. the conditional integral's.

    Returns
    -------
    pandas.DataFrame
        One row per window, indexed by its key (``RITAE1``, ``RITAE2_540``, ...): ``t_c (s)``,
        ``t_end (s)``, ``segment`` (index into :func:`refrig.plant.analysis.scenario_segments`),
        ``e1``, ``e2`` and ``below1``, ``below2`` (``|e_j| < e_th,j``).
    """
    e_th = np.asarray(e_th, dtype=float).ravel()
    if e_th.shape != (2,) or np.any(~(e_th >= 0)):
        raise ValueError(f"e_th must be two thresholds >= 0, got {e_th}")
    segments = scenario_segments(scenario)
    rows = {}
    for key, w in zip(scenario.ritae_keys(), scenario.ritae, strict=True):
        t_end = min(w.t_c_s + scenario.ritae_window_s, scenario.duration_s)
        i = _row_of(run, t_end)
        e = np.array([run["r1"].iloc[i] - run["y1"].iloc[i], run["r2"].iloc[i] - run["y2"].iloc[i]])
        rows[key] = {"t_c (s)": w.t_c_s, "t_end (s)": t_end, "segment": segment_of(segments, t_end),
                     "e1": e[0], "e2": e[1], "below1": abs(e[0]) < e_th[0],
                     "below2": abs(e[1]) < e_th[1]}
    return pd.DataFrame.from_dict(rows, orient="index")


def segment_errors(run: pd.DataFrame, segments, tail_s: float = 20.0) -> pd.DataFrame:
    """Mean error ``r - y`` and mean inputs over the last ``tail_s`` seconds of each segment.

    The samples are those with ``t_end - tail_s <= t < t_end`` (the last ones before the next
    event acts), read as the steady-state error the segment ended with.

    Returns
    -------
    pandas.DataFrame
        One row per segment: ``from (s)``, ``to (s)``, ``r1``, ``r2``, ``e1``, ``e2``, ``u1``,
        ``u2``, ``max |e1|``, ``max |e2|`` over the tail, and ``IAE1``, ``IAE2``, the IAE of
        each output over the whole segment (``t_start <= t < t_end``; the run's last sample
        counts in the last segment).
    """
    if not (tail_s > 0):
        raise ValueError(f"tail_s must be > 0 s, got {tail_s}")
    Ts_s = float(np.median(np.diff(run["t"].to_numpy(dtype=float))))
    t = run["t"].to_numpy(dtype=float)
    rows = []
    for s in segments:
        if tail_s > s.t_end_s - s.t_start_s:
            raise ValueError(f"tail_s = {tail_s} s is longer than the segment {s.t_start_s:g} to "
                             f"{s.t_end_s:g} s")
        tail = (t >= s.t_end_s - tail_s - _T_ATOL_S) & (t < s.t_end_s - _T_ATOL_S)
        e1_all = (run["r1"] - run["y1"]).to_numpy()
        e2_all = (run["r2"] - run["y2"]).to_numpy()
        e1, e2 = e1_all[tail], e2_all[tail]
        last = s is segments[-1]
        inside = (t >= s.t_start_s - _T_ATOL_S) & (
            t <= s.t_end_s + _T_ATOL_S if last else t < s.t_end_s - _T_ATOL_S)
        rows.append({"from (s)": s.t_start_s, "to (s)": s.t_end_s, "r1": s.r[0], "r2": s.r[1],
                     "e1": e1.mean(), "e2": e2.mean(),
                     "u1": run["u1"].to_numpy()[tail].mean(),
                     "u2": run["u2"].to_numpy()[tail].mean(),
                     "max |e1|": np.abs(e1).max(), "max |e2|": np.abs(e2).max(),
                     "IAE1": iae(e1_all[inside], Ts_s), "IAE2": iae(e2_all[inside], Ts_s)})
    return pd.DataFrame(rows)


def ci_trace(rmpc, run: pd.DataFrame) -> pd.DataFrame:
    """The conditional integral over an RMPC run: ``r_d``, ``r_MPC`` and the summed samples.

    Returns
    -------
    pandas.DataFrame
        Columns ``t``, ``r1, r2`` (the desired references), ``r1_mpc, r2_mpc`` (what the MPC was
        given), ``summed1, summed2`` (whether that sample's error was added to the sum, per
        output).
    """
    _check_history(rmpc, run)
    R_mpc = np.array([h.r_mpc for h in rmpc.history])
    summed = np.array([h.ci_included for h in rmpc.history], dtype=bool)
    return pd.DataFrame({
        "t": run["t"].to_numpy(dtype=float),
        "r1": run["r1"].to_numpy(dtype=float), "r2": run["r2"].to_numpy(dtype=float),
        "r1_mpc": R_mpc[:, 0], "r2_mpc": R_mpc[:, 1],
        "summed1": summed[:, 0], "summed2": summed[:, 1],
    })


def ci_segment_table(trace: pd.DataFrame, segments, saturation: Sequence[bool],
                     errors: Mapping[str, pd.DataFrame], without: str, with_ci: str
                     ) -> pd.DataFrame:
    """The conditional integral segment by segment, beside the end errors without and with it.

    Parameters
    ----------
    trace : pandas.DataFrame
        :func:`ci_trace` of the run with the integral.
    segments : sequence of Segment
        The scenario's constant segments.
    saturation : sequence of bool
        Per segment: whether it is a saturation segment (the margin rule's; else held with
        margin).
    errors : mapping
        Run label -> :func:`segment_errors` of that run on ``segments``.
    without, with_ci : str
        The labels in ``errors`` of the run without and with the integral.

    Returns
    -------
    pandas.DataFrame
        One row per segment: ``from (s)``, ``to (s)``, ``rule``, ``summed 1 (%)``,
        ``summed 2 (%)`` (share of its samples the integral summed), ``shift 1 at end``,
        ``shift 1 change`` (over the segment), ``shift 2 at end`` (``r_MPC - r_d``), and ``e1``,
        ``e2``, ``IAE1`` without and with the integral (``e1 no CI``, ``e1 CI``, ...).
    """
    if len(saturation) != len(segments):
        raise ValueError(f"{len(saturation)} saturation flags for {len(segments)} segments")
    shift = trace[["r1_mpc", "r2_mpc"]].to_numpy() - trace[["r1", "r2"]].to_numpy()
    rows, shift_before = [], np.zeros(2)
    no, yes = errors[without], errors[with_ci]
    for i, (seg, sat) in enumerate(zip(segments, saturation, strict=True)):
        inside = ((trace.t >= seg.t_start_s) & (trace.t < seg.t_end_s)).to_numpy()
        shift_end = shift[inside][-1]
        rows.append({"from (s)": seg.t_start_s, "to (s)": seg.t_end_s,
                     "rule": "saturation" if sat else "margin",
                     "summed 1 (%)": 100 * trace.summed1[inside].mean(),
                     "summed 2 (%)": 100 * trace.summed2[inside].mean(),
                     "shift 1 at end": shift_end[0],
                     "shift 1 change": shift_end[0] - shift_before[0],
                     "shift 2 at end": shift_end[1],
                     "e1 no CI": no["e1"][i], "e1 CI": yes["e1"][i],
                     "e2 no CI": no["e2"][i], "e2 CI": yes["e2"][i],
                     "IAE1 no CI": no["IAE1"][i], "IAE1 CI": yes["IAE1"][i]})
        shift_before = shift_end
    return pd.DataFrame(rows)


@dataclass
class VariantRuns:
    """Runs of several controllers on one scenario and their relative indices."""

    runs: dict[str, pd.DataFrame]
    controllers: dict[str, object]
    reference_runs: dict[str, pd.DataFrame]
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)

    def table(self) -> pd.DataFrame:
        """Relative entries and J: rows the entries, columns (variant, reference)."""
        return pd.concat(self.tables, axis=1)


def run_variants(variants: Mapping[str, Callable[[], object]], scenario, plant=None,
                 references: Mapping[str, Callable[[], object]] | None = None,
                 reference_runs: Mapping[str, pd.DataFrame] | None = None,
                 progress: bool = False) -> VariantRuns:
    """Run each controller variant and the reference controllers on one plant and scenario.

    Parameters
    ----------
    variants : mapping of str to callable
        Label -> factory of a new controller (e.g. ``lambda: make_rmpc(K_I=(0, 0))``).
    scenario : refrig.benchmark.scenario.Scenario
    plant : PlantSimulator-like, optional
        Shared by all runs (each run resets it); a new one if omitted.
    references : mapping of str to callable, optional
        Label -> factory of a reference controller; C1 and C2 by default.
    reference_runs : mapping of str to DataFrame, optional
        Recorded reference runs to use instead of running ``references``.
    progress : bool
        Show a tqdm bar per run.

    Returns
    -------
    VariantRuns
        Runs, controllers (for their histories) and one relative table per variant.
    """
    from refrig.benchmark.baselines import make_c1, make_c2
    from refrig.benchmark.runner import new_simulator

    if not variants:
        raise ValueError("run_variants needs at least one variant")
    plant = new_simulator() if plant is None else plant
    if reference_runs is None:
        references = references or {"c1": make_c1, "c2": make_c2}
        reference_runs = {name: run_closed_loop(f(), scenario, plant=plant,
                                                progress=progress).data
                          for name, f in references.items()}
    out = VariantRuns(runs={}, controllers={}, reference_runs=dict(reference_runs))
    for label, factory in variants.items():
        ctrl = factory()
        out.runs[label] = run_closed_loop(ctrl, scenario, plant=plant, progress=progress).data
        out.controllers[label] = ctrl
        out.tables[label] = relative_table(out.runs[label], out.reference_runs, scenario)
    return out
