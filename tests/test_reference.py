"""The reference generator (prefilter 6, h_ref command filter, alpha_ref filter)
and the guidance FMU in its fixed-kappa mode."""
import math

import pytest
from fmpy import read_model_description

from hypersonic.vehicle.atmosphere import altitude
from fmus.framework.build import validate
from hypersonic.params import DEG, TABLE
from hypersonic.laws.reference import SIGNALS, STATE, Reference

HS = TABLE["hs"].value


def reference(V_inf=9300.0, omega_h=0.5):
    return Reference(V_inf, 1800.0, 2 * DEG, omega_h, 1.0, 0.9)


def run(ref, s, kappa, dt, n, h_max=0.05):
    out = [s]
    for _ in range(n):
        s = ref.advance(s, kappa, dt, h_max)
        out.append(s)
    return out


def test_starts_at_rest_on_the_constant_qbar_altitude():
    ref = reference()
    s = ref.initial_state(9000.0, 2 * DEG)
    assert len(s) == len(STATE) and s[1] == altitude(1800.0, 9000.0)
    sig = dict(zip(SIGNALS, ref.signals(s, 0.02)))
    assert sig["V_ref_dot"] == pytest.approx(6.0)      # kappa (V_inf - V0): the kink of (6)
    assert sig["h_ref_dot"] == sig["h_ref_ddot"] == sig["h_ref_dddot"] == 0.0  # no kink in h_ref


@pytest.mark.parametrize("kappa, dt", [(0.02, 0.05), (75.0, 0.02), (75.0, 0.5)])
def test_v_ref_is_the_exact_solution_of_the_prefilter(kappa, dt):
    ref = reference(10500.0)
    s = ref.initial_state(9000.0, 2 * DEG)
    n = 40
    end = run(ref, s, kappa, dt, n)[-1]
    exact = 10500.0 - 1500.0 * math.exp(-kappa * n * dt)
    assert end[0] == pytest.approx(exact, rel=1e-9, abs=1e-6)


@pytest.mark.parametrize("kappa, dt", [(0.005, 0.02), (1.0, 0.1), (10.0, 0.02), (75.0, 0.02)])
def test_h_ref_filter_is_accurate_when_kappa_is_large(kappa, dt):
    """advance (exact V_ref, substeps from H_DDOT_TOL) against RK4 of rates() with
    substeps of 1e-4 s, over 2 s from V_ref - V_inf = -1500 ft/s: the fast input
    h_c(V_ref(t)) must not cost accuracy."""
    from hypersonic.integrate import advance
    ref = reference(10500.0)
    s = fine = ref.initial_state(9000.0, 2 * DEG)
    for _ in range(round(2.0 / dt)):
        s = ref.advance(s, kappa, dt, 0.05)
        fine = advance(lambda z: ref.rates(z, kappa), fine, dt, 1e-4)
    assert abs(s[0] - fine[0]) < 1e-9 * 10500.0
    assert max(abs(a - b) for a, b in zip(s[1:4], fine[1:4])) < 3e-5  # ft, ft/s, ft/s^2
    assert fine[1] - ref.initial_state(9000.0, 0.0)[1] > 1.0  # h_ref moved: not vacuous


def test_signals_are_the_time_derivatives_of_the_states():
    """Central differences along a run with a time-varying kappa (kappa_dot != 0)."""
    ref = reference()
    s = ref.initial_state(9000.0, 2 * DEG)
    s = (s[0], s[1], s[2], s[3], 1.5 * DEG, 0.0)  # an alpha step too
    dt, k0, k1 = 1e-3, 0.02, 0.004                 # kappa(t) = k0 + k1 t
    states, t = [s], 0.0
    for i in range(6000):
        kappa = k0 + k1 * (i + 0.5) * dt           # midpoint kappa over the step
        states.append(ref.advance(states[-1], kappa, dt, dt))
    for i in (1000, 5000):
        t = i * dt
        sig = ref.signals(states[i], k0 + k1 * t, k1)
        prev = ref.signals(states[i - 1], k0 + k1 * (t - dt), k1)
        nxt = ref.signals(states[i + 1], k0 + k1 * (t + dt), k1)
        for k, name in enumerate(SIGNALS[:-1]):
            if name in ("V_ref_ddot", "h_ref_dddot", "alpha_ref_ddot"):
                continue
            rate = (nxt[k] - prev[k]) / (2 * dt)
            assert sig[k + 1] == pytest.approx(rate, rel=1e-5, abs=1e-9), name
        for k in (2, 6, 9):                         # second/third derivatives
            rate = (nxt[k - 1] - prev[k - 1]) / (2 * dt)
            assert sig[k] == pytest.approx(rate, rel=1e-4, abs=1e-9), SIGNALS[k]
        assert abs(sig[2]) > 1e-3  # V_ref_ddot carries kappa_dot: the check is not vacuous


def test_h_ref_lags_the_constant_qbar_law_by_three_time_constants():
    """Chosen filter, property claimed in reference.py: ramp lag 3 h_c' / omega_h."""
    ref = reference(10500.0, omega_h=0.5)
    states = run(ref, ref.initial_state(9000.0, 2 * DEG), 0.005, 0.1, 400)  # 40 s
    s = states[-1]
    h_c = ref.h_command(s[0])
    h_c_dot = 2 * HS * ref.signals(s, 0.005)[1] / s[0]
    assert h_c - s[1] == pytest.approx(3 * h_c_dot / 0.5, rel=0.05)
    assert h_c - s[1] > 100.0  # a real lag (about 170 ft here), not a vacuous match


def test_h_ref_settles_on_the_final_constant_qbar_altitude():
    ref = reference(9300.0)
    s = run(ref, ref.initial_state(9000.0, 2 * DEG), 0.1, 0.5, 400)[-1]  # 200 s
    assert s[0] == pytest.approx(9300.0, abs=1e-6)
    assert s[1] == pytest.approx(altitude(1800.0, 9300.0), abs=1e-3)


def test_alpha_filter_is_the_second_order_step_response():
    ref = Reference(9000.0, 1800.0, 2 * DEG, 0.5, 1.0, 0.5)
    s = ref.initial_state(9000.0, 1 * DEG)
    t = 3.0
    s = run(ref, s, 0.0, 0.01, 300, 0.01)[-1]
    wd = math.sqrt(1 - 0.25)
    step = 1 - math.exp(-0.5 * t) * (math.cos(wd * t) + 0.5 / wd * math.sin(wd * t))
    assert s[4] == pytest.approx(1 * DEG + 1 * DEG * step, rel=1e-9)


def test_refuses_nonpositive_filter_constants():
    with pytest.raises(ValueError):
        Reference(9000.0, 1800.0, 2 * DEG, 0.0, 1.0, 0.9)


# --- the guidance FMU, fixed-kappa mode ------------------------------------------
def test_guidance_fmu_validates_and_has_no_feedthrough(project_fmus):
    fmu = project_fmus["guidance"]
    assert validate(fmu) == []
    md = read_model_description(fmu)
    assert all(o.dependencies == [] for o in md.outputs)
    names = {v.name for v in md.modelVariables}
    assert set(SIGNALS) | {"kappa", "v1_CT_Phi_0", "v2_CL_a"} <= names


def test_guidance_fmu_matches_the_reference_and_restores_its_state(project_fmus):
    from fmi_run import SingleFmu
    # the fixed-kappa reference (the FMU's default is the adaptive guidance)
    fmu = SingleFmu(project_fmus["guidance"],
                    {"fixed_kappa": True, "kappa_star": 0.02, "Vinf_star": 9300.0})
    try:
        ref = reference(9300.0)
        s = ref.initial_state(9000.0, 2 * DEG)
        for _ in range(50):
            fmu.step(0.1)
            s = ref.advance(s, 0.02, 0.1, 0.05)
        assert fmu.get(*SIGNALS) == list(ref.signals(s, 0.02))
        assert fmu.get("kappa", "v1_CT_Phi_0", "v2_g") == [0.02, 0.0, 0.0]
        state = fmu.fmu.getFMUstate()
        fmu.step(0.1)
        after = fmu.get(*SIGNALS)
        fmu.fmu.setFMUstate(state)
        fmu.step(0.1)
        assert fmu.get(*SIGNALS) == after
    finally:
        fmu.close()

