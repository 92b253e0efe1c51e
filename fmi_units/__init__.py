"""Unit strings as FMI BaseUnits: SI base-unit exponents, factor and offset.

The one parser of unit strings, shared by the two packages that need it and
may not import each other: the FMU builder (fmus.framework.model_description
writes each port's <BaseUnit> from it) and the generic master (orchestrator:
the unit checks and the SSP's <ssd:Units> for FMUs that declare no BaseUnit).
It imports nothing of the project (docs/architecture.md, "Packages").

One table, SYMBOLS: each symbol's SI base-unit exponents, factor and offset.
A unit string is one symbol, or a product of symbols with integer powers over
at most one denominator, which may be a parenthesised product:

    "ft/s2"  "lbf/ft2"  "ft2/(slug.s)"  "s2/rad2"  "1/s"  "kg*m/s^2"  "1"  "degC"

Products are written "." or "*", powers "2", "^2" or "^-2". The result is what
FMI's <BaseUnit> holds: value in base units = factor * value in the unit +
offset, and integer exponents of kg, m, s, A, K, mol, cd and rad. A unit with
an offset (degC) stands alone, never in a product.

base_unit(unit) raises UnitError naming what it cannot express (an unknown
symbol, a non-integer power such as "slug0.5"): the builder then refuses the
FMU rather than write a unit no tool can check. parse(unit) gives None
instead: the master then compares such units by name only.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")  # FMI BaseUnit exponents
FOOT = 0.3048                       # m (international foot, exact)
POUND_FORCE = 4.4482216152605       # N = 0.45359237 kg * 9.80665 m/s2 (exact)
SLUG = POUND_FORCE / FOOT           # kg: the mass that 1 lbf accelerates at 1 ft/s2


class UnitError(ValueError):
    """A unit string that FMI's BaseUnit cannot express (one line, naming it)."""


@dataclass(frozen=True)
class BaseUnit:
    exponents: tuple[int, ...]  # in the order of BASE
    factor: float = 1.0
    offset: float = 0.0

    def as_attributes(self) -> dict[str, str]:
        """The <BaseUnit> attributes: non-zero exponents, factor unless 1, offset unless 0."""
        attributes = {k: str(e) for k, e in zip(BASE, self.exponents) if e}
        if self.factor != 1.0:
            attributes["factor"] = repr(self.factor)
        if self.offset != 0.0:
            attributes["offset"] = repr(self.offset)
        return attributes


def _unit(factor: float = 1.0, offset: float = 0.0, **exponents: int) -> BaseUnit:
    return BaseUnit(tuple(exponents.get(k, 0) for k in BASE), factor, offset)


SYMBOLS = {
    "1": _unit(), "": _unit(), "-": _unit(),
    "kg": _unit(kg=1), "g": _unit(1e-3, kg=1), "m": _unit(m=1), "km": _unit(1e3, m=1),
    "s": _unit(s=1), "ms": _unit(1e-3, s=1), "min": _unit(60.0, s=1), "h": _unit(3600.0, s=1),
    "A": _unit(A=1), "K": _unit(K=1), "degC": _unit(1.0, 273.15, K=1),
    "mol": _unit(mol=1), "cd": _unit(cd=1), "rad": _unit(rad=1),
    "deg": _unit(math.pi / 180.0, rad=1), "Hz": _unit(s=-1),
    "N": _unit(kg=1, m=1, s=-2), "Pa": _unit(kg=1, m=-1, s=-2),
    "J": _unit(kg=1, m=2, s=-2), "W": _unit(kg=1, m=2, s=-3),
    "ft": _unit(FOOT, m=1), "slug": _unit(SLUG, kg=1), "lbf": _unit(POUND_FORCE, kg=1, m=1, s=-2),
}

_POWER = re.compile(r"^([A-Za-z]+|1)\^?(-?\d+(?:\.\d*)?)?$")


def base_unit(unit: str) -> BaseUnit:
    """The BaseUnit of a unit string; UnitError when it has none."""
    text = unit.strip()
    if text in SYMBOLS:
        return SYMBOLS[text]
    numerator, slash, denominator = text.partition("/")
    if slash and denominator.startswith("(") and denominator.endswith(")"):
        denominator = denominator[1:-1]
    if not numerator or (slash and not denominator) or "/" in denominator or "(" in numerator:
        raise UnitError(f"unit {unit!r}: not a product over at most one denominator")
    exponents, factor = [0] * len(BASE), 1.0
    for part, sign in ((numerator, 1), (denominator, -1)):
        for token in re.split(r"\*|\.(?!\d)", part) if part else ():  # "." before a digit: a power
            match = _POWER.match(token.strip())
            if not match or match.group(1) not in SYMBOLS:
                raise UnitError(f"unit {unit!r}: unknown symbol {token.strip()!r} "
                                f"(known: {', '.join(s for s in SYMBOLS if s)})")
            power_text = match.group(2) or "1"
            if "." in power_text:
                raise UnitError(f"unit {unit!r}: power {power_text} of {match.group(1)} is "
                                "not an integer, which FMI's BaseUnit cannot express")
            symbol = SYMBOLS[match.group(1)]
            if symbol.offset:
                raise UnitError(f"unit {unit!r}: {match.group(1)} has an offset and "
                                "cannot be part of a product")
            power = sign * int(power_text)
            factor *= symbol.factor ** power
            exponents = [e + power * s for e, s in zip(exponents, symbol.exponents)]
    return BaseUnit(tuple(exponents), factor)


def parse(unit: str | None) -> BaseUnit | None:
    """The BaseUnit of a unit string, or None when it has none (or unit is None)."""
    if unit is None:
        return None
    try:
        return base_unit(unit)
    except UnitError:
        return None
