"""Pseudo-control hedging (hypersonic.laws.hedging, the hedging FMU): the baseline of
issue 15, item 4 (docs/hedging.md).

The hedge is zero when nothing limits the inputs, and the reference is then the
unhedged one bit for bit (core and spec); a limited Phi slows V_ref by exactly
the deficit; the deflection deficits go through B2, B3; the hedged advance is
the integral of its rates; the FMU validates, its state round-trips, and it
runs in ecos and libcosim in the guidance's place.
"""
from __future__ import annotations

import math

import pytest
from hypothesis import given, strategies as st

from hypersonic.laws import controller as law
from hypersonic.laws import hedging as pch
from hypersonic.components.guidance import Guidance
from hypersonic.components.hedging import APPLIED, COMMANDED, Hedging
from hypersonic.laws.design_model import THETA1, THETA2, THETA3, dot, regressor_parts
from hypersonic.laws.reference import Reference
from hypersonic.scenario import SEED

REF = Reference(SEED.V_inf, SEED.qbar, SEED.alpha, 0.5, 1.0, 0.9)
X = (9100.0, 87000.0, 0.01, SEED.alpha + 0.01, 0.002)
THETA = law.NOMINAL
STEP = SEED.step


def _state(dv: float, dh: float, hd: float, hdd: float, da: float, dad: float):
    s = REF.initial_state(SEED.V0, SEED.alpha)
    return (s[0] + dv, s[1] + dh, hd, hdd, s[4] + da, dad)


states = st.builds(_state, st.floats(-100, 1600), st.floats(-500, 500), st.floats(-50, 50),
                   st.floats(-5, 5), st.floats(-0.01, 0.01), st.floats(-0.01, 0.01))


@given(states, st.sampled_from([0.0, 0.2, 1.0, 75.0]))
def test_zero_hedge_is_the_reference_advance_bit_for_bit(s, kappa):
    assert pch.advance(REF, s, kappa, STEP, 0.05) == REF.advance(s, kappa, STEP, 0.05)
    assert pch.advance(REF, s, kappa, STEP, 0.05, pch.ZERO, law.DEFAULT_GAINS.k_V) == \
        REF.advance(s, kappa, STEP, 0.05)


def test_no_deficit_when_the_inputs_are_delivered():
    u = (0.3, -0.05, 0.2)
    assert pch.deficits(THETA, X, u[0], u, u) == (0.0, 0.0, 0.0)


def _inputs(spec, u_cmd, u_applied, t_x):
    d = spec.__dict__
    d.update(zip(COMMANDED, u_cmd))
    d.update(zip(APPLIED, u_applied))
    d["Phi"], d["t_x"] = u_cmd[0], t_x


def test_unlimited_inputs_give_the_guidance_outputs_bit_for_bit():
    """The spec, fed delivered commands, steps exactly as the guidance with fixed
    kappa (the same reference, the same outputs) over a stretch of the climb."""
    hedged, plain = Hedging.create(), Guidance.create({"fixed_kappa": True})
    hedged.compute_outputs()
    plain.compute_outputs()
    hedging_outputs = {p.name for p in Hedging.PORTS if p.causality == "output"}
    names = [p.name for p in Guidance.PORTS
             if p.causality == "output" and p.name in hedging_outputs]
    assert {"V_ref", "V_ref_dot", "h_ref_dddot", "alpha_ref_ddot", "t_ref"} <= set(names)
    for k in range(50):
        t = k * STEP
        u = (0.4 + 0.001 * k, -0.01 * k / 50, 0.2)
        _inputs(hedged, u, u, t + STEP)
        hedged.step(t, STEP)
        plain.step(t, STEP)
        assert hedged.nu_V == hedged.nu_gamma == hedged.nu_Q == 0.0 and not hedged.hedging
        assert [getattr(hedged, n) for n in names] == [getattr(plain, n) for n in names]


def test_a_limited_phi_slows_v_ref_by_exactly_the_deficit():
    phi_cmd, phi_applied = 0.6, 0.5
    d_phi = phi_cmd - phi_applied
    nu = pch.deficits(THETA, X, phi_cmd, (phi_cmd, 0.0, 0.2), (phi_applied, 0.0, 0.2))
    b1 = dot(THETA[0], regressor_parts(X)[1])
    assert nu.nu_V == b1 * d_phi and nu.nu_gamma == nu.nu_Q == 0.0
    s = _state(200.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    kappa = 0.2
    plain, hedged = REF.rates(s, kappa), pch.hedged_rates(REF, s, kappa, nu)
    assert hedged[0] == plain[0] - nu.nu_V
    assert hedged[1:] == plain[1:]
    # the step: V_ref - V_inf is e* + (e0 - e*) exp(-kappa dt), e* = -nu_V / kappa
    after = pch.advance(REF, s, kappa, STEP, 0.05, nu)
    e0, e_star = s[0] - REF.V_inf, -nu.nu_V / kappa
    expected = e_star + (e0 - e_star) * math.exp(-kappa * STEP)
    assert after[0] - REF.V_inf == pytest.approx(expected, rel=1e-12)
    unhedged = REF.advance(s, kappa, STEP, 0.05)[0]
    assert unhedged - after[0] == pytest.approx(nu.nu_V * -math.expm1(-kappa * STEP) / kappa,
                                                rel=1e-9)


def test_the_spec_hedges_v_ref_by_the_deficit_it_reports():
    spec = Hedging.create({"kappa_star": 1.0})
    spec.compute_outputs()
    u_cmd, u_applied = (2.0, -0.01, 0.2), (0.55, -0.01, 0.2)
    _inputs(spec, u_cmd, u_applied, STEP)
    spec.step(0.0, STEP)
    b1 = dot(tuple(getattr(spec, f"theta1_{n}") for n in THETA1),
             regressor_parts(tuple(getattr(spec, n) for n in ("V", "h", "gamma", "theta", "Q")))[1])
    assert spec.nu_V == b1 * (u_cmd[0] - u_applied[0]) and spec.hedging
    assert spec.V_ref_rate == spec.V_ref_dot - spec.nu_V


def test_deflection_deficits_go_through_b2_b3():
    u_cmd, u_app = (0.5, -0.30, 0.35), (0.5, -0.35, 0.349)
    nu = pch.deficits(THETA, X, 0.5, u_cmd, u_app)
    parts = regressor_parts(X)
    dc, de = u_cmd[1] - u_app[1], u_cmd[2] - u_app[2]
    assert nu.nu_V == 0.0
    assert nu.nu_gamma == dot(THETA[1], parts[4]) * dc + dot(THETA[1], parts[5]) * de
    assert nu.nu_Q == dot(THETA[2], parts[7]) * dc + dot(THETA[2], parts[8]) * de
    assert pch.deficits(THETA, X, 0.5, u_cmd, u_app, surfaces=False) == (0.0, 0.0, 0.0)
    assert len(THETA[1]) == len(THETA2) and len(THETA[2]) == len(THETA3)


def _integrate(s, kappa, hedge, dt, n=2000):
    """RK4 of hedged_rates with the hedge held (fine steps): the reference for advance."""
    h, v = dt / n, s[0]
    for _ in range(n):
        k1 = pch.hedged_rates(REF, s, kappa, hedge, v)
        k2 = pch.hedged_rates(REF, [a + 0.5 * h * b for a, b in zip(s, k1)], kappa, hedge, v)
        k3 = pch.hedged_rates(REF, [a + 0.5 * h * b for a, b in zip(s, k2)], kappa, hedge, v)
        k4 = pch.hedged_rates(REF, [a + h * b for a, b in zip(s, k3)], kappa, hedge, v)
        s = [a + h / 6.0 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4)]
    return s


@pytest.mark.parametrize("hedge", [(30.0, 0.0, 0.0), (0.0, 2e-3, 0.0), (0.0, 0.0, 5e-3),
                                   (10.0, -1e-3, 2e-3)])
def test_the_hedged_advance_is_the_integral_of_its_rates(hedge):
    """(nu_gamma scales with V_ref held at the step's start, in both.)"""
    s = _state(300.0, 20.0, 5.0, 0.1, 0.001, 0.0)
    got = pch.advance(REF, s, 0.2, STEP, 0.005, pch.Hedge(*hedge))
    want = _integrate(s, 0.2, pch.Hedge(*hedge), STEP)
    for a, b, tol in zip(got, want, (1e-9, 1e-7, 1e-7, 1e-7, 1e-12, 1e-12)):
        assert a == pytest.approx(b, abs=tol)


def test_at_the_fuel_limit_v_ref_follows_the_controller_rate():
    """With Phi at its limit the deficit follows V_ref through law (3): the rate of
    V_ref is r0 - k_V (V_ref - V_ref(t_k)) over the step."""
    s = _state(100.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    kappa, k_V, nu = 75.0, law.DEFAULT_GAINS.k_V, 1.1e5
    r0 = -kappa * (s[0] - REF.V_inf) - nu
    after = pch.advance(REF, s, kappa, STEP, 0.05, pch.Hedge(nu, 0.0, 0.0), k_V)
    assert after[0] - s[0] == pytest.approx(r0 * -math.expm1(-k_V * STEP) / k_V, rel=1e-9)


def test_the_spec_refuses_an_adaptive_kappa():
    from hypersonic.components.base import ComponentError

    with pytest.raises(ComponentError, match="fixed_kappa"):
        Hedging.create({"fixed_kappa": False})


# --- the FMU ---------------------------------------------------------------------------
def test_the_fmu_validates(project_fmus):
    from fmus.framework.build import validate

    assert validate(project_fmus["hedging"]) == []


def test_the_fmu_restores_and_serializes_its_state(project_fmus):
    from fmi_run import SingleFmu

    fmu = SingleFmu(project_fmus["hedging"], {"kappa_star": 1.0})
    names = ["V_ref", "V_ref_dot", "h_ref", "h_ref_dot", "alpha_ref", "nu_V", "nu_gamma",
             "nu_Q", "V_ref_rate"]
    limited = {"Phi_cmd": 3.0, "Phi_applied": 0.55, "delta_c_cmd": -0.1,
               "delta_c_applied": -0.12}
    try:
        fmu.set(limited)
        for _ in range(10):
            fmu.step(STEP)
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)
        fmu.set({"Phi_cmd": 2.0})
        for _ in range(5):
            fmu.step(STEP)
        after = fmu.get(*names)
        assert after[5] != 0.0 and after[6] != 0.0
        for restored in (state, fmu.fmu.deSerializeFMUstate(blob)):
            fmu.fmu.setFMUstate(restored)
            fmu.t = 10 * STEP
            fmu.set({**limited, "Phi_cmd": 2.0})
            for _ in range(5):
                fmu.step(STEP)
            assert fmu.get(*names) == after
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.close()


@pytest.fixture(scope="module")
def hedging_system(project_fmus, tmp_path_factory):
    from studies.build import write_hedging_file

    return write_hedging_file(tmp_path_factory.mktemp("hedging_system"), project_fmus)


@pytest.mark.parametrize("host", ["ecos", "libcosim"])   # ~4 s each
def test_the_hedged_climb_runs_in_third_party_hosts(hedging_system, host):
    """The hedging FMU in the guidance's place, with the fuel limiter and the
    controller at the applied inputs (build/hedging.ssp), over the first 10 s:
    the hedge is active (Phi_cmd above Phi_ch) and the applied Phi stays below it."""
    from orchestrator import hosts

    record = ["plant.V", "plant.Phi_applied", "plant.Phi_ch", "controller.Phi_cmd",
              "guidance.V_ref", "guidance.nu_V"]
    frame = hosts.run_isolated(host, hedging_system, 10.0, STEP, "hedging",
                               None if host == "ecos" else record)
    def column(name):   # ecos names the columns by instance and variable too
        matches = [c for c in frame.columns if c == name or c.endswith(name)]
        assert matches, (name, list(frame.columns)[:20])
        return frame[matches[0]]

    assert (column("plant.Phi_applied") < column("plant.Phi_ch")).all()
    assert (column("guidance.nu_V") > 0.0).any()
    assert column("plant.V").iloc[-1] > SEED.V0 + 50.0


def test_a_step_old_applied_input_is_paired_with_the_command_it_answers():
    """Jacobi (the plant's outputs are of the step's start, t_x = t): the applied
    inputs answer the commands of the step before, so a delivered command that
    changes gives no hedge; paired with the new command it would."""
    spec = Hedging.create({"kappa_star": 1.0})
    spec.compute_outputs()
    a, b = (0.40, -0.01, 0.20), (0.45, -0.02, 0.21)
    _inputs(spec, a, a, 0.0)
    spec.step(0.0, STEP)
    _inputs(spec, b, a, STEP)          # t_x = t: the plant has applied a so far
    spec.step(STEP, STEP)
    assert spec.hedge == (0.0, 0.0, 0.0)
    _inputs(spec, b, b, 3 * STEP)      # t_x = t + dt: the plant stepped first, with b
    spec.step(2 * STEP, STEP)
    assert spec.hedge == (0.0, 0.0, 0.0)
    _inputs(spec, a, b, 4 * STEP)      # plant first, and it did not deliver a: a hedge
    spec.step(3 * STEP, STEP)
    assert spec.nu_V < 0.0 and spec.nu_gamma != 0.0


def test_the_comparison_counts_violations_on_the_commands():
    import numpy as np
    import pandas as pd

    from hypersonic.params import DEG, DELTA_MAX, PHI_0
    from studies.hedging_run import metrics

    t = np.arange(0.0, 1.0 + STEP / 2, STEP)
    n = len(t)
    cmd = np.full(n, 0.5)
    cmd[10:15] = 0.9                     # 5 steps at or above Phi_ch
    cmd[20] = PHI_0                      # 1 step at Phi_0
    dc = np.zeros(n)
    dc[30:33] = DELTA_MAX + 0.01         # 3 steps past delta_max (and 2 rate steps)
    frame = pd.DataFrame({
        "time": t, "controller.Phi_cmd": cmd, "plant.Phi_ch": np.full(n, 0.9),
        "controller.delta_c_cmd": dc, "controller.delta_e_cmd": np.zeros(n),
        "plant.V": np.linspace(SEED.V0, SEED.V_inf, n), "controller.V_tilde": np.zeros(n),
        "controller.h_tilde": np.zeros(n), "plant.Phi_applied": np.full(n, 0.5),
        "plant.choked": np.zeros(n, bool)})
    m = metrics(frame, SEED)
    assert m["fuel_violation_s"] == pytest.approx(6 * STEP)
    assert m["surface_violation_s"] == pytest.approx(4 * STEP)   # 30, 31, 32 and the fall at 33
    assert m["max_abs_delta_c_cmd_deg"] == pytest.approx((DELTA_MAX + 0.01) / DEG)
    assert m["margin_position"] == pytest.approx(-0.01 / DELTA_MAX)
    assert m["margin_sum"] == pytest.approx(m["margin_fuel"] + m["margin_position"]
                                            + m["margin_rate"])
    assert m["time_to_V_inf_s"] == pytest.approx(t[-1])
