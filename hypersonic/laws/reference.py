"""The reference generator: prefilter (6), alpha_ref filter, h_ref at constant qbar.

State s = STATE (layout kept stable; the adaptive guidance appends kappa, rho):

    V_ref                      prefilter (6): V_ref_dot = -kappa (V_ref - V_inf)
    h_ref, h_ref_dot, h_ref_ddot   third-order command filter on h_c(V_ref)
    alpha_ref, alpha_ref_dot   second-order filter of the alpha step (seed Sec. IV)

Signals (what the controller reads) = SIGNALS: V_ref and its first two
derivatives, h_ref and its first three, alpha_ref and its first two.

Why a command filter on h_ref (reading-the-paper.md, point 4). The controller
needs gamma_cmd_dot and Q_cmd_dot, i.e. h_ref up to its third derivative. The
seed's algebraic law h_c = h0 + hs [ln(rho0 V_ref^2) - ln(2 qbar*)] inherits the
kink of the first-order V_ref at t = 0: its first derivative jumps and its
second is impulsive, and analytic derivatives beyond the second would need
kappa_ddot once kappa is adapted (10). Instead h_c(V_ref) drives a linear filter
with a triple pole at -omega_h,

    h_ref''' = omega_h^3 (h_c - h_ref) - 3 omega_h^2 h_ref' - 3 omega_h h_ref'',

whose first three derivatives are bounded and continuous whatever kappa(t)
does (h_c is continuous), and which needs V_ref only. The price is a lag:
for a ramp h_c' the filtered h_ref trails h_c by 3 h_c' / omega_h, i.e. qbar
departs from qbar* by qbar* 3 h_c' / (omega_h hs) (docs/controller.md).
Critically damped (no overshoot: a command filter must not overshoot).

V_ref_ddot = -kappa_dot (V_ref - V_inf) - kappa V_ref_dot (reading-the-paper.md,
point 3): kappa_dot is an argument (zero with kappa fixed).

Plain floats and tuples (runs every communication step).
"""
from __future__ import annotations

import math

from .. import compiled
from ..vehicle.atmosphere import altitude
from ..integrate import substeps
from . import reference_kernel
from .reference_kernel import _accel, _jerk  # noqa: F401 - the filters' laws (hedging)

STATE = ("V_ref", "h_ref", "h_ref_dot", "h_ref_ddot", "alpha_ref", "alpha_ref_dot")
SIGNALS = ("V_ref", "V_ref_dot", "V_ref_ddot", "h_ref", "h_ref_dot", "h_ref_ddot",
           "h_ref_dddot", "alpha_ref", "alpha_ref_dot", "alpha_ref_ddot")
N_STATE = len(STATE)

# Substeps of the h_ref filter (chosen tolerance). V_ref is exact (advance), but
# h_c(V_ref(t)) drives the filter and changes on the time scale 1/kappa. RK4
# samples that input like Simpson's rule, whose error on
# u(t) = h_c(V_inf) + D exp(-kappa t) over a substep h is h^5 kappa^4 D / 2880;
# in the filter's h_ref_ddot that is omega_h^3 h (kappa h)^4 D / 2880, with
# D = |h_c(V_ref) - h_c(V_inf)|. advance takes enough substeps to keep this
# bound below H_DDOT_TOL per communication step. In the seed's guided climb
# kappa grows only once V_ref is near V_inf (D -> 0), so one substep per
# communication step suffices almost everywhere; a large kappa far from V_inf
# (the first simulation: kappa = 75 from V_ref - V_inf = -1500 ft/s) asks many in
# the first steps, where the input changes fastest.
H_DDOT_TOL = 1e-9  # ft/s^2


class Reference:
    """Reference generator with fixed filter parameters (see the module doc).

    V_inf [ft/s], qbar_star [psf], alpha_star [rad] (final set-point),
    omega_h [rad/s] (h_ref filter), omega_a [rad/s], zeta_a (alpha filter).
    """

    __slots__ = ("V_inf", "qbar_star", "alpha_star", "omega_h", "omega_a", "zeta_a")

    def __init__(self, V_inf: float, qbar_star: float, alpha_star: float,
                 omega_h: float, omega_a: float, zeta_a: float):
        if min(V_inf, qbar_star, omega_h, omega_a, zeta_a) <= 0.0:
            raise ValueError("V_inf, qbar_star, omega_h, omega_a, zeta_a must be positive")
        self.V_inf, self.qbar_star, self.alpha_star = float(V_inf), float(qbar_star), float(alpha_star)
        self.omega_h, self.omega_a, self.zeta_a = float(omega_h), float(omega_a), float(zeta_a)

    @staticmethod
    def load_kernels() -> bool:
        """Step the filters with the compiled kernel from now on, in every Reference
        of the process (hypersonic.compiled; the same numbers)."""
        return compiled.load(reference_kernel)

    def h_command(self, V_ref: float) -> float:
        """The seed's h_ref law: altitude of qbar_star at V_ref [ft]."""
        return altitude(self.qbar_star, V_ref)

    def initial_state(self, V0: float, alpha0: float, h0: float | None = None) -> tuple[float, ...]:
        """At rest on the initial set-point (V0, h0, alpha0); h0 None: h_c(V0) (the
        plant's initial altitude when it starts at qbar_star; a climb that also
        changes qbar starts h_ref at the plant's altitude instead)."""
        h = self.h_command(V0) if h0 is None else float(h0)
        return (float(V0), h, 0.0, 0.0, float(alpha0), 0.0)

    def _h_jerk(self, s, omega_h: float | None = None) -> float:
        w = self.omega_h if omega_h is None else omega_h
        return _jerk(w * w * w, 3.0 * w * w, 3.0 * w, self.h_command(s[0]), s[1], s[2], s[3])

    def _alpha_accel(self, s) -> float:
        w = self.omega_a
        return _accel(w * w, 2.0 * self.zeta_a * w, self.alpha_star, s[4], s[5])

    def rates(self, s, kappa: float) -> tuple[float, ...]:
        """ds/dt of STATE at gain kappa."""
        return (-kappa * (s[0] - self.V_inf), s[2], s[3], self._h_jerk(s),
                s[5], self._alpha_accel(s))

    def signals(self, s, kappa: float, kappa_dot: float = 0.0,
                omega_h: float | None = None) -> tuple[float, ...]:
        """SIGNALS at state s, gain kappa and its rate kappa_dot; omega_h: the h_ref
        filter's bandwidth at this instant (None: the fixed self.omega_h; a
        variable bandwidth kappa_h is hypersonic.laws.deflection_guidance's)."""
        v_dot = -kappa * (s[0] - self.V_inf)
        v_ddot = -kappa_dot * (s[0] - self.V_inf) - kappa * v_dot
        return (s[0], v_dot, v_ddot, s[1], s[2], s[3], self._h_jerk(s, omega_h),
                s[4], s[5], self._alpha_accel(s))

    def advance(self, s, kappa: float, dt: float, h_max: float,
                omega_h: float | None = None) -> tuple[float, ...]:
        """s after dt with kappa (and the h_ref filter's bandwidth omega_h; None: the
        fixed self.omega_h) held.

        V_ref is the exact solution of (6), V_inf + (V_ref - V_inf) exp(-kappa t).
        The h_ref and alpha_ref filters take equal RK4 substeps of at most h_max
        (more if H_DDOT_TOL asks), with h_c(V_ref(t)) evaluated at the exact
        V_ref of each stage time (RK4 for a time-varying input): the substeps are
        reference_kernel.filters, which runs every communication step.
        """
        V_inf, qbar_star = self.V_inf, self.qbar_star
        w = self.omega_h if omega_h is None else omega_h
        w3, w2_3, w_3 = w * w * w, 3.0 * w * w, 3.0 * w
        wa = self.omega_a
        wa2, wa_2z, a_star = wa * wa, 2.0 * self.zeta_a * wa, self.alpha_star
        n = substeps(dt, h_max)
        e0 = s[0] - V_inf
        if kappa != 0.0 and e0 != 0.0:
            D = abs(self.h_command(s[0]) - self.h_command(V_inf))
            kd2 = kappa * kappa * dt * dt
            bound = w3 * dt * kd2 * kd2 * D / 2880.0    # the Simpson bound with one substep
            if bound > H_DDOT_TOL:
                n = max(n, math.ceil((bound / H_DDOT_TOL) ** 0.2))
        # the substeps: reference_kernel.filters, compiled once loaded (load_kernels)
        hr, hr1, hr2, ar, ar1 = reference_kernel.filters(e0, s[1], s[2], s[3], s[4], s[5],
                                                         kappa, dt, n, V_inf, qbar_star, w3,
                                                         w2_3, w_3, wa2, wa_2z, a_star)
        return (V_inf + e0 * math.exp(-kappa * dt), hr, hr1, hr2, ar, ar1)
