"""Third-party FMI hosts running an SSP file, with their results as one table.

    python -m orchestrator.hosts HOST SYSTEM.ssp --stop 300 --step 0.02
        [--parameter-set guided] --out results.csv [--record plant.V ...]

HOST is one of:

- ecos: the C++ engine of PyPI `ecospy` (Jacobi, reads SSP 1.0 and its
  parameter sets; needs Debian's libtbb12). Records every variable. Runs
  FMI 2.0 and FMI 3.0 FMUs (build/fmi3/system.ssp).
- libcosim: DNV's Open Simulation Platform engine (PyPI `libcosimpy`, C++ on
  FMI Library), in this process. Jacobi; it reads the SSP's parameter sets
  but picks one itself (the first one listed), so --parameter-set must name
  the first. Records --record (default: every output of every component).
- fmpy-ssp: `fmpy.ssp.simulate_ssp` (Jacobi-like: every component steps with
  the connector values of the previous step, all connectors start at 0.0).
  It applies a ParameterSet object whose names are "instance.variable";
  fmpy_parameter_set() builds it from the SSD's set with the Booleans as 1.0 /
  0.0: fmpy.ssp's set_value turns any value that is not the number 0.0, the
  SSV texts "true" and "false" alike, into True. (The sets the build step
  writes need no "false", orchestrator.ssp; a set given by hand may.) Records
  every connector.
- container: one container FMU of all components made by
  fmu-manipulation-toolbox (its runtime steps the embedded FMUs from the
  values of the previous step and initialises them with inputs at 0), the
  parameter set as the container's start values, run by fmpy.simulate_fmu.
  Records --record (default: every output), exposed as instance_variable.

Every table has a "time" column and "instance.variable" columns. Each run is
meant to be a process of its own (`python -m orchestrator.hosts`): a host that
aborts cannot take the caller with it, and the pythonfmu FMUs it loads share
no interpreter state with the caller's.
"""
from __future__ import annotations

import argparse
import io
import json
import math
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pandas as pd
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet

from .ecos import ecos_environment, ecos_executable, read_ecos_csv
from ..ssp import read_ssp


class HostError(RuntimeError):
    """A third-party host failed; the message is its own last words."""


def steps(stop: float, step: float) -> int:
    n = round(stop / step)
    if not math.isclose(n * step, stop, rel_tol=1e-9):
        raise HostError(f"stop {stop} is not a multiple of the step {step}")
    return n


# ----- ecos ------------------------------------------------------------------------
def run_ecos(ssp: Path, stop: float, step: float, parameter_set: str | None,
             record=None) -> pd.DataFrame:
    exe = ecos_executable()
    if exe is None:
        raise HostError("ecos is not available (pip install ecospy; apt-get install libtbb12)")
    with tempfile.TemporaryDirectory() as work:
        # ecos adds the step to t and stops before passing stopTime: half a step of slack
        command = [str(exe), "simulate", "--path", str(Path(ssp).resolve()), "--stepSize",
                   repr(step), "--stopTime", repr(stop + 0.5 * step), "--logLevel", "warn"]
        if parameter_set:
            command += ["--parameterSet", parameter_set]
        with ecos_environment() as env:
            done = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            raise HostError(f"ecos exited with {done.returncode}: "
                            f"{(done.stderr or done.stdout).strip()[-400:]}")
        columns = read_ecos_csv(Path(work) / f"{Path(ssp).stem}.csv")
    frame = pd.DataFrame({k: np.asarray(v) for k, v in columns.items()})
    frame = frame[frame["time"] > 0.5 * step].reset_index(drop=True)   # rows after each step
    return frame if not record else frame[["time", *record]]


# ----- libcosim --------------------------------------------------------------------
def run_libcosim(ssp: Path, stop: float, step: float, parameter_set: str | None,
                 record=None) -> pd.DataFrame:
    # libcosimpy here, not at the top: an optional package (the test extra), so
    # that this module and its other hosts work without it
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    system = read_ssp(ssp)
    fmi3 = [name for name, c in system.components.items()
            if fmi_version(system.read_member(c.source)) == "3.0"]
    if fmi3:
        raise HostError(f"libcosim cannot load FMI 3.0 FMUs ({', '.join(fmi3)} in {ssp.name}); "
                        "run this system in ecos or our master")
    log_output_level(CosimLogLevel.ERROR)
    first = next(iter(system.parameter_sets), None)
    if parameter_set and parameter_set != first:
        raise HostError(f"libcosim applies the first parameter set ({first!r}); "
                        f"{parameter_set!r} needs an SSP that lists it first")
    # times are integers in nanoseconds: a float step fails ("baseStepSize.count() > 0")
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=round(step * 1e9))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
    wanted = _libcosim_variables(execution, slaves, record)
    by_slave: dict[int, list] = {}
    for name, (index, ref) in wanted.items():
        by_slave.setdefault(index, []).append((name, ref))
    n = steps(stop, step)
    data = np.empty((n, len(wanted)))
    order = [name for index in by_slave for name, _ in by_slave[index]]
    for k in range(n):
        if not execution.step():
            raise HostError(f"libcosim failed at t = {k * step:.6g} s")
        row = []
        for index, pairs in by_slave.items():
            row += observer.last_real_values(index, [ref for _, ref in pairs])
        data[k] = row
    frame = pd.DataFrame(data, columns=order)
    frame.insert(0, "time", np.arange(1, n + 1) * step)
    return frame


def fmi_version(fmu: bytes) -> str | None:
    """The fmiVersion of an FMU archive's modelDescription.xml (None if unreadable)."""
    try:
        with zipfile.ZipFile(io.BytesIO(fmu)) as archive:
            return ET.fromstring(archive.read("modelDescription.xml")).get("fmiVersion")
    except (zipfile.BadZipFile, KeyError, ET.ParseError):
        return None


def _libcosim_variables(execution, slaves: dict[str, int], record) -> dict[str, tuple]:
    # optional, see run_libcosim
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    found = {}
    for name, index in slaves.items():
        for v in execution.slave_variables(index):
            key = f"{name}.{v.name.decode()}"
            is_output = v.causality == CosimVariableCausality.OUTPUT.value
            if v.type == CosimVariableType.REAL.value and (record or is_output):
                found[key] = (index, v.reference)
    if not record:
        return found
    missing = [r for r in record if r not in found]
    if missing:
        raise HostError(f"libcosim: no Real variable {', '.join(missing)}")
    return {r: found[r] for r in record}


# ----- fmpy.ssp --------------------------------------------------------------------
def fmpy_parameter_set(ssp: Path, name: str | None):
    """The SSD's parameter set `name` as the ParameterSet fmpy.ssp.simulate_ssp takes
    (names "instance.variable"; Booleans as 1.0 / 0.0, see the module docstring)."""
    if not name:
        return None
    system = read_ssp(ssp)
    if name not in system.parameter_sets:
        raise HostError(f"no parameter set {name!r} in {ssp}")
    result = ParameterSet(name=name)
    result.parameters = []
    for key, value in system.parameter_sets[name].items():
        kind = "Boolean" if isinstance(value, bool) else "Real"
        result.parameters.append(Parameter(name=key, type=kind, value=float(value)))
    return result


def run_fmpy_ssp(ssp: Path, stop: float, step: float, parameter_set: str | None,
                 record=None) -> pd.DataFrame:
    result = simulate_ssp(str(ssp), stop_time=stop, step_size=step,
                          parameter_set=fmpy_parameter_set(ssp, parameter_set))
    frame = pd.DataFrame({name: result[name] for name in result.dtype.names})
    # simulate_ssp labels the row of the values after the step t_k -> t_k+1 with t_k,
    # a time it accumulates by repeated addition: relabelled t_k+1 on the exact grid
    frame["time"] = np.arange(1, len(frame) + 1) * step
    return frame if not record else frame[["time", *record]]


# ----- container -------------------------------------------------------------------
def container_description(ssp: Path, step: float, parameter_set: str | None,
                          record) -> dict:
    """fmu-manipulation-toolbox's JSON for one container of the SSP's components:
    the SSD's connections as links, the parameter set as start values, `record`
    ("instance.variable") as outputs named instance_variable."""
    system = read_ssp(ssp)
    values = system.parameter_sets.get(parameter_set, {}) if parameter_set else {}
    return {
        "name": "container.fmu", "step_size": step,
        "auto_link": False, "auto_input": False, "auto_output": False,
        "fmu": [f"{name}.fmu" for name in system.components],
        "link": [[f"{c.start_element}.fmu", c.start_connector, f"{c.end_element}.fmu",
                  c.end_connector] for c in system.connections],
        "output": [[f"{r.split('.', 1)[0]}.fmu", r.split(".", 1)[1], r.replace(".", "_", 1)]
                   for r in record],
        "start": [[f"{k.split('.', 1)[0]}.fmu", k.split(".", 1)[1], _text(v)]
                  for k, v in values.items()],
    }


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def run_container(ssp: Path, stop: float, step: float, parameter_set: str | None,
                  record=None) -> pd.DataFrame:
    # an optional package (the test extra), as libcosimpy in run_libcosim
    from fmu_manipulation_toolbox.assembly import Assembly
    system = read_ssp(ssp)
    record = list(record or _all_outputs(ssp))
    with tempfile.TemporaryDirectory() as work:
        folder = Path(work)
        for name in system.components:
            (folder / f"{name}.fmu").write_bytes(system.read_member(system.components[name].source))
        description = folder / "container.json"
        description.write_text(json.dumps(container_description(ssp, step, parameter_set, record)))
        Assembly(description.name, default_step_size=step, fmu_directory=folder).make_fmu()
        result = fmpy.simulate_fmu(str(folder / "container.fmu"), start_time=0.0, stop_time=stop,
                                   step_size=step, output_interval=step,
                                   output=[r.replace(".", "_", 1) for r in record],
                                   logger=lambda *args: None)
    frame = pd.DataFrame({"time": result["time"]})
    for r in record:
        frame[r] = result[r.replace(".", "_", 1)]
    return frame.iloc[1:].reset_index(drop=True)   # rows after each step, as the others


def _all_outputs(ssp: Path) -> list[str]:
    system = read_ssp(ssp)
    return [f"{c}.{k.name}" for c, comp in system.components.items()
            for k in comp.connectors if k.kind == "output" and k.type == "Real"]


# A host is one entry here: run(), the command line and HOSTS follow.
RUNNERS = {"ecos": run_ecos, "libcosim": run_libcosim, "fmpy-ssp": run_fmpy_ssp,
           "container": run_container}
HOSTS = tuple(RUNNERS)


def run(host: str, ssp, stop: float, step: float, parameter_set: str | None = None,
        record=None) -> pd.DataFrame:
    """Run `ssp` in `host` in this process; rows at t_1 .. t_n."""
    if host not in RUNNERS:
        raise HostError(f"unknown host {host!r}; known: {', '.join(HOSTS)}")
    return RUNNERS[host](Path(ssp), stop, step, parameter_set, record)


def run_isolated(host: str, ssp, stop: float, step: float, parameter_set: str | None = None,
                 record=None, timeout: float = 1200) -> pd.DataFrame:
    """run() in a process of its own (see the module docstring)."""
    with tempfile.TemporaryDirectory() as work:
        out = Path(work) / "results.csv"
        command = [sys.executable, "-m", "orchestrator.hosts", host, str(ssp), "--stop",
                   repr(stop), "--step", repr(step), "--out", str(out)]
        if parameter_set:
            command += ["--parameter-set", parameter_set]
        if record:
            command += ["--record", *record]
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
        if done.returncode != 0:
            raise HostError(f"{host} exited with {done.returncode}: "
                            f"{(done.stderr or done.stdout).strip()[-600:]}")
        return pd.read_csv(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m orchestrator.hosts",
                                     description="Run an SSP file in a third-party FMI host.")
    parser.add_argument("host", choices=HOSTS, help="the host (see the module docstring)")
    parser.add_argument("ssp", type=Path, help="the SSP file")
    parser.add_argument("--stop", type=float, required=True, help="stop time [s]")
    parameter = parser.add_argument
    parameter("--step", type=float, required=True, help="communication step [s]")
    parameter("--parameter-set", help="the SSP parameter set to apply")
    parameter("--record", nargs="+", metavar="INSTANCE.VARIABLE",
              help="variables to record (default: the host's own choice, see the doc)")
    parameter("--out", type=Path, required=True, help="CSV file for the results")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.stop) and math.isfinite(args.step) and 0 < args.step <= args.stop):
        parser.error("--step and --stop must be finite with 0 < step <= stop")
    if not args.ssp.is_file():
        parser.error(f"no SSP file {args.ssp}")
    try:
        frame = run(args.host, args.ssp, args.stop, args.step, args.parameter_set, args.record)
    except HostError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    partial = args.out.with_name(args.out.name + ".partial")
    frame.to_csv(partial, index=False, float_format="%.17g")
    partial.replace(args.out)
    return 0
