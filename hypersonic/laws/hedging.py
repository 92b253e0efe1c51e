"""Pseudo-control hedging (PCH) of the seed's reference model: a baseline from the
literature for the fuel and surface limits (Johnson and Calise; docs/hedging.md).

The reference model is the seed's (hypersonic.laws.reference.Reference, kappa held at
kappa_star: the prefilter (6), the h_ref command filter on h_c(V_ref), the
alpha_ref filter). PCH moves it "backwards" by the part of the commanded
pseudo-control the limited inputs did not deliver, so that the tracking errors
(and the adaptation (4), which they drive) do not see that part. The deficits
are those of the controller's design model (2), with the estimates:

    nu_V     = th1^T B1 (Phi_cmd - Phi_applied)
    nu_gamma = th2^T B2 (delta_cmd - delta_applied)
    nu_Q     = th3^T B3 (delta_cmd - delta_applied)

(deficits(cross=True) adds the thrust terms of Psi2, Psi3, linear in Phi, at the
controller's Phi against Phi_applied; off by default: the surfaces can deliver
that moment, and hedging it let the attitude reference run off, docs/hedging.md,
section 2.) They hedge the reference states
whose rates are the feed-forward of each pseudo-control (the derivation:
docs/hedging.md):

    V_ref_dot     = -kappa (V_ref - V_inf) - nu_V                (V_dot)
    d/dt h_ref'   = h_ref''  - V_ref nu_gamma                    (gamma_ref = h_ref' / V_ref)
    d/dt alpha_ref' = alpha_ref'' - nu_Q                          (Q_ref = alpha_ref' + gamma_ref')

with the other rates unchanged (h_ref'' still by the filter's jerk, h_ref' and
alpha_ref by their derivatives). The signals the controller reads are the
reference model's own rates at the hedged state (nu_crm in Johnson and
Calise): the hedge enters through the integration only, so the loop
reference -> controller -> hedge has no algebraic part.

Sampled data: the deficits are those of a command and the inputs the plant
applied for it, and are held over the step (zero-order hold); V_ref is then
exact, the filters take Reference.advance's RK4 substeps. One exception: while
the fuel ratio is at its limit (Phi_applied fixed), nu_V follows V_ref within
the step through law (3)'s Phi_cmd, d nu_V / d V_ref = k_V - kappa, so that the
rate of V_ref is r0 - k_V (V_ref - V_ref(t_k)), r0 the hedged rate at t_k
(advance's k_V): holding nu_V instead would under-integrate V_ref when
kappa dt is not small (kappa = 75 1/s, dt = 0.02 s: by half); if the deficit so
modelled would vanish within the step, it is held instead. Zero deficits give
Reference.advance itself, bit for bit.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from .design_model import deflection_drag_rate, dot, regressor_parts, with_phi
from ..integrate import substeps
from .reference import H_DDOT_TOL, Reference, _accel, _jerk
from ..vehicle.atmosphere import altitude

HEDGES = ("nu_V", "nu_gamma", "nu_Q")
ZERO = (0.0, 0.0, 0.0)


class Hedge(NamedTuple):
    """The pseudo-control deficits held over a step (design model (2))."""
    nu_V: float       # ft/s^2: V_dot commanded by law (3) and not delivered
    nu_gamma: float   # rad/s: gamma_dot not delivered
    nu_Q: float       # rad/s^2: Q_dot not delivered


def deficits(theta, x, phi_controller: float, commanded, applied,
             fuel: bool = True, surfaces: bool = True, drag=None,
             cross: bool = False) -> Hedge:
    """The deficits (nu_V, nu_gamma, nu_Q) at state x with estimates theta =
    (th1, th2, th3): commanded = (Phi_cmd, delta_c_cmd, delta_e_cmd), applied =
    (Phi_applied, delta_c_applied, delta_e_applied), phi_controller the Phi at
    which the controller evaluated its delta law (read with cross only: the thrust
    terms of Psi2, Psi3). fuel / surfaces: hedge for
    that input (off: its deficit is taken as zero). drag: the design model's
    deflection-drag coefficients (design_model.deflection_drag_coefficients) when
    the controller's V_dot has that term (its delta deficit then enters nu_V)."""
    th1, th2, th3 = theta
    parts = regressor_parts(x)
    nu_V = dot(th1, parts[1]) * (commanded[0] - applied[0]) if fuel else 0.0
    nu_g = nu_q = 0.0
    if cross and fuel and phi_controller != applied[0]:
        # the thrust terms of Psi2, Psi3 (linear in Phi) at the two fuel ratios
        r_c, r_a = with_phi(parts, phi_controller), with_phi(parts, applied[0])
        nu_g = dot(th2, r_c[2]) - dot(th2, r_a[2])
        nu_q = dot(th3, r_c[5]) - dot(th3, r_a[5])
    if surfaces:
        dc, de = commanded[1] - applied[1], commanded[2] - applied[2]
        if dc != 0.0 or de != 0.0:
            nu_g += dot(th2, parts[4]) * dc + dot(th2, parts[5]) * de
            nu_q += dot(th3, parts[7]) * dc + dot(th3, parts[8]) * de
            if drag is not None:
                q = parts[9]
                nu_V += (deflection_drag_rate(q, commanded[1:], drag)
                         - deflection_drag_rate(q, applied[1:], drag))
    return Hedge(nu_V, nu_g, nu_q)


def hedged_v_rate(ref: Reference, s, kappa: float, hedge) -> float:
    """The rate of V_ref under the hedge: -kappa (V_ref - V_inf) - nu_V."""
    return -kappa * (s[0] - ref.V_inf) - hedge[0]


def _error_after(e0: float, kappa: float, nu: float, t: float, k_V=None) -> float:
    """V_ref - V_inf after t of e' = -kappa e - nu (exact); with k_V (the fuel ratio
    at its limit): of e' = r0 - k_V (e - e0), r0 = -kappa e0 - nu (exact)."""
    if k_V is not None:
        r0 = -kappa * e0 - nu
        return e0 + (r0 * t if k_V == 0.0 else r0 * -math.expm1(-k_V * t) / k_V)
    if nu == 0.0:
        return e0 * math.exp(-kappa * t)
    if kappa == 0.0:
        return e0 - nu * t
    e_star = -nu / kappa
    return e_star + (e0 - e_star) * math.exp(-kappa * t)


def advance(ref: Reference, s, kappa: float, dt: float, h_max: float, hedge=ZERO,
            k_V=None):
    """The reference state s (hypersonic.laws.reference.STATE) after dt, hedged by
    `hedge` = (nu_V, nu_gamma, nu_Q) held over the step (module docstring).
    hedge == 0: Reference.advance, bit for bit."""
    nu_V, nu_g, nu_q = hedge
    if nu_V == 0.0 and nu_g == 0.0 and nu_q == 0.0:
        return ref.advance(s, kappa, dt, h_max)
    V_inf, qbar_star = ref.V_inf, ref.qbar_star
    w = ref.omega_h
    w3, w2_3, w_3 = w * w * w, 3.0 * w * w, 3.0 * w
    wa = ref.omega_a
    wa2, wa_2z, a_star = wa * wa, 2.0 * ref.zeta_a * wa, ref.alpha_star
    c_h = s[0] * nu_g            # ft/s^2: gamma_dot's deficit in h_ref''s rate (V_ref held)
    n = substeps(dt, h_max)
    e0 = s[0] - V_inf
    e_end = _error_after(e0, kappa, nu_V, dt, k_V)
    if k_V is not None and nu_V * (nu_V + (k_V - kappa) * (e_end - e0)) < 0.0:
        # the deficit would vanish within the step (the command comes back inside
        # the limit): the model of a fuel ratio at its limit does not hold; the hedge held
        k_V = None
        e_end = _error_after(e0, kappa, nu_V, dt)
    # the substeps Reference.advance takes for its input h_c(V_ref(t)): V_ref - V_inf
    # is e* + (e0 - e*) exp(-kappa t) (e* = -nu_V / kappa), whose amplitude in h_c is
    # the change over the step over 1 - exp(-kappa dt)
    D = 0.0
    rate = kappa if k_V is None else k_V
    if rate != 0.0 and e_end != e0:
        D = abs(ref.h_command(s[0]) - ref.h_command(V_inf + e_end)) / -math.expm1(-rate * dt)
    if D > 0.0:
        kd2 = rate * rate * dt * dt
        bound = w3 * dt * kd2 * kd2 * D / 2880.0
        if bound > H_DDOT_TOL:
            n = max(n, math.ceil((bound / H_DDOT_TOL) ** 0.2))
    h = dt / n
    hh, h6 = 0.5 * h, h / 6.0
    hr, hr1, hr2, ar, ar1 = s[1], s[2], s[3], s[4], s[5]
    hc_a = altitude(qbar_star, V_inf + e0)
    for i in range(n):
        t0 = i * h
        hc_m = altitude(qbar_star, V_inf + _error_after(e0, kappa, nu_V, t0 + hh, k_V))
        hc_b = altitude(qbar_star, V_inf + _error_after(e0, kappa, nu_V, t0 + h, k_V))
        k1 = (hr1, hr2 - c_h, _jerk(w3, w2_3, w_3, hc_a, hr, hr1, hr2))
        y = (hr + hh * k1[0], hr1 + hh * k1[1], hr2 + hh * k1[2])
        k2 = (y[1], y[2] - c_h, _jerk(w3, w2_3, w_3, hc_m, *y))
        y = (hr + hh * k2[0], hr1 + hh * k2[1], hr2 + hh * k2[2])
        k3 = (y[1], y[2] - c_h, _jerk(w3, w2_3, w_3, hc_m, *y))
        y = (hr + h * k3[0], hr1 + h * k3[1], hr2 + h * k3[2])
        k4 = (y[1], y[2] - c_h, _jerk(w3, w2_3, w_3, hc_b, *y))
        hr = hr + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        hr1 = hr1 + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        hr2 = hr2 + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        j1 = _accel(wa2, wa_2z, a_star, ar, ar1) - nu_q
        a2, b2 = ar + hh * ar1, ar1 + hh * j1
        j2 = _accel(wa2, wa_2z, a_star, a2, b2) - nu_q
        a3, b3 = ar + hh * b2, ar1 + hh * j2
        j3 = _accel(wa2, wa_2z, a_star, a3, b3) - nu_q
        a4, b4 = ar + h * b3, ar1 + h * j3
        j4 = _accel(wa2, wa_2z, a_star, a4, b4) - nu_q
        ar = ar + h6 * (ar1 + 2.0 * (b2 + b3) + b4)
        ar1 = ar1 + h6 * (j1 + 2.0 * (j2 + j3) + j4)
        hc_a = hc_b
    return (V_inf + e_end, hr, hr1, hr2, ar, ar1)


def hedged_rates(ref: Reference, s, kappa: float, hedge=ZERO,
                 v_held: float | None = None) -> tuple[float, ...]:
    """ds/dt of STATE under the hedge (the rates advance integrates, with v_held the
    V_ref at the step's start, which scales nu_gamma; None: s's V_ref)."""
    r = ref.rates(s, kappa)
    v = s[0] if v_held is None else v_held
    return (r[0] - hedge[0], r[1], r[2] - v * hedge[1], r[3], r[4], r[5] - hedge[2])
