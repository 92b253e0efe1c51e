"""pythonfmu 0.7.0's use after free at process exit (issue 11's heap corruption).

The mechanism and the guard: fmus/framework/exit_guard.py. The loop over the
known reproductions: scripts/stress_heap.py (the slow test at the end).
"""
from __future__ import annotations

import gc
import math
import os
import re
import shutil
import subprocess
import sys
import weakref
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from fmi_run import FMI2_EXIT_HOST  # noqa: I001 (tests/ is on sys.path)
from fmus.framework import exit_guard

ROOT = Path(__file__).resolve().parents[1]
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="pythonfmu's exit bug and the guard are Linux-only")


def load(fmu: Path, folder: Path, name: str = "inst") -> FMU2Slave:
    md = read_model_description(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, unzipdir=folder),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    return slave


def library_of(folder: Path) -> str:
    (so,) = (Path(folder) / "binaries" / "linux64").glob("*.so")
    return str(so.resolve())


@linux_only
def test_instantiation_guards_and_pins_the_library(toy_gain_fmu, tmp_path):
    """After fmi2Instantiate the FMU's library is guarded, and still loaded after the
    host's dlclose (fmpy's freeInstance), so the exit handler stays valid."""
    slave = load(toy_gain_fmu, tmp_path / "gain")
    slave.terminate()
    slave.freeInstance()  # fmi2FreeInstance + dlclose
    path = library_of(tmp_path / "gain")
    assert path in exit_guard.GUARDED
    lib, _ = exit_guard._libdl()
    handle = lib.dlopen(os.fsencode(path), os.RTLD_LAZY | os.RTLD_NOLOAD)
    assert handle, "the guarded library was unloaded: its exit handler would dangle"
    lib.dlclose(handle)
    assert exit_guard.install() == []  # once per library


def test_build_time_instance_does_nothing(toy_gain_fmu):
    """The builder's instance (no logger: not fmi2Instantiate) must not touch the process."""
    before = list(exit_guard.GUARDED)
    from pythonfmu.builder import get_model_class  # noqa: F401  (the builder's own path)
    sys.path.insert(0, str(ROOT / "tests" / "fmus"))
    try:
        import toy_gain
        toy_gain.ToyGain(instance_name="dummyInstance", resources=str(ROOT))
    finally:
        sys.path.remove(str(ROOT / "tests" / "fmus"))
    assert exit_guard.GUARDED == before


def test_exception_compensation_is_exact(toy_integrator_fmu, tmp_path):
    """pythonfmu 0.7.0 drops one reference to the slave, its class and its log list per
    exception (handle_py_exception) and drops them again at fmi2FreeInstance; slave.py
    gives one back per exception. Exact: the counts are unchanged by an error, and the
    slave is freed (not leaked) by fmi2FreeInstance."""
    md = read_model_description(toy_integrator_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = load(toy_integrator_fmu, tmp_path / "integ", name="refcounted")
    gc.collect()
    (py_slave,) = [o for o in gc.get_objects()
                   if type(o).__name__ == "ToyIntegrator" and getattr(o, "instance_name", None)
                   == "refcounted"]
    objects = (py_slave, type(py_slave), py_slave.log_queue)
    before = [sys.getrefcount(o) for o in objects]
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["x0"]], [1e9])  # outside [-100, 100]: exitInitializationMode raises
    with pytest.raises(FMICallException):
        slave.exitInitializationMode()
    slave.setReal([vr["x0"]], [0.0])
    slave.exitInitializationMode()
    slave.setReal([vr["u"]], [math.nan])
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 0.1)
    gc.collect()
    after = [sys.getrefcount(o) for o in objects]
    assert after == before
    alive = weakref.ref(py_slave)
    del py_slave, objects
    slave.terminate()
    slave.freeInstance()
    gc.collect()
    assert alive() is None


def pythonfmu_errors(log: str) -> list[str]:
    """valgrind error records that happen in a pythonfmu library (the exit bug's read:
    'Invalid read of size 4 at finalizePythonInterpreter ... free'd')."""
    records = re.split(r"==\d+== \n", log)
    return [r for r in records
            if re.search(r"== (Invalid|Mismatched|Source and destination)", r)
            and re.search(r"finalizePythonInterpreter|PySlaveInstance|pythonfmu::", r)]


@linux_only
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_exit_has_no_use_after_free_under_valgrind(toy_gain_fmu, toy_source_fmu, tmp_path):
    """Two pythonfmu FMUs loaded, freed and unloaded by fmpy, then exit: unguided,
    the first library (NODELETE, it defines the C++ unique symbols the second binds)
    runs finalizePythonInterpreter from _dl_fini on the freed shared_ptr block --
    every time, whatever the heap layout (whether glibc then aborts is what varies)."""
    log = tmp_path / "valgrind.log"
    result = subprocess.run(
        ["valgrind", "--undef-value-errors=no", f"--log-file={log}",
         sys.executable, "-c", FMI2_EXIT_HOST, str(ROOT), "guard", str(toy_gain_fmu),
         str(toy_source_fmu)],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONMALLOC": "malloc"})
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() == ["guarded", "2", "done"]
    errors = pythonfmu_errors(log.read_text())
    assert errors == [], errors[0][:3000]


@pytest.mark.slow
def test_stress_heap_reproductions_do_not_abort():
    """The known reproductions in a loop (scripts/stress_heap.py, fewer runs)."""
    result = subprocess.run([sys.executable, str(ROOT / "scripts" / "stress_heap.py"),
                             "--repeat", "10", "--ecos-repeat", "10"],
                            cwd=ROOT, capture_output=True, text=True, timeout=3600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert "ok: no run aborted" in result.stdout
