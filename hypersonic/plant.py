"""The vehicle as a time-stepped system: state, held inputs, measured outputs.

Shared by the plant FMU (fmus/plant/plant.py) and the monolithic reference runs.
Outputs are computed from the state at the end of a step and the inputs held
over it, so none of them depends directly on the inputs of the same instant.
"""
from __future__ import annotations

from .atmosphere import mach
from .envelope import inside
from .integrate import advance
from .model import Vehicle
from .params import perturbed
from .spline import phi_ch
from .trim import Trim, trim

H_MAX = 0.002  # s, largest RK4 substep: chosen, omega3 * H_MAX = 0.22 (accuracy 1e-9 level)

MEASURED = ("V", "h", "gamma", "theta", "alpha", "Q", "qbar", "Mach",
            "eta1", "eta2", "eta3", "eta1_dot", "eta2_dot", "eta3_dot", "Phi_ch")


class VehicleSystem:
    """Vehicle state x, integrated over communication steps with held inputs."""

    def __init__(self, vehicle: Vehicle, x0, h_max: float = H_MAX):
        self.vehicle = vehicle
        self.x = tuple(float(v) for v in x0)
        self.h_max = h_max

    @classmethod
    def trimmed(cls, V: float, qbar: float, alpha: float, multipliers=None,
                flexible: bool = True, h_max: float = H_MAX) -> tuple["VehicleSystem", Trim]:
        vehicle = Vehicle(perturbed(multipliers), flexible=flexible)
        t = trim(vehicle, V, qbar, alpha)
        return cls(vehicle, t.x, h_max), t

    def step(self, u, dt: float) -> None:
        f = self.vehicle.derivatives
        self.x = advance(lambda x: f(x, u), self.x, dt, self.h_max)

    def measure(self, u) -> dict[str, float | bool]:
        """Outputs at the current state with inputs u held (see module doc)."""
        x = self.x
        V, h, gamma, theta = x[0], x[1], x[2], x[3]
        qbar, alpha = self.vehicle.forces(x, u)[:2]
        m = mach(V, h)
        limit = phi_ch(alpha, qbar, V)
        values = {"V": V, "h": h, "gamma": gamma, "theta": theta, "alpha": alpha,
                  "Q": x[4], "qbar": qbar, "Mach": m,
                  "eta1": x[5], "eta2": x[7], "eta3": x[9],
                  "eta1_dot": x[6], "eta2_dot": x[8], "eta3_dot": x[10],
                  "Phi_ch": limit, "Phi": u[0], "delta_c": u[1], "delta_e": u[2]}
        values["choked"] = u[0] >= limit
        values["in_envelope"] = inside(values)
        return values
