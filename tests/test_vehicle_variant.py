"""Parker's vehicle variant (docs/vehicle.md, sections 2-3): the re-derived engine,
the design model's deflection-drag term, and the `parker` scenario."""
from __future__ import annotations

import math

import pytest

from hypersonic.vehicle import choking, spline
from hypersonic.laws import controller as law
from hypersonic.vehicle.atmosphere import qbar as dynamic_pressure
from hypersonic.laws.design_model import deflection_drag_coefficients, deflection_drag_rate, dot
from hypersonic.laws.guidance import held_point, phi_at
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG, ENGINES, ENVELOPE, PHI_0, engine, perturbed
from hypersonic.laws.reference import Reference
from hypersonic.scenario import PARKER, SCENARIOS, SEED
from hypersonic.vehicle.trim import trim
from studies.climb import run_guided, vehicle_variant

CORNER = (5.0 * DEG, 182.5, 7500.0)          # Table I's least-energy corner (alpha, qbar, V)
PARKER_POINT = (1.5153 * DEG, 2000.0, 7702.0808)


# --- the engine ------------------------------------------------------------------------
def test_the_seed_engine_is_the_table_and_its_spline_the_module_functions():
    assert engine("seed") == {"A2_A1": 0.040, "eta_c": 1.0}
    # the readable pair is the module functions; the compiled one runs the same
    # operations on the same table (tests/test_kernels.py holds them bit for bit)
    assert spline.functions("seed", compiled=False) == (spline.phi_ch, spline.phi_ch_with_gradient)
    point = (2 * DEG, 1800.0, 9000.0)
    assert [f(*point) for f in spline.functions("seed")] == [
        spline.phi_ch(*point), spline.phi_ch_with_gradient(*point)]
    assert choking.phi_ch_exact(2 * DEG, 1800.0, 9000.0, "seed") == choking.phi_ch_exact(
        2 * DEG, 1800.0, 9000.0)
    with pytest.raises(KeyError, match="unknown engine 'nope'"):
        engine("nope")


def test_the_parker_engine_meets_its_design_rules():
    """eta_c = 0.9; A2/A1 the smallest with Phi_ch >= Phi_0 over Table I: at the
    binding corner it holds, a 1% stronger contraction breaks it; the burner-entry
    temperature at Parker's design point stays below 1440 K = 2592 R."""
    e = engine("parker")
    assert e["eta_c"] == 0.9 and ENGINES["parker"]["A2_A1"].source == "chosen"
    assert PHI_0 <= choking.phi_ch_exact(*CORNER, "parker") < PHI_0 + 0.002
    saved = ENGINES["parker"]["A2_A1"]
    try:
        ENGINES["parker"]["A2_A1"] = type(saved)(0.99 * saved.value, "1", "chosen")
        try:
            below = choking.phi_ch_exact(*CORNER, "parker") < PHI_0
        except choking.InletUnstart:
            below = True
        assert below
    finally:
        ENGINES["parker"]["A2_A1"] = saved
    s = choking.station_states(*PARKER_POINT, "parker")
    assert 2400.0 < s["T2"] < 2592.0 and s["M2"] > 1.0
    # lowering eta_c from its bound raises the limit (more fuel before choking)
    assert choking.phi_ch_exact(*PARKER_POINT, "parker") > choking.phi_ch_exact(*PARKER_POINT)


def test_the_parker_spline_follows_its_engine():
    value, grad = spline.functions("parker")
    assert spline.data_path("parker").name == "phi_ch_spline_parker.json"
    assert spline.functions("parker", compiled=False)[0].__self__.meta["engine"]["eta_c"] == 0.9
    for a, q, v in ((2 * DEG, 1800.0, 9000.0), (2 * DEG, 1800.0, 10500.0), PARKER_POINT,
                    (-3 * DEG, 500.0, 10000.0)):
        exact = choking.phi_ch_exact(a, q, v, "parker")
        assert value(a, q, v) == pytest.approx(exact, rel=5e-3)
        assert grad(a, q, v)[0] == value(a, q, v)
        assert value(a, q, v) != spline.phi_ch(a, q, v)


# --- the design model's deflection-drag term --------------------------------------------
@pytest.mark.parametrize("delta_deg", [(0.0, 12.0), (-5.0, 8.0), (7.0, -11.0)])
def test_the_deflection_drag_term_matches_the_plants_drag(delta_deg):
    """The term is the plant's V_dot with k_surface_drag = 1 minus that with 0, and
    its derivatives in delta_c, delta_e match central differences of the plant's."""
    dc, de = (d * DEG for d in delta_deg)
    on, off = Vehicle(perturbed({"surface_drag": 1.0})), Vehicle(perturbed())
    t = trim(on, 9000.0, 1800.0, 2 * DEG)
    x = t.x
    q = dynamic_pressure(x[1], x[0])
    c = law.NOMINAL_DEFLECTION_DRAG
    assert c == deflection_drag_coefficients(perturbed({"surface_drag": 1.0}))

    def v_dot(veh, u):
        return veh.derivatives(x, u)[0]

    u = (t.Phi, dc, de)
    assert deflection_drag_rate(q, (dc, de), c) == pytest.approx(
        v_dot(on, u) - v_dot(off, u), rel=1e-12, abs=1e-12)
    h = 1e-5
    for i in (1, 2):
        up, dn = list(u), list(u)
        up[i] += h
        dn[i] -= h
        fd = (v_dot(on, up) - v_dot(on, dn)) / (2 * h)
        dp, dm = [dc, de], [dc, de]
        dp[i - 1] += h
        dm[i - 1] -= h
        term = (deflection_drag_rate(q, dp, c) - deflection_drag_rate(q, dm, c)) / (2 * h)
        assert term == pytest.approx(fd, rel=1e-6)
        assert term != 0.0 or u[i] == 0.0   # CD_dc = 0: no slope at delta_c = 0


def test_the_design_model_option_is_off_by_default_and_consistent_when_on():
    """Default: no term (the seed's law 3). On: law (3)'s Phi is the guidance's
    copy of it evaluated at the deflections law (3) returns (fixed point), and it
    is larger than without the term by about the term over theta1^T B1."""
    assert law.make_inner_loop().drag is None
    on = law.make_inner_loop(deflection_drag=True)
    off = law.make_inner_loop()
    r = Reference(SEED.V_inf, SEED.qbar, SEED.alpha, 0.5, 1.0, 0.9)
    ref = r.signals(r.initial_state(SEED.V0, SEED.alpha), 0.01, 0.0)
    t = trim(Vehicle(perturbed({"surface_drag": 1.0})), SEED.V0, SEED.qbar, SEED.alpha)
    x = t.x[:5]
    ev_on, ev_off = on.evaluate(x, ref, law.NOMINAL), off.evaluate(x, ref, law.NOMINAL)
    pt = held_point(x, law.NOMINAL[0], (ev_on.delta_c_cmd, ev_on.delta_e_cmd),
                    drag=law.NOMINAL_DEFLECTION_DRAG)
    k_V = law.DEFAULT_GAINS.k_V
    assert phi_at(pt, ref[0], ref[1], k_V) == pytest.approx(ev_on.Phi_cmd, abs=1e-6)
    d1 = deflection_drag_rate(dynamic_pressure(x[1], x[0]),
                              (ev_on.delta_c_cmd, ev_on.delta_e_cmd), law.NOMINAL_DEFLECTION_DRAG)
    assert d1 == pytest.approx(pt.d1) and d1 < 0.0
    assert ev_on.Phi_cmd - ev_off.Phi_cmd == pytest.approx(-d1 / pt.th_b1, rel=0.05)
    assert held_point(x, law.NOMINAL[0], (0.0, 0.2)).d1 == 0.0


# --- the scenario ----------------------------------------------------------------------
def test_the_parker_scenario_is_the_seeds_climb_with_parkers_vehicle():
    p = SCENARIOS["parker"]
    assert p is PARKER and p.engine == "parker" and p.design_deflection_drag
    assert p.plant_multipliers() == {"surface_drag": 1.0}
    assert p.vehicle_parameters() == {"plant.engine": 1, "guidance.engine": 1,
                                      "controller.deflection_drag": True}
    assert (p.V0, p.V_inf, p.qbar, p.alpha) == (SEED.V0, SEED.V_inf, SEED.qbar, SEED.alpha)
    # the seed's variant adds nothing to its parameter sets
    assert SEED.vehicle_parameters() == {} and SEED.plant_multipliers() == {}
    assert vehicle_variant(SEED, None, None) == (None, None)
    assert vehicle_variant(p, {"surface_drag": 0.5}, None)[0] == {"surface_drag": 0.5}


def test_the_parker_scenario_runs(project_fmus, tmp_path):
    """A short guided run of `--scenario parker`: the plant and guidance use the
    parker engine's Phi_ch, the plant the deflection drag."""
    frame, s = run_guided(tmp_path / "p", stop=2.0, fmus=project_fmus, scenario=PARKER)
    assert s["error"] is None and not s["choked"] and s["final_time"] == pytest.approx(2.0)
    values = s["scenario"]["parameters"]
    assert values["plant.k_surface_drag"] == 1.0 and values["plant.engine"] == 1
    assert values["guidance.engine"] == 1 and values["guidance.deflection_drag"] is True
    last = frame.iloc[-1]
    value = spline.functions("parker")[0]
    assert last["plant.Phi_ch"] == pytest.approx(
        value(last["plant.alpha"], last["plant.qbar"], last["plant.V"]), rel=1e-12)
    assert frame["plant.Phi"].iloc[0] == pytest.approx(0.40, abs=0.02)  # trim 0.283 + climb


@pytest.mark.slow
def test_the_parker_climb_holds_both_bounds_and_settles(project_fmus, tmp_path):
    """The full 300 s guided climb of the parker scenario (~10 s)."""
    frame, s = run_guided(tmp_path / "p", fmus=project_fmus, scenario=PARKER)
    assert s["error"] is None and not s["choked"]
    assert s["min_phi_margin"] > 0.0 and s["min_phi_cmd_above_phi0"] > 0.0
    assert s["steps_phi_cmd_outside"] == 0
    assert abs(s["final_V"] - PARKER.V_inf) < 1.0
    assert s["climb_over_time"] is not None and s["climb_over_time"] < 250.0
    assert abs(s["final_kappa"] - PARKER.kappa_star) < 0.75


def test_envelope_corner_is_table_i():
    assert CORNER == (ENVELOPE["alpha"][1], ENVELOPE["qbar"][0], ENVELOPE["V"][0])
    assert math.isfinite(choking.phi_ch_exact(*CORNER))


# --- the guidance's split (8) with the design model's drag term --------------------------
def _drag_loop_classes():
    import test_guidance as tg   # the split (8)'s closed loop of tests/test_guidance.py
    from hypersonic.laws.controller import adaptation_rate
    from hypersonic.laws.guidance import sensitivity_at, tuning_inputs

    c = law.NOMINAL_DEFLECTION_DRAG

    class DragLoop(tg.ClosedLoop):
        """tests/test_guidance.py's closed loop of the design model (2), with the
        known deflection-drag term in V_dot and in law (3) (delta held)."""

        def d1(self, z):
            return deflection_drag_rate(tg.qbar_of(z[1], z[0]), self.delta, c)

        def phi(self, z):
            x, V_ref, kappa, th1 = z[:5], z[5], z[6], z[8:]
            return tg.phi_command(th1, x, V_ref, kappa * (self.Vinf - V_ref) - self.d1(z),
                                  tg.K_V)

        def sens(self, z):
            x, V_ref, kappa, th1 = z[:5], z[5], z[6], z[8:]
            phi = self.phi(z)
            pt = held_point(x, th1, self.delta, drag=c)
            return sensitivity_at(pt, phi, V_ref, kappa * (self.Vinf - V_ref), kappa,
                                  self.Vinf, tg.K_V), phi

        def theta1_hat_dot(self, z, s, phi):
            v1, _ = tuning_inputs(s.l1, s.l2, z[7], tg.GAMMA1, tg.GAMMA2)
            return adaptation_rate(z[8:], s.w1, z[0] - z[5], tg.GAMMA1, v1, tg.LAW_4.boxes[0])

        def rhs(self, z):
            out = list(super().rhs(z))
            out[0] += self.d1(z)
            return tuple(out)

    return tg, DragLoop


def test_the_split_with_the_drag_term_equals_the_barriers_rate():
    """b_dot predicted by l_0 + l_1^T theta_1 + l_2^T theta_2 + l_kappa kappa_dot
    (held_point with the drag term: its share of l_0 and of d Phi/d qbar) equals the
    rate of b along the design model with the term, at random closed-loop states."""
    import random

    tg, DragLoop = _drag_loop_classes()
    rng = random.Random(13)
    checked = 0
    while checked < 25:
        V, qbar = rng.uniform(7800, 10800), rng.uniform(400, 2100)
        gamma, alpha, Q = (rng.uniform(-2, 2) * DEG, rng.uniform(-3, 4) * DEG,
                           rng.uniform(-2, 2) * DEG)
        m = {g: rng.uniform(0.9, 1.1) for g in tg.GROUPS}
        theta, th1 = tg.theta_of(m), tg.theta_of({g: rng.uniform(0.9, 1.1) for g in tg.GROUPS})[0]
        delta = (rng.uniform(-10, 10) * DEG, rng.uniform(5, 15) * DEG)
        kappa, kappa_dot, rho = rng.uniform(0.01, 80), rng.uniform(-5, 5), rng.uniform(0, 5)
        V_ref = rng.uniform(8000, 11000)
        x = tg.state(V, qbar, gamma, alpha, Q)
        ch = tg.phi_ch(alpha, qbar, V)
        target = PHI_0 + rng.uniform(0.1, 0.9) * (ch - PHI_0)
        loop = DragLoop(theta, delta, kappa_dot, 0.0)
        d1 = deflection_drag_rate(qbar, delta, law.NOMINAL_DEFLECTION_DRAG)
        base = tg.phi_command(th1, x, V_ref, -d1, tg.K_V)
        den = dot(th1, tg.regressors(x, 0.0)[1])
        loop.Vinf = V_ref + (target - base) * den / kappa
        if abs(loop.Vinf - V_ref) > 3000.0:
            continue
        z0 = x + (V_ref, kappa, rho) + th1
        # the term's share of d(theta1^T Psi1)/dqbar: central difference in h at fixed V
        pt = held_point(x, th1, delta, drag=law.NOMINAL_DEFLECTION_DRAG)
        e = 1.0
        up, dn = (held_point((x[0], x[1] + s_ * e) + x[2:], th1, delta,
                             drag=law.NOMINAL_DEFLECTION_DRAG) for s_ in (1, -1))
        assert (up.th_psi1 - dn.th_psi1) / (2 * e) == pytest.approx(pt.parts[1] * pt.dq_dh,
                                                                    rel=1e-6)
        predicted, s = loop.b_dot_predicted(z0)
        assert s.inside and loop.phi(z0) == pytest.approx(target, rel=1e-9)
        actual, err = loop.rate_and_error(loop.b, z0)
        scale = (abs(s.l0_base) + abs(dot(s.l1, theta[0])) + abs(dot(s.l2, theta[1]))
                 + abs(s.l_kappa * kappa_dot))
        assert predicted == pytest.approx(actual, rel=1e-4, abs=1e-5 * scale + 1e-9 + 0.5 * err)
        checked += 1
