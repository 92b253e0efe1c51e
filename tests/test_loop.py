"""hypersonic.components.loop: the components in one process, equal to the
co-simulation of their FMUs bit for bit, for every closed loop and schedule."""
from __future__ import annotations

import numpy as np
import pytest

from hypersonic.closed_loop import SPECS, SampledLoop, component_parameters
from hypersonic.components import loop
from hypersonic.components.base import ComponentError
from hypersonic.components.hedging import Hedging
from hypersonic.scenario import SEED, SURFACES
from orchestrator.simulation import simulate
from orchestrator.ssp import read_ssp
from orchestrator.system_file import write_system
from studies.parameter_sets import hedging_parameters, scenario_parameters

STOP = 20.0      # s: short, to keep the default suite fast
SLOW = 0.005     # 1/s: an unguided climb that does not choke (tests/test_monolithic.py)
HEDGED = {**SPECS, "guidance": Hedging}


def loops():
    """{loop: (parameter set, {instance: spec}, FMU of the guidance's instance)}."""
    return {
        "unguided": (scenario_parameters(SEED, False, kappa=SLOW), SPECS, "guidance"),
        "guided": (scenario_parameters(SEED, True), SPECS, "guidance"),
        "hedging": (hedging_parameters(SEED), HEDGED, "hedging"),
        "deflection": (scenario_parameters(SURFACES, True, extra={
            **SURFACES.vehicle_parameters(), "guidance.deflection_guidance": True}),
            SPECS, "guidance"),
    }


def cosimulation(values, guidance_fmu, project_fmus, tmp_path, jacobi):
    fmus = {"plant": project_fmus["plant"], "controller": project_fmus["controller"],
            "guidance": project_fmus[guidance_fmu]}
    ssp = write_system(tmp_path, fmus, values, (0.0, STOP, SEED.step))
    return simulate(ssp, stop=STOP, step=SEED.step,
                    algorithm="jacobi" if jacobi else "gauss-seidel")


@pytest.mark.parametrize("jacobi", [False, True], ids=["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("name", ["unguided", "guided", "hedging", "deflection"])
def test_the_diagram_is_the_cosimulation_bit_for_bit(name, jacobi, project_fmus, tmp_path):
    values, specs, guidance_fmu = loops()[name]
    cosim = cosimulation(values, guidance_fmu, project_fmus, tmp_path, jacobi)
    diagram = loop.Diagram.create(specs, component_parameters(values, specs), jacobi)
    mono = diagram.frame(STOP, SEED.step)
    # every output and connected input, as the master records them by default
    assert list(mono.columns) == list(cosim.columns)
    assert len(mono) == len(cosim) == round(STOP / SEED.step) + 1
    unequal = [c for c in cosim.columns
               if not np.array_equal(mono[c].to_numpy(float), cosim[c].to_numpy(float),
                                     equal_nan=True)]
    assert not unequal, unequal
    assert mono.attrs["run"]["order"] == cosim.attrs["run"]["order"]
    # and the loop did something
    assert mono["guidance.V_ref"].iloc[-1] > SEED.V0 + 1.0
    if name == "hedging":
        assert mono["guidance.hedging"].any()
    if name == "deflection":
        assert mono["guidance.kappa_h"].nunique() > 1


def test_the_connections_are_the_system_files(built_system, project_fmus, tmp_path):
    """The core's connections by name are those the build step writes into
    system.ssp and hedging.ssp (orchestrator.wiring's rule on the FMUs)."""
    from studies.build import write_hedging_file

    def written(ssp):
        return [(c.start_element, c.end_element, c.start_connector)
                for c in read_ssp(ssp).connections
                if c.start_connector == c.end_connector]

    def count(ssp):
        return len(read_ssp(ssp).connections)

    assert [tuple(c) for c in loop.connections(SPECS)] == written(built_system)
    assert count(built_system) == len(loop.connections(SPECS))
    hedging = write_hedging_file(tmp_path, project_fmus)
    assert [tuple(c) for c in loop.connections(HEDGED)] == written(hedging)
    assert count(hedging) == len(loop.connections(HEDGED))


def test_the_stepping_order_puts_producers_before_feedthrough_consumers():
    assert loop.stepping_order(SPECS, loop.connections(SPECS)) == [
        "plant", "guidance", "controller"]
    # declared in another order: the controller still steps last, ties keep the order
    specs = {"controller": SPECS["controller"], "guidance": SPECS["guidance"],
             "plant": SPECS["plant"]}
    assert loop.stepping_order(specs, loop.connections(specs)) == [
        "guidance", "plant", "controller"]


def test_an_input_with_two_producers_is_refused():
    with pytest.raises(ValueError, match="guidance.V_ref and hedging.V_ref"):
        loop.connections({**SPECS, "hedging": Hedging})


def test_a_rerun_is_the_first_run_and_sampled_loop_records_the_diagram():
    """Diagram.run starts each run from fresh ports and setup() (a second run equals
    the first); SampledLoop's columns are the diagram's."""
    values = scenario_parameters(SEED, True)
    d = loop.Diagram.create(SPECS, component_parameters(values))
    first, second = d.frame(1.0, SEED.step), d.frame(1.0, SEED.step)
    assert first.equals(second)
    sampled = SampledLoop(values).run(1.0, SEED.step)
    for column in sampled.columns:
        assert np.array_equal(sampled[column].to_numpy(float),
                              first[column].to_numpy(float)), column


def test_a_non_finite_input_is_refused_before_the_step():
    values = scenario_parameters(SEED, True)
    d = loop.Diagram.create(SPECS, component_parameters(values))
    d.initialize()
    d.components["controller"].Phi = float("nan")   # the plant's input, fed from here
    with pytest.raises(ComponentError, match="input Phi = nan is not finite"):
        d.step(0.0, SEED.step)


def test_sampled_loop_runs_the_hedged_climb():
    values = hedging_parameters(SEED)
    frame = SampledLoop(values, specs={"guidance": Hedging}).run(2.0, SEED.step,
                                                                  commands=True)
    assert "guidance.nu_V" in frame and frame["guidance.hedging"].dtype == bool
    assert frame.attrs["run"]["steps"] == 100
