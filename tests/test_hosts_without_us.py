"""The FMUs and system.ssp as a stranger meets them (issue 22): other people's FMI
hosts, driven through their own APIs with none of our helper code, fly the
seed's guided climb (Sec. V) on the FMUs' defaults, and read every parameter set
as it is meant.

Each run is a process of its own (tests/strangers_run.py). Physics asserted for
the guided climb: Phi_0 < Phi < Phi_ch at every step (Phi: the controller's
Phi_cmd, law (3) before saturation; where a host does not expose it or Phi_ch,
the applied Phi and Phi_ch of the recorded state), and V(300 s) within 1 ft/s
of V_inf* = 10,500 ft/s. The default suite runs SHORT seconds of each climb and
compares V with our own master's Jacobi run there; `-m slow` runs the 300 s.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hypersonic.vehicle.atmosphere import qbar as dynamic_pressure
from hypersonic.params import PHI_0
from hypersonic.scenario import SEED
from hypersonic.vehicle.spline import functions

RUNNER = Path(__file__).with_name("strangers_run.py")
SHORT = 20.0            # chosen: the default suite's climbs (1000 steps each)
V_FINAL = SEED.V_inf    # 10,500 ft/s
V_TOLERANCE = 1.0       # issue 22: V(300) within 1 ft/s of V_inf*
# Against our Jacobi run over SHORT (chosen; docs/hosts.md: fmpy.ssp, which feeds
# the plant Phi = delta = 0 over the first step, trails by up to 0.83 ft/s over
# the 300 s; libcosim and the container agree to 3e-6 ft/s)
DV_SHORT = {"fmpy-ssp": 1.0, "libcosim": 1e-4, "container": 1e-4}
PHI_CH = functions("seed")[0]   # the plant's choking limit Phi_ch(alpha, qbar, V)


def run_host(host: str, ssp: Path, stop: float, parameter_set: str | None = None,
             timeout: float = 1800, env: dict | None = None) -> dict:
    out = ssp.with_name(f"{host}-{parameter_set or 'none'}-{stop:g}.npz")
    command = [sys.executable, str(RUNNER), host, str(ssp), repr(stop), str(out)]
    if parameter_set:
        command += ["--parameter-set", parameter_set]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=env)
    assert done.returncode == 0, f"{host}: rc {done.returncode}: {done.stderr[-800:]}"
    with np.load(out) as data:
        return {k: data[k] for k in data.files}


def phi_and_limit(run: dict) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Phi_ch) at every step: the controller's Phi_cmd and the plant's
    Phi_ch, or the applied Phi and Phi_ch of the recorded state where the host
    exposes only the connected variables (the container)."""
    phi = run["controller.Phi_cmd"] if "controller.Phi_cmd" in run else run["controller.Phi"]
    if "plant.Phi_ch" in run:
        return phi, run["plant.Phi_ch"]
    alpha = run["plant.theta"] - run["plant.gamma"]
    limit = [PHI_CH(a, dynamic_pressure(h, v), v)
             for a, h, v in zip(alpha, run["plant.h"], run["plant.V"])]
    return phi, np.asarray(limit)


def assert_guided_climb(run: dict, stop: float, ours=None, dv: float | None = None) -> dict:
    """The guided climb's physics; returns the figures measured."""
    t = run["time"]
    assert len(t) == round(stop / SEED.step) and math.isclose(t[-1], stop, abs_tol=1e-9)
    phi, limit = phi_and_limit(run)
    figures = {"min(Phi_ch - Phi)": float(np.min(limit - phi)),
               "min(Phi - Phi_0)": float(np.min(phi - PHI_0)), "V_end": float(run["plant.V"][-1])}
    assert figures["min(Phi_ch - Phi)"] > 0, figures
    assert figures["min(Phi - Phi_0)"] > 0, figures
    if stop == SEED.stop_guided:
        assert abs(figures["V_end"] - V_FINAL) < V_TOLERANCE, figures
    if ours is not None:
        v_ours = np.interp(t, ours["time"].to_numpy(), ours["plant.V"].to_numpy())
        figures["max|V - V_ours|"] = float(np.max(np.abs(run["plant.V"] - v_ours)))
        assert figures["max|V - V_ours|"] < dv, figures
    print(figures)
    return figures


@pytest.fixture(scope="module")
def system(built_system, tmp_path_factory) -> Path:
    """build/system.ssp as `python build_fmus.py` writes it, in a folder of its own."""
    dest = tmp_path_factory.mktemp("stranger") / "system.ssp"
    dest.write_bytes(Path(built_system).read_bytes())
    return dest


@pytest.fixture(scope="module")
def hedging_system(project_fmus, tmp_path_factory) -> Path:
    from studies.build import write_hedging_file
    return write_hedging_file(tmp_path_factory.mktemp("stranger_hedging"), project_fmus)


@pytest.fixture(scope="module")
def ours_short(system, tmp_path_factory):
    """Our master's Jacobi run of the SSP with no parameter set, over SHORT."""
    from orchestrator import simulate
    return simulate(system, stop=SHORT, step=SEED.step, algorithm="jacobi", parameter_set="",
                    record=["plant.V"], out=tmp_path_factory.mktemp("ours_short"))


# ----- item 1: the defaults are the guided climb; every set reads as meant ----------
def meant_sets() -> dict[str, dict[str, object]]:
    from studies.parameter_sets import hedging_parameters, scenario_parameters
    return {"guided": scenario_parameters(SEED, guided=True),
            "unguided": scenario_parameters(SEED, guided=False),
            "hedging": hedging_parameters(SEED)}


def test_every_start_value_is_the_guided_climb(project_fmus):
    from fmpy import read_model_description
    starts = {name: {v.name: v for v in read_model_description(str(fmu)).modelVariables}
              for name, fmu in project_fmus.items()}
    for key, value in meant_sets()["guided"].items():
        instance, variable = key.split(".")
        v = starts[instance][variable]
        start = {"Real": float, "Integer": int}.get(v.type, lambda s: s == "true")(v.start)
        assert start == value, (key, v.start, value)


def fmpy_writes(type_name: str, text: str):
    """The value fmpy.ssp.simulation.set_value writes for the SSV text it read."""
    if type_name == "Real":
        return float(text)
    if type_name in ("Integer", "Enumeration"):
        return int(text)
    return text != 0.0   # its Boolean: "false" and "true" alike are true


def test_fmpy_ssp_reads_every_parameter_set_as_meant(system, hedging_system):
    from fmpy.ssp.ssd import read_ssd
    from fmpy import read_model_description
    from fmpy.ssp import simulation

    meant = meant_sets()
    for ssp in (system, hedging_system):
        ssd = read_ssd(str(ssp))
        read: dict[str, dict[str, object]] = {}
        types, starts = {}, {}
        for component in ssd.system.elements:
            md = read_model_description(ssp_member(ssp, component.source))
            for v in md.modelVariables:
                key = f"{component.name}.{v.name}"
                types[key] = v.type
                if v.causality == "parameter":
                    starts[key] = fmpy_writes(v.type, v.start) if v.type != "Boolean" \
                        else v.start == "true"
            for binding in component.parameterBindings:
                for values in binding.parameterValues:
                    for p in values.parameters:
                        read.setdefault(values.name, {})[f"{component.name}.{p.name}"] = \
                            fmpy_writes(types[f"{component.name}.{p.name}"], p.value)
        assert read, ssp
        for name, values in read.items():
            for key, value in meant[name].items():   # absent: the FMU's start value applies
                assert values.get(key, starts[key]) == value, (ssp.name, name, key)
            assert set(values) <= set(meant[name])
    # fmpy's own set_value, as used above: the text "false" becomes true
    assert "value != 0.0" in Path(simulation.__file__).read_text()


def ssp_member(ssp: Path, member: str) -> str:
    import zipfile
    dest = ssp.parent / "members" / member
    if not dest.is_file():
        dest.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(ssp) as zf:
            dest.write_bytes(zf.read(member))
    return str(dest)


# ----- fmpy.ssp ---------------------------------------------------------------------
def test_fmpy_ssp_with_no_parameter_set_flies_the_guided_climb(system, ours_short):
    assert_guided_climb(run_host("fmpy-ssp", system, SHORT), SHORT, ours_short,
                        DV_SHORT["fmpy-ssp"])


def test_fmpy_ssp_with_the_guided_set_flies_the_guided_climb(system, ours_short):
    assert_guided_climb(run_host("fmpy-ssp", system, SHORT, "guided"), SHORT, ours_short,
                        DV_SHORT["fmpy-ssp"])


def test_fmpy_ssp_with_the_unguided_set_chokes_at_once(system):
    """The seed's first simulation (kappa fixed at 75, static saturations): the
    engine chokes "during the first few seconds"."""
    run = run_host("fmpy-ssp", system, 2.0, "unguided")
    phi, limit = phi_and_limit(run)
    first = run["time"][np.argmax(phi >= limit)]
    assert np.any(phi >= limit) and first <= 1.0, first


def test_fmpy_ssp_with_the_hedging_set_keeps_the_applied_phi_below_the_choke(hedging_system):
    """The hedged climb (build/hedging.ssp, its set "hedging": the hedging FMU as
    the guidance, the plant's fuel limiter on, docs/hedging.md): its commands
    saturate by design (Phi_cmd far above Phi_ch at the start), the fuel limiter
    keeps the applied Phi below Phi_ch at every step, inside Table I (Phi_0 its
    lower limit: fmpy.ssp feeds the plant Phi = 0 over the first step), and V
    climbs."""
    run = run_host("fmpy-ssp", hedging_system, SHORT, "hedging")
    applied, limit = run["plant.Phi_applied"], run["plant.Phi_ch"]
    assert np.min(limit - applied) > 0 and np.min(applied - PHI_0) >= 0
    assert np.min(applied[1:] - PHI_0) > 0
    assert np.max(run["controller.Phi_cmd"] - limit) > 0   # the hedge has work to do
    assert run["plant.V"][-1] > SEED.V0 + 1.0


# ----- libcosim ---------------------------------------------------------------------
def test_libcosim_takes_the_step_from_the_ssd_and_flies_the_guided_climb(system, ours_short):
    run = run_host("libcosim", system, SHORT)
    assert int(run["libcosim_step_ns"]) == round(SEED.step * 1e9)
    assert_guided_climb(run, SHORT, ours_short, DV_SHORT["libcosim"])


# ----- fmu-manipulation-toolbox's container -------------------------------------------
def test_fmucontainer_of_the_ssp_flies_the_guided_climb(system, ours_short):
    assert_guided_climb(run_host("container", system, SHORT), SHORT, ours_short,
                        DV_SHORT["container"])


# ----- the whole climb (pytest -m slow) -----------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("host, parameter_set", [("fmpy-ssp", None), ("fmpy-ssp", "guided"),
                                                 ("libcosim", None), ("container", None)])
def test_the_whole_guided_climb(system, host, parameter_set):
    assert_guided_climb(run_host(host, system, SEED.stop_guided, parameter_set),
                        SEED.stop_guided)


@pytest.mark.slow
def test_ecos_command_line_of_the_docs_ends_at_300_s(system, tmp_path):
    """docs/hosts.md: `ECOS simulate --path build/system.ssp --stepSize 0.02
    --stopTime 300.01`, no parameter set: the guided climb to t = 300 s."""
    import os
    from orchestrator.hosts.ecos import ecos_executable, external_host_env
    exe = ecos_executable()
    if exe is None:
        pytest.skip("ecos is not available (pip install ecospy; apt-get install libtbb12)")
    # a TMPDIR of the test's own: ecos leaves each SSP it unpacks there (hosts.ecos)
    env = {**os.environ, "ECOS": str(exe), "ECOS_ENV_TMPDIR": str(tmp_path),
           **{f"ECOS_ENV_{k}": v for k, v in external_host_env().items()}}
    assert_guided_climb(run_host("ecos", system, SEED.stop_guided, env=env), SEED.stop_guided)


# ----- `fmpy simulate` on each FMU alone ---------------------------------------------
def fmpy_simulate(fmu: Path, tmp_path: Path, *options: str):
    import pandas as pd
    out = tmp_path / f"{fmu.stem}.csv"
    done = subprocess.run([sys.executable, "-m", "fmpy.cli", "simulate", str(fmu),
                           "--output-file", str(out), *options], capture_output=True,
                          text=True, timeout=300, cwd=tmp_path)
    return done, (pd.read_csv(out) if out.is_file() else None)


def test_the_plant_alone_leaves_its_domain_with_a_readable_error(project_fmus, tmp_path):
    """The open-loop airframe is unstable: at its trim inputs it departs and its
    state leaves the model's domain; fmpy's default output shows why and when."""
    done, frame = fmpy_simulate(project_fmus["plant"], tmp_path)
    lines = [line for line in done.stderr.splitlines() if line.startswith("[ERROR] Plant: ")]
    assert lines, done.stderr[-800:]
    assert "the state left the model's domain during the step from t = " in lines[-1]
    t_error = float(lines[-1].split("from t = ")[1].split()[0])
    assert 0.0 < t_error < SEED.stop_guided
    assert "Traceback" not in done.stderr and done.returncode == 0   # the run ends, cleanly
    assert frame is not None and math.isclose(frame["time"].iloc[-1], t_error, abs_tol=1.0)
    print({"t_error": t_error})
    # with the FMU's logging on, fmpy prints the logged message (category
    # logStatusError) and the FMU writes no second copy to standard error
    logged, _ = fmpy_simulate(project_fmus["plant"], tmp_path, "--debug-logging")
    said = [line for line in (logged.stdout + logged.stderr).splitlines()
            if "the state left the model's domain" in line]
    assert len(said) == 1 and said[0].startswith("[ERROR] the state left"), said


def test_the_controller_alone_holds_the_trim_command(project_fmus, tmp_path):
    done, frame = fmpy_simulate(project_fmus["controller"], tmp_path)
    assert done.returncode == 0 and "[ERROR]" not in done.stderr, done.stderr[-800:]
    assert math.isclose(frame["time"].iloc[-1], SEED.stop_guided)
    phi = frame["Phi_cmd"].to_numpy()
    trim_limit = PHI_CH(SEED.alpha, SEED.qbar, SEED.V0)
    assert np.ptp(phi) < 1e-12 and PHI_0 < phi[0] < trim_limit


@pytest.mark.parametrize("name", ["guidance", "hedging"])
def test_the_reference_alone_climbs_to_v_inf(project_fmus, tmp_path, name):
    done, frame = fmpy_simulate(project_fmus[name], tmp_path)
    assert done.returncode == 0 and "[ERROR]" not in done.stderr, done.stderr[-800:]
    assert math.isclose(frame["time"].iloc[-1], SEED.stop_guided)
    assert abs(frame["V_ref"].iloc[-1] - V_FINAL) < V_TOLERANCE
    assert abs(frame["kappa"].iloc[-1] - SEED.kappa_star) < 1e-3


def test_the_fmi3_plant_alone_reports_fmi3_error_with_its_reason(tmp_path):
    """The FMI 3.0 plant (pythonfmu3): the same refusal is fmi3Error, and fmpy
    prints the message logged at category logStatusError by default."""
    from fmus.build import build_one, sources
    fmu, problems = build_one("plant", sources(["plant"])["plant"], tmp_path / "fmi3",
                              fmi_version="3.0")
    assert fmu is not None and problems == [], problems
    done, _ = fmpy_simulate(fmu, tmp_path)
    said = [line for line in (done.stdout + done.stderr).splitlines()
            if "the state left the model's domain" in line]
    assert len(said) == 1 and said[0].startswith("[ERROR] the state left"), said
    assert "fmi3DoStep failed with status 3 (error)" in done.stderr
