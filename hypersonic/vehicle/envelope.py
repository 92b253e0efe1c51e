"""The admissible ranges of the seed's Table I, checked on plain floats."""
from __future__ import annotations

from ..params import ENVELOPE

_RANGES = tuple((name, lo, hi) for name, (lo, hi, _unit) in ENVELOPE.items())


def violations(values: dict[str, float]) -> list[str]:
    """Names (with value and range) of the Table I quantities out of range.

    Quantities of Table I absent from `values` are not checked.
    """
    out = []
    for name, lo, hi in _RANGES:
        v = values.get(name)
        if v is not None and not lo <= v <= hi:
            out.append(f"{name} = {v:.6g} outside [{lo:.6g}, {hi:.6g}]")
    return out


# The order inside_ordered takes its values in (that of Table I in hypersonic.params)
ORDER = tuple(name for name, _, _ in _RANGES)
_BOUNDS = tuple((lo, hi) for _, lo, hi in _RANGES)


def inside_ordered(values) -> bool:
    """inside() of the values of every Table I quantity, in ORDER."""
    for v, (lo, hi) in zip(values, _BOUNDS):
        if not lo <= v <= hi:
            return False
    return True


def inside(values: dict[str, float]) -> bool:
    """True when every Table I quantity present in `values` is in its range."""
    for name, lo, hi in _RANGES:
        v = values.get(name)
        if v is not None and not lo <= v <= hi:
            return False
    return True
