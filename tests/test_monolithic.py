"""The monolithic references of hypersonic.closed_loop against the co-simulation.

(a) must reproduce the co-simulation bit for bit (the same components, same
schedule, same holds: hypersonic.components.loop; every loop and schedule in
tests/test_loop.py); (b) must be the continuous limit of the same equations.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hypersonic import closed_loop
from hypersonic.closed_loop import (COLUMNS, GUIDED_COLUMNS, ContinuousLoop, SampledLoop,
                                    component_parameters)
from hypersonic.params import DEG
from hypersonic.vehicle.plant import H_MAX
from studies.climb import guided_parameters, parameters, run_guided, run_unguided

# A climb that does not choke: kappa = 0.005 1/s asks V_ref_dot = 7.5 ft/s^2 at the
# start, within the Phi margin (the seed's kappa = 75 chokes at the first step).
SLOW = 0.005


def values(kappa=SLOW, saturate=True, multipliers=None):
    return parameters(kappa, 9000.0, 10500.0, 1800.0, 2.0 * DEG, saturate, multipliers)


def guided_values(multipliers=None):
    """The seed's guided climb (studies.climb.run_guided's parameter set)."""
    return guided_parameters(9000.0, 10500.0, 1800.0, 2.0 * DEG, True, multipliers)


def compare(mono, cosim, columns=COLUMNS):
    assert len(mono) == len(cosim)
    worst = {}
    for column in ("time",) + columns:
        a = mono[column].to_numpy(float)
        b = cosim[column].to_numpy(float)
        scale = max(1.0, float(np.max(np.abs(b))))
        worst[column] = float(np.max(np.abs(a - b))) / scale
    return worst


@pytest.mark.parametrize("case", ["nominal", "perturbed"])
def test_sampled_loop_reproduces_the_cosimulation(case, project_fmus, tmp_path):
    multipliers = {"thrust": 0.93, "drag": 1.08, "mass": 1.05} if case == "perturbed" else None
    cosim, _ = run_unguided(tmp_path, kappa=SLOW, stop=3.0, step=0.02, fmus=project_fmus,
                            multipliers=multipliers)
    mono = SampledLoop(values(multipliers=multipliers)).run(3.0, 0.02)
    worst = compare(mono, cosim)
    # the same floating-point operations in the same order: equal, not only to rounding
    assert max(worst.values()) == 0.0, worst
    # and the run did something (the reference moved, the estimates adapted)
    assert mono["guidance.V_ref"].iloc[-1] > 9000.0 + 10.0


def test_sampled_loop_stops_at_the_first_choke_as_the_climb_does(project_fmus, tmp_path):
    """The seed's kappa = 75: the fuel saturates and the engine chokes at once."""
    cosim, summary = run_unguided(tmp_path, kappa=75.0, stop=2.0, step=0.02, fmus=project_fmus)
    mono = SampledLoop(values(kappa=75.0)).run(2.0, 0.02, stop_when_choked=True)
    assert summary["choke"] is not None
    assert mono.attrs["events"][0]["time"] == summary["choke"]["time"]
    assert max(compare(mono, cosim).values()) == 0.0
    assert bool(mono["plant.choked"].iloc[-1])
    assert mono["plant.Phi"].iloc[-1] == pytest.approx(1.5)  # Table I saturation


def test_parameters_default_to_the_fmus_declared_starts():
    p = component_parameters({"plant.k_thrust": "0.9", "controller.saturate": "false"})
    assert p["plant"]["k_thrust"] == 0.9
    assert p["controller"]["saturate"] is False
    assert p["plant"]["substep"] == pytest.approx(H_MAX)  # the plant FMU declares the core's default
    assert p["guidance"]["kappa_star"] == pytest.approx(75.0)
    with pytest.raises(KeyError, match="plant.no_such"):
        component_parameters({"plant.no_such": 1.0})


def test_continuous_loop_starts_at_rest_on_the_trim():
    """At t = 0 the vehicle is trimmed and every tracking error is zero: with a
    fixed reference (kappa = 0) V, h, the reference and the estimates are at
    rest. (The surfaces are not exactly the trim's: law (3) leaves out the static
    bending, so Q and the modes start to move.)"""
    loop = ContinuousLoop(values(kappa=0.0))
    rates = loop.rhs(0.0, loop.initial_state())
    n_x = loop.n_x
    assert abs(rates[0]) < 1e-9 and abs(rates[1]) < 1e-9       # V_dot, h_dot
    assert max(abs(r) for r in rates[n_x:]) < 1e-12            # reference, estimates
    assert abs(rates[4]) > 1e-4                                # Q_dot: bending left out


def test_continuous_loop_is_the_limit_of_the_sampled_loop():
    """Halving the step halves the gap between (a) and (b): first order, from the
    zero-order holds and the Euler update of the estimates."""
    T = 4.0
    t_eval = np.arange(0.0, T + 1e-9, 0.1)
    ref = ContinuousLoop(values()).run(T, t_eval, rtol=1e-10)
    tight = ContinuousLoop(values()).run(T, t_eval, rtol=1e-8)
    assert np.max(np.abs(ref["plant.V"] - tight["plant.V"])) < 1e-7
    gaps = []
    for step in (0.02, 0.01, 0.005):
        a = SampledLoop(values()).run(T, step)
        a = a.iloc[::round(0.1 / step)].reset_index(drop=True)
        gaps.append(float(np.max(np.abs(a["plant.V"] - ref["plant.V"]))))
    orders = [math.log2(gaps[i] / gaps[i + 1]) for i in range(2)]
    assert all(0.85 < p < 1.15 for p in orders), (gaps, orders)
    assert gaps[-1] < 1e-4  # ft/s


def test_guided_parts_are_built_as_the_guidance_fmu_builds_them():
    P = closed_loop.Parts(guided_values())
    assert P.guided and P.guide is not None
    p = P.guide.p
    assert (p.eps1, p.eps2, p.kappa0, p.rho0, p.kappa_star) == (0.1, 0.05, 0.0, 1.0, 75.0)
    assert p.kappa_max == pytest.approx(750.0)       # guidance.kappa_max = 0: 10 kappa_star
    assert (P.kappa, P.rho0) == (0.0, 1.0)
    assert P.guide.gamma1 == P.loop.gamma[0] and P.guide.gamma2 == P.loop.gamma[1]
    assert P.guide.theta1_set == P.loop.boxes[0]
    assert not closed_loop.Parts(values()).guided


# --- the guided climb (adaptive guidance on: guidance.fixed_kappa = false) ---------------
@pytest.mark.parametrize("case", ["nominal", "perturbed"])
def test_sampled_loop_reproduces_the_guided_cosimulation(case, project_fmus, tmp_path):
    """Bit for bit: the guidance FMU's AdaptiveGuidance, stepped in the master's
    order (plant, guidance with the controller's estimates and deflections of
    t_k, controller), initialised as the master initialises the FMUs."""
    multipliers = {"thrust": 0.95, "drag": 1.05} if case == "perturbed" else None
    cosim, summary = run_guided(tmp_path, stop=6.0, step=0.02, fmus=project_fmus,
                                multipliers=multipliers)
    assert summary["error"] is None and not summary["choked"]
    mono = SampledLoop(guided_values(multipliers)).run(6.0, 0.02, stop_when_choked=True)
    worst = compare(mono, cosim, COLUMNS + GUIDED_COLUMNS)
    # the same floating-point operations in the same order: equal, not only to rounding
    assert max(worst.values()) == 0.0, {k: v for k, v in worst.items() if v}
    # and the guidance did something: kappa left 0, rho moved, the barrier held
    assert 0.0 < mono["guidance.kappa"].iloc[-1] < 75.0
    assert 0.9 < mono["guidance.rho"].iloc[-1] < 1.0
    assert mono["guidance.barrier_inside"].all()


@pytest.fixture(scope="module")
def guided_reference():
    """(b) on the guided climb, 0..2 s at rtol 1e-10 (LSODA), on the 0.1 s grid."""
    t_eval = np.arange(0.0, 2.0 + 1e-9, 0.1)
    return t_eval, ContinuousLoop(guided_values()).run(2.0, t_eval, rtol=1e-10)


GUIDED_CHECKED = ("plant.V", "plant.h", "plant.Phi", "guidance.kappa", "guidance.rho")


def largest_gaps(a, b):
    return {c: float(np.max(np.abs(a[c].to_numpy(float) - b[c].to_numpy(float))))
            for c in GUIDED_CHECKED}


def test_guided_continuous_loop_is_consistent_across_tolerances_and_integrators(
        guided_reference):
    """(b)'s own error: the stiff kappa law (time constant of microseconds) solved
    by LSODA at rtol 1e-10 against LSODA at 1e-8 and against Radau at 1e-8."""
    t_eval, ref = guided_reference
    assert ref.attrs["run"]["engine"] == "monolithic-continuous-LSODA"
    loose = ContinuousLoop(guided_values()).run(2.0, t_eval, rtol=1e-8)
    radau = ContinuousLoop(guided_values()).run(2.0, t_eval, method="Radau", rtol=1e-8)
    bounds = {"plant.V": 1e-8, "plant.h": 1e-7, "plant.Phi": 1e-10, "guidance.kappa": 1e-11,
              "guidance.rho": 1e-10}
    for other in (loose, radau):
        gaps = largest_gaps(other, ref)
        assert all(gaps[c] < bounds[c] for c in bounds), gaps
    # kappa leaves 0 within the first 0.1 s onto the barrier's slow manifold
    assert 0.003 < ref["guidance.kappa"].iloc[1] < 0.005
    assert ref["guidance.barrier_inside"].all()


def sampled_gaps(ref, step, values=None):
    a = SampledLoop(values or guided_values()).run(2.0, step)
    return largest_gaps(a.iloc[::round(0.1 / step)].reset_index(drop=True), ref)


def test_guided_continuous_loop_is_the_limit_of_the_sampled_loop(guided_reference):
    t_eval, ref = guided_reference
    gaps = [sampled_gaps(ref, step) for step in (0.02, 0.01, 0.005)]
    for c in GUIDED_CHECKED:
        orders = [math.log2(gaps[i][c] / gaps[i + 1][c]) for i in range(2)]
        assert all(0.85 < p < 1.15 for p in orders), (c, gaps, orders)


def test_starting_kappa_on_its_slow_manifold_stands_for_the_initial_layer(guided_reference):
    """The seed starts kappa at kappa0 = 0; law (10) takes it to its slow manifold in
    a layer of some 70 microseconds. (b) started there (the default) and (b) started
    at kappa0 (resolving the layer) differ by the layer's own effect on V_ref and V
    (under 1e-3 ft/s). The sampled loop holding kappa0 over its first step instead
    lags the literal (b) by about kappa(0+) (V_inf - V0) dt = 0.12 ft/s; started on
    the manifold it is ten times closer to it (in V; h, which inherits the lag
    through h_ref = h_c(V_ref), five times over these 2 s)."""
    t_eval, settled = guided_reference
    literal_values = dict(guided_values(), **{"guidance.settle_kappa0": False})
    literal = ContinuousLoop(literal_values).run(2.0, t_eval, rtol=1e-10)
    assert literal["guidance.kappa"].iloc[0] == 0.0 < settled["guidance.kappa"].iloc[0]
    layer = largest_gaps(literal.iloc[1:], settled.iloc[1:])
    assert layer["plant.V"] < 1e-3 and layer["guidance.kappa"] < 1e-8, layer
    held = largest_gaps(SampledLoop(literal_values).run(2.0, 0.02).iloc[::5].iloc[1:],
                        literal.iloc[1:])
    started = largest_gaps(SampledLoop(guided_values()).run(2.0, 0.02).iloc[::5].iloc[1:],
                           literal.iloc[1:])
    assert 0.1 < held["plant.V"] < 0.15
    assert started["plant.V"] < held["plant.V"] / 10.0
    assert started["plant.h"] < held["plant.h"] / 5.0   # h_ref = h_c(V_ref) inherits it slowly


# --- the plant's fast path (hypersonic/vehicle/plant.py) against the generic RK4 -------------
@pytest.mark.parametrize("flexible", [True, False])
def test_held_input_step_matches_the_generic_rk4_of_the_model(flexible):
    """Random states, inputs, steps and perturbed vehicles: VehicleSystem.step
    (regrouped equations; rigid RK4, modes by RK4 with an integrating factor)
    against integrate.advance(Vehicle.derivatives). Rigid: the same RK4 to
    rounding. Flexible: against the generic RK4 at 0.1 ms substeps (the exact
    solution to about 1e-13), to the accuracy of a 10 ms substep."""
    from hypersonic.vehicle.plant import VehicleSystem

    rng = np.random.default_rng(11)
    worst = np.zeros(11)
    for trial in range(40):
        multipliers = {g: float(rng.uniform(0.8, 1.2)) for g in ("thrust", "lift", "drag",
                                                                  "moment", "mass", "flex")}
        multipliers["surface_drag"] = float(rng.uniform(0.0, 1.0))
        system, trim = VehicleSystem.trimmed(float(rng.uniform(7600, 10900)), 1800.0,
                                             float(rng.uniform(-2, 4)) * DEG, multipliers,
                                             flexible)
        x0 = tuple(v + d for v, d in zip(trim.x, rng.normal(0, 1e-3, 11) * np.array(
            [1e3, 1e3, 1, 1, 1, 1, 10, 1, 10, 1, 10]) * (1.0 if flexible else np.array(
                [1] * 5 + [0] * 6))))
        u = (float(rng.uniform(0.05, 1.2)), float(rng.uniform(-0.3, 0.3)),
             float(rng.uniform(-0.3, 0.3)))
        dt = float(rng.choice([0.001, 0.005, 0.02, 0.05]))
        system.x = x0
        system.step(u, dt)
        fast = system.x
        system.x = x0
        if not flexible:
            system.generic_step(u, dt)
            for a, b, x in zip(fast, system.x, x0):
                assert a == pytest.approx(b, rel=1e-12, abs=1e-12 * (abs(x) + 1e-3)), trial
            continue
        system.h_max = 1e-4
        system.generic_step(u, dt)
        scale = np.abs(np.array(x0)) + np.array([1.0] * 5 + [1e-3] * 6)
        worst = np.maximum(worst, np.abs(np.array(fast) - np.array(system.x)) / scale)
    if flexible:
        # Measured: rigid states <= 1.3e-11, modes <= 4.3e-3 (eta3_dot) relative; plain
        # RK4 at the former 5 ms substep gave 1.6e-11 and 0.76 on the same draws.
        assert worst[:5].max() < 1e-10, worst
        assert worst[5:].max() < 1e-2, worst


def test_modal_propagator_is_the_matrix_exponential():
    from scipy.linalg import expm

    from hypersonic.vehicle.plant import modal_propagator
    for omega, zeta, tau in ((21.17, 0.02, 0.005), (109.1, 0.02, 0.01), (53.92, 0.5, 0.3)):
        L = np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]])
        got = np.array(modal_propagator(omega, zeta, tau)).reshape(2, 2)
        assert np.allclose(got, expm(L * tau), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="zeta"):
        modal_propagator(10.0, 1.0, 0.01)
