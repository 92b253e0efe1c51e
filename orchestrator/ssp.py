"""Reading and writing SSP 1.0 archives (System Structure and Parameterization).

The archive written here:

    SystemStructure.ssd                      the system: components, connectors, connections
    resources/<component>.fmu                one FMU per component
    resources/parameters/<set>/<component>.ssv   one parameter set, split per component

Conventions, chosen so that both fmpy.ssp.read_ssd (which validates against
the SSP 1.0 schema) and the Ecos engine (whose XML reader matches the literal
prefixes `ssd:`, `ssc:`, `ssv:`) read the file:

* namespaces are always written with the prefixes ssd, ssc, ssv;
* each component lists all its inputs, outputs and parameters as connectors,
  each with its type element (ssc:Real, ...) and unit;
* a connection always starts at an output and ends at an input;
* a parameter set is bound per component (ssd:ParameterBinding source=...),
  the .ssv file's ssv:ParameterSet name is the set's name (Ecos collects the
  sets by that name: `ecos simulate --parameterSet NAME`), parameter names are
  the FMU's variable names;
* a Boolean parameter that is false and false in the FMU too (its start value)
  is left out of the set: it changes nothing, and fmpy.ssp reads every SSV
  Boolean literal, "false" included, as true (its set_value writes
  `value != 0.0` of the text). A set then needs "false" only for a Boolean
  whose start is true;
* the communication step (SSP 1.0 has no element for it) is an annotation of
  ssd:DefaultExperiment twice: ours (ANNOTATION, FixedStepMaster stepSize) and
  the Open Simulation Platform's (OSP_ANNOTATION, osp:Algorithm/
  osp:FixedStepAlgorithm baseStepSize), the one libcosim reads when it is given
  no step; a component's step multiple is an annotation of the component of
  type ANNOTATION.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import stat
import zipfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from . import units
from .archive import (MAX_MEMBER_BYTES, MAX_XML_BYTES, check_archive, check_regular,
                      copy_capped, kind_of, member_info, read_capped, too_large)
from .checks import check_connections
from .errors import SystemFileError
from .variables import Interface, read_interface

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
OWN_NS = "urn:hypersonic-guidance:orchestrator"
ANNOTATION = "org.hypersonic-guidance.orchestrator"
# The Open Simulation Platform's annotation (libcosim's ssp_parser matches the
# literal type and the tag names with the prefix "osp")
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OSP_ANNOTATION = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)
ET.register_namespace("orch", OWN_NS)
ET.register_namespace("osp", OSP_NS)


def tag(prefix: str, name: str) -> str:
    return f"{{{NS[prefix]}}}{name}"


# ----- the system as data ---------------------------------------------------------

@dataclass(frozen=True)
class Connector:
    name: str
    kind: str  # input, output, parameter, calculatedParameter
    type: str = "Real"
    unit: str | None = None


@dataclass(frozen=True)
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0

    @property
    def start(self) -> str:
        return f"{self.start_element}.{self.start_connector}"

    @property
    def end(self) -> str:
        return f"{self.end_element}.{self.end_connector}"

    def __str__(self) -> str:
        return f"{self.start} -> {self.end}"


@dataclass
class Component:
    name: str
    source: str
    connectors: list[Connector] = field(default_factory=list)
    step_multiple: int = 1


@dataclass
class DefaultExperiment:
    start: float = 0.0
    stop: float | None = None
    step: float | None = None


@dataclass
class System:
    name: str
    components: dict[str, Component]
    connections: list[Connection]
    parameter_sets: dict[str, dict[str, float | int | bool | str]]
    default_experiment: DefaultExperiment
    path: Path | None = None

    def read_member(self, name: str) -> bytes:
        return read_member(self.path, name)


# ----- writing -----------------------------------------------------------------------

def write_ssp(path, components: dict[str, str | Path], connections: list[Connection],
              parameter_sets: dict[str, dict[str, object]] | None = None,
              default_experiment: tuple[float, float, float] | None = None,
              step_multiples: dict[str, int] | None = None, name: str = "system") -> Path:
    """Write an SSP 1.0 archive with the FMUs, connections and parameter sets.

    components: instance name -> FMU file; connections: output -> input;
    parameter_sets: set name -> {"instance.variable": value};
    default_experiment: (start, stop, step).
    """
    path = Path(path)
    interfaces = {n: read_interface(p, n) for n, p in components.items()}
    connections = [orient(c, interfaces) for c in connections]
    check_connections(connections, interfaces)
    parameter_sets = parameter_sets or {}
    split = {s: without_false_at_start(split_parameters(values, interfaces), interfaces)
             for s, values in parameter_sets.items()}
    ssd = ssd_document(name, interfaces, connections, split, default_experiment,
                       step_multiples or {})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(member("SystemStructure.ssd"), xml_bytes(ssd))
        for instance, fmu in components.items():
            zf.write(fmu, fmu_source(instance))
        for set_name, per_component in split.items():
            for instance, values in per_component.items():
                zf.writestr(member(ssv_source(set_name, instance)),
                            xml_bytes(ssv_document(set_name, values, interfaces[instance])))
    tmp.replace(path)
    return path


def member(name: str) -> zipfile.ZipInfo:
    """A zip member written from memory, with a fixed time stamp: the same system
    written twice is the same file (writestr would stamp the clock's second)."""
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    return info


def orient(c: Connection, interfaces: dict[str, Interface]) -> Connection:
    """The connection written from output to input (SSP: start/end say no direction)."""
    def kind(element, connector):
        v = interfaces.get(element) and interfaces[element].variables.get(connector)
        return v.causality if v else None

    if (kind(c.start_element, c.start_connector), kind(c.end_element, c.end_connector)) == \
            ("input", "output"):
        return Connection(c.end_element, c.end_connector, c.start_element, c.start_connector,
                          c.factor, c.offset)
    return c


def fmu_source(instance: str) -> str:
    return f"resources/{instance}.fmu"


def ssv_source(set_name: str, instance: str) -> str:
    return f"resources/parameters/{set_name}/{instance}.ssv"


def split_parameters(values: dict[str, object], interfaces: dict[str, Interface]):
    """{"instance.variable": v} -> {instance: {variable: v}}, checking every name."""
    result: dict[str, dict[str, object]] = {}
    for key, value in values.items():
        instance, _, variable = key.partition(".")
        if instance not in interfaces:
            raise SystemFileError(f"parameter {key}: no component named {instance!r}", instance)
        if variable not in interfaces[instance].variables:
            raise SystemFileError(f"parameter {key}: the FMU has no variable {variable!r}",
                                  instance, variable)
        result.setdefault(instance, {})[variable] = value
    return result


def without_false_at_start(per_component: dict[str, dict[str, object]],
                           interfaces: dict[str, Interface]) -> dict[str, dict[str, object]]:
    """The values without the Booleans that are false where the FMU's start is
    false too (see the module docstring); a component left with none is dropped."""
    result = {}
    for instance, values in per_component.items():
        variables = interfaces[instance].variables
        kept = {}
        for variable, value in values.items():
            v = variables[variable]
            if v.type == "Boolean" and v.start is False:
                try:
                    if format_value(value, "Boolean") == "false":
                        continue
                except ValueError:
                    pass   # not a Boolean: ssv_document names it
            kept[variable] = value
        if kept:
            result[instance] = kept
    return result


def ssd_document(name, interfaces, connections, split, default_experiment, step_multiples):
    root = ET.Element(tag("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": name,
                       "generationTool": "hypersonic-guidance orchestrator"})
    system = ET.SubElement(root, tag("ssd", "System"), name=name)
    elements = ET.SubElement(system, tag("ssd", "Elements"))
    unit_names: dict[str, units.BaseUnit] = {}
    for instance, interface in interfaces.items():
        element = ET.SubElement(elements, tag("ssd", "Component"),
                                {"name": instance, "type": FMU_TYPE,
                                 "source": fmu_source(instance)})
        for unit_name, base in add_connectors(element, interface).items():
            if unit_names.setdefault(unit_name, base) != base:
                raise SystemFileError(f"unit {unit_name!r}: the FMUs declare different BaseUnits "
                                      f"({unit_names[unit_name].as_attributes()} and "
                                      f"{base.as_attributes()} in {instance})", instance)
        sets = [s for s, per_component in split.items() if instance in per_component]
        if sets:
            bindings = ET.SubElement(element, tag("ssd", "ParameterBindings"))
            for set_name in sets:
                ET.SubElement(bindings, tag("ssd", "ParameterBinding"),
                              {"type": SSV_TYPE, "source": ssv_source(set_name, instance)})
        multiple = step_multiples.get(instance, 1)
        if multiple != 1:
            annotation = add_annotation(element)
            ET.SubElement(annotation, f"{{{OWN_NS}}}Rate", stepMultiple=str(int(multiple)))
    add_connections(system, connections)
    add_units(root, unit_names)
    if default_experiment is not None:
        start, stop, step = default_experiment
        experiment = ET.SubElement(root, tag("ssd", "DefaultExperiment"),
                                   startTime=repr(float(start)), stopTime=repr(float(stop)))
        if step:
            annotation = add_annotation(experiment)
            ET.SubElement(annotation, f"{{{OWN_NS}}}FixedStepMaster", stepSize=repr(float(step)))
            osp = add_annotation(experiment, OSP_ANNOTATION)
            algorithm = ET.SubElement(osp, f"{{{OSP_NS}}}Algorithm")
            ET.SubElement(algorithm, f"{{{OSP_NS}}}FixedStepAlgorithm",
                          baseStepSize=repr(float(step)))
    return root


def add_annotation(parent: ET.Element, kind: str = ANNOTATION) -> ET.Element:
    """A new ssc:Annotation of type `kind` in parent's ssd:Annotations (made if missing)."""
    annotations = parent.find(tag("ssd", "Annotations"))
    if annotations is None:
        annotations = ET.SubElement(parent, tag("ssd", "Annotations"))
    return ET.SubElement(annotations, tag("ssc", "Annotation"), type=kind)


def add_connectors(element: ET.Element, interface: Interface) -> dict[str, units.BaseUnit]:
    """The connectors of a component, each Real with its FMU's unit when that
    has a BaseUnit (the FMU's own, else parsed from the name; fmi_units);
    returns {unit: BaseUnit} of the units used."""
    connectors = ET.SubElement(element, tag("ssd", "Connectors"))
    unit_names = {}
    for v in interface.variables.values():
        if v.causality not in ("input", "output", "parameter", "calculatedParameter"):
            continue
        if v.type not in TYPES:
            continue
        connector = ET.SubElement(connectors, tag("ssd", "Connector"),
                                  name=v.name, kind=v.causality)
        type_node = ET.SubElement(connector, tag("ssc", v.type))
        base = (v.base_unit or units.parse(v.unit)) if v.type == "Real" and v.unit else None
        if base is not None:
            type_node.set("unit", v.unit)
            unit_names[v.unit] = base
    return unit_names


def add_connections(system: ET.Element, connections: list[Connection]) -> None:
    if not connections:
        return
    node = ET.SubElement(system, tag("ssd", "Connections"))
    for c in connections:
        connection = ET.SubElement(node, tag("ssd", "Connection"), {
            "startElement": c.start_element, "startConnector": c.start_connector,
            "endElement": c.end_element, "endConnector": c.end_connector})
        if c.factor != 1.0 or c.offset != 0.0:
            ET.SubElement(connection, tag("ssc", "LinearTransformation"),
                          factor=repr(float(c.factor)), offset=repr(float(c.offset)))


def add_units(root: ET.Element, unit_names: dict[str, units.BaseUnit]) -> None:
    if not unit_names:
        return
    node = ET.SubElement(root, tag("ssd", "Units"))
    for unit_name in sorted(unit_names):
        unit = ET.SubElement(node, tag("ssc", "Unit"), name=unit_name)
        ET.SubElement(unit, tag("ssc", "BaseUnit"), unit_names[unit_name].as_attributes())


def ssv_document(set_name: str, values: dict[str, object], interface: Interface) -> ET.Element:
    root = ET.Element(tag("ssv", "ParameterSet"), version="1.0", name=set_name)
    parameters = ET.SubElement(root, tag("ssv", "Parameters"))
    for variable, value in values.items():
        type_name = interface.variables[variable].type
        parameter = ET.SubElement(parameters, tag("ssv", "Parameter"), name=variable)
        try:
            text = format_value(value, type_name)
        except ValueError as e:
            raise SystemFileError(f"parameter {variable} of {interface.model_name}: {e}",
                                  None, variable) from None
        ET.SubElement(parameter, tag("ssv", type_name), value=text)
    return root


def format_value(value, type_name: str) -> str:
    if type_name == "Real":
        return repr(float(value))
    if type_name == "Boolean":
        if isinstance(value, str):   # `--set NAME=false`: the text, not its truth value
            text = value.strip().lower()
            if text not in ("true", "1", "false", "0"):
                raise ValueError(f"{value!r} is not a Boolean (true, false, 1 or 0)")
            return "true" if text in ("true", "1") else "false"
        return "true" if value else "false"
    if type_name in ("Integer", "Enumeration"):
        return str(int(value))
    return str(value)


def xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ----- reading -----------------------------------------------------------------------

def read_member(path: Path, name: str, limit: int = MAX_XML_BYTES,
                component: str | None = None) -> bytes:
    """A file of the SSP (a zip member, or a file of an unpacked SSP folder), read
    whole: at most `limit` bytes (declared and counted), a regular file only."""
    path = Path(path)
    check_member_name(name, path)
    try:
        if path.is_dir():
            target = folder_member(path, name, component)
            with open(target, "rb") as f:
                data = f.read(limit + 1)
            if len(data) > limit:
                raise too_large(path.name, name, os.stat(target).st_size, limit, True, component)
            return data
        with zipfile.ZipFile(path) as zf:
            return read_capped(zf, path.name, name, limit, component)
    except (KeyError, FileNotFoundError, IsADirectoryError, NotADirectoryError):
        raise SystemFileError(f"{name} is missing from {path.name}", component) from None
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as e:
        raise SystemFileError(f"cannot read {name} from {path.name}: {e}", component) from None


def folder_member(path: Path, name: str, component: str | None = None) -> Path:
    """The file `name` of an unpacked SSP folder: inside it, and a regular file (a
    FIFO or a device there would block the reader)."""
    root = Path(path).resolve()
    target = (root / name).resolve()
    if not target.is_relative_to(root):
        raise SystemFileError(f"{name!r} leads outside {Path(path).name} (a link?)", component)
    try:
        mode = os.stat(target).st_mode
    except (FileNotFoundError, NotADirectoryError):
        raise SystemFileError(f"{name} is missing from {Path(path).name}", component) from None
    if not stat.S_ISREG(mode):
        raise SystemFileError(f"{name} in {Path(path).name} is {kind_of(mode)}, not a regular "
                              "file", component)
    return target


def copy_member(path: Path, name: str, dest: Path, component: str | None = None) -> Path:
    """Copy the file `name` of the SSP (an FMU) to dest by blocks, at most
    MAX_MEMBER_BYTES; one line naming it if it is missing, too large or damaged."""
    path = Path(path)
    check_member_name(name, path, component)
    where = path.name
    try:
        if path.is_dir():
            src = folder_member(path, name, component)
            size = os.stat(src).st_size
            if size > MAX_MEMBER_BYTES:
                raise too_large(where, name, size, MAX_MEMBER_BYTES, True, component)
            shutil.copyfile(src, dest)
            return dest
        with zipfile.ZipFile(path) as zf:
            try:
                info = member_info(zf, where, name, MAX_MEMBER_BYTES, component)
            except KeyError:
                raise SystemFileError(f"FMU file not found: {name} in {where}", component) \
                    from None
            copy_capped(zf, where, info, Path(dest), MAX_MEMBER_BYTES, component)
            return dest
    except SystemFileError:
        raise
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as e:
        raise SystemFileError(f"cannot read {name} from {where}: {e}", component) from None


def check_member_name(name, path: Path | None = None, component: str | None = None) -> str:
    """A file named in the SSD must be a relative path inside the SSP."""
    where = f" of {Path(path).name}" if path is not None else ""
    if not isinstance(name, str) or not name:
        raise SystemFileError(f"a file reference{where} is empty", component)
    parts = name.split("/")
    if "\\" in name or name.startswith("/") or re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", name) \
            or ".." in parts or "\0" in name:
        raise SystemFileError(f"file reference {name!r}{where} is not a relative path inside "
                              "the SSP (absolute, '..', a URI scheme or a backslash)", component)
    return name


def check_identifier(name, what: str, component: str | None = None) -> str:
    if not isinstance(name, str) or not IDENTIFIER.fullmatch(name):
        raise SystemFileError(f"{what} name {name!r} is not a plain identifier "
                              "([A-Za-z_][A-Za-z0-9_]*)", component)
    return name


def number(node: ET.Element, attribute: str, default=None, kind=float, where: str = "",
           component: str | None = None):
    """A numeric attribute of an SSD element: SystemFileError if it is not a number."""
    text = node.get(attribute)
    if text is None:
        if default is None:
            raise SystemFileError(f"{where or node.tag.rpartition('}')[2]} lacks the attribute "
                                  f"{attribute}", component)
        return default
    try:
        return kind(text.strip())
    except ValueError:
        raise SystemFileError(f"{where or node.tag.rpartition('}')[2]}: {attribute}="
                              f"{text!r} is not {'an integer' if kind is int else 'a number'}",
                              component) from None


def read_ssp(path: str | Path) -> System:
    """Read an SSP 1.0 archive (or unpacked folder) into a System.

    A malformed file (XML that does not parse, a number that is not one, a
    missing attribute or element) is a SystemFileError naming it."""
    try:
        return _read_ssp(path)
    except (ValueError, TypeError, AttributeError, KeyError, ET.ParseError,
            zipfile.BadZipFile, UnicodeError) as e:
        name = Path(path).name
        raise SystemFileError(f"{name} is malformed: {type(e).__name__}: {e}") from None


def _read_ssp(path: str | Path) -> System:
    path = Path(path)
    if not path.exists():
        raise SystemFileError(f"system file not found: {path}")
    check_regular(path, "system file", folder_ok=True)
    if not path.is_dir():
        check_archive(path)
    try:
        root = ET.fromstring(read_member(path, "SystemStructure.ssd"))
    except ET.ParseError as e:
        raise SystemFileError(f"SystemStructure.ssd of {path.name} is not valid XML: {e}") from None
    if root.tag != tag("ssd", "SystemStructureDescription") or root.get("version") != "1.0":
        raise SystemFileError(f"{path.name}: not an SSP 1.0 SystemStructureDescription")
    try:
        return read_system(root, path)
    except SystemFileError:
        raise
    except (ValueError, TypeError, AttributeError, KeyError) as e:  # a safety net
        raise SystemFileError(f"SystemStructure.ssd of {path.name} is malformed: "
                              f"{type(e).__name__}: {e}") from None


def read_system(root: ET.Element, path: Path) -> System:
    system = root.find("ssd:System", NS)
    if system is None:
        raise SystemFileError(f"SystemStructure.ssd of {path.name} has no <ssd:System> element")
    components = {}
    parameter_sets: dict[str, dict[str, object]] = {}
    for element in system.findall("ssd:Elements/ssd:Component", NS):
        component = read_component(element)
        if component.name in components:
            raise SystemFileError(f"two components named {component.name!r}", component.name)
        components[component.name] = component
        for set_name, values in read_bindings(path, element, component.name):
            target = parameter_sets.setdefault(set_name, {})
            target.update({f"{component.name}.{k}": v for k, v in values.items()})
    connections = [read_connection(c, components)
                   for c in system.findall("ssd:Connections/ssd:Connection", NS)]
    return System(name=system.get("name") or root.get("name") or path.stem,
                  components=components, connections=connections,
                  parameter_sets=parameter_sets,
                  default_experiment=read_default_experiment(root), path=path)


def read_component(element: ET.Element) -> Component:
    name = check_identifier(element.get("name"), "component")
    source = element.get("source")
    if source is not None:
        check_member_name(source, component=name)
    connectors = []
    for c in element.findall("ssd:Connectors/ssd:Connector", NS):
        type_name, unit = "Real", None
        for t in TYPES:
            node = c.find(f"ssc:{t}", NS)
            if node is not None:
                type_name, unit = t, node.get("unit")
                break
        if not c.get("name") or not c.get("kind"):
            raise SystemFileError("a connector lacks its name or kind", name, c.get("name"))
        connectors.append(Connector(c.get("name"), c.get("kind"), type_name, unit))
    multiple = 1
    for rate in element.iterfind(f"ssd:Annotations/ssc:Annotation/{{{OWN_NS}}}Rate", NS):
        multiple = number(rate, "stepMultiple", 1, int, "Rate", name)
    return Component(name, source, connectors, multiple)


def read_bindings(path: Path, element: ET.Element, instance: str):
    """Yield (set name, {variable: value}) for each parameter binding."""
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        source = binding.get("source")
        if source:
            check_member_name(source, path, instance)
            try:
                parameter_set = ET.fromstring(read_member(path, source))
            except ET.ParseError as e:
                raise SystemFileError(f"{source} is not valid XML: {e}", instance) from None
        else:
            parameter_set = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
        if parameter_set is None:
            raise SystemFileError("parameter binding without a parameter set", instance)
        prefix = binding.get("prefix") or ""
        values = {}
        for p in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
            name = p.get("name")
            if not name:
                raise SystemFileError("a parameter lacks its name", instance)
            if prefix and name.startswith(prefix):
                name = name[len(prefix):]
            values[name] = read_parameter_value(p, instance)
        yield parameter_set.get("name") or "default", values


def read_parameter_value(parameter: ET.Element, instance: str):
    for node in parameter:
        kind = node.tag.rpartition("}")[2]
        if kind not in TYPES:
            continue
        text = node.get("value")
        if text is None:
            raise SystemFileError(f"parameter {parameter.get('name')!r} has no value",
                                  instance, parameter.get("name"))
        where = f"parameter {parameter.get('name')!r}"
        if kind == "Real":
            return number(node, "value", where=where, component=instance)
        if kind in ("Integer", "Enumeration"):
            return number(node, "value", kind=int, where=where, component=instance)
        if kind == "Boolean":
            return text.strip().lower() in ("true", "1")
        if kind == "String":
            return text
    raise SystemFileError(f"parameter {parameter.get('name')!r} has no value", instance,
                          parameter.get("name"))


def read_connection(node: ET.Element, components: dict[str, Component]) -> Connection:
    """A connection, oriented from the output to the input."""
    for attribute in ("startConnector", "endConnector"):  # required by SSP 1.0
        if not node.get(attribute):
            others = ", ".join(f"{k}={v!r}" for k, v in node.attrib.items())
            raise SystemFileError(f"a connection ({others or 'no attributes'}) lacks its "
                                  f"{attribute} attribute, which SSP 1.0 requires",
                                  node.get("startElement") if attribute == "startConnector"
                                  else node.get("endElement"))
    ends = [(node.get("startElement"), node.get("startConnector")),
            (node.get("endElement"), node.get("endConnector"))]
    kinds = [connector_kind(components, e, c) for e, c in ends]
    if kinds == ["input", "output"]:
        ends.reverse()
    transform = node.find("ssc:LinearTransformation", NS)
    factor = number(transform, "factor", 1.0, where="LinearTransformation") \
        if transform is not None else 1.0
    offset = number(transform, "offset", 0.0, where="LinearTransformation") \
        if transform is not None else 0.0
    (se, sc), (ee, ec) = ends
    if None in (se, sc, ee, ec):
        raise SystemFileError("connections to the system's own connectors are not supported",
                              se or ee, sc or ec)
    return Connection(se, sc, ee, ec, factor, offset)


def connector_kind(components, element, connector) -> str | None:
    component = components.get(element)
    if component is None:
        return None
    for c in component.connectors:
        if c.name == connector:
            return c.kind
    return None


def read_default_experiment(root: ET.Element) -> DefaultExperiment:
    node = root.find("ssd:DefaultExperiment", NS)
    if node is None:
        return DefaultExperiment()
    experiment = DefaultExperiment(start=number(node, "startTime", 0.0, where="DefaultExperiment"))
    if node.get("stopTime") is not None:
        experiment.stop = number(node, "stopTime", where="DefaultExperiment")
    for fixed in node.iterfind(f"ssd:Annotations/ssc:Annotation/{{{OWN_NS}}}FixedStepMaster", NS):
        step = number(fixed, "stepSize", where="FixedStepMaster")
        experiment.step = step if math.isfinite(step) and step > 0 else None
    return experiment


def replace_in_zip(ssp_path: Path, member: str, data: bytes, dest: Path) -> Path:
    """Copy an SSP archive to dest with one member replaced (tests, tools)."""
    with zipfile.ZipFile(ssp_path) as src, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            out.writestr(info, data if info.filename == member else src.read(info.filename))
        if member not in src.namelist():
            out.writestr(member, data)
    return dest


__all__ = ["Connector", "Connection", "Component", "DefaultExperiment", "System",
           "write_ssp", "read_ssp", "replace_in_zip"]
