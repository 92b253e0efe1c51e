"""Deriving connections from port names, so that nobody lists them by hand.

Rule: every input of a component connects to the output of the same name of
exactly one other component. Two producers of the same name is an error that
names them; an input that nobody produces stays unconnected (see
`unconnected_inputs`) and keeps its start value.
"""
from __future__ import annotations

import logging

from .checks import check_connection
from .errors import WiringError
from .ssp import Connection
from .variables import Interface, interface_from

log = logging.getLogger(__name__)


def as_interface(description) -> Interface:
    """Accept an fmpy ModelDescription or an Interface."""
    return description if isinstance(description, Interface) else interface_from(description)


def connect_by_name(model_descriptions: dict) -> list[Connection]:
    """Connections output -> input between components, matched by name.

    model_descriptions: instance name -> fmpy ModelDescription (or Interface).
    """
    interfaces = {k: as_interface(v) for k, v in model_descriptions.items()}
    producers: dict[str, list[str]] = {}
    for instance, interface in interfaces.items():
        for output in interface.outputs:
            producers.setdefault(output.name, []).append(instance)
    connections = []
    for instance, interface in interfaces.items():
        for port in interface.inputs:
            candidates = [p for p in producers.get(port.name, []) if p != instance]
            if len(candidates) > 1:
                names = " and ".join(f"{c}.{port.name}" for c in candidates)
                raise WiringError(f"input {instance}.{port.name} is ambiguous: "
                                  f"it could come from {names}", instance, port.name)
            if not candidates:
                log.warning("input %s.%s: no component produces it; it stays unconnected",
                            instance, port.name)
                continue
            source = candidates[0]
            check_connection(f"{source}.{port.name}", interfaces[source].variables[port.name],
                             f"{instance}.{port.name}", port)
            connections.append(Connection(source, port.name, instance, port.name))
    return connections


def unconnected_inputs(model_descriptions: dict, connections: list[Connection]) -> list[str]:
    """'instance.variable' of every input that no connection feeds."""
    fed = {c.end for c in connections}
    result = []
    for instance, description in model_descriptions.items():
        for port in as_interface(description).inputs:
            name = f"{instance}.{port.name}"
            if name not in fed:
                result.append(name)
    return result
