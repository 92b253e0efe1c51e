"""The plant's surface actuators and fuel limiter (issue 15, item 2; docs/actuators.md)."""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from fmpy import read_model_description

from fmi_run import SingleFmu  # noqa: I001 (tests/ is on sys.path)
from hypersonic.vehicle import actuator
from hypersonic.closed_loop import SampledLoop
from hypersonic.components.plant import FUEL_LIMITER_MARGIN, Plant
from hypersonic.params import ACTUATOR_BANDWIDTH, DEG, DELTA_MAX, DELTA_RATE_MAX, PHI_0
from hypersonic.vehicle.plant import held_input_step
from hypersonic.scenario import SEED
from orchestrator.hosts.ecos import ecos_executable
from studies.parameter_sets import one_system, scenario_parameters

ROOT = Path(__file__).resolve().parents[1]
DT = SEED.step
W, R, P = ACTUATOR_BANDWIDTH, DELTA_RATE_MAX, DELTA_MAX
BAND = R / W      # the rate limit acts while |command - delta| > BAND
NEW_OUTPUTS = ("Phi_applied", "delta_c_applied", "delta_e_applied")


def actuated(values=None):
    return Plant.create({"actuators": True, **(values or {})})


def hold(plant, delta_c=None, delta_e=None, phi=None):
    """Set the plant's inputs (the trim's where not given)."""
    u = plant.trim.u
    plant.Phi = u[0] if phi is None else phi
    plant.delta_c = u[1] if delta_c is None else delta_c
    plant.delta_e = u[2] if delta_e is None else delta_e


# --- the lag, its rate and position limits -------------------------------------------
def test_small_step_follows_the_analytic_exponential():
    plant = actuated()
    c0 = plant.trim.u[1]
    step = 0.5 * BAND                      # inside the band: the linear lag alone
    hold(plant, delta_c=c0 + step)
    for k in range(1, 31):
        plant.step((k - 1) * DT, DT)
        want = c0 + step * (1.0 - math.exp(-W * k * DT))
        assert plant.delta_c_applied == pytest.approx(want, abs=1e-15)
    assert plant.delta_e_applied == plant.trim.u[2]          # the elevator held still


def test_exact_mean_of_the_lag():
    d, mean = actuator.advance(0.0, 0.5 * BAND, 0.01, W, R)
    want = 0.5 * BAND * (1.0 - (1.0 - math.exp(-W * 0.01)) / (W * 0.01))
    assert d == pytest.approx(0.5 * BAND * (1.0 - math.exp(-W * 0.01)), rel=1e-14)
    assert mean == pytest.approx(want, rel=1e-13)
    # the slew-then-exponential branch against a fine quadrature of its own solution
    target, dt = 3.0 * BAND, 0.2
    t = np.linspace(0.0, dt, 200001)
    path = [actuator.advance(0.0, target, s, W, R)[0] for s in t]
    assert actuator.advance(0.0, target, dt, W, R)[1] == pytest.approx(
        np.trapezoid(path, t) / dt, rel=1e-9)


def test_large_step_moves_at_exactly_the_rate_limit():
    plant = actuated()
    c0 = plant.trim.u[1]
    jump = 10.0 * DEG
    hold(plant, delta_c=c0 + jump, delta_e=plant.trim.u[2] - jump)
    slew = (jump - BAND) / R               # s until the band: the rate limit acts
    previous = (c0, plant.trim.u[2])
    k = 0
    while (k + 1) * DT <= slew:
        plant.step(k * DT, DT)
        k += 1
        assert plant.delta_c_applied - previous[0] == pytest.approx(R * DT, rel=1e-12)
        assert previous[1] - plant.delta_e_applied == pytest.approx(R * DT, rel=1e-12)
        previous = (plant.delta_c_applied, plant.delta_e_applied)
    assert k >= 20
    for _ in range(50):                    # then slower than the limit, never past the target
        plant.step(k * DT, DT)
        k += 1
        rate = (plant.delta_c_applied - previous[0]) / DT
        assert 0.0 <= rate <= R * (1.0 + 1e-12)
        assert plant.delta_c_applied <= c0 + jump
        previous = (plant.delta_c_applied, plant.delta_e_applied)
    # at the edge of the band the exponential takes over: the analytic position
    t_end = k * DT
    want = c0 + jump - BAND * math.exp(-W * (t_end - slew))
    assert plant.delta_c_applied == pytest.approx(want, abs=1e-14)


@pytest.mark.parametrize("limit", [P, 13.0 * DEG])
def test_position_limit_holds(limit):
    """The elevator commanded to 40 deg (the canard held) stops at the limit; 1 s,
    while the open-loop airframe (unstable in pitch) stays in the model's domain."""
    plant = actuated({"delta_max": limit})
    hold(plant, delta_e=40.0 * DEG)
    positions = []
    for k in range(50):
        plant.step(k * DT, DT)
        positions.append(plant.delta_e_applied)
    assert max(positions) <= limit
    assert positions[-1] == pytest.approx(limit, abs=1e-9)


@pytest.mark.parametrize("target", [40.0 * DEG, -40.0 * DEG])
def test_position_limit_of_the_lag_itself(target):
    """Both directions, long past the slew: the actuator's solution never passes the
    position-limited command."""
    delta, limit = 0.0, P
    for _ in range(1000):
        delta, mean = actuator.advance(delta, actuator.position_limit(target, limit), DT, W, R)
        assert abs(delta) <= limit and abs(mean) <= limit
    assert delta == pytest.approx(math.copysign(limit, target), abs=1e-15)


def test_actuators_start_at_the_trim_and_refuse_a_trim_outside_their_limit():
    plant = actuated()
    assert plant.actuator == tuple(plant.trim.u[1:])
    with pytest.raises(ValueError, match="delta_max"):
        actuated({"delta_max": 0.1 * DEG})


# --- the fuel limiter ----------------------------------------------------------------
def test_fuel_limiter_clamps_phi_below_phi_ch_and_above_phi0():
    plant = Plant.create({"fuel_limiter": True})
    plant.compute_outputs()
    limit = plant.system.choking_limit()
    assert limit == plant.Phi_ch
    hold(plant, phi=1.5)                   # far past Phi_ch: the unguided run's command
    plant.step(0.0, DT)
    assert plant.Phi_applied == limit - FUEL_LIMITER_MARGIN
    assert not plant.choked
    hold(plant, phi=0.0)
    plant.step(DT, DT)
    assert plant.Phi_applied == PHI_0
    hold(plant, phi=0.3)
    plant.step(2 * DT, DT)
    assert plant.Phi_applied == 0.3         # inside: untouched
    assert actuator.fuel_limit(0.0, 0.06, 0.02) == 0.06 - 0.02 < PHI_0   # the upper bound wins


# --- the options off: the seed's plant, bit for bit ------------------------------------
def test_options_off_is_the_seeds_plant_bit_for_bit():
    """A short guided closed loop (the monolithic reference, the co-simulation's
    schedule) replayed through the seed's integrator held_input_step: every state,
    bit for bit; and the applied outputs are the held inputs."""
    values = scenario_parameters(SEED, guided=True)
    frame = SampledLoop(values).run(2.0, DT)
    plant = Plant.create()
    v, x, h = plant.system.vehicle, plant.system.x, plant.system.h_max
    inputs = frame[["plant.Phi", "plant.delta_c", "plant.delta_e"]].to_numpy()
    states = frame[["plant.V", "plant.h", "plant.gamma", "plant.theta", "plant.Q",
                    "plant.eta1", "plant.eta1_dot"]].to_numpy()
    for k in range(len(frame) - 1):
        x = held_input_step(v, x, tuple(inputs[k]), DT, h)
        assert (x[0], x[1], x[2], x[3], x[4], x[5], x[6]) == tuple(states[k + 1]), k
    applied = frame[[f"plant.{n}" for n in NEW_OUTPUTS]].to_numpy()
    assert np.array_equal(applied[1:], inputs[:-1])   # held over the step ending there
    # the actuators on change it (so the comparison above can fail)
    on = SampledLoop({**values, "plant.actuators": True}).run(2.0, DT)
    assert not np.array_equal(on["plant.V"].to_numpy(), frame["plant.V"].to_numpy())


def test_scenario_fields_reach_the_plant():
    assert "plant.actuators" not in scenario_parameters(SEED, guided=True)
    on = dataclasses.replace(SEED, actuators=True, fuel_limiter=True)
    assert on.vehicle_parameters() == {"plant.actuators": True, "plant.fuel_limiter": True}
    assert SEED.vehicle_parameters() == {}


# --- the FMU --------------------------------------------------------------------------
def test_model_description_declares_the_new_ports(plant_fmu):
    from fmus.framework.build import validate

    assert validate(plant_fmu) == []
    md = read_model_description(plant_fmu)
    by_name = {v.name: v for v in md.modelVariables}
    for name, unit in zip(NEW_OUTPUTS, ("1", "rad", "rad")):
        v = by_name[name]
        assert (v.causality, v.unit, v.type) == ("output", unit, "Real"), name
    outputs = {o.variable.name: o for o in md.outputs}
    assert all(outputs[n].dependencies == [] for n in NEW_OUTPUTS)
    for name, kind, start in (("actuators", "Boolean", "false"),
                              ("fuel_limiter", "Boolean", "false"),
                              ("actuator_bandwidth", "Real", repr(W)),
                              ("delta_rate_max", "Real", repr(R)),
                              ("delta_max", "Real", repr(P)),
                              ("fuel_limiter_margin", "Real", repr(FUEL_LIMITER_MARGIN))):
        v = by_name[name]
        assert (v.causality, v.type) == ("parameter", kind), name
        assert str(v.start).lower() == start or float(v.start) == float(start), name
    assert by_name["actuator_bandwidth"].unit == "rad/s"
    assert by_name["delta_max"].unit == "rad"


def test_fmu_state_round_trip_restores_the_actuators(plant_fmu):
    fmu = SingleFmu(plant_fmu, {"actuators": True})
    names = ("delta_c_applied", "delta_e_applied", "V", "Q", "eta1")
    try:
        dc, de = fmu.get("delta_c_trim", "delta_e_trim")
        fmu.set({"delta_c": dc + 10.0 * DEG, "delta_e": de - 10.0 * DEG})
        for _ in range(10):                # slewing: the actuators are mid-way
            fmu.step(DT)
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)
        t_saved, saved = fmu.t, fmu.get(*names)
        first = []
        for _ in range(20):
            fmu.step(DT)
            first.append(fmu.get(*names))
        assert first[-1][0] > saved[0] + 0.05         # it moved on
        for restore in ("state", "serialized"):
            fmu.fmu.setFMUstate(state if restore == "state"
                                else fmu.fmu.deSerializeFMUstate(blob))
            fmu.t = t_saved
            assert fmu.get(*names) == saved, restore
            again = []
            for _ in range(20):
                fmu.step(DT)
                again.append(fmu.get(*names))
            assert again == first, restore
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.close()


# --- hosts and the climb --------------------------------------------------------------
HOST_STOP = 2.0    # s of the guided climb with the actuators on
HOST_RECORD = ["plant.V", "plant.delta_c", "plant.delta_c_applied", "plant.delta_e_applied"]


@pytest.fixture(scope="module")
def actuated_system(project_fmus, tmp_path_factory):
    """The three FMUs wired by name, the guided parameter set with the actuators on."""
    from orchestrator.system_file import write_system

    values = scenario_parameters(dataclasses.replace(SEED, actuators=True), guided=True)
    assert values["plant.actuators"] is True
    return write_system(tmp_path_factory.mktemp("actuated"), one_system(project_fmus), values,
                        (0.0, HOST_STOP, DT), parameter_set="guided")


@pytest.fixture(scope="module")
def our_jacobi(actuated_system, tmp_path_factory):
    from orchestrator.simulation import simulate

    return simulate(actuated_system, stop=HOST_STOP, step=DT, algorithm="jacobi",
                    parameter_set="guided", record=HOST_RECORD, quiet=True,
                    out=tmp_path_factory.mktemp("jacobi"))


@pytest.mark.parametrize("host", ["ecos", "libcosim"])
def test_hosts_run_the_plant_with_actuators(actuated_system, our_jacobi, host):
    from orchestrator import hosts

    if host == "ecos" and (ecos_executable() is None or shutil.which("true") is None):
        pytest.skip("the ecos program (ecospy + libtbb12) is not installed")
    if host == "libcosim":
        pytest.importorskip("libcosimpy")
    theirs = hosts.run_isolated(host, actuated_system, HOST_STOP, DT, "guided",
                                None if host == "ecos" else HOST_RECORD)
    ours = our_jacobi[our_jacobi["time"] > 0.5 * DT].reset_index(drop=True)
    assert len(theirs) == len(ours) == round(HOST_STOP / DT)
    np.testing.assert_allclose(theirs["time"], ours["time"], atol=1e-9)
    # the plant's outputs (a host records an input at another instant: libcosim
    # gives the value held over the step, our master the value set at its end)
    for column in ("plant.V", "plant.delta_c_applied", "plant.delta_e_applied"):
        # ecos writes 6 decimals
        np.testing.assert_allclose(theirs[column], ours[column], rtol=1e-6, atol=1e-6,
                                   err_msg=f"{host} {column}")
    # the actuator acted: the canard lags its command
    gap = np.abs(ours["plant.delta_c"].to_numpy()[:-1]
                 - ours["plant.delta_c_applied"].to_numpy()[1:])
    assert gap.max() > 0.1 * DEG


def test_climb_actuators_records_the_applied_deflections(project_fmus, tmp_path):
    build = project_fmus["plant"].parent
    out = tmp_path / "climb"
    run = subprocess.run([sys.executable, "-m", "orchestrator", "climb", "--actuators",
                          "--stop", "1", "--no-figures", "--quiet", "--record", "all",
                          "--build", str(build), "--out", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    for case in ("guided", "unguided"):
        assert summary[case]["scenario"]["parameters"]["plant.actuators"] is True
    frame = pd.read_parquet(out / "guided.parquet")
    csv = pd.read_csv(out / "guided.csv")
    for name in NEW_OUTPUTS:
        assert f"plant.{name}" in frame and f"plant.{name}" in csv
    cmd, pos = frame["plant.delta_c"].to_numpy(), frame["plant.delta_c_applied"].to_numpy()
    assert np.abs(cmd[:-1] - pos[1:]).max() > 0.1 * DEG      # the actuator lags
    # the monolithic reference (a) with the actuators is the co-simulation
    values = scenario_parameters(dataclasses.replace(SEED, actuators=True), guided=True)
    mono = SampledLoop(values).run(1.0, DT)
    for column in ("plant.V", "plant.h", "plant.alpha", "plant.delta_c_applied",
                   "plant.delta_e_applied", "plant.Phi_applied"):
        np.testing.assert_allclose(mono[column], frame[column], rtol=1e-12, atol=1e-13,
                                   err_msg=column)


def test_surfaces_scenario_with_actuators_needs_and_keeps_the_deflection_guidance(project_fmus,
                                                                                 tmp_path):
    """`climb --scenario surfaces --actuators` (studies.actuator_effect.surfaces, the
    table of docs/actuators.md; ~10 s): without the deflection guidance the commands
    saturate for more than 1 s; with it they stay inside both limits (on the
    commands, before the actuators), the climb reaches V_inf without choking, and
    both Phi margins stay positive."""
    from hypersonic.scenario import SURFACES
    from studies.actuator_effect import surfaces

    build = project_fmus["plant"].parent
    r = surfaces(SURFACES.stop_guided, build, tmp_path)
    without, with_ = r["without_deflection_guidance"], r["with_deflection_guidance"]
    assert without["saturated_time_s"] > 1.0
    assert with_["error"] is None and not with_["choked"]
    assert with_["saturated_time_s"] == 0.0
    assert max(with_["max_abs_delta_c_deg"], with_["max_abs_delta_e_deg"]) < DELTA_MAX / DEG
    assert with_["max_abs_delta_rate_deg_s"] < DELTA_RATE_MAX / DEG
    assert with_["min_phi_margin"] > 0.0 and with_["min_phi_cmd_above_phi0"] > 0.0
    assert abs(with_["final_V"] - SURFACES.V_inf) < 1.0


@settings(max_examples=200, deadline=None)
@given(delta=st.floats(-P, P), target=st.floats(-P, P), dt=st.floats(1e-4, 0.2))
def test_mean_is_the_integral_of_the_position_over_the_step(delta, target, dt):
    """The mean the plant holds is the exact integral of the position over the step,
    in each of the three regimes (slewing the whole step, slew then lag, lag only):
    checked against Simpson's rule on the exact positions, which `advance` gives at
    every sub-time. A full-slew step whose mean is off (e.g. `delta + slope dt` for
    `delta + 0.5 slope dt`) fails here."""
    n = 2000
    ts = np.linspace(0.0, dt, n + 1)
    pos = np.array([actuator.advance(delta, target, t, W, R)[0] for t in ts])
    simpson = (pos[0] + pos[-1] + 4.0 * pos[1:-1:2].sum() + 2.0 * pos[2:-1:2].sum()) / (3.0 * n)
    mean = actuator.advance(delta, target, dt, W, R)[1]
    # Simpson on the piecewise (linear, exponential) position: the kink costs O(h^2)
    assert mean == pytest.approx(simpson, abs=1e-9 * max(1.0, abs(target - delta) / BAND))
