"""Adaptive guidance for the velocity loop: the seed's Section IV, eqs. (6)-(11).

The prefilter (6) with a variable bandwidth kappa,

    V_ref_dot = kappa (V_inf - V_ref),        V_ref(0) = V0_star,

is tuned on line so that the controller's fuel command Phi (eq. 3, first line)
stays inside the state-dependent constraint Phi_0 < Phi < Phi_ch(alpha, qbar, V).
With the logarithmic barrier and the cost of the seed,

    b = b_0 - ln(Phi - Phi_0) - ln(Phi_ch - Phi),
    J = (kappa - kappa_star)^2 / 2 + rho b + rho^3 / 3,

the barrier's rate along the closed loop of the design model (2) splits as (8)

    b_dot = l_0 + l_1^T theta_1 + l_2^T theta_2 + l_kappa kappa_dot,

and the update laws (10) and the tuning inputs (11) are, with certainty
equivalence (theta_hat in place of the unknown theta, reading-the-paper.md 2):

    kappa_dot = -eps_1 [kappa - kappa_star + rho l_kappa]
    rho_dot   = -rho [eps_2 rho + l_0 + l_1^T theta1_hat + l_2^T theta2_hat] / (rho^2 + b)
    v_1 = Gamma_1 l_1 rho,   v_2 = Gamma_2 l_2 rho.

The rho law is derived, not transcribed: the seed prints "- l_0" without the
factor rho in (9)-(10), but its own (7) gives J_dot = ... + rho b_dot, and only
with rho multiplying l_0 is rho = 0 an equilibrium of (10), as the proof of
Proposition 4.1 states. The derivation of every l is in docs/guidance.md; each
partial derivative is checked against finite differences in tests/test_guidance.py.

The l's are functions of the measured state x = (V, h, gamma, theta, Q), the
estimates, the surface deflections delta (they drive gamma_dot), and the guidance
states (V_ref, kappa, rho); l_0 also depends on v_1 through theta1_hat_dot. The
dependence is not circular: l_1 does not involve v_1, so l_1 is computed first,
then v_1 = Gamma_1 l_1 rho, then theta1_hat_dot from the update law (4) with that
v_1 (the controller's own function, projection included), then l_0.

Integration (GuidanceState.advance): the kappa law is very stiff. Phi is affine
in kappa (through V_ref_dot), so d(rho l_kappa)/d kappa = rho c^2 b_PhiPhi with
c = (V_ref - V_inf) / (theta1_hat^T B1): large at the start of the seed's climb,
a time constant far below a communication step (docs/guidance.md, section 4).
kappa is therefore advanced by backward Euler, solved exactly (safeguarded
Newton) on the affine Phi(kappa): the function is monotone and diverges at both
ends of the barrier's domain, so the new kappa always puts Phi strictly inside
(Phi_0, Phi_ch) at the held state. V_ref then moves by the exact solution of (6)
for that kappa, and rho by an exponential (positivity-preserving) Euler step of
its law.

Plain floats and tuples: this runs on every communication step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import compiled
from ..vehicle.atmosphere import altitude, dqbar_dh, dqbar_dV, qbar as dynamic_pressure
from . import guidance_kernel
from .controller import DEFAULT_GAMMA_SCALES, adaptation_rate, fraction_bounds, largest_share
from .design_model import deflection_drag_rate, dot, regressor_parts, regressors, with_phi
from ..params import DEG, PHI_0, PHI_1, V1_BOUNDARY_FRACTION, V1_SCALE_HALVINGS
from .sampling import predict_measured
from ..scenario import SEED
from ..vehicle.spline import functions as spline_functions, phi_ch_with_gradient

# b_0 (chosen): the seed asks only for b_0 > 0 with b >= b0_bar > 0 on the domain.
# -ln(Phi - Phi_0) - ln(Phi_ch - Phi) >= 2 ln(2 / (Phi_ch - Phi_0)), and the spline's
# Phi_ch stays below Phi_1 = 1.5 over Table I (tested), so b >= b_0 + 0.643 for
# any b_0 >= 0. b_0 enters only b itself, i.e. J and the denominator rho^2 + b of
# the rho law (b_dot does not depend on it); a small b_0 keeps the final decay of
# rho, rho_dot = -eps_2 rho^2 / (rho^2 + b), as fast as the seed's form allows.
B0 = 0.1


# sigma_1, sigma_2 (chosen): weights of the velocity-loop and flight-path-loop terms
# of the inner loop's Lyapunov function W relative to the cost J in the seed's
# W + J. Proposition 3.1 gives W without numbers; with W = sum_i sigma_i (e_i^2 / 2 +
# theta_i_tilde^T Gamma_i^-1 theta_i_tilde / 2) + ..., the update laws (4) are
# unchanged and the cross terms rho l_i^T theta_i_tilde of (9) cancel with
#     v_i = Gamma_i l_i rho / sigma_i.
# Eq. (11) as printed is sigma_i = 1: unit weights, which mix ft/s and rad (in
# degrees the gamma-loop weight would be 57.3^2 larger). With the controller's
# Gamma_i = g_i diag(theta_i_nominal^2), sigma_i = g_i / g_1 makes W weigh equal
# relative parameter errors equally in both loops, and keeps (11) literally for
# v_1 (sigma_1 = 1): v_i = g_1 diag(theta_i_nominal^2) l_i rho. Why it matters:
# l_2 = c_2 w_2 is along the flight-path regressor, so v_2 acts as an added error
# c_2 rho / sigma_2 in that loop; with sigma_2 = 1 it pins theta2_hat on the
# boundary of Theta_2 and flips it across when c_2 changes sign at the end of the
# seed's climb, which then chokes. Every weight from 1 to 1e12: docs/v2.md
# (python -m studies.v2_study), the mechanism: docs/guidance.md, section 3b.
SIGMA2 = DEFAULT_GAMMA_SCALES[1] / DEFAULT_GAMMA_SCALES[0]

# |kappa| <= kappa_max = KAPPA_MAX_FACTOR kappa_star (chosen safeguard, not in the
# seed). The prefilter's only lever on Phi is V_ref_dot = kappa (V_inf - V_ref):
# once V_ref has reached V_inf it is gone, and if the vehicle then overshoots
# V_inf (so that law (3) asks Phi below trim) the barrier at Phi_0 can only be
# held by kappa growing without bound (docs/guidance.md, section 4).
# The bound keeps the reference finite and its integration cost bounded; when it
# binds, Phi may leave (Phi_0, Phi_ch), which the guidance reports (inside =
# false) and the controller's static saturation then limits. It does not bind on
# the seed's climbs (docs/guidance.md, section 4).
KAPPA_MAX_FACTOR = 10.0


# v1's step within a fraction of the distance to the barrier (chosen, not in the
# seed; docs/guidance.md, section 6b). l_1 = c_1 w_1 and Phi_theta1 = -w_1 / den, so
# the tuning input moves law (3) directly, through theta1_hat, at the rate
#     Phi_theta1^T v_1 = -(w_1^T Gamma_1 w_1) c_1 rho / (sigma_1 den),
# and near either bound c_1 is dominated by b_Phi Phi_V = -k_V b_Phi / den: the direct
# rate points towards the nearer bound and grows like 1 / distance. In continuous
# time the rho law's l_0 (which contains it) collapses rho first; over a sampled
# step it cannot (a climb of the campaigns crossed Phi_0 this way once V_ref had
# reached V_inf and kappa had no lever left: the mechanism, docs/guidance.md,
# 6b). So the guidance scales v_1 by the largest lambda in [0, 1] for which law
# (3) at the controller's estimate after
# the step (theta1_hat + dt theta1_hat_dot, clipped into Theta_1, as the
# controller steps it) keeps at least (1 - V1_BOUNDARY_FRACTION) of the present
# distance to each bound: the fraction-to-the-boundary rule of interior-point
# methods (Waechter & Biegler, Math. Program. 106, 2006, eq. 15). lambda = 1 (the
# seed's v_1) whenever the step keeps Phi there, and lambda -> 1 as dt -> 0 at
# any interior point: the continuous-time laws and the proof are unchanged. The
# fraction is hypersonic.params.V1_BOUNDARY_FRACTION; the controller applies the
# same rule to the step it actually takes (hypersonic.components.controller).


# Floor of ln(rho_new / rho) per step (chosen): guidance_kernel.RHO_LOG_STEP_MIN,
# where the reason is written (the compiled step reads it there).
RHO_LOG_STEP_MIN = guidance_kernel.RHO_LOG_STEP_MIN


def b0_bar(b0: float = B0, phi_max: float = PHI_1, phi_0: float = PHI_0) -> float:
    """Lower bound of b over Phi_0 < Phi < Phi_ch <= phi_max."""
    return b0 + 2.0 * math.log(2.0 / (phi_max - phi_0))


@dataclass(frozen=True)
class GuidanceParams:
    """Parameters of the adaptive guidance. Defaults: the seed's Section V."""

    eps1: float = SEED.eps1              # the seed's Sec. V (hypersonic.scenario)
    eps2: float = SEED.eps2
    kappa0: float = SEED.kappa0
    rho0: float = SEED.rho0
    kappa_star: float = SEED.kappa_star  # [1/s]
    V0_star: float = SEED.V0             # [ft/s]
    Vinf_star: float = SEED.V_inf        # [ft/s]
    qbar_star: float = SEED.qbar         # [psf]
    alpha_star: float = SEED.alpha       # [rad]
    b0: float = B0               # chosen, see B0
    phi_0: float = PHI_0         # seed Table I
    sigma1: float = 1.0          # chosen, see SIGMA2
    sigma2: float | None = None  # chosen, see SIGMA2 (None: SIGMA2)
    kappa_max: float | None = None  # chosen, see KAPPA_MAX_FACTOR (None: factor * kappa_star)
    settle_kappa0: bool = True   # chosen, see AdaptiveGuidance.start
    engine: str = "seed"         # the choking spline's engine variant (params.ENGINES)
    v1_fraction: float = V1_BOUNDARY_FRACTION  # chosen, see V1_BOUNDARY_FRACTION (0: off)

    def __post_init__(self):
        for name in ("eps1", "eps2", "rho0", "kappa_star", "V0_star", "Vinf_star",
                     "qbar_star", "b0"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"guidance parameter {name} = {getattr(self, name)} must be > 0")
        if self.sigma2 is None:
            object.__setattr__(self, "sigma2", SIGMA2)
        if self.kappa_max is None:
            object.__setattr__(self, "kappa_max", KAPPA_MAX_FACTOR * self.kappa_star)
        if not self.kappa_max >= self.kappa_star:
            raise ValueError(f"kappa_max = {self.kappa_max} must be >= kappa_star = {self.kappa_star}")
        for name in ("sigma1", "sigma2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"guidance parameter {name} = {getattr(self, name)} must be > 0")
        if not 0.0 <= self.v1_fraction <= 1.0:
            raise ValueError(f"guidance parameter v1_fraction = {self.v1_fraction} must be "
                             f"in [0, 1]")
        if not self.kappa0 >= 0.0:
            raise ValueError(f"guidance parameter kappa0 = {self.kappa0} must be >= 0")


# --- barrier and cost ---------------------------------------------------------------
def barrier(phi: float, phi_ch_: float, b0: float = B0, phi_0: float = PHI_0) -> float:
    """b(Phi, Phi_ch) = b_0 - ln(Phi - Phi_0) - ln(Phi_ch - Phi); inf outside the domain."""
    lo, hi = phi - phi_0, phi_ch_ - phi
    if lo <= 0.0 or hi <= 0.0:
        return math.inf
    return b0 - math.log(lo) - math.log(hi)


def barrier_gradient(phi: float, phi_ch_: float, phi_0: float = PHI_0) -> tuple[float, float, float]:
    """(db/dPhi, db/dPhi_ch, d2b/dPhi2) inside the domain."""
    r_lo, r_hi = 1.0 / (phi - phi_0), 1.0 / (phi_ch_ - phi)
    return r_hi - r_lo, -r_hi, r_lo * r_lo + r_hi * r_hi


def cost(kappa: float, rho: float, b: float, kappa_star: float) -> float:
    """J(kappa, rho, Phi, Phi_ch) = (kappa - kappa*)^2 / 2 + rho b + rho^3 / 3."""
    dk = kappa - kappa_star
    return 0.5 * dk * dk + rho * b + rho * rho * rho / 3.0


# --- partial derivatives of the controller's Phi (eq. 3) ------------------------------
def phi_partials(theta1_hat, alpha: float, gamma: float, qbar: float, phi: float, k_V: float):
    """Partials of Phi = [-k_V (V - V_ref) - th^T Psi1 + V_ref_dot] / (th^T B1) at value phi.

    Independent variables (alpha, gamma, qbar, V, V_ref, V_ref_dot): Psi1 and B1
    depend on alpha, qbar and (gravity) gamma only. Returns
    (dPhi/dalpha, dPhi/dgamma, dPhi/dqbar, dPhi/dV, dPhi/dV_ref, dPhi/dV_ref_dot, den)
    with den = th^T B1; dPhi/dtheta1_hat = -(Psi1 + B1 Phi) / den (a vector).
    The theta1 layout is design_model.THETA1 (S/m times CT_Phi_a3..0, CT_a3..0,
    CD_a2, CD_a, CD_0; then g).
    """
    num_a, num_q, num_g, den, den_a, den_q = _phi_partial_parts(theta1_hat, alpha, gamma, qbar)
    inv = 1.0 / den
    return ((-num_a - phi * den_a) * inv, -num_g * inv, (-num_q - phi * den_q) * inv,
            -k_V * inv, k_V * inv, inv, den)


def _phi_partial_parts(theta1_hat, alpha: float, gamma: float, qbar: float):
    """The pieces of phi_partials that do not depend on phi:
    (d th^T Psi1 / dalpha, / dqbar, / dgamma, th^T B1, d th^T B1 / dalpha, / dqbar)."""
    t = theta1_hat
    a = alpha
    ca, sa = math.cos(a), math.sin(a)
    ctp = ((t[0] * a + t[1]) * a + t[2]) * a + t[3]
    ctp_a = (3.0 * t[0] * a + 2.0 * t[1]) * a + t[2]
    ct = ((t[4] * a + t[5]) * a + t[6]) * a + t[7]
    ct_a = (3.0 * t[4] * a + 2.0 * t[5]) * a + t[6]
    cd = (t[8] * a + t[9]) * a + t[10]
    cd_a = 2.0 * t[8] * a + t[9]
    return (qbar * (ca * ct_a - sa * ct - cd_a),             # d(th^T Psi1)/dalpha
            ca * ct - cd,                                    # d(th^T Psi1)/dqbar
            -t[11] * math.cos(gamma),                        # d(th^T Psi1)/dgamma
            qbar * ca * ctp,                                 # th^T B1
            qbar * (ca * ctp_a - sa * ctp),
            ca * ctp)


# --- the split (8) of b_dot -----------------------------------------------------------
class Sensitivity(NamedTuple):
    """The pieces of b_dot = l_0 + l_1^T theta_1 + l_2^T theta_2 + l_kappa kappa_dot.

    l0_base + g_theta1^T theta1_hat_dot = l_0 (see l0()).
    """

    phi: float
    phi_ch: float
    b: float
    b_phi: float
    b_ch: float
    b_phiphi: float
    l0_base: float
    g_theta1: tuple
    l1: tuple
    l2: tuple
    l_kappa: float
    dphi_dkappa: float      # d Phi / d kappa at the held state (Phi is affine in kappa)
    w1: tuple               # Psi1 + B1 Phi: V_dot = theta1^T w1
    w2: tuple               # Psi2 + B2 delta: gamma_dot = theta2^T w2

    @property
    def inside(self) -> bool:
        return math.isfinite(self.b)

    def l0(self, theta1_hat_dot) -> float:
        return self.l0_base + dot(self.g_theta1, theta1_hat_dot)


class HeldPoint(NamedTuple):
    """What the split (8) needs from the inputs held over a step, computed once:
    x = (V, h, gamma, theta, Q), theta1_hat and delta enter only through these."""
    V: float
    gamma: float
    Q: float
    psi1: tuple             # Psi1(x), B1(x) of the design model
    b1: tuple
    th_psi1: float          # theta1_hat^T Psi1, theta1_hat^T B1 (as law 3 forms them)
    th_b1: float
    w2_parts: tuple         # (Psi2(x, 0) + B2 delta, (qvs, alpha^3, alpha^2, alpha)): see w2()
    ch: float               # Phi_ch and its gradient (alpha, qbar, V)
    ch_a: float
    ch_q: float
    ch_V: float
    dq_dV: float            # d qbar / dV, d qbar / dh, sin(gamma)
    dq_dh: float
    sin_gamma: float
    parts: tuple            # _phi_partial_parts
    d1: float = 0.0         # the design model's deflection-drag part of V_dot (held_point)


def held_point(x, theta1_hat, delta, ch_fn=phi_ch_with_gradient, drag=None) -> HeldPoint:
    """HeldPoint at state x, estimate theta1_hat and deflections delta = (delta_c, delta_e)
    (ch_fn: the engine's Phi_ch with its gradient, hypersonic.vehicle.spline.functions; drag:
    the design model's deflection-drag coefficients, InnerLoop.drag, or None: the known
    term deflection_drag_rate at the held delta joins theta1_hat^T Psi1, and its
    qbar-derivative d(th^T Psi1)/dqbar; delta is held, as for gamma_dot)."""
    V, h, gamma, theta, Q = x[0], x[1], x[2], x[3], x[4]
    alpha = theta - gamma
    parts = regressor_parts(x)
    psi1, b1, psi2, b2c, b2e, _, _, _ = with_phi(parts, 0.0)
    q = parts[9]
    dc, de = delta[0], delta[1]
    w2_0 = tuple([p + dc * c + de * e for p, c, e in zip(psi2, b2c, b2e)])
    # Psi2(x, Phi) is affine in Phi: entries 4..7 are qvs Phi alpha^(3..0)
    # (design_model.with_phi); its factors are the parts' last four
    ch, ch_a, ch_q, ch_V = ch_fn(alpha, q, V)
    th_b1 = dot(theta1_hat, b1)
    if not th_b1 > 0.0:   # Theta1 keeps it positive: an estimate from outside it
        raise ValueError(f"theta1_hat^T B1 = {th_b1} must be positive (theta1_hat outside "
                         f"Theta1?)")
    th_psi1 = dot(theta1_hat, psi1)
    pp = _phi_partial_parts(theta1_hat, alpha, gamma, q)
    if drag is not None:
        d1 = deflection_drag_rate(q, delta, drag)
        th_psi1 += d1
        pp = (pp[0], pp[1] + d1 / q) + pp[2:]
    return HeldPoint(V, gamma, Q, psi1, b1, th_psi1, th_b1,
                     (w2_0, parts[10:]), ch, ch_a, ch_q, ch_V, dqbar_dV(h, V), dqbar_dh(h, V),
                     math.sin(gamma), pp, 0.0 if drag is None else d1)


def w2(pt: HeldPoint, phi: float) -> tuple:
    """Psi2(x, Phi) + B2 delta at Phi = phi (the regressor of gamma_dot)."""
    w, (qvs, a3, a2, a1) = pt.w2_parts
    qvsp = qvs * phi   # the same products as design_model.with_phi
    return w[:4] + (qvsp * a3, qvsp * a2, qvsp * a1, qvsp * 1.0) + w[8:]


def phi_at(pt: HeldPoint, V_ref: float, V_ref_dot: float, k_V: float) -> float:
    """The controller's law (3), first line, at the held point (same operations as
    controller.phi_from_regressors, so the same value to the last bit)."""
    return (-k_V * (pt.V - V_ref) - pt.th_psi1 + V_ref_dot) / pt.th_b1


def sensitivities(x, theta1_hat, delta, phi: float, V_ref: float, V_ref_dot: float,
                  kappa: float, Vinf: float, k_V: float, b0: float = B0,
                  phi_0: float = PHI_0) -> Sensitivity:
    """l_1, l_2, l_kappa and l_0 without its theta1_hat_dot term, at Phi = phi.

    x = (V, h, gamma, theta, Q, ...); delta = (delta_c, delta_e); phi is the value
    of the controller's law (3) at (theta1_hat, x, V_ref, V_ref_dot). Derivation
    (docs/guidance.md), with Phi = Phi(alpha, gamma, qbar, V, V_ref, V_ref_dot,
    theta1_hat), Phi_ch = Phi_ch(alpha, qbar, V), subscripts for partials:
      alpha_dot = Q - gamma_dot,  gamma_dot = theta2^T w2,  V_dot = theta1^T w1,
      qbar_dot = qbar_h V sin(gamma) + qbar_V V_dot,
      d/dt V_ref_dot = -kappa_dot (V_ref - Vinf) - kappa V_ref_dot, so
      l_1 = [(b_Phi Phi_q + b_ch Ch_q) qbar_V + b_Phi Phi_V + b_ch Ch_V] w1
      l_2 = [b_Phi Phi_gamma - (b_Phi Phi_alpha + b_ch Ch_alpha)] w2
      l_kappa = -b_Phi Phi_Vrefdot (V_ref - Vinf)
      l_0 = (b_Phi Phi_alpha + b_ch Ch_alpha) Q + (b_Phi Phi_q + b_ch Ch_q) qbar_h V sin(gamma)
            + b_Phi (Phi_Vref - kappa Phi_Vrefdot) V_ref_dot + b_Phi Phi_theta1^T theta1_hat_dot.
    """
    return sensitivity_at(held_point(x, theta1_hat, delta), phi, V_ref, V_ref_dot, kappa,
                          Vinf, k_V, b0, phi_0)


def sensitivity_at(pt: HeldPoint, phi: float, V_ref: float, V_ref_dot: float, kappa: float,
                   Vinf: float, k_V: float, b0: float = B0, phi_0: float = PHI_0) -> Sensitivity:
    """sensitivities() at a precomputed HeldPoint."""
    num_a, num_q, num_g, den, den_a, den_q = pt.parts
    inv = 1.0 / den
    p_Vrd = inv
    w1 = tuple([p + phi * b for p, b in zip(pt.psi1, pt.b1)])
    w2_ = w2(pt, phi)
    ch = pt.ch
    dphi_dkappa = p_Vrd * (Vinf - V_ref)
    b = barrier(phi, ch, b0, phi_0)
    if not math.isfinite(b):
        nan = math.nan
        z1, z2 = (nan,) * len(w1), (nan,) * len(w2_)
        return Sensitivity(phi, ch, b, nan, nan, nan, nan, z1, z1, z2, nan, dphi_dkappa, w1, w2_)
    b_p, b_c, b_pp = barrier_gradient(phi, ch, phi_0)
    s_alpha = b_p * ((-num_a - phi * den_a) * inv) + b_c * pt.ch_a
    s_q = b_p * ((-num_q - phi * den_q) * inv) + b_c * pt.ch_q
    c1 = s_q * pt.dq_dV + b_p * (-k_V * inv) + b_c * pt.ch_V
    c2 = b_p * (-num_g * inv) - s_alpha
    l1 = tuple([c1 * w for w in w1])
    l2 = tuple([c2 * w for w in w2_])
    l_kappa = -b_p * p_Vrd * (V_ref - Vinf)
    l0_base = (s_alpha * pt.Q + s_q * pt.dq_dh * pt.V * pt.sin_gamma
               + b_p * (k_V * inv - kappa * p_Vrd) * V_ref_dot)
    if pt.d1:   # V_dot = theta1^T w1 + d1: d1's share of b_dot (not in l_1^T theta1)
        l0_base += c1 * pt.d1
    g = -b_p / den
    g_theta1 = tuple([g * w for w in w1])
    return Sensitivity(phi, ch, b, b_p, b_c, b_pp, l0_base, g_theta1, l1, l2, l_kappa,
                       dphi_dkappa, w1, w2_)


# --- update laws (10) and tuning inputs (11) ------------------------------------------
def kappa_rate(kappa: float, rho: float, l_kappa: float, eps1: float, kappa_star: float) -> float:
    """kappa_dot = -eps_1 [kappa - kappa_star + rho l_kappa]  (eq. 10, first line)."""
    return -eps1 * (kappa - kappa_star + rho * l_kappa)


def rho_rate(rho: float, b: float, l0: float, l1, l2, theta1_hat, theta2_hat, eps2: float) -> float:
    """rho_dot = -rho [eps_2 rho + l_0 + l_1^T th1_hat + l_2^T th2_hat] / (rho^2 + b).

    Eq. (10), second line, with certainty equivalence and the factor rho on l_0
    that (7) implies (module docstring)."""
    beta = l0 + dot(l1, theta1_hat) + dot(l2, theta2_hat)
    return -rho * (eps2 * rho + beta) / (rho * rho + b)


def tuning_inputs(l1, l2, rho: float, gamma1, gamma2, sigma1: float = 1.0,
                  sigma2: float = 1.0) -> tuple[tuple, tuple]:
    """(v_1, v_2) = (Gamma_1 l_1 rho / sigma_1, Gamma_2 l_2 rho / sigma_2): eq. (11)
    with the weights sigma_i of W (see SIGMA2; sigma_i = 1 is (11) as printed).
    Gamma_i diagonal (tuples)."""
    return tuning_input(l1, rho, gamma1, sigma1), tuning_input(l2, rho, gamma2, sigma2)


def tuning_input(l, rho: float, gamma, sigma: float) -> tuple:
    """v_i = Gamma_i l_i rho / sigma_i (one loop of tuning_inputs)."""
    r = rho / sigma
    return tuple([g * li * r for g, li in zip(gamma, l)])


def kappa_backward_euler(kappa_n: float, h: float, rho: float, s: Sensitivity, eps1: float,
                         kappa_star: float, phi_0: float = PHI_0, kappa_max: float = math.inf,
                         tol: float = 1e-13, max_iter: int = 100) -> float:
    """kappa_{n+1} solving k = kappa_n + h kappa_dot(k), Phi affine in k at the held state.

    h = inf gives the slow manifold itself, k - kappa_star + rho l_kappa(k) = 0.

    Phi(k) = s.phi + s.dphi_dkappa (k - kappa_n); l_kappa(k) = -b_Phi(Phi(k)) c with
    c = Phi_Vrefdot (V_ref - Vinf) = -s.dphi_dkappa. F(k) = k - kappa_n - h kappa_dot(k)
    increases strictly and, for rho > 0 and c != 0, tends to -/+ infinity at the ends
    of the interval where Phi_0 < Phi(k) < Phi_ch: the root is unique and inside.
    Safeguarded Newton (bisection whenever a Newton step leaves the bracket).
    The root is then clipped to [-kappa_max, kappa_max] (KAPPA_MAX_FACTOR); when the
    clip binds, Phi at the returned kappa may be outside the barrier's domain.
    """
    k = _kappa_root(kappa_n, h, rho, s, eps1, kappa_star, phi_0, tol, max_iter)
    return -kappa_max if k < -kappa_max else kappa_max if k > kappa_max else k


def _kappa_root(kappa_n, h, rho, s, eps1, kappa_star, phi_0, tol, max_iter):
    """guidance_kernel.kappa_root at the sensitivity s (compiled once AdaptiveGuidance
    has loaded the kernels: hypersonic.compiled)."""
    k = guidance_kernel.kappa_root(kappa_n, h, rho, s.dphi_dkappa, s.phi_ch, s.phi, eps1, kappa_star, phi_0, tol,
              max_iter)
    if k != k and rho > 0.0 and abs(s.dphi_dkappa) >= 1e-300:
        raise ValueError(f"barrier domain empty: Phi_0 = {phi_0}, Phi_ch = {s.phi_ch}")
    return k


# --- set-point feasibility (Section IV, and reading-the-paper.md point 6) --------------
class InfeasibleSetpoint(ValueError):
    """An initial or final set-point whose steady-state Phi is not inside (Phi_0, Phi_ch)."""


class Deceleration(InfeasibleSetpoint):
    """V_inf* below V0*: a manoeuvre the adaptive guidance cannot fly (deceleration_refusal)."""


def steady_state_phi(theta1, alpha: float, qbar: float, V: float = 1.0) -> float:
    """Phi_ss = -theta1^T Psi1 / theta1^T B1 at level trim (gamma = 0)."""
    x = (V, altitude(qbar, V), 0.0, alpha, 0.0)
    psi1, b1 = regressors(x, 0.0)[:2]
    return -sum(t * p for t, p in zip(theta1, psi1)) / sum(t * p for t, p in zip(theta1, b1))


def steady_state_phi_range(theta1_lo, theta1_hi, alpha: float, qbar: float) -> tuple[float, float]:
    """Exact (min, max) of Phi_ss over the box theta1_lo <= theta1 <= theta1_hi.

    At gamma = 0, Psi1 and B1 have disjoint supports (B1: the CT_Phi entries,
    Psi1: the CT and CD entries, the gravity entry vanishes), so Phi_ss = n / d with
    n = -theta^T Psi1 and d = theta^T B1 varying independently over intervals; the
    extremes of n / d over that rectangle (d > 0 required) are at its corners.
    """
    x = (1.0, altitude(qbar, 1.0), 0.0, alpha, 0.0)
    psi1, b1 = regressors(x, 0.0)[:2]
    n_lo = n_hi = d_lo = d_hi = 0.0
    for lo, hi, p, bb in zip(theta1_lo, theta1_hi, psi1, b1):
        if p != 0.0 and bb != 0.0:
            raise ValueError("Psi1 and B1 overlap: the separable range does not apply")
        n_lo += min(-p * lo, -p * hi)
        n_hi += max(-p * lo, -p * hi)
        d_lo += min(bb * lo, bb * hi)
        d_hi += max(bb * lo, bb * hi)
    if not d_lo > 0.0:
        raise InfeasibleSetpoint(f"theta1^T B1 (thrust per unit Phi) reaches {d_lo:.4g} <= 0 "
                                 f"over the parameter box at alpha = {alpha / DEG:.3f} deg")
    corners = (n_lo / d_lo, n_lo / d_hi, n_hi / d_lo, n_hi / d_hi)
    return min(corners), max(corners)


@dataclass(frozen=True)
class SetpointCheck:
    name: str
    V: float
    qbar: float
    alpha: float
    phi_ss_nominal: float
    phi_ss_min: float
    phi_ss_max: float
    phi_ch: float
    phi_0: float

    @property
    def feasible(self) -> bool:
        return self.phi_0 < self.phi_ss_min and self.phi_ss_max < self.phi_ch

    def line(self) -> str:
        return (f"{self.name} set-point V = {self.V:.1f} ft/s, qbar = {self.qbar:.1f} psf, "
                f"alpha = {self.alpha / DEG:.3f} deg: steady-state Phi in "
                f"[{self.phi_ss_min:.4f}, {self.phi_ss_max:.4f}] (nominal {self.phi_ss_nominal:.4f}), "
                f"needs Phi_0 = {self.phi_0:.4f} < Phi_ss < Phi_ch = {self.phi_ch:.4f}")


def check_setpoints(p: GuidanceParams, theta1_nominal, theta1_box=None,
                    raise_error: bool = True) -> list[SetpointCheck]:
    """Check the initial (V0_star) and final (Vinf_star) set-points at qbar_star, alpha_star.

    theta1_box = (lo, hi), the parameter set Theta_1 (the seed's definition of the
    feasible set: for all theta1_hat in Theta_1); None checks theta1_nominal only.
    Raises InfeasibleSetpoint with a one-line message per failing set-point.
    """
    out = []
    limit = spline_functions(p.engine, compiled=False)[0]
    for name, V in (("initial", p.V0_star), ("final", p.Vinf_star)):
        nom = steady_state_phi(theta1_nominal, p.alpha_star, p.qbar_star, V)
        lo, hi = (nom, nom) if theta1_box is None else steady_state_phi_range(
            theta1_box[0], theta1_box[1], p.alpha_star, p.qbar_star)
        out.append(SetpointCheck(name, V, p.qbar_star, p.alpha_star, nom, min(lo, nom),
                                 max(hi, nom), limit(p.alpha_star, p.qbar_star, V), p.phi_0))
    bad = [c for c in out if not c.feasible]
    if bad and raise_error:
        raise InfeasibleSetpoint("infeasible: " + "; ".join(c.line() for c in bad))
    if p.Vinf_star < p.V0_star and raise_error:
        raise Deceleration(deceleration_refusal(p))
    return out


def deceleration_refusal(p: GuidanceParams) -> str:
    """Why the adaptive guidance refuses V_inf* < V0* (docs/guidance.md, section 5b).

    On the slow manifold of law (10), kappa = kappa* - rho b_Phi (V_inf* - V_ref) / D.
    Below the barrier's minimum (Phi_0 + Phi_ch) / 2, where the trim Phi of the
    seed's flight conditions lies, b_Phi < 0; in a deceleration V_inf* - V_ref < 0,
    so the barrier term lowers kappa, and past a few tens of ft/s makes it negative:
    the prefilter (6) then drives V_ref away from V_inf*. Where kappa stays positive
    the barrier holds Phi above Phi_0 only by rho (V_ref - V_inf*) / (kappa* D), a
    margin that vanishes as the reference arrives. Neither is a guarantee."""
    return (f"a deceleration (V_inf* = {p.Vinf_star:g} < V0* = {p.V0_star:g} ft/s) is outside "
            f"the adaptive guidance's design: law (10) lowers kappa below zero or keeps Phi "
            f"above Phi_0 by a vanishing margin (docs/guidance.md, section 5b)")


# --- the adaptive reference generator (what the guidance FMU wraps) ---------------------
class Evaluation(NamedTuple):
    """The guidance at one instant (inputs held): everything its FMU outputs."""
    phi: float              # the controller's law (3) at the guidance's signals
    phi_ch: float
    b: float
    J: float
    kappa_dot: float
    rho_dot: float
    l0: float
    l_kappa: float
    v1: tuple
    v2: tuple
    l1: tuple
    l2: tuple
    inside: bool            # Phi_0 < phi < phi_ch
    v1_scale: float = 1.0   # the share of (11)'s v1 that v1's step rule let through


class AdaptiveGuidance:
    """Prefilter (6) with kappa adapted by (10), on top of the fixed reference filters.

    ref: hypersonic.laws.reference.Reference (V_ref, the h_ref command filter, alpha_ref);
    the state is (s, kappa, rho), s the reference's state. The controller's k_V,
    Gamma_1, Gamma_2 and Theta_1 are needed for Phi, v = Gamma l rho / sigma and
    theta1_hat_dot (they must equal the controller's own).

    Inputs, held over a step: x = (V, h, gamma, theta, Q), the estimates
    theta1_hat, theta2_hat and the applied deflections delta = (delta_c, delta_e).
    """

    __slots__ = ("p", "ref", "k_V", "gamma1", "gamma2", "theta1_set", "ref_substep", "_ch",
                 "drag", "_bounds_cache", "_warmup", "_kernel")

    def __init__(self, p: GuidanceParams, ref, k_V: float, gamma1, gamma2, theta1_set,
                 ref_substep: float, drag=None):
        if not ref_substep > 0.0:
            raise ValueError("ref_substep must be positive")
        self.p, self.ref, self.k_V = p, ref, float(k_V)
        self.gamma1, self.gamma2 = tuple(gamma1), tuple(gamma2)
        self.theta1_set, self.ref_substep = theta1_set, float(ref_substep)
        # Phi_ch and the kappa root: the Python kernels until the process has run
        # long enough (hypersonic.compiled.due), then the compiled ones (the same numbers)
        self._ch = spline_functions(p.engine, compiled=False)[1]
        self._warmup = True
        # guidance_kernel.advance's (constants, results) and the p, Theta_1 they were
        # packed from, once compiled
        self._kernel = None
        self.drag = drag   # the controller's design-model deflection drag (InnerLoop.drag)
        self._bounds_cache = None   # Theta_1's faces (_theta1_bounds)
        if compiled.loaded(guidance_kernel) or compiled.ready(guidance_kernel):
            self.load_kernels()

    def load_kernels(self) -> None:
        """Evaluate with the compiled kernels from now on (where they compile)."""
        self._warmup = False
        self._ch = spline_functions(self.p.engine)[1]
        self.ref.load_kernels()
        if compiled.load(guidance_kernel):
            self._kernel = (self.kernel_constants(), np.empty(guidance_kernel.N_RESULTS),
                            self.p, self.theta1_set)

    def kernel_constants(self):
        """The constants of guidance_kernel.advance, in its layout (N_CONSTANTS)."""
        k, p = guidance_kernel, self.p
        c = np.zeros(k.N_CONSTANTS)
        c[[k.K_V, k.VINF, k.B0, k.PHI0, k.EPS1, k.EPS2, k.KAPPA_STAR, k.KAPPA_MAX, k.SIGMA1,
           k.SIGMA2, k.FRACTION, k.BOX_EPS]] = (self.k_V, p.Vinf_star, p.b0, p.phi_0, p.eps1,
                                                p.eps2, p.kappa_star, p.kappa_max, p.sigma1,
                                                p.sigma2, p.v1_fraction, self.theta1_set.eps)
        if self.drag is not None:
            c[k.HAS_DRAG] = 1.0
            c[k.DRAG:k.DRAG + 4] = self.drag
        lower, upper = self._theta1_bounds
        for at, values in ((k.GAMMA1, self.gamma1), (k.GAMMA2, self.gamma2),
                           (k.CENTER1, self.theta1_set.center),
                           (k.HALF1, self.theta1_set.half_width), (k.LOWER1, lower),
                           (k.UPPER1, upper)):
            c[at:at + len(values)] = values
        return c

    def initial_state(self, alpha0: float):
        return self.ref.initial_state(self.p.V0_star, alpha0), self.p.kappa0, self.p.rho0

    def start(self, s, kappa: float, rho: float, x, theta1_hat, theta2_hat, delta):
        """(kappa, evaluation) at t = 0 with the inputs held then.

        With settle_kappa0 (chosen, the default) kappa starts on its slow
        manifold, the root of kappa - kappa_star + rho l_kappa(kappa) = 0
        (kappa_backward_euler with an infinite step), instead of at kappa0.
        Why: the stiff law (10) takes kappa from kappa0 onto that manifold in an
        initial layer far shorter than a communication step, so the continuous
        closed loop is there at t = 0+ whatever kappa0 is; a sampled guidance
        that held kappa0 over its first step would leave V_ref (and V with it)
        behind by kappa(0+) (V_inf - V0) dt for the rest of the climb. The
        layer and its effect are quantified in docs/guidance.md (section 4) and
        docs/accuracy.md.
        The manifold's root lies where Phi is inside (Phi_0, Phi_ch) (Phi is
        affine in kappa at the held state), so this holds for a start off the
        trim whose Phi at kappa0 is outside: the same root puts it inside, as
        the stiff law would within its initial layer. Without settle_kappa0, or
        when rho = 0, or when the root is past the clip kappa_max, kappa starts
        at kappa0 (or the clip).
        """
        p = self.p
        sens = self.sensitivity(s, kappa, x, theta1_hat, delta)
        if p.settle_kappa0 and rho > 0.0:
            kappa = kappa_backward_euler(kappa, math.inf, rho, sens, p.eps1, p.kappa_star,
                                         p.phi_0, p.kappa_max)
            sens = self.sensitivity(s, kappa, x, theta1_hat, delta)
        return kappa, self.evaluate(s, kappa, rho, x, theta1_hat, theta2_hat, delta, sens)

    def sensitivity(self, s, kappa: float, x, theta1_hat, delta,
                    point: HeldPoint | None = None) -> Sensitivity:
        """The split (8) at (s, kappa) and the held inputs (point: their HeldPoint,
        if already computed)."""
        p = self.p
        pt = point if point is not None else held_point(x, theta1_hat, delta, self._ch, self.drag)
        V_ref = s[0]
        V_ref_dot = kappa * (p.Vinf_star - V_ref)
        phi = phi_at(pt, V_ref, V_ref_dot, self.k_V)
        return sensitivity_at(pt, phi, V_ref, V_ref_dot, kappa, p.Vinf_star, self.k_V, p.b0,
                              p.phi_0)

    def evaluate(self, s, kappa: float, rho: float, x, theta1_hat, theta2_hat, delta,
                 sens: Sensitivity | None = None, dt: float | None = None,
                 point: HeldPoint | None = None) -> Evaluation:
        """The laws at (s, kappa, rho) and the held inputs (sens: reuse a sensitivity
        computed at the same s, kappa and inputs; rho does not enter it). dt: the
        step over which the controller will apply v1 (V1_BOUNDARY_FRACTION); None:
        continuous time, v1 as (11) gives it. point: the inputs' HeldPoint, if
        already computed (v1's step rule reuses its Psi1, B1)."""
        p = self.p
        s_ = sens if sens is not None else self.sensitivity(s, kappa, x, theta1_hat, delta)
        if not s_.inside:
            # Phi outside (Phi_0, Phi_ch): b, l undefined. The tuning inputs are
            # off and rho is held; kappa still follows its law with l_kappa = 0.
            n1, n2 = len(self.gamma1), len(self.gamma2)
            return Evaluation(s_.phi, s_.phi_ch, math.inf, math.inf,
                              kappa_rate(kappa, rho, 0.0, p.eps1, p.kappa_star), 0.0,
                              math.nan, math.nan, (0.0,) * n1, (0.0,) * n2,
                              (math.nan,) * n1, (math.nan,) * n2, False)
        v1, l0, r_dot, lam = self._rho_rate(s_, s, kappa, rho, x, theta1_hat, theta2_hat, dt,
                                            point)
        v2 = tuning_input(s_.l2, rho, self.gamma2, p.sigma2)
        k_dot = kappa_rate(kappa, rho, s_.l_kappa, p.eps1, p.kappa_star)
        return Evaluation(s_.phi, s_.phi_ch, s_.b, cost(kappa, rho, s_.b, p.kappa_star),
                          k_dot, r_dot, l0, s_.l_kappa, v1, v2, s_.l1, s_.l2, True, lam)

    def _rho_rate(self, s_: Sensitivity, s, kappa: float, rho: float, x, theta1_hat,
                  theta2_hat, dt: float | None = None, point: HeldPoint | None = None):
        """(v1, l0, rho_dot, lambda) inside the barrier's domain (what the rho law
        needs); with dt, v1 scaled by V1_BOUNDARY_FRACTION's rule by lambda (1: not
        scaled; point: as in evaluate)."""
        v1 = tuning_input(s_.l1, rho, self.gamma1, self.p.sigma1)
        # theta1_hat_dot: the controller's update law (4), projection included
        # (InnerLoop.rates' first line, with the regressor Psi1 + B1 Phi already at hand)
        V_tilde = x[0] - s[0]
        th1_dot = adaptation_rate(theta1_hat, s_.w1, V_tilde, self.gamma1, v1,
                                  self.theta1_set)
        frac, lam = self.p.v1_fraction, 1.0
        if dt is not None and dt > 0.0 and frac > 0.0:
            lam = self.v1_scale(s_, s, kappa, x, theta1_hat, v1, dt, rate=th1_dot,
                                point=point)
            if lam < 1.0:
                v1 = tuple([lam * v for v in v1])
                th1_dot = adaptation_rate(theta1_hat, s_.w1, V_tilde, self.gamma1, v1,
                                          self.theta1_set)
        l0 = s_.l0(th1_dot)
        return v1, l0, rho_rate(rho, s_.b, l0, s_.l1, s_.l2, theta1_hat, theta2_hat,
                                self.p.eps2), lam

    def v1_scale(self, s_: Sensitivity, s, kappa: float, x, theta1_hat, v1, dt: float,
                 iterations: int = V1_SCALE_HALVINGS, rate=None, point: HeldPoint | None = None) -> float:
        """lambda in [0, 1] of V1_BOUNDARY_FRACTION: 1 if the controller's law (3) after
        a step dt of update law (4) with v1 keeps at least (1 - v1_fraction) of the
        distance of s_.phi to each bound; else the largest such lambda (bisection; 0
        if none: the gradient part alone moves Phi that far). rate: law (4)'s rate
        with v1 itself, when the caller has it (lambda = 1 then reuses it). point:
        the held inputs' HeldPoint (held_point at x), whose Psi1, B1 and deflection-
        drag term law (3) uses; None: Psi1, B1 recomputed from x, and no
        deflection-drag term (the design model as printed)."""
        p = self.p
        lo, hi = fraction_bounds(s_.phi, p.phi_0, s_.phi_ch, p.v1_fraction)
        if point is not None:   # the same Psi1, B1 as regressors(x, 0.0), to the bit
            psi1, b1, d1 = point.psi1, point.b1, point.d1
        else:
            (psi1, b1), d1 = regressors(x, 0.0)[:2], 0.0
        V_tilde, V_ref = x[0] - s[0], s[0]
        # law (3)'s numerator without theta1_hat^T Psi1 (phi_at: the deflection-drag
        # term d1 joins theta1_hat^T Psi1; 0.0 without it, which changes no bit)
        num0 = -self.k_V * V_tilde + kappa * (p.Vinf_star - V_ref) - d1
        lower, upper = self._theta1_bounds

        def rate_at(lam):
            v = tuple([lam * vj for vj in v1])
            return adaptation_rate(theta1_hat, s_.w1, V_tilde, self.gamma1, v, self.theta1_set)

        def ok(rate):
            # the controller's step: forward Euler, clipped into Theta_1 (InnerLoop.advance)
            th = tuple([l if (t := a + dt * r) < l else u if t > u else t
                        for a, r, l, u in zip(theta1_hat, rate, lower, upper)])
            den = dot(th, b1)
            return den > 0.0 and lo <= (num0 - dot(th, psi1)) / den <= hi

        # lambda = 1 with the caller's rate (v1 * 1.0 is v1: the same rate, to the bit)
        if ok(rate if rate is not None else rate_at(1.0)):
            return 1.0
        return largest_share(lambda lam: ok(rate_at(lam)), iterations)

    @property
    def _theta1_bounds(self):
        """Theta_1's faces (lower, upper), computed once per box."""
        box = self.theta1_set
        cached = self._bounds_cache
        if cached is None or cached[0] is not box:
            c, r = box.center, box.half_width
            cached = (box, (tuple([ci - ri for ci, ri in zip(c, r)]),
                            tuple([ci + ri for ci, ri in zip(c, r)])))
            self._bounds_cache = cached
        return cached[1]

    def advance(self, s, kappa: float, rho: float, x, theta1_hat, theta2_hat, delta,
                dt: float, age: float = 0.0, u=None, omega_h: float | None = None):
        """(s, kappa, rho, evaluation at the end) after one step dt, inputs held.

        age: how long before the end of the step x was sampled (0: x is the
        plant's state at the end of the step, as in the Gauss-Seidel order plant,
        guidance, controller; dt: at its start, as under Jacobi). With age > 0, x
        is first advanced to the end of the step by predict_measured with the
        plant's held inputs u = (Phi, delta_c, delta_e), so that every schedule
        evaluates the laws where the controller will evaluate law (3).

        1. s by Reference.advance with kappa held (V_ref by the exact solution of (6));
        2. rho by the exponential Euler step rho exp(dt rho_dot / rho), rho_dot at
           (new s, old kappa): rho stays positive, as the law's flow does;
        3. kappa by backward Euler at (new s, new rho) (kappa_backward_euler).
        The end state then satisfies kappa_new = kappa + dt kappa_dot(end state)
        exactly, its Phi is strictly inside (Phi_0, Phi_ch), and the evaluation
        returned (at the end state) has as kappa_dot the step's actual rate, not
        the stiff law at a point off its slow manifold.
        omega_h: the h_ref filter's bandwidth held over the step (None: the
        reference's fixed omega_h; hypersonic.laws.deflection_guidance adapts it).

        One step per communication step, no substeps: in the Gauss-Seidel order
        (plant, guidance, controller) the held inputs are the plant's values at
        the end of the step, and substeps with them held are less accurate
        than one step (docs/guidance.md, section 4)."""
        if self._warmup and compiled.due():
            self.load_kernels()
        if age > 0.0:
            x = predict_measured(x, theta1_hat, theta2_hat, u, age)
        s_new = self.ref.advance(s, kappa, dt, self.ref_substep, omega_h)
        if self._kernel is not None:
            done = self._advance_compiled(s_new, kappa, rho, x, theta1_hat, theta2_hat, delta,
                                          dt)
            if done is not None:
                return done
        return self.advance_readable(s_new, kappa, rho, x, theta1_hat, theta2_hat, delta, dt)

    def _advance_compiled(self, s, kappa, rho, x, theta1_hat, theta2_hat, delta, dt):
        """advance's steps 2-3 and its evaluation by guidance_kernel.advance (the same
        numbers as advance_readable); None where it cannot take the step (the readable
        path then raises the error that says why)."""
        constants, r, p, box = self._kernel
        if p is not self.p or box is not self.theta1_set:   # parameters set since: repack
            constants = self.kernel_constants()
            self._kernel = (constants, r, self.p, self.theta1_set)
        V, h, gamma, theta = x[0], x[1], x[2], x[3]
        q = dynamic_pressure(h, V)
        ch, ch_a, ch_q, ch_V = self._ch(theta - gamma, q, V)
        if guidance_kernel.advance(V, h, gamma, theta, x[4], tuple(theta1_hat),
                                   tuple(theta2_hat), delta[0], delta[1], q, dqbar_dV(h, V),
                                   dqbar_dh(h, V), ch, ch_a, ch_q, ch_V, s[0], kappa, rho, dt,
                                   constants, r):
            return None
        k = guidance_kernel
        r = r.tolist()
        return s, r[k.KAPPA], r[k.RHO], Evaluation(*r[k.PHI:k.INSIDE], tuple(r[k.V1:k.V2]),
                                                   tuple(r[k.V2:k.L1]), tuple(r[k.L1:k.L2]),
                                                   tuple(r[k.L2:k.N_RESULTS]),
                                                   r[k.INSIDE] != 0.0, r[k.V1_SCALE])

    def advance_readable(self, s, kappa: float, rho: float, x, theta1_hat, theta2_hat, delta,
                         dt: float):
        """advance's steps 2-3 and its evaluation, in the readable Python (s: the
        reference's state after step 1; x at the step's end)."""
        p = self.p
        pt = held_point(x, theta1_hat, delta, self._ch, self.drag)
        sens = self.sensitivity(s, kappa, x, theta1_hat, delta, pt)
        if sens.inside:
            rho_dot = self._rho_rate(sens, s, kappa, rho, x, theta1_hat, theta2_hat, dt,
                                     pt)[2]
            # the exponent floored at RHO_LOG_STEP_MIN: rho stays a positive normal float
            rho = rho * math.exp(max(dt * rho_dot / rho, RHO_LOG_STEP_MIN))
        kappa = kappa_backward_euler(kappa, dt, rho, sens, p.eps1, p.kappa_star, p.phi_0,
                                     p.kappa_max)
        sens = self.sensitivity(s, kappa, x, theta1_hat, delta, pt)
        return s, kappa, rho, self.evaluate(s, kappa, rho, x, theta1_hat, theta2_hat, delta, sens,
                                            dt, pt)

    def signals(self, s, kappa: float, kappa_dot: float, omega_h: float | None = None):
        """reference.SIGNALS with the adapted kappa and its rate (omega_h: the h_ref
        filter's bandwidth, None: the reference's fixed one)."""
        return self.ref.signals(s, kappa, kappa_dot, omega_h)
