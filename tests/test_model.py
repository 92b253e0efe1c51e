"""The eq. (1) model: structure, rigid limit, group multipliers."""
import math

import pytest
from hypothesis import given, settings, strategies as st

from hypersonic import params
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG


angles = st.floats(-5 * DEG, 5 * DEG)


@st.composite
def states(draw):
    V = draw(st.floats(7500, 11000))
    h = altitude(draw(st.floats(200, 2200)), V)
    gamma = draw(st.floats(-3 * DEG, 3 * DEG))
    theta = gamma + draw(angles)
    eta = [draw(st.floats(-2, 2)) for _ in range(6)]
    return (V, h, gamma, theta, draw(st.floats(-0.1, 0.1)), *eta)


inputs = st.tuples(st.floats(0.05, 1.5), st.floats(-20 * DEG, 20 * DEG), st.floats(-20 * DEG, 20 * DEG))


@settings(max_examples=200, deadline=None)
@given(states(), inputs)
def test_kinematics(x, u):
    f = Vehicle().derivatives(x, u)
    assert f[1] == pytest.approx(x[0] * math.sin(x[2]))
    assert f[3] == x[4]
    assert (f[5], f[7], f[9]) == (x[6], x[8], x[10])


@settings(max_examples=200, deadline=None)
@given(states(), inputs)
def test_rigid_vehicle_ignores_bending_and_freezes_modes(x, u):
    rigid = Vehicle(flexible=False)
    x0 = x[:5] + (0.0,) * 6
    f, f0 = rigid.derivatives(x, u), rigid.derivatives(x0, u)
    assert f == f0
    assert f[5:] == (0.0,) * 6


@settings(max_examples=100, deadline=None)
@given(states(), inputs)
def test_thrust_is_affine_in_phi(x, u):
    v = Vehicle()
    t = [v.forces(x, (phi, u[1], u[2]))[2] for phi in (0.2, 0.5, 0.8)]
    assert t[2] - t[1] == pytest.approx(t[1] - t[0], rel=1e-9, abs=1e-6)


def test_thrust_coefficients_reproduce_parker_fit_at_his_trim_qbar():
    # T = qbar S [CT_Phi Phi + CT] with qbar S = 34000 lbf/ft must equal Parker's b_i fit
    v = Vehicle()
    a, phi = 0.03, 0.4
    parker = ((-3.7693e5 * phi - 3.7225e4) * a ** 3 + (2.6814e4 * phi - 1.7277e4) * a ** 2
              + (3.5542e4 * phi - 2.4216e3) * a + (6.3785e3 * phi - 1.0090e2))
    ct_phi, ct = v.thrust_coefficients(a)
    assert 34000.0 * (ct_phi * phi + ct) == pytest.approx(parker, rel=1e-12)


def test_multipliers_scale_groups():
    base = params.perturbed()
    more = params.perturbed({"thrust": 1.1, "mass": 0.9})
    assert more["CT_Phi_0"] == pytest.approx(1.1 * base["CT_Phi_0"])
    assert more["m"] == pytest.approx(0.9 * base["m"])
    assert more["CL_a"] == base["CL_a"]
    with pytest.raises(KeyError, match="unknown coefficient group"):
        params.perturbed({"thrusts": 1.0})


def test_every_parameter_names_a_known_source():
    known = {"parker2007", "derived", "quoted", "chosen", "ussa1976", "textbook", "seed"}
    for name, p in params.TABLE.items():
        assert p.source in known, name
        if p.chosen:
            assert p.note, f"chosen parameter {name} must say why"
