"""The reference filters' substeps as a compiled kernel (hypersonic.compiled).

`filters` is the loop of Reference.advance: equal RK4 substeps of the h_ref
command filter, driven by h_c(V_ref(t)) at the exact V_ref of each stage time,
and of the alpha_ref filter. It is written once, here, in the subset of
Python that numba compiles; Reference.advance calls whichever form the module
holds (its Python source until hypersonic.compiled loads it), and the two
agree bit for bit (tests/test_kernels.py). `_jerk` and `_accel` are the
filters' right-hand sides, which hypersonic.laws.hedging uses too.
"""
from __future__ import annotations

import math

from ..compiled import kernel
from ..vehicle.atmosphere import H0, HS, RHO0


@kernel("float64(float64, float64)")
def altitude(qbar_: float, V: float) -> float:
    """atmosphere.altitude (the same expression; tests/test_kernels.py: the same bits)."""
    return H0 + HS * math.log(0.5 * RHO0 * V * V / qbar_)


@kernel("float64(float64, float64, float64, float64, float64, float64, float64)")
def _jerk(w3: float, w2_3: float, w_3: float, h_c: float, h: float, h1: float,
          h2: float) -> float:
    """d3 h_ref/dt3 = omega_h^3 (h_c - h_ref) - 3 omega_h^2 h_ref' - 3 omega_h h_ref''
    (w3, w2_3, w_3 = omega_h^3, 3 omega_h^2, 3 omega_h)."""
    return w3 * (h_c - h) - w2_3 * h1 - w_3 * h2


@kernel("float64(float64, float64, float64, float64, float64)")
def _accel(wa2: float, wa_2z: float, a_star: float, a: float, a1: float) -> float:
    """d2 alpha_ref/dt2 = omega_a^2 (alpha* - alpha_ref) - 2 zeta_a omega_a alpha_ref'."""
    return wa2 * (a_star - a) - wa_2z * a1


@kernel("UniTuple(float64, 5)(float64, float64, float64, float64, float64, float64, float64,"
        " float64, int64, float64, float64, float64, float64, float64, float64, float64,"
        " float64)")
def filters(e, hr, hr1, hr2, ar, ar1, kappa, dt, n, V_inf, qbar_star, w3, w2_3, w_3, wa2,
            wa_2z, a_star):
    """(h_ref, h_ref', h_ref'', alpha_ref, alpha_ref') after n equal RK4 substeps over
    dt, from V_ref - V_inf = e at the start (V_ref exact: e exp(-kappa t))."""
    h = dt / n
    hh, h6 = 0.5 * h, h / 6.0
    half = math.exp(-kappa * hh)           # V_ref - V_inf shrinks by this per half step
    hc_a = altitude(qbar_star, V_inf + e)
    for _ in range(n):
        e_mid = e * half
        e = e_mid * half
        hc_m = altitude(qbar_star, V_inf + e_mid)
        hc_b = altitude(qbar_star, V_inf + e)
        # h_ref filter (states hr, hr1, hr2)
        k1 = (hr1, hr2, _jerk(w3, w2_3, w_3, hc_a, hr, hr1, hr2))
        y = (hr + hh * k1[0], hr1 + hh * k1[1], hr2 + hh * k1[2])
        k2 = (y[1], y[2], _jerk(w3, w2_3, w_3, hc_m, y[0], y[1], y[2]))
        y = (hr + hh * k2[0], hr1 + hh * k2[1], hr2 + hh * k2[2])
        k3 = (y[1], y[2], _jerk(w3, w2_3, w_3, hc_m, y[0], y[1], y[2]))
        y = (hr + h * k3[0], hr1 + h * k3[1], hr2 + h * k3[2])
        k4 = (y[1], y[2], _jerk(w3, w2_3, w_3, hc_b, y[0], y[1], y[2]))
        hr = hr + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        hr1 = hr1 + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        hr2 = hr2 + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        # alpha_ref filter (linear, time-invariant)
        j1 = _accel(wa2, wa_2z, a_star, ar, ar1)
        a2, b2 = ar + hh * ar1, ar1 + hh * j1
        j2 = _accel(wa2, wa_2z, a_star, a2, b2)
        a3, b3 = ar + hh * b2, ar1 + hh * j2
        j3 = _accel(wa2, wa_2z, a_star, a3, b3)
        a4, b4 = ar + h * b3, ar1 + h * j3
        j4 = _accel(wa2, wa_2z, a_star, a4, b4)
        ar = ar + h6 * (ar1 + 2.0 * (b2 + b3) + b4)
        ar1 = ar1 + h6 * (j1 + 2.0 * (j2 + j3) + j4)
        hc_a = hc_b
    return hr, hr1, hr2, ar, ar1
