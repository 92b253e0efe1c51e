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

from .atmosphere import altitude
from .integrate import advance

STATE = ("V_ref", "h_ref", "h_ref_dot", "h_ref_ddot", "alpha_ref", "alpha_ref_dot")
SIGNALS = ("V_ref", "V_ref_dot", "V_ref_ddot", "h_ref", "h_ref_dot", "h_ref_ddot",
           "h_ref_dddot", "alpha_ref", "alpha_ref_dot", "alpha_ref_ddot")
N_STATE = len(STATE)

# Largest kappa * (RK4 substep): chosen, keeps the RK4 error of the exponential
# V_ref below 1e-7 relative per substep ((0.1)^5 / 120).
KAPPA_SUBSTEP = 0.1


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

    def h_command(self, V_ref: float) -> float:
        """The seed's h_ref law: altitude of qbar_star at V_ref [ft]."""
        return altitude(self.qbar_star, V_ref)

    def initial_state(self, V0: float, alpha0: float) -> tuple[float, ...]:
        """At rest on the initial set-point (V0, h_c(V0), alpha0)."""
        return (float(V0), self.h_command(V0), 0.0, 0.0, float(alpha0), 0.0)

    def _h_jerk(self, s) -> float:
        w = self.omega_h
        return w * w * w * (self.h_command(s[0]) - s[1]) - 3.0 * w * w * s[2] - 3.0 * w * s[3]

    def _alpha_accel(self, s) -> float:
        w = self.omega_a
        return w * w * (self.alpha_star - s[4]) - 2.0 * self.zeta_a * w * s[5]

    def rates(self, s, kappa: float) -> tuple[float, ...]:
        """ds/dt of STATE at gain kappa."""
        return (-kappa * (s[0] - self.V_inf), s[2], s[3], self._h_jerk(s),
                s[5], self._alpha_accel(s))

    def signals(self, s, kappa: float, kappa_dot: float = 0.0) -> tuple[float, ...]:
        """SIGNALS at state s, gain kappa and its rate kappa_dot."""
        v_dot = -kappa * (s[0] - self.V_inf)
        v_ddot = -kappa_dot * (s[0] - self.V_inf) - kappa * v_dot
        return (s[0], v_dot, v_ddot, s[1], s[2], s[3], self._h_jerk(s),
                s[4], s[5], self._alpha_accel(s))

    def advance(self, s, kappa: float, dt: float, h_max: float) -> tuple[float, ...]:
        """s after dt with kappa held: RK4, substeps <= h_max and kappa h <= KAPPA_SUBSTEP."""
        if kappa > 0.0:
            h_max = min(h_max, KAPPA_SUBSTEP / kappa)
        return advance(lambda z: self.rates(z, kappa), tuple(s), dt, h_max)

