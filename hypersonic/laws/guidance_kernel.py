"""The guidance's kappa root and its whole step as compiled kernels (hypersonic.compiled).

`kappa_root` is the safeguarded Newton iteration of guidance.kappa_backward_euler
(whose docstring says what it solves), on floats only: Phi's value phi_n and
slope d in kappa, Phi_ch, and the law's constants. Its Python source runs
where numba does not, with the same results bit for bit (tests/test_kernels.py).
An empty barrier domain returns NaN; the caller names the error. `advance`,
below, is AdaptiveGuidance.advance after the reference's step (its docstring).
"""
from __future__ import annotations

import math

import numpy as np

from ..compiled import kernel
from ..params import V1_SCALE_HALVINGS


@kernel("float64(float64, float64, float64, float64, float64, float64, float64, float64,"
        " float64, float64, int64)")
def kappa_root(kappa_n, h, rho, d, ch, phi_n, eps1, kappa_star, phi_0, tol, max_iter):
    """k solving k = kappa_n + h kappa_dot(k), Phi(k) = phi_n + d (k - kappa_n)."""
    # F divided by h eps1, so that h = inf (inv_he = 0) is the slow manifold itself
    inv_he = 1.0 / (h * eps1)
    if rho <= 0.0 or abs(d) < 1e-300:
        return (kappa_n * inv_he + kappa_star) / (inv_he + 1.0)
    # bracket in k where Phi(k) is inside
    k_a = kappa_n + (phi_0 - phi_n) / d
    k_b = kappa_n + (ch - phi_n) / d
    lo, hi = (k_a, k_b) if k_a < k_b else (k_b, k_a)
    if not hi > lo:
        return float("nan")

    def F(k):
        phi = phi_n + d * (k - kappa_n)
        r_lo, r_hi = 1.0 / (phi - phi_0), 1.0 / (ch - phi)
        return ((k - kappa_n) * inv_he + k - kappa_star + rho * (r_hi - r_lo) * d,
                inv_he + 1.0 + rho * d * d * (r_lo * r_lo + r_hi * r_hi))

    k = min(max(kappa_n, lo), hi)
    if not lo < k < hi:
        k = 0.5 * (lo + hi)
    for _ in range(max_iter):
        f, df = F(k)
        if f > 0.0:
            hi = k
        else:
            lo = k
        k_new = k - f / df
        if not lo < k_new < hi:
            k_new = 0.5 * (lo + hi)
        if abs(k_new - k) <= tol * max(1.0, abs(k)) or hi - lo <= tol * max(1.0, abs(k)):
            return k_new
        k = k_new
    return k


# --- one step of AdaptiveGuidance.advance after the reference's step ------------------
# The constants the step takes as one array (AdaptiveGuidance.load_kernels packs it):
# scalars, then the diagonal Gamma_1, Gamma_2 and Theta_1's centre, half width and faces.
K_V, VINF, B0, PHI0, EPS1, EPS2, KAPPA_STAR, KAPPA_MAX, SIGMA1, SIGMA2, FRACTION, BOX_EPS, \
    HAS_DRAG = range(13)
DRAG = 13                     # 4 entries: the deflection-drag coefficients (HAS_DRAG = 1)
GAMMA1 = DRAG + 4             # 12 entries (THETA1)
GAMMA2 = GAMMA1 + 12          # 13 entries (THETA2)
CENTER1 = GAMMA2 + 13
HALF1 = CENTER1 + 12
LOWER1 = HALF1 + 12
UPPER1 = LOWER1 + 12
N_CONSTANTS = UPPER1 + 12
# The results the step writes: the new kappa and rho, then guidance.Evaluation's fields.
KAPPA, RHO, PHI, PHI_CH, BARRIER, COST, KAPPA_DOT, RHO_DOT, L0, L_KAPPA, INSIDE, \
    V1_SCALE = range(12)
V1 = 12
V2 = V1 + 12
L1 = V2 + 13
L2 = L1 + 12
N_RESULTS = L2 + 13
# What a step that cannot be taken returns (the readable path then names the error)
OK, NOT_POSITIVE_DENOMINATOR, EMPTY_DOMAIN = 0, 1, 2
# Floor of ln(rho_new / rho) per step (chosen): next to a barrier l_0 + l^T theta
# grows like 1 / distance and the exponential step of the rho law can underflow
# to rho = 0, an equilibrium the law never leaves (and without rho > 0 kappa's
# backward-Euler step no longer keeps Phi inside). exp(-700) = 1e-304 keeps rho
# positive and normal; the law then regrows it as soon as its rate turns positive.
RHO_LOG_STEP_MIN = -700.0


@kernel("int64(float64, float64, float64, float64, float64, UniTuple(float64, 12),"
        " UniTuple(float64, 13), float64, float64, float64, float64, float64, float64,"
        " float64, float64, float64, float64, float64, float64, float64, float64[::1],"
        " float64[::1])")
def advance(V, h, gamma, theta, Q, th1, th2, dc, de, q, dq_dV, dq_dh, ch, ch_a, ch_q,
            ch_V, V_ref, kappa, rho, dt, c, out):
    """AdaptiveGuidance.advance from the reference's new V_ref on: the held point,
    the rho step, the kappa root and the evaluation at the end, into `out`
    (N_RESULTS). x = (V, h, gamma, theta, Q) at the step's end; q, dq_dV, dq_dh the
    dynamic pressure and its partials there; ch.. Phi_ch and its gradient at
    (alpha, q, V). The operations are guidance.py's, in its order (held_point,
    sensitivity_at, _rho_rate, v1_scale, evaluate): tests/test_kernels.py holds
    the two to each other bit for bit. Returns OK, or why the step cannot be taken."""
    k_V, Vinf, b0, phi_0 = c[K_V], c[VINF], c[B0], c[PHI0]
    eps1, kappa_star, kappa_max = c[EPS1], c[KAPPA_STAR], c[KAPPA_MAX]
    # held_point: the design model's regressors (design_model.regressor_parts)
    a = theta - gamma
    aa = a * a
    a3, a2, a1 = aa * a, aa, a
    ca, sa = math.cos(a), math.sin(a)
    qc = q * ca
    psi1 = np.zeros(12)
    b1 = np.zeros(12)
    psi1[4], psi1[5], psi1[6], psi1[7] = qc * a3, qc * a2, qc * a1, qc * 1.0
    psi1[8], psi1[9], psi1[10], psi1[11] = -q * a * a, -q * a, -q, -math.sin(gamma)
    b1[0], b1[1], b1[2], b1[3] = qc * a3, qc * a2, qc * a1, qc * 1.0
    qv = q / V
    qvs = qv * sa
    # Psi2 + B2 delta at Phi = 0; entries 4..7 are set per Phi (guidance.w2)
    w2 = np.zeros(13)
    w2[0] = qv * a + dc * 0.0 + de * 0.0
    w2[1] = qv + dc * 0.0 + de * 0.0
    w2[2] = 0.0 + dc * qv + de * 0.0
    w2[3] = 0.0 + dc * 0.0 + de * qv
    w2[8] = qvs * a3 + dc * 0.0 + de * 0.0
    w2[9] = qvs * a2 + dc * 0.0 + de * 0.0
    w2[10] = qvs * a1 + dc * 0.0 + de * 0.0
    w2[11] = qvs * 1.0 + dc * 0.0 + de * 0.0
    w2[12] = -math.cos(gamma) / V + dc * 0.0 + de * 0.0
    th_b1 = 0.0
    th_psi1 = 0.0
    for j in range(12):
        th_b1 += th1[j] * b1[j]
    if not th_b1 > 0.0:
        return NOT_POSITIVE_DENOMINATOR
    for j in range(12):
        th_psi1 += th1[j] * psi1[j]
    # guidance._phi_partial_parts
    t = th1
    ctp = ((t[0] * a + t[1]) * a + t[2]) * a + t[3]
    ctp_a = (3.0 * t[0] * a + 2.0 * t[1]) * a + t[2]
    ct = ((t[4] * a + t[5]) * a + t[6]) * a + t[7]
    ct_a = (3.0 * t[4] * a + 2.0 * t[5]) * a + t[6]
    cd = (t[8] * a + t[9]) * a + t[10]
    cd_a = 2.0 * t[8] * a + t[9]
    num_a = q * (ca * ct_a - sa * ct - cd_a)
    num_q = ca * ct - cd
    num_g = -t[11] * math.cos(gamma)
    den = q * ca * ctp
    den_a = q * (ca * ctp_a - sa * ctp)
    den_q = ca * ctp
    d1 = 0.0
    if c[HAS_DRAG] != 0.0:   # design_model.deflection_drag_rate
        d1 = -q * ((c[DRAG] * dc + c[DRAG + 1]) * dc + (c[DRAG + 2] * de + c[DRAG + 3]) * de)
        th_psi1 += d1
        num_q = num_q + d1 / q
    sin_gamma = math.sin(gamma)
    w1 = np.empty(12)
    l1 = np.empty(12)
    l2 = np.empty(13)
    g1 = np.empty(12)
    v1 = np.empty(12)
    rate = np.empty(12)
    th = np.empty(12)

    def law3(kappa):
        """(Phi, V_ref_dot): guidance.phi_at at (V_ref, kappa)."""
        V_ref_dot = kappa * (Vinf - V_ref)
        return (-k_V * (V - V_ref) - th_psi1 + V_ref_dot) / th_b1, V_ref_dot

    def sensitivity(phi, V_ref_dot, kappa):
        """guidance.sensitivity_at: fills w1, w2, l1, l2, g1; returns (b, l0_base,
        l_kappa, dphi_dkappa) (b not finite: outside, the arrays not filled)."""
        inv = 1.0 / den
        p_Vrd = inv
        dphi_dkappa = p_Vrd * (Vinf - V_ref)
        lo, hi = phi - phi_0, ch - phi
        if lo <= 0.0 or hi <= 0.0:
            return math.inf, math.nan, math.nan, dphi_dkappa
        b = b0 - math.log(lo) - math.log(hi)
        if not math.isfinite(b):
            return b, math.nan, math.nan, dphi_dkappa
        for j in range(12):
            w1[j] = psi1[j] + phi * b1[j]
        qvsp = qvs * phi
        w2[4], w2[5], w2[6], w2[7] = qvsp * a3, qvsp * a2, qvsp * a1, qvsp * 1.0
        r_lo, r_hi = 1.0 / (phi - phi_0), 1.0 / (ch - phi)
        b_p, b_c = r_hi - r_lo, -r_hi
        s_alpha = b_p * ((-num_a - phi * den_a) * inv) + b_c * ch_a
        s_q = b_p * ((-num_q - phi * den_q) * inv) + b_c * ch_q
        c1 = s_q * dq_dV + b_p * (-k_V * inv) + b_c * ch_V
        c2 = b_p * (-num_g * inv) - s_alpha
        for j in range(12):
            l1[j] = c1 * w1[j]
        for j in range(13):
            l2[j] = c2 * w2[j]
        l_kappa = -b_p * p_Vrd * (V_ref - Vinf)
        l0_base = (s_alpha * Q + s_q * dq_dh * V * sin_gamma
                   + b_p * (k_V * inv - kappa * p_Vrd) * V_ref_dot)
        if d1 != 0.0:
            l0_base += c1 * d1
        g = -b_p / den
        for j in range(12):
            g1[j] = g * w1[j]
        return b, l0_base, l_kappa, dphi_dkappa

    def fill_rate(lam, V_tilde):
        """rate = controller.adaptation_rate with lam v1 (projection included)."""
        eps = c[BOX_EPS]
        for j in range(12):
            yj = c[GAMMA1 + j] * w1[j] * V_tilde + lam * v1[j]
            d = th1[j] - c[CENTER1 + j]
            r = c[HALF1 + j]
            if yj * d > 0.0:
                f = ((1.0 + eps) * d * d - r * r) / (eps * r * r)
                if f > 0.0:
                    yj = yj * (1.0 - f)
            rate[j] = yj

    def keeps(lo, hi, num0):
        """v1_scale's ok(rate): law (3) after the controller's clipped Euler step."""
        for j in range(12):
            tj = th1[j] + dt * rate[j]
            lj, uj = c[LOWER1 + j], c[UPPER1 + j]
            th[j] = lj if tj < lj else uj if tj > uj else tj
        den_ = 0.0
        for j in range(12):
            den_ += th[j] * b1[j]
        num_ = 0.0
        for j in range(12):
            num_ += th[j] * psi1[j]
        if not den_ > 0.0:
            return False
        value = (num0 - num_) / den_
        return lo <= value <= hi

    def rho_law(kappa, rho, phi, b, l0_base):
        """guidance._rho_rate inside the domain: fills v1 (scaled), rate; returns
        (lambda, l0, rho_dot)."""
        r = rho / c[SIGMA1]
        for j in range(12):
            v1[j] = c[GAMMA1 + j] * l1[j] * r
        V_tilde = V - V_ref
        fill_rate(1.0, V_tilde)
        frac, lam = c[FRACTION], 1.0
        if dt > 0.0 and frac > 0.0:   # guidance.v1_scale
            keep = 1.0 - frac
            lo, hi = phi_0 + keep * (phi - phi_0), ch - keep * (ch - phi)
            num0 = -k_V * V_tilde + kappa * (Vinf - V_ref) - d1
            if not keeps(lo, hi, num0):
                fill_rate(0.0, V_tilde)   # controller.largest_share
                if not keeps(lo, hi, num0):
                    lam = 0.0
                else:
                    lo_s, hi_s = 0.0, 1.0
                    for _ in range(V1_SCALE_HALVINGS):
                        m = 0.5 * (lo_s + hi_s)
                        fill_rate(m, V_tilde)
                        if keeps(lo, hi, num0):
                            lo_s = m
                        else:
                            hi_s = m
                    lam = lo_s
                if lam < 1.0:
                    for j in range(12):
                        v1[j] = lam * v1[j]
                fill_rate(1.0, V_tilde)
        s = 0.0
        for j in range(12):
            s += g1[j] * rate[j]
        l0 = l0_base + s
        s1 = 0.0
        for j in range(12):
            s1 += l1[j] * th1[j]
        s2 = 0.0
        for j in range(13):
            s2 += l2[j] * th2[j]
        beta = l0 + s1 + s2
        return lam, l0, -rho * (c[EPS2] * rho + beta) / (rho * rho + b)

    # 2. rho by its exponential Euler step at (new V_ref, old kappa)
    phi, V_ref_dot = law3(kappa)
    b, l0_base, l_kappa, dphi_dkappa = sensitivity(phi, V_ref_dot, kappa)
    if math.isfinite(b):
        rho_dot = rho_law(kappa, rho, phi, b, l0_base)[2]
        e = dt * rho_dot / rho
        if RHO_LOG_STEP_MIN > e:
            e = RHO_LOG_STEP_MIN
        rho = rho * math.exp(e)
    # 3. kappa by backward Euler (guidance.kappa_backward_euler)
    k = kappa_root(kappa, dt, rho, dphi_dkappa, ch, phi, eps1, kappa_star, phi_0, 1e-13, 100)
    if k != k and rho > 0.0 and abs(dphi_dkappa) >= 1e-300:
        return EMPTY_DOMAIN
    kappa = -kappa_max if k < -kappa_max else kappa_max if k > kappa_max else k
    # the evaluation at the end state (AdaptiveGuidance.evaluate)
    phi, V_ref_dot = law3(kappa)
    b, l0_base, l_kappa, dphi_dkappa = sensitivity(phi, V_ref_dot, kappa)
    out[KAPPA], out[RHO], out[PHI], out[PHI_CH] = kappa, rho, phi, ch
    if not math.isfinite(b):
        out[BARRIER] = out[COST] = math.inf
        out[KAPPA_DOT] = -eps1 * (kappa - kappa_star + rho * 0.0)
        out[RHO_DOT], out[L0], out[L_KAPPA], out[INSIDE], out[V1_SCALE] = \
            0.0, math.nan, math.nan, 0.0, 1.0
        for j in range(12):
            out[V1 + j] = 0.0
            out[L1 + j] = math.nan
        for j in range(13):
            out[V2 + j] = 0.0
            out[L2 + j] = math.nan
        return OK
    lam, l0, rho_dot = rho_law(kappa, rho, phi, b, l0_base)
    r2 = rho / c[SIGMA2]
    dk = kappa - kappa_star
    out[BARRIER] = b
    out[COST] = 0.5 * dk * dk + rho * b + rho * rho * rho / 3.0
    out[KAPPA_DOT] = -eps1 * (kappa - kappa_star + rho * l_kappa)
    out[RHO_DOT], out[L0], out[L_KAPPA], out[INSIDE], out[V1_SCALE] = \
        rho_dot, l0, l_kappa, 1.0, lam
    for j in range(12):
        out[V1 + j] = v1[j]
        out[L1 + j] = l1[j]
    for j in range(13):
        out[V2 + j] = c[GAMMA2 + j] * l2[j] * r2
        out[L2 + j] = l2[j]
    return OK
