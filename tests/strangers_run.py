"""Run an SSP in a third-party host as a stranger would, with the host's own API
and nothing of ours (tests/test_hosts_without_us.py runs this in a process of
its own for each run: a host that aborts cannot take pytest with it, and the
pythonfmu FMUs it loads share no interpreter with the tests).

    python tests/strangers_run.py HOST SYSTEM.ssp STOP OUT.npz [--parameter-set NAME]

HOST: fmpy-ssp (fmpy.ssp.simulate_ssp at the step 0.02 s, the named set built
from fmpy's own read_ssd as fmpy reads it, or no set), libcosim
(CosimExecution.from_ssp_file(path) with no step: the step is the SSD's), or
container (`fmucontainer -container SYSTEM.ssp:0.02`, then fmpy.simulate_fmu),
or ecos (the documented command line, see run_ecos).
OUT.npz holds "time" (the end of each step) and one array per recorded
variable, named "instance.variable"; "libcosim_step_ns" is libcosim's own
step for that host.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

STEP = 0.02   # the step the SSD's DefaultExperiment gives (its annotations)
RECORD = ("plant.V", "plant.h", "plant.gamma", "plant.theta", "plant.Phi_ch",
          "plant.Phi_applied", "controller.Phi_cmd", "controller.Phi")


def fmpy_parameter_set(ssp: str, name: str):
    """The set `name` of every component as one ParameterSet with names
    "instance.variable" (what simulate_ssp applies), the values as fmpy's reader
    gives them (the SSV text)."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    combined = ParameterSet(name=name)
    combined.parameters = []
    for component in read_ssd(ssp).system.elements:
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                if values.name == name:
                    combined.parameters += [
                        Parameter(name=f"{component.name}.{p.name}", type=p.type, value=p.value)
                        for p in values.parameters]
    if not combined.parameters:
        raise SystemExit(f"no parameter set {name!r} in {ssp}")
    return combined


def run_fmpy_ssp(ssp: str, stop: float, parameter_set: str | None) -> dict:
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(ssp, stop_time=stop, step_size=STEP,
                          parameter_set=fmpy_parameter_set(ssp, parameter_set)
                          if parameter_set else None)
    # row k holds the values after the step from result["time"][k], a time that
    # simulate_ssp accumulates by addition: it steps while that sum is below the
    # stop time, so one step too many where the sum falls short of it
    n = round(stop / STEP)
    out = {"time": np.arange(1, n + 1) * STEP}
    out.update({name: np.asarray(result[name], dtype=float)[:n] for name in RECORD})
    return out


def run_libcosim(ssp: str, stop: float) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(ssp)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {}
    for name in RECORD:
        instance, variable = name.split(".")
        if instance not in slaves:
            continue
        index = slaves[instance]
        for v in execution.slave_variables(index):
            if v.name.decode() == variable:
                refs[name] = (index, v.reference)
    execution.step()
    step_ns = execution.status().current_time   # the step libcosim took from the SSD
    n = round(stop * 1e9 / step_ns)
    rows = []
    for k in range(n):
        if k:
            if not execution.step():
                raise SystemExit(f"libcosim failed at t = {k * step_ns * 1e-9:.6g} s")
        rows.append([observer.last_real_values(i, [r])[0] for i, r in refs.values()])
    data = np.asarray(rows)
    out = {"time": np.arange(1, n + 1) * step_ns * 1e-9, "libcosim_step_ns": np.asarray(step_ns)}
    out.update({name: data[:, j] for j, name in enumerate(refs)})
    return out


def run_container(ssp: str, stop: float) -> dict:
    import fmpy

    with tempfile.TemporaryDirectory() as work:
        shutil.copy(ssp, Path(work) / "system.ssp")
        exe = shutil.which("fmucontainer") or str(Path(sys.executable).with_name("fmucontainer"))
        done = subprocess.run([exe, "-container", f"system.ssp:{STEP}"], cwd=work,
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"fmucontainer exited with {done.returncode}: {done.stderr[-400:]}")
        container = Path(work) / "system.fmu"
        names = {v.name for v in fmpy.read_model_description(str(container)).modelVariables}
        record = [r for r in RECORD if r in names]
        result = fmpy.simulate_fmu(str(container), stop_time=stop, output_interval=STEP,
                                   output=record)
    out = {"time": np.asarray(result["time"])[1:]}
    out.update({name: np.asarray(result[name], dtype=float)[1:] for name in record})
    return out


def run_ecos(ssp: str, stop: float) -> dict:
    """The command docs/hosts.md gives, `ECOS simulate --path system.ssp --stepSize
    0.02 --stopTime 300.01` for stop 300, run in a folder of its own; ECOS and its
    environment (the `export` lines of `python -m orchestrator doctor`) from the
    environment variables ECOS and ECOS_ENV_* the caller sets."""
    import csv
    import os

    env = {**os.environ, **{k[len("ECOS_ENV_"):]: v for k, v in os.environ.items()
                            if k.startswith("ECOS_ENV_")}}
    with tempfile.TemporaryDirectory() as work:
        shutil.copy(ssp, Path(work) / "system.ssp")
        done = subprocess.run([os.environ["ECOS"], "simulate", "--path", "system.ssp",
                               "--stepSize", repr(STEP), "--stopTime", f"{stop + 0.01:g}"],
                              cwd=work, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"ecos exited with {done.returncode}: {done.stderr[-400:]}")
        with open(Path(work) / "system.csv", newline="") as f:
            rows = list(csv.reader(f, skipinitialspace=True))
    header = [h.split("[")[0].replace("::", ".") for h in rows[0]]
    data = np.asarray(rows[2:], dtype=float)   # rows after each step (the first: t = 0)
    out = {"time": data[:, header.index("time")]}
    out.update({name: data[:, header.index(name)] for name in RECORD if name in header})
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("host", choices=("fmpy-ssp", "libcosim", "container", "ecos"))
    parser.add_argument("ssp")
    parser.add_argument("stop", type=float)
    parser.add_argument("out")
    parser.add_argument("--parameter-set")
    args = parser.parse_args(argv)
    if args.host == "fmpy-ssp":
        out = run_fmpy_ssp(args.ssp, args.stop, args.parameter_set)
    elif args.host == "libcosim":
        out = run_libcosim(args.ssp, args.stop)
    elif args.host == "ecos":
        out = run_ecos(args.ssp, args.stop)
    else:
        out = run_container(args.ssp, args.stop)
    np.savez(args.out, **out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
