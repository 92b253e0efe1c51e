"""From an SSP System (plus command-line overrides) to a checked plan.

`resolve()` finds every component's FMU (in the SSP, or a replacement given
with --fmu), reads its interface, checks every connection (ports exist,
output -> input, types, units), checks that a replacement has the ports its
connections use, gathers and checks the parameter values, refuses algebraic
loops and derives the Gauss-Seidel order. Nothing is loaded or run here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from . import graph
from .archive import check_archive
from .checks import check_connections, check_settable, missing_ports, parse_value
from .errors import SwapError, SystemFileError, WiringError
from .ssp import Connection, System, check_identifier, check_member_name, copy_member
from .variables import Interface, Variable, read_interface


@dataclass
class ComponentPlan:
    name: str
    fmu_path: Path
    interface: Interface
    step_multiple: int = 1
    replaced: bool = False


@dataclass
class Plan:
    system: System
    components: dict[str, ComponentPlan]
    connections: list[Connection]
    parameters: dict[str, dict[str, object]]  # instance -> variable -> value
    order: list[str]  # Gauss-Seidel (and initialisation) order
    parameter_set: str | None = None
    ignored_parameters: list[str] = field(default_factory=list)
    unconnected_inputs: list[str] = field(default_factory=list)
    overrides: dict[str, dict[str, object]] = field(default_factory=dict)  # the --set values

    @property
    def interfaces(self) -> dict[str, Interface]:
        return {n: c.interface for n, c in self.components.items()}

    def variable(self, qualified: str) -> tuple[str, Variable]:
        """('instance', Variable) for 'instance.variable'; WiringError if unknown."""
        instance, _, name = qualified.partition(".")
        component = self.components.get(instance)
        if component is None:
            raise WiringError(f"{qualified}: no component named {instance!r}", instance, name)
        variable = component.interface.variables.get(name)
        if variable is None:
            raise WiringError(f"{qualified}: {instance} has no variable {name!r}", instance, name)
        return instance, variable


def resolve(system: System, workdir: Path, fmus: dict[str, str | Path] | None = None,
            parameter_set: str | None = None, overrides: dict[str, object] | None = None,
            step_multiples: dict[str, int] | None = None) -> Plan:
    fmus = dict(fmus or {})
    unknown = sorted(set(fmus) - set(system.components))
    if unknown:
        raise SwapError(f"--fmu names no component of the system: {', '.join(unknown)}",
                        unknown[0])
    components = {}
    for name, component in system.components.items():
        path = Path(fmus[name]) if name in fmus else extract_fmu(system, name, workdir)
        if path.is_file():
            check_archive(path, name)
        interface = read_interface(path, name)
        multiple = int((step_multiples or {}).get(name, component.step_multiple))
        if multiple < 1:
            raise SystemFileError(f"step multiple {multiple} is not a positive integer", name)
        components[name] = ComponentPlan(name, path, interface, multiple, name in fmus)
    interfaces = {n: c.interface for n, c in components.items()}
    check_replacements(system.connections, components)
    check_connections(system.connections, interfaces)
    graph.check_algebraic_loops(interfaces, system.connections)
    chosen = choose_parameter_set(system, parameter_set)
    values = dict(system.parameter_sets.get(chosen, {})) if chosen else {}
    parameters, ignored = check_parameters(values, overrides or {}, components)
    fed = {c.end for c in system.connections}
    unconnected = [f"{n}.{v.name}" for n, i in interfaces.items() for v in i.inputs
                   if f"{n}.{v.name}" not in fed]
    set_values: dict[str, dict[str, object]] = {}
    for key in overrides or {}:
        instance, _, name = key.partition(".")
        set_values.setdefault(instance, {})[name] = parameters[instance][name]
    return Plan(system, components, list(system.connections), parameters,
                graph.gauss_seidel_order(interfaces, system.connections),
                chosen, ignored, unconnected, set_values)


def extract_fmu(system: System, name: str, workdir: Path) -> Path:
    source = system.components[name].source
    if not source:
        raise SystemFileError("component has no source FMU", name)
    check_identifier(name, "component")  # read_ssp checked it: this guards other callers
    check_member_name(source, system.path, name)
    folder = (Path(workdir) / "fmus").resolve()
    dest = (folder / f"{name}.fmu").resolve()
    if dest.parent != folder:
        raise SystemFileError(f"component name {name!r} leads outside the run's folder", name)
    folder.mkdir(parents=True, exist_ok=True)
    if system.path is None:
        raise SystemFileError(f"FMU file not found: {source} in the system", name)
    return copy_member(system.path, source, dest, name)


def needed_ports(connections: list[Connection], components: dict[str, ComponentPlan],
                 name: str) -> dict[str, Variable]:
    """The ports of component `name` that the connections use, as the other side sees them."""
    needed = {}
    for c in connections:
        if c.end_element == name:
            other = components.get(c.start_element)
            kind = lookup(other, c.start_connector)
            needed[c.end_connector] = Variable(c.end_connector, -1, kind or "Real", "input",
                                               "continuous", None)
        if c.start_element == name:
            other = components.get(c.end_element)
            kind = lookup(other, c.end_connector)
            needed[c.start_connector] = Variable(c.start_connector, -1, kind or "Real",
                                                 "output", "continuous", None)
    return needed


def lookup(component: ComponentPlan | None, variable: str) -> str | None:
    if component is None or variable not in component.interface.variables:
        return None
    return component.interface.variables[variable].type


def check_replacements(connections, components) -> None:
    for name, component in components.items():
        if not component.replaced:
            continue
        missing = missing_ports(component.interface, needed_ports(connections, components, name))
        if missing:
            raise SwapError(f"replacement {component.fmu_path.name} lacks ports its "
                            f"connections use: {', '.join(missing)}", name)


def choose_parameter_set(system: System, name: str | None) -> str | None:
    """The named set; by default the only set, if there is exactly one."""
    names = sorted(system.parameter_sets)
    if name is None:
        if len(names) > 1:
            raise SystemFileError(f"the system has several parameter sets ({', '.join(names)}):"
                                  " choose one")
        return names[0] if names else None
    if name == "":
        return None
    if name not in system.parameter_sets:
        raise SystemFileError(f"no parameter set named {name!r} (have: {', '.join(names)})")
    return name


def check_parameters(values: dict[str, object], overrides: dict[str, object],
                     components: dict[str, ComponentPlan]):
    """Typed, checked values per instance; SSP entries a replacement lacks are ignored."""
    result: dict[str, dict[str, object]] = {}
    ignored = []
    merged = [(k, v, False) for k, v in values.items()] + \
             [(k, v, True) for k, v in overrides.items()]
    for key, value, explicit in merged:
        instance, _, name = key.partition(".")
        component = components.get(instance)
        if component is None:
            raise WiringError(f"cannot set {key}: no component named {instance!r}",
                              instance, name)
        variable = component.interface.variables.get(name)
        if variable is None:
            if component.replaced and not explicit:
                ignored.append(key)
                continue
            raise WiringError(f"cannot set {key}: {instance} has no variable {name!r}",
                              instance, name)
        value = coerce(value, variable, instance)
        check_settable(instance, variable, value)
        result.setdefault(instance, {})[name] = value
    return result, ignored


def coerce(value, variable: Variable, instance: str | None = None):
    if isinstance(value, str) and variable.transport != "String":
        return parse_value(value, variable, instance)
    if variable.transport == "Real" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value
