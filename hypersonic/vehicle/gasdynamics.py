"""Perfect-gas relations of one-dimensional and oblique-shock gas dynamics.

Formulas: Anderson, Modern Compressible Flow (3rd ed.), chapters 3-4, and
NACA Report 1135 (Ames Research Staff, 1953). Angles in radians; gamma is the
ratio of specific heats (default 1.4, air). Plain floats and the math module.
"""
from __future__ import annotations

import math

GAMMA = 1.4  # air (textbook)


# --- isentropic flow -----------------------------------------------------------
def t0_over_t(M: float, g: float = GAMMA) -> float:
    """Total-to-static temperature ratio T0/T."""
    return 1.0 + 0.5 * (g - 1.0) * M * M


def p0_over_p(M: float, g: float = GAMMA) -> float:
    """Total-to-static pressure ratio p0/p."""
    return t0_over_t(M, g) ** (g / (g - 1.0))


def area_ratio(M: float, g: float = GAMMA) -> float:
    """Isentropic area ratio A/A* at Mach M."""
    e = (g + 1.0) / (2.0 * (g - 1.0))
    return (2.0 / (g + 1.0) * t0_over_t(M, g)) ** e / M


def _bisect(f, lo: float, hi: float, tol: float = 1e-13) -> float:
    """Root of f in [lo, hi] (f(lo), f(hi) of opposite signs) by bisection."""
    flo = f(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if (fm < 0.0) == (flo < 0.0):
            lo, flo = mid, fm
        else:
            hi = mid
        if hi - lo < tol * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def mach_from_area_ratio(A_over_Astar: float, supersonic: bool = True,
                         g: float = GAMMA) -> float:
    """Mach number with isentropic area ratio A/A* (>= 1) on one branch."""
    if A_over_Astar < 1.0:
        raise ValueError(f"A/A* = {A_over_Astar} < 1 has no isentropic solution")
    if A_over_Astar == 1.0:
        return 1.0
    f = lambda m: area_ratio(m, g) - A_over_Astar  # noqa: E731
    if not supersonic:
        return _bisect(f, 1e-12, 1.0)
    hi = 2.0
    while f(hi) < 0.0:
        hi *= 2.0
    return _bisect(f, 1.0, hi)


# --- normal shock ----------------------------------------------------------------
def _check_supersonic(M: float) -> None:
    if M < 1.0:
        raise ValueError(f"upstream Mach {M} < 1: no shock")


def normal_shock_m2(M: float, g: float = GAMMA) -> float:
    """Mach number behind a normal shock with upstream Mach M."""
    _check_supersonic(M)
    return math.sqrt((1.0 + 0.5 * (g - 1.0) * M * M) / (g * M * M - 0.5 * (g - 1.0)))


def normal_shock_p_ratio(M: float, g: float = GAMMA) -> float:
    """Static pressure ratio p2/p1 across a normal shock."""
    _check_supersonic(M)
    return 1.0 + 2.0 * g / (g + 1.0) * (M * M - 1.0)


def normal_shock_rho_ratio(M: float, g: float = GAMMA) -> float:
    """Density ratio rho2/rho1 across a normal shock."""
    _check_supersonic(M)
    return (g + 1.0) * M * M / ((g - 1.0) * M * M + 2.0)


def normal_shock_t_ratio(M: float, g: float = GAMMA) -> float:
    """Static temperature ratio T2/T1 across a normal shock."""
    return normal_shock_p_ratio(M, g) / normal_shock_rho_ratio(M, g)


def normal_shock_p0_ratio(M: float, g: float = GAMMA) -> float:
    """Total pressure ratio p02/p01 across a normal shock."""
    _check_supersonic(M)
    a = normal_shock_rho_ratio(M, g) ** (g / (g - 1.0))
    b = ((g + 1.0) / (2.0 * g * M * M - (g - 1.0))) ** (1.0 / (g - 1.0))
    return a * b


# --- oblique shock -------------------------------------------------------------
def theta_from_beta(M: float, beta: float, g: float = GAMMA) -> float:
    """Flow turning angle of an oblique shock of wave angle beta (theta-beta-M)."""
    s = math.sin(beta)
    num = 2.0 * (M * M * s * s - 1.0) / math.tan(beta)
    return math.atan(num / (M * M * (g + math.cos(2.0 * beta)) + 2.0))


def beta_max_deflection(M: float, g: float = GAMMA) -> float:
    """Wave angle [rad] of the largest attached-shock deflection at Mach M
    (the maximum-deflection condition d theta / d beta = 0, NACA 1135)."""
    m2 = M * M
    s2 = (0.25 * (g + 1.0) * m2 - 1.0
          + math.sqrt((g + 1.0) * ((g + 1.0) / 16.0 * m2 * m2 + 0.5 * (g - 1.0) * m2 + 1.0))
          ) / (g * m2)
    return math.asin(math.sqrt(s2))


def theta_max(M: float, g: float = GAMMA) -> float:
    """Detachment angle [rad]: the largest turning of an attached oblique shock."""
    return theta_from_beta(M, beta_max_deflection(M, g), g)


def oblique_shock_beta(M: float, theta: float, g: float = GAMMA,
                       weak: bool = True) -> float:
    """Wave angle beta [rad] of the attached oblique shock turning Mach M flow by
    theta [rad], 0 <= theta <= theta_max(M).

    theta(beta) rises from 0 at the Mach angle to theta_max at
    beta_max_deflection and falls to 0 at 90 deg: the weak solution is the root
    in the first bracket, the strong one in the second, found by bisection to
    machine precision. Raises ValueError beyond the detachment angle."""
    _check_supersonic(M)
    if theta < 0.0:
        raise ValueError("negative turning angle: expansion, not a shock")
    b_mu, b_max = math.asin(1.0 / M), beta_max_deflection(M, g)
    if theta > theta_from_beta(M, b_max, g):
        raise ValueError(f"theta = {math.degrees(theta):.3f} deg exceeds the "
                         f"detachment angle at M = {M}")
    if theta <= 1e-15:  # no turning: a Mach wave (weak) or a normal shock
        return b_mu if weak else 0.5 * math.pi
    if weak:
        f = lambda b: theta_from_beta(M, b, g) - theta  # noqa: E731
        return _bisect(f, b_mu, b_max, tol=1e-16)
    f = lambda b: theta - theta_from_beta(M, b, g)  # noqa: E731
    return _bisect(f, b_max, 0.5 * math.pi, tol=1e-16)


def oblique_shock(M: float, theta: float, g: float = GAMMA) -> dict[str, float]:
    """Weak oblique shock: wave angle beta, downstream Mach M2 and the ratios
    p2/p1, T2/T1, rho2/rho1, p02/p01 (from the normal component M sin beta)."""
    beta = oblique_shock_beta(M, theta, g)
    mn1 = max(1.0, M * math.sin(beta))
    mn2 = normal_shock_m2(mn1, g)
    return {
        "beta": beta,
        "M2": mn2 / math.sin(beta - theta),
        "p_ratio": normal_shock_p_ratio(mn1, g),
        "T_ratio": normal_shock_t_ratio(mn1, g),
        "rho_ratio": normal_shock_rho_ratio(mn1, g),
        "p0_ratio": normal_shock_p0_ratio(mn1, g),
    }


# --- Rayleigh flow (constant area, heat addition) --------------------------------
def rayleigh_t0_ratio(M: float, g: float = GAMMA) -> float:
    """T0/T0*: total temperature relative to its value at Mach 1."""
    m2 = M * M
    return (g + 1.0) * m2 * (2.0 + (g - 1.0) * m2) / (1.0 + g * m2) ** 2


def rayleigh_t_ratio(M: float, g: float = GAMMA) -> float:
    """T/T*: static temperature relative to its value at Mach 1."""
    m2 = M * M
    return m2 * (1.0 + g) ** 2 / (1.0 + g * m2) ** 2


def rayleigh_p_ratio(M: float, g: float = GAMMA) -> float:
    """p/p*: static pressure relative to its value at Mach 1."""
    return (1.0 + g) / (1.0 + g * M * M)


def rayleigh_mach_from_t0_ratio(r: float, supersonic: bool = True,
                                g: float = GAMMA) -> float:
    """Mach number with T0/T0* = r, from the quadratic in M^2:
    (r g^2 - g^2 + 1) x^2 + 2 (r g - g - 1) x + r = 0, x = M^2.

    Supersonic branch: r in ((g^2 - 1)/g^2, 1]; subsonic: r in (0, 1]."""
    if not 0.0 < r <= 1.0 + 1e-14:
        raise ValueError(f"T0/T0* = {r} outside (0, 1]")
    r = min(r, 1.0)
    a = r * g * g - (g * g - 1.0)
    b = 2.0 * (r * g - g - 1.0)
    root = math.sqrt(max(0.0, b * b - 4.0 * a * r))
    x_sub = 2.0 * r / (-b + root)  # the smaller root, cancellation-free
    if not supersonic:
        return math.sqrt(x_sub)
    if a <= 0.0:
        raise ValueError(f"T0/T0* = {r} below the supersonic-branch limit "
                         f"{(g * g - 1.0) / (g * g):.4f}")
    return math.sqrt(r / (a * x_sub))  # product of the roots is r/a
