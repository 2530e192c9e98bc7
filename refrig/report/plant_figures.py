"""Tables of the plant chapter: why a steady state was not found, by kind."""

from __future__ import annotations

__all__ = ["failure_kind", "failure_kinds"]

from collections.abc import Iterable

import pandas as pd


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
