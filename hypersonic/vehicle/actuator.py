"""Surface actuators and the engine's fuel limiter, as the plant applies them.

Beyond the seed (issue 15, item 2; docs/actuators.md). Each surface follows its
command through a first-order lag with position and rate saturation,

    d(delta)/dt = sat_R(omega (sat_P(delta_cmd) - delta)),   |delta| <= P,

omega = ACTUATOR_BANDWIDTH, R = DELTA_RATE_MAX, P = DELTA_MAX
(hypersonic.params, where they are chosen). For a command held over an
interval the solution is closed-form and piecewise: with e = c - delta
(c = sat_P(delta_cmd)), while |e| > R / omega the surface slews at the rate
R sign(e); from |e| = R / omega on, e decays as exp(-omega t) and the rate
omega |e| stays <= R. delta moves monotonically from its start towards c, so
|delta| <= P holds whenever it holds at the start. `advance` integrates it
exactly and also returns the exact mean of delta over the interval, which
the plant holds over that sub-interval of its step (hypersonic.vehicle.plant).

The fuel limiter clamps the Phi the engine receives to
[PHI_0, Phi_ch - margin] (the upper bound wins where the two cross: the
vehicle does not choke).
"""
from __future__ import annotations

import math

from ..params import PHI_0


def position_limit(command: float, limit: float) -> float:
    """sat_P: the command clipped to [-limit, limit]."""
    return -limit if command < -limit else limit if command > limit else command


def advance(delta: float, target: float, dt: float, omega: float,
            rate: float) -> tuple[float, float]:
    """(delta at dt, mean of delta over [0, dt]) of the rate-saturated lag
    d(delta)/dt = sat_rate(omega (target - delta)), target held (already
    position-limited); exact (module docstring). dt <= 0: (delta, delta)."""
    if not dt > 0.0:
        return delta, delta
    e = target - delta
    band = rate / omega             # |e| at which the rate limit stops acting
    if e > band or e < -band:
        slope = rate if e > 0.0 else -rate
        slew = (abs(e) - band) / rate   # time to the edge of the band
        if dt <= slew:                  # slewing over the whole interval
            return delta + slope * dt, delta + 0.5 * slope * dt
        # slew for `slew`, then the exponential from e = +-band
        integral_slew = (delta + 0.5 * slope * slew) * slew
        delta, e, rest = delta + slope * slew, band if e > 0.0 else -band, dt - slew
        decay = -math.expm1(-omega * rest)          # 1 - exp(-omega rest)
        integral = integral_slew + target * rest - e * decay / omega
        return target - e * (1.0 - decay), integral / dt
    decay = -math.expm1(-omega * dt)
    return target - e * (1.0 - decay), target - e * decay / (omega * dt)


def fuel_limit(phi: float, phi_ch: float, margin: float) -> float:
    """The Phi the engine applies: phi clamped to [PHI_0, phi_ch - margin]
    (the upper bound wins if phi_ch - margin < PHI_0)."""
    upper = phi_ch - margin
    if phi < PHI_0:
        phi = PHI_0
    return upper if phi > upper else phi
