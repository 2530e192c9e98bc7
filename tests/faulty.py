"""Controllers and plants with faults, for the tests of the error path (``--controller faulty:X``).

Each controller holds the initial inputs, like ``open-loop``, except for its one fault. The
fault fires at :data:`FAULT_T_S` so that messages can be checked for the time.
"""

from __future__ import annotations

import os
import time

import numpy as np
from fakes import FakeFOPDTPlant

#: Simulated time (s) at which the step faults fire.
FAULT_T_S = 7.0


class _Hold:
    name = None  # make_controller names it from the spec

    def reset(self, y0, u0, scenario):
        self.u0 = np.array(u0, dtype=float)

    def step(self, t_s, y, r):
        return self.u0.copy() if t_s < FAULT_T_S else self.fault(t_s, y, r)

    def fault(self, t_s, y, r):  # pragma: no cover - overridden
        raise NotImplementedError


class InitRaises(_Hold):
    def __init__(self):
        raise RuntimeError("cannot open the tuning file")


class ResetRaises(_Hold):
    def reset(self, y0, u0, scenario):
        raise TypeError("reset() got confused")


class StepRuntimeError(_Hold):
    def fault(self, t_s, y, r):
        raise RuntimeError("solver diverged")


class StepTypeError(_Hold):
    def fault(self, t_s, y, r):
        return None + 1


class StepValueError(_Hold):
    def fault(self, t_s, y, r):
        raise ValueError("math domain error")


class StepInterrupt(_Hold):
    def fault(self, t_s, y, r):
        raise KeyboardInterrupt


class ReturnsDict(_Hold):
    def fault(self, t_s, y, r):
        return {"Av": 50.0, "N": 40.0}


class ReturnsStrings(_Hold):
    def fault(self, t_s, y, r):
        return ["48.79", "36.45"]


class ReturnsComplex(_Hold):
    def fault(self, t_s, y, r):
        return np.array([48.79 + 0j, 36.45])


class ReturnsNaN(_Hold):
    def fault(self, t_s, y, r):
        return np.array([np.nan, 36.45])


class ReturnsThree(_Hold):
    def fault(self, t_s, y, r):
        return np.array([48.79, 36.45, 1.0])


class ReturnsFarOutOfRange(_Hold):
    """Out of range but finite: the runner saturates it, the run is valid."""

    def fault(self, t_s, y, r):
        return np.array([1e9, -1e9])


class Slow(_Hold):
    """A slow controller still runs to the end."""

    def fault(self, t_s, y, r):
        time.sleep(0.01)
        return self.u0.copy()


class SlowWithMarker(_Hold):
    """Touches the file named by ``$REFRIG_TEST_MARKER`` when the run starts, then sleeps 50 ms
    per step (about 15 s for the 300 s scenario): a run to interrupt."""

    def reset(self, y0, u0, scenario):
        super().reset(y0, u0, scenario)
        with open(os.environ["REFRIG_TEST_MARKER"], "w", encoding="ascii") as fh:
            fh.write("started\n")

    def step(self, t_s, y, r):
        time.sleep(0.05)
        return self.u0.copy()


class NoStep:
    name = "nostep"

    def reset(self, y0, u0, scenario):
        pass


class PlantStepRaises(FakeFOPDTPlant):
    def step(self, u, d):
        if self.n_steps >= FAULT_T_S:
            raise ZeroDivisionError("float division by zero")
        return super().step(u, d)


class PlantReturnsString(FakeFOPDTPlant):
    def step(self, u, d):
        super().step(u, d)
        return "cold"


class PlantInitRaises(FakeFOPDTPlant):
    def __init__(self):
        raise OSError("parameter file missing")
