"""Tests of hypersonic.vehicle.atmosphere: USSA 1976 against `ambiance`, and the
exponential dynamic-pressure law (inverse, derivatives)."""

import pytest
from hypothesis import given, strategies as st

from hypersonic.vehicle import atmosphere as A

FT = 0.3048
ALTITUDES_M = [0.0, 5000.0, 11000.0, 15000.0, 20000.0, 25908.0, 32000.0,
               36000.0, 41148.0, 47000.0, 50000.0, 60000.0, 71000.0, 80000.0]


@pytest.mark.parametrize("z_m", ALTITUDES_M)
def test_temperature_matches_ambiance(z_m):
    ambiance = pytest.importorskip("ambiance")
    ref = ambiance.Atmosphere(z_m)
    assert A.temperature(z_m / FT) / 1.8 == pytest.approx(float(ref.temperature[0]), rel=1e-6)


@pytest.mark.parametrize("z_m", ALTITUDES_M)
def test_speed_of_sound_matches_ambiance(z_m):
    ambiance = pytest.importorskip("ambiance")
    ref = ambiance.Atmosphere(z_m)
    # R = 1716.49 ft lbf/(slug R) vs ambiance's 287.05287 J/(kg K): ~2e-5 apart.
    assert A.speed_of_sound(z_m / FT) * FT == pytest.approx(float(ref.speed_of_sound[0]), rel=1e-4)


def test_standard_values():
    # USSA 1976: 216.65 K in the tropopause layer, 288.15 K at sea level.
    assert A.temperature(0.0) == pytest.approx(288.15 * 1.8)
    assert A.temperature(20000.0 / FT) == pytest.approx(216.65 * 1.8, rel=1e-3)
    assert A.speed_of_sound(0.0) == pytest.approx(1116.45, rel=1e-4)  # ft/s


def test_outside_range_raises():
    with pytest.raises(ValueError):
        A.temperature(90000.0 / FT)


def test_climb_endpoints_match_seed():
    # Seed Sec. V: qbar = 1800 psf, 9000 -> 10500 ft/s is about 94,000 -> 100,500 ft.
    assert A.altitude(1800.0, 9000.0) == pytest.approx(94000.0, abs=500.0)
    assert A.altitude(1800.0, 10500.0) == pytest.approx(100500.0, abs=500.0)


def test_qbar_at_reference():
    assert A.qbar(A.H0, 1000.0) == pytest.approx(0.5 * A.RHO0 * 1.0e6)


@pytest.mark.parametrize("h,V", [(85000.0, 7500.0), (100000.0, 10000.0), (130000.0, 11000.0)])
def test_derivatives_vs_finite_differences(h, V):
    dh, dV = 1.0, 0.01
    fd_h = (A.qbar(h + dh, V) - A.qbar(h - dh, V)) / (2 * dh)
    fd_V = (A.qbar(h, V + dV) - A.qbar(h, V - dV)) / (2 * dV)
    assert A.dqbar_dh(h, V) == pytest.approx(fd_h, rel=1e-7)
    assert A.dqbar_dV(h, V) == pytest.approx(fd_V, rel=1e-7)


@given(st.floats(80000.0, 140000.0), st.floats(7000.0, 12000.0))
def test_altitude_inverts_qbar(h, V):
    assert A.altitude(A.qbar(h, V), V) == pytest.approx(h, abs=1e-6)


@given(st.floats(100.0, 3000.0), st.floats(7000.0, 12000.0))
def test_qbar_inverts_altitude(q, V):
    assert A.qbar(A.altitude(q, V), V) == pytest.approx(q, rel=1e-12)


def test_mach_in_table_range():
    h = A.altitude(1800.0, 9000.0)
    assert 8.5 < A.mach(9000.0, h) < 9.5
    assert A.mach(1000.0, 0.0) == pytest.approx(1000.0 / A.speed_of_sound(0.0))
