"""Atmosphere: the seed's exponential dynamic-pressure law and the 1976 US
Standard Atmosphere temperature (for the Mach number).

Plain floats and the math module only: these run on every co-simulation step.

Units: feet, slugs, lbf, seconds, degrees Rankine.

- Dynamic pressure (seed Sec. II): qbar = 0.5 rho0 exp(-(h - h0)/hs) V^2, with
  rho0, h0, hs from ``params.TABLE`` (source parker2007).
- Temperature: U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562), Table 4 layer
  base geopotential heights and lapse rates, from 0 to 86 km geometric
  (84.852 km geopotential). Above 80 km the value returned is the standard's
  molecular-scale temperature T_M (the one that sets the speed of sound); below
  80 km it equals the kinetic temperature. The project's altitudes (Table I of
  the seed: 85,000 to 135,000 ft, i.e. 26 to 41 km) are far below that.
"""
from __future__ import annotations

import math

from hypersonic.params import TABLE

RHO0 = TABLE["rho0"].value  # slug/ft^3, parker2007
H0 = TABLE["h0"].value      # ft, parker2007
HS = TABLE["hs"].value      # ft, parker2007

GAMMA = TABLE["gamma_air"].value  # ratio of specific heats of air, textbook
R_AIR = TABLE["R_air"].value      # ft lbf/(slug R), textbook (USSA 1976 R*/M0)
FT = 0.3048                 # m per ft, exact (international foot)
R_EARTH_KM = 6356.766       # km, effective Earth radius r0 of USSA 1976
K_TO_R = 1.8                # degrees Rankine per kelvin, exact

# USSA 1976 Table 4: (base geopotential height [km'], lapse rate [K/km']);
# base temperature at sea level 288.15 K. Temperatures of the other bases follow.
_LAYERS_KM = ((0.0, -6.5), (11.0, 0.0), (20.0, 1.0), (32.0, 2.8),
              (47.0, 0.0), (51.0, -2.8), (71.0, -2.0))
_H_TOP_KM = 84.852          # geopotential top of the last layer (86 km geometric)
_T_SEA_K = 288.15


def _layer_bases() -> tuple[tuple[float, float, float], ...]:
    """(base height km', base temperature K, lapse K/km') for each layer."""
    bases, t = [], _T_SEA_K
    for i, (hb, lapse) in enumerate(_LAYERS_KM):
        bases.append((hb, t, lapse))
        top = _LAYERS_KM[i + 1][0] if i + 1 < len(_LAYERS_KM) else _H_TOP_KM
        t += lapse * (top - hb)
    return tuple(bases)


_BASES = _layer_bases()


# --- exponential dynamic-pressure law --------------------------------------
def density(h: float) -> float:
    """Density of the exponential law [slug/ft^3] at altitude h [ft]."""
    return RHO0 * math.exp(-(h - H0) / HS)


def qbar(h: float, V: float) -> float:
    """Dynamic pressure [lbf/ft^2] at altitude h [ft] and speed V [ft/s]."""
    return 0.5 * RHO0 * math.exp(-(h - H0) / HS) * V * V


def altitude(qbar_: float, V: float) -> float:
    """Altitude [ft] at which the exponential law gives qbar_ [psf] at speed V."""
    return H0 + HS * math.log(0.5 * RHO0 * V * V / qbar_)


def dqbar_dh(h: float, V: float) -> float:
    """Partial derivative of qbar with respect to h [psf/ft]."""
    return -qbar(h, V) / HS


def dqbar_dV(h: float, V: float) -> float:
    """Partial derivative of qbar with respect to V [psf/(ft/s)]."""
    return RHO0 * math.exp(-(h - H0) / HS) * V


# --- 1976 US Standard Atmosphere temperature --------------------------------
def geopotential_km(h: float) -> float:
    """Geopotential height [km'] of geometric altitude h [ft]."""
    z = h * FT / 1000.0
    return R_EARTH_KM * z / (R_EARTH_KM + z)


def temperature(h: float) -> float:
    """USSA 1976 temperature [deg R] at geometric altitude h [ft], 0..86 km."""
    H = geopotential_km(h)
    if H < -1e-9 or H > _H_TOP_KM + 1e-9:
        raise ValueError(f"altitude {h} ft outside the 0..86 km of USSA 1976 used here")
    base = _BASES[0]
    for b in _BASES:
        if H >= b[0]:
            base = b
    hb, tb, lapse = base
    return (tb + lapse * (H - hb)) * K_TO_R


def speed_of_sound(h: float) -> float:
    """Speed of sound [ft/s] at geometric altitude h [ft]: sqrt(gamma R T)."""
    return math.sqrt(GAMMA * R_AIR * temperature(h))


def mach(V: float, h: float) -> float:
    """Mach number of speed V [ft/s] at geometric altitude h [ft]."""
    return V / speed_of_sound(h)
