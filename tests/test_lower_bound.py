"""The lower bound Phi_0 < Phi_cmd after the climb: v1's step rule
(hypersonic/laws/guidance.py, V1_BOUNDARY_FRACTION; docs/guidance.md, section 6b).

Monolithic sampled loop (the co-simulation's results without the FMI layer):
the perturbed climbs that crossed Phi_0 now hold it, and a climb where the rule
never binds is unchanged to the bit."""
import math

import numpy as np
import pytest

from hypersonic.closed_loop import SampledLoop
from hypersonic.laws.guidance import V1_BOUNDARY_FRACTION, GuidanceParams
from hypersonic.params import PHI_0
from studies.climb import run_summary, uncertainty_draw
from studies.parameter_sets import guided_parameters
from studies.sweep import draw_multipliers

DEG = math.pi / 180.0


def climb(multipliers, fraction, stop=300.0):
    """The rule at `fraction` where it acts: the guidance's scale of v1 and the
    controller's check of the step it takes (both off at 0: v1 as eq. (11))."""
    values = guided_parameters(9000.0, 10500.0, 1800.0, 2.0 * DEG, True, multipliers,
                               extra={"guidance.v1_fraction": fraction,
                                      "controller.v1_fraction": fraction})
    frame = SampledLoop(values).run(stop, 0.02, stop_when_choked=True)
    return frame, run_summary(frame, 10500.0)


@pytest.mark.parametrize("name, multipliers, stop", [
    ("climb --uncertainty 0.1 --seed 6", uncertainty_draw(0.1, 6), 300.0),
    ("sweep --seed 6 --level 0.1, sample 3", draw_multipliers(3, 6, 0.1), 400.0),
])
def test_the_perturbed_climbs_that_crossed_phi0_hold_it(name, multipliers, stop):
    _, before = climb(multipliers, 0.0, stop)          # v1 as eq. (11): crosses Phi_0
    assert before["min_phi_cmd_above_phi0"] < 0.0 and before["steps_phi_cmd_below_phi0"] > 0
    frame, after = climb(multipliers, V1_BOUNDARY_FRACTION, stop)
    cmd, ch = frame["controller.Phi_cmd"], frame["plant.Phi_ch"]
    assert ((cmd > PHI_0) & (cmd < ch)).all()           # both bounds, every step
    assert after["steps_phi_cmd_below_phi0"] == 0 and after["steps_phi_cmd_above_phi_ch"] == 0
    assert after["barrier_outside_steps"] == 0
    assert after["kappa_max"] < 75.0 + 1e-6              # the kappa_max clip never binds
    assert not after["choked"] and abs(after["final_V"] - 10500.0) < 1.0
    # the upper margin is that of v1 unscaled: the rule binds only near Phi_0 here
    assert after["min_phi_cmd_margin"] == pytest.approx(before["min_phi_cmd_margin"], abs=1e-4)


def test_a_climb_where_the_rule_never_binds_is_unchanged_to_the_bit():
    a, _ = climb(None, 0.0)
    b, _ = climb(None, V1_BOUNDARY_FRACTION)
    assert a.columns.equals(b.columns)
    assert np.array_equal(a.to_numpy(), b.to_numpy())


def test_the_rule_is_the_largest_scale_that_keeps_the_fraction():
    """At the state where seed 6 crossed Phi_0: v1 unscaled would carry law (3)
    past Phi_0 in one step; the scale found keeps half the distance, and the
    step shrinks to nothing as dt does (lambda -> 1)."""
    from hypersonic.closed_loop import Parts, PlantRecord

    values = guided_parameters(9000.0, 10500.0, 1800.0, 2.0 * DEG, True,
                               uncertainty_draw(0.1, 6), extra={"guidance.v1_fraction": 0.0})
    P = Parts(values)
    vehicle, loop, guide = P.plant, P.loop, P.guide
    plant = PlantRecord(P.plant_spec)
    vehicle.x = P.x0
    s, theta, rho = P.s0, P.theta0, P.rho0
    kappa, gev = guide.start(s, P.kappa, rho, vehicle.x[:5], theta[0], theta[1],
                             plant.inputs(P.ev_start)[1:])
    ev = loop.evaluate(vehicle.x[:5], guide.signals(s, kappa, gev.kappa_dot), theta)
    u, dt = plant.inputs(ev), 0.02
    for k in range(int(round(150.40 / dt))):
        plant.step(u, k * dt, dt)
        x5 = vehicle.x[:5]
        s, kappa, rho, gev = guide.advance(s, kappa, rho, x5, theta[0], theta[1], u[1:], dt)
        sig = guide.signals(s, kappa, gev.kappa_dot)
        ev = loop.evaluate(x5, sig, theta)
        theta = loop.advance(theta, ev, dt, gev.v1, gev.v2)
        u = plant.inputs(loop.evaluate(x5, sig, theta, False))
    sens = guide.sensitivity(s, kappa, x5, theta[0], u[1:])
    assert sens.inside and sens.phi - PHI_0 < 0.01
    v1 = guide.evaluate(s, kappa, rho, x5, theta[0], theta[1], u[1:], sens).v1

    def phi_after(lam):
        ev = loop.evaluate(x5, guide.signals(s, kappa, 0.0), theta)
        th = loop.advance(theta, ev, dt, tuple(lam * v for v in v1), None)
        return loop.evaluate(x5, guide.signals(s, kappa, 0.0), th, False).Phi_cmd

    assert phi_after(1.0) < PHI_0                       # the seed's v1 crosses in one step
    guide.p = GuidanceParams(**{**guide.p.__dict__, "v1_fraction": 0.5})
    lam = guide.v1_scale(sens, s, kappa, x5, theta[0], v1, dt)
    assert 0.0 < lam < 1.0
    kept = (phi_after(lam) - PHI_0) / (sens.phi - PHI_0)
    assert kept == pytest.approx(0.5, abs=1e-6)         # the largest scale: exactly half
    assert guide.v1_scale(sens, s, kappa, x5, theta[0], v1, dt * 1e-4) == 1.0


@pytest.mark.slow
def test_sixty_samples_of_campaign_seed_6_hold_both_bounds():
    """`sweep --seed 6 --level 0.1`, samples 0-59, monolithic (4-8 min). With v1
    as eq. (11), samples 3, 35, 43 and 58 crossed Phi_0 and sample 22 stopped
    with a ZeroDivisionError in the kappa root (docs/guidance.md, section 6b)."""
    worst = math.inf
    for k in range(60):
        frame, s = climb(draw_multipliers(k, 6, 0.1), V1_BOUNDARY_FRACTION, stop=400.0)
        assert s["steps_phi_cmd_below_phi0"] == 0 and s["steps_phi_cmd_above_phi_ch"] == 0, k
        assert not s["choked"] and s["barrier_outside_steps"] == 0, k
        worst = min(worst, s["min_phi_cmd_above_phi0"])
    assert worst > 0.0
