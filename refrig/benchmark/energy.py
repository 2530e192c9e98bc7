"""The energy a run costs: compressor work, cooling delivered and their ratio, the COP.

The benchmark's J rates tracking and input activity; what a refrigeration engineer also asks of a
controller is what the cooling cost in compressor work. A recorded run (:mod:`refrig.benchmark.runner`)
carries the inputs applied and the disturbances but not the plant's states, so the energy is
found by **replaying** the record: the plant is reset at the scenario's initial point and driven
by the recorded inputs and disturbances, sample by sample, exactly as the runner drove it. The
plant is deterministic, so the replay passes through the same states; :func:`replay_energy`
checks that by comparing the replayed outputs with the record's true outputs and refuses a record
that does not match (a record made on another plant, or edited).

At every sample the plant's cycle variables (:meth:`refrig.plant.model.Plant.cycle_variables`)
give the power the compressor gives the refrigerant, ``W_comp = m_dot (h_dis - h_suc)`` (W), and
the cooling of the evaporator's secondary flux, ``Q_evap = C_sec (T_sec_in - T_sec_out)`` (W).
They are integrated over the run by the trapezoidal rule on the samples (1 s against time
constants of tens of seconds; ``tests/test_energy.py`` bounds the rule's error by Simpson's rule
on the same samples, one order higher: they agree to 1e-5 relative on pid2018). The mean COP of the run is the ratio of the two integrals, which is
what an energy meter on the bench would give, not the mean of the instantaneous COP.

``W_comp`` is the power delivered to the refrigerant (the compressor's isentropic efficiency is
inside the model, its motor and drive are not): the electrical energy is larger by the motor's
and the inverter's losses, a factor the re-created plant does not model and that would be the
same for every controller at equal power.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from refrig.benchmark.scenario import Scenario
from refrig.plant.model import PlantSimulator
from refrig.plant.signals import DISTURBANCES

__all__ = ["REPLAY_ATOL", "RunEnergy", "energy_table", "replay_energy"]

#: Largest difference (°C, K) allowed between a replayed output and the record's true output. The
#: replay repeats the runner's arithmetic in the same order, so the outputs agree to the last bit;
#: the allowance only absorbs a CSV round trip (full-precision repr: exact) or a library's last
#: digit, far below the 0.01 the indices are read at.
REPLAY_ATOL = 1e-9


@dataclass(frozen=True)
class RunEnergy:
    """Energy figures of one run.

    Attributes
    ----------
    duration_s : float
        Time the record covers, s.
    compressor_work_kJ : float
        ∫ W_comp dt, the work the compressor gave the refrigerant, kJ.
    cooling_kJ : float
        ∫ Q_evap dt, the heat taken from the evaporator's secondary flux, kJ.
    mean_compressor_power_W : float
        ``compressor_work_kJ`` over the duration, W.
    mean_COP : float
        ``cooling_kJ / compressor_work_kJ``.
    """

    duration_s: float
    compressor_work_kJ: float
    cooling_kJ: float
    mean_compressor_power_W: float
    mean_COP: float


def _power_pair(sim: PlantSimulator) -> tuple[float, float]:
    cyc = sim.cycle_variables()
    return cyc["W_comp_W"], cyc["Q_evap_W"]


def replay_energy(record: pd.DataFrame, scenario: Scenario,
                  simulator: PlantSimulator | None = None) -> RunEnergy:
    """Energy figures of a recorded run, by replaying it on the plant.

    Parameters
    ----------
    record : pandas.DataFrame
        A run's record (:attr:`refrig.benchmark.runner.RunResult.data`, or the CSV of
        ``refrig simulate`` read back): columns ``t``, ``u1``, ``u2`` (applied inputs, % and Hz),
        ``y1_true``, ``y2_true`` (°C, K) and the four disturbances. A record that ended early
        (the plant left its valid region) is replayed over the samples it has.
    scenario : Scenario
        The scenario the run followed (its initial inputs and disturbances start the replay).
    simulator : PlantSimulator, optional
        The plant the run was made on (a plant variant: ``PlantSimulator(Plant(params))``);
        the nominal plant if omitted. It is reset by the replay.

    Returns
    -------
    RunEnergy

    Raises
    ------
    ValueError
        If a column is missing, the record has fewer than two samples, or the replayed outputs
        differ from the record's true outputs by more than :data:`REPLAY_ATOL` (the record was
        not made on this plant and scenario).
    """
    needed = ("t", "u1", "u2", "y1_true", "y2_true", *DISTURBANCES)
    missing = [c for c in needed if c not in record.columns]
    if missing:
        raise ValueError(f"record: missing column(s) {', '.join(missing)} (a run's record has "
                         f"{', '.join(needed)})")
    n = len(record)
    if n < 2:
        raise ValueError(f"record: {n} sample(s); at least 2 are needed to integrate over time")
    t = record["t"].to_numpy(float)
    U = record[["u1", "u2"]].to_numpy(float)
    D = record[list(DISTURBANCES)].to_numpy(float)
    Y = record[["y1_true", "y2_true"]].to_numpy(float)
    sim = PlantSimulator() if simulator is None else simulator
    y = np.asarray(sim.reset(scenario.u0.copy(), scenario.disturbances()[0].copy()), float)
    W = np.empty(n)
    Q = np.empty(n)
    for k in range(n):
        worst = float(np.max(np.abs(y - Y[k])))
        if not worst <= REPLAY_ATOL:
            raise ValueError(
                f"record: the replayed outputs differ from y1_true, y2_true by {worst:.3g} at "
                f"t = {t[k]:g} s (allowed {REPLAY_ATOL:g}): the record was not made on this "
                f"plant and scenario {scenario.name!r}")
        W[k], Q[k] = _power_pair(sim)
        if k < n - 1:
            y = np.asarray(sim.step(U[k], D[k]), float)
    duration = float(t[-1] - t[0])
    work_kJ = float(np.trapezoid(W, t)) / 1e3
    cooling_kJ = float(np.trapezoid(Q, t)) / 1e3
    return RunEnergy(duration_s=duration, compressor_work_kJ=work_kJ, cooling_kJ=cooling_kJ,
                     mean_compressor_power_W=1e3 * work_kJ / duration,
                     mean_COP=cooling_kJ / work_kJ)


def energy_table(records: dict[str, pd.DataFrame], scenario: Scenario,
                 simulator: PlantSimulator | None = None) -> pd.DataFrame:
    """:func:`replay_energy` of several runs of one scenario, one row per label.

    Parameters
    ----------
    records : dict
        ``{label: record}``.
    scenario : Scenario
    simulator : PlantSimulator, optional
        As in :func:`replay_energy`.

    Returns
    -------
    pandas.DataFrame
        Index the labels; columns the fields of :class:`RunEnergy`.
    """
    rows = {label: replay_energy(rec, scenario, simulator).__dict__
            for label, rec in records.items()}
    return pd.DataFrame.from_dict(rows, orient="index")
