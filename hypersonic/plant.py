"""The vehicle as a time-stepped system: state, held inputs, measured outputs.

Shared by the plant FMU (fmus/plant/plant.py) and the monolithic reference runs.
Outputs are computed from the state at the end of a step and the inputs held
over it, so none of them depends directly on the inputs of the same instant.

Hot path (docs/performance.md): `step` integrates eq. (1) with classical RK4
substeps, as integrate.advance(Vehicle.derivatives) would, but through
`held_input_rk4`, which evaluates the same equations with the held inputs'
terms (deflection lift, drag and moment, the thrust polynomial's Phi terms,
the modal forcing) summed once per communication step instead of at every
derivative evaluation, and without tuples between the RK4 stages. Same
equations, same substeps: the results differ from the generic path by
rounding only (tests/test_monolithic.py holds both to 1e-12 relative); the
generic path stays available (VehicleSystem.generic_step).
"""
from __future__ import annotations

import math

from .atmosphere import H0, HS, RHO0, mach
from .atmosphere import qbar as dynamic_pressure
from .envelope import inside
from .integrate import advance, substeps
from .model import Vehicle
from .params import perturbed
from .spline import phi_ch
from .trim import Trim, trim

H_MAX = 0.005  # s, largest RK4 substep (chosen): see the note below
# RK4 is stable up to omega h = 2.8; at h = 5 ms the fastest mode (109.1 rad/s)
# has omega h = 0.55, where RK4's numerical damping of that mode is about 4% per
# second against its physical decay zeta omega = 2.2 1/s (89% per second), and
# the climb's V changes by about 1e-10 ft/s between 2 ms and 10 ms
# (docs/accuracy.md). 2 ms costs 2.5 times more per step for nothing visible.

# The real-valued outputs measure() gives besides the held inputs (the plant FMU's
# output ports, in this order).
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
        """Integrate over dt with the inputs u held (RK4 substeps <= h_max)."""
        self.x = held_input_rk4(self.vehicle, self.x, u, dt, self.h_max)

    def generic_step(self, u, dt: float) -> None:
        """step() through integrate.advance and Vehicle.derivatives (the reference)."""
        f = self.vehicle.derivatives
        self.x = advance(lambda x: f(x, u), self.x, dt, self.h_max)

    def measure(self, u) -> dict[str, float | bool]:
        """Outputs at the current state with inputs u held (see module doc)."""
        x = self.x
        V, h, gamma, theta = x[0], x[1], x[2], x[3]
        qbar, alpha = dynamic_pressure(h, V), theta - gamma  # as Vehicle.forces computes them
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


def held_input_rk4(v: Vehicle, x, u, dt: float, h_max: float) -> tuple[float, ...]:
    """x after dt of eq. (1) with u held: RK4, substeps(dt, h_max) equal substeps.

    The equations of Vehicle.forces/derivatives (model.py), regrouped: with
    u = (Phi, dc, de) fixed, CT_Phi(a) Phi + CT(a) is one cubic in a, and the
    deflection terms of C_L, C_M, C_D and N_i are constants."""
    phi, dc, de = u[0], u[1], u[2]
    t3 = v.CT_Phi_a3 * phi + v.CT_a3
    t2 = v.CT_Phi_a2 * phi + v.CT_a2
    t1 = v.CT_Phi_a * phi + v.CT_a
    t0 = v.CT_Phi_0 * phi + v.CT_0
    cl_a, cl_u = v.CL_a, v.CL_0 + v.CL_dc * dc + v.CL_de * de
    cm_a2, cm_a, cm_u = v.CM_a2, v.CM_a, v.CM_0 + v.CM_dc * dc + v.CM_de * de
    cd_a2, cd_a = v.CD_a2, v.CD_a
    cd_u = v.CD_0 + (v.CD_dc2 * dc + v.CD_dc) * dc + (v.CD_de2 * de + v.CD_de) * de
    S, cbar, zT, m, g, iyy = v.S, v.cbar, v.zT, v.m, v.g, v.Iyy
    half_rho, h0, hs = 0.5 * RHO0, H0, HS
    exp, sin, cos = math.exp, math.sin, math.cos
    n = substeps(dt, h_max)
    h = dt / n
    hh, h6 = 0.5 * h, h / 6.0
    V, alt, gm, th, Q, e1, d1, e2, d2, e3, d3 = x
    if not v.flexible:
        def f(V, alt, gm, th, Q):
            a = th - gm
            qs = half_rho * exp(-(alt - h0) / hs) * V * V * S
            thrust = qs * (((t3 * a + t2) * a + t1) * a + t0)
            sg = sin(gm)
            return ((thrust * cos(a) - qs * ((cd_a2 * a + cd_a) * a + cd_u)) / m - g * sg,
                    V * sg,
                    (qs * (cl_a * a + cl_u) + thrust * sin(a)) / (m * V) - g * cos(gm) / V,
                    Q,
                    (zT * thrust + qs * cbar * ((cm_a2 * a + cm_a) * a + cm_u)) / iyy)

        for _ in range(n):
            a0, a1, a2, a3, a4 = f(V, alt, gm, th, Q)
            b0, b1, b2, b3, b4 = f(V + hh * a0, alt + hh * a1, gm + hh * a2, th + hh * a3,
                                   Q + hh * a4)
            c0, c1, c2, c3, c4 = f(V + hh * b0, alt + hh * b1, gm + hh * b2, th + hh * b3,
                                   Q + hh * b4)
            k0, k1, k2, k3, k4 = f(V + h * c0, alt + h * c1, gm + h * c2, th + h * c3,
                                   Q + h * c4)
            V += h6 * (a0 + 2.0 * (b0 + c0) + k0)
            alt += h6 * (a1 + 2.0 * (b1 + c1) + k1)
            gm += h6 * (a2 + 2.0 * (b2 + c2) + k2)
            th += h6 * (a3 + 2.0 * (b3 + c3) + k3)
            Q += h6 * (a4 + 2.0 * (b4 + c4) + k4)
        return (V, alt, gm, th, Q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    cl1, cl2, cl3 = v.CL_eta1, v.CL_eta2, v.CL_eta3
    cm1, cm2, cm3 = v.CM_eta1, v.CM_eta2, v.CM_eta3
    n1_a2, n1_a, n1_u, n1_e = v.N1_a2, v.N1_a, v.N1_0 + v.N1_dc * dc + v.N1_de * de, v.N1_eta
    n2_a2, n2_a, n2_u, n2_e = v.N2_a2, v.N2_a, v.N2_0 + v.N2_dc * dc + v.N2_de * de, v.N2_eta
    n3_a2, n3_a, n3_u, n3_e = v.N3_a2, v.N3_a, v.N3_0 + v.N3_dc * dc + v.N3_de * de, v.N3_eta
    w1, w2, w3 = v.omega1, v.omega2, v.omega3
    c1, c2, c3 = 2.0 * v.zeta1 * w1, 2.0 * v.zeta2 * w2, 2.0 * v.zeta3 * w3
    s1, s2, s3 = w1 * w1, w2 * w2, w3 * w3

    def f(V, alt, gm, th, Q, e1, d1, e2, d2, e3, d3):
        a = th - gm
        aa = a * a
        qs = half_rho * exp(-(alt - h0) / hs) * V * V * S
        thrust = qs * (((t3 * a + t2) * a + t1) * a + t0)
        sg = sin(gm)
        lift = qs * (cl_a * a + cl_u + cl1 * e1 + cl2 * e2 + cl3 * e3)
        cm = (cm_a2 * a + cm_a) * a + cm_u + cm1 * e1 + cm2 * e2 + cm3 * e3
        return ((thrust * cos(a) - qs * ((cd_a2 * a + cd_a) * a + cd_u)) / m - g * sg,
                V * sg,
                (lift + thrust * sin(a)) / (m * V) - g * cos(gm) / V,
                Q,
                (zT * thrust + qs * cbar * cm) / iyy,
                d1, -c1 * d1 - s1 * e1 + qs * (n1_a2 * aa + n1_a * a + n1_u + n1_e * e1),
                d2, -c2 * d2 - s2 * e2 + qs * (n2_a2 * aa + n2_a * a + n2_u + n2_e * e2),
                d3, -c3 * d3 - s3 * e3 + qs * (n3_a2 * aa + n3_a * a + n3_u + n3_e * e3))

    for _ in range(n):
        a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10 = f(V, alt, gm, th, Q, e1, d1, e2, d2, e3, d3)
        b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10 = f(
            V + hh * a0, alt + hh * a1, gm + hh * a2, th + hh * a3, Q + hh * a4, e1 + hh * a5,
            d1 + hh * a6, e2 + hh * a7, d2 + hh * a8, e3 + hh * a9, d3 + hh * a10)
        c0, c1_, c2_, c3_, c4, c5, c6, c7, c8, c9, c10 = f(
            V + hh * b0, alt + hh * b1, gm + hh * b2, th + hh * b3, Q + hh * b4, e1 + hh * b5,
            d1 + hh * b6, e2 + hh * b7, d2 + hh * b8, e3 + hh * b9, d3 + hh * b10)
        k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10 = f(
            V + h * c0, alt + h * c1_, gm + h * c2_, th + h * c3_, Q + h * c4, e1 + h * c5,
            d1 + h * c6, e2 + h * c7, d2 + h * c8, e3 + h * c9, d3 + h * c10)
        V += h6 * (a0 + 2.0 * (b0 + c0) + k0)
        alt += h6 * (a1 + 2.0 * (b1 + c1_) + k1)
        gm += h6 * (a2 + 2.0 * (b2 + c2_) + k2)
        th += h6 * (a3 + 2.0 * (b3 + c3_) + k3)
        Q += h6 * (a4 + 2.0 * (b4 + c4) + k4)
        e1 += h6 * (a5 + 2.0 * (b5 + c5) + k5)
        d1 += h6 * (a6 + 2.0 * (b6 + c6) + k6)
        e2 += h6 * (a7 + 2.0 * (b7 + c7) + k7)
        d2 += h6 * (a8 + 2.0 * (b8 + c8) + k8)
        e3 += h6 * (a9 + 2.0 * (b9 + c9) + k9)
        d3 += h6 * (a10 + 2.0 * (b10 + c10) + k10)
    return (V, alt, gm, th, Q, e1, d1, e2, d2, e3, d3)
