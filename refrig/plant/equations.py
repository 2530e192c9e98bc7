"""The equations of the PID2018 plant re-creation, and its parameters.

This module writes the model (CasADi expressions); :mod:`refrig.plant.model` turns them into
numbers (integrator, steady states, linearization).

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

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import casadi as ca
import numpy as np

from refrig.files import loads_toml, read_input_text
from refrig.paths import PLANT_PARAMETERS_FILE
from refrig.plant.properties import r404a, secondary_properties
from refrig.plant.signals import D0, U_MAX, U_MIN, ZERO_CELSIUS_K

__all__ = ["N_STATES", "STATE_NAMES", "VARIATION_MAX", "X_SCALE", "Equations",
           "PlantParameters"]

#: Names of the 14 states, in their order (zone fractions, pressures, enthalpies, temperatures).
STATE_NAMES = (
    "zeta_e1", "p_e_Pa", "h_e_out_J_kg", "zeta_c1", "zeta_c2", "p_c_Pa", "h_c_out_J_kg",
    "Tw_e1_K", "Tw_e2_K", "Ts_e1_K", "Ts_e2_K", "Tw_c1_K", "Tw_c2_K", "Tw_c3_K",
)
#: Number of states.
N_STATES = len(STATE_NAMES)
#: Typical magnitudes of the states (SI): scales for Newton's method and for reporting derivatives.
X_SCALE = np.array([1, 1e5, 1e4, 1, 1, 1e5, 1e4, 1, 1, 1, 1, 1, 1, 1], dtype=float)


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------
#: Sections of the parameter file and the prefixes of their fields in PlantParameters.
_SECTIONS = {"evaporator": "evap_", "condenser": "cond_", "compressor": "comp_",
             "valve": "valve_", "cycle": ""}
#: Fields an entry of the parameter file may have.
_ENTRY_KEYS = frozenset({"value", "reason", "calibrated", "variation", "variation_reason"})
#: Largest factor a ``variation`` range may span either way: a parameter known to less than a
#: factor of 3 is not a tolerance of a built plant but a different design.
VARIATION_MAX = 3.0
#: Fields of PlantParameters that are not parameter values.
_NOT_VALUES = ("reasons", "variations", "variation_reasons")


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
    #: name -> (lo, hi): the relative range a real plant's value may take (``variation``)
    variations: dict = field(default_factory=dict, repr=False, compare=False)
    #: name -> why that range (``variation_reason``)
    variation_reasons: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def load(cls, path: str | Path = PLANT_PARAMETERS_FILE) -> PlantParameters:
        """Read a parameter file (see ``data/input/plant/parameters.toml``).

        An entry is ``{ value = ..., reason = "..." }``, optionally with ``calibrated = true``
        and with ``variation = [lo, hi]`` (the factors, relative to the value, that a real plant
        may differ by: ``0 < lo <= 1 <= hi``, :data:`VARIATION_MAX` at most) together with
        ``variation_reason = "..."`` (why that spread). Raises ValueError naming the entry when
        one is malformed.
        """
        path = Path(path)
        try:
            data = loads_toml(read_input_text(path))
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"{path}: not a valid TOML file ({err})") from None
        values, reasons, variations, why = {}, {}, {}, {}
        for section, prefix in _SECTIONS.items():
            for key, entry in data.get(section, {}).items():
                where = f"{path}: [{section}] {key}"
                if not isinstance(entry, dict) or "value" not in entry:
                    raise ValueError(f"{where} needs a 'value' (and a 'reason')")
                unknown = sorted(set(entry) - _ENTRY_KEYS)
                if unknown:
                    raise ValueError(f"{where}: unknown fields {unknown} (allowed: "
                                     f"{sorted(_ENTRY_KEYS)})")
                value = entry["value"]
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(  # noqa: TRY004 - bad input: one line, exit 2
                        f"{where}: value = {value!r} must be a number (in the "
                        "unit of the key's name)")
                values[prefix + key] = float(value)
                reasons[prefix + key] = entry.get("reason", "")
                if "variation" in entry or "variation_reason" in entry:
                    variations[prefix + key] = _variation(where, entry)
                    why[prefix + key] = entry["variation_reason"]
        names = {f.name for f in fields(cls) if f.name not in _NOT_VALUES}
        missing = sorted(names - set(values))
        unknown = sorted(set(values) - names)
        if missing or unknown:
            raise ValueError(f"{path}: missing parameters {missing}, unknown parameters {unknown}")
        for k, v in values.items():
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"{path}: parameter {k} = {v} must be finite and non-negative")
        return cls(**values, reasons=reasons, variations=variations,
                   variation_reasons=why)

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in _NOT_VALUES}




def _variation(where: str, entry: dict) -> tuple[float, float]:
    """The checked ``variation = [lo, hi]`` of a parameter entry (with its reason)."""
    rng = entry.get("variation")
    reason = entry.get("variation_reason")
    if not isinstance(reason, str) or not reason.strip():
        raise ValueError(f"{where}: variation needs a variation_reason (a non-empty string "
                         "saying why the value spreads that much)")
    ok = (isinstance(rng, list) and len(rng) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in rng))
    if ok:
        lo, hi = float(rng[0]), float(rng[1])
        ok = (math.isfinite(lo) and math.isfinite(hi)
              and 1.0 / VARIATION_MAX <= lo <= 1.0 <= hi <= VARIATION_MAX and lo < hi)
    if not ok:
        raise ValueError(f"{where}: variation = {rng!r} must be [lo, hi], two numbers with "
                         f"{1 / VARIATION_MAX:g} <= lo <= 1 <= hi <= {VARIATION_MAX:g} and "
                         "lo < hi (factors relative to the value)")
    return lo, hi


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


class Equations:
    """Builds the symbolic model once for a parameter set."""

    def __init__(self, P: PlantParameters):
        self.P = P
        self.R = r404a()
        g, a = secondary_properties()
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
        a_sec = P.evap_alpha_secondary_W_m2K * (m_sec / D0[1]) ** P.evap_alpha_secondary_flow_exponent
        a_air = P.cond_alpha_air_W_m2K * (m_air / D0[3]) ** P.cond_alpha_air_flow_exponent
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
