"""Fake plants and controllers for testing the harness without the refrigeration plant.

:class:`FakeFOPDTPlant` is a 2x2 linear plant, each element ``K exp(-d Ts s)/(tau s + 1)`` with a
delay of a whole number ``d`` of samples, plus first-order disturbance channels. Because the
inputs are held between samples, the recursion below is the exact zero-order-hold sampling of
that continuous-time plant: ``x(k+1) = a x(k) + (1 - a) K (u(k - d) - u_op)``, ``a = exp(-Ts/tau)``.
It implements the PlantSimulator interface (``Ts_s``, ``reset``, ``step``, ``cycle_variables``).

The signs follow the refrigeration plant's physics: opening the valve lowers the superheat,
speeding up the compressor lowers Tsec_evap_out and raises the superheat.
"""

from __future__ import annotations

import numpy as np

from refrig.control.lti import LinearModel
from refrig.control.pid import DecentralizedPID, simc_pi
from refrig.errors import ValidRegionError
from refrig.plant.signals import D0, U0, U_MAX, U_MIN, Y0

#: Process gains (rows y1 °C, y2 K; columns Av %, N Hz), time constants (s), delays (samples).
K_FAKE = np.array([[-0.03, -0.25], [-0.40, 0.60]])
TAU_FAKE = np.array([[60.0, 80.0], [15.0, 25.0]])
DELAY_FAKE = np.array([[2, 3], [1, 2]])
#: Disturbance gains (rows y1, y2; columns the four disturbances) and their time constant (s).
KD_FAKE = np.array([[0.9, 30.0, 0.1, -2.0], [0.5, 20.0, -0.2, 3.0]])
TAUD_FAKE = 50.0


def synthetic_model(D=None) -> LinearModel:
    """A stable 4th-order 2x2 model (time constants 8 to 60 s) around the paper's operating
    point, in deviation variables; its transmission zeros (-0.097, -0.014 1/s) are stable.
    The MPC, observer and OCP tests share it."""
    A = np.diag([-1 / 15, -1 / 40, -1 / 8, -1 / 60])
    A[0, 1] = 0.01
    B = np.array([[0.02, -0.05], [0.01, 0.03], [-0.04, 0.06], [0.005, 0.01]])
    C = np.array([[1.0, 0.5, 0.2, -0.3], [0.4, -1.0, 0.8, 0.6]])
    D = np.zeros((2, 2)) if D is None else D
    return LinearModel(A, B, C, D, u_op=U0, y_op=Y0)


class FakeFOPDTPlant:
    """A 2x2 FOPDT plant simulated exactly at Ts = 1 s (see the module docstring).

    Parameters
    ----------
    K, tau_s, delay_steps : array_like (2, 2)
        Gains, time constants (s) and delays (samples) per element (output, input).
    Kd : array_like (2, 4)
        Disturbance gains.
    taud_s : float
        Time constant of the disturbance channels, s.
    y2_min : float, optional
        If given, :meth:`step` raises ValidRegionError when y2 falls below it (a stand-in for
        the real plant's "superheat lost").
    """

    Ts_s = 1.0

    def __init__(self, K=K_FAKE, tau_s=TAU_FAKE, delay_steps=DELAY_FAKE, Kd=KD_FAKE,
                 taud_s=TAUD_FAKE, y2_min=None):
        self.K = np.asarray(K, dtype=float)
        self.a = np.exp(-self.Ts_s / np.asarray(tau_s, dtype=float))
        self.delay = np.asarray(delay_steps, dtype=int)
        self.Kd = np.asarray(Kd, dtype=float)
        self.ad = np.exp(-self.Ts_s / taud_s)
        self.y2_min = y2_min
        self.n_steps = 0

    def _y(self) -> np.ndarray:
        return Y0 + self.x.sum(axis=1) + self.xd.sum(axis=1)

    def reset(self, u0, d0) -> np.ndarray:
        u0 = np.clip(np.asarray(u0, dtype=float), U_MIN, U_MAX)
        d0 = np.asarray(d0, dtype=float)
        self.x = self.K * (u0 - U0)[None, :]
        self.xd = self.Kd * (d0 - D0)[None, :]
        depth = int(self.delay.max()) + 1
        self.u_hist = [u0.copy() for _ in range(depth)]  # u_hist[-1 - d] = u(k - d)
        self.n_steps = 0
        return self._y()

    def step(self, u, d) -> np.ndarray:
        u = np.clip(np.asarray(u, dtype=float), U_MIN, U_MAX)
        d = np.asarray(d, dtype=float)
        self.u_hist = self.u_hist[1:] + [u.copy()]
        u_del = np.array(
            [[self.u_hist[-1 - self.delay[i, j]][j] for j in range(2)] for i in range(2)]
        )
        self.x = self.a * self.x + (1 - self.a) * self.K * (u_del - U0[None, :])
        self.xd = self.ad * self.xd + (1 - self.ad) * self.Kd * (d - D0)[None, :]
        self.n_steps += 1
        y = self._y()
        if self.y2_min is not None and y[1] < self.y2_min:
            raise ValidRegionError(f"superheat lost: TSH = {y[1]:.3f} K < {self.y2_min} K")
        return y

    def cycle_variables(self) -> dict[str, float]:
        return {"steps": float(self.n_steps)}


def fake_simc_gains(tau_c_factor: float = 1.0):
    """SIMC PI gains for the fake plant's paired elements (y1 <- N, y2 <- Av).

    The delay is the element's delay plus half a sample (the zero-order hold).
    """
    gains = []
    for out, inp in ((0, 1), (1, 0)):
        theta = DELAY_FAKE[out, inp] * 1.0 + 0.5
        gains.append(simc_pi(K_FAKE[out, inp], TAU_FAKE[out, inp], theta, tau_c_factor * theta))
    return gains


class FakeC1(DecentralizedPID):
    """A decentralized PI for the fake plant, with SIMC gains (tau_c = 3 theta, smooth)."""

    def __init__(self):
        super().__init__(fake_simc_gains(3.0), name="fake-c1")


class FakeC1Tight(DecentralizedPID):
    """Like :class:`FakeC1` with tau_c = 2 theta (faster)."""

    def __init__(self):
        super().__init__(fake_simc_gains(2.0), name="fake-c1-tight")


class FakeFragilePlant(FakeFOPDTPlant):
    """The fake plant with a "valid region" TSH >= 13 K: the pid2018 step of r2 leaves it."""

    def __init__(self):
        super().__init__(y2_min=13.0)


class FullValve:
    """Opens the valve fully from the first sample (drives the fake superheat down)."""

    name = "full-valve"

    def reset(self, y0, u0, scenario):
        self.u = np.array([100.0, u0[1]])

    def step(self, t_s, y, r):
        return self.u
