"""Tests of hypersonic.vehicle.gasdynamics against printed tables (gamma = 1.4).

Table values: Anderson, Modern Compressible Flow (3rd ed.), Appendix A
(isentropic), Appendix B (normal shock), Appendix C (Rayleigh flow), and
NACA Report 1135 (Ames Research Staff, 1953), Chart 2 / Table II (oblique
shock, weak solution). Tables print 4 significant figures; tolerances reflect that.
"""
import math

import pytest
from hypothesis import given, strategies as st

from hypersonic.vehicle import gasdynamics as G
from hypersonic.params import DEG


# Anderson MCF App. B: M1, M2, p2/p1, T2/T1, p02/p01
NORMAL_SHOCK = [
    (2.0, 0.5774, 4.500, 1.687, 0.7209),
    (3.0, 0.4752, 10.33, 2.679, 0.3283),
    (5.0, 0.4152, 29.00, 5.800, 0.06172),
]

# NACA 1135 oblique-shock table / chart, weak solution: M1, theta, beta [deg], M2
OBLIQUE_SHOCK = [
    (2.0, 10.0, 39.31, 1.640),
    (2.0, 20.0, 53.42, 1.210),
    (3.0, 10.0, 27.38, 2.505),
    (3.0, 20.0, 37.76, 1.994),
    (5.0, 10.0, 19.38, 3.999),
]

# Anderson MCF App. C (Rayleigh): M, T0/T0*, T/T*, p/p*
RAYLEIGH = [
    (0.5, 0.6914, 0.7901, 1.778),
    (2.0, 0.7934, 0.5289, 0.3636),
    (3.0, 0.6540, 0.2803, 0.1765),
]

# Anderson MCF App. A: M, T0/T, A/A*
ISENTROPIC = [
    (0.5, 1.050, 1.340),
    (2.0, 1.800, 1.688),
    (3.0, 2.800, 4.235),
    (5.0, 6.000, 25.00),
]


@pytest.mark.parametrize("M, m2, p, t, p0", NORMAL_SHOCK)
def test_normal_shock_table(M, m2, p, t, p0):
    assert G.normal_shock_m2(M) == pytest.approx(m2, rel=1e-3)
    assert G.normal_shock_p_ratio(M) == pytest.approx(p, rel=1e-3)
    assert G.normal_shock_t_ratio(M) == pytest.approx(t, rel=1e-3)
    assert G.normal_shock_p0_ratio(M) == pytest.approx(p0, rel=1e-3)


@pytest.mark.parametrize("M, theta, beta, m2", OBLIQUE_SHOCK)
def test_oblique_shock_table(M, theta, beta, m2):
    o = G.oblique_shock(M, theta * DEG)
    assert o["beta"] / DEG == pytest.approx(beta, abs=0.01)
    assert o["M2"] == pytest.approx(m2, rel=1e-3)


def test_oblique_shock_normal_component():
    # Anderson MCF Example 4.1 style: M = 3, theta = 20 deg, Mn1 = M sin(beta)
    o = G.oblique_shock(3.0, 20.0 * DEG)
    mn1 = 3.0 * math.sin(o["beta"])
    assert o["p_ratio"] == pytest.approx(G.normal_shock_p_ratio(mn1))
    assert o["p_ratio"] == pytest.approx(3.771, rel=1e-3)


def test_oblique_shock_limits():
    assert G.oblique_shock_beta(3.0, 0.0) == pytest.approx(math.asin(1.0 / 3.0))
    with pytest.raises(ValueError):
        G.oblique_shock_beta(2.0, 25.0 * DEG)  # max deflection at M = 2 is 22.97 deg
    # NACA 1135 Chart 2: detachment at M = 2 is 22.97 deg
    assert G.theta_max(2.0) / DEG == pytest.approx(22.97, abs=0.01)
    strong = G.oblique_shock_beta(2.0, 10.0 * DEG, weak=False)
    assert strong / DEG == pytest.approx(83.70, abs=0.05)


@given(st.floats(1.2, 20.0), st.floats(0.0, 1.0))
def test_beta_solves_theta_beta_m(M, frac):
    # any attached weak shock, up to detachment
    theta = frac * G.theta_max(M)
    beta = G.oblique_shock_beta(M, theta)
    assert G.theta_from_beta(M, beta) == pytest.approx(theta, abs=1e-10)
    assert math.asin(1.0 / M) - 1e-12 <= beta <= 0.5 * math.pi


@pytest.mark.parametrize("M, t0, t, p", RAYLEIGH)
def test_rayleigh_table(M, t0, t, p):
    assert G.rayleigh_t0_ratio(M) == pytest.approx(t0, rel=1e-3)
    assert G.rayleigh_t_ratio(M) == pytest.approx(t, rel=1e-3)
    assert G.rayleigh_p_ratio(M) == pytest.approx(p, rel=1e-3)


@given(st.floats(1.0, 30.0))
def test_rayleigh_inverse_supersonic(M):
    r = G.rayleigh_t0_ratio(M)
    assert G.rayleigh_mach_from_t0_ratio(r) == pytest.approx(M, rel=1e-6)


@given(st.floats(0.05, 1.0))
def test_rayleigh_inverse_subsonic(M):
    r = G.rayleigh_t0_ratio(M)
    assert G.rayleigh_mach_from_t0_ratio(r, supersonic=False) == pytest.approx(M, rel=1e-9)


@pytest.mark.parametrize("M, t0, a", ISENTROPIC)
def test_isentropic_table(M, t0, a):
    assert G.t0_over_t(M) == pytest.approx(t0, rel=1e-3)
    assert G.area_ratio(M) == pytest.approx(a, rel=1e-3)
    assert G.mach_from_area_ratio(a, supersonic=M > 1.0) == pytest.approx(M, rel=2e-3)


@given(st.floats(1.001, 15.0))
def test_area_ratio_inverse(M):
    assert G.mach_from_area_ratio(G.area_ratio(M)) == pytest.approx(M, rel=1e-9)
