"""The plant's communication step as one compiled kernel (hypersonic.compiled).

`held_step` is plant.held_input_step's integrator (its docstring and the
module docstring of plant.py say what it integrates and how) written in the
subset of Python numba compiles: the vehicle's coefficients come in one flat
float array (hypersonic.compiled.pack), in the order of COEFFICIENTS, with the atmosphere's
constants after them, so that the compiled code depends on nothing but its
arguments (numba's cache knows only this file). The operations are those of
the Python step in the same order, so the compiled and the Python runs of this
source agree bit for bit (tests/test_kernels.py).
"""
from __future__ import annotations

import math

from ..compiled import kernel

# The vehicle's coefficients the step reads, in the order of held_step's unpack
# (tests/test_kernels.py checks the two agree); then the atmosphere's constants.
COEFFICIENTS = (
    "CT_Phi_a3", "CT_a3", "CT_Phi_a2", "CT_a2", "CT_Phi_a", "CT_a", "CT_Phi_0", "CT_0",
    "CL_a", "CL_0", "CL_dc", "CL_de", "CM_a2", "CM_a", "CM_0", "CM_dc", "CM_de",
    "CD_a2", "CD_a", "CD_0", "CD_dc2", "CD_dc", "CD_de2", "CD_de",
    "S", "cbar", "zT", "m", "g", "Iyy",
    "CL_eta1", "CL_eta2", "CL_eta3", "CM_eta1", "CM_eta2", "CM_eta3",
    "N1_a2", "N1_a", "N1_0", "N1_dc", "N1_de", "N1_eta",
    "N2_a2", "N2_a", "N2_0", "N2_dc", "N2_de", "N2_eta",
    "N3_a2", "N3_a", "N3_0", "N3_dc", "N3_de", "N3_eta",
    "omega1", "zeta1", "omega2", "zeta2", "omega3", "zeta3")
ATMOSPHERE = ("RHO0", "H0", "HS")  # hypersonic.vehicle.atmosphere's, appended


@kernel("UniTuple(float64, 4)(float64, float64, float64)", memo=True)
def propagator(omega, zeta, tau):
    """exp(L tau) of a bending mode's free dynamics, row-major (plant.modal_propagator,
    which checks 0 <= zeta < 1; pack() calls it for every mode)."""
    sigma, wd = zeta * omega, omega * math.sqrt(1.0 - zeta * zeta)
    ex, c, s = math.exp(-sigma * tau), math.cos(wd * tau), math.sin(wd * tau)
    return (ex * (c + sigma / wd * s), ex * s / wd, -ex * omega * omega / wd * s,
            ex * (c - sigma / wd * s))


@kernel("UniTuple(float64, 11)(float64[::1], UniTuple(float64, 11), float64, float64,"
        " float64, float64, int64, boolean)")
def held_step(c, x, phi, dc, de, h, n, flexible):
    """x after n substeps of h of eq. (1) with (Phi, delta_c, delta_e) held."""
    (CT_Phi_a3, CT_a3, CT_Phi_a2, CT_a2, CT_Phi_a, CT_a, CT_Phi_0, CT_0,
     CL_a, CL_0, CL_dc, CL_de, CM_a2, CM_a, CM_0, CM_dc, CM_de,
     CD_a2, CD_a, CD_0, CD_dc2, CD_dc, CD_de2, CD_de,
     S, cbar, zT, m, g, iyy,
     cl1, cl2, cl3, cm1, cm2, cm3,
     N1_a2, N1_a, N1_0, N1_dc, N1_de, N1_eta,
     N2_a2, N2_a, N2_0, N2_dc, N2_de, N2_eta,
     N3_a2, N3_a, N3_0, N3_dc, N3_de, N3_eta,
     omega1, zeta1, omega2, zeta2, omega3, zeta3,
     rho0, h0, hs) = c
    # with u held, CT_Phi(a) Phi + CT(a) is one cubic in a, and the deflection
    # terms of C_L, C_M, C_D and N_i are constants
    t3 = CT_Phi_a3 * phi + CT_a3
    t2 = CT_Phi_a2 * phi + CT_a2
    t1 = CT_Phi_a * phi + CT_a
    t0 = CT_Phi_0 * phi + CT_0
    cl_u = CL_0 + CL_dc * dc + CL_de * de
    cm_u = CM_0 + CM_dc * dc + CM_de * de
    cd_u = CD_0 + (CD_dc2 * dc + CD_dc) * dc + (CD_de2 * de + CD_de) * de
    half_rho = 0.5 * rho0
    exp, sin, cos = math.exp, math.sin, math.cos
    hh, h6 = 0.5 * h, h / 6.0
    V, alt, gm, th, Q, e1, d1, e2, d2, e3, d3 = x
    if not flexible:
        def rigid(V, alt, gm, th, Q):
            a = th - gm
            qs = half_rho * exp(-(alt - h0) / hs) * V * V * S
            thrust = qs * (((t3 * a + t2) * a + t1) * a + t0)
            sg = sin(gm)
            return ((thrust * cos(a) - qs * ((CD_a2 * a + CD_a) * a + cd_u)) / m - g * sg,
                    V * sg,
                    (qs * (CL_a * a + cl_u) + thrust * sin(a)) / (m * V) - g * cos(gm) / V,
                    Q,
                    (zT * thrust + qs * cbar * ((CM_a2 * a + CM_a) * a + cm_u)) / iyy)

        for _ in range(n):
            a0, a1, a2, a3, a4 = rigid(V, alt, gm, th, Q)
            b0, b1, b2, b3, b4 = rigid(V + hh * a0, alt + hh * a1, gm + hh * a2,
                                       th + hh * a3, Q + hh * a4)
            c0, c1, c2, c3, c4 = rigid(V + hh * b0, alt + hh * b1, gm + hh * b2,
                                       th + hh * b3, Q + hh * b4)
            k0, k1, k2, k3, k4 = rigid(V + h * c0, alt + h * c1, gm + h * c2,
                                       th + h * c3, Q + h * c4)
            V += h6 * (a0 + 2.0 * (b0 + c0) + k0)
            alt += h6 * (a1 + 2.0 * (b1 + c1) + k1)
            gm += h6 * (a2 + 2.0 * (b2 + c2) + k2)
            th += h6 * (a3 + 2.0 * (b3 + c3) + k3)
            Q += h6 * (a4 + 2.0 * (b4 + c4) + k4)
        return (V, alt, gm, th, Q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    n1_u = N1_0 + N1_dc * dc + N1_de * de
    n2_u = N2_0 + N2_dc * dc + N2_de * de
    n3_u = N3_0 + N3_dc * dc + N3_de * de
    # exp(L h/2) and exp(L h) of each mode's free dynamics (e' = d, d' = -w^2 e - 2 z w d)
    p00, p01, _, p11 = propagator(omega1, zeta1, 0.5 * h)
    q00, q01, q10, q11 = propagator(omega1, zeta1, h)
    r00, r01, _, r11 = propagator(omega2, zeta2, 0.5 * h)
    s00, s01, s10, s11 = propagator(omega2, zeta2, h)
    u00, u01, _, u11 = propagator(omega3, zeta3, 0.5 * h)
    w00, w01, w10, w11 = propagator(omega3, zeta3, h)

    def flex(V, alt, gm, th, Q, e1, e2, e3):
        a = th - gm
        aa = a * a
        qs = half_rho * exp(-(alt - h0) / hs) * V * V * S
        thrust = qs * (((t3 * a + t2) * a + t1) * a + t0)
        sg = sin(gm)
        lift = qs * (CL_a * a + cl_u + cl1 * e1 + cl2 * e2 + cl3 * e3)
        cm = (CM_a2 * a + CM_a) * a + cm_u + cm1 * e1 + cm2 * e2 + cm3 * e3
        return ((thrust * cos(a) - qs * ((CD_a2 * a + CD_a) * a + cd_u)) / m - g * sg,
                V * sg,
                (lift + thrust * sin(a)) / (m * V) - g * cos(gm) / V,
                Q,
                (zT * thrust + qs * cbar * cm) / iyy,
                qs * (N1_a2 * aa + N1_a * a + n1_u + N1_eta * e1),
                qs * (N2_a2 * aa + N2_a * a + n2_u + N2_eta * e2),
                qs * (N3_a2 * aa + N3_a * a + n3_u + N3_eta * e3))

    w1s, w2s, w3s = omega1 * omega1, omega2 * omega2, omega3 * omega3
    for _ in range(n):
        a0, a1, a2, a3, a4, F1, G1, H1 = flex(V, alt, gm, th, Q, e1, e2, e3)
        # modes about their static deflection under the stage-1 forcing (exact for a
        # constant forcing); integrating factor for the rest, whose forcing is the
        # change of the forcing over the substep (zero at stage 1)
        p1, p2, p3 = F1 / w1s, G1 / w2s, H1 / w3s
        x1, x2, x3 = e1 - p1, e2 - p2, e3 - p3
        Ae1 = p00 * x1 + p01 * d1 + p1
        Ae2 = r00 * x2 + r01 * d2 + p2
        Ae3 = u00 * x3 + u01 * d3 + p3
        b0, b1, b2, b3, b4, F2, G2, H2 = flex(
            V + hh * a0, alt + hh * a1, gm + hh * a2, th + hh * a3, Q + hh * a4, Ae1, Ae2, Ae3)
        c0, c1, c2, c3, c4, F3, G3, H3 = flex(
            V + hh * b0, alt + hh * b1, gm + hh * b2, th + hh * b3, Q + hh * b4, Ae1, Ae2, Ae3)
        Be1, Be2, Be3 = q00 * x1 + q01 * d1, s00 * x2 + s01 * d2, w00 * x3 + w01 * d3
        k0, k1, k2, k3, k4, F4, G4, H4 = flex(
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

