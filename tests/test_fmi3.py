"""FMI 3.0 variants (pythonfmu3): built from the same specs, valid, equal to FMI 2.0."""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu3")

from fmpy import read_model_description  # noqa: E402

from fmi3_compare import compare, run_single  # noqa: E402
from fmi_run import FMI3_EXIT_HOST  # noqa: E402
from fmus.build import build_one, sources  # noqa: E402
from fmus.framework.build3 import component_spec  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmi3_fmus(tmp_path_factory):
    """{'plant': .../plant.fmu, ...}: the FMI 3.0 variants, built as build_fmus.py does."""
    dest = tmp_path_factory.mktemp("fmi3")
    built = {}
    for name, script in sources().items():
        fmu, problems = build_one(name, script, dest, fmi_version="3.0")
        assert fmu is not None and problems == [], problems
        built[name] = fmu
    return built


def model_description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_every_fmu_is_built_as_fmi3_and_validates(fmi3_fmus):
    assert set(fmi3_fmus) == set(sources()) == {"plant", "controller", "guidance", "hedging"}
    for name, fmu in fmi3_fmus.items():
        md = read_model_description(str(fmu), validate=True)
        assert md.fmiVersion == "3.0"
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert md.coSimulation.canHandleVariableCommunicationStepSize


def test_ports_come_from_the_spec_with_the_fmi2_value_references(fmi3_fmus, project_fmus):
    from fmus.framework.build import load_model_class

    for name, fmu in fmi3_fmus.items():
        spec = component_spec(load_model_class(sources()[name]))
        md3 = read_model_description(str(fmu))
        md2 = read_model_description(str(project_fmus[name]))
        ports3 = {v.name: (v.valueReference, v.causality) for v in md3.modelVariables
                  if v.causality != "independent"}
        ports2 = {v.name: (v.valueReference, v.causality) for v in md2.modelVariables}
        assert ports3 == ports2
        assert list(ports3) == [p.name for p in spec.PORTS]
        assert md3.coSimulation.modelIdentifier == md2.coSimulation.modelIdentifier


def test_units_descriptions_and_dependencies_in_the_fmi3_description(fmi3_fmus):
    root = model_description(fmi3_fmus["plant"])
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    assert units["ft/s"].find("BaseUnit").attrib == {"m": "1", "s": "-1", "factor": "0.3048"}
    assert units["1"].find("BaseUnit").attrib == {}          # dimensionless
    assert units["rad"].find("DisplayUnit").attrib["name"] == "deg"
    variables = {v.get("name"): v for v in root.find("ModelVariables")}
    assert variables["V"].get("unit") == "ft/s"
    assert variables["gamma"].get("displayUnit") == "deg"
    assert variables["Phi"].get("description") == "fuel-to-air equivalence ratio"
    assert variables["V_init"].get("min") is not None
    outputs = root.find("ModelStructure").findall("Output")
    assert outputs and all(o.get("dependencies") == "" for o in outputs)  # no feedthrough
    controller = model_description(fmi3_fmus["controller"])
    assert any(o.get("dependencies") for o in controller.find("ModelStructure").findall("Output"))


def test_fmi3_descriptions_carry_the_fmi2_header_units_and_experiment(fmi3_fmus, project_fmus):
    """One source: the same header, unit definitions, DefaultExperiment and
    variable descriptions, units and display units as the FMI 2.0 FMU's."""
    for name, fmu in fmi3_fmus.items():
        md3, md2 = model_description(fmu), model_description(project_fmus[name])
        for key in ("version", "copyright", "license", "author", "description"):
            assert md3.get(key) and md3.get(key) == md2.get(key), (name, key)
        assert ET.tostring(md3.find("UnitDefinitions")) == ET.tostring(md2.find("UnitDefinitions"))
        assert md3.find("DefaultExperiment").attrib == md2.find("DefaultExperiment").attrib
        fmi2 = {v.get("name"): (v.get("description"), v[0].get("unit"), v[0].get("displayUnit"))
                for v in md2.find("ModelVariables")}
        fmi3 = {v.get("name"): (v.get("description"), v.get("unit"), v.get("displayUnit"))
                for v in md3.find("ModelVariables") if v.get("causality") != "independent"}
        assert fmi3 == fmi2, name
        assert all(v.get("description") for v in md3.find("ModelVariables"))


@pytest.mark.parametrize("inputs", [None, {"delta_e": 0.23}], ids=["trim", "elevator-step"])
def test_the_plant_alone_equals_its_fmi2_variant_over_10_s(fmi3_fmus, project_fmus, inputs):
    diffs = compare(project_fmus["plant"], fmi3_fmus["plant"], inputs=inputs, stop=10.0,
                    step=0.01)
    assert max(diffs.values()) <= 1e-9, {k: v for k, v in diffs.items() if v > 1e-9}
    if inputs:  # the run moves: the comparison is not of constants
        record = run_single(fmi3_fmus["plant"], inputs=inputs, stop=10.0, step=0.01)
        assert abs(record["V"][-1] - record["V"][0]) > 100.0


# Each spec's slave of one FMI version, initialised and stepped three times in a
# process of its own: the Real values it then reads, as repr. BLOCK: the other
# version's library, made unimportable.
STEPPED = textwrap.dedent("""
    import json, sys
    sys.modules[{block!r}] = None
    from fmus.framework.{module} import {make} as make
    from hypersonic.components.controller import Controller
    from hypersonic.components.guidance import Guidance
    from hypersonic.components.plant import Plant

    out = {{}}
    for spec in (Plant, Controller, Guidance):
        slave = make(spec)(instance_name="bare")
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        for k in range(3):
            result = slave.do_step(0.02 * k, 0.02)
            assert result is True or result.status == 0, result
        vrs = [vr for vr, p in enumerate(spec.PORTS) if p.type == "Real"]
        out[spec.__name__] = [repr(v) for v in getattr(slave, {get!r})(vrs)]
    assert not any(m.split(".")[0] == {block!r} for m, v in sys.modules.items()
                   if v is not None), "{block} imported"
    print(json.dumps(out))
""")


def stepped(**names) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    done = subprocess.run([sys.executable, "-c", STEPPED.format(**names)], capture_output=True,
                          text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_fmi3_slave_needs_no_pythonfmu_and_steps_as_the_fmi2_one(tmp_path):
    """fmus.framework.slave3 imports and steps with pythonfmu (the FMI 2.0 library)
    blocked, the FMI 2.0 PortSlave with pythonfmu3 blocked; their Real values
    after three steps are equal, bit for bit."""
    from fmus.framework.build import bundled_modules
    from fmus.framework.build3 import fmi3_script

    fmi3 = stepped(block="pythonfmu", module="slave3", make="spec_slave3", get="get_float64")
    fmi2 = stepped(block="pythonfmu3", module="slave", make="spec_slave", get="get_real")
    assert fmi3 == fmi2 and set(fmi3) == {"Plant", "Controller", "Guidance"}
    # and the FMU bundles neither the FMI 2.0 adapter nor anything importing it
    script, _ = fmi3_script(ROOT / "fmus" / "plant" / "plant.py", tmp_path)
    modules = bundled_modules(script)
    assert "fmus.framework.slave3" in modules and "fmus.framework.slave" not in modules


def test_errors_are_statuses_and_the_host_survives_them(fmi3_fmus, tmp_path):
    # pythonfmu3 0.3.4 drops references on every Python exception (the third one
    # segfaults without compensation): run in a child so that a crash fails here
    script = tmp_path / "errors.py"
    script.write_text(textwrap.dedent(f"""
        import gc, math
        from fmpy import extract, read_model_description
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi3 import FMU3Slave
        path = {str(fmi3_fmus["plant"])!r}
        md = read_model_description(path)
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        seen = []
        def log(env, status, category, message):
            seen.append((status, message.decode()))
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(path),
                        modelIdentifier="Plant", instanceName="p")
        fmu.instantiate(logMessage=log)
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        statuses = []
        for k in range(4):
            fmu.setFloat64([vr["Phi"]], [math.nan])
            try:
                fmu.doStep(0.0, 0.01)
            except FMICallException as e:
                statuses.append(e.status)
            try:
                fmu.getFloat64([9999])
            except FMICallException as e:
                statuses.append(e.status)
        print("statuses", statuses)
        print("message", seen[0][1])
        fmu.setFloat64([vr["Phi"]], [0.0969])
        fmu.doStep(0.0, 0.01)
        fmu.terminate(); fmu.freeInstance(); gc.collect()
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(path),
                        modelIdentifier="Plant", instanceName="q")
        fmu.instantiate(logMessage=log)
        fmu.enterInitializationMode(startTime=5.0)
        fmu.exitInitializationMode()
        try:
            fmu.doStep(5.0, 0.01)
        except FMICallException as e:
            print("start", e.status, seen[-1][1])
        fmu.terminate(); fmu.freeInstance(); gc.collect()
        print("survived")
    """))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "statuses [3, 4, 3, 4, 3, 4, 3, 4]" in run.stdout       # error, fatal (bad vr)
    assert "message input Phi = nan is not finite" in run.stdout
    assert "start 3 the first doStep starts at t = 5.0" in run.stdout
    assert run.stdout.rstrip().endswith("survived")


def test_fmu_state_round_trips_and_refuses_garbage(fmi3_fmus):
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    path = str(fmi3_fmus["plant"])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Plant",
                    instanceName="state")
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr["delta_e"]], [0.23])
    fmu.exitInitializationMode()
    try:
        fmu.doStep(0.0, 0.01)
        state = fmu.getFMUState()
        data = fmu.serializeFMUState(state)
        assert data[:8] == b"HGFMUST\0"                 # ours: data only (fmus.framework.state)
        fmu.doStep(0.01, 0.01)
        after = fmu.getFloat64([vr["V"], vr["eta1"]])
        fmu.setFMUState(fmu.deserializeFMUState(data))
        fmu.doStep(0.01, 0.01)
        assert fmu.getFloat64([vr["V"], vr["eta1"]]) == after
        with pytest.raises(FMICallException):
            fmu.setFMUState(fmu.deserializeFMUState(b"\x80\x04pickle" * 8))
        assert math.isfinite(fmu.getFloat64([vr["V"]])[0])
        fmu.freeFMUState(state)
        # a new instance resumes from the state (a checkpoint): its first doStep
        # starts at 0.01, not at the start time, and is accepted
        other = FMU3Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Plant",
                          instanceName="resumed")
        other.instantiate()
        try:
            other.enterInitializationMode(startTime=0.0)
            other.exitInitializationMode()
            other.setFMUState(other.deserializeFMUState(data))
            other.doStep(0.01, 0.01)
            assert other.getFloat64([vr["V"], vr["eta1"]]) == after
        finally:
            other.terminate()
            other.freeInstance()
    finally:
        fmu.terminate()
        fmu.freeInstance()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the exit guard is Linux-only")
def test_instantiating_an_fmi3_fmu_guards_its_library(fmi3_fmus, tmp_path):
    run = subprocess.run([sys.executable, "-c", FMI3_EXIT_HOST, str(ROOT), "guard",
                          str(fmi3_fmus["plant"]), str(fmi3_fmus["controller"])],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["guarded", "2", "done"]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None or not sys.platform.startswith("linux"),
                    reason="needs valgrind on Linux")
@pytest.mark.parametrize("mode", ["guard", "unguarded"])
def test_fmi3_exit_has_no_use_after_free_under_valgrind(fmi3_fmus, tmp_path, mode):
    """pythonfmu3 0.3.4 has pythonfmu 0.7.0's exit bug (an invalid read in
    finalizePythonInterpreter from _dl_fini: seen here when unguarded);
    exit_guard3 removes it."""
    log = tmp_path / "valgrind.log"
    run = subprocess.run(
        ["valgrind", "--undef-value-errors=no", f"--log-file={log}", sys.executable, "-c",
         FMI3_EXIT_HOST, str(ROOT), mode, str(fmi3_fmus["plant"]), str(fmi3_fmus["controller"])],
        cwd=tmp_path, capture_output=True, text=True, timeout=1200,
        env={**os.environ, "PYTHONMALLOC": "malloc"})
    assert run.returncode == 0, run.stderr[-2000:]
    text = log.read_text()
    records = [r for r in re.split(r"==\d+== \n", text)
               if re.search(r"== (Invalid|Mismatched)", r)
               and re.search(r"finalizePythonInterpreter|PySlaveInstance|pythonfmu::", r)]
    if mode == "guard":
        assert records == [], records[0][:3000]
    else:
        assert any("finalizePythonInterpreter" in r for r in records)


# ----- the master (orchestrator) runs FMI 3.0 FMUs ---------------------------------------
@pytest.fixture(scope="module")
def fmi3_system(fmi3_fmus, tmp_path_factory):
    """system.ssp of the FMI 3.0 variants, as `python build_fmus.py` writes build/fmi3/system.ssp."""
    from studies import build as build_fmus

    return build_fmus.write_system_file(tmp_path_factory.mktemp("fmi3_system"), fmi3_fmus)


def test_the_fmi3_system_is_the_fmi2_system_with_fmi3_fmus(fmi3_system, built_system):
    """Written from the FMI 3.0 descriptions, the SSD (components, connectors with
    their units, connections) and the parameter sets equal the FMI 2.0 system's."""
    from fmpy.ssp.ssd import read_ssd

    assert read_ssd(str(fmi3_system), validate=True).system.name == "system"
    with zipfile.ZipFile(fmi3_system) as z3, zipfile.ZipFile(built_system) as z2:
        assert sorted(z3.namelist()) == sorted(z2.namelist())
        for member in z2.namelist():
            if not member.endswith(".fmu"):
                assert z3.read(member) == z2.read(member), member
        for name in ("plant", "controller", "guidance"):
            md = ET.fromstring(zipfile.ZipFile(z3.open(f"resources/{name}.fmu"))
                               .read("modelDescription.xml"))
            assert md.get("fmiVersion") == "3.0"


def test_the_build_step_builds_the_fmi3_variants_into_fmi3(tmp_path, capsys):
    from studies import build as build_fmus

    assert build_fmus.build(tmp_path / "both", only=["plant"]) == 0
    assert read_model_description(str(tmp_path / "both" / "fmi3" / "plant.fmu")).fmiVersion == "3.0"
    assert read_model_description(str(tmp_path / "both" / "plant.fmu")).fmiVersion == "2.0"
    assert build_fmus.build(tmp_path / "fmi2", only=["plant"], fmi3=False) == 0
    assert not (tmp_path / "fmi2" / "fmi3").exists()
    assert "built both/fmi3/plant.fmu" in capsys.readouterr().out.replace(str(tmp_path) + "/", "")


def largest_differences(a, b) -> dict[str, float]:
    import numpy as np

    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    return {c: float(np.max(np.abs(a[c].to_numpy(float) - b[c].to_numpy(float))))
            for c in a.columns}


def test_the_master_runs_the_fmi3_system_as_the_fmi2_one(fmi3_system, built_system, tmp_path):
    """The acceptance command, `run SYSTEM --parameter-set guided --stop 10`, on the
    FMI 3.0 and the FMI 2.0 system: V (and every column) equal to 1e-9."""
    import pandas as pd

    from orchestrator.cli import main

    runs = {}
    for tag, ssp in (("fmi2", built_system), ("fmi3", fmi3_system)):
        assert main(["run", str(ssp), "--parameter-set", "guided", "--stop", "10",
                     "--out", str(tmp_path / tag), "--quiet"]) == 0
        runs[tag] = pd.read_parquet(tmp_path / tag / "results.parquet")
    fmi2, fmi3 = runs["fmi2"], runs["fmi3"]
    assert len(fmi3) == 501 and abs(fmi3["plant.V"].iloc[-1] - fmi3["plant.V"].iloc[0]) > 10.0
    diffs = largest_differences(fmi2, fmi3)
    assert diffs["plant.V"] <= 1e-9
    assert max(diffs.values()) <= 1e-9, {k: v for k, v in diffs.items() if v > 1e-9}
    run = (tmp_path / "fmi3" / "run.json").read_text()
    assert run.count('"fmi_version": "3.0"') == 3


def test_a_mixed_system_runs_with_one_fmi3_fmu(fmi3_fmus, built_system):
    """guidance (Boolean outputs among them) swapped for its FMI 3.0 variant in the
    FMI 2.0 system (`--fmu guidance=...`): the same results."""
    import orchestrator

    fmi2 = orchestrator.simulate(built_system, stop=4.0, parameter_set="guided")
    mixed = orchestrator.simulate(built_system, stop=4.0, parameter_set="guided",
                                  fmus={"guidance": fmi3_fmus["guidance"]})
    assert max(largest_differences(fmi2, mixed).values()) <= 1e-9
    assert mixed["guidance.barrier_inside"].dtype == fmi2["guidance.barrier_inside"].dtype


def test_an_fmi3_checkpoint_resumes_the_run(fmi3_system, tmp_path):
    import orchestrator

    whole = orchestrator.simulate(fmi3_system, stop=4.0, parameter_set="guided",
                                  checkpoint_at=2.0, checkpoint_dir=tmp_path)
    checkpoint, = tmp_path.glob("*.ckpt")
    rest = orchestrator.simulate(fmi3_system, stop=4.0, parameter_set="guided",
                                 resume_from=checkpoint)
    tail = whole[whole["time"] >= rest["time"].iloc[0] - 1e-12].reset_index(drop=True)
    assert rest["time"].iloc[0] == pytest.approx(2.0) and len(rest) == len(tail)
    assert max(largest_differences(tail, rest).values()) == 0.0


def test_an_fmi3_refusal_is_one_error_naming_the_fmi3_function_and_input(fmi3_fmus, tmp_path):
    import orchestrator
    from orchestrator.errors import FMUCallError
    from orchestrator.system_file import write_system

    alone = write_system(tmp_path, {"plant": fmi3_fmus["plant"]})  # inputs unconnected
    with pytest.raises(FMUCallError, match=r"fmi3ExitInitializationMode failed \(fatal\): "
                                           r".*input Phi = nan is not finite") as e:
        orchestrator.simulate(alone, stop=0.1, step=0.02, set={"plant.Phi": float("nan")})
    assert e.value.variable == "Phi" and "\n" not in str(e.value)


# ----- third-party hosts ------------------------------------------------------------------
def test_ecos_runs_the_fmi3_system_as_the_fmi2_one(fmi3_system, built_system, tmp_path):
    """ecos (ecospy) loads FMI 3.0 FMUs ("Loading FMI version 3..."): the guided
    system's CSV equals the FMI 2.0 system's (to ecos's 6 printed decimals)."""
    from orchestrator.hosts.ecos import ecos_executable, read_ecos_csv, run_ecos

    if ecos_executable() is None:
        pytest.skip("ecos not available: needs ecospy (pip) and libtbb12 (apt)")
    runs = {}
    for tag, ssp in (("fmi2", built_system), ("fmi3", fmi3_system)):
        (tmp_path / tag).mkdir()
        runs[tag] = read_ecos_csv(run_ecos(ssp, 0.02, 10.0, tmp_path / tag,
                                           extra_args=("--parameterSet", "guided")))
    fmi2, fmi3 = runs["fmi2"], runs["fmi3"]
    assert len(fmi2["plant.V"]) == len(fmi3["plant.V"]) == 501   # t = 0 .. 10 s
    assert abs(fmi2["plant.V"][-1] - fmi2["plant.V"][0]) > 10.0   # the guided climb moves
    for key in fmi2:   # NaN outputs (the deflection guidance's, off) must be NaN in both
        if key != "time":
            assert np.array_equal(fmi3[key], fmi2[key], equal_nan=True), key
    assert set(fmi3) - set(fmi2) == {"plant.time", "controller.time", "guidance.time"}


def test_libcosim_refuses_an_fmi3_system_in_one_line(fmi3_system, tmp_path):
    """libcosimpy 0.0.6 cannot load FMI 3.0 (and segfaults after saying so): the
    host runner refuses the system before libcosim sees it."""
    out = tmp_path / "results.csv"
    run = subprocess.run([sys.executable, "-m", "orchestrator.hosts", "libcosim",
                          str(fmi3_system), "--stop", "1", "--step", "0.02", "--parameter-set",
                          "guided", "--out", str(out)], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 1 and not out.exists()
    assert run.stderr.strip() == ("error: libcosim cannot load FMI 3.0 FMUs (plant, "
                                  "controller, guidance in system.ssp); run this system in "
                                  "ecos or our master")
