"""The plant re-creation as numbers: integrator, steady states, linearization, simulator.

:class:`Plant` compiles the equations of :mod:`refrig.plant.equations` (cached on disk by
:mod:`refrig.plant.compiled`) and gives one sample of the plant, its steady states (Newton's
method at fixed charge) and its exact linearization; :class:`PlantSimulator` is the sampled
plant that the closed-loop runner drives (``refrig.plant.model:PlantSimulator`` is the default
``--plant`` and is written in every stored study). Calibration is in
:mod:`refrig.plant.calibration`, open-loop runs in :mod:`refrig.plant.responses`.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

import refrig.plant.compiled as _compiled
import refrig.plant.properties as _props
from refrig.errors import ValidRegionError
from refrig.paths import PLANT_PARAMETERS_FILE
from refrig.plant.equations import N_STATES, STATE_NAMES, X_SCALE, Equations, PlantParameters
from refrig.plant.properties import r404a
from refrig.plant.signals import (
    D0,
    DISTURBANCES,
    INPUTS,
    RANGES,
    U0,
    U_MAX,
    U_MIN,
    ZERO_CELSIUS_K,
)

__all__ = ["ZONE_MIN_FRACTION", "Linearization", "Plant", "PlantSimulator", "SteadyState",
           "default_plant"]

#: Disturbance ranges in which the re-creation is meant to be used (inclusive).
D_RANGES = {name: (RANGES[name].lo, RANGES[name].hi) for name in DISTURBANCES}
#: Smallest zone fraction before the zone is said to vanish.
ZONE_MIN_FRACTION = 0.01

#: The plant's numerical functions, compiled together (see :mod:`refrig.plant.compiled`).
_LIBRARIES = {"fast": ("step", "f", "y", "charge", "cycle", "validity"),
              "jacobians": ("jac_f", "jac_y", "jac_charge")}
_NUMERIC = tuple(n for names in _LIBRARIES.values() for n in names)


@dataclass
class SteadyState:
    """A steady state of the plant for given inputs and disturbances."""

    x: np.ndarray
    u: np.ndarray
    d: np.ndarray
    y: np.ndarray
    cycle: dict[str, float]
    residual: float


@dataclass
class Linearization:
    """Exact continuous-time linearization at a steady state (time in s).

    ``A, B_u, B_d, C, D_u, D_d`` act on the full 14-state model; ``charge_gradient`` g satisfies
    ``g A = 0`` (the refrigerant charge is conserved), so A has one zero eigenvalue. The
    charge-preserving dynamics are the restriction to ``{g dx = 0}``: ``A_r, B_ur, B_dr, C_r``
    on an orthonormal basis ``V`` of that subspace (A maps every state into it).
    """

    A: np.ndarray
    B_u: np.ndarray
    B_d: np.ndarray
    C: np.ndarray
    D_u: np.ndarray
    D_d: np.ndarray
    charge_gradient: np.ndarray
    V: np.ndarray
    A_r: np.ndarray
    B_ur: np.ndarray
    B_dr: np.ndarray
    C_r: np.ndarray

    def poles(self) -> np.ndarray:
        """Poles of the charge-preserving dynamics (1/s), slowest first."""
        ev = np.linalg.eigvals(self.A_r)
        return ev[np.argsort(-ev.real)]

    def dc_gain_u(self) -> np.ndarray:
        """Steady-state gains from (Av %, N Hz) to (Tsec_evap_out °C, TSH K) at fixed charge."""
        return self.D_u - self.C_r @ np.linalg.solve(self.A_r, self.B_ur)

    def dc_gain_d(self) -> np.ndarray:
        """Steady-state gains from the four disturbances to the outputs at fixed charge."""
        return self.D_d - self.C_r @ np.linalg.solve(self.A_r, self.B_dr)


class Plant:
    """The refrigeration cycle: equations, integrator, steady states and linearization.

    Parameters
    ----------
    params : PlantParameters or path, optional
        Default: ``data/input/plant/parameters.toml``.
    Ts_s : float
        Sample time of :meth:`step_state` (s); inputs and disturbances are held over it.
    substeps : int
        Fixed RK4 substeps per sample. The fastest pole of the linearization at the nominal
        point is about -19 1/s (refrigerant pressure and wall modes), so 12 substeps
        (h = 1/12 s, ``|lambda h|`` about 1.6, inside RK4's stability interval of 2.78) are stable;
        doubling them changes a step response by less than 1e-4 K (tests/test_plant.py).
        Error against a tight reference (RK4 with 96 substeps, itself within 1e-6 K of 192),
        over 600 s with the inputs jumping every second (``python bench/bench_plant.py``):
        at most 7e-4 K on Tsec_evap_out and 1.4e-4 K on TSH for jumps within ±3 % / ±1 Hz of
        the operating point, 1.5e-2 K and 7e-3 K for jumps within ±10 % / ±5 Hz. Cheaper
        integrators were measured against the same reference and kept out: 8 RK4 substeps
        are unstable after large jumps and 10 triple the error; L-stable Rosenbrock methods
        (ROS3, RODAS3, RODAS4 with 1 to 4 substeps and an exact Jacobian per substep) are no
        more accurate at the same cost, because every input jump excites the fast modes, which
        any method must resolve.
    jit : bool
        Compile the model's numerical functions to C with the system compiler and cache them
        on disk (:mod:`refrig.plant.compiled`): a later process loads them in milliseconds.
        The first build runs in a child process, which a Ctrl-C stops at once. Falls back to
        CasADi's interpreter (same numbers, about five times slower) when no compiler works.
    """

    def __init__(self, params: PlantParameters | str | Path | None = None, Ts_s: float = 1.0,
                 substeps: int = 12, jit: bool = True):
        if params is None or isinstance(params, (str, Path)):
            params = PlantParameters.load(params or PLANT_PARAMETERS_FILE)
        if not (Ts_s > 0 and math.isfinite(Ts_s)):
            raise ValueError(f"Ts_s must be positive and finite, got {Ts_s}")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps}")
        self.params = params
        self.Ts_s = float(Ts_s)
        self.substeps = int(substeps)
        self.jit = bool(jit)
        self._eq = None
        self._symbolic = None
        self._build()

    # ---------------------------------------------------------------------------------------
    def _build(self):
        """The numerical functions: compiled (loaded from the cache, or built and cached)
        when ``jit``, else interpreted by CasADi."""
        self.theta = np.array([self.params.valve_flow_coefficient_m2,
                               self.params.comp_displacement_m3])
        ranges = r404a().coordinate_ranges()
        self._validity_names = tuple(ranges)
        self._validity_lo = np.array([r[0] for r in ranges.values()])
        self._validity_hi = np.array([r[1] for r in ranges.values()])
        # bounds of the whole validity vector: zone fractions, inlet quality (checked apart,
        # strictly inside (0, 1)), fit coordinates
        self._v_lo = np.r_[[ZONE_MIN_FRACTION] * 5, -np.inf, self._validity_lo]
        self._v_hi = np.r_[[np.inf] * 5, np.inf, self._validity_hi]
        loaded = None
        self.compiled_key = None
        if self.jit:
            parts = self._key_parts()
            key = _compiled.artefact_key(parts)
            loaded = _compiled.load(key, _NUMERIC)
            if loaded is None:
                try:
                    # in a child process: this one stays responsive to Ctrl-C meanwhile
                    if type(self) is Plant:
                        _compiled.build_in_child(_build_artefact,
                                                 (self.params, self.Ts_s, self.substeps, key,
                                                  parts))
                        loaded = _compiled.load(key, _NUMERIC)
                    else:  # a subclass may not be remade from its arguments
                        with _compiled.keep_interrupts():
                            loaded = self._build_artefact(key, parts)
                except (RuntimeError, OSError) as err:  # no compiler, no writable cache
                    warnings.warn(f"refrig.plant.model: JIT compilation failed, using the "
                                  f"interpreter ({err})", RuntimeWarning, stacklevel=3)
            if loaded is not None:
                self.compiled_key = key
        self._steady_memo = {}
        if loaded is None:
            with _compiled.keep_interrupts():
                funcs, self.cycle_names = self.symbolic, self.symbolic["cycle_names"]
        else:
            funcs, extra = loaded
            self.cycle_names = tuple(extra["cycle_names"])
            nominal = extra.get("nominal_steady_state")
            if nominal is not None:
                x = np.array([float.fromhex(v) for v in nominal["x"]])
                self._steady_memo[self._memo_key(U0, D0, self.params.charge_kg,
                                                 nominal["tol"])] = (x, nominal["residual"])
        self._use(funcs)

    def _use(self, funcs: dict) -> None:
        """Make ``funcs`` (name -> CasADi function) the numerical functions of the plant."""
        self._step = funcs["step"]
        self._f = funcs["f"]
        self._y = funcs["y"]
        self._charge = funcs["charge"]
        self._cycle = funcs["cycle"]
        self._validity = funcs["validity"]
        self._jac = funcs["jac_f"]
        self._jac_y = funcs["jac_y"]
        self._jac_charge = funcs["jac_charge"]
        # the sample step through a CasADi buffer: no argument conversion per call
        self._step_in = [np.zeros(N_STATES), np.zeros(2), np.zeros(4)]
        self._step_out = [np.zeros(N_STATES), np.zeros(2), np.zeros(self._validity.size1_out(0))]
        buf, self._step_eval = self._step.buffer()
        for i, a in enumerate(self._step_in):
            buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._step_out):
            buf.set_res(i, memoryview(a))
        self._step_buffer = buf  # kept alive with the arrays it points to

    def _build_artefact(self, key: str, parts: dict) -> tuple[dict, dict]:
        """Compile the symbolic functions and install them in the cache as artefact ``key``
        (:func:`refrig.plant.compiled.build`), with the nominal steady state."""
        sym = self.symbolic
        self.cycle_names = sym["cycle_names"]
        groups = {lib: [sym[n] for n in names] for lib, names in _LIBRARIES.items()}
        return _compiled.build(key, groups, {"cycle_names": list(sym["cycle_names"])}, parts,
                               finish=self._nominal_for_cache)

    def _nominal_for_cache(self, funcs: dict) -> dict:
        """The nominal steady state computed with the just-compiled functions (stored with
        them, exactly, so that every later process starts from the same numbers at once)."""
        self._use(funcs)
        self._steady_memo = {}
        ss = self.steady_state(U0, D0)
        return {"nominal_steady_state": {"x": [float(v).hex() for v in ss.x],
                                         "residual": ss.residual, "tol": 1e-10}}

    @staticmethod
    def _memo_key(u, d, charge, tol) -> bytes:
        return np.r_[np.asarray(u, dtype=float), np.asarray(d, dtype=float), charge,
                     tol].tobytes()

    def _key_parts(self) -> dict:
        """What the compiled functions depend on: the sources that write the equations, the
        parameters, the property fits, the integrator settings (see :mod:`refrig.plant.compiled`)."""
        here = Path(__file__).resolve().parent
        sources = {name: hashlib.sha256((here / name).read_bytes()).hexdigest()
                   for name in ("model.py", "equations.py", "properties.py", "signals.py",
                                "compiled.py")}
        return {
            "sources": sources,
            "parameters": self.params.as_dict(),
            "property_fits": r404a().fingerprint,
            "secondary_fluids": [_props.GLYCOL, _props.AIR, _props.coolprop_version()],
            "Ts_s": self.Ts_s,
            "substeps": self.substeps,
            "integrator": "rk4",
        }

    @property
    def eq(self) -> Equations:
        """The symbolic equations (built on first use)."""
        if self._eq is None:
            self._eq = Equations(self.params)
        return self._eq

    @property
    def symbolic(self) -> dict:
        """The model's symbolic CasADi functions (built on first use, about a second): for
        what needs expressions (calibration, :func:`~refrig.plant.responses.inputs_for_outputs`) rather than numbers."""
        if self._symbolic is None:
            self._symbolic = self._symbolic_functions()
        return self._symbolic

    # ---------------------------------------------------------------------------------------
    def _symbolic_functions(self) -> dict:
        """The model's CasADi functions built from the symbolic equations (about a second)."""
        x = ca.SX.sym("x", N_STATES)
        u = ca.SX.sym("u", 2)
        d = ca.SX.sym("d", 4)
        th = ca.SX.sym("theta", 2)
        xdot, _flows, q, hf = self.eq.rhs(x, u, d, th)
        theta0 = ca.DM([self.params.valve_flow_coefficient_m2, self.params.comp_displacement_m3])
        fn = {}
        fn["f_theta"] = ca.Function("f_theta", [x, u, d, th], [xdot])
        f = ca.Function("f", [x, u, d], [ca.substitute(xdot, th, theta0)])
        fn["f"] = f
        y = ca.vertcat(x[9] - ZERO_CELSIUS_K, q["T_eo"] - q["T_dew_e"])
        fn["y_theta"] = ca.Function("y_theta", [x, u, th], [y])
        fn["y"] = y_fun = ca.Function("y", [x], [ca.substitute(y, ca.vertcat(u, th), ca.vertcat(U0, theta0))])
        charge = ca.sum1(q["M"])
        fn["charge"] = ca.Function("charge", [x], [ca.substitute(charge, th, theta0)])
        fn["subcool_theta"] = ca.Function("subcool", [x, u, th], [q["T_bub_c"] - q["T_co"]])
        # cycle variables
        cyc = {
            "P_evap_Pa": x[1], "P_cond_Pa": x[5],
            "T_evap_sat_C": q["T_dew_e"] - ZERO_CELSIUS_K, "T_cond_sat_C": q["T_bub_c"] - ZERO_CELSIUS_K,
            "T_evap_two_phase_C": q["T_tp_e"] - ZERO_CELSIUS_K, "T_cond_two_phase_C": q["T_tp_c"] - ZERO_CELSIUS_K,
            "h_evap_out_J_kg": x[2], "h_comp_out_J_kg": q["h_dis"], "h_cond_out_J_kg": x[6],
            "T_evap_out_C": q["T_eo"] - ZERO_CELSIUS_K, "T_comp_out_C": q["T_dis"] - ZERO_CELSIUS_K,
            "T_cond_out_C": q["T_co"] - ZERO_CELSIUS_K, "TSC_K": q["T_bub_c"] - q["T_co"],
            "m_dot_ref_kg_s": q["m_comp"], "m_dot_valve_kg_s": q["m_valve"],
            "Q_evap_W": hf["C_sec"] * (hf["T_sec_in"] - x[9]),
            "Q_evap_ref_W": hf["Q_re1"] + hf["Q_re2"],
            "W_comp_W": q["m_comp"] * (q["h_dis"] - x[2]),
            "Q_cond_W": hf["Q_ac1"] + hf["Q_ac2"] + hf["Q_ac3"],
            "Q_cond_ref_W": -(hf["Q_rc1"] + hf["Q_rc2"] + hf["Q_rc3"]),
            "T_sec_cond_out_C": hf["T_air_after_c1"] - ZERO_CELSIUS_K,
            "eta_volumetric": q["eta_v"], "eta_isentropic": q["eta_is"], "pressure_ratio": q["pr"],
            "x_evap_in": q["x_in"], "void_fraction_evap": q["gam_e"],
            "zeta_evap_two_phase": x[0], "zeta_evap_superheated": q["ze2"],
            "zeta_cond_superheated": x[3], "zeta_cond_two_phase": x[4],
            "zeta_cond_subcooled": q["zc3"],
            "L_evap_two_phase_m": x[0] * self.params.evap_length_m,
            "L_evap_superheated_m": q["ze2"] * self.params.evap_length_m,
            "L_cond_superheated_m": x[3] * self.params.cond_length_m,
            "L_cond_two_phase_m": x[4] * self.params.cond_length_m,
            "L_cond_subcooled_m": q["zc3"] * self.params.cond_length_m,
            "charge_kg": charge, "s_suction_J_kgK": q["s_suc"],
            "Av_applied_pct": q["Av"], "N_applied_Hz": q["N"],
        }
        fn["cycle_names"] = tuple(cyc)
        cyc_vec = ca.substitute(ca.vertcat(*cyc.values()), th, theta0)
        fn["cycle"] = ca.Function("cycle", [x, u, d], [cyc_vec])
        # validity quantities: zone fractions, fit coordinates, inlet quality
        R = self.eq.R
        xi = ca.vertcat(
            x[1] / 1e5, x[5] / 1e5,
            (x[2] - q["hg_e"]) / _props.DH_VAP_LOW_J_KG,
            (q["h_dis"] - q["hg_c"]) / _props.DH_VAP_HIGH_J_KG,
            (q["hf_c"] - x[6]) / _props.DH_LIQ_HIGH_J_KG,
            (q["s_suc"] - R.s_g_J_kgK(x[5])) / _props.DS_VAP_HIGH_J_KGK,
        )
        fn["validity"] = validity = ca.Function("validity", [x], [ca.vertcat(
            x[0], q["ze2"], x[3], x[4], q["zc3"], q["x_in"],
            ca.substitute(xi, th, theta0))])
        # one sample: RK4 with fixed substeps, inputs and disturbances held; it also returns
        # the outputs and the validity quantities at the new state, so that a sample is one
        # call of the compiled code
        xm, um, dm = ca.MX.sym("x", N_STATES), ca.MX.sym("u", 2), ca.MX.sym("d", 4)
        h = self.Ts_s / self.substeps
        xk = xm
        for _ in range(self.substeps):
            k1 = f(xk, um, dm)
            k2 = f(xk + h / 2 * k1, um, dm)
            k3 = f(xk + h / 2 * k2, um, dm)
            k4 = f(xk + h * k3, um, dm)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        fn["step"] = ca.Function("step", [xm, um, dm], [xk, y_fun(xk), validity(xk)])
        # Jacobians for linearization and Newton
        fn["jac_f"] = ca.Function("jac_f", [x, u, d], [ca.jacobian(f(x, u, d), x),
                                                   ca.jacobian(f(x, u, d), u),
                                                   ca.jacobian(f(x, u, d), d)])
        fn["jac_y"] = ca.Function("jac_y", [x], [ca.jacobian(y_fun(x), x)])
        fn["jac_charge"] = ca.Function("jac_charge", [x], [ca.jacobian(charge, x)])
        return fn

    # ---------------------------------------------------------------------------------------
    @property
    def casadi_rhs(self) -> ca.Function:
        """The right-hand side as a symbolic CasADi function ``f(x, u, d) -> dx/dt`` (SI;
        differentiable), for controllers that predict with the plant's own equations. The
        inputs are saturated inside, as in the plant."""
        return self.symbolic["f"]

    @property
    def casadi_outputs(self) -> ca.Function:
        """The outputs as a symbolic CasADi function ``y(x) -> (Tsec_evap_out °C, TSH K)``."""
        return self.symbolic["y"]

    def rhs(self, x, u, d) -> np.ndarray:
        """dx/dt (SI) at state x, inputs u (Av %, N Hz) and disturbances d."""
        return np.asarray(self._f(x, u, d)).ravel()

    def outputs(self, x) -> np.ndarray:
        """(Tsec_evap_out °C, TSH K) at state x."""
        return np.asarray(self._y(x)).ravel()

    def charge_kg(self, x) -> float:
        """Refrigerant mass in the two heat exchangers (kg)."""
        return float(self._charge(x))

    def cycle_variables(self, x, u, d) -> dict[str, float]:
        """Pressures, temperatures, enthalpies, flows, powers, COP and zone lengths."""
        v = np.asarray(self._cycle(x, u, d)).ravel()
        out = dict(zip(self.cycle_names, (float(a) for a in v)))
        out["COP"] = out["Q_evap_W"] / out["W_comp_W"]
        out["Tsec_evap_out_C"], out["TSH_K"] = (float(a) for a in self.outputs(x))
        return out

    def step_state(self, x, u, d) -> np.ndarray:
        """The state one sample later, with u and d held; raises ValidRegionError when the
        plant leaves the valid region."""
        return self.step_state_outputs(x, u, d)[0]

    def step_state_outputs(self, x, u, d) -> tuple[np.ndarray, np.ndarray]:
        """The state one sample later and the outputs there (one call of the compiled step);
        raises ValidRegionError when the plant leaves the valid region."""
        u = self.check_inputs(u)
        d = self.check_disturbances(d)
        x_in, u_in, d_in = self._step_in
        x_in[:] = x
        u_in[:] = u
        d_in[:] = d
        self._step_eval()
        x_next, y_next, validity = (a.copy() for a in self._step_out)
        self._check_validity(x_next, validity)
        return x_next, y_next

    # ---------------------------------------------------------------------------------------
    @staticmethod
    def check_inputs(u) -> np.ndarray:
        u = np.asarray(u, dtype=float).ravel()
        if u.shape != (2,):
            raise ValidRegionError(f"inputs must be (Av_pct, N_Hz), got shape {u.shape}")
        for name, v in zip(INPUTS, u):
            if not math.isfinite(v):
                raise ValidRegionError(f"input {name} is {v}; it must be finite "
                                       f"(it is saturated to [{U_MIN[0]}, {U_MAX[0]}] % and "
                                       f"[{U_MIN[1]}, {U_MAX[1]}] Hz inside the plant)")
        return u

    @staticmethod
    def check_disturbances(d) -> np.ndarray:
        d = np.asarray(d, dtype=float).ravel()
        if d.shape != (4,):
            raise ValidRegionError(f"disturbances must be {DISTURBANCES}, got shape {d.shape}")
        for name, v in zip(DISTURBANCES, d):
            lo, hi = D_RANGES[name]
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValidRegionError(f"disturbance {name} = {v} is outside its allowed range "
                                       f"[{lo}, {hi}]")
        return d

    def check_state(self, x) -> None:
        """Raise ValidRegionError naming the cause if state x is outside the valid region."""
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            self._check_validity(x, None)
        self._check_validity(x, np.asarray(self._validity(x)).ravel())

    def _check_validity(self, x: np.ndarray, v: np.ndarray | None) -> None:
        """check_state with the validity quantities ``v`` of x already computed."""
        if (v is not None and 0.0 < v[5] < 1.0 and np.isfinite(x).all()
                and (v >= self._v_lo).all() and (v <= self._v_hi).all()):
            return  # the common case, without a loop in Python
        if not np.all(np.isfinite(x)):
            bad = [n for n, val in zip(STATE_NAMES, x) if not math.isfinite(val)]
            raise ValidRegionError(f"the plant state is not finite ({', '.join(bad)})")
        zones = (
            "evaporator two-phase zone",
            "evaporator superheated zone (superheat lost)",
            "condenser superheated zone",
            "condenser two-phase zone",
            "condenser subcooled zone (no subcooling)",
        )
        for name, z in zip(zones, v[:5]):
            if not z >= ZONE_MIN_FRACTION:
                raise ValidRegionError(f"the {name} vanishes: its length fraction is {z:.4f} "
                                       f"(the model needs at least {ZONE_MIN_FRACTION})")
        if not 0.0 < v[5] < 1.0:
            raise ValidRegionError(f"the vapour quality at the evaporator inlet is "
                                   f"{v[5]:.4f}, outside (0, 1)")
        for name, lo, hi, c in zip(self._validity_names, self._validity_lo, self._validity_hi,
                                   v[6:]):
            if not lo <= c <= hi:
                raise ValidRegionError(f"the {name} is {c:.4g}, outside the property fits' "
                                       f"range [{lo:.4g}, {hi:.4g}]")

    # ---------------------------------------------------------------------------------------
    def initial_guess(self, u=U0, d=D0) -> np.ndarray:
        """A rough physical state near the nominal point, to start Newton's method."""
        R = r404a()
        T_e, T_c, sh, sc = ZERO_CELSIUS_K - 38.0, ZERO_CELSIUS_K + 40.0, 14.0, 5.0
        pe = _p_at_saturation(R.T_dew_K, T_e)
        pc = _p_at_saturation(R.T_bubble_K, T_c)
        heo = R.h_g_J_kg(pe) + 0.85e3 * sh
        hco = R.h_f_J_kg(pc) - 1.5e3 * sc
        Ts = d[0] + ZERO_CELSIUS_K
        Ta = d[2] + ZERO_CELSIUS_K
        return np.array([0.3, pe, heo, 0.15, 0.7, pc, hco,
                         T_e + 8, Ts - 6, Ts - 2, Ts - 0.5, Ta + 14, Ta + 8, Ta + 3])

    def _newton(self, residual_jac, z0, scale, max_iter=60, tol=1e-10):
        z = np.array(z0, dtype=float)
        r, J = residual_jac(z)
        norm = np.linalg.norm(r)
        for _ in range(max_iter):
            if norm < tol:
                break
            dz = np.linalg.lstsq(J * scale, -r, rcond=None)[0] * scale
            lam = 1.0
            while lam > 1e-4:
                z_try = z + lam * dz
                try:
                    with np.errstate(all="ignore"):
                        r_try, J_try = residual_jac(z_try)
                        n_try = np.linalg.norm(r_try)
                except (RuntimeError, ValueError):
                    n_try = np.inf
                if np.isfinite(n_try) and n_try < (1 - 1e-4 * lam) * norm:
                    break
                lam *= 0.5
            else:
                raise ValidRegionError("Newton's method for the steady state stalled "
                                       f"(residual {norm:.3g}); the point may be outside the "
                                       "valid region")
            z, r, J, norm = z_try, r_try, J_try, n_try
        if norm >= tol and norm > 1e-6:
            raise ValidRegionError(f"Newton's method for the steady state did not converge "
                                   f"in {max_iter} iterations (residual {norm:.3g})")
        return z, norm

    def steady_state(self, u=U0, d=D0, charge_kg: float | None = None,
                     x0=None, tol: float = 1e-10) -> SteadyState:
        """Steady state for inputs u and disturbances d at the plant's refrigerant charge.

        Solves dx/dt = 0 together with charge(x) = charge_kg by damped Gauss-Newton on scaled
        variables (the charge condition replaces the balance that mass conservation makes
        redundant). ``x0`` is the starting state. By default Newton's method starts from the
        nominal steady state (stored with the compiled plant), which takes milliseconds near
        it, and, if that fails, from a rough physical guess with a continuation fallback
        (about a second). The default start is the same fixed point whatever was computed
        before, so a steady state is the same to the last bit in every call and every process;
        it differs from the one reached from the rough guess only by the solver's tolerance
        (relative differences of about 1e-12 measured).

        Examples
        --------
        More compressor speed, more cooling: a colder glycol outlet, a lower evaporating pressure.

        >>> from refrig.plant.model import default_plant
        >>> plant = default_plant()
        >>> slow, fast = plant.steady_state([50.0, 35.0]), plant.steady_state([50.0, 40.0])
        >>> bool(fast.y[0] < slow.y[0] and fast.cycle["P_evap_Pa"] < slow.cycle["P_evap_Pa"])
        True
        >>> bool(fast.cycle["Q_evap_W"] > slow.cycle["Q_evap_W"] > 0 and slow.residual < 1e-8)
        True
        >>> lin = plant.linearize(slow)  # exact Jacobians at that steady state
        >>> lin.dc_gain_u().shape  # (outputs, inputs)
        (2, 2)
        """
        u = np.clip(self.check_inputs(u), U_MIN, U_MAX)
        d = self.check_disturbances(d)
        charge = self.params.charge_kg if charge_kg is None else float(charge_kg)
        # Steady states from the default start are computed once per point and remembered
        # (the nominal one comes with the compiled plant): the same numbers every time, in
        # every process, since the start never depends on what was computed before.
        memo = self._memo_key(u, d, charge, tol) if x0 is None else None
        if memo in self._steady_memo:
            x, res = self._steady_memo[memo]
            x = x.copy()
            return SteadyState(x=x, u=u, d=d, y=self.outputs(x),
                               cycle=self.cycle_variables(x, u, d), residual=res)
        warm = None
        if x0 is None:
            if memo != self._memo_key(U0, D0, self.params.charge_kg, 1e-10):
                warm = self.steady_state().x
            x0 = self.initial_guess(u, d)
        else:
            x0 = np.asarray(x0, dtype=float)
        f_scale = 1.0 / X_SCALE

        def rj(z):
            fx = np.asarray(self._f(z, u, d)).ravel() * f_scale
            A = np.asarray(self._jac(z, u, d)[0]) * f_scale[:, None]
            c = float(self._charge(z)) - charge
            g = np.asarray(self._jac_charge(z)).ravel()
            return np.r_[fx, c], np.vstack([A, g])

        x = None
        if warm is not None:
            try:
                x, res = self._newton(rj, warm, X_SCALE, tol=tol)
                self.check_state(x)
            except ValidRegionError:
                x = None
        if x is None:
            try:
                x, res = self._newton(rj, x0, X_SCALE, tol=tol)
            except ValidRegionError:
                x, res = self._steady_state_by_continuation(u, d, charge, x0, tol)
        if res > 1e-6:
            raise ValidRegionError(f"no steady state found for u = {u}, d = {d} "
                                   f"(residual {res:.3g})")
        self.check_state(x)
        if memo is not None:
            self._steady_memo[memo] = (x.copy(), res)
        return SteadyState(x=x, u=u, d=d, y=self.outputs(x), cycle=self.cycle_variables(x, u, d),
                           residual=res)

    def _steady_state_by_continuation(self, u, d, charge, x0, tol, settle_s=300.0, n_steps=10):
        """Fallback when Newton fails from x0: let the dynamics settle from x0 (which keeps
        x0's charge), then move the charge to the target in small Newton steps."""
        x = np.asarray(x0, dtype=float)
        for _ in range(int(settle_s / self.Ts_s)):
            x = np.asarray(self._step(x, u, d)[0]).ravel()
        if not np.all(np.isfinite(x)):
            raise ValidRegionError(f"no steady state found for u = {u}, d = {d}: the dynamics "
                                   "leave the valid region from the initial guess")
        c0 = self.charge_kg(x)
        res = np.inf
        for c in np.linspace(c0, charge, n_steps + 1)[1:] if abs(charge - c0) > 0 else [charge]:
            ss = self.steady_state(u, d, charge_kg=c, x0=x, tol=tol)
            x, res = ss.x, ss.residual
        return x, res

    def linearize(self, ss: SteadyState) -> Linearization:
        """Exact (automatic-differentiation) linearization at a steady state."""
        A, Bu, Bd = (np.asarray(m) for m in self._jac(ss.x, ss.u, ss.d))
        C = np.asarray(self._jac_y(ss.x))
        g = np.asarray(self._jac_charge(ss.x)).ravel()
        # orthonormal basis of {g dx = 0}
        _, _, Vt = np.linalg.svd(g[None, :])
        V = Vt[1:].T
        return Linearization(A=A, B_u=Bu, B_d=Bd, C=C, D_u=np.zeros((2, 2)),
                             D_d=np.zeros((2, 4)), charge_gradient=g, V=V,
                             A_r=V.T @ A @ V, B_ur=V.T @ Bu, B_dr=V.T @ Bd, C_r=C @ V)


def _p_at_saturation(T_sat_of_p, T_K):
    """Pressure (Pa) at which the saturation temperature T_sat_of_p(p) equals T_K (bisection
    on ln p inside the property fits' range)."""
    lo, hi = np.log(_props.P_SATURATION_PA)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if T_sat_of_p(np.exp(mid)) < T_K else (lo, mid)
    return float(np.exp(0.5 * (lo + hi)))


def _build_artefact(params: PlantParameters, Ts_s: float, substeps: int, key: str,
                    parts: dict) -> None:
    """In a build process (:func:`refrig.plant.compiled.build_in_child`): compile the plant of
    these arguments and install it in the cache as artefact ``key``."""
    Plant(params, Ts_s, substeps, jit=False)._build_artefact(key, parts)


# --------------------------------------------------------------------------------------------
# The simulator that the closed-loop runner drives
# --------------------------------------------------------------------------------------------
_DEFAULT_PLANT: Plant | None = None


def default_plant() -> Plant:
    """The plant with the default parameters, built once per process (building and compiling
    takes a few seconds).

    Examples
    --------
    >>> import numpy as np
    >>> from refrig.plant.signals import Y0
    >>> from refrig.plant.model import default_plant
    >>> plant = default_plant()
    >>> plant is default_plant()  # cached: later calls return the same plant
    True
    >>> ss = plant.steady_state()  # the nominal inputs and secondary fluxes
    >>> bool(np.all(np.abs(ss.y - Y0) < 0.01))  # calibrated on the paper's point
    True
    """
    global _DEFAULT_PLANT
    if _DEFAULT_PLANT is None:
        _DEFAULT_PLANT = Plant()
    return _DEFAULT_PLANT


class PlantSimulator:
    """Sampled plant: inputs and disturbances held over each sample of ``Ts_s`` seconds.

    Parameters
    ----------
    plant : Plant, optional
        Default: :func:`default_plant`.
    """

    def __init__(self, plant: Plant | None = None):
        self.plant = plant or default_plant()
        self.Ts_s = self.plant.Ts_s
        self.x: np.ndarray | None = None
        self._u = U0.copy()
        self._d = D0.copy()

    def reset(self, u0=U0, d0=D0) -> np.ndarray:
        """Go to the steady state for u0, d0; return the outputs (Tsec_evap_out °C, TSH K)."""
        ss = self.plant.steady_state(u0, d0)
        self.x = ss.x
        self._u, self._d = ss.u, ss.d
        return ss.y.copy()

    def step(self, u, d) -> np.ndarray:
        """Hold u (Av %, N Hz; saturated inside) and d over one sample; return the outputs."""
        if self.x is None:
            raise RuntimeError("PlantSimulator.step called before reset")
        self.x, y = self.plant.step_state_outputs(self.x, u, d)
        self._u = np.clip(np.asarray(u, dtype=float), U_MIN, U_MAX)
        self._d = np.asarray(d, dtype=float)
        return y

    def outputs(self) -> np.ndarray:
        return self.plant.outputs(self.x)

    def cycle_variables(self) -> dict[str, float]:
        """Cycle variables at the current state (with the inputs last applied)."""
        return self.plant.cycle_variables(self.x, self._u, self._d)
