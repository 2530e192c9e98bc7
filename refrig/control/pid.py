"""Discrete PID controllers for the benchmark: decentralized (C1) and multivariable (C2).

One loop (:class:`PIDLoop`) is the textbook discrete PID of Åström and Hägglund (*Advanced PID
Control*, 2006, section 3.7), in positional form, in deviation variables around the operating
point:

* proportional on ``b r - y`` (set-point weight ``b``, 1 by default);
* integral by forward Euler, ``I(k+1) = I(k) + Kc Ts/Ti e(k) + Ts/Tt (v_sat(k) - v(k))``: the
  last term is back-calculation anti-windup, which pulls the integral back while the actuator is
  saturated (tracking time ``Tt``). The tracking gain ``Ts/Tt`` is capped at 1: while saturated,
  ``I - I_sat`` follows ``(1 - Ts/Tt)`` per sample, so a tracking time below half a sample would
  make the anti-windup itself diverge, and 1 already tracks in one sample (this happens with
  SIMC's ``Ti = tau`` for a process faster than the sampling);
* derivative on the measurement only (no kick on set-point steps), filtered with ``Tf = Td/N``
  and discretized by backward Euler (stable for any ``Tf``).

A :class:`PIDMatrixController` runs one loop per output and maps their outputs ``v`` to the
plant inputs with a constant matrix ``M``: ``u = u0 + M v``. With ``M`` a permutation this is a
decentralized controller (:class:`DecentralizedPID`, C1); with ``M`` a static decoupler it is a
2x2 PID matrix ``K(s) = M diag(C_1(s), C_2(s))`` (:class:`MultivariablePID`, C2). The saturated
input is mapped back through ``M^-1`` so that each loop's anti-windup sees the part of its output
that the plant actually received.

Saturation (``PIDMatrixController.step``): the input furthest beyond its limits is held there
and the other one is recomputed so that the loop paired with it gets exactly what it asks, ``(M^-1 (u - u0))_i =
v_i``, with the saturated input at its limit. This is how an inverted decoupler (Wade 1997;
Garrido, Vázquez and Morilla 2011) behaves under saturation: the loops fall back to a
decentralized controller with a feedforward from the saturated input, instead of the plain
``clip(u0 + M v)``, which lets the saturated loop keep moving the free input against the other
loop. For a permutation ``M`` (C1) the two are the same.

Bumpless start: every loop starts with zero integral and zero derivative state at the
operating point (``u = u0``, ``y_prev = y0``), so the first input equals ``u0`` when the run
starts in steady state with ``r = y``.

The tuning rules are SIMC (Skogestad, *J. Process Control* 13, 2003, 291-309) from FOPDT models:
:func:`simc_pi` and :func:`simc_pid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from refrig.plant.signals import U_MAX, U_MIN


@dataclass(frozen=True)
class PIDGains:
    """Gains of one PID loop, ideal (parallel) form ``Kc (1 + 1/(Ti s) + Td s)``.

    Parameters
    ----------
    Kc : float
        Proportional gain, loop output unit per error unit; its sign must make the loop
        negative feedback (same sign as the process gain).
    Ti_s : float
        Integral time, s; ``math.inf`` for no integral action.
    Td_s : float
        Derivative time, s.
    N_d : float
        Derivative filter ratio: ``Tf = Td / N_d``.
    Tt_s : float, optional
        Tracking time of the back-calculation anti-windup, s; by default ``Ti`` for a PI and
        ``sqrt(Ti Td)`` for a PID (Åström and Hägglund's rule of thumb, 2006, section 3.5).
    b : float
        Set-point weight of the proportional term.
    """

    Kc: float
    Ti_s: float = math.inf
    Td_s: float = 0.0
    N_d: float = 10.0
    Tt_s: float | None = None
    b: float = 1.0

    def __post_init__(self):
        # Plain floats, so that saved parameters and printed reprs carry no NumPy types.
        for name in ("Kc", "Ti_s", "Td_s", "N_d", "b"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.Tt_s is not None:
            object.__setattr__(self, "Tt_s", float(self.Tt_s))
        if not math.isfinite(self.Kc):
            raise ValueError(f"PIDGains.Kc must be finite, got {self.Kc}")
        if not self.Ti_s > 0:
            raise ValueError(f"PIDGains.Ti_s must be > 0 (inf for none), got {self.Ti_s}")
        if not (math.isfinite(self.Td_s) and self.Td_s >= 0):
            raise ValueError(f"PIDGains.Td_s must be >= 0, got {self.Td_s}")
        if not self.N_d > 0:
            raise ValueError(f"PIDGains.N_d must be > 0, got {self.N_d}")
        if self.Tt_s is not None and not (math.isfinite(self.Tt_s) and self.Tt_s > 0):
            raise ValueError(f"PIDGains.Tt_s must be finite and > 0, got {self.Tt_s}")

    @property
    def tracking_time_s(self) -> float:
        """The tracking time actually used (``Tt_s`` or its default)."""
        if self.Tt_s is not None:
            return self.Tt_s
        return math.sqrt(self.Ti_s * self.Td_s) if self.Td_s > 0 else self.Ti_s

    def to_dict(self) -> dict:
        return {
            "Kc": self.Kc, "Ti_s": self.Ti_s, "Td_s": self.Td_s, "N_d": self.N_d,
            "Tt_s": self.tracking_time_s, "b": self.b,
        }


class PIDLoop:
    """One discrete PID loop (see the module docstring for the equations).

    Parameters
    ----------
    gains : PIDGains
    Ts_s : float
        Sampling period, s.
    """

    def __init__(self, gains: PIDGains, Ts_s: float):
        if not Ts_s > 0:
            raise ValueError(f"Ts_s must be > 0, got {Ts_s}")
        self.gains = gains
        self.Ts_s = Ts_s
        g = gains
        Tf = g.Td_s / g.N_d
        self._ad = Tf / (Tf + Ts_s) if g.Td_s > 0 else 0.0
        self._bd = g.Kc * g.Td_s / (Tf + Ts_s) if g.Td_s > 0 else 0.0
        self._bi = g.Kc * Ts_s / g.Ti_s  # 0 for Ti = inf
        Tt = g.tracking_time_s
        # Capped at 1 (see the module docstring): a larger gain overshoots the saturated value.
        self._bt = min(Ts_s / Tt, 1.0) if math.isfinite(Tt) else 0.0
        self.reset(0.0)

    def reset(self, y0: float) -> None:
        """Start at the operating point: zero integral and derivative, previous y = ``y0``."""
        self.y_op = float(y0)
        self.I = 0.0
        self.D = 0.0
        self._y_prev = float(y0)
        self._pending = None

    def output(self, r: float, y: float) -> float:
        """The unsaturated loop output ``v(k)`` (deviation from the operating point)."""
        g = self.gains
        D = self._ad * self.D - self._bd * (y - self._y_prev)
        P = g.Kc * (g.b * (r - self.y_op) - (y - self.y_op))
        v = P + self.I + D
        self._pending = (r - y, v, D, y)
        return v

    def update(self, v_applied: float) -> None:
        """Advance the states once the applied (possibly saturated) loop output is known."""
        if self._pending is None:
            raise RuntimeError("PIDLoop.update called without output()")
        e, v, D, y = self._pending
        self.I += self._bi * e + self._bt * (v_applied - v)
        self.D = D
        self._y_prev = y
        self._pending = None


class PIDMatrixController:
    """Two PID loops (one per output) combined through a constant matrix, ``u = u0 + M v``.

    Parameters
    ----------
    gains : sequence of 2 PIDGains
        Loop ``i`` acts on the error of output ``i`` (y1 = Tsec_evap_out, y2 = TSH).
    M : array_like (2, 2)
        Column ``i`` is the direction in input space (Av %, N Hz) that loop ``i`` moves;
        invertible.
    Ts_s : float, optional
        Sampling period, s; the scenario's if omitted.
    name : str
    u_min, u_max : array_like, optional
        Input limits used for the anti-windup (the plant's by default).

    Notes
    -----
    The equivalent 2x2 PID matrix is returned by :meth:`pid_matrix`.
    """

    def __init__(self, gains, M, Ts_s: float | None = None, name: str = "pid-matrix",
                 u_min=U_MIN, u_max=U_MAX, pairing=None):
        self.gains = tuple(gains)
        if len(self.gains) != 2:
            raise ValueError("need exactly two PIDGains, one per output")
        self.M = np.array(M, dtype=float)
        if self.M.shape != (2, 2) or not np.all(np.isfinite(self.M)):
            raise ValueError(f"M must be a finite 2x2 matrix, got {M!r}")
        if abs(np.linalg.det(self.M)) < 1e-12 * max(1.0, np.abs(self.M).max() ** 2):
            raise ValueError(f"M must be invertible, got {M!r}")
        self._M_inv = np.linalg.inv(self.M)
        #: input index -> the loop (output index) it is paired with
        self._loop_of_input = {j: i for i, j in (C1_PAIRING if pairing is None
                                                  else pairing).items()}
        self.name = name
        self.Ts_s = Ts_s
        self.u_min = np.asarray(u_min, dtype=float)
        self.u_max = np.asarray(u_max, dtype=float)
        self.loops: tuple[PIDLoop, ...] = ()
        self.u0 = None
        self.last_v = None

    def reset(self, y0, u0, scenario=None) -> None:
        """Start at the operating point ``(y0, u0)`` (bumpless)."""
        Ts = self.Ts_s if self.Ts_s is not None else getattr(scenario, "Ts_s", None)
        if Ts is None:
            raise ValueError(f"{self.name}: no sampling period (give Ts_s or a scenario)")
        self.loops = tuple(PIDLoop(g, Ts) for g in self.gains)
        for loop, y in zip(self.loops, np.asarray(y0, dtype=float), strict=True):
            loop.reset(y)
        self.u0 = np.array(u0, dtype=float)

    def step(self, t_s: float, y, r) -> np.ndarray:
        """Inputs (Av %, N Hz) for the sample at ``t_s``, saturated to the limits."""
        if self.u0 is None:
            raise RuntimeError(f"{self.name}.step called before reset")
        v = np.array([loop.output(r[i], y[i]) for i, loop in enumerate(self.loops)])
        u_cmd = self.u0 + self.M @ v
        u = np.clip(u_cmd, self.u_min, self.u_max)
        if not np.array_equal(u, u_cmd):
            # The input furthest beyond its range (relative to the range's width) is held at
            # its limit; the other one serves its own loop exactly, given that one, and is
            # clipped in turn only if that still asks too much.
            over = (np.maximum(u_cmd - self.u_max, 0) + np.maximum(self.u_min - u_cmd, 0)) / (
                self.u_max - self.u_min)
            j = int(np.argmax(over))
            k = 1 - j
            i = self._loop_of_input[k]
            du = u - self.u0
            du[k] = (v[i] - self._M_inv[i, j] * du[j]) / self._M_inv[i, k]
            u[k] = np.clip(self.u0[k] + du[k], self.u_min[k], self.u_max[k])
        v_applied = v if np.array_equal(u, u_cmd) else self._M_inv @ (u - self.u0)
        for loop, va in zip(self.loops, v_applied, strict=True):
            loop.update(va)
        self.last_v = v
        return u

    def pid_matrix(self) -> dict[str, np.ndarray]:
        """The equivalent 2x2 PID matrix ``K(s) = M diag(C_i(s))``.

        Returns
        -------
        dict
            ``Kp``, ``Ki`` (per s), ``Kd`` (s): arrays (2, 2), row = input (Av, N), column =
            error of output (y1, y2): ``u_j = sum_i Kp_ji e_i + Ki_ji int e_i + Kd_ji de_i/dt``
            (the derivative acting on the measurement, filtered).
        """
        kc = np.array([g.Kc for g in self.gains])
        ki = np.array([g.Kc / g.Ti_s for g in self.gains])
        kd = np.array([g.Kc * g.Td_s for g in self.gains])
        return {"Kp": self.M * kc, "Ki": self.M * ki, "Kd": self.M * kd}


#: Pairing of C1 (the book's benchmark chapter): output index -> input index. y1 (Tsec_evap_out) <- N (u2),
#: y2 (TSH) <- Av (u1).
C1_PAIRING = {0: 1, 1: 0}


def pairing_matrix(pairing: dict[int, int]) -> np.ndarray:
    """The permutation matrix ``M`` with ``M[pairing[i], i] = 1``."""
    if sorted(pairing) != [0, 1] or sorted(pairing.values()) != [0, 1]:
        raise ValueError(f"pairing must map outputs 0, 1 to distinct inputs 0, 1; got {pairing}")
    M = np.zeros((2, 2))
    for out, inp in pairing.items():
        M[inp, out] = 1.0
    return M


class DecentralizedPID(PIDMatrixController):
    """C1-type controller: two independent loops, ``gains[i]`` for output ``i``, paired as
    ``pairing`` (output index -> input index; N <- Tsec_evap_out, Av <- TSH by default)."""

    def __init__(self, gains, pairing=None, Ts_s=None, name="decentralized-pid", **kw):
        self.pairing = dict(C1_PAIRING if pairing is None else pairing)
        super().__init__(gains, pairing_matrix(self.pairing), Ts_s=Ts_s, name=name,
                         pairing=self.pairing, **kw)


def static_decoupler(G0, pairing=None) -> np.ndarray:
    """Static decoupler ``M = G0^-1 diag(G0[i, p(i)])`` for the given pairing.

    With it the steady-state gain from loop ``i``'s output to output ``j`` is
    ``(G0 M)[j, i] = G0[i, p(i)] delta_ij``: each loop sees, at steady state, only its own
    output, with the gain of its paired element. Without coupling (``G0`` a scaled permutation)
    ``M`` is the pairing's permutation.

    Parameters
    ----------
    G0 : array_like (2, 2)
        Steady-state gains, row = output (y1, y2), column = input (Av, N).
    pairing : dict, optional
        Output index -> input index (C1's by default).
    """
    G0 = np.asarray(G0, dtype=float)
    pairing = C1_PAIRING if pairing is None else pairing
    diag = np.diag([G0[i, pairing[i]] for i in (0, 1)])
    return np.linalg.solve(G0, diag)


class MultivariablePID(PIDMatrixController):
    """C2-type controller: a 2x2 PID matrix ``M diag(C_1, C_2)`` from a decoupler ``M``."""

    def __init__(self, gains, decoupler, Ts_s=None, name="multivariable-pid", **kw):
        super().__init__(gains, decoupler, Ts_s=Ts_s, name=name, **kw)


# --- SIMC tuning -----------------------------------------------------------------------------


def simc_pi(K: float, tau_s: float, theta_s: float, tau_c_s: float | None = None) -> PIDGains:
    """SIMC PI settings for ``K exp(-theta s)/(tau s + 1)`` (Skogestad 2003, eq. 13-14).

    ``Kc = tau / (K (tau_c + theta))``, ``Ti = min(tau, 4 (tau_c + theta))``. With the
    recommended ``tau_c = theta`` ("tight control", the default): ``Kc = tau/(2 K theta)``,
    ``Ti = min(tau, 8 theta)``.

    Parameters
    ----------
    K, tau_s, theta_s : float
        FOPDT model (for a sampled loop, add half a sampling period to the delay).
    tau_c_s : float, optional
        Desired closed-loop time constant, s.
    """
    tau_c_s = theta_s if tau_c_s is None else tau_c_s
    if K == 0 or not tau_s > 0 or not (tau_c_s + theta_s) > 0:
        raise ValueError(
            f"SIMC needs K != 0, tau > 0 and tau_c + theta > 0; got K={K}, tau={tau_s}, "
            f"theta={theta_s}, tau_c={tau_c_s}"
        )
    Kc = tau_s / (K * (tau_c_s + theta_s))
    return PIDGains(Kc=Kc, Ti_s=min(tau_s, 4.0 * (tau_c_s + theta_s)))


def simc_pid(
    K: float, tau1_s: float, tau2_s: float, theta_s: float, tau_c_s: float | None = None,
    N_d: float = 10.0,
) -> PIDGains:
    """SIMC PID settings for ``K exp(-theta s)/((tau1 s + 1)(tau2 s + 1))``, ideal form.

    Skogestad (2003, eq. 27) gives the series (cascade) form ``Kc' = tau1/(K (tau_c + theta))``,
    ``Ti' = min(tau1, 4 (tau_c + theta))``, ``Td' = tau2``; converted to the ideal form used by
    :class:`PIDLoop`: ``Kc = Kc' (1 + Td'/Ti')``, ``Ti = Ti' + Td'``, ``Td = Ti' Td' / (Ti' + Td')``.
    """
    series = simc_pi(K, tau1_s, theta_s, tau_c_s)
    kc, ti, td = series.Kc, series.Ti_s, float(tau2_s)
    if td < 0:
        raise ValueError(f"tau2_s must be >= 0, got {tau2_s}")
    return PIDGains(Kc=kc * (1 + td / ti), Ti_s=ti + td, Td_s=ti * td / (ti + td), N_d=N_d)
