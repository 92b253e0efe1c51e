"""Rules a connection or a write must follow (FMI 2.0 causality, types, units)."""
from __future__ import annotations

from . import units
from .errors import CausalityError, WiringError
from .variables import Interface, Variable

# FMI 2.0 (section 4.2.4): which variables fmi2SetXXX may write, and when.
SETTABLE_BEFORE_INIT = ("exact", "approx")
# fmi2Integer is a C int and FMI 3.0's Int32 (the only integer the master moves)
# an int32_t: the range every Integer or Enumeration value must fit, else the
# C call would wrap it around (4294967297 arrives as 1).
INTEGER_RANGE = (-(1 << 31), (1 << 31) - 1)


def check_connection(start: str, source: Variable, end: str, target: Variable) -> None:
    """Raise WiringError unless source (an output) can feed target (an input)."""
    component, _, variable = end.partition(".")
    if source.causality != "output":
        raise WiringError(f"connection {start} -> {end}: {start} is {article(source.causality)}"
                          ", not an output", *start.split(".", 1))
    if target.causality != "input":
        raise WiringError(f"connection {start} -> {end}: {end} is {article(target.causality)}"
                          ", not an input: writing it would break causality", component, variable)
    if source.transport != target.transport or "String" in (source.type, target.type):
        raise WiringError(f"connection {start} -> {end}: type mismatch "
                          f"({source.type} -> {target.type})", component, variable)
    if not units.compatible(source.unit, target.unit, source.base_unit, target.base_unit):
        raise WiringError(f"connection {start} -> {end}: unit mismatch "
                          f"({source.unit} -> {target.unit})", component, variable)


def article(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


def check_settable(component: str, variable: Variable, value) -> None:
    """Raise CausalityError unless the master may set this variable before the run.

    Allowed: parameters and inputs, and any other variable with initial exact
    or approx, unless constant. Outputs, calculated parameters, independent
    and calculated locals are computed by the FMU: writing them is refused.
    """
    name = f"{component}.{variable.name}"
    if variable.variability == "constant":
        raise CausalityError(f"cannot set {name}: it is a constant", component, variable.name)
    if variable.causality in ("parameter", "input"):
        pass
    elif variable.causality in ("output", "calculatedParameter", "independent") or \
            variable.initial not in SETTABLE_BEFORE_INIT:
        raise CausalityError(f"cannot set {name}: causality {variable.causality}"
                             f" (initial {variable.initial}) is computed by the FMU",
                             component, variable.name)
    check_value_type(component, variable, value)


def check_value_type(component: str, variable: Variable, value) -> None:
    kind = variable.transport
    ok = {
        "Real": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
        "Integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
        "Boolean": lambda v: isinstance(v, bool),
        "String": lambda v: isinstance(v, str),
    }[kind](value)
    if not ok:
        raise CausalityError(f"cannot set {component}.{variable.name} = {value!r}: "
                             f"it is {variable.type}", component, variable.name)
    low, high = INTEGER_RANGE
    if kind == "Integer" and not low <= value <= high:
        raise CausalityError(f"cannot set {component}.{variable.name} = {value}: it is "
                             f"{variable.type}, a 32-bit integer in [{low}, {high}]",
                             component, variable.name)


def parse_value(text: str, variable: Variable, component: str | None = None):
    """Convert a command-line value to the variable's type."""
    kind = variable.transport
    try:
        if kind == "Real":
            return float(text)
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            lowered = text.strip().lower()
            if lowered not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return lowered in ("true", "1")
    except ValueError:
        raise CausalityError(f"value {text!r} is not a {variable.type}", component, variable.name) \
            from None
    return text


def missing_ports(interface: Interface, needed: dict[str, Variable]) -> list[str]:
    """Ports a component must have (name -> the port it had) that the interface lacks.

    A port is missing when the name is absent, or present with another
    causality or type.
    """
    missing = []
    for name, wanted in needed.items():
        have = interface.variables.get(name)
        if have is None:
            missing.append(f"{name} ({wanted.causality} {wanted.type})")
        elif have.causality != wanted.causality or have.transport != wanted.transport:
            missing.append(f"{name} ({wanted.causality} {wanted.type}; "
                           f"it has {article(have.causality)} {have.type})")
    return missing


def check_connections(connections, interfaces: dict[str, Interface]) -> None:
    """Every connection: both ends exist, output -> input, types and units match;
    no input is fed twice."""
    fed: dict[str, str] = {}
    for c in connections:
        for element, connector in ((c.start_element, c.start_connector),
                                   (c.end_element, c.end_connector)):
            if element not in interfaces:
                raise WiringError(f"connection {c}: no component named {element!r}",
                                  element, connector)
            if connector not in interfaces[element].variables:
                raise WiringError(f"connection {c}: {element} has no variable {connector!r}",
                                  element, connector)
        check_connection(c.start, interfaces[c.start_element].variables[c.start_connector],
                         c.end, interfaces[c.end_element].variables[c.end_connector])
        if c.end in fed:
            raise WiringError(f"input {c.end} is fed twice: by {fed[c.end]} and {c.start}",
                              c.end_element, c.end_connector)
        fed[c.end] = c.start
