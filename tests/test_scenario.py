"""The scenario (hypersonic.scenario): one frozen record of the seed's climb that
the FMU defaults, the parameter sets and the commands read, and the one
mechanism that gives the guidance the controller's shared parameters."""
from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from hypersonic import closed_loop
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.components.base import ComponentError
from hypersonic.components.controller import SHARED, Controller, shared_ports, shared_values
from hypersonic.components.guidance import Guidance
from hypersonic.components.plant import Plant
from hypersonic.laws.guidance import GuidanceParams
from hypersonic.params import DEG
from hypersonic.scenario import SCENARIOS, SEED, Scenario, scenario
from studies import climb
from studies.parameter_sets import ClimbError, guided_parameters, parameters, scenario_parameters

ROOT = Path(__file__).resolve().parents[1]


def test_a_scenario_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        SEED.V0 = 9500.0
    assert SCENARIOS["seed"] is SEED and scenario("seed") is SEED
    with pytest.raises(KeyError, match="unknown scenario 'nope'; known: parker, seed"):
        scenario("nope")


def test_the_seed_is_section_v():
    s = SEED
    assert (s.V0, s.V_inf, s.qbar, s.alpha_deg, s.kappa_star) == (9000.0, 10500.0, 1800.0, 2.0,
                                                                   75.0)
    assert (s.eps1, s.eps2, s.kappa0, s.rho0) == (0.1, 0.05, 0.0, 1.0)
    assert (s.step, s.stop_guided, s.stop_unguided, s.saturate) == (0.02, 300.0, 400.0, True)
    assert s.alpha == 2.0 * DEG


def test_the_fmu_defaults_are_the_seeds_numbers():
    plant = Plant.parameter_defaults()
    assert (plant["V_init"], plant["qbar_init"], plant["alpha_init"]) == (SEED.V0, SEED.qbar,
                                                                          SEED.alpha)
    g = Guidance.parameter_defaults()
    assert (g["V0_star"], g["Vinf_star"], g["qbar_star"], g["alpha0_star"], g["alpha_star"],
            g["kappa_star"]) == (SEED.V0, SEED.V_inf, SEED.qbar, SEED.alpha, SEED.alpha,
                                 SEED.kappa_star)
    assert {k: g[k] for k in SEED.guidance_constants()} == SEED.guidance_constants()
    h0 = altitude(SEED.qbar, SEED.V0)
    c = Controller.input_starts()
    assert (c["V"], c["V_ref"], c["h"], c["h_ref"], c["theta"], c["alpha_ref"]) == (
        SEED.V0, SEED.V0, h0, h0, SEED.alpha, SEED.alpha)
    gi = Guidance.input_starts()
    assert (gi["V"], gi["h"], gi["theta"]) == (SEED.V0, h0, SEED.alpha)
    p = GuidanceParams()
    assert (p.V0_star, p.Vinf_star, p.qbar_star, p.alpha_star, p.kappa_star, p.eps1, p.eps2,
            p.kappa0, p.rho0) == (SEED.V0, SEED.V_inf, SEED.qbar, SEED.alpha, SEED.kappa_star,
                                  SEED.eps1, SEED.eps2, SEED.kappa0, SEED.rho0)


def test_the_parameter_sets_read_the_scenario():
    s = SEED
    assert scenario_parameters(s, guided=True) == guided_parameters(
        9000.0, 10500.0, 1800.0, 2.0 * DEG, True, None)
    assert scenario_parameters(s, guided=False) == parameters(
        75.0, 9000.0, 10500.0, 1800.0, 2.0 * DEG, True, None)
    guided = scenario_parameters(s, guided=True)
    assert {k: guided[f"guidance.{k}"] for k in s.guidance_constants()} == s.guidance_constants()
    other = dataclasses.replace(s, name="other", eps2=0.5)
    assert scenario_parameters(other, guided=True)["guidance.eps2"] == 0.5


# --- the numbers of the scenario are written once -------------------------------------
SCANNED = ("hypersonic", "studies", "benchmarks", "fmus", "scripts", "build_fmus.py")
# (file, number): written there for another reason than the scenario
ALLOWED = {("hypersonic/vehicle/spline_fit.py", 1800.0)}   # the seed's Fig. 1, drawn at its own qbar


def scenario_literals(path: Path) -> list[tuple[int, float]]:
    """(line, value) of the scenario's distinctive numbers written as literals in path:
    V0, V_inf, qbar, kappa_star, and alpha as `<alpha in deg> * DEG`."""
    numbers = {SEED.V0, SEED.V_inf, SEED.qbar, SEED.kappa_star}
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if (isinstance(node, ast.Constant) and type(node.value) in (int, float)
                and node.value in numbers):
            found.append((node.lineno, float(node.value)))
        elif (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult)
              and {type(node.left), type(node.right)} == {ast.Constant, ast.Name}):
            number, name = ((node.left, node.right) if isinstance(node.left, ast.Constant)
                            else (node.right, node.left))
            if name.id == "DEG" and number.value == SEED.alpha_deg:
                found.append((node.lineno, number.value * DEG))
    return found


def test_no_number_of_the_scenario_is_written_outside_it():
    files = []
    for entry in SCANNED:
        files += [ROOT / entry] if entry.endswith(".py") else sorted((ROOT / entry).rglob("*.py"))
    assert len(files) > 40
    bad = []
    for path in files:
        name = path.relative_to(ROOT).as_posix()
        if name == "hypersonic/scenario.py":
            continue
        bad += [f"{name}:{line}: {value!r}" for line, value in scenario_literals(path)
                if (name, value) not in ALLOWED]
    assert not bad, "\n".join(bad)


def test_the_literal_scan_finds_a_literal(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("V = 10500.0\nalpha = 2.0 * DEG\nother = 3.0 * DEG\n")
    assert scenario_literals(probe) == [(1, 10500.0), (2, SEED.alpha)]


# --- the controller's parameters reach the guidance by one mechanism --------------------
def test_the_guidance_declares_the_controllers_own_ports():
    guidance = {p.name: p for p in Guidance.PORTS}
    assert tuple(p.name for p in shared_ports()) == SHARED
    assert all(guidance[p.name] is p for p in shared_ports())
    assert all(p in Controller.PORTS for p in shared_ports())


def test_one_value_set_on_the_controller_reaches_the_guidance():
    values = shared_values({"controller.k_V": 0.7, "plant.V_init": 9100.0})
    assert values == {"controller.k_V": 0.7, "guidance.k_V": 0.7, "plant.V_init": 9100.0}
    assert shared_values(values) == values                     # applied twice: the same
    with pytest.raises(ComponentError, match=r"guidance.Gamma1 is the controller's parameter: "
                                             r"set controller.Gamma1"):
        shared_values({"guidance.Gamma1": 0.02})
    with pytest.raises(ComponentError, match="guidance.Gamma1"):
        shared_values({"controller.Gamma1": 0.01, "guidance.Gamma1": 0.02})
    # the monolithic references take the same path
    parts = closed_loop.component_parameters({"controller.Theta1_width": 0.2})
    assert parts["guidance"]["Theta1_width"] == parts["controller"]["Theta1_width"] == 0.2
    with pytest.raises(ClimbError, match="set controller.k_V"):
        guided_parameters(9000.0, 10500.0, 1800.0, SEED.alpha, True, None,
                          extra={"guidance.k_V": 0.5})


# --- climb --scenario ------------------------------------------------------------------
def parse_climb(argv):
    import argparse

    parser = argparse.ArgumentParser(prog="orchestrator")
    climb.register(parser.add_subparsers())
    args = parser.parse_args(["climb", *argv])
    return args, climb.scenario_from_args(args)


def test_climb_scenario_seed_is_the_default_and_options_override_it():
    default, s1 = parse_climb([])
    named, s2 = parse_climb(["--scenario", "seed"])
    # both runs to one stop time: the guided one's unless --no-guidance
    assert s1 == s2 == dataclasses.replace(SEED, stop_unguided=SEED.stop_guided)
    assert vars(default) == vars(named)
    # the options not given stay None: the scenario holds the values, the
    # Namespace only what was given
    assert (default.v_initial, default.kappa, default.stop, default.alpha_deg) == (None,) * 4
    assert parse_climb(["--no-guidance"])[1].stop_guided == SEED.stop_unguided
    _, over = parse_climb(["--v-final", "10000", "--alpha-deg", "1.5", "--stop", "5"])
    assert over == dataclasses.replace(SEED, V_inf=10000.0, alpha=1.5 * DEG, stop_guided=5.0,
                                       stop_unguided=5.0)
    _, other = parse_climb(["--scenario", "parker", "--actuators", "--no-saturation",
                            "--kappa", "20"])
    assert other == dataclasses.replace(SCENARIOS["parker"], actuators=True, saturate=False,
                                        kappa_star=20.0, stop_unguided=SEED.stop_guided)


def test_an_unknown_scenario_is_a_one_line_error():
    run = subprocess.run([sys.executable, "-m", "orchestrator", "climb", "--scenario", "nope"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    last = run.stderr.strip().splitlines()[-1]
    assert "--scenario: invalid choice: 'nope'" in last and "'seed'" in last
    assert "Traceback" not in run.stderr


def without_timing(summary):
    if isinstance(summary, dict):
        return {k: without_timing(v) for k, v in summary.items()
                if not any(t in k for t in ("wall", "real_time"))}
    if isinstance(summary, list):
        return [without_timing(v) for v in summary]
    return summary


def test_climb_with_scenario_seed_equals_the_default(project_fmus, tmp_path):
    build = project_fmus["plant"].parent
    summaries = []
    for name, extra in (("default", []), ("seed", ["--scenario", "seed"])):
        out = tmp_path / name
        run = subprocess.run([sys.executable, "-m", "orchestrator", "climb", *extra, "--stop", "1",
                              "--no-figures", "--quiet", "--build", str(build), "--out", str(out)],
                             cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-2000:]
        summaries.append(without_timing(json.loads((out / "summary.json").read_text())))
    assert summaries[0] == summaries[1]
    for case in ("guided", "unguided"):
        assert summaries[0][case]["scenario"]["name"] == "seed"


def test_a_scenario_is_a_plain_value():
    fields = {f.name for f in dataclasses.fields(Scenario)}
    assert {"name", "V0", "V_inf", "qbar", "alpha", "kappa_star", "step", "stop_guided",
            "stop_unguided", "saturate"} <= fields
    assert dataclasses.replace(SEED, name="x") != SEED
