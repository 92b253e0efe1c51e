"""A port's DisplayUnit (build time): what the builder adds to the parsed unit.

A unit string's BaseUnit comes from the project's one parser of unit strings,
fmi_units (shared with the master, docs/architecture.md, "Packages"); this
module holds only what modelDescription.xml writes beyond it.

Display units: a unit that is an angle or an angle over a time power (rad,
rad/s, rad/s2) is displayed in degrees (deg, deg/s, deg/s2), display value =
DEG_FACTOR * value.
"""
from __future__ import annotations

import math

from fmi_units import BASE, base_unit

DEG_FACTOR = 180.0 / math.pi  # display value in deg = DEG_FACTOR * value in rad


def display_unit(unit: str) -> tuple[str, float] | None:
    """(name, factor) of the degree display unit of an angle-valued unit (rad,
    rad/s, rad/s2, ...), None for any other unit."""
    numerator, slash, denominator = unit.strip().partition("/")
    if numerator != "rad":
        return None
    if slash and any(base_unit(denominator).exponents[i] for i, k in enumerate(BASE) if k != "s"):
        return None
    return "deg" + slash + denominator, DEG_FACTOR
