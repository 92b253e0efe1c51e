"""The FMI interface of one FMU, read from its modelDescription.xml by fmpy.

`Interface` is what the rest of the orchestrator needs to know of an FMU:
its variables (name, value reference, type, causality, variability, initial,
unit and the unit's BaseUnit when the FMU declares one, start) and, for each
output, the inputs it depends on directly.

FMI 2.0 and FMI 3.0 co-simulation FMUs are read alike: an FMI 3.0 variable's
type is given by its FMI 2.0 name (Float64 -> Real, Int32 -> Integer; the
types without an FMI 2.0 counterpart are refused), and the independent
variable (FMI 3.0's `time`) is left out, so that everything downstream
(wiring, SSP, master layout) sees one kind of interface; `fmi_version` tells
the master which FMI functions to call.
"""
from __future__ import annotations

import os
import stat
import zipfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from . import units
from .archive import MAX_XML_BYTES, check_regular, digest, kind_of, read_capped, too_large
from .errors import SystemFileError

# FMI types as the master handles them: Enumeration travels as Integer.
TRANSPORT = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer",
             "Boolean": "Boolean", "String": "String"}
# FMI 3.0 types the master moves, by their FMI 2.0 names (fmi3Float64 is a C
# double and fmi3Int32 a C int, like fmi2Real and fmi2Integer; fmi3Boolean is
# a C bool, which orchestrator.slave's FMI3 calls convert; FMI 3.0's
# Enumeration is an Int64 and is not moved)
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}
VERSIONS = ("2.0", "3.0")


@dataclass(frozen=True)
class Variable:
    name: str
    value_reference: int
    type: str  # Real, Integer, Enumeration, Boolean, String
    causality: str
    variability: str
    initial: str | None
    unit: str | None = None
    start: float | int | bool | str | None = None
    dependencies: tuple[str, ...] | None = None  # outputs only; None = all inputs
    base_unit: units.BaseUnit | None = None  # the FMU's <BaseUnit> of unit, if declared

    @property
    def transport(self) -> str:
        return TRANSPORT[self.type]


@dataclass
class Interface:
    model_name: str
    guid: str
    fmi_version: str
    generation_tool: str | None
    model_identifier: str
    can_get_and_set_state: bool
    can_serialize_state: bool
    variables: dict[str, Variable] = field(default_factory=dict)
    default_step: float | None = None

    def of_causality(self, causality: str) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == causality]

    @property
    def inputs(self) -> list[Variable]:
        return self.of_causality("input")

    @property
    def outputs(self) -> list[Variable]:
        return self.of_causality("output")

    def depends_on(self, output: Variable) -> tuple[str, ...]:
        """Inputs that this output depends on directly (all, when undeclared)."""
        if output.dependencies is None:
            return tuple(v.name for v in self.inputs)
        return output.dependencies


def convert_start(type_name: str, text: str | None):
    if text is None:
        return None
    if type_name == "Real":
        return float(text)
    if type_name in ("Integer", "Enumeration"):
        return int(text)
    if type_name == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


_INTERFACES: dict[str, Interface] = {}


def read_interface(fmu_path: str | Path, component: str | None = None) -> Interface:
    """Read the FMI 2.0 or 3.0 co-simulation interface of an FMU (file or folder).

    An FMU file's interface is read once per content per process (the campaigns
    and benchmarks run the same FMUs many times; treat the result as read-only)."""
    path = Path(fmu_path)
    if not path.exists():
        raise SystemFileError(f"FMU file not found: {path}", component)
    check_regular(path, "FMU", component, folder_ok=True)
    if path.is_file():
        key = digest(path)
        if key not in _INTERFACES:
            _INTERFACES[key] = _read_interface(path, component)
        return _INTERFACES[key]
    return _read_interface(path, component)


def model_description_bytes(path: Path, component: str | None = None) -> bytes:
    """modelDescription.xml of an FMU file or folder: a regular file of at most
    MAX_XML_BYTES, undamaged (one line naming it otherwise)."""
    member = "modelDescription.xml"
    try:
        if path.is_dir():
            target = path / member
            mode = os.stat(target).st_mode
            if not stat.S_ISREG(mode):
                raise SystemFileError(f"{member} in {path.name} is {kind_of(mode)}, not a "
                                      "regular file", component)
            with open(target, "rb") as f:
                data = f.read(MAX_XML_BYTES + 1)
            if len(data) > MAX_XML_BYTES:
                raise too_large(path.name, member, os.stat(target).st_size, MAX_XML_BYTES,
                                True, component)
            return data
        with zipfile.ZipFile(path) as zf:
            return read_capped(zf, path.name, member, MAX_XML_BYTES, component)
    except (KeyError, FileNotFoundError):
        raise SystemFileError(f"{path.name} has no {member}", component) from None
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as e:
        raise SystemFileError(f"cannot read {member} of {path.name}: {e}", component) from None


# The attributes without which the master cannot load or address an FMU: fmpy
# reads a description lacking one and fails later, far from the cause (a
# missing guid as "'NoneType' object has no attribute 'encode'").
TOKEN = {"2.0": "guid", "3.0": "instantiationToken"}
VR_RANGE = (0, (1 << 32) - 1)  # fmi2ValueReference, fmi3ValueReference: uint32


def check_description(data: bytes, name: str, component: str | None = None) -> None:
    """Refuse a modelDescription.xml lacking fmiVersion, its GUID (FMI 3.0: its
    instantiationToken), the co-simulation modelIdentifier, or a variable's name or
    valueReference: one line naming the missing attribute."""
    where = f"modelDescription.xml of {name}"
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise SystemFileError(f"{where} is not valid XML: {e}", component) from None
    version = root.get("fmiVersion")
    if not version:
        raise SystemFileError(f"{where} lacks the attribute fmiVersion", component)
    if version not in VERSIONS:
        return  # refused with its version by _read_interface
    if not root.get(TOKEN[version]):
        raise SystemFileError(f"{where} lacks the attribute {TOKEN[version]} (FMI {version})",
                              component)
    cs = root.find("CoSimulation")
    if cs is not None and not cs.get("modelIdentifier"):
        raise SystemFileError(f"{where}: <CoSimulation> lacks the attribute modelIdentifier",
                              component)
    variables = root.find("ModelVariables")
    nodes = [] if variables is None else \
        list(variables.iter("ScalarVariable")) if version == "2.0" else list(variables)
    for i, node in enumerate(nodes, 1):
        label = node.get("name")
        if not label:
            raise SystemFileError(f"{where}: variable {i} of <ModelVariables> lacks the "
                                  "attribute name", component)
        text = node.get("valueReference")
        if text is None:
            raise SystemFileError(f"{where}: variable {label} lacks the attribute "
                                  "valueReference", component, label)
        try:
            vr = int(text.strip())
        except ValueError:
            vr = None
        if vr is None or not VR_RANGE[0] <= vr <= VR_RANGE[1]:
            raise SystemFileError(f"{where}: variable {label} has valueReference {text!r}, "
                                  f"not an integer in [0, {VR_RANGE[1]}]", component, label)


def _read_interface(path: Path, component: str | None) -> Interface:
    check_description(model_description_bytes(path, component), path.name, component)
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as e:
        raise SystemFileError(f"cannot read modelDescription.xml of {path.name}: {e}",
                              component) from None
    if md.fmiVersion not in VERSIONS or md.coSimulation is None:
        raise SystemFileError(f"{path.name} is not an FMI 2.0 or 3.0 co-simulation FMU "
                              f"(fmiVersion {md.fmiVersion!r})", component)
    try:
        return interface_from(md)
    except ValueError as e:
        raise SystemFileError(f"{path.name}: {e}", component) from None


def interface_from(md) -> Interface:
    """The Interface of an fmpy ModelDescription (FMI 2.0 or 3.0; ValueError
    names an FMI 3.0 variable of a type the master does not move)."""
    dependencies = output_dependencies(md)
    base_units = {u.name: units.from_fmpy(u.baseUnit) for u in md.unitDefinitions
                  if u.baseUnit is not None}
    fmi3 = md.fmiVersion == "3.0"
    variables = {}
    for v in md.modelVariables:
        kind = v.type
        if fmi3:
            if v.causality == "independent":
                continue
            if v.type not in FMI3_TYPES or getattr(v, "dimensions", None):
                raise ValueError(f"variable {v.name} is an FMI 3.0 {v.type}"
                                 f"{' array' if getattr(v, 'dimensions', None) else ''}, "
                                 f"which the master does not move (it moves "
                                 f"{', '.join(FMI3_TYPES)} scalars)")
            kind = FMI3_TYPES[v.type]
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        variables[v.name] = Variable(
            name=v.name, value_reference=v.valueReference, type=kind,
            causality=v.causality or "local", variability=v.variability or "continuous",
            initial=v.initial, unit=unit or None, start=convert_start(kind, v.start),
            dependencies=dependencies.get(v.name) if v.causality == "output" else None,
            base_unit=base_units.get(unit) if unit else None)
    cs = md.coSimulation
    step = md.defaultExperiment.stepSize if md.defaultExperiment is not None else None
    return Interface(
        model_name=md.modelName, guid=md.guid, fmi_version=md.fmiVersion,
        generation_tool=md.generationTool, model_identifier=cs.modelIdentifier,
        can_get_and_set_state=bool(cs.canGetAndSetFMUstate),
        can_serialize_state=bool(cs.canSerializeFMUstate),
        variables=variables, default_step=float(step) if step else None)


def output_dependencies(md) -> dict[str, tuple[str, ...] | None]:
    """For each output listed in ModelStructure: its direct input dependencies.

    None means "not declared" (FMI 2.0: depends on all inputs).
    """
    result = {}
    for unknown in md.outputs:
        if unknown.dependencies is None:
            result[unknown.variable.name] = None
        else:
            result[unknown.variable.name] = tuple(
                d.name for d in unknown.dependencies if d.causality == "input")
    return result
