"""Rewrite pythonfmu's (FMI 2.0) or pythonfmu3's (FMI 3.0) modelDescription.xml
from a PORTS declaration: one writer, two dialects (FMI2, FMI3).

From the same port specs, the same unit parser (fmi_units) and the same
header and DefaultExperiment, both versions get what their builders leave
out or write differently:
- UnitDefinitions from the ports' units: a <BaseUnit> on every unit
  (fmi_units.base_unit; a unit it cannot express refuses the build) and
  the degree <DisplayUnit> of the angles (fmus.framework.units), with
  displayUnit on their variables (neither builder writes DisplayUnits);
- the header's version, copyright, license and author (`header`, the
  project's metadata, given by the build step) and a <DefaultExperiment>;
- causality, variability, initial, description, unit, min/max/nominal, and
  start values with 17 significant digits (FMI 2.0: where the port gives one;
  FMI 3.0: every start, as pythonfmu3 writes 16 digits and not every float64
  survives those);
- ModelStructure outputs with their `dependencies` (dependenciesKind
  "dependent"; pythonfmu3 writes none, so an importer would have to assume
  every output depends on every input), and the initial unknowns: every
  output, depending on its direct inputs and on all parameters.

The dialects differ where the standards do: FMI 2.0 keeps a variable's
attributes on its type element (<Real unit=.../>) and names a variable in
ModelStructure by its 1-based ModelVariables index (<Outputs><Unknown
index=.../>, here index = value reference + 1); FMI 3.0 keeps them on the
variable (<Float64 unit=.../>), names it by value reference (<Output
valueReference=.../>) and has an independent variable (`time`), which is not
a port and is left as written. Variables are matched by name; value
references stay as the builder assigned them (PORTS order, from 0).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from fmi_units import base_unit

from hypersonic.components.ports import Port, inputs, outputs, parameters

from .units import display_unit

INITIAL = {"parameter": "exact", "input": None, "output": "calculated"}
HEADER = ("version", "copyright", "license", "author")  # fmiModelDescription attributes
EXPERIMENT = (("startTime", "start_time"), ("stopTime", "stop_time"),
              ("stepSize", "step_size"), ("tolerance", "tolerance"))


@dataclass(frozen=True)
class Dialect:
    """What an FMI version's modelDescription.xml spells its own way."""

    fmi_version: str | None      # the fmiVersion a description must have (None: any)
    tool: str                    # generationTool, {version}: the builder's version
    builder: str                 # the builder's generationTool before its version
    before_units: tuple[str, ...]  # the children UnitDefinitions follow
    types: dict[str, str]        # port type -> the variable's type element
    on_variable: bool            # attributes on the variable (FMI 3.0), not its type element
    every_start: bool            # write every start value (else only those a port gives)
    reference: str               # the attribute that names a variable in ModelStructure
    outputs: tuple[str | None, str]  # (container or None, element) of the outputs
    initial_unknowns: tuple[str | None, str]  # the same for the initial unknowns

    def key(self, variable: ET.Element, index: int) -> int:
        """How ModelStructure names the variable (index: its 1-based position)."""
        return index if self.reference == "index" else int(variable.get("valueReference"))

    def type_node(self, variable: ET.Element, port: Port) -> ET.Element:
        """The element that carries the variable's start, unit, min, max, nominal."""
        wanted = self.types[port.type]
        if self.on_variable:
            if variable.tag != wanted:
                raise ValueError(f"variable {port.name} is a {variable.tag}, "
                                 f"its port a {port.type}")
            return variable
        node = variable.find(wanted)
        if node is None:
            raise ValueError(f"variable {port.name} is not of type {port.type}")
        return node


FMI2 = Dialect(
    fmi_version=None,
    tool="hypersonic-guidance FMU framework (fmus.framework, on PythonFMU {version})",
    builder="PythonFMU ", before_units=("CoSimulation",),
    types={"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"},
    on_variable=False, every_start=False, reference="index",
    outputs=("Outputs", "Unknown"), initial_unknowns=("InitialUnknowns", "Unknown"))
FMI3 = Dialect(
    fmi_version="3.0",
    tool="hypersonic-guidance FMU framework (fmus.framework, on PythonFMU3 {version})",
    builder="PythonFMU3 ", before_units=("ModelExchange", "CoSimulation", "ScheduledExecution"),
    types={"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"},
    on_variable=True, every_start=True, reference="valueReference",
    outputs=(None, "Output"), initial_unknowns=(None, "InitialUnknown"))
GENERATION_TOOL = FMI2.tool


def rewrite(xml_bytes: bytes, ports: tuple[Port, ...], description: str | None = None,
            header: dict[str, str] | None = None, default_experiment=None,
            dialect: Dialect = FMI2) -> bytes:
    """header: {version, copyright, license, author} (those given replace the
    builder's); default_experiment: an object with start_time, stop_time,
    step_size and tolerance (None: left out), e.g.
    hypersonic.components.experiment.DefaultExperiment."""
    root = ET.fromstring(xml_bytes)
    if dialect.fmi_version is not None and root.get("fmiVersion") != dialect.fmi_version:
        raise ValueError(f"not an FMI {dialect.fmi_version} modelDescription "
                         f"(fmiVersion {root.get('fmiVersion')!r})")
    set_header(root, dialect.tool, dialect.builder, description, header)
    add_unit_definitions(root, ports, dialect)
    set_default_experiment(root, default_experiment)
    keys = update_variables(root, ports, dialect)
    replace_model_structure(root, ports, keys, dialect)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def set_header(root: ET.Element, tool: str, builder: str, description: str | None,
               header: dict[str, str] | None) -> None:
    """fmiModelDescription's generationTool (tool, with the version `builder`
    wrote), description and the HEADER attributes given (FMI 2.0 and 3.0 alike)."""
    built_by = root.get("generationTool", "")
    root.set("generationTool", tool.format(version=built_by.replace(builder, "")))
    if description:
        root.set("description", description)
    for key, value in (header or {}).items():
        if key not in HEADER:
            raise ValueError(f"header attribute {key!r} not in {HEADER}")
        root.set(key, value)


def add_unit_definitions(root: ET.Element, ports, dialect: Dialect = FMI2) -> None:
    units = sorted({p.unit for p in ports if p.unit})
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    if not units:
        return
    node = ET.Element("UnitDefinitions")
    for unit in units:
        element = ET.SubElement(node, "Unit", name=unit)
        ET.SubElement(element, "BaseUnit", base_unit(unit).as_attributes())
        display = display_unit(unit)
        if display is not None:
            ET.SubElement(element, "DisplayUnit", name=display[0], factor=repr(display[1]))
    children = list(root)
    position = max(children.index(c) for c in children if c.tag in dialect.before_units) + 1
    root.insert(position, node)


def set_default_experiment(root: ET.Element, experiment) -> None:
    """<DefaultExperiment> from `experiment` (replacing the builder's), before
    ModelVariables as FMI 2.0 and 3.0 order it; none when experiment is None."""
    old = root.find("DefaultExperiment")
    if old is not None:
        root.remove(old)
    if experiment is None:
        return
    attributes = {key: repr(float(getattr(experiment, field)))
                  for key, field in EXPERIMENT if getattr(experiment, field, None) is not None}
    node = ET.Element("DefaultExperiment", attributes)
    root.insert(list(root).index(root.find("ModelVariables")), node)


def update_variables(root: ET.Element, ports, dialect: Dialect = FMI2) -> dict[str, int]:
    """Set attributes from the ports; return how ModelStructure names each
    variable (Dialect.key)."""
    by_name = {p.name: p for p in ports}
    keys = {}
    for index, variable in enumerate(root.find("ModelVariables"), start=1):
        name = variable.get("name")
        if variable.get("causality") == "independent":
            continue
        if name not in by_name:
            raise ValueError(f"variable {name} of modelDescription.xml is not a port")
        port = by_name[name]
        type_node = dialect.type_node(variable, port)
        keys[name] = dialect.key(variable, index)
        update_variable(variable, type_node, port, dialect)
    missing = set(by_name) - set(keys)
    if missing:
        raise ValueError(f"ports missing from modelDescription.xml: {sorted(missing)}")
    return keys


def update_variable(variable: ET.Element, type_node: ET.Element, port: Port,
                    dialect: Dialect = FMI2) -> None:
    variable.set("causality", port.causality)
    variable.set("variability", port.variability)
    set_or_drop(variable, "initial", INITIAL[port.causality])
    set_or_drop(variable, "description", port.description or None)
    if port.causality == "output":
        set_or_drop(type_node, "start", None)
    elif dialect.every_start:
        type_node.set("start", format_value(port.initial_value, port.type))
    elif port.start is not None:
        type_node.set("start", format_value(port.start, port.type))
    for key in ("unit", "min", "max", "nominal"):
        value = getattr(port, key)
        set_or_drop(type_node, key, None if value is None else format_value(value, port.type))
    display = display_unit(port.unit) if port.unit else None
    set_or_drop(type_node, "displayUnit", display and display[0])


def format_value(value, type_name: str) -> str:
    if isinstance(value, str):
        return value
    if type_name == "Boolean":
        return str(bool(value)).lower()
    if type_name == "Integer":
        return str(int(value))
    return f"{float(value):.17g}"


def set_or_drop(node: ET.Element, key: str, value: str | None) -> None:
    if value is None:
        node.attrib.pop(key, None)
    else:
        node.set(key, value)


def replace_model_structure(root: ET.Element, ports, keys: dict[str, int],
                            dialect: Dialect = FMI2) -> None:
    old = root.find("ModelStructure")
    if old is not None:
        root.remove(old)
    structure = ET.SubElement(root, "ModelStructure")
    output_ports = outputs(ports)
    if not output_ports:
        return
    all_inputs = tuple(p.name for p in inputs(ports))
    parameter_keys = [keys[p.name] for p in parameters(ports)]
    # initial unknowns: outputs at initialisation may depend on their direct
    # inputs and on every parameter (initial="exact")
    for (container, tag), initial in ((dialect.outputs, False),
                                      (dialect.initial_unknowns, True)):
        parent = structure if container is None else ET.SubElement(structure, container)
        for port in output_ports:
            direct = all_inputs if port.depends_on is None else port.depends_on
            dependencies = [keys[n] for n in direct]
            if initial:
                dependencies = sorted(dependencies + parameter_keys)
            unknown = ET.SubElement(parent, tag, {dialect.reference: str(keys[port.name])})
            unknown.set("dependencies", " ".join(map(str, dependencies)))
            if dependencies:
                unknown.set("dependenciesKind", " ".join(["dependent"] * len(dependencies)))
