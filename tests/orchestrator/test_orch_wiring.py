"""Connections by port name; algebraic loops; Gauss-Seidel order."""
from __future__ import annotations

import logging

import pytest
from fmpy import read_model_description

import orchestrator
from orch_helpers import make_ssp
from orchestrator import graph
from orchestrator.errors import AlgebraicLoopError, WiringError
from orchestrator.ssp import Connection
from orchestrator.variables import Interface, Variable
from orchestrator.wiring import connect_by_name, unconnected_inputs


def descriptions(fmus, **names):
    return {instance: read_model_description(str(fmus[short])) for instance, short in names.items()}


def test_connect_by_name_wires_every_input_to_its_producer(fmus):
    mds = descriptions(fmus, ramp="ramp", integ="integrator", damper="damper", flagger="flagger")
    connections = connect_by_name(mds)
    assert {str(c) for c in connections} == {
        "damper.u -> integ.u", "integ.x -> damper.x", "flagger.boost -> damper.boost",
        "ramp.flag -> flagger.flag"}
    assert unconnected_inputs(mds, connections) == []


def test_ambiguous_producers_are_named(fmus):
    mds = descriptions(fmus, integ="integrator", damper="damper", other="damper_alt")
    with pytest.raises(WiringError) as e:
        connect_by_name(mds)
    message = str(e.value)
    assert "integ.u" in message and "damper.u" in message and "other.u" in message


def test_input_nobody_produces_stays_unconnected_and_is_reported(fmus, caplog):
    mds = descriptions(fmus, integ="integrator", damper="damper")  # no flagger: boost unfed
    with caplog.at_level(logging.WARNING, logger="orchestrator.wiring"):
        connections = connect_by_name(mds)
    assert {str(c) for c in connections} == {"damper.u -> integ.u", "integ.x -> damper.x"}
    assert unconnected_inputs(mds, connections) == ["damper.boost"]
    assert "damper.boost" in caplog.text


def test_unit_mismatch_by_name_is_refused(fmus):
    # ToyGain's input u is in N, OrchDamper's output u in m/s
    mds = descriptions(fmus, gain="gain", damper="damper")
    with pytest.raises(WiringError, match=r"gain\.u.*unit mismatch \(m/s -> N\)"):
        connect_by_name(mds)


# ----- graph, on hand-made interfaces ------------------------------------------------
def interface(inputs=(), outputs=None) -> Interface:
    """outputs: {name: dependencies (tuple) or None for 'all inputs'}."""
    variables = {}
    for i, name in enumerate(inputs):
        variables[name] = Variable(name, i, "Real", "input", "continuous", None)
    for j, (name, deps) in enumerate((outputs or {}).items()):
        variables[name] = Variable(name, 100 + j, "Real", "output", "continuous", "calculated",
                                   dependencies=deps)
    return Interface("m", "guid", "2.0", None, "m", False, False, variables)


def test_algebraic_loop_is_found_and_named():
    interfaces = {"a": interface(["u"], {"y": ("u",)}), "b": interface(["u"], {"y": ("u",)})}
    connections = [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")]
    with pytest.raises(AlgebraicLoopError) as e:
        graph.check_algebraic_loops(interfaces, connections)
    assert "algebraic loop: a.y -> b.u -> b.y -> a.u -> a.y" in str(e.value)
    assert (e.value.component, e.value.variable) == ("a", "y")


def test_undeclared_dependencies_mean_all_inputs():
    interfaces = {"a": interface(["u"], {"y": None}), "b": interface(["u"], {"y": ("u",)})}
    connections = [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")]
    with pytest.raises(AlgebraicLoopError):
        graph.check_algebraic_loops(interfaces, connections)


def test_loop_through_a_state_is_no_algebraic_loop_and_orders_feedthrough_last():
    # plant (no feedthrough) -> controller (feedthrough) -> plant, guidance -> controller
    interfaces = {
        "controller": interface(["y", "r"], {"u": ("y", "r")}),
        "guidance": interface(["y"], {"r": ("y",)}),
        "plant": interface(["u"], {"y": ()}),
    }
    connections = [Connection("plant", "y", "controller", "y"),
                   Connection("plant", "y", "guidance", "y"),
                   Connection("guidance", "r", "controller", "r"),
                   Connection("controller", "u", "plant", "u")]
    graph.check_algebraic_loops(interfaces, connections)
    assert graph.gauss_seidel_order(interfaces, connections) == ["plant", "guidance", "controller"]


def test_component_cycle_without_variable_loop_keeps_declaration_order():
    # a.y1 depends on a.u1; b.u <- a.y2 (no dependency), a.u1 <- b.y (feedthrough in b)
    interfaces = {"a": interface(["u1"], {"y1": ("u1",), "y2": ()}),
                  "b": interface(["u"], {"y": ("u",)})}
    connections = [Connection("a", "y2", "b", "u"), Connection("b", "y", "a", "u1")]
    graph.check_algebraic_loops(interfaces, connections)
    assert graph.gauss_seidel_order(interfaces, connections) == ["a", "b"]


def test_two_gains_in_a_loop_are_refused_by_the_master(fmus, tmp_path):
    path = make_ssp(tmp_path / "loop.ssp", {"g1": fmus["gain"], "g2": fmus["gain"]},
                    [Connection("g1", "y", "g2", "u"), Connection("g2", "y", "g1", "u")])
    with pytest.raises(AlgebraicLoopError) as e:
        orchestrator.simulate(path)
    message = str(e.value)
    assert "algebraic loop" in message
    for port in ("g1.y", "g2.u", "g2.y", "g1.u"):
        assert port in message
