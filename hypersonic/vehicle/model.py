"""The seed's longitudinal model, eq. (1), with its force and moment approximations.

State x = (V, h, gamma, theta, Q, eta1, eta1_dot, eta2, eta2_dot, eta3, eta3_dot),
input u = (Phi, delta_c, delta_e). Units: ft, slug, lbf, s, rad.

    V_dot     = (T cos(alpha) - D) / m - g sin(gamma)
    h_dot     = V sin(gamma)
    gamma_dot = (L + T sin(alpha)) / (m V) - g cos(gamma) / V
    theta_dot = Q
    Q_dot     = M / Iyy
    eta_i_ddot = -2 zeta_i omega_i eta_i_dot - omega_i^2 eta_i + N_i

    T = qbar S [CT_Phi(alpha) Phi + CT(alpha)]
    L = qbar S [CL_a alpha + CL_0 + CL_dc dc + CL_de de + sum_i CL_eta_i eta_i]
    D = qbar S [CD_a2 alpha^2 + CD_a alpha + CD_0 + CD_dc2 dc^2 + CD_dc dc
                + CD_de2 de^2 + CD_de de]           (deflection terms: see params)
    M = zT T + qbar cbar S [CM_a2 alpha^2 + CM_a alpha + CM_0 + CM_dc dc + CM_de de
                            + sum_i CM_eta_i eta_i]
    N_i = qbar S [N_i_a2 alpha^2 + N_i_a alpha + N_i_0 + N_i_dc dc + N_i_de de
                  + N_i_eta eta_i]

Everything here is plain floats and the math module: derivatives() runs at every
stage of every integration step (plant.held_input_step, the plant's fast path,
regroups the same equations).
"""
from __future__ import annotations

import math

from .. import params
from .atmosphere import qbar as dynamic_pressure

STATES = ("V", "h", "gamma", "theta", "Q",
          "eta1", "eta1_dot", "eta2", "eta2_dot", "eta3", "eta3_dot")
INPUTS = ("Phi", "delta_c", "delta_e")
N_STATES = len(STATES)


class Vehicle:
    """One vehicle: its coefficients as float attributes, and eq. (1).

    `values` maps every name of params.TABLE to a number (params.perturbed()
    makes one). With flexible=False the bending modes and their coupling are
    removed: the modal states stay at zero.
    """

    __slots__ = tuple(params.TABLE) + ("flexible",)

    def __init__(self, values: dict[str, float] | None = None, flexible: bool = True):
        values = params.perturbed() if values is None else values
        missing = set(params.TABLE) - set(values)
        if missing:
            raise KeyError(f"vehicle coefficients missing: {sorted(missing)}")
        for name in params.TABLE:
            setattr(self, name, float(values[name]))
        self.flexible = bool(flexible)

    # -- coefficient polynomials ------------------------------------------------
    def thrust_coefficients(self, a: float) -> tuple[float, float]:
        """(CT_Phi(alpha), CT(alpha)) of the seed's thrust approximation."""
        ct_phi = ((self.CT_Phi_a3 * a + self.CT_Phi_a2) * a + self.CT_Phi_a) * a + self.CT_Phi_0
        ct_0 = ((self.CT_a3 * a + self.CT_a2) * a + self.CT_a) * a + self.CT_0
        return ct_phi, ct_0

    def forces(self, x, u) -> tuple[float, ...]:
        """(qbar, alpha, T, L, D, M, N1, N2, N3) at state x and input u."""
        V, h, gamma, theta = x[0], x[1], x[2], x[3]
        phi, dc, de = u[0], u[1], u[2]
        a = theta - gamma
        qbar = dynamic_pressure(h, V)
        qs = qbar * self.S
        ct_phi, ct_0 = self.thrust_coefficients(a)
        thrust = qs * (ct_phi * phi + ct_0)
        cl = self.CL_a * a + self.CL_0 + self.CL_dc * dc + self.CL_de * de
        cm = (self.CM_a2 * a + self.CM_a) * a + self.CM_0 + self.CM_dc * dc + self.CM_de * de
        cd = ((self.CD_a2 * a + self.CD_a) * a + self.CD_0
              + (self.CD_dc2 * dc + self.CD_dc) * dc + (self.CD_de2 * de + self.CD_de) * de)
        n1 = n2 = n3 = 0.0
        if self.flexible:
            e1, e2, e3 = x[5], x[7], x[9]
            cl += self.CL_eta1 * e1 + self.CL_eta2 * e2 + self.CL_eta3 * e3
            cm += self.CM_eta1 * e1 + self.CM_eta2 * e2 + self.CM_eta3 * e3
            aa = a * a
            n1 = qs * (self.N1_a2 * aa + self.N1_a * a + self.N1_0 + self.N1_dc * dc
                       + self.N1_de * de + self.N1_eta * e1)
            n2 = qs * (self.N2_a2 * aa + self.N2_a * a + self.N2_0 + self.N2_dc * dc
                       + self.N2_de * de + self.N2_eta * e2)
            n3 = qs * (self.N3_a2 * aa + self.N3_a * a + self.N3_0 + self.N3_dc * dc
                       + self.N3_de * de + self.N3_eta * e3)
        lift = qs * cl
        drag = qs * cd
        moment = self.zT * thrust + qs * self.cbar * cm
        return qbar, a, thrust, lift, drag, moment, n1, n2, n3

    def derivatives(self, x, u) -> tuple[float, ...]:
        """dx/dt of eq. (1) as a tuple of 11 floats."""
        V, gamma, Q = x[0], x[2], x[4]
        _, a, thrust, lift, drag, moment, n1, n2, n3 = self.forces(x, u)
        m, g = self.m, self.g
        sg, cg = math.sin(gamma), math.cos(gamma)
        v_dot = (thrust * math.cos(a) - drag) / m - g * sg
        gamma_dot = (lift + thrust * math.sin(a)) / (m * V) - g * cg / V
        q_dot = moment / self.Iyy
        if not self.flexible:
            return (v_dot, V * sg, gamma_dot, Q, q_dot, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        e1, d1, e2, d2, e3, d3 = x[5], x[6], x[7], x[8], x[9], x[10]
        w1, w2, w3 = self.omega1, self.omega2, self.omega3
        return (v_dot, V * sg, gamma_dot, Q, q_dot,
                d1, -2.0 * self.zeta1 * w1 * d1 - w1 * w1 * e1 + n1,
                d2, -2.0 * self.zeta2 * w2 * d2 - w2 * w2 * e2 + n2,
                d3, -2.0 * self.zeta3 * w3 * d3 - w3 * w3 * e3 + n3)

    def derivative_scales(self, x, u) -> tuple[float, ...]:
        """For each state equation, the sum of the magnitudes of its terms.

        A residual divided by this is the relative residual the trim test uses.
        """
        V, gamma, Q = x[0], x[2], x[4]
        _, a, thrust, lift, drag, moment, n1, n2, n3 = self.forces(x, u)
        m, g = self.m, self.g
        qs_c = dynamic_pressure(x[1], V) * self.S * self.cbar
        sv = (abs(thrust) + abs(drag)) / m + g * abs(math.sin(gamma))
        sgam = (abs(lift) + abs(thrust * math.sin(a))) / (m * V) + g / V
        sq = (abs(self.zT * thrust) + qs_c * (abs(self.CM_0) + abs(self.CM_a * a))) / self.Iyy
        out = [sv, abs(V), sgam, abs(Q) + 1e-300, sq]
        for i, n in enumerate((n1, n2, n3)):
            w = (self.omega1, self.omega2, self.omega3)[i]
            e, d = x[5 + 2 * i], x[6 + 2 * i]
            out += [abs(d) + 1e-300, abs(n) + w * w * abs(e) + 2 * w * abs(d) + 1e-300]
        return tuple(out)
