"""Tables of the plant chapter: open-loop steps checked against the steady states, and why a
steady state was not found, by kind."""

from __future__ import annotations

__all__ = ["failure_kind", "failure_kinds", "step_table"]

from collections.abc import Iterable, Mapping, Sequence

import pandas as pd

#: The column of each input of a step in the plant's records, and its index in ``u``.
_STEP_INPUTS = {"av": 0, "n": 1}
_OUTPUTS = ("Tsec_evap_out_C", "TSH_K")


def failure_kind(message: str) -> str:
    """The kind of a steady-state failure, from its message.

    Examples
    --------
    >>> failure_kind("state h = 5e5 J/kg leaves the property fits")
    'a state leaves the property fits'
    >>> failure_kind("Newton did not converge")
    'no convergence / the dynamics leave the valid region'
    """
    if "property fits" in message:
        return "a state leaves the property fits"
    if "vanishes" in message:
        return "a zone vanishes"
    return "no convergence / the dynamics leave the valid region"


def failure_kinds(messages: Iterable[str]) -> pd.Series:
    """How many failures of each kind (:func:`failure_kind`), the most frequent first.

    Examples
    --------
    >>> failure_kinds(["x vanishes", "y vanishes", "leaves the property fits"]).to_dict()
    {'a zone vanishes': 2, 'a state leaves the property fits': 1}
    """
    return pd.Series([failure_kind(m) for m in messages], dtype=object).value_counts()


def step_table(plant, ss, steps: Mapping[str, Sequence[float]], duration_s: float = 600.0,
               step_time_s: float = 10.0, window_s: float = 60.0, tol: float = 1e-3
               ) -> tuple[dict, pd.DataFrame]:
    """Open-loop steps of each input from the steady state ``ss``, each checked to have settled
    and to end at the steady state of its new inputs.

    Parameters
    ----------
    plant : refrig.plant.model.Plant
    ss : refrig.plant.model.SteadyState
        The steady state the steps start from (its ``u``, ``d``, ``x``, ``y``, ``cycle``).
    steps : mapping
        ``{"av": [sizes in %], "n": [sizes in Hz]}``.
    duration_s, step_time_s : float
        Length of each response and time of its step.
    window_s : float
        Each output must have settled over the last ``window_s``
        (:func:`refrig.plant.analysis.settling_check`).
    tol : float
        And end within ``tol`` (K) of the steady state at the new inputs.

    Returns
    -------
    (responses, table)
        ``responses[(input, size)]``: the record of :func:`refrig.plant.responses.step_response`;
        ``table``: one row per step, ``input``, ``step``, ``ΔTsec_evap_out (K)``, ``ΔTSH (K)``,
        ``ΔQ_evap (W)`` (the end of the response against ``ss``).

    Raises
    ------
    ValueError
        If a response has not settled or does not end at its new steady state.
    """
    from refrig.plant.analysis import settling_check
    from refrig.plant.responses import step_response

    responses, rows = {}, []
    for name, sizes in steps.items():
        j = _STEP_INPUTS[name]
        for s in sizes:
            df = step_response(plant, name, s, duration_s=duration_s, step_time_s=step_time_s,
                               u0=ss.u, d0=ss.d)
            responses[(name, s)] = df
            u1 = ss.u.copy()
            u1[j] += s
            ss1 = plant.steady_state(u1, ss.d, x0=ss.x)
            for k, out in enumerate(_OUTPUTS):
                ok, dev = settling_check(df["t"], df[out], window_s=window_s)
                if not ok:
                    raise ValueError(f"step {name} {s:+g}: {out} has not settled ({dev})")
                if abs(df[out].iloc[-1] - ss1.y[k]) >= tol:
                    raise ValueError(f"step {name} {s:+g}: {out} ends at {df[out].iloc[-1]}, "
                                     f"not at its steady state {ss1.y[k]}")
            rows.append({"input": name, "step": s,
                         "ΔTsec_evap_out (K)": df["Tsec_evap_out_C"].iloc[-1] - ss.y[0],
                         "ΔTSH (K)": df["TSH_K"].iloc[-1] - ss.y[1],
                         "ΔQ_evap (W)": df["Q_evap_W"].iloc[-1] - ss.cycle["Q_evap_W"]})
    return responses, pd.DataFrame(rows)
