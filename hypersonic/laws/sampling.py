"""The sampled-data design: how old an input is, and how it is brought up to date.

Every component's outputs at the communication point t_k+1 are meant for
t_k+1: the controller's law (3) at t_k+1 pairs the plant's state with the
guidance's reference of t_k+1, and the guidance chooses that reference so that
law (3) there stays inside the barrier. What a component receives before its
doStep(t_k, dt) depends on who runs it:

- Gauss-Seidel, producer stepped first: the producer's outputs of t_k+1;
- Gauss-Seidel, producer stepped later, or Jacobi (every FMI host's default):
  the producer's outputs of t_k.

The plant and the guidance therefore publish the time of their outputs (t_x,
t_ref), and a consumer computes the age of what it holds (input_age) and, when
the inputs are a step old, predicts them to t_k+1: the measured state by the
design model (2) (predict_measured), the reference by its own derivatives
(predict_reference). docs/guidance.md, "Sampled data", gives the schedule
table and why the bounds on Phi then hold in each schedule.

Plain floats and tuples: this runs on every communication step.
"""
from __future__ import annotations

import math

from .design_model import dot, regressors

# |age| below AGE_TOL steps is rounding in the hosts' time arithmetic (chosen);
# ages up to MAX_AGE_STEPS steps are accepted (chosen: a producer stepped at a
# multiple of the consumer's step).
AGE_TOL, MAX_AGE_STEPS = 1e-6, 8.0
# Start value of a sample-time input (chosen): any time before the start time means
# "unknown" (the input is not connected); -1 rather than NaN, which some XML
# readers refuse as a start value.
UNKNOWN_TIME = -1.0


class StaleInput(ValueError):
    """A sample time that is neither a past communication point nor unknown."""


def input_age(t: float, dt: float, t_sample: float, start_time: float) -> float:
    """How long before t + dt (the end of this step) an input was sampled.

    0 for a producer stepped first (Gauss-Seidel), dt under Jacobi. A sample
    time before the start time means "unknown" (the input carrying it is not
    connected and holds its start value): the inputs are then taken as sampled
    at the step's start, as FMI's doStep defines, and the age is dt. Raises
    StaleInput for a time after the step or older than MAX_AGE_STEPS steps.
    """
    age = t + dt - t_sample
    if -AGE_TOL * dt <= age <= AGE_TOL * dt:
        return 0.0
    if 0.0 < age <= MAX_AGE_STEPS * dt:
        return age
    if t_sample < start_time:
        return dt
    raise StaleInput(f"sample time {t_sample!r} is not in [t + dt - {MAX_AGE_STEPS:g} dt, "
                     f"t + dt] (t = {t:.6g} s, dt = {dt:g} s)")


def predict_measured(x, theta1_hat, theta2_hat, u, tau: float) -> tuple:
    """x = (V, h, gamma, theta, Q) sampled tau seconds ago, advanced to now.

    The design model (2) with the estimates and the inputs u = (Phi, delta_c,
    delta_e) that the plant held over the interval, one explicit step: V and
    gamma by their model rates, h by the midpoint of V sin(gamma), theta by Q;
    Q is held (theta3 is not an input of the guidance, and the controller and
    the guidance must predict alike). Its error is O(tau^2) plus tau times the
    design model's error in the rates (docs/guidance.md measures both).
    """
    V, h, gamma, theta, Q = x[0], x[1], x[2], x[3], x[4]
    phi, dc, de = u
    psi1, b1, psi2, b2c, b2e = regressors(x, phi)[:5]
    V_dot = dot(theta1_hat, psi1) + dot(theta1_hat, b1) * phi
    gamma_dot = dot(theta2_hat, psi2) + dot(theta2_hat, b2c) * dc + dot(theta2_hat, b2e) * de
    h_dot = (V + 0.5 * tau * V_dot) * math.sin(gamma + 0.5 * tau * gamma_dot)
    return (V + tau * V_dot, h + tau * h_dot, gamma + tau * gamma_dot, theta + tau * Q, Q)


def predict_reference(r, tau: float) -> tuple:
    """reference.SIGNALS sampled tau seconds ago, advanced to now by their Taylor
    series in the derivatives they carry (the highest one held)."""
    v, v1, v2, h, h1, h2, h3, a, a1, a2 = r
    t2 = 0.5 * tau * tau
    t3 = t2 * tau / 3.0
    return (v + tau * v1 + t2 * v2, v1 + tau * v2, v2,
            h + tau * h1 + t2 * h2 + t3 * h3, h1 + tau * h2 + t2 * h3, h2 + tau * h3, h3,
            a + tau * a1 + t2 * a2, a1 + tau * a2, a2)
