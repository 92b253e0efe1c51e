"""The robust adaptive inner-loop controller of the seed, eqs. (3)-(4).

Control law (3), certainty equivalence on the design model (2):

    Phi   = [-k_V V~ - th1^T Psi1 + V_ref_dot] / (th1^T B1)
    delta = B_a^-1 [-k_gamma gamma~ - th2^T Psi2(x, Phi) + gamma_cmd_dot;
                    -k_Q     Q~     - th3^T Psi3(x, Phi) + Q_cmd_dot]

with th_i the estimates, B_a = [th2^T B2; th3^T B3], and the commanded
trajectories (reading-the-paper.md, point 1)

    gamma_cmd = gamma_ref - k_h (h - h_ref) / V_ref
    Q_cmd     = -k_theta (theta - theta_ref) + Q_ref
    gamma_ref = h_ref_dot / V_ref,  theta_ref = alpha_ref + gamma_ref,
    Q_ref = theta_ref_dot.

Update laws (4): th_i_dot = Proj{Gamma_i [Psi_i + B_i u] e_i + v_i}, with
e = (V~, gamma~, Q~) and v3 = 0. Gamma_i is diagonal (a tuple of its entries).

Projection (the seed asks for a "smooth parameter projection onto convex sets
Theta_i"): each Theta_i is a box around the nominal parameters, and the
operator is the Pomet-Praly / Lavretsky projection (Pomet & Praly, IEEE TAC
37(6), 1992; Lavretsky & Wise, Robust and Adaptive Control, Springer 2013,
Sec. 11.4), applied component by component, which is exact for a box and a
diagonal Gamma:

    f_j = ((1 + eps) d_j^2 - r_j^2) / (eps r_j^2),   d_j = th_j - c_j,
    Proj_j(y) = y_j (1 - f_j)   if f_j > 0 and y_j d_j > 0,   else y_j.

f_j = 0 on the inner box |d_j| = r_j / sqrt(1 + eps), f_j = 1 on the box
|d_j| = r_j, where the outward rate vanishes. The operator is continuous and
locally Lipschitz (not C^1), keeps th_j in the box, and for a true parameter in
the inner box gives (th - th_hat)^T Gamma^-1 (Proj(y) - y) >= 0: the three
properties the seed's Lyapunov argument uses ("the properties of the smooth
parameter projection").

Plain floats and tuples: this runs every communication step.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import compiled
from . import controller_kernel
from .design_model import (B2C_AT, B2E_AT, B3C_AT, B3E_AT, P1, P2, deflection_drag_coefficients,
                           deflection_drag_rate, dot, regressor_parts, regressors, theta_true,
                           with_phi)
from ..params import ENVELOPE, PHI_0, PHI_1, perturbed
from ..vehicle.atmosphere import qbar as dynamic_pressure

_NO_V1, _NO_V2 = (0.0,) * P1, (0.0,) * P2   # the kernel's placeholders for v = None


class Box(NamedTuple):
    """Theta_i = {th : |th_j - center_j| <= half_width_j}; eps: boundary-layer width."""
    center: tuple[float, ...]
    half_width: tuple[float, ...]
    eps: float


def box_around(nominal, relative: float, eps: float) -> Box:
    """The box nominal_j (1 +- relative) (every nominal component is nonzero)."""
    if any(v == 0.0 for v in nominal):
        raise ValueError("box_around needs nonzero nominal components")
    return Box(tuple(nominal), tuple(relative * abs(v) for v in nominal), eps)


def project(theta_hat, y, box: Box) -> tuple[float, ...]:
    """Proj_{theta_hat in box}(y), component by component (module docstring)."""
    eps = box.eps
    # f is evaluated only where y_j d_j > 0 (walrus keeps it one C-level pass)
    return tuple([yj * (1.0 - f) if yj * (d := th - c) > 0.0
                  and (f := ((1.0 + eps) * d * d - r * r) / (eps * r * r)) > 0.0 else yj
                  for th, yj, c, r in zip(theta_hat, y, box.center, box.half_width)])


def clip_to(theta_hat, box: Box) -> tuple[float, ...]:
    """theta_hat clipped into the box (guards a finite integration step only)."""
    return _clip_between(theta_hat, *box_bounds(box))


def box_bounds(box: Box) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(lower, upper) corners of the box."""
    return (tuple([c - r for c, r in zip(box.center, box.half_width)]),
            tuple([c + r for c, r in zip(box.center, box.half_width)]))


def _clip_between(values, lower, upper) -> tuple[float, ...]:
    """min(max(v, lo), hi) per component (NaN stays NaN, as with min/max)."""
    return tuple([lo if v < lo else hi if v > hi else v
                  for v, lo, hi in zip(values, lower, upper)])


# --- v1's step rule (hypersonic.params.V1_BOUNDARY_FRACTION), shared by the guidance
# and the controller: a step may cover at most `fraction` of Phi's distance to each bound
def fraction_bounds(phi: float, lower: float, upper: float, fraction: float) -> tuple[float, float]:
    """(lo, hi): the next Phi must stay in [lo, hi] to keep (1 - fraction) of the
    distance of phi to lower and to upper."""
    keep = 1.0 - fraction
    return lower + keep * (phi - lower), upper - keep * (upper - phi)


def largest_share(ok, halvings: int) -> float:
    """The largest lambda in [0, 1] with ok(lambda), by bisection, for a caller that
    knows ok(1) is false: 0 if ok(0) is false too."""
    if not ok(0.0):
        return 0.0
    a, b = 0.0, 1.0
    for _ in range(halvings):
        m = 0.5 * (a + b)
        if ok(m):
            a = m
        else:
            b = m
    return a


def adaptation_rate(theta_hat, regressor, error: float, gamma, v, box: Box):
    """Proj{Gamma [Psi + B u] e + v}: one line of the update law (4)."""
    if v is None:
        y = [g * r * error for g, r in zip(gamma, regressor)]
    else:
        y = [g * r * error + vj for g, r, vj in zip(gamma, regressor, v)]
    return project(theta_hat, y, box)


# --- velocity loop -----------------------------------------------------------
def phi_from_regressors(theta1_hat, psi1, b1, V: float, V_ref: float, V_ref_dot: float,
                        k_V: float) -> float:
    """First line of (3) from precomputed Psi1, B1."""
    return (-k_V * (V - V_ref) - dot(theta1_hat, psi1) + V_ref_dot) / dot(theta1_hat, b1)


def phi_command(theta1_hat, x, V_ref: float, V_ref_dot: float, k_V: float) -> float:
    """Phi of eq. (3), first line, at plant state x = (V, h, gamma, theta, Q, ...)."""
    psi1, b1 = regressors(x, 0.0)[:2]  # Psi1, B1 do not depend on Phi
    return phi_from_regressors(theta1_hat, psi1, b1, x[0], V_ref, V_ref_dot, k_V)


# --- commanded trajectories ----------------------------------------------------
def commands(x, ref, k_h: float, k_theta: float) -> tuple[float, float, float, float, float]:
    """(gamma_cmd, gamma_cmd_dot, theta_ref, Q_cmd, Q_cmd_dot) at state x.

    ref = reference.SIGNALS: (V_ref, V_ref', V_ref'', h_ref, h_ref', h_ref'',
    h_ref''', alpha_ref, alpha_ref', alpha_ref'').
    """
    V, h, gamma, theta, Q = x[0], x[1], x[2], x[3], x[4]
    vr, vr1, vr2, hr, hr1, hr2, hr3, ar, ar1, ar2 = ref
    iv = 1.0 / vr
    w = vr1 * iv                                   # V_ref' / V_ref
    g_ref = hr1 * iv                               # gamma_ref = h_ref' / V_ref
    g_ref1 = (hr2 - hr1 * w) * iv
    g_ref2 = (hr3 - 2.0 * hr2 * w - hr1 * vr2 * iv + 2.0 * hr1 * w * w) * iv
    h_err = h - hr
    g_cmd = g_ref - k_h * h_err * iv
    g_cmd1 = g_ref1 - k_h * (V * math.sin(gamma) - hr1) * iv + k_h * h_err * w * iv
    th_ref = ar + g_ref
    q_ref, q_ref1 = ar1 + g_ref1, ar2 + g_ref2
    q_cmd = -k_theta * (theta - th_ref) + q_ref
    q_cmd1 = -k_theta * (Q - q_ref) + q_ref1
    return g_cmd, g_cmd1, th_ref, q_cmd, q_cmd1


# --- surface law -----------------------------------------------------------------
def delta_from_regressors(theta2_hat, theta3_hat, r, rhs2: float, rhs3: float):
    """(delta_c, delta_e) = B_a^-1 [rhs2 - th2^T Psi2; rhs3 - th3^T Psi3], r = regressors(x, Phi)."""
    a11, a12 = dot(theta2_hat, r[3]), dot(theta2_hat, r[4])
    a21, a22 = dot(theta3_hat, r[6]), dot(theta3_hat, r[7])
    c2 = rhs2 - dot(theta2_hat, r[2])
    c3 = rhs3 - dot(theta3_hat, r[5])
    det = a11 * a22 - a12 * a21
    return (a22 * c2 - a12 * c3) / det, (a11 * c3 - a21 * c2) / det


def _surface_regressor(psi, bc, be, delta):
    """Psi_i + B_i delta: the regressor of update law (4) for theta2 or theta3."""
    dc, de = delta
    return tuple([p + c * dc + e * de for p, c, e in zip(psi, bc, be)])


# --- the two above on the design model's sparsity (hot path) ----------------------
# B2's and B3's deflection columns have one nonzero entry each (design_model.B2C_AT
# ...), so their dot products with an estimate are one product, and Psi_i + B_i delta
# changes two entries of Psi_i. The same values to the bit: every dropped term is
# theta_j * 0.0 or 0.0 * delta, a signed zero, and adding a zero to a nonzero sum
# changes nothing (tests/test_controller.py checks both pairs agree bit for bit).
def delta_from_parts(theta2_hat, theta3_hat, r, rhs2: float, rhs3: float):
    """delta_from_regressors, reading only the nonzero entries of B2, B3."""
    a11, a12 = theta2_hat[B2C_AT] * r[3][B2C_AT], theta2_hat[B2E_AT] * r[4][B2E_AT]
    a21, a22 = theta3_hat[B3C_AT] * r[6][B3C_AT], theta3_hat[B3E_AT] * r[7][B3E_AT]
    c2 = rhs2 - dot(theta2_hat, r[2])
    c3 = rhs3 - dot(theta3_hat, r[5])
    det = a11 * a22 - a12 * a21
    return (a22 * c2 - a12 * c3) / det, (a11 * c3 - a21 * c2) / det


def _surface_regressor_at(psi, bc, be, delta, ic: int, ie: int):
    """_surface_regressor when bc, be are zero except at ic, ie."""
    w = list(psi)
    w[ic] += bc[ic] * delta[0]
    w[ie] += be[ie] * delta[1]
    return tuple(w)


# --- the whole inner loop ----------------------------------------------------------
class Gains(NamedTuple):
    k_V: float
    k_h: float
    k_gamma: float
    k_theta: float
    k_Q: float


class Evaluation(NamedTuple):
    """Everything one evaluation of law (3) produces at one instant."""
    Phi: float          # applied (saturated if the law saturates)
    delta_c: float
    delta_e: float
    Phi_cmd: float      # law (3) before saturation
    delta_c_cmd: float
    delta_e_cmd: float
    V_tilde: float
    h_tilde: float
    gamma_tilde: float
    theta_tilde: float
    Q_tilde: float
    gamma_cmd: float
    Q_cmd: float
    reg1: tuple         # Psi1 + B1 Phi, Psi2 + B2 delta, Psi3 + B3 delta (applied inputs)
    reg2: tuple
    reg3: tuple


def normalized_gamma(scale: float, nominal) -> tuple[float, ...]:
    """Diagonal Gamma_j = scale * nominal_j^2: equal adaptation speed of every
    parameter relative to its nominal value (theta_j / nominal_j)."""
    return tuple(scale * v * v for v in nominal)


def _clip(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else hi if value > hi else value


class InnerLoop:
    """Law (3) and update laws (4) with fixed gains, Gamma_i, sets Theta_i.

    limits: ((Phi_min, Phi_max), (dc_min, dc_max), (de_min, de_max)) for the
    static saturation, or None for none.
    """

    __slots__ = ("gains", "gamma", "boxes", "limits", "bounds", "_memo", "drag", "_kernel",
                 "_warmup")

    # Fixed-point passes Phi -> delta -> deflection drag -> Phi with the deflection
    # drag in the design model (chosen; the reason: controller_kernel.DRAG_PASSES)
    DRAG_PASSES, DRAG_TOL = controller_kernel.DRAG_PASSES, controller_kernel.DRAG_TOL

    def __init__(self, gains: Gains, gamma, boxes, limits=None, deflection_drag=None):
        """deflection_drag: None (the seed's design model, D = qbar S C_D(alpha)) or
        design_model.deflection_drag_coefficients of the nominal vehicle: law (3)
        then adds the known term deflection_drag_rate to the design model's V_dot."""
        self.drag = None if deflection_drag is None else tuple(deflection_drag)
        self.gains = Gains(*gains)
        self.gamma = tuple(tuple(g) for g in gamma)
        self.boxes = tuple(boxes)
        self.limits = limits
        self.bounds = tuple(box_bounds(b) for b in self.boxes)
        self._memo = ((), (), None)
        # law (3) and update (4) by the readable methods until the process has run
        # long enough (hypersonic.compiled.due), then by controller_kernel's
        self._kernel = None   # (constants, law 3's results, the estimates' results)
        self._warmup = True
        if compiled.loaded(controller_kernel) or compiled.ready(controller_kernel):
            self.load_kernels()

    def load_kernels(self) -> None:
        """Evaluate law (3) and update (4) with the compiled kernels from now on (where
        they compile: hypersonic.compiled); the same numbers as the readable methods."""
        self._warmup = False
        sizes = tuple(len(g) for g in self.gamma)
        # the kernels are for the design model's theta1..3 (design_model.P1..P3); a loop
        # of other sizes (a test's toy) keeps the readable methods
        if sizes == controller_kernel.SIZES and compiled.load(controller_kernel):
            self._kernel = (self.kernel_constants(), np.zeros(controller_kernel.N_RESULTS),
                            np.zeros(controller_kernel.N_THETA))

    def kernel_constants(self):
        """The constants of controller_kernel's functions, in its layout."""
        k = controller_kernel
        c = np.zeros(k.N_CONSTANTS)
        c[k.K_V:k.K_Q + 1] = self.gains
        if self.limits is not None:
            c[k.HAS_LIMITS] = 1.0
            c[k.LIMITS:k.LIMITS + 6] = [v for pair in self.limits for v in pair]
        if self.drag is not None:
            c[k.HAS_DRAG] = 1.0
            c[k.DRAG:k.DRAG + 4] = self.drag
        for i, (start, size) in enumerate(zip(k.STARTS, k.SIZES)):
            at = slice(start, start + size)
            box, (lower, upper) = self.boxes[i], self.bounds[i]
            c[k.GAMMA:][at], c[k.CENTER:][at], c[k.HALF:][at] = \
                self.gamma[i], box.center, box.half_width
            c[k.LOWER:][at], c[k.UPPER:][at] = lower, upper
            c[k.EPS + i] = box.eps
        return c

    def _prepared(self, x, ref):
        """(regressor parts, commands) at (x, ref): what evaluate() computes without
        the estimates. The last pair is kept: a sampled-data step evaluates the law
        twice at the same inputs (before and after its update of the estimates)."""
        mx, mref, prep = self._memo
        if mx == x and mref == ref:
            return prep
        prep = (regressor_parts(x), commands(x, ref, self.gains.k_h, self.gains.k_theta))
        self._memo = (tuple(x), tuple(ref), prep)
        return prep

    def evaluate(self, x, ref, theta, regressors: bool = True, applied=None) -> Evaluation:
        """Law (3) at plant state x, reference signals ref, estimates theta (the
        compiled kernel once loaded, else evaluate_readable: the same numbers)."""
        if self._kernel is None:
            return self.evaluate_readable(x, ref, theta, regressors, applied)
        c, out, _ = self._kernel
        V, h = x[0], x[1]
        with_applied = applied is not None
        pa, dca, dea = applied if with_applied else (0.0, 0.0, 0.0)
        controller_kernel.evaluate(V, h, x[2], x[3], x[4], tuple(ref), tuple(theta[0]),
                                   tuple(theta[1]), tuple(theta[2]), dynamic_pressure(h, V),
                                   with_applied, pa, dca, dea, bool(regressors), c, out)
        r = out.tolist()
        k = controller_kernel
        if not regressors:
            return Evaluation(*r[:k.N_SCALARS], None, None, None)
        return Evaluation(*r[:k.N_SCALARS], tuple(r[k.REG1:k.REG2]), tuple(r[k.REG2:k.REG3]),
                          tuple(r[k.REG3:k.N_RESULTS]))

    def evaluate_readable(self, x, ref, theta, regressors: bool = True,
                          applied=None) -> Evaluation:
        """Law (3) at plant state x, reference signals ref, estimates theta.

        regressors=False leaves reg1..reg3 (what the update laws need) as None: an
        evaluation made only for its outputs. applied: None (the seed's law), or the
        inputs (Phi, delta_c, delta_e) the plant applies (after a limiter or
        actuators the law does not model): the delta law's thrust terms Psi2, Psi3
        and the regressors of the update laws (4) are then evaluated at them, as
        pseudo-control hedging's adaptive element is (Johnson and Calise;
        docs/hedging.md), instead of at the law's own Phi, delta."""
        k_V, k_h, k_gamma, k_theta, k_Q = self.gains
        th1, th2, th3 = theta
        V_ref, V_ref_dot = ref[0], ref[1]
        parts, (g_cmd, g_cmd1, th_ref, q_cmd, q_cmd1) = self._prepared(x, ref)
        phi_c = phi_from_regressors(th1, parts[0], parts[1], x[0], V_ref, V_ref_dot, k_V)
        phi = phi_c if self.limits is None else _clip(phi_c, *self.limits[0])
        r = with_phi(parts, phi if applied is None else applied[0])
        e_g, e_q = x[2] - g_cmd, x[4] - q_cmd
        dc_c, de_c = delta_from_parts(th2, th3, r, -k_gamma * e_g + g_cmd1,
                                      -k_Q * e_q + q_cmd1)
        if self.drag is not None:   # Phi with the deflection drag of the delta it gives
            for _ in range(self.DRAG_PASSES):
                d1 = deflection_drag_rate(parts[9], (dc_c, de_c), self.drag)
                previous = phi_c
                phi_c = phi_from_regressors(th1, parts[0], parts[1], x[0], V_ref,
                                            V_ref_dot - d1, k_V)
                phi = phi_c if self.limits is None else _clip(phi_c, *self.limits[0])
                r = with_phi(parts, phi if applied is None else applied[0])
                dc_c, de_c = delta_from_parts(th2, th3, r, -k_gamma * e_g + g_cmd1,
                                              -k_Q * e_q + q_cmd1)
                if abs(phi_c - previous) <= self.DRAG_TOL * max(1.0, abs(phi_c)):
                    break
        dc, de = dc_c, de_c
        if self.limits is not None:
            dc, de = _clip(dc_c, *self.limits[1]), _clip(de_c, *self.limits[2])
        if regressors:
            pa, da = (phi, (dc, de)) if applied is None else (applied[0], applied[1:])
            reg1 = tuple([p + b * pa for p, b in zip(r[0], r[1])])
            reg2 = _surface_regressor_at(r[2], r[3], r[4], da, B2C_AT, B2E_AT)
            reg3 = _surface_regressor_at(r[5], r[6], r[7], da, B3C_AT, B3E_AT)
        else:
            reg1 = reg2 = reg3 = None
        return Evaluation(phi, dc, de, phi_c, dc_c, de_c, x[0] - V_ref, x[1] - ref[3], e_g,
                          x[3] - th_ref, e_q, g_cmd, q_cmd, reg1, reg2, reg3)

    def rates(self, ev: Evaluation, theta, v1=None, v2=None):
        """(th1_dot, th2_dot, th3_dot) of the update laws (4)."""
        g1, g2, g3 = self.gamma
        b1, b2, b3 = self.boxes
        return (adaptation_rate(theta[0], ev.reg1, ev.V_tilde, g1, v1, b1),
                adaptation_rate(theta[1], ev.reg2, ev.gamma_tilde, g2, v2, b2),
                adaptation_rate(theta[2], ev.reg3, ev.Q_tilde, g3, None, b3))

    def advance(self, theta, ev: Evaluation, dt: float, v1=None, v2=None):
        """Estimates after dt with the plant's signals held (the compiled kernel once
        loaded, else advance_readable: the same numbers)."""
        if self._warmup and compiled.due():
            self.load_kernels()
        if self._kernel is None:
            return self.advance_readable(theta, ev, dt, v1, v2)
        c, _, out = self._kernel
        controller_kernel.advance(tuple(theta[0]), tuple(theta[1]), tuple(theta[2]), ev.reg1,
                                  ev.reg2, ev.reg3, ev.V_tilde, ev.gamma_tilde, ev.Q_tilde, dt,
                                  _NO_V1 if v1 is None else tuple(v1),
                                  _NO_V2 if v2 is None else tuple(v2),
                                  v1 is not None, v2 is not None, c, out)
        r = out.tolist()
        return tuple(r[:P1]), tuple(r[P1:P1 + P2]), tuple(r[P1 + P2:])

    def advance_readable(self, theta, ev: Evaluation, dt: float, v1=None, v2=None):
        """Estimates after dt with the plant's signals held (sampled-data update:
        forward Euler, then clipped into Theta_i so a finite step cannot leave it)."""
        return tuple([tuple([lo if (v := a + dt * b) < lo else hi if v > hi else v
                             for a, b, lo, hi in zip(th, rate, lower, upper)])
                      for th, rate, (lower, upper) in zip(theta, self.rates(ev, theta, v1, v2),
                                                          self.bounds)])


# --- defaults (chosen; justified in docs/controller.md) -----------------------------
NOMINAL = theta_true(perturbed())  # theta of the nominal vehicle: centre of Theta_i
# Gains: rigid closed-loop eigenvalues are exactly -k_V, -k_h, -k_gamma, -k_theta,
# -k_Q (error dynamics (5) are triangular). k_Q = 5 1/s: a quarter of the first
# bending frequency (21.17 rad/s), which the design model leaves out; k_theta = 2
# 1/s below it (cascade Q_cmd from theta~); k_gamma = 0.5 1/s: slow, because gamma
# is steered by direct lift only (alpha is held) and the deflections must stay
# small; k_h = 0.2 1/s below k_gamma (cascade gamma_cmd from h~); k_V = 0.5 1/s:
# small against the Phi margin to Phi_ch. The figures behind each choice are in
# docs/controller.md, sections 3 and 4.
DEFAULT_GAINS = Gains(k_V=0.5, k_h=0.2, k_gamma=0.5, k_theta=2.0, k_Q=5.0)
# Adaptation scales (Gamma_i = scale_i diag(nominal_i^2), normalized_gamma): the
# pairs (error, estimate) then behave like s^2 + k s + scale sum_j rbar_j^2, rbar_j
# the contribution of parameter j to the rate; the scales are chosen so that these
# pairs are well damped at both ends of the climb (the linearization of
# docs/controller.md, section 4: `python tests/test_controller.py`).
DEFAULT_GAMMA_SCALES = (0.015, 4500.0, 5.0)   # [s^2/ft^2, 1/rad^2, s^2/rad^2]
# Theta_i: boxes nominal (1 +- 0.25). Group multipliers within 0.9..1.1 put each
# true theta_j (a ratio of at most two perturbed groups) within nominal
# [0.9/1.1, 1.1/0.9] = [0.818, 1.222]; with eps = 0.2 the inner box (where the
# projection is inactive) is nominal (1 +- 0.228) and contains them.
DEFAULT_WIDTH, DEFAULT_EPS = 0.25, 0.2
TABLE_I_LIMITS = ((PHI_0, PHI_1), ENVELOPE["delta_c"][:2], ENVELOPE["delta_e"][:2])


# The deflection-drag term's coefficients (nominal vehicle, Parker's C_D^delta).
NOMINAL_DEFLECTION_DRAG = deflection_drag_coefficients(perturbed({"surface_drag": 1.0}))


def make_inner_loop(gains=DEFAULT_GAINS, gamma_scales=DEFAULT_GAMMA_SCALES,
                    widths=(DEFAULT_WIDTH,) * 3, eps=DEFAULT_EPS, saturate=False,
                    deflection_drag: bool = False) -> InnerLoop:
    """The inner loop with Gamma_i = normalized_gamma(scale_i, NOMINAL_i) and boxes
    NOMINAL_i (1 +- width_i); saturate: static Table I limits on Phi, delta;
    deflection_drag: the design model with the nominal deflection drag (default off)."""
    gamma = [normalized_gamma(s, n) for s, n in zip(gamma_scales, NOMINAL)]
    boxes = [box_around(n, w, eps) for n, w in zip(NOMINAL, widths)]
    return InnerLoop(gains, gamma, boxes, TABLE_I_LIMITS if saturate else None,
                     NOMINAL_DEFLECTION_DRAG if deflection_drag else None)
