"""The deflection guidance (hypersonic.laws.deflection_guidance, docs/surfaces.md): its
recomputation of law (3) against the controller's, every partial derivative and
the split against finite differences, the backward-Euler (proximal) step of
kappa_h, the variable-bandwidth filter, a short closed loop of the surfaces
scenario (default suite), and the surfaces climb's acceptance (slow)."""
import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from hypersonic import params
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.closed_loop import SampledLoop
from hypersonic.laws.controller import DEFAULT_GAINS, make_inner_loop
from hypersonic.laws.deflection_guidance import (HORIZON, DeflectionGuidance, DeflectionParams,
                                            SurfaceGains, barrier_slope, barrier_terms, jerk,
                                            jerk_dk, surface_law)
from hypersonic.laws.design_model import theta_true
from hypersonic.params import DEG, DELTA_MAX, DELTA_RATE_MAX
from hypersonic.laws.reference import Reference
from hypersonic.scenario import SEED, SURFACES

GROUPS = [g for g in params.GROUPS if g not in ("surface_drag", "flex")]
GAINS = SurfaceGains(DEFAULT_GAINS.k_h, DEFAULT_GAINS.k_gamma, DEFAULT_GAINS.k_theta,
                     DEFAULT_GAINS.k_Q)
OMEGA_H = 0.5
DT = SEED.step

multipliers = st.fixed_dictionaries({g: st.floats(0.9, 1.1) for g in GROUPS})
# flight near the surfaces climb, and a reference state near it
point = dict(V=st.floats(8800, 10600), qbar=st.floats(1600, 1900),
             gamma=st.floats(-1 * DEG, 1 * DEG), alpha=st.floats(1.5 * DEG, 2.5 * DEG),
             Q=st.floats(-1 * DEG, 1 * DEG), dV=st.floats(-5, 5), dh=st.floats(-500, 500),
             hr1=st.floats(-60, 60), hr2=st.floats(-5, 5), kappa=st.floats(0.0, 2.0),
             kappa_dot=st.floats(-0.1, 0.1), phi=st.floats(0.2, 0.8), m=multipliers)


def central(f, x0, h):
    return (f(x0 + h) - f(x0 - h)) / (2 * h)


def setup(V, qbar, gamma, alpha, Q, dV, dh, hr1, hr2, kappa, kappa_dot, phi, m):
    h = altitude(qbar, V)
    x = (V, h, gamma, gamma + alpha, Q)
    th = theta_true(params.perturbed(m))
    ref = Reference(SEED.V_inf, qbar, SEED.alpha, OMEGA_H, 1.0, 0.9)
    s = (V + dV, h + dh, hr1, hr2, SEED.alpha, 0.0)
    return x, th, ref, s


def guidance(ref, **kw):
    return DeflectionGuidance(DeflectionParams(kappa_h_star=OMEGA_H, **kw), ref, GAINS, None)


# --- law (3) recomputed ---------------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(**point, hr3=st.floats(-50, 50))
def test_surface_law_is_the_controllers_and_c_its_partial_in_the_jerk(hr3, **kw):
    x, th, ref, s = setup(**kw)
    loop = make_inner_loop()            # no saturation, no deflection drag: law (3) itself
    sig = list(ref.signals(s, kw["kappa"], kw["kappa_dot"]))
    sig[6] = hr3
    ev = loop.evaluate(x, tuple(sig), th)
    dc, de, cc, ce = surface_law(x, tuple(sig), th[1], th[2], ev.Phi, GAINS)
    assert (dc, de) == (ev.delta_c_cmd, ev.delta_e_cmd)      # the same value, to the bit

    def law(u, j):
        sig2 = list(sig)
        sig2[6] = u
        e = loop.evaluate(x, tuple(sig2), th)
        return (e.delta_c_cmd, e.delta_e_cmd)[j]
    for j, c in enumerate((cc, ce)):
        assert c == pytest.approx(central(lambda u: law(u, j), hr3, 1.0), rel=1e-6, abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(**point, k=st.floats(0.0, 2.0))
def test_law_point_is_law_3_at_each_bandwidth(k, **kw):
    """delta(k) = D + c u(k) at the held point equals law (3) at the signals of the
    filter with bandwidth k (the affine split in h_ref''')."""
    x, th, ref, s = setup(**kw)
    g = guidance(ref)
    pt = g.law_point(s, kw["kappa"], kw["kappa_dot"], x, th[1], th[2], kw["phi"])
    sig = ref.signals(s, kw["kappa"], kw["kappa_dot"], k)
    want = surface_law(x, sig, th[1], th[2], kw["phi"], GAINS)[:2]
    got = g.deflections(pt, k)
    for a, b in zip(got, want):
        assert a == pytest.approx(b, rel=1e-10, abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(**point, hr3=st.floats(-50, 50))
def test_g2_is_law_3s_partial_in_h_ref_ddot(hr3, **kw):
    """surface_law's sensitivity g2 = d delta / d h_ref'' (analytic: docstring) against
    central differences of the controller's law (3) in h_ref''."""
    x, th, ref, s = setup(**kw)
    loop = make_inner_loop()
    sig = list(ref.signals(s, kw["kappa"], kw["kappa_dot"]))
    sig[6] = hr3
    ev = loop.evaluate(x, tuple(sig), th)
    out = surface_law(x, tuple(sig), th[1], th[2], ev.Phi, GAINS, True)
    assert out[:4] == surface_law(x, tuple(sig), th[1], th[2], ev.Phi, GAINS)

    def law(h2, j):
        sig2 = list(sig)
        sig2[5] = h2
        e = loop.evaluate(x, tuple(sig2), th)
        return (e.delta_c_cmd, e.delta_e_cmd)[j]
    for j, g2 in enumerate(out[4:]):
        assert g2 == pytest.approx(central(lambda v: law(v, j), sig[5], 0.1), rel=1e-6,
                                   abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(**point, k=st.floats(0.0, 2.0), T=st.floats(0.01, 1.0))
def test_predicted_deflections_are_law_3_after_the_held_jerk(k, T, **kw):
    """delta_p(k) = D + (c + T_p g2) u(k) is law (3) at the reference whose h_ref'' has
    moved by T_p u(k) with the jerk u(k) held (x, h_ref, h_ref' held)."""
    x, th, ref, s = setup(**kw)
    g = guidance(ref, horizon=T)
    pt = g.law_point(s, kw["kappa"], kw["kappa_dot"], x, th[1], th[2], kw["phi"])
    u = jerk(k, pt.e0, pt.h1, pt.h2)
    sig = list(ref.signals(s, kw["kappa"], kw["kappa_dot"], 0.0))
    sig[5] += T * u
    sig[6] = u
    want = surface_law(x, tuple(sig), th[1], th[2], kw["phi"], GAINS)[:2]
    for a, b in zip(g.predicted(pt, k), want):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-11)


def test_horizon_zero_is_the_barrier_without_predicted_terms():
    x, th, ref, s = setup(V=SEED.V0, qbar=SURFACES.qbar, gamma=0.0, alpha=SEED.alpha, Q=0.0,
                          dV=0.0, dh=-50.0, hr1=0.0, hr2=0.0, kappa=0.0, kappa_dot=0.0, phi=0.4,
                          m={})
    assert DeflectionParams(kappa_h_star=OMEGA_H).horizon == HORIZON > 0.0
    g0, g1 = guidance(ref, horizon=0.0), guidance(ref)
    p0 = g0.law_point(s, 0.0, 0.0, x, th[1], th[2], 0.4)
    p1 = g1.law_point(s, 0.0, 0.0, x, th[1], th[2], 0.4)
    assert p0.cp is None and p1.cp is not None and p0[:5] == p1[:5]
    prev = g0.deflections(p0, 0.3)
    d = g0.deflections(p0, 0.35)
    r = tuple((a - b) / DT for a, b in zip(d, prev))
    assert g0.barrier(p0, 0.35, prev, DT) == barrier_terms(
        d + r, (DELTA_MAX, DELTA_MAX, DELTA_RATE_MAX, DELTA_RATE_MAX), g0.p.b0)
    assert math.isfinite(g0.barrier(p0, 0.35, prev, DT))
    assert g1.barrier(p1, 0.35, prev, DT) > g0.barrier(p0, 0.35, prev, DT)
    for bad in (-0.1, math.inf, math.nan):
        with pytest.raises(ValueError, match="horizon"):
            DeflectionParams(kappa_h_star=OMEGA_H, horizon=bad)


@given(k=st.floats(0.0, 3.0), e0=st.floats(-2000, 2000), h1=st.floats(-100, 100),
       h2=st.floats(-10, 10))
def test_jerk_and_its_k_derivative(k, e0, h1, h2):
    w = k
    assert jerk(k, e0, h1, h2) == pytest.approx(w ** 3 * e0 - 3 * w * w * h1 - 3 * w * h2,
                                                rel=1e-12, abs=1e-9)
    assert jerk_dk(k, e0, h1, h2) == pytest.approx(
        central(lambda v: jerk(v, e0, h1, h2), k, 1e-5), rel=1e-7, abs=1e-6)


@given(v=st.floats(-0.99, 0.99), lim=st.floats(0.01, 1.0))
def test_barrier_slope_and_domain(v, lim):
    v = v * lim
    assert barrier_slope(v, lim) == pytest.approx(
        central(lambda y: barrier_terms((y,), (lim,), 0.0), v, 1e-7 * lim), rel=1e-5, abs=1e-6)
    assert math.isinf(barrier_terms((lim,), (lim,), 0.0))
    assert barrier_terms((0.0,), (lim,), 0.3) == 0.3


@settings(max_examples=150, deadline=None)
@given(**point, k=st.floats(0.02, 1.9), r=st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8)))
def test_l_kappa_h_is_the_barriers_k_derivative(k, r, **kw):
    """l_kh = d b_h / d kappa_h, the coefficient of kappa_h_dot in the split of b_h_dot,
    with the rate terms (prev: a command one step before, at r of the limit)."""
    x, th, ref, s = setup(**kw)
    g = guidance(ref)
    pt = g.law_point(s, kw["kappa"], kw["kappa_dot"], x, th[1], th[2], kw["phi"])
    d = g.deflections(pt, k)
    prev = tuple(dj - DT * rj * DELTA_RATE_MAX for dj, rj in zip(d, r))
    assume(math.isfinite(g.barrier(pt, k, prev, DT)))
    step = 1e-6
    assume(all(math.isfinite(g.barrier(pt, k + e, prev, DT)) for e in (-step, step)))
    got = g.l_kappa(pt, k, prev, DT)
    want = central(lambda v: g.barrier(pt, v, prev, DT), k, step)
    assert got == pytest.approx(want, rel=1e-4, abs=1e-6)
    # positions only (the start's barrier)
    assume(math.isfinite(g.barrier(pt, k)))
    assert g.l_kappa(pt, k) == pytest.approx(central(lambda v: g.barrier(pt, v), k, step),
                                             rel=1e-4, abs=1e-6)


# --- the kappa_h step --------------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(**point, k_n=st.floats(0.0, 1.9), rho=st.floats(0.01, 2.0),
       r=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)))
def test_proximal_step_is_the_backward_euler_step_and_keeps_the_limits(k_n, rho, r, **kw):
    x, th, ref, s = setup(**kw)
    g = guidance(ref)
    p = g.p
    pt = g.law_point(s, kw["kappa"], kw["kappa_dot"], x, th[1], th[2], kw["phi"])
    d = g.deflections(pt, k_n)
    prev = tuple(dj - DT * rj * DELTA_RATE_MAX for dj, rj in zip(d, r))
    k, inside = g.proximal_step(k_n, DT, rho, pt, prev, DT)
    assert 0.0 <= k <= p.kappa_h_max
    if not inside:   # no k keeps the limits: k minimises the excess, which is >= 1
        assert g.excess(pt, k, prev, DT) >= 1.0
        return
    dk = g.deflections(pt, k)
    assert all(abs(v) < DELTA_MAX for v in dk)
    assert all(abs(a - b) / DT < DELTA_RATE_MAX for a, b in zip(dk, prev))
    assume(1e-6 < k < p.kappa_h_max - 1e-6)
    # interior: k = k_n + dt kappa_h_dot(k), the backward-Euler equation of the law
    lk = g.l_kappa(pt, k, prev, DT)
    residual = k - k_n - DT * g.kappa_rate(k, rho, lk)
    assert abs(residual) <= 1e-7 * (1.0 + DT * p.eps1 * rho * abs(lk))


@settings(max_examples=300, deadline=None)
@given(**point, k_n=st.floats(0.0, 1.9), rho=st.floats(0.01, 2.0),
       r=st.tuples(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9)))
def test_certified_step_is_the_searchs_minimiser(k_n, rho, r, **kw):
    """Where the certified step's test passes, its k is the search's (the readable
    proximal_search), to the search's tolerance; where it fails the step is the
    search's itself."""
    x, th, ref, s = setup(**kw)
    g = guidance(ref)
    pt = g.law_point(s, kw["kappa"], kw["kappa_dot"], x, th[1], th[2], kw["phi"])
    d = g.deflections(pt, k_n)
    prev = tuple(dj - DT * rj * DELTA_RATE_MAX for dj, rj in zip(d, r))
    certified = g.certified_step(k_n, DT, rho, pt, prev, DT)
    searched = g.proximal_search(k_n, DT, rho, pt, prev, DT)
    if certified is None:
        assert g.proximal_step(k_n, DT, rho, pt, prev, DT) == searched
        return
    assert searched[1]
    assert certified == pytest.approx(searched[0], abs=1e-12)
    assert g.proximal_step(k_n, DT, rho, pt, prev, DT) == (certified, True)


@settings(max_examples=100, deadline=None)
@given(k_n=st.floats(0.0, 1.9), rho=st.floats(0.01, 2.0), h=st.sampled_from([DT, math.inf]))
def test_certified_step_at_rest_is_the_closed_form(k_n, rho, h):
    """At rest (u = 0 for every k) G is the quadratic alone: the certified step is its
    minimiser (k_n + h eps1 omega_h) / (1 + h eps1), the slow manifold omega_h at h = inf."""
    V, q = SEED.V0, SEED.qbar
    ref = Reference(SEED.V_inf, q, SEED.alpha, OMEGA_H, 1.0, 0.9)
    x = (V, altitude(q, V), 0.0, SEED.alpha, 0.0)
    th = theta_true(params.perturbed())
    g = guidance(ref)
    pt = g.law_point(s := ref.initial_state(V, SEED.alpha), 0.0, 0.0, x, th[1], th[2], 0.4)
    assert s[2] == s[3] == 0.0
    prev = g.deflections(pt, 0.0)
    k = g.certified_step(k_n, h, rho, pt, prev, DT)
    e = g.p.eps1
    want = OMEGA_H if math.isinf(h) else (k_n + h * e * OMEGA_H) / (1.0 + h * e)
    assert k == pytest.approx(want, rel=1e-12)


def test_without_a_lever_kappa_h_relaxes_to_omega_h():
    """At rest (h_ref = h_c, no rates) u = 0 for every k: b_h does not depend on
    kappa_h, and the step is backward Euler of kappa_h_dot = -eps1 (kappa_h - omega_h)."""
    V, q = SEED.V0, SEED.qbar
    ref = Reference(SEED.V_inf, q, SEED.alpha, OMEGA_H, 1.0, 0.9)
    x = (V, altitude(q, V), 0.0, SEED.alpha, 0.0)
    th = theta_true(params.perturbed())
    g = guidance(ref)
    s = ref.initial_state(V, SEED.alpha)
    pt = g.law_point(s, 0.0, 0.0, x, th[1], th[2], 0.4)
    prev = g.deflections(pt, 0.0)
    k_n = 0.1
    k, inside = g.proximal_step(k_n, DT, 1.0, pt, prev, DT)
    eps = g.p.eps1
    assert inside and g.l_kappa(pt, k, prev, DT) == 0.0
    assert k == pytest.approx((k_n + DT * eps * OMEGA_H) / (1.0 + DT * eps), rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(**point)
def test_sampled_split_of_the_barriers_rate(**kw):
    """b_h(k+1) - b_h(k) = dt (l_0h + l_kh kappa_h_dot) + O(dkappa_h^2): l_0h is the
    barrier's change with kappa_h held, l_kh its k-derivative at the new point."""
    x, th, ref, s = setup(**kw)
    g = guidance(ref)
    kappa, kdot, phi = kw["kappa"], kw["kappa_dot"], kw["phi"]
    kh, rho, ev = g.start(s, kappa, kdot, x, th[1], th[2], phi)
    assume(ev.inside)
    for _ in range(2):   # the first step has no rate before it: l_0h from the second
        last = ev
        s = ref.advance(s, kappa, DT, 0.05, kh)
        k_n = kh
        kh, rho, ev = g.advance(s, kappa, kdot, kh, rho, last, x, th[1], th[2], phi, DT)
        assume(ev.inside)
    pt = g.law_point(s, kappa, kdot, x, th[1], th[2], phi)
    assert ev.l0_h == (g.barrier(pt, k_n, last.delta, DT) - last.b_h) / DT
    assert ev.l_kappa_h == g.l_kappa(pt, kh, last.delta, DT)
    dk = kh - k_n
    residual = ev.b_h - last.b_h - DT * (ev.l0_h + ev.l_kappa_h * ev.kappa_h_dot)
    curvature = abs(central(lambda v: g.l_kappa(pt, v, last.delta, DT), kh, 1e-6)) \
        if 1e-6 < kh else 0.0
    assert abs(residual) <= curvature * dk * dk + 1e-9 * (1.0 + abs(ev.b_h))


# --- the variable-bandwidth filter ------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(w=st.floats(0.05, 2.0), dh=st.floats(-800, 800), kappa=st.floats(0.0, 1.0))
def test_variable_bandwidth_filter_is_the_fixed_filter_at_that_bandwidth(w, dh, kappa):
    fixed = Reference(SEED.V_inf, SEED.qbar, SEED.alpha, w, 1.0, 0.9)
    today = Reference(SEED.V_inf, SEED.qbar, SEED.alpha, OMEGA_H, 1.0, 0.9)
    s = today.initial_state(SEED.V0, SEED.alpha, altitude(SEED.qbar, SEED.V0) + dh)
    assert today.advance(s, kappa, DT, 0.05, w) == fixed.advance(s, kappa, DT, 0.05)
    assert today.signals(s, kappa, 0.0, w) == fixed.signals(s, kappa, 0.0)
    assert today.advance(s, kappa, DT, 0.05, None) == today.advance(s, kappa, DT, 0.05)
    assert today.signals(s, kappa, 0.0, None) == today.signals(s, kappa, 0.0)


# --- the closed loop ----------------------------------------------------------------------
def surface_numbers(frame):
    t = frame["time"].to_numpy()
    dt = np.diff(t)
    d = [frame[f"controller.delta_{n}_cmd"].to_numpy() for n in ("c", "e")]
    pos = np.zeros(len(t) - 1, bool)
    rate = np.zeros(len(t) - 1, bool)
    for v in d:
        pos |= np.abs(v[1:]) > DELTA_MAX
        rate |= np.abs(np.diff(v) / dt) > DELTA_RATE_MAX
    return (float(np.sum(dt[pos | rate])), max(float(np.max(np.abs(v))) for v in d),
            max(float(np.max(np.abs(np.diff(v) / dt))) for v in d))


def surfaces_run(on: bool, stop: float):
    from studies.parameter_sets import scenario_parameters

    values = scenario_parameters(SURFACES, True, extra={**SURFACES.vehicle_parameters(),
                                                        "guidance.deflection_guidance": on})
    return SampledLoop(values).run(stop, SURFACES.step, stop_when_choked=True, commands=True)


def test_short_surfaces_climb_saturates_without_and_not_with_the_deflection_guidance():
    """The surfaces scenario's first 8 s (its saturation is in them), monolithic."""
    without, with_ = surfaces_run(False, 8.0), surfaces_run(True, 8.0)
    sat, pos, _ = surface_numbers(without)
    assert sat > 1.0 and pos > DELTA_MAX
    sat, pos, rate = surface_numbers(with_)
    assert sat == 0.0 and pos < DELTA_MAX and rate < DELTA_RATE_MAX
    assert not with_["plant.choked"].any() and with_["guidance.deflection_inside"].all()
    assert (with_["plant.Phi_ch"] - with_["plant.Phi"]).min() > 0.0
    # the guidance's recomputed law is the command it steers, within the rate
    # approximation's error (the estimates move within the step)
    err = (with_["guidance.delta_e_guidance"] - with_["controller.delta_e_cmd"]).abs().max()
    assert err < 0.01 * DELTA_MAX


def test_certified_step_along_the_surfaces_climb_is_the_search(monkeypatch):
    """The first 8 s of the surfaces climb (its saturation is in them): every step
    certified, and the run with the search alone the same to ~1e-12."""
    from hypersonic.laws import deflection_guidance as dg

    declined = []
    certified_step = dg.DeflectionGuidance.certified_step

    def counted(self, *args):
        k = certified_step(self, *args)
        declined.append(k is None)
        return k

    monkeypatch.setattr(dg.DeflectionGuidance, "certified_step", counted)
    fast = surfaces_run(True, 8.0)
    assert len(declined) == len(fast) - 1 and not any(declined)
    monkeypatch.setattr(dg.DeflectionGuidance, "certified_step", lambda self, *a: None)
    searched = surfaces_run(True, 8.0)
    for name, tol in (("guidance.kappa_h", 1e-11), ("controller.delta_c_cmd", 1e-11),
                      ("controller.delta_e_cmd", 1e-11), ("plant.h", 1e-8)):
        assert np.max(np.abs(fast[name].to_numpy() - searched[name].to_numpy())) < tol, name


def sample_18_run(horizon: float, stop: float):
    """studies.hedging_compare's adaptive run of the `surfaces` campaign's vehicle 18
    (studies.sweep's draw 18: seed 0, level 0.1), monolithic, T_p = horizon."""
    from hypersonic.components.guidance import with_horizon
    from studies.hedging_compare import adaptive_extra
    from studies.parameter_sets import guided_parameters
    from studies.sweep import draw_multipliers

    s = SURFACES
    values = guided_parameters(s.V0, s.V_inf, s.qbar, s.alpha, s.saturate, draw_multipliers(18),
                               s.kappa_star,
                               extra={**s.vehicle_parameters(), **adaptive_extra(s)})
    loop = SampledLoop(values, specs={"guidance": with_horizon(horizon)})
    return loop.run(stop, s.step, stop_when_choked=True, commands=True)


def test_surfaces_vehicle_18_chokes_without_the_predicted_terms_and_not_with_them():
    """Vehicle 18 of the surfaces campaign: without the predicted terms (T_p = 0)
    kappa_h's jerk builds h_ref'' until no kappa_h keeps delta_e inside (8.98 s),
    the commands run off and the engine chokes at 10.32 s; with T_p = HORIZON the
    commands stay inside (docs/surfaces.md, section 2b)."""
    myopic = sample_18_run(0.0, 12.0)
    assert myopic.attrs["events"] and myopic.attrs["events"][0]["time"] == pytest.approx(10.32)
    assert not myopic["guidance.deflection_inside"].all()
    run = sample_18_run(HORIZON, 12.0)
    assert not run.attrs["events"] and run["guidance.deflection_inside"].all()
    sat, pos, rate = surface_numbers(run)
    assert sat == 0.0 and pos < 0.9 * DELTA_MAX and rate < DELTA_RATE_MAX


def test_deflection_guidance_off_is_todays_loop():
    """Parameter false: the loop is today's (the same columns equal, to the bit)."""
    from studies.parameter_sets import scenario_parameters

    values = scenario_parameters(SEED, True)
    a = SampledLoop(values).run(3.0, DT)
    b = SampledLoop({**values, "guidance.deflection_guidance": False}).run(3.0, DT)
    assert a.equals(b)


def test_deflection_guidance_needs_the_adaptive_guidance():
    from hypersonic.components.base import ComponentError
    from studies.parameter_sets import scenario_parameters

    values = scenario_parameters(SEED, False)
    with pytest.raises(ComponentError, match="deflection_guidance needs"):
        SampledLoop({**values, "guidance.deflection_guidance": True})


# --- the FMU -------------------------------------------------------------------------------
def test_fmu_with_deflection_guidance_restores_and_serializes_its_state(project_fmus):
    from fmi_run import SingleFmu

    parameters = {"fixed_kappa": False, "deflection_guidance": True,
                  "qbar0_star": SEED.qbar, "qbar_star": SURFACES.qbar}
    fmu = SingleFmu(project_fmus["guidance"], parameters)
    names = ["kappa_h", "rho_h", "b_h", "h_ref_dddot", "delta_c_guidance", "delta_e_guidance",
             "delta_e_rate_guidance"]
    try:
        for _ in range(10):
            fmu.step(DT)
        assert fmu.get("kappa_h")[0] != OMEGA_H
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)
        for _ in range(5):
            fmu.step(DT)
        after = fmu.get(*names)
        fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(blob))
        fmu.t = 10 * DT
        for _ in range(5):
            fmu.step(DT)
        assert fmu.get(*names) == after
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.close()


def test_fmu_predicts_the_state_for_the_deflection_barrier_as_for_phis(project_fmus):
    """x sampled at the step's start (Jacobi, guidance before plant): the FMU
    predicts it to the step's end once and evaluates both barriers there, so its
    outputs equal, to the bit, those of the same FMU given the predicted x as
    sampled at the step's end (the schedule in which it needs no prediction)."""
    from fmi_run import SingleFmu
    from hypersonic.laws.design_model import RIGID_STATE, THETA1, THETA2
    from hypersonic.laws.sampling import predict_measured

    parameters = {"fixed_kappa": False, "deflection_guidance": True,
                  "qbar0_star": SEED.qbar, "qbar_star": SURFACES.qbar}
    names = ["kappa_h", "rho_h", "b_h", "l_kappa_h", "delta_c_guidance", "delta_e_guidance",
             "delta_c_rate_guidance", "delta_e_rate_guidance", "h_ref_dddot", "kappa", "rho",
             "Phi_guidance", "deflection_inside"]
    late, fresh = SingleFmu(project_fmus["guidance"], parameters), \
        SingleFmu(project_fmus["guidance"], parameters)
    try:
        x = late.get(*RIGID_STATE)
        # off the trim, so that the prediction moves every state it predicts
        x = (x[0] + 5.0, x[1] - 20.0, x[2] + 0.2 * DEG, x[3] + 0.1 * DEG, x[4] + 0.3 * DEG)
        th1 = late.get(*(f"theta1_{n}" for n in THETA1))
        th2 = late.get(*(f"theta2_{n}" for n in THETA2))
        u = late.get("Phi", "delta_c", "delta_e")
        moved = 0.0
        for _ in range(15):
            t = late.t
            age = (t + DT) - t      # the FMU's age of t_x = t, to the bit
            xp = predict_measured(x, th1, th2, u, age)
            late.set({"t_x": t, **dict(zip(RIGID_STATE, x))})
            fresh.set({"t_x": t + DT, **dict(zip(RIGID_STATE, xp))})
            late.step(DT)
            fresh.step(DT)
            assert list(map(repr, late.get(*names))) == list(map(repr, fresh.get(*names)))
            moved = max(moved, abs(xp[2] - x[2]))
        assert moved > 0.0 and late.get("deflection_inside") == [True]
    finally:
        late.close()
        fresh.close()


@pytest.mark.slow
def test_surfaces_climb_acceptance(tmp_path):
    """`python -m orchestrator climb --scenario surfaces` (co-simulation, ~15 s)."""
    import subprocess
    import sys

    out = tmp_path / "surfaces"
    rc = subprocess.run([sys.executable, "-m", "orchestrator", "climb", "--scenario", "surfaces",
                         "--out", str(out), "--build", str(tmp_path / "build"), "--quiet"],
                        capture_output=True, text=True)
    assert rc.returncode == 0, rc.stderr
    summary = json.loads((out / "summary.json").read_text())
    without, with_ = summary["without_deflection_guidance"], summary["with_deflection_guidance"]
    assert without["saturated_time_s"] > 1.0
    assert with_["saturated_time_s"] == 0.0
    assert with_["max_abs_delta_c_deg"] < DELTA_MAX / DEG
    assert with_["max_abs_delta_e_deg"] < DELTA_MAX / DEG
    assert with_["max_abs_delta_rate_deg_s"] < DELTA_RATE_MAX / DEG
    assert not with_["choked"] and with_["min_phi_margin"] > 0.0
    assert abs(with_["final_V"] - SURFACES.V_inf) < 1.0     # the manoeuvre completed
    for name in ("surfaces_fig2_inputs.png", "surfaces_fig3_velocity.png",
                 "surfaces_fig4_kappa_rho.png"):
        assert (out / name).stat().st_size > 0
