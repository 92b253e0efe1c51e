"""What the master does with units: an FMU's own <BaseUnit>, and compatibility.

An FMU's own <BaseUnit> of a unit comes first (orchestrator.variables reads it
into Variable.base_unit; `compatible` and the SSD's <ssd:Units> use it); for
the FMUs that declare none, a unit string is parsed by the project's one
parser of unit strings, fmi_units (shared with the FMU builder,
docs/architecture.md, "Packages"). A string it cannot parse gives None, and
is compared by name only.
"""
from __future__ import annotations

import math

from fmi_units import BASE, BaseUnit, parse

__all__ = ["BASE", "BaseUnit", "compatible", "from_fmpy", "parse"]


def from_fmpy(base) -> BaseUnit:
    """An fmpy.model_description.BaseUnit (an FMU's <BaseUnit>) as a BaseUnit."""
    return BaseUnit(tuple(int(getattr(base, k)) for k in BASE), float(base.factor),
                    float(base.offset))


def compatible(a: str | None, b: str | None, base_a: BaseUnit | None = None,
               base_b: BaseUnit | None = None) -> bool:
    """True when values in unit a can be used as unit b without conversion.

    base_a, base_b: the units' BaseUnits as their FMUs declare them (else the
    names are parsed). A missing unit on either side is compatible with
    anything (FMI: unknown).
    """
    if not a or not b or (a == b and base_a == base_b):
        return True
    pa, pb = base_a or parse(a), base_b or parse(b)
    if pa is None or pb is None:
        return False
    return (pa.exponents == pb.exponents and pa.offset == pb.offset
            and math.isclose(pa.factor, pb.factor, rel_tol=1e-12))
