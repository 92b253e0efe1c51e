"""Tests of fmus.framework: ports, PortSlave, build, modelDescription, ecos host."""
from __future__ import annotations

import contextlib
import math
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy import calloc, free

from fmus.framework.build import validate
from orchestrator.hosts.ecos import ecos_executable, read_ecos_csv, run_ecos
from fmus.framework.ports import Port, check_ports

FMI2_ERROR = 3
FMI2_DISCARD = 2
FMI2_TERMINATED = 3   # fmi2StatusKind fmi2Terminated
TOYS = ("toy_source", "toy_gain", "toy_integrator", "toy_faulty")


# ----- helpers ------------------------------------------------------------------
class Instance:
    """An FMU2Slave with captured log messages and value references by name."""

    def __init__(self, fmu: Path, tmp_path: Path, name: str = "inst"):
        self.md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.logs: list[tuple[int, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        unzipped = extract(fmu, unzipdir=tmp_path / f"{name}_unzipped")
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped,
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(callbacks=self.callbacks, loggingOn=True)

    def _log(self, component, instance_name, status, category, message):
        self.logs.append((status, message.decode("utf-8", "replace")))

    def log_text(self) -> str:
        return "\n".join(m for _, m in self.logs)

    def init(self, start_time=0.0, **values):
        self.slave.setupExperiment(startTime=start_time)
        self.slave.enterInitializationMode()
        self.set(**values)
        self.slave.exitInitializationMode()

    def set(self, **values):
        if values:
            self.slave.setReal([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, *names) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


@contextlib.contextmanager
def instance(fmu, tmp_path, name="inst"):
    inst = Instance(fmu, tmp_path, name)
    try:
        yield inst
    finally:
        inst.close()


def run(inst: Instance, t0: float, n: int, dt: float, outputs=("x",), u=None):
    values = []
    for i in range(n):
        if u is not None:
            inst.set(u=u(t0 + i * dt))
        inst.slave.doStep(currentCommunicationPoint=t0 + i * dt, communicationStepSize=dt)
        values.append(inst.get(*outputs))
    return values


def wobble(t):
    return math.sin(3.0 * t) + 0.25


# ----- ports --------------------------------------------------------------------
def test_port_defaults_and_checks():
    assert Port("p", "parameter").variability == "fixed"
    assert Port("u", "input").variability == "continuous"
    assert Port("b", "output", type="Boolean").variability == "discrete"
    assert Port("y", "output", depends_on=["u"]).depends_on == ("u",)
    with pytest.raises(ValueError, match="identifier"):
        Port("a.b", "input")
    with pytest.raises(ValueError, match="causality"):
        Port("a", "local")
    with pytest.raises(ValueError, match="continuous"):
        Port("n", "input", type="Integer", variability="continuous")
    with pytest.raises(ValueError, match="unknown inputs"):
        check_ports((Port("u", "input"), Port("y", "output", depends_on=("v",))))
    with pytest.raises(ValueError, match="duplicate"):
        check_ports((Port("u", "input"), Port("u", "output")))


# ----- modelDescription ------------------------------------------------------------
@pytest.mark.parametrize("toy", TOYS)
def test_validate_fmu_reports_no_problems(toy_fmus, toy):
    assert validate(toy_fmus[toy]) == []


def test_dependencies_in_model_description(toy_gain_fmu, toy_integrator_fmu, toy_source_fmu):
    gain = read_model_description(toy_gain_fmu)
    deps = {o.variable.name: [d.name for d in o.dependencies] for o in gain.outputs}
    assert deps == {"y": ["u"], "saturated": ["u"]}
    assert all(o.dependenciesKind == ["dependent"] for o in gain.outputs)
    integ = read_model_description(toy_integrator_fmu)
    assert {o.variable.name: o.dependencies for o in integ.outputs} == {"x": [], "n_steps": []}
    initial = {u.variable.name: sorted(d.name for d in u.dependencies) for u in integ.initialUnknowns}
    assert initial == {"x": ["x0"], "n_steps": ["x0"]}
    assert [o.dependencies for o in read_model_description(toy_source_fmu).outputs] == [[]]


def test_units_ranges_variability_and_tool(toy_integrator_fmu, toy_gain_fmu):
    md = read_model_description(toy_integrator_fmu)
    var = {v.name: v for v in md.modelVariables}
    assert {u.name for u in md.unitDefinitions} == {"m", "m/s"}
    assert (var["x"].unit, var["u"].unit, var["x0"].unit) == ("m", "m/s", "m")
    assert (var["x0"].min, var["x0"].max) == ("-100", "100")
    assert var["n_steps"].type == "Integer" and var["n_steps"].variability == "discrete"
    assert "hypersonic" in md.generationTool
    assert md.description.startswith("Toy integrator")
    gain = {v.name: v for v in read_model_description(toy_gain_fmu).modelVariables}
    assert gain["saturated"].variability == "discrete"


# ----- behaviour in fmpy --------------------------------------------------------------
def test_outputs_valid_after_initialization(toy_source_fmu, toy_gain_fmu, tmp_path):
    with instance(toy_source_fmu, tmp_path, "src") as src:
        src.init(start_time=0.5, a=2.0, w=3.0, c=0.25)
        assert src.get("y") == [2.0 * math.sin(1.5) + 0.25]
        run(src, 0.5, 1, 0.1, outputs=("y",))
        assert src.get("y") == [2.0 * math.sin(3.0 * 0.6) + 0.25]
    with instance(toy_gain_fmu, tmp_path, "gain") as gain:
        gain.init(k=-3.0, u=2.0)
        assert gain.get("y") == [-6.0]


def test_get_set_state_is_bit_identical(toy_integrator_fmu, tmp_path):
    with instance(toy_integrator_fmu, tmp_path) as inst:
        inst.init(x0=0.5)
        run(inst, 0.0, 10, 0.01, u=wobble)
        state = inst.slave.getFMUstate()
        first = run(inst, 0.1, 100, 0.01, outputs=("x", "u"), u=wobble)
        inst.slave.setFMUstate(state)
        second = run(inst, 0.1, 100, 0.01, outputs=("x", "u"), u=wobble)
        inst.slave.freeFMUstate(state)
        n_steps = inst.slave.getInteger([inst.vr["n_steps"]])
    assert first == second  # exact float equality
    assert first[0] != first[-1]
    assert n_steps == [110]  # internal `history` restored too, not just ports


def test_serialized_state_continues_bit_identically_in_other_instance(toy_integrator_fmu, tmp_path):
    with instance(toy_integrator_fmu, tmp_path, "a") as a, \
            instance(toy_integrator_fmu, tmp_path, "b") as b:
        a.init(x0=-1.0)
        b.init(x0=42.0)
        run(a, 0.0, 7, 0.01, u=wobble)
        state = a.slave.getFMUstate()
        data = a.slave.serializeFMUstate(state)
        a.slave.freeFMUstate(state)
        restored = b.slave.deSerializeFMUstate(data)
        b.slave.setFMUstate(restored)
        b.slave.freeFMUstate(restored)
        from_a = run(a, 0.07, 50, 0.01, outputs=("x",), u=wobble)
        from_b = run(b, 0.07, 50, 0.01, outputs=("x",), u=wobble)
    assert from_a == from_b


def test_nan_input_gives_error_status_naming_variable_and_instance_can_be_freed(
        toy_integrator_fmu, tmp_path):
    inst = Instance(toy_integrator_fmu, tmp_path)
    inst.init()
    run(inst, 0.0, 3, 0.01)
    inst.set(u=math.nan)
    with pytest.raises(FMICallException) as info:
        inst.slave.doStep(currentCommunicationPoint=0.03, communicationStepSize=0.01)
    # a refusal: fmi2Discard with fmi2Terminated set (pythonfmu 0.7.0 cannot return
    # fmi2Error from Python, fmus.framework.slave), the reason logged as an error
    assert info.value.status == FMI2_DISCARD
    assert inst.slave.getBooleanStatus(FMI2_TERMINATED) is True
    assert "input u = nan is not finite" in inst.log_text()
    inst.close()  # terminate + free still work


def test_a_step_after_a_refused_input_checks_the_inputs_again(toy_integrator_fmu, tmp_path):
    """The finite check runs at a doStep after a set with a value that is not
    finite: a refused input put right steps again, a later bad one is refused."""
    with instance(toy_integrator_fmu, tmp_path) as inst:
        inst.init()
        run(inst, 0.0, 2, 0.01)
        inst.set(u=math.nan)
        inst.set(u=1.0)   # put right before the step: nothing to refuse
        inst.slave.doStep(currentCommunicationPoint=0.02, communicationStepSize=0.01)
        inst.set(u=math.inf)
        with pytest.raises(FMICallException):
            inst.slave.doStep(currentCommunicationPoint=0.03, communicationStepSize=0.01)
        assert "input u = inf is not finite" in inst.log_text()


def test_infinite_input_rejected(toy_gain_fmu, tmp_path):
    with instance(toy_gain_fmu, tmp_path) as inst:
        inst.init()
        inst.set(u=-math.inf)
        with pytest.raises(FMICallException):
            inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
        assert "input u = -inf is not finite" in inst.log_text()


def test_parameter_out_of_range_fails_initialization_naming_it(toy_integrator_fmu, tmp_path):
    with instance(toy_integrator_fmu, tmp_path) as inst:
        with pytest.raises(FMICallException) as info:
            inst.init(x0=1000.0)
        assert info.value.status >= FMI2_ERROR
        assert "parameter x0 = 1000.0 is outside [-100.0, 100.0]" in inst.log_text()


def test_setting_an_output_is_refused(toy_gain_fmu, tmp_path):
    with instance(toy_gain_fmu, tmp_path) as inst:
        inst.init()
        with pytest.raises(FMICallException):
            inst.set(y=1.0)
        assert "not a settable Real" in inst.log_text()


def test_faulty_fmu_fails_at_fail_at(toy_faulty_fmu, tmp_path):
    with instance(toy_faulty_fmu, tmp_path) as inst:
        inst.init(fail_at=0.05)
        run(inst, 0.0, 5, 0.01, outputs=("y",))  # up to t = 0.05: fine
        with pytest.raises(FMICallException) as info:
            inst.slave.doStep(currentCommunicationPoint=0.05, communicationStepSize=0.01)
        assert info.value.status == FMI2_DISCARD   # a ComponentError: a refusal
        assert "deliberate failure" in inst.log_text()


# ----- bundled package ------------------------------------------------------------------
LOAD_AND_REPORT = """
import sys
from fmpy import simulate_fmu
simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=0.01)
print(sys.modules["hypersonic"].__file__)
"""


@pytest.mark.parametrize("pythonpath", ["", "repo"])
def test_bundled_hypersonic_is_used_from_resources(toy_gain_fmu, tmp_path, pythonpath):
    """Without hypersonic installed, and also with a copy on PYTHONPATH that is
    not yet imported, the FMU imports the copy in its own resources/."""
    import os
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if pythonpath:
        env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", LOAD_AND_REPORT, str(toy_gain_fmu)],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1].endswith("resources/hypersonic/__init__.py")


# ----- ecos (non-Python host) ----------------------------------------------------------
@pytest.mark.skipif(ecos_executable() is None, reason="ecos unavailable: needs ecospy and libtbb12")
def test_ecos_runs_toy_integrator_and_matches_fmpy(toy_integrator_fmu, tmp_path):
    from fmpy import simulate_fmu
    csv_path = run_ecos(toy_integrator_fmu, step_size=0.01, stop_time=1.0, workdir=tmp_path)
    assert csv_path.name == "ToyIntegrator.csv"
    ecos = read_ecos_csv(csv_path)
    ref = simulate_fmu(str(toy_integrator_fmu), stop_time=1.0, step_size=0.01,
                       output_interval=0.01, start_values={"x0": 0.0})
    assert len(ecos["time"]) == len(ref) == 101
    assert ecos["x"][-1] == pytest.approx(1.0, abs=1e-6)  # u starts at 1.0
    for t_e, x_e, t_r, x_r in zip(ecos["time"], ecos["x"], ref["time"], ref["x"]):
        assert t_e == pytest.approx(t_r, abs=1e-12)
        assert x_e == pytest.approx(x_r, abs=1e-6)  # ecos prints 6 decimals


# ----- host survives errors (pythonfmu 0.7.0 refcount bug, worked around in slave.py) ---
ERRORS_THEN_GC = """
import gc, math, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
for k in range(3):
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="a")
    s.instantiate()
    s.setupExperiment(startTime=0)
    s.enterInitializationMode()
    s.setReal([vr["x0"]], [1e9])
    try:
        s.exitInitializationMode()
    except Exception:
        pass
    s.setReal([vr["x0"]], [0.0])
    s.exitInitializationMode()
    s.setReal([vr["u"]], [math.nan])
    for j in range(2):
        try:
            s.doStep(0.0, 0.1)
        except Exception:
            pass
    s.terminate()
    s.freeInstance()
    gc.collect()
junk = [list(range(100)) for _ in range(20000)]
gc.collect()
import json, email, http.client, ast
print("survived")
"""


def test_host_survives_errors_then_free_and_gc(toy_integrator_fmu, tmp_path):
    """Unpatched pythonfmu 0.7.0 segfaults here (return code -11)."""
    out = subprocess.run([sys.executable, "-c", ERRORS_THEN_GC, str(toy_integrator_fmu)],
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    assert out.stdout.strip().endswith("survived")
