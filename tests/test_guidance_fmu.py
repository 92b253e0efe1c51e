"""The guidance FMU in its adaptive mode: FMI interface, equality with the core
(hypersonic.laws.guidance.AdaptiveGuidance), state save/restore, refusal of
infeasible set-points; the fixed mode ignores the new inputs."""
import math

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from fmi_run import SingleFmu
from hypersonic.laws import controller as law
from hypersonic.laws.design_model import THETA1, THETA2
from fmus.framework.build import validate
from hypersonic.laws.guidance import AdaptiveGuidance, GuidanceParams
from hypersonic.vehicle.plant import VehicleSystem
from hypersonic.laws.reference import SIGNALS, Reference
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.params import DEG

ADAPTIVE = {"fixed_kappa": False}   # the FMU's default (the guided climb), said here
FIXED = {"fixed_kappa": True}       # the fixed-kappa reference of the unguided run
V_NAMES = [f"v1_{n}" for n in THETA1] + [f"v2_{n}" for n in THETA2]
GUIDANCE_OUT = ["kappa", "rho", "b", "J", "Phi_guidance", "kappa_dot", "rho_dot", "l0", "l_kappa"]


def test_interface_validates_without_feedthrough_and_with_units(project_fmus):
    fmu = project_fmus["guidance"]
    assert validate(fmu) == []
    md = read_model_description(fmu)
    assert all(o.dependencies == [] for o in md.outputs)
    by_name = {v.name: v for v in md.modelVariables}
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert {"V", "h", "gamma", "theta", "Q", "delta_c", "delta_e"} <= inputs
    assert {f"theta1_{n}" for n in THETA1} | {f"theta2_{n}" for n in THETA2} <= inputs
    for name in ("rho", "b", "J", "Phi_guidance", "kappa_dot", "barrier_inside", *V_NAMES):
        assert by_name[name].causality == "output"
    for name, unit in (("V", "ft/s"), ("gamma", "rad"), ("kappa_dot", "1/s2"), ("l_kappa", "s"),
                       ("theta1_g", "ft/s2"), ("theta2_CL_a", "ft2/slug")):
        assert by_name[name].unit == unit, name
    for name in ("eps1", "eps2", "kappa0", "rho0", "b0", "sigma1", "sigma2", "v1_fraction", "kappa_max",
                 "k_V", "Gamma1", "Gamma2", "Theta1_width", "Theta_eps", "fixed_kappa"):
        assert by_name[name].causality == "parameter"


def core_guidance():
    """The core object the FMU builds with its default parameters (adaptive mode)."""
    p = GuidanceParams()
    ref = Reference(p.Vinf_star, p.qbar_star, p.alpha_star, 0.5, 1.0, 0.9)
    box1 = law.box_around(law.NOMINAL[0], law.DEFAULT_WIDTH, law.DEFAULT_EPS)
    return AdaptiveGuidance(p, ref, law.DEFAULT_GAINS.k_V,
                            law.normalized_gamma(law.DEFAULT_GAMMA_SCALES[0], law.NOMINAL[0]),
                            law.normalized_gamma(law.DEFAULT_GAMMA_SCALES[1], law.NOMINAL[1]),
                            box1, 0.05)


def held_inputs():
    """The FMU's input start values: the initial trim, nominal estimates."""
    trim = VehicleSystem.trimmed(9000.0, 1800.0, 2 * DEG)[1]
    x = (9000.0, altitude(1800.0, 9000.0), 0.0, 2 * DEG, 0.0)
    return x, law.NOMINAL[0], law.NOMINAL[1], (trim.delta_c, trim.delta_e)


@pytest.mark.parametrize("schedule", ["plant first", "plant after"])
def test_adaptive_fmu_equals_the_core_step_by_step(project_fmus, schedule):
    """t_x = the step's end (the plant stepped first): the core with the inputs as
    held; t_x = the step's start (Jacobi, or the plant stepped after): the core
    predicting them over the step with the applied Phi and deflections."""
    fmu = SingleFmu(project_fmus["guidance"], ADAPTIVE)
    try:
        g = core_guidance()
        x, th1, th2, delta = held_inputs()
        u = (fmu.get("Phi")[0],) + delta
        age = 0.0 if schedule == "plant first" else 0.02
        s, kappa, rho = g.initial_state(2 * DEG)
        assert (kappa, rho) == (0.0, 1.0)               # kappa0, rho0 (seed Sec. V)
        kappa, ev = g.start(s, kappa, rho, x, th1, th2, delta)
        # t = 0: the laws at the initial state, kappa settled on its slow manifold
        assert fmu.get("kappa", "rho", "b", "kappa_dot") == [kappa, 1.0, ev.b, ev.kappa_dot]
        assert 0.003 < kappa < 0.005
        for k in range(40):
            t = fmu.t
            t_x = t + 0.02 - age
            fmu.set({"t_x": t_x})
            fmu.step(0.02)
            age_k = 0.0 if age == 0.0 else (t + 0.02) - t_x   # the FMU's age, to the bit
            s, kappa, rho, ev = g.advance(s, kappa, rho, x, th1, th2, delta, 0.02, age_k, u)
            sig = g.signals(s, kappa, ev.kappa_dot)
            assert fmu.get(*SIGNALS) == list(sig)
            assert fmu.get(*GUIDANCE_OUT) == [kappa, rho, ev.b, ev.J, ev.phi, ev.kappa_dot,
                                              ev.rho_dot, ev.l0, ev.l_kappa]
            assert fmu.get(*V_NAMES) == list(ev.v1 + ev.v2)
            assert fmu.get("barrier_inside") == [True]
        assert 0.0 < kappa < 0.01 and 0.9 < rho < 1.0    # on the slow manifold, rho falling
    finally:
        fmu.close()


def test_adaptive_fmu_restores_and_serializes_its_state(project_fmus):
    fmu = SingleFmu(project_fmus["guidance"], ADAPTIVE)
    try:
        for _ in range(10):
            fmu.step(0.02)
        names = list(SIGNALS) + GUIDANCE_OUT + V_NAMES
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)
        fmu.set({"V": 9001.0})          # a different input over the next steps
        for _ in range(5):
            fmu.step(0.02)
        after = fmu.get(*names)
        fmu.fmu.setFMUstate(state)       # inputs are part of the state: set V again
        fmu.t = 0.2
        fmu.set({"V": 9001.0})
        for _ in range(5):
            fmu.step(0.02)
        assert fmu.get(*names) == after
        fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(blob))
        fmu.t = 0.2
        fmu.set({"V": 9001.0})
        for _ in range(5):
            fmu.step(0.02)
        assert fmu.get(*names) == after
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.close()


def test_fixed_mode_ignores_the_inputs_and_does_not_evaluate_the_barrier(project_fmus):
    a = SingleFmu(project_fmus["guidance"], {**FIXED, "kappa_star": 0.02, "Vinf_star": 9300.0})
    b = SingleFmu(project_fmus["guidance"], {**FIXED, "kappa_star": 0.02, "Vinf_star": 9300.0})
    try:
        b.set({"V": 9100.0, "theta1_CT_Phi_0": 0.5, "delta_e": 0.1})
        for _ in range(20):
            a.step(0.05)
            b.step(0.05)
        assert a.get(*SIGNALS) == b.get(*SIGNALS)
        assert a.get("rho", "kappa_dot", "kappa") == [0.0, 0.0, 0.02]
        assert all(math.isnan(v) for v in a.get("b", "J", "Phi_guidance", "l0", "l_kappa"))
        assert a.get("barrier_inside") == [False]
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("parameters", [
    {"alpha_star": 1.0 * DEG, "alpha0_star": 1.0 * DEG},   # Phi_ss down to 0.0436 < Phi_0 in Theta1
    {"V0_star": 8000.0, "alpha_star": 4.0 * DEG, "alpha0_star": 4.0 * DEG},  # up to 0.31 > Phi_ch
    {"kappa_star": 80.0, "kappa_max": 79.0},               # the safeguard below kappa_star
])
def test_bad_set_points_are_refused_at_initialisation(project_fmus, parameters):
    with pytest.raises(FMICallException):
        SingleFmu(project_fmus["guidance"], {**ADAPTIVE, **parameters})
    SingleFmu(project_fmus["guidance"], {**FIXED, **parameters}).close()  # the fixed mode does not check
    with pytest.raises(FMICallException):   # the default is the adaptive mode
        SingleFmu(project_fmus["guidance"], parameters)


def test_zero_inputs_before_any_real_value_hold_the_start_values(project_fmus):
    """fmpy.ssp and container FMUs start every connected input at 0: until a valid
    input reaches a doStep the guidance uses its inputs' start values (warning
    logged); a zero V after that is an error that names V."""
    zeros = {n: 0.0 for n in ("V", "h", "gamma", "theta", "Q", "delta_c", "delta_e", "Phi", "t_x")}
    zeros.update({f"theta1_{n}": 0.0 for n in THETA1})
    log = []
    fmu = SingleFmu(project_fmus["guidance"], ADAPTIVE, log=log)
    ref = SingleFmu(project_fmus["guidance"], ADAPTIVE)
    try:
        fmu.set(zeros)
        ref.set({"t_x": 0.0})
        fmu.step(0.02)
        ref.step(0.02)
        assert fmu.get(*SIGNALS, "rho", "kappa") == ref.get(*SIGNALS, "rho", "kappa")
        starts = {n: ref.get(n)[0] for n in zeros if n != "t_x"}
        fmu.set({**starts, "t_x": 0.02})
        fmu.step(0.02)                 # a valid input: from now on zeros are errors
        fmu.set({"V": 0.0})
        with pytest.raises(FMICallException):
            fmu.step(0.02)
    finally:
        fmu.close()
        ref.close()


def test_a_sample_time_after_the_step_is_refused(project_fmus):
    fmu = SingleFmu(project_fmus["guidance"], ADAPTIVE)
    try:
        fmu.set({"t_x": 0.5})
        with pytest.raises(FMICallException):
            fmu.step(0.02)
    finally:
        fmu.close()
