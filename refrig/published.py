"""The paper's numbers, read from ``data/input/published/``: the one source of them in code and tests.

Dehghan et al. (2018) publish the benchmark's operating point and input limits (their Table 1),
the parameters of their controller (the MPC weights and horizon, the observer's poles, the
conditional integral's gains and thresholds) and its indices against the two baselines (their
Table 2); other papers on the same benchmark publish a combined index ``J`` each. These numbers
are stored once, in ``data/input/published/known_facts.toml`` (everything but Table 2) and
``data/input/published/dehghan2018_table2.csv`` (Table 2), and read here at import. Every module,
test and chapter that needs one of them takes it from this module (``tests/test_published.py``
greps the repository for copies).

Examples
--------
>>> from refrig import published
>>> published.PAPER_CONTROLLER.N_p_s, published.PAPER_CONTROLLER.model_order
(10.0, 4)
>>> [row.key for row in published.TABLE2][:3]
['RIAE1', 'RIAE2', 'RITAE1']
>>> published.table2().loc["J", ["vs_c1", "vs_c2"]].tolist() == [
...     published.TABLE2_BY_KEY["J"].vs_c1, published.TABLE2_BY_KEY["J"].vs_c2]
True
"""

from __future__ import annotations

import csv
import tomllib
from dataclasses import dataclass
from typing import TYPE_CHECKING

from refrig.paths import PUBLISHED_DIR, existing

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "FACTS_FILE",
    "INPUT_LIMITS",
    "OPERATING_POINT",
    "OTHER_J",
    "PAPER_CONTROLLER",
    "SOURCE",
    "TABLE2",
    "TABLE2_BY_KEY",
    "TABLE2_FILE",
    "PaperController",
    "PublishedJ",
    "Table2Row",
    "published_entries",
    "table2",
]

#: The paper's values other than Table 2.
FACTS_FILE = PUBLISHED_DIR / "known_facts.toml"
#: The paper's Table 2, one row per entry.
TABLE2_FILE = PUBLISHED_DIR / "dehghan2018_table2.csv"


@dataclass(frozen=True)
class PaperController:
    """The parameters of the paper's RMPC with conditional integral.

    Attributes
    ----------
    model_order : int
        Order of the identified state-space model.
    observer_poles : tuple of float
        Eigenvalues of ``A - G C`` of the Luenberger observer, 1/s.
    W_y : tuple of float
        Diagonal of the output weight (integral and end-point terms).
    N_p_s : float
        Prediction horizon, s (the paper's ``N_p = 10`` at ``Ts = 1 s``).
    K_I : tuple of float
        Diagonal of the conditional integral's gain.
    e_th : tuple of float
        Error thresholds of the conditional integral (°C, K).
    """

    model_order: int
    observer_poles: tuple[float, ...]
    W_y: tuple[float, ...]
    N_p_s: float
    K_I: tuple[float, ...]
    e_th: tuple[float, ...]


@dataclass(frozen=True)
class Table2Row:
    """One entry of the paper's Table 2: RMPC relative to C1 and to C2 (below 1 is better).

    ``label`` is the paper's row label, ``key`` this project's name of the index (the three rows
    the paper labels RITAE2 are mapped, in order, to the windows of the TSH reference changes).
    """

    label: str
    key: str
    vs_c1: float
    vs_c2: float
    source: str


@dataclass(frozen=True)
class PublishedJ:
    """A combined index ``J`` another paper publishes on the benchmark."""

    method: str
    J: float
    against: str
    source: str


def _load_facts() -> dict:
    with existing(FACTS_FILE).open("rb") as fh:
        return tomllib.load(fh)


def _load_table2() -> tuple[Table2Row, ...]:
    with existing(TABLE2_FILE).open(newline="") as fh:
        rows = [line for line in fh if not line.startswith("#")]
    return tuple(Table2Row(label=r["index"], key=r["key"], vs_c1=float(r["rmpc_vs_c1"]),
                           vs_c2=float(r["rmpc_vs_c2"]), source=r["source"])
                 for r in csv.DictReader(rows))


_FACTS = _load_facts()

#: The paper's reference for these numbers.
SOURCE: str = _FACTS["source"]
#: Operating point (Table 1; printed as approximate), by signal name (``Av_pct``, ``N_Hz``,
#: ``Tsec_evap_out_C``, ``TSH_K``). The vectors ``U0`` and ``Y0`` are made from it once, in
#: :mod:`refrig.plant.signals`, in the order of the signals.
OPERATING_POINT: dict[str, float] = {k: float(v) for k, v in _FACTS["operating_point"].items()}
#: Input limits ``(low, high)`` by input name (``Av_pct``, ``N_Hz``), saturated inside the
#: benchmark's plant; the vectors ``U_MIN`` and ``U_MAX`` are in :mod:`refrig.plant.signals`.
INPUT_LIMITS: dict[str, tuple[float, float]] = {
    k: (float(v[0]), float(v[1])) for k, v in _FACTS["input_limits"].items()}

_pc = _FACTS["paper_controller"]
#: The paper's controller parameters.
PAPER_CONTROLLER = PaperController(
    model_order=int(_pc["model_order"]),
    observer_poles=tuple(float(v) for v in _pc["observer_poles"]),
    W_y=tuple(float(v) for v in _pc["W_y_diag"]),
    N_p_s=float(_pc["N_p_s"]),
    K_I=tuple(float(v) for v in _pc["K_I_diag"]),
    e_th=tuple(float(v) for v in _pc["e_th"]),
)

#: The paper's Table 2, in its order.
TABLE2: tuple[Table2Row, ...] = _load_table2()
#: The same rows by this project's key (``"RIAE1"``, ..., ``"RITAE2_540"``, ..., ``"J"``).
TABLE2_BY_KEY: dict[str, Table2Row] = {row.key: row for row in TABLE2}

#: Combined indices other papers publish on the benchmark (from their abstracts).
OTHER_J: tuple[PublishedJ, ...] = tuple(
    PublishedJ(method=r["method"], J=float(r["J"]), against=r["against"], source=r["source"])
    for r in _FACTS["other_results"]
)


def table2() -> pd.DataFrame:
    """The paper's Table 2 as a DataFrame.

    Returns
    -------
    pandas.DataFrame
        Indexed by this project's keys, with columns ``label`` (the paper's row label),
        ``vs_c1``, ``vs_c2`` and ``source``, in the paper's order.
    """
    import pandas as pd

    return pd.DataFrame(
        [{"key": r.key, "label": r.label, "vs_c1": r.vs_c1, "vs_c2": r.vs_c2, "source": r.source}
         for r in TABLE2]
    ).set_index("key")


def published_entries() -> pd.DataFrame:
    """Every combined index J published on the benchmark: the paper's two and :data:`OTHER_J`.

    All of them were measured on the official benchmark (its MATLAB plant, its schedule, its
    baselines), none on this project's re-creation.

    Returns
    -------
    pandas.DataFrame
        One row per published J, columns ``method``, ``J``, ``against`` (the baseline it is
        relative to) and ``source``; the paper's rows first.

    Examples
    --------
    >>> from refrig.published import published_entries
    >>> published_entries().iloc[0][["against", "J"]].tolist() == [
    ...     "C1", TABLE2_BY_KEY["J"].vs_c1]
    True
    """
    import pandas as pd

    paper = TABLE2_BY_KEY["J"]
    rows = [{"method": "RMPC with conditional integral (the paper)", "J": value,
             "against": against, "source": SOURCE}
            for against, value in (("C1", paper.vs_c1), ("C2", paper.vs_c2))]
    rows += [{"method": r.method, "J": r.J, "against": r.against, "source": r.source}
             for r in OTHER_J]
    return pd.DataFrame(rows, columns=["method", "J", "against", "source"])
