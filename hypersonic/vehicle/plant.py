"""The vehicle as a time-stepped system: state, held inputs, measured outputs.

Shared by the plant's spec (hypersonic/components/plant.py: the plant FMU) and
the monolithic reference runs.
Outputs are computed from the state at the end of a step and the inputs held
over it, so none of them depends directly on the inputs of the same instant.

Hot path (docs/performance.md): `step` integrates eq. (1) through
`held_input_step`, which evaluates the equations of Vehicle.derivatives with
the held inputs' terms (deflection lift, drag and moment, the thrust
polynomial's Phi terms, the modal forcing) summed once per communication step,
without tuples between the stages:

* the rigid body (V, h, gamma, theta, Q) by classical RK4;
* each bending mode, e'' + 2 zeta omega e' + omega^2 e = N(x, e), by RK4 with an
  integrating factor (Lawson's RK4) about the static deflection of the
  substep's first stage: with N1 the forcing there and e_s = N1 / omega^2, the
  free dynamics of (e - e_s, e') are propagated exactly by exp(L tau)
  (modal_propagator), and RK4 integrates only the change of the forcing over
  the substep. Exact for a free or constantly forced mode, so the substep is
  not tied to omega_3 h (plain RK4 shrinks an oscillation's amplitude
  numerically by (omega h)^6 / 144 per step: at 10 ms, 0.012 for the third
  mode, more than half its physical decay zeta omega h = 0.022 per step).

The generic path (VehicleSystem.generic_step: integrate.advance of
Vehicle.derivatives, plain RK4) stays as the reference; tests/test_monolithic.py
holds the two to each other (rigid: rounding; flexible: against the generic
path at 0.1 ms substeps).
"""
from __future__ import annotations

import math
from functools import lru_cache

from .actuator import advance as actuator_advance
from .atmosphere import H0, HS, RHO0, mach
from .atmosphere import qbar as dynamic_pressure
from .envelope import inside
from ..integrate import advance, substeps
from .model import Vehicle
from ..params import perturbed
from .spline import functions as spline_functions, phi_ch
from .trim import Trim, trim

H_MAX = 0.01  # s, largest substep (chosen): see the note below
# With the modes propagated exactly, the substep is set by the rigid body and the
# modal forcing, which vary on the closed loop's time scales (1/k_Q = 0.2 s), not
# by the third mode's frequency: 10 ms takes half the derivative evaluations of
# plain RK4 at 5 ms and a fifth of those at 2 ms. tests/test_monolithic.py holds
# the modes to the generic RK4 at 0.1 ms on random disturbed draws, and the
# accuracy study's errors are the same at 2 ms and 10 ms to the digits it shows
# (docs/accuracy.md, "The plant's substep": `python -m orchestrator accuracy`).

# The real-valued outputs measure() gives besides the held inputs (the plant FMU's
# output ports, in this order).
MEASURED = ("V", "h", "gamma", "theta", "alpha", "Q", "qbar", "Mach",
            "eta1", "eta2", "eta3", "eta1_dot", "eta2_dot", "eta3_dot", "Phi_ch")


# The state x, in order (eq. 1: rigid body, then each bending mode and its rate).
STATE = ("V", "h", "gamma", "theta", "Q", "eta1", "eta1_dot", "eta2", "eta2_dot",
         "eta3", "eta3_dot")


def in_domain(x, qbar: float, limit: float) -> bool:
    """The model's domain, cheaply (once per step): V > 0, qbar > 0, every state,
    qbar and Phi_ch finite (a sum with a NaN or an infinity in it is not finite;
    an overflow of the sum only sends the caller to domain_problem)."""
    return x[0] > 0.0 and qbar > 0.0 and math.isfinite(sum(x) + qbar + limit)


def domain_problem(x, qbar: float, limit: float) -> str | None:
    """What puts (x, qbar, Phi_ch) outside the model's domain, or None: a state
    that is not finite, V <= 0 (the equations divide by V), qbar <= 0 or not
    finite, Phi_ch not finite."""
    for name, value in zip(STATE, x):
        if not math.isfinite(value):
            return f"state {name} = {value} is not finite"
    if not x[0] > 0.0:
        return f"velocity V = {x[0]:.6g} ft/s is not positive"
    if not (math.isfinite(qbar) and qbar > 0.0):
        return f"dynamic pressure qbar = {qbar:.6g} psf is not positive and finite"
    if not math.isfinite(limit):
        return f"Phi_ch = {limit} is not finite"
    return None


class VehicleSystem:
    """Vehicle state x, integrated over communication steps with held inputs."""

    def __init__(self, vehicle: Vehicle, x0, h_max: float = H_MAX, engine: str = "seed"):
        self.vehicle = vehicle
        self.x = tuple(float(v) for v in x0)
        self.h_max = h_max
        self.engine = engine
        self.phi_ch = phi_ch if engine == "seed" else spline_functions(engine)[0]

    @classmethod
    def trimmed(cls, V: float, qbar: float, alpha: float, multipliers=None,
                flexible: bool = True, h_max: float = H_MAX,
                engine: str = "seed") -> tuple["VehicleSystem", Trim]:
        vehicle = Vehicle(perturbed(multipliers), flexible=flexible)
        t = trim(vehicle, V, qbar, alpha)
        return cls(vehicle, t.x, h_max, engine), t

    def step(self, u, dt: float) -> None:
        """Integrate over dt with the inputs u held (substeps <= h_max, held_input_step)."""
        self.x = held_input_step(self.vehicle, self.x, u, dt, self.h_max)

    def actuated_step(self, phi: float, targets, positions, dt: float, omega: float,
                      rate: float) -> tuple[float, float]:
        """step() with the surfaces behind their actuators (hypersonic.vehicle.actuator):
        targets = the position-limited (delta_c, delta_e) commands held over dt,
        positions = the actuators' state at the start; returns it at the end.
        See actuated_step (the function)."""
        self.x, positions = actuated_step(self.vehicle, self.x, phi, targets, positions, dt,
                                          self.h_max, omega, rate)
        return positions

    def choking_limit(self) -> float:
        """Phi_ch(alpha, qbar, V) at the current state (as measure() computes it)."""
        x = self.x
        return self.phi_ch(x[3] - x[2], dynamic_pressure(x[1], x[0]), x[0])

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
        limit = self.phi_ch(alpha, qbar, V)
        values = {"V": V, "h": h, "gamma": gamma, "theta": theta, "alpha": alpha,
                  "Q": x[4], "qbar": qbar, "Mach": m,
                  "eta1": x[5], "eta2": x[7], "eta3": x[9],
                  "eta1_dot": x[6], "eta2_dot": x[8], "eta3_dot": x[10],
                  "Phi_ch": limit, "Phi": u[0], "delta_c": u[1], "delta_e": u[2]}
        values["choked"] = u[0] >= limit
        values["in_envelope"] = inside(values)
        return values


def held_input_step(v: Vehicle, x, u, dt: float, h_max: float) -> tuple[float, ...]:
    """x after dt of eq. (1) with u held, substeps(dt, h_max) equal substeps: RK4
    for the rigid body; for the bending modes RK4 with an integrating factor about
    their static deflection (module docstring).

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
    # exp(L h/2) and exp(L h) of each mode's free dynamics (e' = d, d' = -w^2 e - 2 z w d)
    (p00, p01, _, p11), (q00, q01, q10, q11) = _propagators(v.omega1, v.zeta1, h)
    (r00, r01, _, r11), (s00, s01, s10, s11) = _propagators(v.omega2, v.zeta2, h)
    (u00, u01, _, u11), (w00, w01, w10, w11) = _propagators(v.omega3, v.zeta3, h)

    def f(V, alt, gm, th, Q, e1, e2, e3):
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
                qs * (n1_a2 * aa + n1_a * a + n1_u + n1_e * e1),
                qs * (n2_a2 * aa + n2_a * a + n2_u + n2_e * e2),
                qs * (n3_a2 * aa + n3_a * a + n3_u + n3_e * e3))

    w1s, w2s, w3s = v.omega1 * v.omega1, v.omega2 * v.omega2, v.omega3 * v.omega3
    for _ in range(n):
        a0, a1, a2, a3, a4, F1, G1, H1 = f(V, alt, gm, th, Q, e1, e2, e3)
        # modes about their static deflection under the stage-1 forcing (exact for a
        # constant forcing); integrating factor for the rest, whose forcing is the
        # change of the forcing over the substep (zero at stage 1)
        p1, p2, p3 = F1 / w1s, G1 / w2s, H1 / w3s
        x1, x2, x3 = e1 - p1, e2 - p2, e3 - p3
        Ae1, Ae2, Ae3 = p00 * x1 + p01 * d1 + p1, r00 * x2 + r01 * d2 + p2, u00 * x3 + u01 * d3 + p3
        b0, b1, b2, b3, b4, F2, G2, H2 = f(
            V + hh * a0, alt + hh * a1, gm + hh * a2, th + hh * a3, Q + hh * a4, Ae1, Ae2, Ae3)
        c0, c1, c2, c3, c4, F3, G3, H3 = f(
            V + hh * b0, alt + hh * b1, gm + hh * b2, th + hh * b3, Q + hh * b4, Ae1, Ae2, Ae3)
        Be1, Be2, Be3 = q00 * x1 + q01 * d1, s00 * x2 + s01 * d2, w00 * x3 + w01 * d3
        k0, k1, k2, k3, k4, F4, G4, H4 = f(
            V + h * c0, alt + h * c1, gm + h * c2, th + h * c3, Q + h * c4,
            Be1 + h * p01 * (F3 - F1) + p1, Be2 + h * r01 * (G3 - G1) + p2,
            Be3 + h * u01 * (H3 - H1) + p3)
        V += h6 * (a0 + 2.0 * (b0 + c0) + k0)
        alt += h6 * (a1 + 2.0 * (b1 + c1) + k1)
        gm += h6 * (a2 + 2.0 * (b2 + c2) + k2)
        th += h6 * (a3 + 2.0 * (b3 + c3) + k3)
        Q += h6 * (a4 + 2.0 * (b4 + c4) + k4)
        F23, G23, H23 = F2 + F3 - 2.0 * F1, G2 + G3 - 2.0 * G1, H2 + H3 - 2.0 * H1
        e1, d1 = (Be1 + h6 * 2.0 * p01 * F23 + p1,
                  q10 * x1 + q11 * d1 + h6 * (2.0 * p11 * F23 + F4 - F1))
        e2, d2 = (Be2 + h6 * 2.0 * r01 * G23 + p2,
                  s10 * x2 + s11 * d2 + h6 * (2.0 * r11 * G23 + G4 - G1))
        e3, d3 = (Be3 + h6 * 2.0 * u01 * H23 + p3,
                  w10 * x3 + w11 * d3 + h6 * (2.0 * u11 * H23 + H4 - H1))
    return (V, alt, gm, th, Q, e1, d1, e2, d2, e3, d3)


def actuated_step(v: Vehicle, x, phi: float, targets, positions, dt: float, h_max: float,
                  omega: float, rate: float):
    """(x, actuator positions) after dt of eq. (1) with Phi and the surface commands
    `targets` held: over each of substeps(dt, h_max) equal sub-intervals the
    actuators are integrated exactly (hypersonic.vehicle.actuator.advance) and the vehicle
    takes one held_input_step with each deflection held at its exact mean over the
    sub-interval (docs/actuators.md measures the error of this)."""
    n = substeps(dt, h_max)
    h = dt / n
    (tc, te), (dc, de) = targets, positions
    for _ in range(n):
        dc, mc = actuator_advance(dc, tc, h, omega, rate)
        de, me = actuator_advance(de, te, h, omega, rate)
        x = held_input_step(v, x, (phi, mc, me), h, h)
    return x, (dc, de)


@lru_cache(maxsize=64)
def _propagators(omega: float, zeta: float, h: float):
    """(exp(L h/2), exp(L h)) as row-major 2x2 tuples, L = [[0, 1], [-w^2, -2 z w]]."""
    return modal_propagator(omega, zeta, 0.5 * h), modal_propagator(omega, zeta, h)


def modal_propagator(omega: float, zeta: float, tau: float) -> tuple[float, float, float, float]:
    """exp(L tau) of a bending mode's free dynamics e' = d, d' = -omega^2 e - 2 zeta omega d
    (underdamped: 0 <= zeta < 1), row-major."""
    if not 0.0 <= zeta < 1.0:
        raise ValueError(f"modal damping zeta = {zeta} must be in [0, 1)")
    sigma, wd = zeta * omega, omega * math.sqrt(1.0 - zeta * zeta)
    ex, c, s = math.exp(-sigma * tau), math.cos(wd * tau), math.sin(wd * tau)
    return (ex * (c + sigma / wd * s), ex * s / wd, -ex * omega * omega / wd * s,
            ex * (c - sigma / wd * s))
