"""The open re-creation of the PID2018 refrigeration plant.

A one-stage vapour-compression cycle with R404A (properties: :mod:`refrig.plant.properties`):

* evaporator: counter-flow moving-boundary heat exchanger with a two-phase and a superheated
  zone, a wall temperature per zone and the glycol lumped per zone (one well-mixed cell per
  zone, so that the glycol outlet temperature has dynamics of its own);
* condenser: counter-flow moving-boundary heat exchanger with superheated, two-phase and
  subcooled zones, a wall temperature per zone; the air is lumped per zone and static (its heat
  capacity is negligible), each zone heating it as a flow past a wall at uniform temperature;
* compressor (static): mass flow from displacement, speed, suction density and a volumetric
  efficiency of the pressure ratio; discharge enthalpy from an isentropic efficiency of the
  pressure ratio;
* expansion valve (static, isenthalpic): mass flow C (Av/100) sqrt(rho_in (p_c - p_e)).

The refrigerant side is written in conservative form. Each zone holds a mass M_i and an
enthalpy H_i, functions of the refrigerant states (zone fractions, pressures, outlet
enthalpies); the mass and energy balances of the five zones (with the pressure-work term
V_i dp/dt) form ten linear equations in the seven state derivatives and the three mass flows
across zone boundaries, solved at every evaluation. So the refrigerant charge is conserved
exactly by the continuous model, and at steady state the energy balance closes exactly:
cooling + compressor power = heat rejected (the model has no other losses).

Wall and glycol cells whose zone boundary moves exchange the stored heat of the region that
changes hands at the mean temperature of the two cells, which keeps their energy exact.

State (SI): ``zeta_e1, p_e, h_e_out, zeta_c1, zeta_c2, p_c, h_c_out, Tw_e1, Tw_e2, Ts_e1,
Ts_e2, Tw_c1, Tw_c2, Tw_c3`` (zone fractions of the length, Pa, J/kg, K). Inputs ``Av_pct,
N_Hz`` (saturated inside to [10, 100] % and [30, 50] Hz). Disturbances ``Tsec_evap_in_C,
msec_evap_kg_s, Tsec_cond_in_C, msec_cond_kg_s``. Outputs ``Tsec_evap_out_C, TSH_K``.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path

import casadi as ca
import numpy as np

import refrig.plant.compiled as _compiled
import refrig.plant.properties as _props
import refrig.plant.signals as _signals
from refrig.errors import ValidRegionError
from refrig.files import write_text_atomic
from refrig.paths import PLANT_PARAMETERS_FILE
from refrig.plant.properties import air_properties, glycol_properties, r404a
from refrig.plant.signals import ZERO_CELSIUS_K

STATE_NAMES = (
    "zeta_e1", "p_e_Pa", "h_e_out_J_kg", "zeta_c1", "zeta_c2", "p_c_Pa", "h_c_out_J_kg",
    "Tw_e1_K", "Tw_e2_K", "Ts_e1_K", "Ts_e2_K", "Tw_c1_K", "Tw_c2_K", "Tw_c3_K",
)
N_STATES = len(STATE_NAMES)
# Names, limits and the operating point are the benchmark's, kept once in refrig.plant.signals.
INPUT_NAMES = _signals.INPUTS
DISTURBANCE_NAMES = _signals.DISTURBANCES
OUTPUT_NAMES = _signals.OUTPUTS
U_MIN = _signals.U_MIN
U_MAX = _signals.U_MAX
U_NOMINAL = _signals.U0
D_NOMINAL = _signals.D0
Y_TARGET = _signals.Y0
#: Disturbance ranges in which the re-creation is meant to be used (inclusive).
D_RANGES = {name: (_signals.RANGES[name].lo, _signals.RANGES[name].hi) for name in DISTURBANCE_NAMES}
#: Smallest zone fraction before the zone is said to vanish.
ZONE_MIN_FRACTION = 0.01

DEFAULT_PARAMETERS = PLANT_PARAMETERS_FILE
#: The plant's numerical functions, compiled together (see :mod:`refrig.plant.compiled`).
_LIBRARIES = {"fast": ("step", "f", "y", "charge", "cycle", "validity"),
              "jacobians": ("jac_f", "jac_y", "jac_charge")}
_NUMERIC = tuple(n for names in _LIBRARIES.values() for n in names)


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------
#: Sections of the parameter file and the prefixes of their fields in PlantParameters.
_SECTIONS = {"evaporator": "evap_", "condenser": "cond_", "compressor": "comp_",
             "valve": "valve_", "cycle": ""}


@dataclass
class PlantParameters:
    """Geometry, heat-transfer coefficients, component data and charge (SI units)."""

    evap_length_m: float
    evap_tube_inner_diameter_m: float
    evap_tube_outer_diameter_m: float
    evap_annulus_volume_m3_per_m: float
    evap_alpha_two_phase_W_m2K: float
    evap_alpha_superheated_W_m2K: float
    evap_alpha_secondary_W_m2K: float
    evap_alpha_secondary_flow_exponent: float
    evap_wall_heat_capacity_J_mK: float
    cond_length_m: float
    cond_tube_inner_diameter_m: float
    cond_air_side_area_m2_per_m: float
    cond_alpha_superheated_W_m2K: float
    cond_alpha_two_phase_W_m2K: float
    cond_alpha_subcooled_W_m2K: float
    cond_alpha_air_W_m2K: float
    cond_alpha_air_flow_exponent: float
    cond_wall_heat_capacity_J_mK: float
    comp_clearance_ratio: float
    comp_polytropic_exponent: float
    comp_volumetric_loss: float
    comp_isentropic_efficiency_max: float
    comp_isentropic_efficiency_pr_opt: float
    comp_isentropic_efficiency_curvature: float
    comp_displacement_m3: float
    valve_flow_coefficient_m2: float
    charge_kg: float
    nominal_subcooling_K: float
    refrigerant_flow_nominal_kg_s: float
    reasons: dict = field(default_factory=dict, repr=False, compare=False)


    @classmethod
    def load(cls, path: str | Path = DEFAULT_PARAMETERS) -> PlantParameters:
        """Read a parameter file (see ``data/input/plant/parameters.toml``)."""
        path = Path(path)
        data = tomllib.loads(path.read_text())
        values, reasons = {}, {}
        for section, prefix in _SECTIONS.items():
            for key, entry in data.get(section, {}).items():
                if not isinstance(entry, dict) or "value" not in entry:
                    raise ValueError(f"{path}: [{section}] {key} needs a 'value' (and a 'reason')")
                values[prefix + key] = float(entry["value"])
                reasons[prefix + key] = entry.get("reason", "")
        names = {f.name for f in fields(cls) if f.name != "reasons"}
        missing = sorted(names - set(values))
        unknown = sorted(set(values) - names)
        if missing or unknown:
            raise ValueError(f"{path}: missing parameters {missing}, unknown parameters {unknown}")
        for k, v in values.items():
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"{path}: parameter {k} = {v} must be finite and non-negative")
        return cls(**values, reasons=reasons)

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "reasons"}


# --------------------------------------------------------------------------------------------
# The model equations (CasADi expressions)
# --------------------------------------------------------------------------------------------
def _mean_void_fraction(mu, x_in):
    """Homogeneous mean void fraction of a zone whose quality goes linearly from x_in to 1.

    mu = rho_g / rho_f. Closed form of (1/(1-x_in)) * integral_{x_in}^1 x/(mu + (1-mu) x) dx.
    """
    a = 1.0 - mu
    return 1.0 / a + mu * ca.log(mu + a * x_in) / (a * a * (1.0 - x_in))


def _single_phase(UA, C, dT_in):
    """Heat (W) into a single-phase stream of capacity rate C (W/K) entering dT_in below a
    wall at uniform temperature, through a conductance UA (W/K)."""
    return C * dT_in * (1.0 - ca.exp(-UA / C))


class _Equations:
    """Builds the symbolic model once for a parameter set."""

    def __init__(self, P: PlantParameters):
        self.P = P
        self.R = r404a()
        g = glycol_properties()
        a = air_properties()
        self.cp_glycol = g["cp_J_kgK"]
        self.rho_glycol = g["rho_kg_m3"]
        self.T_freeze_glycol_C = g["T_freeze_C"]
        self.cp_air = a["cp_J_kgK"]
        self.V_e = math.pi / 4 * P.evap_tube_inner_diameter_m**2 * P.evap_length_m
        self.V_c = math.pi / 4 * P.cond_tube_inner_diameter_m**2 * P.cond_length_m

    # refrigerant-side algebra shared by everything else
    def algebra(self, x, u, theta):
        """Dictionary of intermediate quantities (CasADi expressions) at state x."""
        P, R = self.P, self.R
        ze1, pe, heo, zc1, zc2, pc, hco = (x[i] for i in range(7))
        Cv, Vd = theta[0], theta[1]
        Av = ca.fmin(ca.fmax(u[0], U_MIN[0]), U_MAX[0])
        N = ca.fmin(ca.fmax(u[1], U_MIN[1]), U_MAX[1])
        q = {"Av": Av, "N": N}
        # compressor
        rho_suc = R.rho_vap_low_kg_m3(pe, heo)
        s_suc = R.s_vap_low_J_kgK(pe, heo)
        pr = pc / pe
        eta_v = (1.0 - P.comp_volumetric_loss
                 - P.comp_clearance_ratio * (pr ** (1.0 / P.comp_polytropic_exponent) - 1.0))
        eta_is = (P.comp_isentropic_efficiency_max
                  - P.comp_isentropic_efficiency_curvature
                  * (pr - P.comp_isentropic_efficiency_pr_opt) ** 2)
        h_is = R.h_vap_high_from_s_J_kg(pc, s_suc)
        h_dis = heo + (h_is - heo) / eta_is
        m_comp = eta_v * Vd * N * rho_suc
        # valve (isenthalpic)
        rho_in = R.rho_liq_high_kg_m3(pc, hco)
        m_valve = Cv * Av / 100.0 * ca.sqrt(rho_in * (pc - pe))
        # saturation
        hf_e, hg_e = R.h_f_J_kg(pe), R.h_g_J_kg(pe)
        rf_e, rg_e = R.rho_f_kg_m3(pe), R.rho_g_kg_m3(pe)
        hf_c, hg_c = R.h_f_J_kg(pc), R.h_g_J_kg(pc)
        rf_c, rg_c = R.rho_f_kg_m3(pc), R.rho_g_kg_m3(pc)
        x_in = (hco - hf_e) / (hg_e - hf_e)
        gam_e = _mean_void_fraction(rg_e / rf_e, x_in)
        gam_c = _mean_void_fraction(rg_c / rf_c, 0.0)
        # zone means
        h_e2 = 0.5 * (hg_e + heo)
        h_c1 = 0.5 * (h_dis + hg_c)
        h_c3 = 0.5 * (hf_c + hco)
        rho_e2 = R.rho_vap_low_kg_m3(pe, h_e2)
        rho_c1 = R.rho_vap_high_kg_m3(pc, h_c1)
        rho_c3 = R.rho_liq_high_kg_m3(pc, h_c3)
        ze2 = 1.0 - ze1
        zc3 = 1.0 - zc1 - zc2
        Ve, Vc = self.V_e, self.V_c
        M = ca.vertcat(
            Ve * ze1 * (gam_e * rg_e + (1 - gam_e) * rf_e),
            Ve * ze2 * rho_e2,
            Vc * zc1 * rho_c1,
            Vc * zc2 * (gam_c * rg_c + (1 - gam_c) * rf_c),
            Vc * zc3 * rho_c3,
        )
        H = ca.vertcat(
            Ve * ze1 * (gam_e * rg_e * hg_e + (1 - gam_e) * rf_e * hf_e),
            Ve * ze2 * rho_e2 * h_e2,
            Vc * zc1 * rho_c1 * h_c1,
            Vc * zc2 * (gam_c * rg_c * hg_c + (1 - gam_c) * rf_c * hf_c),
            Vc * zc3 * rho_c3 * h_c3,
        )
        # specific heats of the single-phase zones at their mean enthalpies, from the fits
        hs = ca.SX.sym("h_dummy")
        cp_e2 = 1.0 / ca.jacobian(R.T_vap_low_K(pe, hs), hs)
        cp_c1 = 1.0 / ca.jacobian(R.T_vap_high_K(pc, hs), hs)
        cp_c3 = 1.0 / ca.jacobian(R.T_liq_high_K(pc, hs), hs)
        q["cp_e2"] = ca.substitute(cp_e2, hs, h_e2)
        q["cp_c1"] = ca.substitute(cp_c1, hs, h_c1)
        q["cp_c3"] = ca.substitute(cp_c3, hs, h_c3)
        q.update({
            "rho_suc": rho_suc, "s_suc": s_suc, "pr": pr, "eta_v": eta_v, "eta_is": eta_is, "h_dis": h_dis,
            "m_comp": m_comp, "rho_in": rho_in, "m_valve": m_valve, "hf_e": hf_e, "hg_e": hg_e, "hf_c": hf_c,
            "hg_c": hg_c, "x_in": x_in, "gam_e": gam_e, "gam_c": gam_c, "ze2": ze2, "zc3": zc3, "M": M, "H": H,
            "T_tp_e": R.T_two_phase_K(pe), "T_e2": R.T_vap_low_K(pe, h_e2),
            "T_c1": R.T_vap_high_K(pc, h_c1), "T_tp_c": R.T_two_phase_K(pc),
            "T_c3": R.T_liq_high_K(pc, h_c3), "T_eo": R.T_vap_low_K(pe, heo),
            "T_dew_e": R.T_dew_K(pe), "T_bub_c": R.T_bubble_K(pc),
            "T_co": R.T_liq_high_K(pc, hco), "T_dis": R.T_vap_high_K(pc, h_dis),
        })
        return q

    def heat_flows(self, x, d, q):
        """Heat flows (W) and air temperatures of every zone."""
        P = self.P
        ze1, zc1, zc2 = x[0], x[3], x[4]
        Twe1, Twe2, Tse1, Tse2, Twc1, Twc2, Twc3 = (x[i] for i in range(7, 14))
        T_sec_in = d[0] + ZERO_CELSIUS_K
        m_sec = d[1]
        T_air_in = d[2] + ZERO_CELSIUS_K
        m_air = d[3]
        ze2, zc3 = q["ze2"], q["zc3"]
        Le, Lc = P.evap_length_m, P.cond_length_m
        Pi_e = math.pi * P.evap_tube_inner_diameter_m
        Po_e = math.pi * P.evap_tube_outer_diameter_m
        Pi_c = math.pi * P.cond_tube_inner_diameter_m
        a_sec = P.evap_alpha_secondary_W_m2K * (m_sec / D_NOMINAL[1]) ** P.evap_alpha_secondary_flow_exponent
        a_air = P.cond_alpha_air_W_m2K * (m_air / D_NOMINAL[3]) ** P.cond_alpha_air_flow_exponent
        # refrigerant-side coefficients grow with the mass flux (convective boiling and
        # condensation, Dittus-Boelter for the single-phase zones): exponent 0.8
        fv = (q["m_valve"] / P.refrigerant_flow_nominal_kg_s) ** 0.8
        fc = (q["m_comp"] / P.refrigerant_flow_nominal_kg_s) ** 0.8
        h = {}
        # evaporator: heat into the refrigerant, and from the glycol into the wall
        h["Q_re1"] = fv * P.evap_alpha_two_phase_W_m2K * Pi_e * Le * ze1 * (Twe1 - q["T_tp_e"])
        # single-phase zones: the refrigerant flows past a wall at uniform temperature, so its
        # heat is C (Tw - T_in) (1 - exp(-NTU)) and its outlet never overshoots the wall
        # (a mean-temperature law lets a long superheated zone leave warmer than the glycol)
        h["Q_re2"] = _single_phase(fc * P.evap_alpha_superheated_W_m2K * Pi_e * Le * ze2,
                                   q["m_comp"] * q["cp_e2"], Twe2 - q["T_dew_e"])
        h["Q_se1"] = a_sec * Po_e * Le * ze1 * (Tse1 - Twe1)
        h["Q_se2"] = a_sec * Po_e * Le * ze2 * (Tse2 - Twe2)
        # condenser: heat into the refrigerant (negative) per zone
        h["Q_rc1"] = _single_phase(fc * P.cond_alpha_superheated_W_m2K * Pi_c * Lc * zc1,
                                   q["m_comp"] * q["cp_c1"], Twc1 - q["T_dis"])
        h["Q_rc2"] = fc * P.cond_alpha_two_phase_W_m2K * Pi_c * Lc * zc2 * (Twc2 - q["T_tp_c"])
        h["Q_rc3"] = _single_phase(fv * P.cond_alpha_subcooled_W_m2K * Pi_c * Lc * zc3,
                                   q["m_valve"] * q["cp_c3"], Twc3 - q["T_bub_c"])
        # air meets the subcooled zone first (counter-flow), then the two-phase, then the
        # superheated zone; each zone heats it as a flow past a wall at uniform temperature
        C_air = m_air * self.cp_air
        T_a = T_air_in
        for i, (z, Tw) in ((3, (zc3, Twc3)), (2, (zc2, Twc2)), (1, (zc1, Twc1))):
            ntu = a_air * P.cond_air_side_area_m2_per_m * Lc * z / C_air
            T_out = Tw + (T_a - Tw) * ca.exp(-ntu)
            h[f"Q_ac{i}"] = C_air * (T_out - T_a)
            h[f"T_air_after_c{i}"] = T_out
            T_a = T_out
        h["C_sec"] = m_sec * self.cp_glycol
        h["T_sec_in"] = T_sec_in
        return h

    def rhs(self, x, u, d, theta):
        P = self.P
        q = self.algebra(x, u, theta)
        hf = self.heat_flows(x, d, q)
        xr = x[:7]
        JM = ca.jacobian(q["M"], xr)
        JH = ca.jacobian(q["H"], xr)
        e_pe = ca.DM.zeros(1, 7)
        e_pe[1] = 1
        e_pc = ca.DM.zeros(1, 7)
        e_pc[5] = 1
        zeros3 = ca.DM.zeros(1, 3)
        Ve, Vc = self.V_e, self.V_c
        ze1, zc1, zc2 = x[0], x[3], x[4]
        ze2, zc3 = q["ze2"], q["zc3"]
        mv, mc, hco, heo = q["m_valve"], q["m_comp"], x[6], x[2]
        hg_e, hg_c, hf_c, h_dis = q["hg_e"], q["hg_c"], q["hf_c"], q["h_dis"]

        def row(J, interface):
            r = ca.horzcat(J, zeros3)
            for k, v in interface.items():
                r[7 + k] = v
            return r

        # unknowns: d/dt of the 7 refrigerant states, then m_12e, m_12c, m_23c (kg/s)
        Z = ca.vertcat(
            row(JM[0, :], {0: 1.0}),
            row(JM[1, :], {0: -1.0}),
            row(JH[0, :] - Ve * ze1 * e_pe, {0: hg_e}),
            row(JH[1, :] - Ve * ze2 * e_pe, {0: -hg_e}),
            row(JM[2, :], {1: 1.0}),
            row(JM[3, :], {1: -1.0, 2: 1.0}),
            row(JM[4, :], {2: -1.0}),
            row(JH[2, :] - Vc * zc1 * e_pc, {1: hg_c}),
            row(JH[3, :] - Vc * zc2 * e_pc, {1: -hg_c, 2: hf_c}),
            row(JH[4, :] - Vc * zc3 * e_pc, {2: -hf_c}),
        )
        b = ca.vertcat(
            mv, -mc, mv * hco + hf["Q_re1"], -mc * heo + hf["Q_re2"],
            mc, 0.0, -mv, mc * h_dis + hf["Q_rc1"], hf["Q_rc2"], -mv * hco + hf["Q_rc3"],
        )
        # The energy rows are nearly h times the mass rows: subtracting each zone's mean
        # enthalpy times its mass row (an exact row operation) and scaling rows and columns
        # to unit magnitudes makes the symbolic QR solve accurate (unscaled, its condition
        # number is about 1e14 and the charge drifts).
        h_mean = q["H"] / q["M"]
        for i, (rm, re_) in enumerate(((0, 2), (1, 3), (4, 7), (5, 8), (6, 9))):
            Z[re_, :] = Z[re_, :] - h_mean[i] * Z[rm, :]
            b[re_] = b[re_] - h_mean[i] * b[rm]
        col = ca.DM(np.r_[X_SCALE[:7], [5e-3] * 3])
        row_scale = ca.DM([1 / 5e-3] * 2 + [1 / 1e2] * 2 + [1 / 5e-3] * 3 + [1 / 1e2] * 3)
        Zs = ca.diag(row_scale) @ Z @ ca.diag(col)
        w = col * ca.solve(Zs, row_scale * b)
        xr_dot = w[:7]
        dze1 = xr_dot[0]
        dzc1, dzc2 = xr_dot[3], xr_dot[4]
        Twe1, Twe2, Tse1, Tse2, Twc1, Twc2, Twc3 = (x[i] for i in range(7, 14))
        Le, Lc = P.evap_length_m, P.cond_length_m
        Cw_e = P.evap_wall_heat_capacity_J_mK * Le
        Cs_e = P.evap_annulus_volume_m3_per_m * self.rho_glycol * self.cp_glycol * Le
        Cw_c = P.cond_wall_heat_capacity_J_mK * Lc
        # evaporator wall and glycol cells (moving-boundary terms at the mean temperature)
        Tbw = 0.5 * (Twe1 + Twe2)
        dTwe1 = (hf["Q_se1"] - hf["Q_re1"] + Cw_e * dze1 * (Tbw - Twe1)) / (Cw_e * ze1)
        dTwe2 = (hf["Q_se2"] - hf["Q_re2"] - Cw_e * dze1 * (Tbw - Twe2)) / (Cw_e * ze2)
        Tbs = 0.5 * (Tse1 + Tse2)
        C_sec = hf["C_sec"]
        dTse2 = (C_sec * (hf["T_sec_in"] - Tse2) - hf["Q_se2"]
                 - Cs_e * dze1 * (Tbs - Tse2)) / (Cs_e * ze2)
        dTse1 = (C_sec * (Tse2 - Tse1) - hf["Q_se1"]
                 + Cs_e * dze1 * (Tbs - Tse1)) / (Cs_e * ze1)
        # condenser walls; boundary 1|2 moves at dzc1, boundary 2|3 at dzc1 + dzc2
        dz1, dz2 = dzc1, dzc1 + dzc2
        Tb12 = 0.5 * (Twc1 + Twc2)
        Tb23 = 0.5 * (Twc2 + Twc3)
        dTwc1 = (-hf["Q_rc1"] - hf["Q_ac1"] + Cw_c * dz1 * (Tb12 - Twc1)) / (Cw_c * zc1)
        dTwc2 = (-hf["Q_rc2"] - hf["Q_ac2"] - Cw_c * dz1 * (Tb12 - Twc2)
                 + Cw_c * dz2 * (Tb23 - Twc2)) / (Cw_c * zc2)
        dTwc3 = (-hf["Q_rc3"] - hf["Q_ac3"] - Cw_c * dz2 * (Tb23 - Twc3)) / (Cw_c * zc3)
        xdot = ca.vertcat(xr_dot, dTwe1, dTwe2, dTse1, dTse2, dTwc1, dTwc2, dTwc3)
        return xdot, w[7:], q, hf


# scales for Newton's method and for reporting derivatives (typical magnitudes, SI)
X_SCALE = np.array([1, 1e5, 1e4, 1, 1, 1e5, 1e4, 1, 1, 1, 1, 1, 1, 1], dtype=float)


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
        Sample time of :meth:`step` (s); inputs and disturbances are held over it.
    substeps : int
        Fixed RK4 substeps per sample. The fastest pole of the linearization at the nominal
        point is about -19 1/s (refrigerant pressure and wall modes), so 12 substeps
        (h = 1/12 s, |lambda h| about 1.6, inside RK4's stability interval of 2.78) are stable;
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
        Falls back to CasADi's interpreter (same numbers, about five times slower) when no
        compiler works.
    """

    def __init__(self, params: PlantParameters | str | Path | None = None, Ts_s: float = 1.0,
                 substeps: int = 12, jit: bool = True):
        if params is None or isinstance(params, (str, Path)):
            params = PlantParameters.load(params or DEFAULT_PARAMETERS)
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
                sym = self.symbolic
                self.cycle_names = sym["cycle_names"]
                try:
                    groups = {lib: [sym[n] for n in names] for lib, names in _LIBRARIES.items()}
                    loaded = _compiled.build(key, groups,
                                             {"cycle_names": list(sym["cycle_names"])}, parts,
                                             finish=self._nominal_for_cache)
                except (RuntimeError, OSError) as err:  # no working compiler, no writable cache
                    warnings.warn(f"refrig.plant.model: JIT compilation failed, using the "
                                  f"interpreter ({err})", RuntimeWarning, stacklevel=3)
            if loaded is not None:
                self.compiled_key = key
        self._steady_memo = {}
        if loaded is None:
            funcs, self.cycle_names = self.symbolic, self.symbolic["cycle_names"]
        else:
            funcs, extra = loaded
            self.cycle_names = tuple(extra["cycle_names"])
            nominal = extra.get("nominal_steady_state")
            if nominal is not None:
                x = np.array([float.fromhex(v) for v in nominal["x"]])
                self._steady_memo[self._memo_key(U_NOMINAL, D_NOMINAL, self.params.charge_kg,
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

    def _nominal_for_cache(self, funcs: dict) -> dict:
        """The nominal steady state computed with the just-compiled functions (stored with
        them, exactly, so that every later process starts from the same numbers at once)."""
        self._use(funcs)
        self._steady_memo = {}
        ss = self.steady_state(U_NOMINAL, D_NOMINAL)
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
                   for name in ("model.py", "properties.py", "signals.py", "compiled.py")}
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
    def eq(self) -> _Equations:
        """The symbolic equations (built on first use)."""
        if self._eq is None:
            self._eq = _Equations(self.params)
        return self._eq

    @property
    def symbolic(self) -> dict:
        """The model's symbolic CasADi functions (built on first use, about a second): for
        what needs expressions (calibration, :func:`inputs_for_outputs`) rather than numbers."""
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
        fn["y"] = y_fun = ca.Function("y", [x], [ca.substitute(y, ca.vertcat(u, th), ca.vertcat(U_NOMINAL, theta0))])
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
        for name, v in zip(INPUT_NAMES, u):
            if not math.isfinite(v):
                raise ValidRegionError(f"input {name} is {v}; it must be finite "
                                       f"(it is saturated to [{U_MIN[0]}, {U_MAX[0]}] % and "
                                       f"[{U_MIN[1]}, {U_MAX[1]}] Hz inside the plant)")
        return u

    @staticmethod
    def check_disturbances(d) -> np.ndarray:
        d = np.asarray(d, dtype=float).ravel()
        if d.shape != (4,):
            raise ValidRegionError(f"disturbances must be {DISTURBANCE_NAMES}, got shape {d.shape}")
        for name, v in zip(DISTURBANCE_NAMES, d):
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
    def initial_guess(self, u=U_NOMINAL, d=D_NOMINAL) -> np.ndarray:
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

    def steady_state(self, u=U_NOMINAL, d=D_NOMINAL, charge_kg: float | None = None,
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
            if memo != self._memo_key(U_NOMINAL, D_NOMINAL, self.params.charge_kg, 1e-10):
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


# --------------------------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------------------------
#: The calibrated parameters, by name in :func:`calibrate`'s result -> key in the parameter file.
CALIBRATED = {"valve_flow_coefficient_m2": "flow_coefficient_m2",
              "comp_displacement_m3": "displacement_m3", "charge_kg": "charge_kg"}


def calibrate(plant: Plant, u=U_NOMINAL, d=D_NOMINAL, y_target=Y_TARGET,
              subcooling_K: float | None = None, n_homotopy: int = 10) -> dict[str, float]:
    """Valve coefficient, displacement and charge that put the steady state on the target.

    Solves, for the state x and theta = (valve flow coefficient, displacement), the steady-state
    equations together with y(x) = y_target and a subcooling of ``subcooling_K`` (default: the
    parameter file's ``nominal_subcooling_K``) by damped Gauss-Newton; the charge is then the
    refrigerant mass of that state. Returns the three values (SI) and the resulting state.
    """
    sc = plant.params.nominal_subcooling_K if subcooling_K is None else float(subcooling_K)
    u = np.asarray(u, dtype=float)
    d = np.asarray(d, dtype=float)
    x_sym = ca.SX.sym("x", N_STATES)
    th = ca.SX.sym("theta", 2)
    target = ca.SX.sym("target", 3)
    sym = plant.symbolic
    f = sym["f_theta"](x_sym, u, d, th) / X_SCALE
    res = ca.vertcat(f, sym["y_theta"](x_sym, u, th) - target[:2],
                     sym["subcool_theta"](x_sym, u, th) - target[2])
    z = ca.vertcat(x_sym, th)
    fun = ca.Function("calib", [z, target], [res, ca.jacobian(res, z)])
    theta0 = plant.theta

    # start from the steady state that holds the charge of the rough initial guess, and move
    # the targets there in steps (homotopy): Newton from far away is not reliable
    ss = plant.steady_state(u, d, charge_kg=plant.charge_kg(plant.initial_guess(u, d)))
    start = np.r_[ss.y, ss.cycle["TSC_K"]]
    goal = np.r_[np.asarray(y_target, dtype=float), sc]
    zsol = np.r_[ss.x, 0.0, 0.0]
    for lam in np.linspace(0.0, 1.0, n_homotopy + 1)[1:]:
        tgt = start + lam * (goal - start)

        def rj(zz, tgt=tgt):
            # theta in log form, relative to its initial value: positive and of unit scale
            zz = np.asarray(zz)
            r, J = fun(np.r_[zz[:N_STATES], theta0 * np.exp(zz[N_STATES:])], tgt)
            J = np.asarray(J)
            J[:, N_STATES:] = J[:, N_STATES:] * (theta0 * np.exp(zz[N_STATES:]))
            return np.asarray(r).ravel(), J

        try:
            zsol, _norm = plant._newton(rj, zsol, np.r_[X_SCALE, 1.0, 1.0])
        except ValidRegionError as err:
            raise ValidRegionError(f"calibration failed at target {tgt} (on the way from "
                                   f"{start} to {goal}): {err}") from None
    x = zsol[:N_STATES]
    theta = theta0 * np.exp(zsol[N_STATES:])
    charge = float(plant._charge(x))
    return {"valve_flow_coefficient_m2": float(theta[0]), "comp_displacement_m3": float(theta[1]),
            "charge_kg": charge, "x": x}


def write_calibration(values: dict[str, float], source: str | Path = DEFAULT_PARAMETERS,
                      path: str | Path | None = None) -> Path:
    """Write a parameter file: ``source`` with the :data:`CALIBRATED` values replaced.

    Everything else in ``source`` (comments, reasons, the other values) is kept as it is.
    ``path`` defaults to ``source`` (in place); the file is written atomically, and not at all if
    ``source`` does not have exactly one entry of each calibrated key.
    """
    import re

    source = Path(source)
    text = source.read_text()
    for name, key in CALIBRATED.items():
        pattern = re.compile(rf"^({key} = \{{ value = )([^,]+)(,)", re.MULTILINE)
        text, n = pattern.subn(rf"\g<1>{values[name]!r}\g<3>", text)
        if n != 1:
            raise ValueError(f"{source}: expected one entry '{key}', found {n}")
    return write_text_atomic(text, source if path is None else path)


# --------------------------------------------------------------------------------------------
# The simulator that the closed-loop runner drives, and open-loop helpers
# --------------------------------------------------------------------------------------------
_DEFAULT_PLANT: Plant | None = None


def default_plant() -> Plant:
    """The plant with the default parameters, built once per process (building and compiling
    takes a few seconds).

    Examples
    --------
    >>> import numpy as np
    >>> from refrig import published
    >>> from refrig.plant.model import default_plant
    >>> plant = default_plant()
    >>> plant is default_plant()  # cached: later calls return the same plant
    True
    >>> ss = plant.steady_state()  # the nominal inputs and secondary fluxes
    >>> bool(np.all(np.abs(ss.y - published.Y0) < 0.01))  # calibrated on the paper's point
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
        self._u = U_NOMINAL.copy()
        self._d = D_NOMINAL.copy()

    def reset(self, u0=U_NOMINAL, d0=D_NOMINAL) -> np.ndarray:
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


def simulate_open_loop(plant: Plant, u_seq, d_seq=None, x0=None, cycle: bool = True):
    """Open-loop run: u_seq[k] and d_seq[k] held over [t_k, t_k+1).

    Parameters
    ----------
    u_seq : array (n, 2)
        Inputs (Av %, N Hz) for k = 0 .. n-1.
    d_seq : array (n, 4), optional
        Disturbances; default the nominal ones.
    x0 : array, optional
        Initial state; default the steady state for u_seq[0], d_seq[0].
    cycle : bool
        Also record every cycle variable.

    Returns
    -------
    pandas.DataFrame
        ``t`` (s) for k = 0 .. n, the inputs and disturbances applied from t_k on (the last
        row repeats the last ones), the outputs and (optionally) the cycle variables at t_k.
    """
    import pandas as pd

    u_seq = np.atleast_2d(np.asarray(u_seq, dtype=float))
    n = u_seq.shape[0]
    d_seq = np.tile(D_NOMINAL, (n, 1)) if d_seq is None else np.atleast_2d(np.asarray(d_seq, dtype=float))
    if d_seq.shape != (n, 4):
        raise ValueError(f"d_seq must have shape ({n}, 4), got {d_seq.shape}")
    x = plant.steady_state(u_seq[0], d_seq[0]).x if x0 is None else np.asarray(x0, dtype=float)
    rows = []
    for k in range(n + 1):
        uk = u_seq[min(k, n - 1)]
        dk = d_seq[min(k, n - 1)]
        row = {"t": k * plant.Ts_s}
        row.update(dict(zip(INPUT_NAMES, uk)))
        row.update(dict(zip(DISTURBANCE_NAMES, dk)))
        if cycle:
            row.update(plant.cycle_variables(x, uk, dk))
        else:
            row.update(dict(zip(OUTPUT_NAMES, plant.outputs(x))))
        rows.append(row)
        if k < n:
            try:
                x = plant.step_state(x, uk, dk)
            except ValidRegionError as exc:
                raise ValidRegionError(f"plant left its valid region in the step from "
                                       f"t = {k * plant.Ts_s:g} s: {exc}") from exc
    return pd.DataFrame(rows)


def step_response(plant: Plant, input_name: str, step: float, duration_s: float = 600.0,
                  step_time_s: float = 10.0, u0=U_NOMINAL, d0=D_NOMINAL, cycle: bool = True):
    """Open-loop step on one input from the steady state at (u0, d0).

    ``input_name`` is ``"av"`` (step in %) or ``"n"`` (step in Hz). Returns the DataFrame of
    :func:`simulate_open_loop`.
    """
    keys = {"av": 0, "n": 1}
    if input_name not in keys:
        raise ValueError(f"input must be one of {sorted(keys)}, got {input_name!r}")
    if not (math.isfinite(step) and math.isfinite(duration_s) and duration_s > 0):
        raise ValueError("step and duration must be finite, duration positive")
    j = keys[input_name]
    u1 = np.asarray(u0, dtype=float).copy()
    u1[j] += step
    if not U_MIN[j] <= u1[j] <= U_MAX[j]:
        raise ValueError(f"{INPUT_NAMES[j]} after the step is {u1[j]}, outside "
                         f"[{U_MIN[j]}, {U_MAX[j]}]")
    n = round(duration_s / plant.Ts_s)
    k_step = round(step_time_s / plant.Ts_s)
    u_seq = np.tile(np.asarray(u0, dtype=float), (n, 1))
    u_seq[k_step:] = u1
    return simulate_open_loop(plant, u_seq, np.tile(np.asarray(d0, dtype=float), (n, 1)),
                              cycle=cycle)


def inputs_for_outputs(plant: Plant, y_target, d=D_NOMINAL, u_start=U_NOMINAL,
                       n_homotopy: int = 10) -> SteadyState:
    """The steady state whose outputs equal y_target, with the inputs as unknowns.

    Tells whether a reference is reachable at steady state. The plant saturates its inputs
    inside, so the search is confined to the input box: a ValidRegionError means that no
    steady state with the inputs in the box (and the plant in its valid region) holds
    y_target. Solved by Newton's method with a homotopy from the outputs at ``u_start``.
    """
    d = plant.check_disturbances(d)
    ss = plant.steady_state(u_start, d)
    x_sym, u_sym, tgt = ca.SX.sym("x", N_STATES), ca.SX.sym("u", 2), ca.SX.sym("y", 2)
    th = ca.DM(plant.theta)
    # f saturates u to the input box, so a u outside it acts as its saturated value: Newton
    # can only find steady states that the box allows (the docstring's "confined to the box")
    sym = plant.symbolic
    res = ca.vertcat(sym["f"](x_sym, u_sym, d) / X_SCALE,
                     sym["charge"](x_sym) - plant.params.charge_kg,
                     sym["y_theta"](x_sym, u_sym, th) - tgt)
    z = ca.vertcat(x_sym, u_sym)
    fun = ca.Function("io", [z, tgt], [res, ca.jacobian(res, z)])
    zz = np.r_[ss.x, ss.u]
    y0 = ss.y
    for lam in np.linspace(0, 1, n_homotopy + 1)[1:]:
        t = y0 + lam * (np.asarray(y_target, dtype=float) - y0)

        def rj(z_, t=t):
            r, J = fun(z_, t)
            return np.asarray(r).ravel(), np.asarray(J)

        zz, norm = plant._newton(rj, zz, np.r_[X_SCALE, 1.0, 1.0])
    x, u = zz[:N_STATES], zz[N_STATES:]
    return SteadyState(x=x, u=u, d=d, y=plant.outputs(x), cycle=plant.cycle_variables(x, u, d),
                       residual=float(norm))
