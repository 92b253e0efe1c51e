"""The robust adaptive inner-loop controller of the seed, eqs. (3)-(4).

Control law (3), certainty equivalence on the design model (2):

    Phi   = [-k_V V~ - th1^T Psi1 + V_ref_dot] / (th1^T B1)
    delta = B_a^-1 [-k_gamma gamma~ - th2^T Psi2(x, Phi) + gamma_cmd_dot;
                    -k_Q     Q~     - th3^T Psi3(x, Phi) + Q_cmd_dot]

with th_i the estimates, B_a = [th2^T B2; th3^T B3], and the commanded
trajectories (reading-the-paper.md, point 1)

    gamma_cmd = gamma_ref - k_h (h - h_ref) / V_ref
    Q_cmd     = -k_theta (theta - theta_ref) + Q_ref
    gamma_ref = h_ref_dot / V_ref,  theta_ref = alpha_ref + gamma_ref,
    Q_ref = theta_ref_dot.

Update laws (4): th_i_dot = Proj{Gamma_i [Psi_i + B_i u] e_i + v_i}, with
e = (V~, gamma~, Q~) and v3 = 0. Gamma_i is diagonal (a tuple of its entries).

Projection (the seed asks for a "smooth parameter projection onto convex sets
Theta_i"): each Theta_i is a box around the nominal parameters, and the
operator is the Pomet-Praly / Lavretsky projection (Pomet & Praly, IEEE TAC
37(6), 1992; Lavretsky & Wise, Robust and Adaptive Control, Springer 2013,
Sec. 11.4), applied component by component, which is exact for a box and a
diagonal Gamma:

    f_j = ((1 + eps) d_j^2 - r_j^2) / (eps r_j^2),   d_j = th_j - c_j,
    Proj_j(y) = y_j (1 - f_j)   if f_j > 0 and y_j d_j > 0,   else y_j.

f_j = 0 on the inner box |d_j| = r_j / sqrt(1 + eps), f_j = 1 on the box
|d_j| = r_j, where the outward rate vanishes. The operator is continuous and
locally Lipschitz (not C^1), keeps th_j in the box, and for a true parameter in
the inner box gives (th - th_hat)^T Gamma^-1 (Proj(y) - y) >= 0: the three
properties the seed's Lyapunov argument uses ("the properties of the smooth
parameter projection").

Plain floats and tuples: this runs every communication step.
"""
from __future__ import annotations

from typing import NamedTuple

from .design_model import dot, regressors


class Box(NamedTuple):
    """Theta_i = {th : |th_j - center_j| <= half_width_j}; eps: boundary-layer width."""
    center: tuple[float, ...]
    half_width: tuple[float, ...]
    eps: float


def box_around(nominal, relative: float, eps: float) -> Box:
    """The box nominal_j (1 +- relative) (every nominal component is nonzero)."""
    if any(v == 0.0 for v in nominal):
        raise ValueError("box_around needs nonzero nominal components")
    return Box(tuple(nominal), tuple(relative * abs(v) for v in nominal), eps)


def project(theta_hat, y, box: Box) -> tuple[float, ...]:
    """Proj_{theta_hat in box}(y), component by component (module docstring)."""
    eps = box.eps
    out = []
    for th, yj, c, r in zip(theta_hat, y, box.center, box.half_width):
        d = th - c
        if yj * d > 0.0:
            f = ((1.0 + eps) * d * d - r * r) / (eps * r * r)
            if f > 0.0:
                yj *= 1.0 - f
        out.append(yj)
    return tuple(out)


def clip_to(theta_hat, box: Box) -> tuple[float, ...]:
    """theta_hat clipped into the box (guards a finite integration step only)."""
    return tuple(min(max(th, c - r), c + r)
                 for th, c, r in zip(theta_hat, box.center, box.half_width))


def adaptation_rate(theta_hat, regressor, error: float, gamma, v, box: Box):
    """Proj{Gamma [Psi + B u] e + v}: one line of the update law (4)."""
    if v is None:
        y = [g * r * error for g, r in zip(gamma, regressor)]
    else:
        y = [g * r * error + vj for g, r, vj in zip(gamma, regressor, v)]
    return project(theta_hat, y, box)


# --- velocity loop -----------------------------------------------------------
def phi_from_regressors(theta1_hat, psi1, b1, V: float, V_ref: float, V_ref_dot: float,
                        k_V: float) -> float:
    """First line of (3) from precomputed Psi1, B1."""
    return (-k_V * (V - V_ref) - dot(theta1_hat, psi1) + V_ref_dot) / dot(theta1_hat, b1)


def phi_command(theta1_hat, x, V_ref: float, V_ref_dot: float, k_V: float) -> float:
    """Phi of eq. (3), first line, at plant state x = (V, h, gamma, theta, Q, ...)."""
    psi1, b1 = regressors(x, 0.0)[:2]  # Psi1, B1 do not depend on Phi
    return phi_from_regressors(theta1_hat, psi1, b1, x[0], V_ref, V_ref_dot, k_V)


def theta1_rate(theta1_hat, x, phi: float, V_ref: float, gamma1, v1, theta1_set: Box):
    """d theta1_hat/dt of eq. (4): Proj{Gamma1 [B1 Phi + Psi1] V~ + v1}.

    phi is the fuel ratio applied to the plant; gamma1 the diagonal of Gamma1;
    v1 the guidance's tuning input (a tuple, or None for zero).
    """
    psi1, b1 = regressors(x, phi)[:2]
    reg = tuple(p + b * phi for p, b in zip(psi1, b1))
    return adaptation_rate(theta1_hat, reg, x[0] - V_ref, gamma1, v1, theta1_set)
