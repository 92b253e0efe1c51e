"""Trim: level flight (gamma = 0) at given V, qbar and alpha.

The unknowns are Phi, delta_c, delta_e and the static bending deflections
eta_1..3 (with eta_i_dot = 0); the equations are V_dot = gamma_dot = Q_dot = 0
and eta_i_ddot = 0 (h_dot, theta_dot and eta_i_dot vanish by construction).
Newton's method with a central-difference Jacobian; with the seed's drag model
the equations are linear in the unknowns, so it converges in one or two steps.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .atmosphere import altitude
from .model import Vehicle

_EQUATIONS = (0, 2, 4, 6, 8, 10)  # V_dot, gamma_dot, Q_dot, eta_i_ddot


class TrimError(RuntimeError):
    pass


@dataclass(frozen=True)
class Trim:
    V: float
    h: float
    qbar: float
    alpha: float
    Phi: float
    delta_c: float
    delta_e: float
    eta: tuple[float, float, float]
    x: tuple[float, ...]
    u: tuple[float, float, float]
    residual: float  # largest relative residual of a state derivative


def _state(V, h, alpha, eta):
    return (V, h, 0.0, alpha, 0.0, eta[0], 0.0, eta[1], 0.0, eta[2], 0.0)


def _split(z, flexible):
    eta = (z[3], z[4], z[5]) if flexible else (0.0, 0.0, 0.0)
    return (z[0], z[1], z[2]), eta


def relative_residual(vehicle: Vehicle, x, u) -> float:
    """Largest |dx_i/dt| / (sum of magnitudes of its terms) over all states."""
    f = vehicle.derivatives(x, u)
    s = vehicle.derivative_scales(x, u)
    return max(abs(fi) / si for fi, si in zip(f, s))


def trim(vehicle: Vehicle, V: float, qbar: float, alpha: float,
         tol: float = 1e-13, max_iter: int = 30) -> Trim:
    """Trim `vehicle` at speed V [ft/s], dynamic pressure qbar [psf], alpha [rad]."""
    h = altitude(qbar, V)
    n = 6 if vehicle.flexible else 3
    rows = _EQUATIONS[:n]

    z = np.array([0.2, 0.0, 0.2, 0.0, 0.0, 0.0][:n])
    u0, eta0 = _split(z, vehicle.flexible)
    scale = vehicle.derivative_scales(_state(V, h, alpha, eta0), u0)

    def residual(z):
        u, eta = _split(z, vehicle.flexible)
        f = vehicle.derivatives(_state(V, h, alpha, eta), u)
        return np.array([f[i] / scale[i] for i in rows])

    for _ in range(max_iter):
        r = residual(z)
        jac = np.empty((n, n))
        for j in range(n):
            dz = np.zeros(n)
            dz[j] = 1e-6 * max(1.0, abs(z[j]))
            jac[:, j] = (residual(z + dz) - residual(z - dz)) / (2 * dz[j])
        step = np.linalg.solve(jac, -r)
        z = z + step
        if np.max(np.abs(step)) < tol * max(1.0, np.max(np.abs(z))):
            break
    else:
        raise TrimError(f"trim did not converge at V = {V} ft/s, qbar = {qbar} psf, "
                        f"alpha = {alpha} rad")
    u, eta = _split([float(v) for v in z] + [0.0] * (6 - n), vehicle.flexible)
    x = _state(V, h, alpha, eta)
    return Trim(V=V, h=h, qbar=qbar, alpha=alpha, Phi=u[0], delta_c=u[1], delta_e=u[2],
                eta=eta, x=x, u=u, residual=relative_residual(vehicle, x, u))
