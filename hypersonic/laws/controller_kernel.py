"""The inner loop's law (3) and update (4) as compiled kernels (hypersonic.compiled).

`evaluate` is InnerLoop.evaluate and `advance` InnerLoop.advance, on floats,
tuples and flat arrays: the operations of controller.py and design_model.py
in their order, so that the two agree bit for bit (tests/test_kernels.py).
InnerLoop serves them once the kernels load and keeps its readable methods
as the reference. The constants (gains, limits, deflection drag, Gamma_i,
Theta_i) are one array in the layout below (InnerLoop.kernel_constants).
"""
from __future__ import annotations

import math

from ..compiled import kernel
from .design_model import B2C_AT, B2E_AT, B3C_AT, B3E_AT, P1, P2, P3

# --- the constants' layout --------------------------------------------------------
K_V, K_H, K_GAMMA, K_THETA, K_Q, HAS_LIMITS = range(6)
LIMITS = 6                  # Phi_min, Phi_max, dc_min, dc_max, de_min, de_max
HAS_DRAG = LIMITS + 6
DRAG = HAS_DRAG + 1         # design_model.deflection_drag_coefficients (4)
SIZES = (P1, P2, P3)
STARTS = (0, P1, P1 + P2)   # where each estimate starts in a block of the three
N_THETA = P1 + P2 + P3
GAMMA = DRAG + 4            # the diagonal Gamma_1, Gamma_2, Gamma_3
CENTER = GAMMA + N_THETA    # Theta_i's centres, half widths, eps, faces
HALF = CENTER + N_THETA
EPS = HALF + N_THETA        # 3 entries
LOWER = EPS + 3
UPPER = LOWER + N_THETA
N_CONSTANTS = UPPER + N_THETA
# --- evaluate's results: controller.Evaluation's fields ------------------------------
N_SCALARS = 13              # Phi .. Q_cmd
REG1 = N_SCALARS
REG2 = REG1 + P1
REG3 = REG2 + P2
N_RESULTS = REG3 + P3
# Fixed-point passes Phi -> delta -> deflection drag -> Phi when the design model
# has the deflection drag (the term depends on delta, which law (3) computes
# after Phi): until Phi changes by at most DRAG_TOL (relative), at most
# DRAG_PASSES. Chosen: the map contracts by ~0.2 per pass at the seed's
# set-points (d Phi/d delta_e ~ 2 through the drag, d delta_e/d Phi ~ 0.1 through
# the thrust moment), so ~20 passes reach rounding. (InnerLoop's too.)
DRAG_PASSES, DRAG_TOL = 60, 1e-14


@kernel("UniTuple(float64, 2)(float64, float64, float64, float64, float64, float64,"
        " UniTuple(float64, 13), UniTuple(float64, 13), float64, float64)")
def surface_law(phi, q, qv, qvs, a, g_tail, th2, th3, rhs2, rhs3):
    """(delta_c, delta_e): controller.delta_from_parts at
    Phi = phi, with design_model.with_phi's Psi2, Psi3 (a = alpha, qv = q / V,
    qvs = qv sin(alpha), g_tail = -cos(gamma) / V: Psi2's gravity entry)."""
    aa = a * a
    a3, a2, a1 = aa * a, aa, a
    qvsp = qvs * phi
    qp = q * phi
    s2 = 0.0
    psi2 = (qv * a, qv, 0.0, 0.0, qvsp * a3, qvsp * a2, qvsp * a1, qvsp * 1.0,
            qvs * a3, qvs * a2, qvs * a1, qvs * 1.0, g_tail)
    for j in range(13):
        s2 += th2[j] * psi2[j]
    psi3 = (qp * a3, qp * a2, qp * a1, qp * 1.0, q * a3, q * a2, q * a1, q * 1.0,
            q * a * a, q * a, q, 0.0, 0.0)
    s3 = 0.0
    for j in range(13):
        s3 += th3[j] * psi3[j]
    a11, a12 = th2[B2C_AT] * qv, th2[B2E_AT] * qv
    a21, a22 = th3[B3C_AT] * q, th3[B3E_AT] * q
    c2 = rhs2 - s2
    c3 = rhs3 - s3
    det = a11 * a22 - a12 * a21
    return (a22 * c2 - a12 * c3) / det, (a11 * c3 - a21 * c2) / det


@kernel("void(float64, float64, float64, float64, float64, UniTuple(float64, 10),"
        " UniTuple(float64, 12), UniTuple(float64, 13), UniTuple(float64, 13), float64,"
        " boolean, float64, float64, float64, boolean, float64[::1], float64[::1])")
def evaluate(V, h, gamma, theta, Q, ref, th1, th2, th3, q, applied, phi_a, dc_a, de_a,
             regressors, c, out):
    """InnerLoop.evaluate at x = (V, h, gamma, theta, Q), ref = reference.SIGNALS and
    the estimates, q the dynamic pressure at x; applied: the plant's applied
    (phi_a, dc_a, de_a) enter the thrust terms and the regressors. Writes
    controller.Evaluation's fields into out (N_RESULTS; the regressors only with
    `regressors`)."""
    k_V, k_h, k_gamma, k_theta, k_Q = c[K_V], c[K_H], c[K_GAMMA], c[K_THETA], c[K_Q]
    limits = c[HAS_LIMITS] != 0.0
    V_ref, V_ref_dot = ref[0], ref[1]
    # design_model.regressor_parts
    a = theta - gamma
    aa = a * a
    a3, a2, a1 = aa * a, aa, a
    ca, sa = math.cos(a), math.sin(a)
    qc = q * ca
    c3, c2, c1 = qc * a3, qc * a2, qc * a1
    psi1 = (0.0, 0.0, 0.0, 0.0, c3, c2, c1, qc * 1.0, -q * a * a, -q * a, -q,
            -math.sin(gamma))
    b1 = (c3, c2, c1, qc * 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    qv = q / V
    qvs = qv * sa
    g_tail = -math.cos(gamma) / V
    # controller.commands
    vr, vr1, vr2, hr, hr1, hr2, hr3, ar, ar1, ar2 = ref
    iv = 1.0 / vr
    w = vr1 * iv
    g_ref = hr1 * iv
    g_ref1 = (hr2 - hr1 * w) * iv
    g_ref2 = (hr3 - 2.0 * hr2 * w - hr1 * vr2 * iv + 2.0 * hr1 * w * w) * iv
    h_err = h - hr
    g_cmd = g_ref - k_h * h_err * iv
    g_cmd1 = g_ref1 - k_h * (V * math.sin(gamma) - hr1) * iv + k_h * h_err * w * iv
    th_ref = ar + g_ref
    q_ref, q_ref1 = ar1 + g_ref1, ar2 + g_ref2
    q_cmd = -k_theta * (theta - th_ref) + q_ref
    q_cmd1 = -k_theta * (Q - q_ref) + q_ref1
    # law (3): controller.phi_from_regressors, then the surface law
    t_psi1 = 0.0
    for j in range(12):
        t_psi1 += th1[j] * psi1[j]
    t_b1 = 0.0
    for j in range(12):
        t_b1 += th1[j] * b1[j]
    phi_c = (-k_V * (V - V_ref) - t_psi1 + V_ref_dot) / t_b1
    phi = phi_c
    if limits:
        lo, hi = c[LIMITS], c[LIMITS + 1]
        phi = lo if phi_c < lo else hi if phi_c > hi else phi_c
    e_g, e_q = gamma - g_cmd, Q - q_cmd
    rhs2, rhs3 = -k_gamma * e_g + g_cmd1, -k_Q * e_q + q_cmd1
    dc_c, de_c = surface_law(phi_a if applied else phi, q, qv, qvs, a, g_tail, th2, th3,
                                   rhs2, rhs3)
    if c[HAS_DRAG] != 0.0:   # Phi with the deflection drag of the delta it gives
        for _ in range(DRAG_PASSES):
            d1 = -q * ((c[DRAG] * dc_c + c[DRAG + 1]) * dc_c
                       + (c[DRAG + 2] * de_c + c[DRAG + 3]) * de_c)
            previous = phi_c
            phi_c = (-k_V * (V - V_ref) - t_psi1 + (V_ref_dot - d1)) / t_b1
            phi = phi_c
            if limits:
                lo, hi = c[LIMITS], c[LIMITS + 1]
                phi = lo if phi_c < lo else hi if phi_c > hi else phi_c
            dc_c, de_c = surface_law(phi_a if applied else phi, q, qv, qvs, a, g_tail,
                                           th2, th3, rhs2, rhs3)
            scale = abs(phi_c)
            if not scale > 1.0:
                scale = 1.0
            if abs(phi_c - previous) <= DRAG_TOL * scale:
                break
    dc, de = dc_c, de_c
    if limits:
        lo, hi = c[LIMITS + 2], c[LIMITS + 3]
        dc = lo if dc_c < lo else hi if dc_c > hi else dc_c
        lo, hi = c[LIMITS + 4], c[LIMITS + 5]
        de = lo if de_c < lo else hi if de_c > hi else de_c
    out[0], out[1], out[2], out[3], out[4], out[5] = phi, dc, de, phi_c, dc_c, de_c
    out[6], out[7], out[8], out[9], out[10] = V - V_ref, h - hr, e_g, theta - th_ref, e_q
    out[11], out[12] = g_cmd, q_cmd
    if not regressors:
        return
    pa, da_c, da_e = (phi_a, dc_a, de_a) if applied else (phi, dc, de)
    for j in range(12):
        out[REG1 + j] = psi1[j] + b1[j] * pa
    # Psi2, Psi3 at the law's (or applied) Phi, plus B2 delta, B3 delta
    # (controller._surface_regressor_at)
    p = phi_a if applied else phi
    qvsp = qvs * p
    qp = q * p
    r2 = out[REG2:REG3]
    r2[0], r2[1], r2[2], r2[3] = qv * a, qv, 0.0, 0.0
    r2[4], r2[5], r2[6], r2[7] = qvsp * a3, qvsp * a2, qvsp * a1, qvsp * 1.0
    r2[8], r2[9], r2[10], r2[11], r2[12] = qvs * a3, qvs * a2, qvs * a1, qvs * 1.0, g_tail
    r2[B2C_AT] += qv * da_c
    r2[B2E_AT] += qv * da_e
    r3 = out[REG3:N_RESULTS]
    r3[0], r3[1], r3[2], r3[3] = qp * a3, qp * a2, qp * a1, qp * 1.0
    r3[4], r3[5], r3[6], r3[7] = q * a3, q * a2, q * a1, q * 1.0
    r3[8], r3[9], r3[10], r3[11], r3[12] = q * a * a, q * a, q, 0.0, 0.0
    r3[B3C_AT] += q * da_c
    r3[B3E_AT] += q * da_e


@kernel("void(UniTuple(float64, 12), UniTuple(float64, 13), UniTuple(float64, 13),"
        " UniTuple(float64, 12), UniTuple(float64, 13), UniTuple(float64, 13), float64,"
        " float64, float64, float64, UniTuple(float64, 12), UniTuple(float64, 13), boolean,"
        " boolean, float64[::1], float64[::1])")
def advance(th1, th2, th3, reg1, reg2, reg3, e1, e2, e3, dt, v1, v2, has_v1, has_v2, c, out):
    """InnerLoop.advance: the update laws (4) (controller.adaptation_rate, its
    projection included), a forward-Euler step dt, clipped into Theta_i; the new
    estimates into out (N_THETA: theta1, theta2, theta3). has_v1, has_v2: the
    tuning inputs are added (False: None in InnerLoop.rates)."""
    for i in range(3):
        n, at = SIZES[i], STARTS[i]
        eps = c[EPS + i]
        for j in range(n):
            k = at + j
            if i == 0:
                th, r, e, v, with_v = th1[j], reg1[j], e1, v1[j], has_v1
            elif i == 1:
                th, r, e, v, with_v = th2[j], reg2[j], e2, v2[j], has_v2
            else:
                th, r, e, v, with_v = th3[j], reg3[j], e3, 0.0, False
            y = c[GAMMA + k] * r * e + v if with_v else c[GAMMA + k] * r * e
            d = th - c[CENTER + k]
            half = c[HALF + k]
            if y * d > 0.0:
                f = ((1.0 + eps) * d * d - half * half) / (eps * half * half)
                if f > 0.0:
                    y = y * (1.0 - f)
            t = th + dt * y
            lo, hi = c[LOWER + k], c[UPPER + k]
            out[k] = lo if t < lo else hi if t > hi else t
