"""The plant FMU (issue 2 acceptance): validation, accuracy, state, errors, ecos."""
import math
import shutil

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from scipy.integrate import solve_ivp

from fmi_run import SingleFmu  # noqa: I001 (tests/ is on sys.path)
from fmus.framework.build import validate
from orchestrator.hosts.ecos import ecos_executable, read_ecos_csv, run_ecos
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG
from hypersonic.vehicle.trim import trim

DT, T_END = 0.01, 10.0
# The open-loop airframe is statically unstable in pitch (real eigenvalue
# +1.63 1/s at this trim: a disturbance grows e^16 = 1e7 times in 10 s), so the
# doublet must be tiny for the 10 s run to stay inside Table I: with 1e-5 deg,
# alpha ends 1.7 deg below trim (at 0.28 deg) and V, h, Q all move visibly.
DOUBLET = 1e-5 * DEG


def doublet(t):
    """Elevator offset: +DOUBLET on [1, 1.5) s, -DOUBLET on [1.5, 2) s."""
    return DOUBLET if 1.0 <= t < 1.5 else -DOUBLET if 1.5 <= t < 2.0 else 0.0


def run_fmu(path, n, parameters=None):
    fmu = SingleFmu(path, parameters)
    try:
        phi, dc, de = fmu.get("Phi_trim", "delta_c_trim", "delta_e_trim")
        rows = [fmu.get("V", "h", "alpha", "eta1")]
        for k in range(n):
            fmu.set({"Phi": phi, "delta_c": dc, "delta_e": de + doublet(k * DT)})
            fmu.step(DT)
            rows.append(fmu.get("V", "h", "alpha", "eta1"))
    finally:
        fmu.close()
    return np.array(rows)


def reference(n):
    vehicle = Vehicle()
    t0 = trim(vehicle, 9000.0, 1800.0, 2 * DEG)
    x, out = np.array(t0.x), [t0.x]
    for a, b, d in ((0.0, 1.0, 0.0), (1.0, 1.5, DOUBLET), (1.5, 2.0, -DOUBLET), (2.0, n * DT, 0.0)):
        u = (t0.Phi, t0.delta_c, t0.delta_e + d)
        grid = np.arange(round(a / DT) + 1, round(b / DT) + 1) * DT
        sol = solve_ivp(lambda t, y: vehicle.derivatives(y, u), (a, b), x, method="DOP853",
                        t_eval=grid, rtol=1e-10, atol=1e-12)
        out += list(sol.y.T)
        x = sol.y[:, -1]
    out = np.array(out)
    return np.column_stack([out[:, 0], out[:, 1], out[:, 3] - out[:, 2], out[:, 5]])


def test_validates_with_zero_problems(plant_fmu):
    assert validate(plant_fmu) == []


def test_model_description_declares_units_and_dependencies(plant_fmu):
    md = read_model_description(plant_fmu)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["V"].unit == "ft/s" and by_name["delta_e"].unit == "rad"
    assert by_name["qbar"].unit == "lbf/ft2"
    assert all(o.dependencies == [] for o in md.outputs)  # no direct feedthrough
    assert by_name["choked"].type == "Boolean" and by_name["flexible"].type == "Boolean"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_open_loop_doublet_matches_solve_ivp(plant_fmu):
    n = round(T_END / DT)
    got, want = run_fmu(plant_fmu, n), reference(n)
    assert np.max(np.abs(got[:, 0] / want[:, 0] - 1)) < 1e-6  # V
    assert np.max(np.abs(got[:, 1] / want[:, 1] - 1)) < 1e-6  # h
    # the motion itself, not only its large mean, agrees
    assert abs(want[-1, 2] - 2 * DEG) > 0.1 * DEG
    assert np.max(np.abs(got[:, 2] - want[:, 2])) < 1e-4 * np.max(np.abs(want[:, 2] - 2 * DEG))


def test_rigid_option_removes_bending(plant_fmu):
    rows = run_fmu(plant_fmu, 200, {"flexible": False})
    assert np.all(rows[:, 3] == 0.0)


def test_state_restore_is_bit_identical(plant_fmu):
    fmu = SingleFmu(plant_fmu)
    try:
        names = ("V", "h", "gamma", "theta", "Q", "eta1", "eta3_dot", "Phi_ch")
        fmu.set({"delta_e": fmu.get("delta_e_trim")[0] + 0.01 * DEG})
        for _ in range(100):
            fmu.step(DT)
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)
        t_saved = fmu.t
        first = []
        for _ in range(100):
            fmu.step(DT)
            first.append(fmu.get(*names))
        for restore in ("state", "serialized"):
            if restore == "state":
                fmu.fmu.setFMUstate(state)
            else:
                fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(blob))
            fmu.t = t_saved
            again = []
            for _ in range(100):
                fmu.step(DT)
                again.append(fmu.get(*names))
            assert again == first, restore
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.close()


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_is_an_error_naming_it(plant_fmu, bad):
    fmu = SingleFmu(plant_fmu)
    try:
        fmu.set({"Phi": bad})
        with pytest.raises(FMICallException) as err:
            fmu.step(DT)
        assert err.value.status == 2   # fmi2Discard, terminated: a refusal, not fatal
    finally:
        fmu.close()  # terminate and free still work


def test_parameter_out_of_range_is_refused(plant_fmu):
    with pytest.raises(FMICallException):
        SingleFmu(plant_fmu, {"V_init": 5000.0})


@pytest.mark.skipif(ecos_executable() is None or shutil.which("true") is None,
                    reason="the ecos program (ecospy + libtbb12) is not installed")
def test_ecos_runs_the_plant_and_agrees_with_fmpy(plant_fmu, tmp_path):
    """A non-Python FMI host: ecos simulates the plant with the same doublet."""
    fmu = SingleFmu(plant_fmu)
    de0 = fmu.get("delta_e_trim")[0]
    fmu.close()
    # ecos's scenario reader matches the literal names ecos:Scenario, ecos:real;
    # a standalone FMU's instance is called "instance"; an action fires when
    # the time is within eps of t (ecos's time is a running sum of dt).
    actions = "".join(
        f'<action t="{t}" eps="{DT / 4}"><variable id="instance::delta_e">'
        f'<ecos:real value="{de0 + d!r}"/></variable></action>'
        for t, d in ((1.0, DOUBLET), (1.5, -DOUBLET), (2.0, 0.0)))
    scenario = tmp_path / "doublet.xml"
    scenario.write_text('<?xml version="1.0" encoding="utf-8"?><ecos:Scenario xmlns:ecos="http://github.com/'
                        f'Ecos-platform/libecos/resources/schema/ScenarioConfig">{actions}</ecos:Scenario>')
    n = round(4.0 / DT)
    csv = run_ecos(plant_fmu, DT, n * DT, tmp_path, extra_args=("--scenarioConfig", str(scenario)))
    cols = read_ecos_csv(csv)
    ours = run_fmu(plant_fmu, n)
    V, h = np.array(cols["V"]), np.array(cols["h"])
    assert len(V) == n + 1
    assert np.ptp(ours[:, 0]) > 1e-5  # the doublet moved V (by about 4e-5 ft/s in 4 s)
    assert np.max(np.abs(V / ours[:, 0] - 1)) < 1e-9
    assert np.max(np.abs(h / ours[:, 1] - 1)) < 1e-9
