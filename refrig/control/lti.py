"""Continuous-time linear models in deviation variables around an operating point.

A :class:`LinearModel` is what identification produces and what the observer and the MPC
consume: ``dx/dt = A x + B (u - u_op)``, ``y - y_op = C x + D (u - u_op)``, where ``x`` is the
model's own (deviation) state, ``u`` the plant inputs (Av %, N Hz) and ``y`` the outputs
(Tsec_evap_out °C, TSH K).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from refrig.files import write_text_atomic


def zoh_discretize(A, B, Ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization of ``dx/dt = A x + B w`` with ``w`` held over ``Ts_s``.

    Returns ``(exp(A Ts), integral_0^Ts exp(A s) ds B)`` from one exponential of the augmented
    matrix ``[[A, B], [0, 0]] Ts``, which is exact also for a singular ``A``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    E = sla.expm(big * Ts_s)
    return E[:n, :n], E[:n, n:]


@dataclass
class LinearModel:
    """A continuous-time state-space model in deviation variables.

    Parameters
    ----------
    A, B, C, D : ndarray
        State-space matrices of shapes (n, n), (n, m), (p, n), (p, m); time in seconds.
    u_op : ndarray
        Input operating point (m,), in the plant's input units (Av %, N Hz).
    y_op : ndarray
        Output operating point (p,), in the plant's output units (°C, K).
    meta : dict
        Free-form provenance (how the model was obtained), kept with the model when saved.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    u_op: np.ndarray
    y_op: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.A = np.atleast_2d(np.asarray(self.A, dtype=float))
        self.B = np.atleast_2d(np.asarray(self.B, dtype=float))
        self.C = np.atleast_2d(np.asarray(self.C, dtype=float))
        self.D = np.atleast_2d(np.asarray(self.D, dtype=float))
        self.u_op = np.asarray(self.u_op, dtype=float).ravel()
        self.y_op = np.asarray(self.y_op, dtype=float).ravel()
        n, m, p = self.A.shape[0], self.B.shape[1], self.C.shape[0]
        expected = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m), "u_op": (m,), "y_op": (p,)}
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise ValueError(
                    f"LinearModel.{name} has shape {getattr(self, name).shape}, expected {shape}"
                )

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (1/s), sorted by real part, slowest first."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(-ev.real)]

    def dc_gain(self) -> np.ndarray:
        """Steady-state gain ``D - C A^{-1} B`` (output units per input unit)."""
        return self.D - self.C @ np.linalg.solve(self.A, self.B)

    def to_dict(self) -> dict:
        return {
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "u_op": self.u_op.tolist(),
            "y_op": self.y_op.tolist(),
            "meta": self.meta,
        }

    @classmethod
    def from_dict(cls, data: dict) -> LinearModel:
        missing = [k for k in ("A", "B", "C", "D", "u_op", "y_op") if k not in data]
        if missing:
            raise ValueError(f"LinearModel data lacks the fields {missing}")
        return cls(
            A=data["A"], B=data["B"], C=data["C"], D=data["D"],
            u_op=data["u_op"], y_op=data["y_op"], meta=data.get("meta", {}),
        )

    def save(self, path: str | Path) -> None:
        """Write the model as JSON (written to a temporary file first, then moved in place)."""
        write_text_atomic(json.dumps(self.to_dict(), indent=2) + "\n", path)

    @classmethod
    def load(cls, path: str | Path) -> LinearModel:
        return cls.from_dict(json.loads(Path(path).read_text()))
