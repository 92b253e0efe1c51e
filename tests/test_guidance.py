"""The adaptive guidance core (hypersonic.laws.guidance): every partial derivative
against finite differences, the split (8) of b_dot against the actual rate of b
along the design-model closed loop, the update laws (10) against the cost's
actual rate, the stiff kappa step, and set-point feasibility."""
import math
import random

import pytest
from hypothesis import assume, given, settings, strategies as st

from hypersonic import params
from hypersonic.vehicle.atmosphere import altitude, dqbar_dh, dqbar_dV, qbar as qbar_of
from hypersonic.laws.design_model import P1, P2, P3, dot, regressors, rigid_rates, theta_true
from hypersonic.laws.guidance import (B0, GuidanceParams, InfeasibleSetpoint, Sensitivity, barrier,
                                 barrier_gradient, b0_bar, check_setpoints, cost,
                                 kappa_backward_euler, kappa_rate, phi_partials, rho_rate,
                                 sensitivities, steady_state_phi, steady_state_phi_range,
                                 tuning_inputs)
from hypersonic.params import DEG, PHI_0
from hypersonic.vehicle.spline import phi_ch, phi_ch_with_gradient

# the controller's law (3) and its update law (4)
from hypersonic.laws.controller import NOMINAL, Gains, InnerLoop, box_around, phi_command

K_V = 1.0      # test value of the controller's velocity gain [1/s]
GROUPS = [g for g in params.GROUPS if g not in ("surface_drag", "flex")]


def state(V, qbar, gamma, alpha, Q):
    return (V, altitude(qbar, V), gamma, gamma + alpha, Q)


def theta_of(multipliers):
    return theta_true(params.perturbed(multipliers))


multipliers = st.fixed_dictionaries({g: st.floats(0.9, 1.1) for g in GROUPS})
flight = dict(V=st.floats(7600, 10900), qbar=st.floats(300, 2100), gamma=st.floats(-3 * DEG, 3 * DEG),
              alpha=st.floats(-4 * DEG, 4.5 * DEG), Q=st.floats(-5 * DEG, 5 * DEG))


def central(f, x0, h):
    return (f(x0 + h) - f(x0 - h)) / (2 * h)


# --- partials of Phi, Phi_ch, qbar, b ----------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(**flight, m=multipliers, V_ref=st.floats(8000, 11000), V_ref_dot=st.floats(-20, 20))
def test_phi_partials_match_finite_differences(V, qbar, gamma, alpha, Q, m, V_ref, V_ref_dot):
    th1 = theta_of(m)[0]

    def phi(alpha=alpha, gamma=gamma, qbar=qbar, V=V, V_ref=V_ref, V_ref_dot=V_ref_dot):
        # independent variables (alpha, gamma, qbar, V): the altitude follows from qbar, V
        return phi_command(th1, state(V, qbar, gamma, alpha, Q), V_ref, V_ref_dot, K_V)

    p0 = phi()
    got = phi_partials(th1, alpha, gamma, qbar, p0, K_V)
    want = (central(lambda a: phi(alpha=a), alpha, 1e-6),
            central(lambda g: phi(gamma=g), gamma, 1e-6),
            central(lambda q: phi(qbar=q), qbar, 1e-3 * qbar),
            central(lambda v: phi(V=v), V, 1e-2),
            central(lambda v: phi(V_ref=v), V_ref, 1e-2),
            central(lambda v: phi(V_ref_dot=v), V_ref_dot, 1e-3))
    scale = abs(p0) + 1.0
    for name, g, w in zip(("alpha", "gamma", "qbar", "V", "V_ref", "V_ref_dot"), got, want):
        assert g == pytest.approx(w, rel=1e-5, abs=1e-7 * scale / {"qbar": qbar}.get(name, 1.0)), name
    # den = theta1^T B1, and dPhi/dtheta1_hat = -(Psi1 + B1 Phi) / den, entry by entry
    x = state(V, qbar, gamma, alpha, Q)
    psi1, b1 = regressors(x, p0)[:2]
    assert got[6] == pytest.approx(dot(th1, b1), rel=1e-12)
    for i in range(P1):
        def phi_i(t, i=i):
            th = list(th1)
            th[i] = t
            return phi_command(tuple(th), x, V_ref, V_ref_dot, K_V)
        step = 1e-6 * max(abs(th1[i]), 1e-3)
        assert -(psi1[i] + b1[i] * p0) / got[6] == pytest.approx(
            central(phi_i, th1[i], step), rel=1e-5, abs=1e-9 * scale / step), i


@settings(max_examples=200, deadline=None)
@given(**flight)
def test_phi_ch_gradient_matches_finite_differences(V, qbar, gamma, alpha, Q):
    value, d_a, d_q, d_V = phi_ch_with_gradient(alpha, qbar, V)
    assert value == phi_ch(alpha, qbar, V)
    assert d_a == pytest.approx(central(lambda a: phi_ch(a, qbar, V), alpha, 1e-6), rel=1e-5, abs=1e-6)
    assert d_q == pytest.approx(central(lambda q: phi_ch(alpha, q, V), qbar, 1e-5 * qbar), rel=1e-5, abs=1e-10)
    assert d_V == pytest.approx(central(lambda v: phi_ch(alpha, qbar, v), V, 1e-2), rel=1e-5, abs=1e-9)


@given(V=st.floats(7500, 11000), h=st.floats(85000, 135000))
def test_qbar_partials(V, h):
    assert dqbar_dh(h, V) == pytest.approx(central(lambda z: qbar_of(z, V), h, 1.0), rel=1e-7)
    assert dqbar_dV(h, V) == pytest.approx(central(lambda z: qbar_of(h, z), V, 0.1), rel=1e-7)


@given(phi=st.floats(0.051, 1.4), gap=st.floats(1e-3, 1.0))
def test_barrier_gradient_and_domain(phi, gap):
    ch = phi + gap
    b_p, b_c, b_pp = barrier_gradient(phi, ch)
    hp = 1e-5 * min(phi - PHI_0, gap)
    size = 1.0 / (phi - PHI_0) + 1.0 / gap
    assert b_p == pytest.approx(central(lambda p: barrier(p, ch), phi, hp), rel=1e-6, abs=1e-7 * size)
    assert b_c == pytest.approx(central(lambda c: barrier(phi, c), ch, hp), rel=1e-6)
    assert b_pp == pytest.approx(central(lambda p: barrier_gradient(p, ch)[0], phi, hp), rel=1e-6)
    assert barrier(phi, ch) >= b0_bar() if ch <= params.PHI_1 else True
    assert barrier(ch + 1e-9, ch) == math.inf and barrier(PHI_0, ch) == math.inf


def test_b0_bar_positive_over_table_one():
    # the spline's Phi_ch stays below Phi_1 over Table I, so b0_bar bounds b from below
    rng = random.Random(3)
    env = params.ENVELOPE
    worst = max(phi_ch(rng.uniform(*env["alpha"][:2]), rng.uniform(*env["qbar"][:2]),
                       rng.uniform(*env["V"][:2])) for _ in range(3000))
    assert worst < params.PHI_1
    assert b0_bar(B0) > 0.7
    assert barrier(0.5 * (PHI_0 + worst), worst) >= b0_bar(B0)


# --- the split (8): l_0 + l_1^T theta_1 + l_2^T theta_2 + l_kappa kappa_dot = b_dot -------
GAMMA1 = tuple(1e-8 * (1 + i) for i in range(P1))   # test adaptation gains (diagonal)
GAMMA2 = tuple(2e-9 * (1 + i) for i in range(P2))


# The controller's own law (4) (InnerLoop.evaluate's regressor, InnerLoop.rates) with
# the test gains: Gamma_1 (B1 Phi + Psi1) V_tilde + v1. Theta_1 is so wide (nominal
# (1 +- 1000)) that the projection never acts: the split (8) is of the unprojected law.
LAW_4 = InnerLoop(Gains(k_V=K_V, k_h=0.2, k_gamma=0.5, k_theta=2.0, k_Q=5.0),
                  (GAMMA1, GAMMA2, (0.0,) * P3), [box_around(n, 1e3, 0.2) for n in NOMINAL])


def theta1_rate_law(th1, x, phi, V_ref, V_ref_dot, v1):
    """theta1_hat_dot of the controller at state x with V_ref, V_ref_dot; phi is the
    closed loop's Phi (law (3), which the controller's evaluation must reproduce).
    h_ref, alpha_ref only set delta, which theta1's law does not see."""
    ref = (V_ref, V_ref_dot, 0.0, x[1], 0.0, 0.0, 0.0, x[3] - x[2], 0.0, 0.0)
    theta_hat = (tuple(th1),) + NOMINAL[1:]
    ev = LAW_4.evaluate(x, ref, theta_hat)
    assert ev.Phi == phi
    return LAW_4.rates(ev, theta_hat, v1)[0]


class ClosedLoop:
    """Design model (2) (bending neglected) with the controller's Phi, delta held,
    the prefilter (6), the update law (4) with v1 = Gamma_1 l_1 rho; kappa_dot and
    rho_dot are constants (the split (8) holds for any kappa_dot).
    State z = (V, h, gamma, theta, Q, V_ref, kappa, rho) + theta1_hat."""

    def __init__(self, theta, delta, kappa_dot, Vinf, rho_dot=0.0):
        self.theta, self.delta, self.kappa_dot, self.Vinf = theta, delta, kappa_dot, Vinf
        self.rho_dot = rho_dot

    def phi(self, z):
        x, V_ref, kappa, th1 = z[:5], z[5], z[6], z[8:]
        return phi_command(th1, x, V_ref, kappa * (self.Vinf - V_ref), K_V)

    def sens(self, z):
        x, V_ref, kappa, th1 = z[:5], z[5], z[6], z[8:]
        phi = self.phi(z)
        return sensitivities(x, th1, self.delta, phi, V_ref, kappa * (self.Vinf - V_ref),
                             kappa, self.Vinf, K_V), phi

    def theta1_hat_dot(self, z, s, phi):
        v1, _ = tuning_inputs(s.l1, s.l2, z[7], GAMMA1, GAMMA2)
        V_ref, kappa = z[5], z[6]
        return theta1_rate_law(z[8:], z[:5], phi, V_ref, kappa * (self.Vinf - V_ref), v1)

    def rhs(self, z):
        x, V_ref, kappa = z[:5], z[5], z[6]
        s, phi = self.sens(z)
        v_dot, g_dot, q_dot = rigid_rates(self.theta, x, (phi,) + tuple(self.delta))
        return ((v_dot, x[0] * math.sin(x[2]), g_dot, x[4], q_dot, kappa * (self.Vinf - V_ref),
                 self.kappa_dot, self.rho_dot) + self.theta1_hat_dot(z, s, phi))

    def integrate(self, z, t, n=2):
        h = t / n
        for _ in range(n):
            k1 = self.rhs(z)
            k2 = self.rhs(tuple(a + 0.5 * h * b for a, b in zip(z, k1)))
            k3 = self.rhs(tuple(a + 0.5 * h * b for a, b in zip(z, k2)))
            k4 = self.rhs(tuple(a + h * b for a, b in zip(z, k3)))
            z = tuple(a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(z, k1, k2, k3, k4))
        return z

    def rate(self, f, z0):
        """d/dt f(z(t)) at t = 0: central differences at h and h/2, Richardson-extrapolated,
        with h such that Phi moves by at most 0.2% of its distance to the barrier's ends."""
        return self.rate_and_error(f, z0)[0]

    def rate_and_error(self, f, z0):
        """rate() and |d_h - d_h/2|, the size of the central differences' own error
        (where Phi moves fast, e.g. a large V~ at high kappa, it is not negligible)."""
        e, phi_dot = 1e-7, math.nan
        while not math.isfinite(phi_dot):
            phi_dot = (self.phi(self.integrate(z0, e, 1)) - self.phi(self.integrate(z0, -e, 1))) / (2 * e)
            e *= 0.1
        phi = self.phi(z0)
        x = z0[:5]
        margin = min(phi - PHI_0, phi_ch(x[3] - x[2], qbar_of(x[1], x[0]), x[0]) - phi)
        h = min(1e-4, 2e-3 * margin / (abs(phi_dot) + 1e-30))
        d1 = (f(self.integrate(z0, h)) - f(self.integrate(z0, -h))) / (2 * h)
        d2 = (f(self.integrate(z0, h / 2)) - f(self.integrate(z0, -h / 2))) / h
        return (4 * d2 - d1) / 3, abs(d1 - d2)

    def b(self, z):
        x = z[:5]
        alpha, q = x[3] - x[2], qbar_of(x[1], x[0])
        return barrier(self.phi(z), phi_ch(alpha, q, x[0]))

    def b_dot_predicted(self, z):
        s, phi = self.sens(z)
        l0 = s.l0(self.theta1_hat_dot(z, s, phi))
        return l0 + dot(s.l1, self.theta[0]) + dot(s.l2, self.theta[1]) + s.l_kappa * self.kappa_dot, s


def random_closed_loop(V, qbar, gamma, alpha, Q, m_true, m_hat, frac, kappa, kappa_dot, rho, V_ref, dc, de):
    """A closed loop at a random state whose Phi sits at fraction `frac` of (Phi_0, Phi_ch)."""
    theta = theta_of(m_true)
    th1_hat = theta_of(m_hat)[0]
    x = state(V, qbar, gamma, alpha, Q)
    ch = phi_ch(alpha, qbar, V)
    target = PHI_0 + frac * (ch - PHI_0)
    base = phi_command(th1_hat, x, V_ref, 0.0, K_V)                 # Phi with V_ref_dot = 0
    den = dot(th1_hat, regressors(x, 0.0)[1])
    Vinf = V_ref + (target - base) * den / kappa                     # V_ref_dot puts Phi at target
    assume(abs(Vinf - V_ref) < 3000.0)                                 # a climb or descent in Table I
    loop = ClosedLoop(theta, (dc, de), kappa_dot, Vinf)
    return loop, x + (V_ref, kappa, rho) + th1_hat


closed_loop_states = dict(
    **flight, m_true=multipliers, m_hat=multipliers, frac=st.floats(0.1, 0.9),
    kappa=st.floats(0.01, 80.0), kappa_dot=st.floats(-5.0, 5.0), rho=st.floats(0.0, 5.0),
    V_ref=st.floats(8000, 11000), dc=st.floats(-10 * DEG, 10 * DEG), de=st.floats(-10 * DEG, 10 * DEG))


@settings(max_examples=120, deadline=None)
@given(**closed_loop_states)
def test_barrier_rate_split_equals_actual_rate(**kw):
    loop, z0 = random_closed_loop(**kw)
    predicted, s = loop.b_dot_predicted(z0)
    assert s.inside
    # actual rate: central difference of b along a short RK4 integration of the loop
    actual, err = loop.rate_and_error(loop.b, z0)
    scale = (abs(s.l0_base) + abs(dot(s.l1, loop.theta[0])) + abs(dot(s.l2, loop.theta[1]))
             + abs(s.l_kappa * kw["kappa_dot"]))
    assert predicted == pytest.approx(actual, rel=1e-4, abs=1e-5 * scale + 1e-9 + 0.5 * err)


@settings(max_examples=60, deadline=None)
@given(**closed_loop_states)
def test_each_l_against_its_own_perturbation(**kw):
    """l_1, l_2, l_kappa one at a time: b_dot changes by l_i . dtheta_i when the true
    theta_i changes by dtheta_i (and by l_kappa dk when kappa_dot changes by dk)."""
    loop, z0 = random_closed_loop(**kw)
    s = loop.sens(z0)[0]
    rng = random.Random(hash(tuple(z0)) & 0xFFFF)

    def rate(theta, kappa_dot):
        loop.theta, loop.kappa_dot = theta, kappa_dot
        return loop.rate_and_error(loop.b, z0)

    theta = loop.theta
    base, base_err = rate(theta, kw["kappa_dot"])
    # the differences' own error enters the tolerance: half of |d_h - d_h/2| (after
    # Richardson extrapolation the h^4 term is up to a third of it when h is not small)
    for i in (0, 1):
        d = tuple(0.05 * t * rng.uniform(-1, 1) for t in theta[i])
        pert = tuple(a + b for a, b in zip(theta[i], d))
        th = (pert, theta[1], theta[2]) if i == 0 else (theta[0], pert, theta[2])
        want = dot(s.l1 if i == 0 else s.l2, d)
        value, err = rate(th, kw["kappa_dot"])
        got = value - base
        assert got == pytest.approx(want, rel=2e-3, abs=1e-4 * (abs(base) + abs(want)) + 1e-8
                                    + 0.5 * (err + base_err)), i
    value, err = rate(theta, kw["kappa_dot"] + 1.0)
    got = value - base
    assert got == pytest.approx(s.l_kappa, rel=2e-3, abs=1e-4 * abs(base) + 1e-8
                                + 0.5 * (err + base_err))


@settings(max_examples=60, deadline=None)
@given(**closed_loop_states)
def test_update_laws_give_the_lyapunov_rate_of_the_cost(**kw):
    """With (10), J_dot = -eps1 [kappa - kappa* + rho l_kappa]^2 - eps2 rho^2
    + rho (l_1^T theta1_tilde + l_2^T theta2_tilde): J's actual rate along the loop,
    with kappa_dot and rho_dot the laws' values, against that expression. This is
    what fixes the factor rho on l_0 in the rho law."""
    p = GuidanceParams()
    kw["rho"] = max(kw["rho"], 0.05)
    loop, z0 = random_closed_loop(**kw)
    kappa, rho, th1_hat = z0[6], z0[7], z0[8:]
    th2_hat = theta_of({g: 1.03 for g in GROUPS})[1]
    s, phi = loop.sens(z0)
    l0 = s.l0(loop.theta1_hat_dot(z0, s, phi))
    loop.kappa_dot = kappa_rate(kappa, rho, s.l_kappa, p.eps1, p.kappa_star)
    loop.rho_dot = rho_rate(rho, s.b, l0, s.l1, s.l2, th1_hat, th2_hat, p.eps2)
    actual = loop.rate(lambda z: cost(z[6], z[7], loop.b(z), p.kappa_star), z0)
    bracket = kappa - p.kappa_star + rho * s.l_kappa
    tilde = (dot(s.l1, [a - b for a, b in zip(loop.theta[0], th1_hat)])
             + dot(s.l2, [a - b for a, b in zip(loop.theta[1], th2_hat)]))
    want = -p.eps1 * bracket ** 2 - p.eps2 * rho ** 2 + rho * tilde
    scale = (p.eps1 * bracket ** 2 + abs((kappa - p.kappa_star) * loop.kappa_dot)
             + abs(rho * tilde) + abs((rho ** 2 + s.b) * loop.rho_dot) + 1e-6)
    assert actual == pytest.approx(want, rel=1e-4, abs=1e-5 * scale)


def test_rho_law_equilibrium_and_final_decay():
    # rho = 0 is an equilibrium whatever the l's
    assert rho_rate(0.0, 3.0, 5.0, (1.0,) * 12, (2.0,) * 13, (1.0,) * 12, (1.0,) * 13, 0.05) == 0.0
    # at equilibrium (b_dot = 0) the law is rho_dot = -eps2 rho^2 / (rho^2 + b)
    z1, z2 = (0.0,) * 12, (0.0,) * 13
    assert rho_rate(0.7, 3.0, 0.0, z1, z2, z1, z2, 0.05) == pytest.approx(-0.05 * 0.49 / 3.49)
    # a rising barrier (positive estimated b_dot) makes rho fall, a falling one makes it rise
    assert rho_rate(1.0, 3.0, 2.0, z1, z2, z1, z2, 0.05) < 0 < rho_rate(1.0, 3.0, -2.0, z1, z2, z1, z2, 0.05)


def test_kappa_law_and_tuning_inputs():
    assert kappa_rate(10.0, 2.0, 3.0, 0.1, 75.0) == pytest.approx(-0.1 * (10 - 75 + 6))
    v1, v2 = tuning_inputs((1.0, 2.0), (3.0,), 0.5, (0.1, 0.2), (0.3,))
    assert v1 == pytest.approx((0.05, 0.2)) and v2 == pytest.approx((0.45,))


# --- the stiff kappa step ----------------------------------------------------------------
def _sens_for_kappa(phi, ch, d):
    b_p, b_c, b_pp = barrier_gradient(phi, ch)
    return Sensitivity(phi, ch, barrier(phi, ch), b_p, b_c, b_pp, 0.0, (), (), (),
                       b_p * d, d, (), ())


@settings(max_examples=300, deadline=None)
@given(phi=st.floats(0.06, 0.9), gap=st.floats(0.01, 0.6), d=st.floats(-2000, 2000).filter(lambda v: abs(v) > 1e-3),
       kappa=st.floats(0.0, 80.0), rho=st.floats(1e-3, 10.0), h=st.floats(1e-4, 0.05))
def test_kappa_backward_euler_solves_its_equation_inside_the_barrier(phi, gap, d, kappa, rho, h):
    ch = phi + gap
    s = _sens_for_kappa(phi, ch, d)
    k = kappa_backward_euler(kappa, h, rho, s, 0.1, 75.0)
    phi_new = phi + d * (k - kappa)
    assert PHI_0 < phi_new < ch
    l_kappa_new = barrier_gradient(phi_new, ch)[0] * d     # l_kappa = -b_Phi c, c = -d
    residual = k - kappa - h * kappa_rate(k, rho, l_kappa_new, 0.1, 75.0)
    slope = 1.0 + h * 0.1 * (1.0 + rho * d * d * barrier_gradient(phi_new, ch)[2])   # dF/dk
    assert abs(residual) <= 1e-11 * (1.0 + abs(k)) * slope


def test_kappa_backward_euler_matches_the_explicit_solution_when_not_stiff():
    phi, ch, d, rho, kappa = 0.3, 0.6, 1e-3, 0.5, 10.0
    s = _sens_for_kappa(phi, ch, d)
    h = 1e-3
    k_implicit = kappa_backward_euler(kappa, h, rho, s, 0.1, 75.0)
    k_explicit = kappa + h * kappa_rate(kappa, rho, s.l_kappa, 0.1, 75.0)
    assert k_implicit == pytest.approx(k_explicit, rel=1e-7)
    # d = 0 (V_ref at V_inf): the linear law kappa_dot = -eps1 (kappa - kappa*)
    s0 = _sens_for_kappa(phi, ch, 0.0)
    assert kappa_backward_euler(kappa, 0.5, rho, s0, 0.1, 75.0) == pytest.approx((kappa + 0.05 * 75) / 1.05)


# --- feasibility -------------------------------------------------------------------------
def test_seed_setpoints_are_feasible_nominal_and_over_a_ten_percent_box():
    th1 = theta_of({})[0]
    lo = tuple(t - 0.1 * abs(t) for t in th1)
    hi = tuple(t + 0.1 * abs(t) for t in th1)
    checks = check_setpoints(GuidanceParams(), th1, (lo, hi))
    assert [c.name for c in checks] == ["initial", "final"]
    for c in checks:
        assert c.feasible
        assert c.phi_ss_min < c.phi_ss_nominal < c.phi_ss_max
        assert c.phi_ss_nominal == pytest.approx(0.0969, abs=2e-4)   # the plant's trim Phi


def test_phi_ss_range_is_the_exact_range_over_the_box():
    th1 = theta_of({})[0]
    lo = tuple(t - 0.1 * abs(t) for t in th1)
    hi = tuple(t + 0.1 * abs(t) for t in th1)
    a, q = 2 * DEG, 1800.0
    r_lo, r_hi = steady_state_phi_range(lo, hi, a, q)
    rng = random.Random(0)
    samples = [steady_state_phi(tuple(rng.choice((l, u)) for l, u in zip(lo, hi)), a, q)
               for _ in range(4000)]
    samples += [steady_state_phi(tuple(rng.uniform(l, u) for l, u in zip(lo, hi)), a, q)
                for _ in range(1000)]
    assert r_lo <= min(samples) + 1e-12 and max(samples) <= r_hi + 1e-12
    # attained: the extreme vertex found by sign
    x = (9000.0, altitude(q, 9000.0), 0.0, a, 0.0)
    psi1, b1 = regressors(x, 0.0)[:2]
    worst = tuple(u if (b == 0 and -p > 0) else (l if b == 0 else (l if b > 0 else u))
                  for l, u, p, b in zip(lo, hi, psi1, b1))
    assert steady_state_phi(worst, a, q) == pytest.approx(r_hi, rel=1e-12)
    # the steady state is exact: V_dot = 0 in the design model at that Phi
    th = theta_of({})
    x = (9000.0, altitude(q, 9000.0), 0.0, a, 0.0)
    assert rigid_rates(th, x, (steady_state_phi(th[0], a, q), 0.0, 0.0))[0] == pytest.approx(0.0, abs=1e-9)


def test_infeasible_setpoint_is_refused_with_the_numbers():
    th1 = theta_of({})[0]
    p = GuidanceParams(V0_star=7500.0, Vinf_star=10500.0, alpha_star=5.0 * DEG)
    with pytest.raises(InfeasibleSetpoint) as e:
        check_setpoints(p, th1)
    msg = str(e.value)
    assert "initial set-point V = 7500.0 ft/s" in msg and "final" not in msg
    ss, ch = steady_state_phi(th1, 5 * DEG, 1800.0), phi_ch(5 * DEG, 1800.0, 7500.0)
    assert ss > ch and f"{ss:.4f}" in msg and f"{ch:.4f}" in msg
    assert "\n" not in msg


# --- AdaptiveGuidance: one communication step ---------------------------------------------
def adaptive_guidance(**overrides):
    from hypersonic.laws import controller as law
    from hypersonic.laws.guidance import AdaptiveGuidance
    from hypersonic.laws.reference import Reference

    p = GuidanceParams(**overrides)
    ref = Reference(p.Vinf_star, p.qbar_star, p.alpha_star, 0.5, 1.0, 0.9)
    box1 = law.box_around(law.NOMINAL[0], law.DEFAULT_WIDTH, law.DEFAULT_EPS)
    return AdaptiveGuidance(p, ref, law.DEFAULT_GAINS.k_V,
                            law.normalized_gamma(law.DEFAULT_GAMMA_SCALES[0], law.NOMINAL[0]),
                            law.normalized_gamma(law.DEFAULT_GAMMA_SCALES[1], law.NOMINAL[1]),
                            box1, 0.05), law


@settings(max_examples=40, deadline=None)
@given(dV=st.floats(-3.0, 3.0), dgamma=st.floats(-0.2 * DEG, 0.2 * DEG), Q=st.floats(-0.2 * DEG, 0.2 * DEG),
       V_ref=st.floats(9000.0, 10499.0), kappa=st.floats(0.0, 0.5), rho=st.floats(0.05, 5.0),
       dt=st.sampled_from([0.01, 0.02, 0.05]))
def test_one_step_ends_on_the_backward_euler_solution_inside_the_barrier(dV, dgamma, Q, V_ref, kappa,
                                                                         rho, dt):
    g, law = adaptive_guidance()
    s0 = g.ref.initial_state(V_ref, 2 * DEG)
    V = V_ref + dV
    x = (V, altitude(1800.0, V), dgamma, 2 * DEG + dgamma, Q)
    th1, th2 = law.NOMINAL[0], law.NOMINAL[1]
    delta = (0.0, 0.22)
    s, k, r, ev = g.advance(s0, kappa, rho, x, th1, th2, delta, dt)
    mid = g.evaluate(s, kappa, rho, x, th1, th2, delta, dt=dt)   # the rate advance took (v1 rule)
    # Not where rho's own law collapses it within the step (a held state within a
    # hair of a barrier: test_rho_stays_positive_where_its_law_collapses_it)
    assume(mid.inside and dt * mid.rho_dot / rho > -50.0)
    assert ev.inside and PHI_0 < ev.phi < ev.phi_ch
    assert r > 0.0
    # V_ref moved by (6) with the old kappa; the end state satisfies the backward
    # Euler equation of (10): kappa_dot (the law at the end state) = the step's rate
    assert s[0] == pytest.approx(10500.0 - (10500.0 - V_ref) * math.exp(-kappa * dt), rel=1e-9)
    # (to the root's tolerance 1e-13 |k| times |d kappa_dot / d kappa| = eps1 (1 + rho
    # dPhi/dkappa^2 b_PhiPhi), up to 4e4 here: the law is stiff)
    end = g.sensitivity(s, k, x, th1, delta)
    stiffness = g.p.eps1 * (1.0 + r * end.dphi_dkappa ** 2 * end.b_phiphi)
    tol_k = 1e-13 * max(1.0, abs(k))
    assert ev.kappa_dot == pytest.approx((k - kappa) / dt, rel=1e-6,
                                         abs=2.0 * (stiffness + 1.0 / dt) * tol_k + 1e-12)
    # rho by the exponential step of its law at (new s, old kappa)
    assert r == pytest.approx(rho * math.exp(dt * mid.rho_dot / rho), rel=1e-12)
    # the outputs are the laws at the end state
    again = g.evaluate(s, k, r, x, th1, th2, delta)
    assert again == ev


def test_rho_stays_positive_where_its_law_collapses_it():
    """Held V 2.15 ft/s above V_ref with kappa = 0 puts Phi a hair above Phi_0:
    l_0 + l^T theta ~ 1 / distance and the exponential step of rho would be
    exp(-1e5), which underflows to rho = 0, the law's equilibrium. The floor
    RHO_LOG_STEP_MIN keeps rho positive (found by hypothesis). With v1 as (11)
    gives it (v1_fraction = 0): v1's step rule (section 6b of docs/guidance.md)
    scales v1, and with it the term of l_0 that collapses rho, down at this state."""
    from hypersonic.laws.guidance import RHO_LOG_STEP_MIN
    g, law = adaptive_guidance(v1_fraction=0.0)
    s0 = g.ref.initial_state(9000.0, 2 * DEG)
    V = 9000.0 + 2.1494513292812822
    x = (V, altitude(1800.0, V), 0.0, 2 * DEG, 0.0)
    s, k, r, ev = g.advance(s0, 0.0, 1.0, x, law.NOMINAL[0], law.NOMINAL[1], (0.0, 0.22), 0.01)
    mid = g.evaluate(s, 0.0, 1.0, x, law.NOMINAL[0], law.NOMINAL[1], (0.0, 0.22))
    assert mid.inside and 0.01 * mid.rho_dot < RHO_LOG_STEP_MIN   # would underflow
    assert r == math.exp(RHO_LOG_STEP_MIN) > 0.0


def test_first_step_puts_kappa_on_its_slow_manifold():
    """From kappa_0 = 0 the stiff kappa law jumps in one step to the gain where
    kappa - kappa* + rho l_kappa ~ 0: Phi moves from the trim 0.097 to the
    barrier's balance (about 0.36 at the seed's start), not to kappa* = 75."""
    g, law = adaptive_guidance()
    s, kappa, rho = g.initial_state(2 * DEG)
    x = (9000.0, altitude(1800.0, 9000.0), 0.0, 2 * DEG, 0.0)
    ev0 = g.evaluate(s, kappa, rho, x, law.NOMINAL[0], law.NOMINAL[1], (0.0, 0.22))
    assert ev0.phi == pytest.approx(steady_state_phi(law.NOMINAL[0], 2 * DEG, 1800.0), rel=1e-9)
    assert ev0.kappa_dot > 100.0                     # the law at t = 0: stiff
    s, k, r, ev = g.advance(s, kappa, rho, x, law.NOMINAL[0], law.NOMINAL[1], (0.0, 0.22), 0.02)
    bracket = k - 75.0 + r * ev.l_kappa              # = -kappa_dot / eps1: small next to 75
    assert bracket == pytest.approx(-(k - kappa) / (0.1 * 0.02), rel=1e-6)
    assert abs(bracket) < 0.05 * 75.0
    assert 0.001 < k < 0.01 and 0.3 < ev.phi < 0.45 < ev.phi_ch


def test_kappa_safeguard_binds_only_without_a_lever():
    """V_ref at V_inf and Phi pushed to Phi_0 (V overshoot): the prefilter has no
    lever left; kappa stops at kappa_max and the barrier is reported violated."""
    g, law = adaptive_guidance()
    s = g.ref.initial_state(10500.0 - 1e-9, 2 * DEG)
    V = 10500.0 + 3.0                                # law (3) asks Phi = 0.097 - 0.066
    x = (V, altitude(1800.0, V), 0.0, 2 * DEG, 0.0)
    s, k, r, ev = g.advance(s, 75.0, 1.0, x, law.NOMINAL[0], law.NOMINAL[1], (0.0, 0.22), 0.02)
    assert k == pytest.approx(g.p.kappa_max) == 750.0
    assert not ev.inside and ev.phi < PHI_0 and ev.b == math.inf
    assert ev.v1 == (0.0,) * 12 and ev.rho_dot == 0.0


def test_tuning_inputs_cancel_the_cross_terms_in_the_weighted_lyapunov_function():
    """With W = sum_i sigma_i theta_tilde_i^T Gamma_i^-1 theta_tilde_i / 2 + ..., the
    part of W_dot due to v_i is -sigma_i theta_tilde_i^T Gamma_i^-1 v_i, which must be
    -rho l_i^T theta_tilde_i (eq. 9's cross term) for v = tuning_inputs(..., sigma)."""
    rng = random.Random(5)
    l1 = [rng.uniform(-5, 5) for _ in range(12)]
    l2 = [rng.uniform(-5, 5) for _ in range(13)]
    g1 = [rng.uniform(1e-6, 1e-2) for _ in range(12)]
    g2 = [rng.uniform(1e-6, 1e-2) for _ in range(13)]
    tt1 = [rng.uniform(-1, 1) for _ in range(12)]
    tt2 = [rng.uniform(-1, 1) for _ in range(13)]
    rho, s1, s2 = 0.7, 2.0, 3e5
    v1, v2 = tuning_inputs(l1, l2, rho, g1, g2, s1, s2)
    for v, g, tt, l, sig in ((v1, g1, tt1, l1, s1), (v2, g2, tt2, l2, s2)):
        assert -sig * sum(t * vi / gi for t, vi, gi in zip(tt, v, g)) == pytest.approx(
            -rho * dot(l, tt), rel=1e-12)


# --- decelerations (docs/guidance.md, section 5b) -------------------------------------------
def test_a_deceleration_past_tens_of_ft_s_starts_law_10_with_a_negative_kappa():
    """The mechanism of the refusal: at the initial trim (Phi below the barrier's
    minimum, b_Phi < 0) the slow manifold of law (10) has kappa = kappa* - rho
    b_Phi (V_inf - V_ref) / D, negative for V_inf 100 ft/s or more below V0
    (the prefilter (6) would drive V_ref away from V_inf), positive for a climb."""
    from hypersonic.laws.guidance import kappa_backward_euler

    for v_inf, sign in ((10500.0, 1.0), (9100.0, 1.0), (8900.0, -1.0), (8000.0, -1.0)):
        g, law = adaptive_guidance(Vinf_star=v_inf)
        s0 = g.ref.initial_state(9000.0, 2 * DEG)
        x = (9000.0, altitude(1800.0, 9000.0), 0.0, 2 * DEG, 0.0)
        sens = g.sensitivity(s0, 0.0, x, law.NOMINAL[0], (0.0, 0.0))
        assert sens.b_phi < 0.0        # the trim lies below the barrier's minimum
        k = kappa_backward_euler(0.0, math.inf, 1.0, sens, g.p.eps1, g.p.kappa_star)
        assert math.copysign(1.0, k) == sign, (v_inf, k)


def test_the_guidance_refuses_a_deceleration_in_one_line():
    from hypersonic.laws.guidance import Deceleration, check_setpoints
    from hypersonic.laws import controller as law

    with pytest.raises(Deceleration) as e:
        check_setpoints(GuidanceParams(Vinf_star=8000.0), law.NOMINAL[0])
    assert "\n" not in str(e.value) and "8000" in str(e.value) and "section 5b" in str(e.value)
    check_setpoints(GuidanceParams(Vinf_star=9000.0), law.NOMINAL[0])   # a hold is no deceleration


def test_climb_and_sweep_refuse_a_deceleration_before_running(tmp_path):
    import subprocess
    import sys

    for command in (["climb", "--v-final", "8000", "--out", str(tmp_path / "c")],
                    ["sweep", "--samples", "100", "--v-final", "8000", "--workers", "1",
                     "--out", str(tmp_path / "s")]):
        p = subprocess.run([sys.executable, "-m", "orchestrator", *command, "--quiet"],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 1, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: a deceleration"), p.stderr
        assert not (tmp_path / "s" / "samples").exists()    # no sample ran


# --- v1's step rule, both sides (docs/guidance.md, section 6b) ------------------------------
def _near_phi_ch(fraction_of_ch=0.97):
    """The guidance at a held state whose law (3) sits at a given fraction of Phi_ch
    (kappa chosen for it: Phi is affine in kappa)."""
    g, law = adaptive_guidance()
    s0 = g.ref.initial_state(9500.0, 2 * DEG)
    x = (9500.0, altitude(1800.0, 9500.0), 0.0, 2 * DEG, 0.0)
    th1 = law.NOMINAL[0]
    flat = g.sensitivity(s0, 0.0, x, th1, (0.0, 0.2))
    kappa = (fraction_of_ch * flat.phi_ch - flat.phi) / flat.dphi_dkappa
    return g, law, s0, x, th1, kappa, g.sensitivity(s0, kappa, x, th1, (0.0, 0.2))


def _phi_after(g, law, s, kappa, x, th1, v1, dt):
    """Law (3) at the controller's estimate after a step of (4) with v1 (no clip needed)."""
    from hypersonic.laws.controller import adaptation_rate
    sens = g.sensitivity(s, kappa, x, th1, (0.0, 0.2))
    rate = adaptation_rate(th1, sens.w1, x[0] - s[0], g.gamma1, v1, g.theta1_set)
    th = tuple(a + dt * r for a, r in zip(th1, rate))
    return phi_command(th, x, s[0], kappa * (g.p.Vinf_star - s[0]), g.k_V)


def test_v1_rule_keeps_half_the_distance_to_phi_ch():
    """A v1 that would carry Phi past Phi_ch in one step is scaled so that law (3)
    keeps at least half of its distance to Phi_ch, and no more of it is refused
    (the bisection's lambda is tight). The rule's upper side written
    `upper + keep (upper - phi)` for `upper - keep (upper - phi)` in
    controller.fraction_bounds (which the guidance and the controller share) fails here."""
    g, law, s, x, th1, kappa, sens = _near_phi_ch()
    dt = 0.02
    wgw = sum(gi * wi * wi for gi, wi in zip(g.gamma1, sens.w1))
    den = dot(th1, regressors(x, 0.0)[1])        # theta1_hat^T B1
    # v1 along -Gamma1 w1 raises Phi at dt w^T Gamma w M / den: twice the distance to Phi_ch
    M = 2.0 * (sens.phi_ch - sens.phi) * den / (dt * wgw)
    v1 = tuple(-gi * wi * M for gi, wi in zip(g.gamma1, sens.w1))
    assert _phi_after(g, law, s, kappa, x, th1, v1, dt) > sens.phi_ch     # unscaled: past it
    lam = g.v1_scale(sens, s, kappa, x, th1, v1, dt)
    assert 0.0 < lam < 1.0
    hi = sens.phi_ch - 0.5 * (sens.phi_ch - sens.phi)
    assert _phi_after(g, law, s, kappa, x, th1, tuple(lam * v for v in v1), dt) <= hi
    assert _phi_after(g, law, s, kappa, x, th1, tuple(1.001 * lam * v for v in v1), dt) > hi


def test_rho_law_sees_the_v1_the_rule_lets_through():
    """Where the rule binds, the rho law's l0 is built from the theta1_hat_dot of the
    scaled v1 (what the controller applies), not from (11)'s v1: rho_dot is the law
    at that rate. Using the unscaled rate (a mutation) changes rho_dot here."""
    from hypersonic.laws.controller import adaptation_rate
    from hypersonic.laws.guidance import rho_rate, tuning_input

    g, law, s, x, th1, kappa, sens = _near_phi_ch(0.995)
    th2, rho, dt = law.NOMINAL[1], 60.0, 0.02
    v1 = tuning_input(sens.l1, rho, g.gamma1, g.p.sigma1)
    lam = g.v1_scale(sens, s, kappa, x, th1, v1, dt)
    assert lam < 0.9                   # the rule binds at this state
    v1_out, l0, r_dot, used = g._rho_rate(sens, s, kappa, rho, x, th1, th2, dt)
    assert used == lam and v1_out == tuple(lam * v for v in v1)
    V_tilde = x[0] - s[0]
    scaled = adaptation_rate(th1, sens.w1, V_tilde, g.gamma1, v1_out, g.theta1_set)
    unscaled = adaptation_rate(th1, sens.w1, V_tilde, g.gamma1, v1, g.theta1_set)
    want = rho_rate(rho, sens.b, sens.l0(scaled), sens.l1, sens.l2, th1, th2, g.p.eps2)
    other = rho_rate(rho, sens.b, sens.l0(unscaled), sens.l1, sens.l2, th1, th2, g.p.eps2)
    assert r_dot == want
    assert abs(other - want) > 0.1 * abs(want)
