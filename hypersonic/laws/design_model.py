"""The controller's design model: eq. (1) in the linear-in-parameters form (2).

    V_dot     = theta1^T Psi1(x) + theta1^T B1(x) Phi
    gamma_dot = theta2^T Psi2(x, Phi) + theta2^T B2(x) delta + P2(x) eta
    Q_dot     = theta3^T Psi3(x, Phi) + theta3^T B3(x) delta + P3(x) eta

with delta = (delta_c, delta_e). Derived from hypersonic.vehicle.model's forces: the
rigid-body part is reproduced exactly; P2 eta, P3 eta (the bending coupling
through CL_eta, CM_eta) are what the design model leaves out, and so is the
deflection drag when the plant's surface_drag multiplier is raised from 0.

The parameters are the physical coefficients grouped as they enter:
theta1 = S/m (CT_Phi_a3, CT_Phi_a2, CT_Phi_a, CT_Phi_0, CT_a3, CT_a2, CT_a, CT_0,
CD_a2, CD_a, CD_0), g;  theta2 = S/m (CL_a, CL_0, CL_dc, CL_de, CT_Phi_*, CT_*), g;
theta3 = zT S/Iyy (CT_Phi_*, CT_*), cbar S/Iyy (CM_a2, CM_a, CM_0, CM_dc, CM_de).
The seed writes Psi1(qbar, alpha); the gravity term -g sin(gamma) makes it
depend on gamma too, and g is kept as a (well-known) parameter so that the form
stays exactly (2).

Plain floats and tuples (this runs every control step).
"""
from __future__ import annotations

import math
import operator

from ..vehicle.atmosphere import qbar as dynamic_pressure

_CT_PHI = ("CT_Phi_a3", "CT_Phi_a2", "CT_Phi_a", "CT_Phi_0")
_CT = ("CT_a3", "CT_a2", "CT_a", "CT_0")

# The plant outputs the design model (and so law 3 and the guidance) reads: x.
RIGID_STATE = ("V", "h", "gamma", "theta", "Q")

THETA1 = _CT_PHI + _CT + ("CD_a2", "CD_a", "CD_0", "g")
THETA2 = ("CL_a", "CL_0", "CL_dc", "CL_de") + _CT_PHI + _CT + ("g",)
THETA3 = _CT_PHI + _CT + ("CM_a2", "CM_a", "CM_0", "CM_dc", "CM_de")
P1, P2, P3 = len(THETA1), len(THETA2), len(THETA3)
# Where the deflection columns of B2, B3 are nonzero (each has one entry: the
# parameter of that surface's lift or moment coefficient). The controller's hot
# path reads these entries instead of 13-term dot products with 12 zeros
# (controller.delta_from_parts; tests/test_controller.py checks both agree).
B2C_AT, B2E_AT = THETA2.index("CL_dc"), THETA2.index("CL_de")
B3C_AT, B3E_AT = THETA3.index("CM_dc"), THETA3.index("CM_de")


def theta_true(v: dict[str, float]) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """(theta1, theta2, theta3) of the vehicle whose coefficients are `v`."""
    s_m = v["S"] / v["m"]
    t1 = tuple(s_m * v[k] for k in THETA1[:-1]) + (v["g"],)
    t2 = tuple(s_m * v[k] for k in THETA2[:-1]) + (v["g"],)
    zt = v["zT"] * v["S"] / v["Iyy"]
    cs = v["cbar"] * v["S"] / v["Iyy"]
    t3 = tuple(zt * v[k] for k in THETA3[:8]) + tuple(cs * v[k] for k in THETA3[8:])
    return t1, t2, t3


def _powers(a: float) -> tuple[float, float, float, float]:
    aa = a * a
    return aa * a, aa, a, 1.0


def regressors(x, phi: float):
    """(Psi1, B1, Psi2, B2c, B2e, Psi3, B3c, B3e) at state x and fuel ratio phi.

    B2c, B2e (B3c, B3e) are the columns of B2 (B3) multiplying delta_c, delta_e.
    """
    return with_phi(regressor_parts(x), phi)


def regressor_parts(x):
    """What regressors() computes from the state alone (for with_phi)."""
    V, h, gamma, theta = x[0], x[1], x[2], x[3]
    a = theta - gamma
    q = dynamic_pressure(h, V)
    a3, a2, a1, _ = _powers(a)
    ca, sa = math.cos(a), math.sin(a)
    qc = q * ca
    # Written out element by element (the same products as a loop over the
    # powers of alpha, without building intermediate tuples: hot path).
    c3, c2, c1 = qc * a3, qc * a2, qc * a1
    psi1 = (0.0, 0.0, 0.0, 0.0, c3, c2, c1, qc * 1.0, -q * a * a, -q * a, -q, -math.sin(gamma))
    b1 = (c3, c2, c1, qc * 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    qv = q / V
    qvs = qv * sa
    psi2_head = (qv * a, qv, 0.0, 0.0)
    psi2_tail = (qvs * a3, qvs * a2, qvs * a1, qvs * 1.0, -math.cos(gamma) / V)
    b2c = (0.0, 0.0, qv, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    b2e = (0.0, 0.0, 0.0, qv, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    psi3_tail = (q * a3, q * a2, q * a1, q * 1.0, q * a * a, q * a, q, 0.0, 0.0)
    b3c = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, q, 0.0)
    b3e = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, q)
    return (psi1, b1, psi2_head, psi2_tail, b2c, b2e, psi3_tail, b3c, b3e, q, qvs, a3, a2, a1)


def with_phi(parts, phi: float):
    """regressors() from regressor_parts(x) at fuel ratio phi (Psi2, Psi3 carry the
    thrust terms, which are linear in phi)."""
    psi1, b1, psi2_head, psi2_tail, b2c, b2e, psi3_tail, b3c, b3e, q, qvs, a3, a2, a1 = parts
    qvsp = qvs * phi
    psi2 = psi2_head + (qvsp * a3, qvsp * a2, qvsp * a1, qvsp * 1.0) + psi2_tail
    qp = q * phi
    psi3 = (qp * a3, qp * a2, qp * a1, qp * 1.0) + psi3_tail
    return psi1, b1, psi2, b2c, b2e, psi3, b3c, b3e


# The deflection drag of Parker's vehicle, -qbar S/m C_D^delta(delta) in V_dot, which
# the seed's printed D leaves out. Optional in the controller's design model
# (InnerLoop(deflection_drag=...), the controller's and guidance's Boolean parameter
# deflection_drag, default off): a known term with the nominal coefficients, not
# adapted (theta1 and its regressor are unchanged).
SURFACE_DRAG = ("CD_dc2", "CD_dc", "CD_de2", "CD_de")


def deflection_drag_coefficients(v: dict[str, float]) -> tuple[float, float, float, float]:
    """S/m times (CD_dc2, CD_dc, CD_de2, CD_de) of the vehicle whose coefficients are v
    (the design model's nominal vehicle: params.perturbed({"surface_drag": 1}))."""
    s_m = v["S"] / v["m"]
    return tuple(s_m * v[k] for k in SURFACE_DRAG)


def deflection_drag_rate(q: float, delta, c) -> float:
    """-qbar S/m C_D^delta(delta): the deflection drag's part of V_dot [ft/s^2] at
    dynamic pressure q and delta = (delta_c, delta_e), c = deflection_drag_coefficients."""
    dc, de = delta[0], delta[1]
    return -q * ((c[0] * dc + c[1]) * dc + (c[2] * de + c[3]) * de)


def dot(a, b) -> float:
    """sum of a_i b_i, in order (map: the same sum as a generator, at C speed)."""
    return sum(map(operator.mul, a, b))


def rigid_rates(theta, x, u) -> tuple[float, float, float]:
    """(V_dot, gamma_dot, Q_dot) of the design model (2) without P eta terms."""
    t1, t2, t3 = theta
    phi, dc, de = u
    psi1, b1, psi2, b2c, b2e, psi3, b3c, b3e = regressors(x, phi)
    v_dot = dot(t1, psi1) + dot(t1, b1) * phi
    gamma_dot = dot(t2, psi2) + dot(t2, b2c) * dc + dot(t2, b2e) * de
    q_dot = dot(t3, psi3) + dot(t3, b3c) * dc + dot(t3, b3e) * de
    return v_dot, gamma_dot, q_dot
