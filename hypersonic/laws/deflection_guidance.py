"""Deflection guidance: the h_ref filter's bandwidth adapted to keep the surfaces inside.

The seed (Sec. IV) says the surface limits "can be accomplished in a
straightforward manner by mimicking the development of the guidance loop for
V_ref", through h_ref and alpha_ref. This module does it for h_ref (derivation:
docs/surfaces.md). The command filter of hypersonic.laws.reference gets a variable
bandwidth kappa_h in place of the fixed omega_h,

    h_ref''' = u(kappa_h) = kappa_h^3 (h_c - h_ref) - 3 kappa_h^2 h_ref' - 3 kappa_h h_ref'',

and kappa_h is adapted like the prefilter's kappa (eqs. 7-10 of the seed):

    J_h = (kappa_h - kappa_h*)^2 / 2 + rho_h b_h + rho_h^3 / 3,   kappa_h* = omega_h,
    b_h = b_0 - sum_j ln(1 - (delta_j / delta_max)^2) - sum_j ln(1 - (r_j / r_max)^2),
    kappa_h_dot = -eps_1 [kappa_h - kappa_h* + rho_h l_kh],   l_kh = d b_h / d kappa_h,
    rho_h_dot   = -rho_h [eps_2 rho_h + l_0h] / (rho_h^2 + b_h),

j over (delta_c, delta_e), delta_j the controller's law (3) recomputed at the
guidance's own reference (as Phi_guidance is), r_j its rate, b_h_dot = l_0h +
l_kh kappa_h_dot the split (8) of the barrier's rate. With no constraint near
(b_h's gradient small) kappa_h = omega_h and the filter is the fixed one.

Why kappa_h can do it: delta is affine in h_ref''' (law (3): d rhs3 / d h_ref''' =
1 / V_ref through Q_cmd_dot, so d delta / d h_ref''' = B_a^-1 (0, 1 / V_ref)), and
h_ref''' is a cubic in kappa_h at the held filter state: at a held point,
delta(kappa_h) = D + c u(kappa_h) exactly (law_point).

The rate (the approximation, docs/surfaces.md section 3): r_j is the backward
difference of the recomputed law over the communication step,
r_j = (delta_j(kappa_h) - delta_j_prev) / dt, delta_j_prev the guidance's own
recomputation one step before: what the surfaces study measures on the
commands, and a function of kappa_h alone at the held point. The continuous
rate along the design model (2) would need Phi_dot (not in the design model),
the bending modes' effect on gamma_dot, Q_dot (not in it either) and kappa_h_dot
itself (through u), which would put kappa_h_ddot into J_h_dot; the backward
difference takes the measured state instead, so bending and Phi_dot enter
through the measurements. Its error against the controller's commanded rate
(the estimates move within the step after the guidance read them) is measured
along the runs (studies.climb, surfaces_summary: rate_approximation_error).

The split of b_h_dot is the sampled one: l_0h = [b_h(new point, kappa_h held) -
b_h(last evaluation)] / dt (the barrier's change with kappa_h held), and
l_kh = d b_h / d kappa_h at the new point; b_h(k+1) - b_h(k) = dt (l_0h + l_kh
kappa_h_dot) + O(dkappa_h^2). No tuning input is added for this barrier (the
controller's v2 and v3 are unchanged): its certainty-equivalence terms are in
l_0h, measured.

Integration: kappa_h by backward Euler, computed as the proximal step
    kappa_h_new = argmin_k [(k - kappa_h)^2 / (2 dt eps_1) + (k - kappa_h*)^2 / 2 + rho_h b_h(k)]
over [0, kappa_h_max], whose stationarity is exactly k = kappa_h + dt kappa_h_dot(k)
(b_h is not convex in k: u is cubic; the global minimiser over a grid refined by
golden section is the root taken). b_h is infinite outside the limits, so the
step keeps every recomputed delta_j and r_j strictly inside whenever some k
does; when none does, kappa_h minimises the largest relative excess instead
(inside = False) and rho_h is held. The step first tries the certified step
(DeflectionGuidance.certified_step): b_h >= b_0 bounds where the minimiser can
be, and b_h = beta(u(kappa_h)) with beta convex in u and u the cubic bounds G''
from below there; when that proves G strictly convex on the bracket, safeguarded
Newton on G' finds the same minimiser in a few evaluations (on the surfaces
climb, at every step); otherwise the search above (proximal_search) runs.
rho_h by the exponential Euler step of its law, as rho (hypersonic.laws.guidance).

Plain floats and tuples (runs every communication step).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .controller import commands, delta_from_regressors
from .design_model import dot, regressor_parts, with_phi
from .guidance import B0, RHO_LOG_STEP_MIN, rho_rate
from ..params import DELTA_MAX, DELTA_RATE_MAX, PHI_0, PHI_1
from ..scenario import SEED

# kappa_h in [0, KAPPA_H_MAX_FACTOR kappa_h*] (chosen). 0 freezes the jerk (h_ref''
# held); above kappa_h* the filter is faster than today's, which the barrier may
# use to brake h_ref'' (u's sign follows h_c - h_ref at large kappa_h).
KAPPA_H_MAX_FACTOR = 4.0
# The proximal step's search (chosen): a grid of GRID intervals over [0, kappa_h_max]
# (b_h may have several local minima in k), then golden section on the best
# grid point's two intervals, GOLDEN iterations (0.618^60 ~ 3e-13 of an interval),
# then at most POLISH regula-falsi steps on the derivative (the stationarity itself).
GRID, GOLDEN, POLISH = 32, 60, 30
# The certified step's safeguarded Newton iterations at most (a bisection at worst
# halves the bracket: 60 reach the double's resolution on [0, kappa_h_max])
NEWTON = 60
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0
# The horizon T_p of the predicted position terms (chosen; docs/surfaces.md, section 2b).
# A jerk u held over T_p moves the deflections by (c + T_p g2) u, g2 = d delta / d h_ref''
# (the lift and pitch-rate demand of the h_ref'' the jerk builds); c alone is the
# instantaneous pitch-acceleration lever, whose sign on delta_e is the opposite of the
# lasting effect's beyond T* = |c_e| / g2_e (~8 ms on the surfaces climb). 0.1 s: an
# order of magnitude above T*, and far below the filter's time constant 1 / omega_h
# (2 s), beyond which neither the held jerk nor the held plant is a fair prediction;
# independent of the communication step.
HORIZON = 0.1


@dataclass(frozen=True)
class DeflectionParams:
    """Constants of the deflection guidance. Defaults: the seed's constants of the
    laws (10) reused (eps1, eps2, rho0 of Sec. V; b_0 as the Phi barrier's)."""

    kappa_h_star: float                 # desired bandwidth: the fixed filter's omega_h [rad/s]
    eps1: float = SEED.eps1
    eps2: float = SEED.eps2
    rho0: float = SEED.rho0
    b0: float = B0
    delta_max: float = DELTA_MAX        # Table I, both surfaces [rad]
    rate_max: float = DELTA_RATE_MAX    # chosen (params) [rad/s]
    kappa_h_max: float | None = None    # None: KAPPA_H_MAX_FACTOR kappa_h_star
    kappa_h0: float = 0.0               # kappa_h(0), chosen: see DeflectionGuidance.start
    horizon: float = HORIZON            # T_p of the predicted position terms [s]; 0: none

    def __post_init__(self):
        for name in ("kappa_h_star", "eps1", "eps2", "rho0", "b0", "delta_max", "rate_max"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"deflection guidance parameter {name} = "
                                 f"{getattr(self, name)} must be > 0")
        if not (math.isfinite(self.horizon) and self.horizon >= 0.0):
            raise ValueError(f"deflection guidance parameter horizon = {self.horizon} must be "
                             "a finite number >= 0")
        if self.kappa_h_max is None:
            object.__setattr__(self, "kappa_h_max", KAPPA_H_MAX_FACTOR * self.kappa_h_star)
        if not self.kappa_h_max >= self.kappa_h_star:
            raise ValueError(f"kappa_h_max = {self.kappa_h_max} must be >= kappa_h_star")
        if not 0.0 <= self.kappa_h0 <= self.kappa_h_max:
            raise ValueError(f"kappa_h0 = {self.kappa_h0} must be in [0, kappa_h_max]")


class SurfaceGains(NamedTuple):
    """The controller's gains law (3)'s delta uses (its k_h, k_gamma, k_theta, k_Q)."""
    k_h: float
    k_gamma: float
    k_theta: float
    k_Q: float


def surface_law(x, sig, theta2_hat, theta3_hat, phi: float, g: SurfaceGains,
                sensitivity: bool = False):
    """(delta_c, delta_e, c_c, c_e): law (3)'s deflections at state x, reference
    signals sig (reference.SIGNALS), estimates and fuel ratio phi, with the
    controller's own functions and operations (InnerLoop.evaluate: the same value
    to the bit), and c = d delta / d h_ref''' = B_a^-1 (0, 1 / V_ref).

    sensitivity: also (g2_c, g2_e) = d delta / d h_ref'' after them. h_ref'' enters
    law (3) through gamma_ref' = (h_ref'' - ...) / V_ref (in gamma_cmd' and Q_ref)
    and gamma_ref'' (-2 h_ref'' V_ref' / V_ref^2, in Q_ref'), so d rhs2 / d h_ref'' =
    1 / V_ref and d rhs3 / d h_ref'' = (k_Q + k_theta - 2 V_ref' / V_ref) / V_ref:
    g2 = B_a^-1 (1, 0) / V_ref + (k_Q + k_theta - 2 V_ref' / V_ref) c."""
    parts = regressor_parts(x)
    g_cmd, g_cmd1, _, q_cmd, q_cmd1 = commands(x, sig, g.k_h, g.k_theta)
    r = with_phi(parts, phi)
    e_g, e_q = x[2] - g_cmd, x[4] - q_cmd
    dc, de = delta_from_regressors(theta2_hat, theta3_hat, r, -g.k_gamma * e_g + g_cmd1,
                                   -g.k_Q * e_q + q_cmd1)
    a11, a12 = dot(theta2_hat, r[3]), dot(theta2_hat, r[4])
    a21, a22 = dot(theta3_hat, r[6]), dot(theta3_hat, r[7])
    s = 1.0 / ((a11 * a22 - a12 * a21) * sig[0])
    cc, ce = -a12 * s, a11 * s
    if not sensitivity:
        return dc, de, cc, ce
    w = g.k_Q + g.k_theta - 2.0 * sig[1] / sig[0]
    return dc, de, cc, ce, a22 * s + w * cc, -a21 * s + w * ce


class LawPoint(NamedTuple):
    """Law (3)'s deflections as functions of kappa_h at a held point:
    delta(k) = D + c u(k), u(k) = k^3 e0 - 3 k^2 h1 - 3 k h2; and the deflections
    predicted after the jerk u(k) held over the horizon T_p (x held):
    delta_p(k) = D + cp u(k), cp = c + T_p d delta / d h_ref'' (None: T_p = 0)."""
    D: tuple        # delta at h_ref''' = 0
    c: tuple        # d delta / d h_ref'''
    e0: float       # h_c(V_ref) - h_ref
    h1: float       # h_ref'
    h2: float       # h_ref''
    cp: tuple | None = None   # c + T_p d delta / d h_ref''


def jerk(k: float, e0: float, h1: float, h2: float) -> float:
    """u(k) = k^3 e0 - 3 k^2 h1 - 3 k h2 (reference._jerk at omega_h = k)."""
    return ((k * e0 - 3.0 * h1) * k - 3.0 * h2) * k


def jerk_dk(k: float, e0: float, h1: float, h2: float) -> float:
    """du/dk = 3 k^2 e0 - 6 k h1 - 3 h2."""
    return (3.0 * k * e0 - 6.0 * h1) * k - 3.0 * h2


def barrier_terms(values, limits, b0: float) -> float:
    """b_0 - sum ln(1 - (v / lim)^2); inf when some |v| >= lim."""
    b = b0
    for v, lim in zip(values, limits):
        z = v / lim
        zz = z * z
        if not zz < 1.0:
            return math.inf
        b -= math.log1p(-zz)
    return b


def barrier_slope(v: float, lim: float) -> float:
    """d/dv of -ln(1 - (v / lim)^2) = 2 v / (lim^2 - v^2)."""
    return 2.0 * v / (lim * lim - v * v)


class Evaluation(NamedTuple):
    """The deflection guidance at one instant: everything its FMU outputs."""
    kappa_h: float
    rho_h: float
    kappa_h_dot: float      # over the last step (backward Euler)
    rho_h_dot: float        # the rate the last step used (0: held)
    b_h: float
    l0_h: float             # NaN when not defined (first step, or outside)
    l_kappa_h: float
    delta: tuple            # (delta_c, delta_e) recomputed at this reference [rad]
    rate: tuple             # their backward difference over the step [rad/s] (NaN at start)
    inside: bool            # every |delta_j| < delta_max and |r_j| < r_max


class DeflectionGuidance:
    """kappa_h and rho_h of the module docstring, over a reference's h_ref filter.

    gains: the controller's SurfaceGains; phi_limits: the controller's static
    saturation of Phi (law 3 uses the applied Phi in Psi2, Psi3), or None.
    State: (kappa_h, rho_h, delta_prev, b_prev) with the reference's state s.
    """

    __slots__ = ("p", "ref", "gains", "phi_limits")

    def __init__(self, p: DeflectionParams, ref, gains: SurfaceGains,
                 phi_limits=(PHI_0, PHI_1)):
        self.p, self.ref, self.gains = p, ref, SurfaceGains(*gains)
        self.phi_limits = phi_limits

    # --- the law at a held point ----------------------------------------------------
    def _phi(self, phi: float) -> float:
        lim = self.phi_limits
        if lim is None:
            return phi
        return lim[0] if phi < lim[0] else lim[1] if phi > lim[1] else phi

    def law_point(self, s, kappa: float, kappa_dot: float, x, theta2_hat, theta3_hat,
                  phi: float) -> LawPoint:
        """The held point: reference state s (after its step), the prefilter's kappa
        and rate, the plant's x, the controller's estimates, the guidance's Phi."""
        sig = self.ref.signals(s, kappa, kappa_dot, 0.0)   # omega_h = 0: h_ref''' = 0
        T = self.p.horizon
        if T == 0.0:   # no predicted terms: the law without them, to the bit
            dc, de, cc, ce = surface_law(x, sig, theta2_hat, theta3_hat, self._phi(phi),
                                         self.gains)
            return LawPoint((dc, de), (cc, ce), self.ref.h_command(s[0]) - s[1], s[2], s[3])
        dc, de, cc, ce, gc, ge = surface_law(x, sig, theta2_hat, theta3_hat, self._phi(phi),
                                             self.gains, True)
        return LawPoint((dc, de), (cc, ce), self.ref.h_command(s[0]) - s[1], s[2], s[3],
                        (cc + T * gc, ce + T * ge))

    def deflections(self, pt: LawPoint, k: float) -> tuple:
        u = jerk(k, pt.e0, pt.h1, pt.h2)
        return pt.D[0] + pt.c[0] * u, pt.D[1] + pt.c[1] * u

    def predicted(self, pt: LawPoint, k: float) -> tuple:
        """delta_p(k) = D + cp u(k): the deflections after u(k) held over T_p."""
        u = jerk(k, pt.e0, pt.h1, pt.h2)
        return pt.D[0] + pt.cp[0] * u, pt.D[1] + pt.cp[1] * u

    def barrier(self, pt: LawPoint, k: float, prev=None, dt: float | None = None) -> float:
        """b_h at kappa_h = k; prev, dt: the rate terms (None: positions only)."""
        p = self.p
        d = self.deflections(pt, k)
        r = () if prev is None else ((d[0] - prev[0]) / dt, (d[1] - prev[1]) / dt)
        if pt.cp is not None:   # the predicted positions' terms (horizon T_p > 0)
            d = d + self.predicted(pt, k)
        return barrier_terms(d + r, (p.delta_max,) * len(d) + (p.rate_max,) * len(r), p.b0)

    def l_kappa(self, pt: LawPoint, k: float, prev=None, dt: float | None = None) -> float:
        """l_kh = d b_h / d kappa_h at k (inside the limits)."""
        p = self.p
        d = self.deflections(pt, k)
        du = jerk_dk(k, pt.e0, pt.h1, pt.h2)
        total = 0.0
        for j in (0, 1):
            g = barrier_slope(d[j], p.delta_max)
            if prev is not None:
                g += barrier_slope((d[j] - prev[j]) / dt, p.rate_max) / dt
            total += g * pt.c[j]
        if pt.cp is not None:
            dp = self.predicted(pt, k)
            for j in (0, 1):
                total += barrier_slope(dp[j], p.delta_max) * pt.cp[j]
        return total * du

    def excess(self, pt: LawPoint, k: float, prev=None, dt: float | None = None) -> float:
        """The largest |delta_j| / delta_max and |r_j| / r_max at k (>= 1: outside)."""
        p = self.p
        d = self.deflections(pt, k)
        e = max(abs(d[0]), abs(d[1])) / p.delta_max
        if pt.cp is not None:
            dp = self.predicted(pt, k)
            e = max(e, abs(dp[0]) / p.delta_max, abs(dp[1]) / p.delta_max)
        if prev is not None:
            e = max(e, abs(d[0] - prev[0]) / (dt * p.rate_max),
                    abs(d[1] - prev[1]) / (dt * p.rate_max))
        return e

    # --- the laws -------------------------------------------------------------------
    def kappa_rate(self, k: float, rho_h: float, l_kh: float) -> float:
        """kappa_h_dot = -eps_1 [kappa_h - kappa_h* + rho_h l_kh]."""
        p = self.p
        return -p.eps1 * (k - p.kappa_h_star + rho_h * l_kh)

    def proximal_step(self, k_n: float, h: float, rho_h: float, pt: LawPoint, prev=None,
                      dt: float | None = None) -> tuple[float, bool]:
        """(kappa_h_new, inside): the backward-Euler step of the kappa_h law over h
        (h = inf: its slow manifold) as the proximal minimisation of the module
        docstring; outside (no k keeps the limits): the k of least excess.

        The certified step (certified_step: a few evaluations) when its exact test
        proves where the minimiser is, else the search (proximal_search: ~130
        evaluations); both give the same minimiser, to the search's tolerance
        (tests/test_deflection_guidance.py)."""
        k = self.certified_step(k_n, h, rho_h, pt, prev, dt)
        if k is not None:
            return k, True
        return self.proximal_search(k_n, h, rho_h, pt, prev, dt)

    def proximal_search(self, k_n: float, h: float, rho_h: float, pt: LawPoint, prev=None,
                        dt: float | None = None) -> tuple[float, bool]:
        """proximal_step by search (the readable version, and the fallback): the
        global minimiser of G over [0, kappa_h_max] by a grid, golden section and a
        regula-falsi polish (_minimise), with no assumption on G's shape."""
        p = self.p
        w = 0.0 if math.isinf(h) else 1.0 / (2.0 * h * p.eps1)
        ks = p.kappa_h_star

        def G(k):
            b = self.barrier(pt, k, prev, dt)
            if math.isinf(b):
                return math.inf
            dk, dn = k - ks, k - k_n
            return w * dn * dn + 0.5 * dk * dk + rho_h * b

        def dG(k):   # G'(k) = 2 w (k - k_n) + k - kappa_h* + rho_h l_kh(k)
            return 2.0 * w * (k - k_n) + (k - ks) + rho_h * self.l_kappa(pt, k, prev, dt)

        k = _minimise(G, 0.0, p.kappa_h_max, k_n, dG)
        if k is not None:
            return k, True
        return _minimise(lambda k: self.excess(pt, k, prev, dt), 0.0, p.kappa_h_max, k_n), False

    def beta_slope(self, pt: LawPoint, u: float, prev=None, dt: float | None = None):
        """d b_h / d u at u = h_ref''' (b_h is a function of u alone at a held point:
        l_kh = beta_slope * du/dk); None outside the limits."""
        p = self.p
        total = 0.0
        for j in (0, 1):
            d = pt.D[j] + pt.c[j] * u
            if not abs(d) < p.delta_max:
                return None
            g = barrier_slope(d, p.delta_max)
            if prev is not None:
                r = (d - prev[j]) / dt
                if not abs(r) < p.rate_max:
                    return None
                g += barrier_slope(r, p.rate_max) / dt
            total += g * pt.c[j]
            if pt.cp is not None:
                dp = pt.D[j] + pt.cp[j] * u
                if not abs(dp) < p.delta_max:
                    return None
                total += barrier_slope(dp, p.delta_max) * pt.cp[j]
        return total

    def certified_step(self, k_n: float, h: float, rho_h: float, pt: LawPoint, prev=None,
                       dt: float | None = None) -> float | None:
        """The proximal step's minimiser when an exact test proves where it is; None
        when the test fails (then proximal_search decides).

        G(k) = a (k - k_q)^2 + rho_h b_h(k) + const, a = w + 1/2, k_q = (2 w k_n +
        kappa_h*) / (2 a) (w = 1 / (2 h eps_1)). 1. Radius: b_h >= b_0, so any k
        with G(k) <= G(k_c) (k_c: k_q clamped to [0, kappa_h_max]) has
        a (k - k_q)^2 <= a (k_c - k_q)^2 + rho_h (b_h(k_c) - b_0): the global
        minimiser is in that bracket B. 2. Convexity on B: b_h = beta(u(k)) with
        beta convex in u (a sum of -ln(1 - z^2) of affine functions of u: the
        deflections and their backward differences are affine in u) and u the
        cubic jerk, so G'' = 2 a + rho_h (beta'' u'^2 + beta' u'') >= 2 a - rho_h
        max|beta'| max|u''|. beta' is monotone, so its largest magnitude over u(B)
        is at u(B)'s ends (u's extremes on B: B's ends and the cubic's stationary
        points in it), where beta must be finite (its domain is an interval: all of
        u(B) is then inside the limits); |u''| = 6 |e0 k - h1| is largest at B's
        ends. If that bound keeps G'' >= a on B, G is strictly convex there and its
        minimiser is the root of the increasing G' (or an end of B), found by
        safeguarded Newton."""
        p = self.p
        w = 0.0 if math.isinf(h) else 1.0 / (2.0 * h * p.eps1)
        a = w + 0.5
        ks, top = p.kappa_h_star, p.kappa_h_max
        kq = (2.0 * w * k_n + ks) / (2.0 * a)
        kc = 0.0 if kq < 0.0 else top if kq > top else kq
        bc = self.barrier(pt, kc, prev, dt)
        if not math.isfinite(bc):
            return None
        # the radius, widened by rounding's share
        r = math.sqrt((kc - kq) ** 2 + rho_h * (bc - p.b0) / a) * (1.0 + 1e-9) + 1e-12
        lo, up = max(0.0, kq - r), min(top, kq + r)
        e0, h1, h2 = pt.e0, pt.h1, pt.h2
        us = [jerk(lo, e0, h1, h2), jerk(up, e0, h1, h2)]
        for k in _quadratic_roots(e0, -2.0 * h1, -h2):   # u' = 3 (e0 k^2 - 2 h1 k - h2)
            if lo < k < up:
                us.append(jerk(k, e0, h1, h2))
        s_lo = self.beta_slope(pt, min(us), prev, dt)
        s_hi = self.beta_slope(pt, max(us), prev, dt)
        if s_lo is None or s_hi is None:
            return None
        u2 = 6.0 * max(abs(e0 * lo - h1), abs(e0 * up - h1))
        if not rho_h * max(abs(s_lo), abs(s_hi)) * u2 <= a:
            return None

        def dG(k):
            return 2.0 * w * (k - k_n) + (k - ks) + rho_h * self.l_kappa(pt, k, prev, dt)

        if dG(lo) >= 0.0:
            return lo
        if dG(up) <= 0.0:
            return up
        k = min(max(kc, lo), up)
        for _ in range(NEWTON):
            g = dG(k)
            if g == 0.0:
                return k
            if g < 0.0:
                lo = k
            else:
                up = k
            k_new = k - g / self._d2G(pt, k, w, rho_h, prev, dt)
            if abs(k_new - k) <= 1e-15 * max(1.0, abs(k)):
                return k_new                   # converged (the search's tolerance)
            if not lo < k_new < up:
                k_new = 0.5 * (lo + up)        # bisection keeps the bracket
            if up - lo <= 1e-15 * max(1.0, up):
                return k_new
            k = k_new
        return k

    def _d2G(self, pt: LawPoint, k: float, w: float, rho_h: float, prev, dt) -> float:
        """G''(k) = 2 w + 1 + rho_h (beta''(u) u'^2 + beta'(u) u'')."""
        p = self.p
        e0, h1, h2 = pt.e0, pt.h1, pt.h2
        u = jerk(k, e0, h1, h2)
        du = jerk_dk(k, e0, h1, h2)
        d2u = 6.0 * (e0 * k - h1)
        L2, R2 = p.delta_max * p.delta_max, p.rate_max * p.rate_max
        s1 = s2 = 0.0
        for j in (0, 1):
            c = pt.c[j]
            d = pt.D[j] + c * u
            s1 += c * 2.0 * d / (L2 - d * d)
            s2 += c * c * 2.0 * (L2 + d * d) / (L2 - d * d) ** 2
            if prev is not None:
                rr = (d - prev[j]) / dt
                s1 += c * 2.0 * rr / (R2 - rr * rr) / dt
                s2 += (c / dt) ** 2 * 2.0 * (R2 + rr * rr) / (R2 - rr * rr) ** 2
            if pt.cp is not None:
                cp = pt.cp[j]
                dp = pt.D[j] + cp * u
                s1 += cp * 2.0 * dp / (L2 - dp * dp)
                s2 += cp * cp * 2.0 * (L2 + dp * dp) / (L2 - dp * dp) ** 2
        return 2.0 * w + 1.0 + rho_h * (s2 * du * du + s1 * d2u)

    def start(self, s, kappa: float, kappa_dot: float, x, theta2_hat, theta3_hat,
              phi: float):
        """(kappa_h, rho_h, evaluation) at t = 0: kappa_h(0) = kappa_h0, rho_h(0) = rho0.

        kappa_h0 = 0 (chosen; not the slow manifold, unlike the prefilter's kappa,
        hypersonic.laws.guidance.AdaptiveGuidance.start): the filter starts with zero
        jerk, so law (3)'s command at t = 0 is the one of the fixed filter at rest
        (the trim's, on a trim start), and the first step's rate barrier is taken
        from it. The slow manifold at t = 0 has no rate term to weigh (there is no
        command before it) and puts kappa_h where the position barrier alone
        wants it: a jerk step whose first-step rate no kappa_h can then undo
        (the h_ref'' it builds is in the filter's state)."""
        p = self.p
        pt = self.law_point(s, kappa, kappa_dot, x, theta2_hat, theta3_hat, phi)
        k = p.kappa_h0
        inside = math.isfinite(self.barrier(pt, k))
        return k, p.rho0, self._evaluation(pt, k, 0.0, p.rho0, 0.0, math.nan, None, None, inside)

    def advance(self, s, kappa: float, kappa_dot: float, kappa_h: float, rho_h: float,
                last: Evaluation, x, theta2_hat, theta3_hat, phi: float, dt: float):
        """(kappa_h, rho_h, evaluation) after a step dt: s the reference's state after
        it (advanced with kappa_h held), last the previous evaluation (its delta is
        delta_prev, its b_h the barrier then); 1. rho_h by the exponential Euler step
        at the held kappa_h, 2. kappa_h by the proximal (backward-Euler) step."""
        pt = self.law_point(s, kappa, kappa_dot, x, theta2_hat, theta3_hat, phi)
        prev = last.delta
        b_held = self.barrier(pt, kappa_h, prev, dt)
        l0, r_dot = math.nan, 0.0
        if math.isfinite(b_held) and math.isfinite(last.b_h) and last.rate[0] == last.rate[0]:
            l0 = (b_held - last.b_h) / dt
            r_dot = rho_rate(rho_h, b_held, l0, (), (), (), (), self.p.eps2)
            rho_h = rho_h * math.exp(max(dt * r_dot / rho_h, RHO_LOG_STEP_MIN))
        k, inside = self.proximal_step(kappa_h, dt, rho_h, pt, prev, dt)
        return k, rho_h, self._evaluation(pt, k, (k - kappa_h) / dt, rho_h, r_dot, l0, prev,
                                          dt, inside)

    def _evaluation(self, pt, k, k_dot, rho_h, r_dot, l0, prev, dt, inside) -> Evaluation:
        d = self.deflections(pt, k)
        if prev is None:
            b = self.barrier(pt, k) if inside else math.inf
            rate = (math.nan, math.nan)
            lk = self.l_kappa(pt, k) if inside else math.nan
        else:
            b = self.barrier(pt, k, prev, dt) if inside else math.inf
            rate = ((d[0] - prev[0]) / dt, (d[1] - prev[1]) / dt)
            lk = self.l_kappa(pt, k, prev, dt) if inside else math.nan
        inside = inside and math.isfinite(b)
        return Evaluation(k, rho_h, k_dot, r_dot, b, l0, lk, d, rate, inside)


def _quadratic_roots(a: float, b: float, c: float) -> tuple:
    """The real roots of a x^2 + b x + c (a may be 0)."""
    if a == 0.0:
        return () if b == 0.0 else (-c / b,)
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return ()
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    return (q / a, c / q) if q != 0.0 else (0.0,)


def _minimise(f, lo: float, hi: float, k0: float, df=None):
    """The minimiser of f over [lo, hi] (f may be inf): the best of a grid of GRID
    intervals and k0, refined by golden section on its neighbouring intervals,
    then (df: f's derivative) polished by secant steps on df = 0 that stay in the
    final bracket (golden section alone resolves a minimum only to about
    sqrt(machine epsilon) relative); None if f is inf everywhere it was evaluated."""
    step = (hi - lo) / GRID
    pts = [lo + i * step for i in range(GRID + 1)]
    vals = [f(k) for k in pts]
    i = min(range(len(vals)), key=vals.__getitem__)
    best_k, best_v = pts[i], vals[i]
    k0 = lo if k0 < lo else hi if k0 > hi else k0
    v0 = f(k0)
    if v0 < best_v:
        best_k, best_v = k0, v0
        i = min(int((k0 - lo) / step), GRID)
    if math.isinf(best_v):
        return None
    a, b = pts[max(i - 1, 0)], pts[min(i + 1, GRID)]
    if best_k == k0 and not a <= k0 <= b:
        a, b = max(lo, k0 - step), min(hi, k0 + step)
    a0, b0 = a, b
    c = b - _INV_PHI * (b - a)
    d = a + _INV_PHI * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(GOLDEN):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - _INV_PHI * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _INV_PHI * (b - a)
            fd = f(d)
    for k, v in ((c, fc), (d, fd)):
        if v < best_v:
            best_k, best_v = k, v
    span = 1e-6 * (b0 - a0)   # golden section is off by ~sqrt(eps) of f's curvature scale
    k1, k2 = max(a0, best_k - span), min(b0, best_k + span)
    if df is not None and k1 < best_k < k2 and math.isfinite(f(k1)) and math.isfinite(f(k2)):
        a, b = k1, k2
        g1, g2 = df(k1), df(k2)
        for _ in range(POLISH):
            if not g1 < 0.0 < g2 or g2 == g1:
                break
            k = k2 - g2 * (k2 - k1) / (g2 - g1)
            if not a < k < b:
                break
            g = df(k)
            if g < 0.0:
                k1, g1 = k, g
                g2 *= 0.5   # Illinois: a kept end's value halved, so both ends move
            else:
                k2, g2 = k, g
                g1 *= 0.5
            best_k = k
            if g == 0.0 or k2 - k1 <= 1e-15 * max(1.0, abs(k)):
                break
    return best_k
