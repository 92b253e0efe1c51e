"""The inner-loop controller (seed eqs. 3-5): law, commands, projection, sets,
closed-loop linearization (the numbers of docs/controller.md), and its FMU.

    python tests/test_controller.py     prints the linearization tables of the docs
"""
import math

import numpy as np
import pytest
from fmpy import read_model_description
from hypothesis import given, settings, strategies as st

from hypersonic.laws import controller as ctl
from hypersonic import params
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.laws.design_model import P1, P2, P3, THETA1, THETA2, THETA3, rigid_rates, theta_true
from fmus.framework.build import validate
from hypersonic.integrate import advance
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG
from hypersonic.laws.reference import SIGNALS, Reference
from hypersonic.vehicle.trim import trim

GROUPS = [g for g in params.GROUPS if g != "surface_drag"]
multipliers = st.fixed_dictionaries({g: st.floats(0.9, 1.1) for g in GROUPS})
CLIMB_ENDS = (9000.0, 10500.0)  # seed Sec. V


# --- law (3) and commands -------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(m=multipliers, V=st.floats(7500, 11000), qbar=st.floats(500, 2200),
       gamma=st.floats(-3 * DEG, 3 * DEG), alpha=st.floats(-4 * DEG, 4 * DEG),
       Q=st.floats(-10 * DEG, 10 * DEG), dV=st.floats(-50, 50), dh=st.floats(-200, 200),
       rates=st.lists(st.floats(-1, 1), min_size=8, max_size=8))
def test_law_3_imposes_the_error_dynamics_5_on_the_rigid_plant(m, V, qbar, gamma, alpha, Q,
                                                               dV, dh, rates):
    """With theta_hat = theta, the rigid plant under (3) has V~' = -k_V V~,
    gamma~' = -k_gamma gamma~ (with gamma_cmd' as commanded), Q~' = -k_Q Q~."""
    values = params.perturbed(m)
    vehicle = Vehicle(values, flexible=False)
    h = altitude(qbar, V)
    x = (V, h, gamma, gamma + alpha, Q) + (0.0,) * 6
    r = rates
    ref = (V + dV, r[0], 0.1 * r[1], h + dh, 30 * r[2], r[3], 0.1 * r[4],
           2 * DEG + r[5] * DEG, 0.01 * r[6], 0.01 * r[7])
    loop = ctl.InnerLoop(ctl.DEFAULT_GAINS, [(0.0,) * n for n in (P1, P2, P3)],
                         [ctl.box_around(t, 0.25, 0.2) for t in ctl.NOMINAL])
    ev = loop.evaluate(x, ref, theta_true(values))
    f = vehicle.derivatives(x, (ev.Phi, ev.delta_c, ev.delta_e))
    s = vehicle.derivative_scales(x, (ev.Phi, ev.delta_c, ev.delta_e))
    g = ctl.DEFAULT_GAINS
    _, g_cmd1, _, _, q_cmd1 = ctl.commands(x, ref, g.k_h, g.k_theta)
    assert f[0] == pytest.approx(ref[1] - g.k_V * ev.V_tilde, abs=1e-9 * s[0])
    assert f[2] == pytest.approx(g_cmd1 - g.k_gamma * ev.gamma_tilde, abs=1e-9 * s[2])
    assert f[4] == pytest.approx(q_cmd1 - g.k_Q * ev.Q_tilde, abs=1e-9 * s[4])
    assert ctl.phi_command(theta_true(values)[0], x, ref[0], ref[1], g.k_V) == ev.Phi


def _trajectory(t):
    """A smooth flight and reference with consistent derivatives (h' = V sin gamma, theta' = Q)."""
    V = 9000 + 5 * t + 0.1 * t * t
    hd = 30 * math.sin(0.3 * t) + 10
    h = 94000 - 100 * math.cos(0.3 * t) + 10 * t
    gamma = math.asin(hd / V)
    theta = 0.035 + gamma + 0.01 * math.sin(0.7 * t)
    Q = 0.007 * math.cos(0.7 * t) + _d(lambda s: math.asin((30 * math.sin(0.3 * s) + 10) /
                                                          (9000 + 5 * s + 0.1 * s * s)), t)
    x = (V, h, gamma, theta, Q)
    w = 0.2
    ref = (9001 + 4 * t + 0.2 * t * t, 4 + 0.4 * t, 0.4,
           94010 + 20 * math.sin(w * t), 20 * w * math.cos(w * t), -20 * w * w * math.sin(w * t),
           -20 * w ** 3 * math.cos(w * t),
           0.035 + 0.002 * math.sin(t), 0.002 * math.cos(t), -0.002 * math.sin(t))
    return x, ref


def _d(f, t, e=1e-4):
    return (f(t + e) - f(t - e)) / (2 * e)


@pytest.mark.parametrize("t", [0.0, 1.3, 4.0])
def test_command_derivatives_are_the_time_derivatives_of_the_commands(t):
    g = ctl.DEFAULT_GAINS

    def cmd(s):
        x, ref = _trajectory(s)
        return ctl.commands(x, ref, g.k_h, g.k_theta)

    g_cmd1, th_ref, q_cmd1 = cmd(t)[1], cmd(t)[2], cmd(t)[4]
    assert g_cmd1 == pytest.approx(_d(lambda s: cmd(s)[0], t), rel=1e-6, abs=1e-10)
    assert q_cmd1 == pytest.approx(_d(lambda s: cmd(s)[3], t), rel=1e-6, abs=1e-9)
    # Q_ref = theta_ref' (k_theta = 0 makes Q_cmd = Q_ref)
    x, ref = _trajectory(t)
    q_ref = ctl.commands(x, ref, g.k_h, 0.0)[3]
    assert q_ref == pytest.approx(_d(lambda s: cmd(s)[2], t), rel=1e-6)
    assert abs(g_cmd1) > 1e-6 and abs(q_ref) > 1e-4  # the check is not vacuous
    assert th_ref == pytest.approx(ref[7] + ref[4] / ref[0])


def test_static_saturation_clips_to_table_i_and_feeds_the_applied_inputs_on():
    loop = ctl.make_inner_loop(saturate=True)
    t = trim(Vehicle(), 9000.0, 1800.0, 2 * DEG)
    ref = (10500.0, 75 * 1500.0, 0.0, t.h, 0.0, 0.0, 0.0, 2 * DEG, 0.0, 0.0)
    ev = loop.evaluate(t.x, ref, ctl.NOMINAL)
    assert ev.Phi_cmd > 100 and ev.Phi == params.PHI_1
    free = ctl.make_inner_loop().evaluate(t.x, ref, ctl.NOMINAL)
    assert free.Phi == free.Phi_cmd and free.delta_e != ev.delta_e_cmd  # Psi2, Psi3 see Phi


# --- update laws (4), term by term ----------------------------------------------------
# Each law (4) is th_i_dot = Proj{Gamma_i w_i e_i + v_i} with the regressor
# w_i = d(rate_i)/d(theta_i) of the design model (2) at the applied inputs: (2) is
# linear in theta_i. The regressors are derived here twice, without the
# controller's code: from the design model's right-hand side (rigid_rates)
# differentiated by theta_i, and from the rigid plant (1) differentiated by each
# physical coefficient, divided by the factor that eq. (2)'s parametrisation puts
# in front of it (theta1 = S/m (CT_*, CD_*), g; theta2 = S/m (CL_*, CT_*), g;
# theta3 = zT S/Iyy (CT_*), cbar S/Iyy (CM_*)).
LAW_4 = ((THETA1, 0), (THETA2, 2), (THETA3, 4))   # (parameter names, row of x_dot)


def _factor(line, name, v):
    """d theta_line,name / d(coefficient name), read off eq. (2)."""
    if name == "g":
        return 1.0
    if line < 2:
        return v["S"] / v["m"]
    return (v["zT"] if name.startswith("CT_") else v["cbar"]) * v["S"] / v["Iyy"]


def _regressor_from_plant(line, values, x, u):
    names, row = LAW_4[line]
    out = []
    for name in names:
        c = values[name]
        d = abs(c) or 1.0   # the plant is linear in each coefficient: any step is exact
        up = Vehicle({**values, name: c + d}, flexible=False).derivatives(x, u)[row]
        down = Vehicle({**values, name: c - d}, flexible=False).derivatives(x, u)[row]
        out.append((up - down) / (2 * d * _factor(line, name, values)))
    return out


def _regressor_from_design_model(line, theta, x, u):
    out = []
    for j, t in enumerate(theta[line]):
        d = abs(t)          # (2) is linear in theta: any step is exact

        def rate(step, j=j):
            th = list(theta)
            th[line] = tuple(v + step if k == j else v for k, v in enumerate(theta[line]))
            return rigid_rates(tuple(th), x, u)[line]
        out.append((rate(d) - rate(-d)) / (2 * d))
    return out


@settings(max_examples=100, deadline=None)
@given(m=multipliers, m_hat=multipliers, V=st.floats(7500, 11000), qbar=st.floats(500, 2200),
       gamma=st.floats(-3 * DEG, 3 * DEG), alpha=st.floats(-4 * DEG, 4 * DEG),
       Q=st.floats(-10 * DEG, 10 * DEG), dV=st.floats(-50, 50), dh=st.floats(-200, 200),
       rates=st.lists(st.floats(-1, 1), min_size=8, max_size=8), saturate=st.booleans(),
       gains=st.lists(st.floats(0.5, 2.0), min_size=P1 + P2 + P3, max_size=P1 + P2 + P3),
       v=st.lists(st.floats(-1.0, 1.0), min_size=P1 + P2, max_size=P1 + P2))
def test_update_law_4_term_by_term(m, m_hat, V, qbar, gamma, alpha, Q, dV, dh, rates,
                                   saturate, gains, v):
    """Every entry of the controller's regressors (Evaluation.reg1..3) against both
    derivations, at the applied (saturated) inputs; and InnerLoop.rates against
    Gamma_ij w_ij e_i + v_ij (v3 = 0) with e = (V~, gamma~, Q~), the estimate
    inside the inner box so the projection is the identity. A swap of delta_c and
    delta_e, of Phi_cmd for Phi, or of two errors fails here."""
    values = params.perturbed(m)
    h = altitude(qbar, V)
    x = (V, h, gamma, gamma + alpha, Q) + (0.0,) * 6
    r = rates
    ref = (V + dV, r[0], 0.1 * r[1], h + dh, 30 * r[2], r[3], 0.1 * r[4],
           2 * DEG + r[5] * DEG, 0.01 * r[6], 0.01 * r[7])
    # Gamma_ij distinct (the default scaling times a random factor): a mix-up of
    # entries shows in the rates
    spread = [tuple(a * b for a, b in zip(n, gains[o:o + len(n)])) for n, o in
              zip(ctl.NOMINAL, (0, P1, P1 + P2))]
    gamma_ = [ctl.normalized_gamma(s, n) for s, n in zip(ctl.DEFAULT_GAMMA_SCALES, spread)]
    loop = ctl.InnerLoop(ctl.DEFAULT_GAINS, gamma_,
                         [ctl.box_around(t, 0.25, 0.2) for t in ctl.NOMINAL],
                         ctl.TABLE_I_LIMITS if saturate else None)
    th_hat = theta_true(params.perturbed(m_hat))
    ev = loop.evaluate(x, ref, th_hat)
    u = (ev.Phi, ev.delta_c, ev.delta_e)
    theta = theta_true(values)
    scales = Vehicle(values, flexible=False).derivative_scales(x, u)
    g = ctl.DEFAULT_GAINS
    g_cmd, _, _, q_cmd, _ = ctl.commands(x, ref, g.k_h, g.k_theta)
    errors = (V - ref[0], gamma - g_cmd, Q - q_cmd)
    # v_ij of the size of Gamma_ij w_ij at a unit error
    size = [[gm * scales[row] / abs(t) for gm, t in zip(gl, tl)]
            for gl, tl, (_, row) in zip(gamma_, theta, LAW_4)]
    v_lines = (tuple(a * b for a, b in zip(v[:P1], size[0])),
               tuple(a * b for a, b in zip(v[P1:], size[1])), None)
    got_rates = loop.rates(ev, th_hat, v_lines[0], v_lines[1])
    for line, got in enumerate((ev.reg1, ev.reg2, ev.reg3)):
        names, row = LAW_4[line]
        assert len(got) == len(names)
        plant = _regressor_from_plant(line, values, x, u)
        model = _regressor_from_design_model(line, theta, x, u)
        for j, name in enumerate(names):
            # compared as contributions theta_j w_j to the rate, to the rate's scale
            tol = 1e-10 * scales[row]
            t = abs(theta[line][j])
            assert got[j] * t == pytest.approx(plant[j] * t, abs=tol), (line + 1, name)
            assert got[j] * t == pytest.approx(model[j] * t, abs=tol), (line + 1, name)
            want = gamma_[line][j] * plant[j] * errors[line]
            want += 0.0 if v_lines[line] is None else v_lines[line][j]
            tol = 1e-9 * size[line][j] * (abs(errors[line]) + 1.0)
            assert got_rates[line][j] == pytest.approx(want, rel=1e-9, abs=tol), (line + 1, name)


# --- projection and sets ------------------------------------------------------------
BOX = ctl.Box((1.0, -2.0), (0.5, 0.1), 0.2)
offsets = st.floats(-1.0, 1.0)


@settings(max_examples=300, deadline=None)
@given(u=st.lists(offsets, min_size=2, max_size=2), w=st.lists(offsets, min_size=2, max_size=2),
       y=st.lists(st.floats(-10, 10), min_size=2, max_size=2))
def test_projection_properties(u, w, y):
    """Inside the inner box it does nothing; it never points out of the box at
    its boundary; and (theta - theta_hat)^T Gamma^-1 (Proj(y) - y) >= 0 for any
    true theta in the inner box (diagonal Gamma: component by component)."""
    inner = [r / math.sqrt(1 + BOX.eps) for r in BOX.half_width]
    th_hat = [c + a * r for c, a, r in zip(BOX.center, u, BOX.half_width)]
    th = [c + a * r for c, a, r in zip(BOX.center, w, inner)]
    p = ctl.project(th_hat, y, BOX)
    for j in range(2):
        d = th_hat[j] - BOX.center[j]
        if abs(d) <= inner[j]:
            assert p[j] == y[j]
        if abs(d) >= BOX.half_width[j] * (1 - 1e-12):
            assert p[j] * d <= 1e-9 * abs(y[j])
        assert (th[j] - th_hat[j]) * (p[j] - y[j]) >= -1e-12


def test_projection_is_lipschitz_across_the_inner_boundary():
    """Just outside the inner box Proj(y) departs from y at the rate df/dd =
    2 sqrt(1 + eps) / (eps r): continuous, with that Lipschitz constant."""
    r, eps = BOX.half_width[0], BOX.eps
    r_in, lip = r / math.sqrt(1 + eps), 2 * math.sqrt(1 + eps) / (eps * r)
    for e in (1e-3, 1e-6, 1e-9):
        a = ctl.project((BOX.center[0] + r_in + e, -2.0), (1.0, 0.0), BOX)[0]
        assert 0 < 1.0 - a <= lip * e + (1 + eps) * e * e / (eps * r * r) + 1e-12


@settings(max_examples=200, deadline=None)
@given(m=multipliers)
def test_theta_sets_hold_every_10_percent_vehicle_in_their_inner_box(m):
    for true, box in zip(theta_true(params.perturbed(m)), ctl.make_inner_loop().boxes):
        for t, c, r in zip(true, box.center, box.half_width):
            assert abs(t - c) <= r / math.sqrt(1 + box.eps)


unit = st.floats(-1.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(f1=st.lists(unit, min_size=P1, max_size=P1), f2=st.lists(unit, min_size=P2, max_size=P2),
       f3=st.lists(unit, min_size=P3, max_size=P3), V=st.floats(7500, 11000),
       qbar=st.floats(182.5, 2200), alpha=st.floats(-5 * DEG, 5 * DEG))
def test_law_is_defined_everywhere_in_theta(f1, f2, f3, V, qbar, alpha):
    """theta1^T B1 > 0 and det B_a bounded away from 0 for every estimate in Theta."""
    from hypersonic.laws.design_model import dot, regressors
    boxes = ctl.make_inner_loop().boxes
    th = [tuple(c + f * r for c, f, r in zip(b.center, fs, b.half_width))
          for b, fs in zip(boxes, (f1, f2, f3))]
    x = (V, altitude(qbar, V), 0.0, alpha, 0.0)
    r = regressors(x, 0.5)
    assert dot(th[0], r[1]) > 0
    det = dot(th[1], r[3]) * dot(th[2], r[7]) - dot(th[1], r[4]) * dot(th[2], r[6])
    nom = ctl.NOMINAL
    det0 = dot(nom[1], r[3]) * dot(nom[2], r[7]) - dot(nom[1], r[4]) * dot(nom[2], r[6])
    assert det0 < 0 and det / det0 >= 0.75 ** 2 - 1e-12


# --- the sampled-data update: InnerLoop.advance against its readable form ---------------
LOOP = ctl.make_inner_loop()
SIZES = (P1, P2, P3)
# where an estimate starts, in half-widths from the centre: on the faces, on the inner
# box (where the projection starts to act), inside, and past the faces
face = st.one_of(st.sampled_from([-1.5, -1.0, -1.0 / math.sqrt(1.2), 0.0,
                                  1.0 / math.sqrt(1.2), 1.0, 1.5]), st.floats(-1.5, 1.5))
weight = st.one_of(st.just(0.0), st.floats(-2.0, 2.0))


def readable_advance(loop, theta, ev, dt, v1, v2):
    """Forward Euler of the update laws (4), then clip_to on each box."""
    return tuple(ctl.clip_to(tuple(a + dt * b for a, b in zip(th, rate)), box)
                 for th, rate, box in zip(theta, loop.rates(ev, theta, v1, v2), loop.boxes))


@settings(max_examples=300, deadline=None)
@given(f=st.tuples(*(st.lists(face, min_size=n, max_size=n) for n in SIZES)),
       w=st.tuples(*(st.lists(weight, min_size=n, max_size=n) for n in SIZES)),
       errors=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       v=st.one_of(st.none(), st.tuples(st.lists(weight, min_size=P1, max_size=P1),
                                        st.lists(weight, min_size=P2, max_size=P2))),
       dt=st.one_of(st.sampled_from([0.0, 0.02, 1.0]), st.floats(0.0, 1.0)))
def test_advance_is_euler_then_clip_to_each_box(f, w, errors, v, dt):
    """The fused update-and-clip of InnerLoop.advance equals forward Euler followed
    by clip_to on each Theta_i, bit for bit, for estimates inside, on and past the
    faces and steps that cross them. Regressors and tuning inputs are scaled so
    that dt * rate reaches twice a nominal value: many steps leave the box."""
    theta = tuple(tuple(c + a * r for c, a, r in zip(b.center, fs, b.half_width))
                  for b, fs in zip(LOOP.boxes, f))
    # Gamma_j = scale nominal_j^2: a regressor w_j / (scale |nominal_j|) gives rates
    # of w_j |nominal_j| per unit error
    regs = tuple(tuple(wj / (g / abs(n)) for wj, g, n in zip(ws, gamma, nominal))
                 for ws, gamma, nominal in zip(w, LOOP.gamma, ctl.NOMINAL))
    ev = ctl.Evaluation(*(0.0,) * 13, *regs)._replace(
        V_tilde=errors[0], gamma_tilde=errors[1], Q_tilde=errors[2])
    v1 = v2 = None
    if v is not None:
        v1, v2 = (tuple(wj * abs(n) for wj, n in zip(ws, nominal))
                  for ws, nominal in zip(v, ctl.NOMINAL[:2]))
    fused = LOOP.advance(theta, ev, dt, v1, v2)
    assert fused == readable_advance(LOOP, theta, ev, dt, v1, v2)
    for th, (lower, upper) in zip(fused, (ctl.box_bounds(b) for b in LOOP.boxes)):
        assert all(lo <= t <= hi for t, lo, hi in zip(th, lower, upper))


def test_advance_lands_on_the_face_a_step_crosses():
    """From the centre, a step that would carry every estimate past its upper face
    ends exactly on it; from past the faces, a zero rate brings it back onto them."""
    outward = tuple(tuple(10.0 * abs(n) / g for g, n in zip(gamma, nominal))
                    for gamma, nominal in zip(LOOP.gamma, ctl.NOMINAL))
    ev = ctl.Evaluation(*(0.0,) * 13, *outward)._replace(V_tilde=1.0, gamma_tilde=1.0,
                                                         Q_tilde=1.0)
    centres = tuple(b.center for b in LOOP.boxes)
    uppers = tuple(ctl.box_bounds(b)[1] for b in LOOP.boxes)
    assert LOOP.advance(centres, ev, 1.0) == uppers
    assert readable_advance(LOOP, centres, ev, 1.0, None, None) == uppers
    past = tuple(tuple(c + 1.5 * r for c, r in zip(b.center, b.half_width)) for b in LOOP.boxes)
    still = ctl.Evaluation(*(0.0,) * 13, *((0.0,) * n for n in SIZES))
    assert LOOP.advance(past, still, 0.02) == uppers


# --- closed-loop linearization (docs/controller.md) -------------------------------------
def closed_loop(V, flexible=True, adapt=True):
    """(F, z0, scale): z = (plant state, theta_hat); F = dz/dt with the reference at
    rest on the trim at V, qbar = 1800 psf, alpha = 2 deg, estimates nominal."""
    vehicle = Vehicle(params.perturbed(), flexible=flexible)
    t = trim(vehicle, V, 1800.0, 2 * DEG)
    ref = Reference(V, 1800.0, 2 * DEG, 0.5, 1.0, 0.9)
    sig = ref.signals(ref.initial_state(V, 2 * DEG), 0.0)
    loop = ctl.make_inner_loop()

    def split(z):
        return tuple(z[:11]), (tuple(z[11:11 + P1]), tuple(z[11 + P1:11 + P1 + P2]),
                               tuple(z[11 + P1 + P2:]))

    def F(z):
        x, th = split(z)
        ev = loop.evaluate(x, sig, th)
        f = vehicle.derivatives(x, (ev.Phi, ev.delta_c, ev.delta_e))
        r = loop.rates(ev, th) if adapt else ((0.0,) * P1, (0.0,) * P2, (0.0,) * P3)
        return np.array(list(f) + [v for a in r for v in a])

    def step(z, dt):
        x, th = split(z)
        ev = loop.evaluate(x, sig, th)
        u = (ev.Phi, ev.delta_c, ev.delta_e)
        x1 = advance(lambda y: vehicle.derivatives(y, u), x, dt, 0.002)
        th1 = [a + dt * b for A, B in zip(th, loop.rates(ev, th)) for a, b in zip(A, B)]
        return np.array(list(x1) + th1)

    z0 = np.array(list(t.x) + [v for a in ctl.NOMINAL for v in a])
    scale = np.array([V, 1e3, 1e-2, 1e-2, 1e-2] + [0.1, 1.0] * 3
                     + [abs(v) for a in ctl.NOMINAL for v in a])
    return F, step, z0, scale


def jacobian(F, z0, scale, rel=1e-6):
    J = np.zeros((len(z0), len(z0)))
    for j in range(len(z0)):
        d = rel * scale[j]
        zp, zm = z0.copy(), z0.copy()
        zp[j] += d
        zm[j] -= d
        J[:, j] = (F(zp) - F(zm)) / (2 * d)
    return J


def eigenvalues(V, flexible=True, adapt=True):
    F, _, z0, scale = closed_loop(V, flexible, adapt)
    ev = np.linalg.eigvals(jacobian(F, z0, scale))
    return np.array(sorted(ev, key=lambda e: (abs(e.imag), e.real)))


def bending(ev):
    """(frequency, damping) of the three lightly damped pairs, by frequency."""
    pairs = [e for e in ev if e.imag > 5.0]
    return sorted((abs(e), -e.real / abs(e)) for e in pairs)


def discrete_eigenvalues(V, dt):
    _, step, z0, scale = closed_loop(V)
    return np.linalg.eigvals(jacobian(lambda z: step(z, dt), z0, scale))


@pytest.mark.parametrize("V", CLIMB_ENDS)
def test_rigid_closed_loop_eigenvalues_are_minus_the_gains(V):
    ev = eigenvalues(V, flexible=False, adapt=False)
    ev = sorted(e.real for e in ev if abs(e) > 1e-7)
    assert all(abs(e.imag) < 1e-9 for e in eigenvalues(V, False, False))
    assert ev == pytest.approx(sorted(-g for g in ctl.DEFAULT_GAINS), rel=1e-5)


@pytest.mark.parametrize("V", CLIMB_ENDS)
def test_flexible_closed_loop_is_stable_and_keeps_the_bending_damping(V):
    for adapt in (False, True):
        ev = eigenvalues(V, adapt=adapt)
        moving = ev[np.abs(ev) > 1e-6]
        assert np.all(moving.real < 0)
        modes = bending(ev)
        assert [w for w, _ in modes] == pytest.approx([21.17, 53.92, 109.1], rel=0.01)
        assert all(z > 0.019 for _, z in modes)
    # 35 = 38 - 3 parameter directions that no error excites: marginal, not unstable
    assert len(ev) - len(moving) == P1 + P2 + P3 - 3


@pytest.mark.parametrize("V", CLIMB_ENDS)
def test_sampled_closed_loop_is_stable_at_the_climb_step(V):
    from studies.climb import STEP
    mu = discrete_eigenvalues(V, STEP)
    moving = mu[np.abs(mu - 1) > 1e-7]
    assert np.max(np.abs(moving)) < 1.0
    assert len(mu) - len(moving) == P1 + P2 + P3 - 3


# --- the FMU --------------------------------------------------------------------------
def test_controller_fmu_validates_and_declares_units_and_dependencies(project_fmus):
    fmu = project_fmus["controller"]
    assert validate(fmu) == []
    md = read_model_description(fmu)
    names = {v.valueReference: v.name for v in md.modelVariables}
    deps = {o.variable.name: sorted(names[d.valueReference] for d in o.dependencies)
            for o in md.outputs}
    assert deps["Phi"] == sorted(("V", "h", "gamma", "theta", "V_ref", "V_ref_dot"))
    assert deps["theta1_CT_Phi_0"] == [] and deps["theta3_CM_de"] == []
    # Phi_applied: with applied_inputs (the hedging baseline) the delta law's thrust
    # terms read it; a dependency declared for every parameter value
    assert set(deps["delta_e"]) == set(("V", "h", "gamma", "theta", "Q") + SIGNALS
                                       + ("Phi_applied",))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["V"].unit == "ft/s" and by_name["Phi"].unit == "1"
    assert md.coSimulation.canGetAndSetFMUstate


def _operating_point():
    """Plant state slightly off a moving reference: every term of the law is active."""
    t = trim(Vehicle(), 9000.0, 1800.0, 2 * DEG)
    x = dict(V=9000.5, h=t.h - 3.0, gamma=1e-4, theta=2.1 * DEG, Q=1e-3)
    ref = dict(zip(SIGNALS, (9001.0, 6.0, -0.12, t.h, 20.0, 0.5, 0.01,
                             2 * DEG, 1e-3, 1e-4)))
    return {**x, **ref}


def test_controller_fmu_outputs_depend_exactly_on_the_declared_inputs(project_fmus):
    from fmi_run import SingleFmu
    md = read_model_description(project_fmus["controller"])
    names = {v.valueReference: v.name for v in md.modelVariables}
    real_outputs = [o for o in md.outputs if o.variable.type == "Real"]
    fmu = SingleFmu(project_fmus["controller"])
    try:
        point = _operating_point()
        fmu.set(point)
        out_names = [o.variable.name for o in real_outputs]
        base = fmu.get(*out_names)
        for name, value in point.items():
            fmu.set({name: value * (1 + 1e-6) + 1e-7})
            moved = {n for n, a, b in zip(out_names, base, fmu.get(*out_names)) if a != b}
            fmu.set({name: value})
            declared = {o.variable.name for o in real_outputs
                        if name in {names[d.valueReference] for d in o.dependencies}}
            assert moved == declared, name
    finally:
        fmu.close()


def test_controller_fmu_state_get_set_restores_the_estimates(project_fmus):
    from fmi_run import SingleFmu
    fmu = SingleFmu(project_fmus["controller"])
    try:
        fmu.set(_operating_point())
        watch = ("theta1_CT_Phi_0", "theta2_CL_a", "theta3_CM_0", "delta_e")
        for _ in range(20):
            fmu.step(0.02)
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)
        first = []
        for _ in range(10):
            fmu.step(0.02)
            first.append(fmu.get(*watch))
        fmu.fmu.setFMUstate(state)
        again = []
        for _ in range(10):
            fmu.step(0.02)
            again.append(fmu.get(*watch))
        fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(blob))
        fmu.step(0.02)
        assert again == first and fmu.get(*watch) == first[0]
        nominal = [ctl.NOMINAL[0][3], ctl.NOMINAL[1][0], ctl.NOMINAL[2][10]]
        assert all(a != b for a, b in zip(first[-1], nominal))  # the estimates moved
    finally:
        fmu.close()


def table(V):
    """The numbers of docs/controller.md at speed V."""
    lines = [f"V = {V:g} ft/s, qbar = 1800 psf, alpha = 2 deg"]
    for label, flexible, adapt in (("rigid, estimates frozen", False, False),
                                   ("flexible, estimates frozen", True, False),
                                   ("flexible, adaptive", True, True)):
        ev = eigenvalues(V, flexible, adapt)
        moving = [e for e in ev if abs(e) > 1e-6 and e.imag >= 0]
        slow = [f"{e.real:.4f}{e.imag:+.4f}j" for e in moving if abs(e.imag) < 5]
        lines.append(f"  {label}: {', '.join(slow)}")
        if flexible:
            lines.append("    bending: " + ", ".join(f"{w:.2f} rad/s zeta {z:.5f}"
                                                    for w, z in bending(ev)))
    for dt in (0.01, 0.02, 0.05, 0.1):
        mu = discrete_eigenvalues(V, dt)
        moving = mu[np.abs(mu - 1) > 1e-7]
        lines.append(f"  sampled at {dt:g} s: spectral radius {np.max(np.abs(moving)):.6f}")
    return "\n".join(lines)


if __name__ == "__main__":
    for V in CLIMB_ENDS:
        print(table(V))


def test_controller_fmu_holds_the_trim_on_zero_inputs_before_any_real_value(project_fmus):
    """fmpy.ssp and container FMUs set every connected input to 0 before the first
    doStep (the container already in initialisation). Until a valid input reaches
    a doStep, law (3) is evaluated at the inputs' start values (the initial trim)
    with a warning; a zero V afterwards is an error that names V."""
    from fmpy.fmi1 import FMICallException
    from fmi_run import SingleFmu
    log = []
    fmu = SingleFmu(project_fmus["controller"], log=log)
    ref = SingleFmu(project_fmus["controller"])
    outputs = ("Phi", "delta_c", "delta_e", "theta1_CT_Phi_0", "theta2_CL_a")
    try:
        zeros = {n: 0.0 for n in ("V", "h", "gamma", "theta", "Q") + SIGNALS + ("t_x", "t_ref")}
        fmu.set(zeros)
        assert fmu.get(*outputs) == ref.get(*outputs)      # feedthrough read: the trim
        ref.set({"t_x": 0.0, "t_ref": 0.0})
        fmu.step(0.02)
        ref.step(0.02)
        assert fmu.get(*outputs) == ref.get(*outputs)
        fmu.set({**_operating_point(), "t_x": 0.04, "t_ref": 0.04})
        fmu.step(0.02)                                     # a valid input has arrived
        fmu.set({"V": 0.0})
        with pytest.raises(FMICallException):
            fmu.step(0.02)
    finally:
        fmu.close()
        ref.close()


def test_controller_fmu_predicts_inputs_a_step_old(project_fmus):
    """With t_x, t_ref at the step's start (Jacobi), the outputs after doStep are law
    (3) at the inputs predicted to the step's end (hypersonic.laws.sampling) with the
    new estimates; with them at the step's end, at the inputs as held."""
    from fmi_run import SingleFmu
    from hypersonic.laws.sampling import predict_measured, predict_reference
    point = _operating_point()
    x = tuple(point[n] for n in ("V", "h", "gamma", "theta", "Q"))
    r = tuple(point[n] for n in SIGNALS)
    fresh, stale = SingleFmu(project_fmus["controller"]), SingleFmu(project_fmus["controller"])
    try:
        u = tuple(stale.get("Phi", "delta_c", "delta_e"))
        est = [tuple(stale.get(*(f"theta{i + 1}_{n}" for n in names)))
               for i, names in enumerate((THETA1, THETA2))]
        fresh.set({**point, "t_x": 0.02, "t_ref": 0.02})
        stale.set({**point, "t_x": 0.0, "t_ref": 0.0})
        fresh.step(0.02)
        stale.step(0.02)
        names = [f"theta{i + 1}_{n}" for i, g in enumerate((THETA1, THETA2, THETA3)) for n in g]
        assert fresh.get(*names) == stale.get(*names)      # the same adaptation
        assert fresh.get("Phi_cmd") != stale.get("Phi_cmd")
        predicted = {**dict(zip(("V", "h", "gamma", "theta", "Q"),
                                predict_measured(x, est[0], est[1], u, 0.02))),
                     **dict(zip(SIGNALS, predict_reference(r, 0.02))), "t_x": 0.02, "t_ref": 0.02}
        # the fresh FMU, read with the predicted inputs (feedthrough): the stale one's output
        fresh.set(predicted)
        assert fresh.get("Phi_cmd", "delta_e_cmd") == pytest.approx(
            stale.get("Phi_cmd", "delta_e_cmd"), rel=1e-12)
    finally:
        fresh.close()
        stale.close()


# --- the surface law on B2's and B3's sparsity (hot path) against its readable twin ---
@settings(max_examples=300, deadline=None)
@given(V=st.floats(7500, 11000), qbar=st.floats(182.5, 2200), gamma=st.floats(-3 * DEG, 3 * DEG),
       alpha=st.floats(-5 * DEG, 5 * DEG), phi=st.floats(0.05, 1.5),
       f2=st.lists(face, min_size=P2, max_size=P2), f3=st.lists(face, min_size=P3, max_size=P3),
       rhs=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
       delta=st.tuples(st.floats(-0.35, 0.35), st.floats(-0.35, 0.35)))
def test_the_sparse_surface_law_equals_the_readable_one_bit_for_bit(V, qbar, gamma, alpha, phi,
                                                                     f2, f3, rhs, delta):
    """delta_from_parts and _surface_regressor_at (what InnerLoop.evaluate runs) give
    the values of delta_from_regressors and _surface_regressor to the last bit, for
    estimates anywhere in and past Theta_2, Theta_3: they skip only products with
    the zero entries of B2's and B3's deflection columns."""
    from hypersonic.laws.design_model import B2C_AT, B2E_AT, B3C_AT, B3E_AT, regressors

    x = (V, altitude(qbar, V), gamma, gamma + alpha, 0.0)
    r = regressors(x, phi)
    for column, at in ((r[3], B2C_AT), (r[4], B2E_AT), (r[6], B3C_AT), (r[7], B3E_AT)):
        assert [j for j, c in enumerate(column) if c != 0.0] == [at]   # the sparsity used
    th2, th3 = (tuple(c + a * w for c, a, w in zip(b.center, fs, b.half_width))
                for b, fs in zip(LOOP.boxes[1:], (f2, f3)))
    assert ctl.delta_from_parts(th2, th3, r, *rhs) == ctl.delta_from_regressors(th2, th3, r, *rhs)
    assert (ctl._surface_regressor_at(r[2], r[3], r[4], delta, B2C_AT, B2E_AT)
            == ctl._surface_regressor(r[2], r[3], r[4], delta))
    assert (ctl._surface_regressor_at(r[5], r[6], r[7], delta, B3C_AT, B3E_AT)
            == ctl._surface_regressor(r[5], r[6], r[7], delta))


# --- v1's step rule at the controller (docs/guidance.md, section 6b) ----------------------
def _controller_near_phi0(v1_fraction=None, distance=0.004, push=2.0):
    """A controller holding fresh inputs (age 0) at which law (3) sits `distance`
    above Phi_0, and a v1 that would move it `push` times that distance down in one
    step (v1 along +Gamma1 w1 lowers Phi: Phi_theta1 = -w1 / (theta1_hat^T B1))."""
    from hypersonic.components.controller import Controller
    from hypersonic.laws.design_model import THETA1 as names1

    values = {} if v1_fraction is None else {"v1_fraction": v1_fraction}
    c = Controller.create(values)
    d, t, dt = c.__dict__, 150.0, 0.02
    V_ref = 10500.0
    h = altitude(1800.0, V_ref)
    ref = dict(zip(SIGNALS, (V_ref, 0.0, 0.0, h, 0.0, 0.0, 0.0, 2 * DEG, 0.0, 0.0)))

    def law3(dV):
        x = (V_ref + dV, h, 0.0, 2 * DEG, 0.0)
        return c.loop.evaluate(x, tuple(ref.values()), c.estimates)

    trim_phi, slope = law3(0.0).Phi_cmd, (law3(1.0).Phi_cmd - law3(-1.0).Phi_cmd) / 2.0
    dV = (params.PHI_0 + distance - trim_phi) / slope
    ev = law3(dV)
    d.update(ref)
    d.update(V=V_ref + dV, h=h, gamma=0.0, theta=2 * DEG, Q=0.0, t_x=t + dt, t_ref=t + dt)
    wgw = sum(g * w * w for g, w in zip(c.loop.gamma[0], ev.reg1))
    den = sum(a * b for a, b in zip(c.estimates[0], ctl.regressors((V_ref, h, 0.0, 2 * DEG, 0.0), 0.0)[1]))
    M = push * distance * den / (dt * wgw)
    for n, g, w in zip(names1, c.loop.gamma[0], ev.reg1):
        d[f"v1_{n}"] = g * w * M
    return c, t, dt, ev.Phi_cmd


def test_controller_keeps_half_the_distance_to_phi0_whatever_v1_it_receives():
    """Under Jacobi the guidance's v1 reaches the controller a step after the
    guidance scaled it, for other estimates and another state; the controller
    scales it again so that its own next law (3) keeps half the distance to Phi_0.
    Without the rule (v1_fraction = 0) the same step crosses Phi_0."""
    c, t, dt, phi = _controller_near_phi0()
    c.prepare_step()
    c.step(t, dt)
    assert 0.0 < c.v1_scale < 1.0
    assert c.Phi_cmd >= params.PHI_0 + 0.5 * (phi - params.PHI_0) - 1e-12
    assert c.Phi_cmd < params.PHI_0 + 0.5 * (phi - params.PHI_0) + 1e-6   # tight: no more refused
    off, t, dt, _ = _controller_near_phi0(v1_fraction=0.0)
    off.prepare_step()
    off.step(t, dt)
    assert off.v1_scale == 1.0 and off.Phi_cmd < params.PHI_0


def test_controller_passes_a_v1_that_keeps_the_distance_unchanged():
    """A v1 whose step keeps the distance is applied whole (v1_scale 1): the rule
    changes nothing where it does not bind (the seed's climb is unchanged to the bit)."""
    c, t, dt, phi = _controller_near_phi0(push=0.2)
    c.prepare_step()
    c.step(t, dt)
    assert c.v1_scale == 1.0 and c.Phi_cmd > params.PHI_0 + 0.5 * (phi - params.PHI_0)


def test_before_its_first_step_the_controller_has_held_back_nothing_of_v1(project_fmus):
    """v1_scale is 1 until a step scales v1: a host reading the outputs at the start
    (and a record's first row) does not see the rule acting before any step."""
    from fmi_run import SingleFmu

    from hypersonic.components.controller import Controller

    assert Controller.create().v1_scale == 1.0
    run = SingleFmu(project_fmus["controller"])
    try:
        assert run.get("v1_scale") == [1.0]
    finally:
        run.close()
