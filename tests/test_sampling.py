"""The sampled-data design (hypersonic.laws.sampling): the age of an input and the
one-step predictions of the measured state and of the reference."""

import math

import pytest

from hypersonic.laws import controller as law
from hypersonic.params import DEG
from hypersonic.vehicle.plant import VehicleSystem
from hypersonic.laws.sampling import (AGE_TOL, MAX_AGE_STEPS, StaleInput, input_age,
                                 predict_measured, predict_reference)


@pytest.mark.parametrize("t, dt, t_sample, age", [
    (0.0, 0.02, 0.02, 0.0),            # the producer stepped first (Gauss-Seidel)
    (1.0, 0.02, 1.0, 0.02),            # Jacobi: sampled at the step's start
    (1.0, 0.02, 1.02 + 1e-12, 0.0),    # rounding of the hosts' time arithmetic
    (1.0, 0.02, 0.96, 0.06),           # a producer stepped at three times the step
    (1.0, 0.02, -1.0, 0.02),           # before the start: unknown, FMI's doStep semantics
])
def test_input_age(t, dt, t_sample, age):
    assert input_age(t, dt, t_sample, 0.0) == pytest.approx(age, abs=AGE_TOL * dt)


@pytest.mark.parametrize("t_sample", [1.03, 1.0 - MAX_AGE_STEPS * 0.02 - 0.001])
def test_input_age_refuses_a_future_or_ancient_sample(t_sample):
    with pytest.raises(StaleInput, match="sample time"):
        input_age(1.0, 0.02, t_sample, 0.0)


def _climbing_vehicle():
    """The nominal vehicle at the seed's initial trim, with more fuel than trim and
    the elevator moved: every rate of the rigid state nonzero."""
    system, trim = VehicleSystem.trimmed(9000.0, 1800.0, 2.0 * DEG, flexible=False)
    u = (trim.Phi + 0.3, trim.delta_c, trim.delta_e + 0.2 * DEG)
    system.step(u, 0.5)     # leave the trim: gamma, Q, V_dot all away from zero
    return system, u


def test_prediction_error_is_second_order_in_the_step():
    """predict_measured with the nominal parameters against the plant itself: the
    error of V and h over one step falls like tau^2 (halving tau quarters it)."""
    errors = []
    for tau in (0.04, 0.02, 0.01):
        system, u = _climbing_vehicle()
        x0 = tuple(system.measure(u)[n] for n in ("V", "h", "gamma", "theta", "Q"))
        system.step(u, tau)
        x1 = tuple(system.measure(u)[n] for n in ("V", "h", "gamma", "theta", "Q"))
        p = predict_measured(x0, law.NOMINAL[0], law.NOMINAL[1], u, tau)
        errors.append([abs(a - b) for a, b in zip(p, x1)])
        # against holding the stale sample, the prediction is far better
        assert abs(p[0] - x1[0]) < 0.05 * abs(x0[0] - x1[0])
    for i in (0, 1, 2):  # V, h, gamma
        assert errors[1][i] < 0.3 * errors[0][i] and errors[2][i] < 0.3 * errors[1][i], (i, errors)


def test_reference_prediction_is_exact_for_polynomials():
    """Each signal is a polynomial of the degree of the derivatives it carries: the
    Taylor step is then exact."""
    def signals(t):
        v = (1.0 + 2.0 * t + 1.5 * t * t, 2.0 + 3.0 * t, 3.0)
        h = (5.0 - t + 0.5 * t * t + t ** 3 / 3.0, -1.0 + t + t * t, 1.0 + 2.0 * t, 2.0)
        a = (0.1 + 0.2 * t - 0.05 * t * t, 0.2 - 0.1 * t, -0.1)
        return v + h + a
    for t0, tau in ((0.0, 0.02), (3.0, 0.5)):
        assert predict_reference(signals(t0), tau) == pytest.approx(signals(t0 + tau), rel=1e-12)


def test_altitude_prediction_takes_the_midpoint_of_V_sin_gamma():
    """h is predicted by the midpoint rule of h_dot = V sin(gamma) along the design
    model's constant rates: against the exact integral its error is third order,
    far below the second-order error of an end-point V (`V + tau V_dot` in place of
    `V + 0.5 tau V_dot`, a mutation this test kills) or a start-point gamma."""
    from hypersonic.laws.design_model import dot, regressors

    x = (9500.0, 95000.0, 0.05, 0.05 + 2.0 * DEG, 0.01)   # climbing at 0.05 rad
    u = (0.4, -0.6 * DEG, 12.0 * DEG)
    th1, th2 = law.NOMINAL[0], law.NOMINAL[1]
    psi1, b1, psi2, b2c, b2e = regressors(x, u[0])[:5]
    V_dot = dot(th1, psi1) + dot(th1, b1) * u[0]
    gamma_dot = dot(th2, psi2) + dot(th2, b2c) * u[1] + dot(th2, b2e) * u[2]
    assert abs(V_dot) > 1.0 and gamma_dot != 0.0
    errors = []
    for tau in (0.04, 0.02):
        # the integral of (V + V_dot s) sin(gamma + gamma_dot s) over [0, tau], closed form
        c, g1, g0 = gamma_dot, x[2] + gamma_dot * tau, x[2]
        exact = x[1] + (x[0] * (math.cos(g0) - math.cos(g1)) / c
                        + V_dot * ((math.sin(g1) - math.sin(g0)) / (c * c) - tau * math.cos(g1) / c))
        h = predict_measured(x, th1, th2, u, tau)[1]
        errors.append(abs(h - exact))
        end_point_error = 0.5 * tau * tau * abs(V_dot * math.sin(x[2]))
        assert errors[-1] < 0.02 * end_point_error, (tau, errors[-1], end_point_error)
    assert errors[1] < 0.2 * errors[0] + 1e-9     # third order: halving tau gives 1/8
