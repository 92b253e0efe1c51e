"""First-principles thermal-choking limit Phi_ch(alpha, qbar, V).

A scramjet after Bolender & Doman's model as the seed describes it (Sec. II):

0. freestream: h from the exponential law (h = altitude(qbar, V)), static
   temperature from the 1976 US Standard Atmosphere, M0 = V / a(h);
1. forebody: a weak oblique shock turning the flow by tau1 + alpha;
2. inlet/diffuser: isentropic area change A2/A1 (supersonic branch), total
   temperature unchanged: T02 = T0 of the freestream;
3. combustor: constant area, heat addition (Rayleigh flow). It chokes when its
   exit Mach number reaches 1, i.e. when T03 = T0*(M2) = T02 / (T0/T0*)(M2).

Energy balance with the fuel mass (hydrogen, f = Phi f_st):
    (1 + f) cp T03 = cp T02 + eta_c f H_f.
Setting T03 = T0* gives f in closed form:
    f_ch = cp (T0* - T02) / (eta_c H_f - cp T0*),   Phi_ch = f_ch / f_st.

In this perfect-gas model Phi_ch depends on qbar only through the altitude's
temperature (pressure does not enter Rayleigh choking). Constants come from
``params.TABLE`` (engine block). Units: ft, slug, lbf, s, rad, deg R.

The smooth spline the vehicle uses (hypersonic.vehicle.spline) is fitted to this
model offline: ``python -m hypersonic.vehicle.spline_fit fit`` (and ``plot`` draws the
seed's Fig. 1).
"""
from __future__ import annotations

from hypersonic.vehicle import atmosphere as atm
from hypersonic.vehicle import gasdynamics as gd
from hypersonic.params import TABLE, DEG, engine as engine_values

TAU1 = TABLE["tau1"].value     # rad, quoted
A2_A1 = TABLE["A2_A1"].value   # chosen
ETA_C = TABLE["eta_c"].value   # chosen
F_ST = TABLE["f_st"].value     # quoted
H_F = TABLE["H_f"].value       # ft lbf/slug, quoted (converted)
GAMMA = TABLE["gamma_air"].value
CP = GAMMA * TABLE["R_air"].value / (GAMMA - 1.0)  # ft lbf/(slug R), derived


class InletUnstart(ValueError):
    """The diffuser cannot deliver supersonic flow to the combustor."""


def _engine(name: str | None) -> tuple[float, float]:
    """(A2/A1, eta_c) of the named engine variant (params.ENGINES; None: the seed's)."""
    if name is None:
        return A2_A1, ETA_C
    e = engine_values(name)
    return e["A2_A1"], e["eta_c"]


def station_states(alpha: float, qbar: float, V: float,
                   engine: str | None = None) -> dict[str, float]:
    """Flow states at the engine stations and the choking limit (engine: the
    variant of params.ENGINES, None for the seed's).

    Keys: h, T0_static (freestream T), M0, Tt (total temperature, constant up
    to the combustor), theta1, beta1, M1, T1, A1_Astar, M2, T2, Tt_star (T0* of
    the combustor), f_ch, Phi_ch. Raises InletUnstart if A2/A* < 1."""
    a2_a1, eta_c = _engine(engine)
    h = atm.altitude(qbar, V)
    t0 = atm.temperature(h)
    m0 = V / atm.speed_of_sound(h)
    tt = t0 * gd.t0_over_t(m0, GAMMA)
    theta1 = TAU1 + alpha
    shock = gd.oblique_shock(m0, theta1, GAMMA)
    m1 = shock["M2"]
    a1 = gd.area_ratio(m1, GAMMA)
    a2 = a2_a1 * a1
    if a2 <= 1.0:
        raise InletUnstart(f"A2/A* = {a2:.3f} <= 1 at alpha = {alpha / DEG:.2f} deg, "
                           f"qbar = {qbar} psf, V = {V} ft/s: inlet unstart")
    m2 = gd.mach_from_area_ratio(a2, True, GAMMA)
    tt_star = tt / gd.rayleigh_t0_ratio(m2, GAMMA)
    f_ch = CP * (tt_star - tt) / (eta_c * H_F - CP * tt_star)
    return {
        "h": h, "T0_static": t0, "M0": m0, "Tt": tt,
        "theta1": theta1, "beta1": shock["beta"], "M1": m1,
        "T1": t0 * shock["T_ratio"], "A1_Astar": a1,
        "M2": m2, "T2": tt / gd.t0_over_t(m2, GAMMA),
        "Tt_star": tt_star, "f_ch": f_ch, "Phi_ch": f_ch / F_ST, "eta_c": eta_c,
    }


def phi_ch_exact(alpha: float, qbar: float, V: float, engine: str | None = None) -> float:
    """First-principles choking equivalence ratio at alpha [rad], qbar [psf], V [ft/s]."""
    return station_states(alpha, qbar, V, engine)["Phi_ch"]


def combustor_exit_mach(alpha: float, qbar: float, V: float, phi: float,
                        engine: str | None = None) -> float:
    """Rayleigh exit Mach number for equivalence ratio phi (supersonic branch);
    1 at phi = Phi_ch. Raises ValueError beyond choking."""
    s = station_states(alpha, qbar, V, engine)
    f = phi * F_ST
    tt3 = (CP * s["Tt"] + s["eta_c"] * f * H_F) / ((1.0 + f) * CP)
    r = gd.rayleigh_t0_ratio(s["M2"], GAMMA) * tt3 / s["Tt"]
    return gd.rayleigh_mach_from_t0_ratio(r, True, GAMMA)
