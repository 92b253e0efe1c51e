"""Property test: the design model (2) reproduces the plant's rigid-body rates."""

import pytest
from hypothesis import given, settings, strategies as st

from hypersonic import params
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.laws.design_model import P1, P2, P3, rigid_rates, theta_true
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG

groups = st.fixed_dictionaries({g: st.floats(0.9, 1.1) for g in params.GROUPS if g != "surface_drag"})


@settings(max_examples=300, deadline=None)
@given(V=st.floats(7500, 11000), qbar=st.floats(182.5, 2200), gamma=st.floats(-3 * DEG, 3 * DEG),
       alpha=st.floats(-5 * DEG, 5 * DEG), Q=st.floats(-10 * DEG, 10 * DEG),
       phi=st.floats(0.05, 1.5), dc=st.floats(-20 * DEG, 20 * DEG), de=st.floats(-20 * DEG, 20 * DEG),
       multipliers=groups)
def test_design_model_equals_rigid_plant(V, qbar, gamma, alpha, Q, phi, dc, de, multipliers):
    values = params.perturbed(multipliers)
    x = (V, altitude(qbar, V), gamma, gamma + alpha, Q) + (0.0,) * 6
    u = (phi, dc, de)
    f = Vehicle(values, flexible=False).derivatives(x, u)
    s = Vehicle(values, flexible=False).derivative_scales(x, u)
    r = rigid_rates(theta_true(values), x, u)
    for got, want, scale in zip(r, (f[0], f[2], f[4]), (s[0], s[2], s[4])):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-9 * scale)


def test_parameter_vector_sizes():
    t1, t2, t3 = theta_true(params.perturbed())
    assert (len(t1), len(t2), len(t3)) == (P1, P2, P3) == (12, 13, 13)
