"""The open-loop controller: the initial inputs held for the whole run."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["OpenLoop"]


class OpenLoop:
    """Holds the initial inputs ``u0`` for the whole run (no feedback).

    Useful as a reference for how the plant drifts under the scenario's disturbances.
    """

    name = "open-loop"

    def __init__(self):
        self._u0 = None

    def reset(self, y0: np.ndarray, u0: np.ndarray, scenario: Any) -> None:
        self._u0 = np.array(u0, dtype=float)

    def step(self, t_s: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        if self._u0 is None:
            raise RuntimeError("OpenLoop.step called before reset")
        return self._u0.copy()
