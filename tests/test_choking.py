"""Tests of hypersonic.vehicle.choking: the first-principles thermal-choking limit."""
import itertools

import pytest

from hypersonic.vehicle import atmosphere as atm
from hypersonic.vehicle import choking as C
from hypersonic.vehicle import gasdynamics as gd
from hypersonic.vehicle import spline_fit
from hypersonic.params import DEG, ENVELOPE, PHI_0, PHI_1, TABLE

A_LO, A_HI = ENVELOPE["alpha"][:2]
Q_LO, Q_HI = ENVELOPE["qbar"][:2]
V_LO, V_HI = ENVELOPE["V"][:2]
ALPHAS = [A_LO + (A_HI - A_LO) * i / 4 for i in range(5)]
QBARS = [Q_LO, 500.0, 1000.0, 1800.0, Q_HI]
SPEEDS = [V_LO, 8250.0, 9000.0, 9750.0, 10500.0, V_HI]


def test_engine_constants_sourced():
    assert TABLE["tau1"].source == "quoted"
    assert TABLE["tau1"].value == pytest.approx(6.2 * DEG)
    assert TABLE["A2_A1"].chosen and TABLE["eta_c"].chosen
    assert TABLE["H_f"].value == pytest.approx(51500 * 778.169 * 32.174)
    assert C.CP == pytest.approx(6007.7, rel=1e-4)  # 3.5 R [ft lbf/(slug R)]


def test_design_point_calibration():
    # Seed's climb: qbar = 1800 psf, alpha = 2 deg, 9000 -> 10500 ft/s.
    lo = C.phi_ch_exact(2 * DEG, 1800.0, 9000.0)
    mid = C.phi_ch_exact(2 * DEG, 1800.0, 9750.0)
    hi = C.phi_ch_exact(2 * DEG, 1800.0, 10500.0)
    assert 0.45 <= lo <= 0.6
    assert lo < mid < hi


@pytest.mark.parametrize("a, q, v", list(itertools.product(ALPHAS, QBARS, SPEEDS)))
def test_started_and_positive_over_table_one(a, q, v):
    s = C.station_states(a, q, v)
    assert s["M2"] > 1.0  # supersonic combustor entry
    assert s["M1"] > s["M2"]  # the diffuser decelerates
    assert 0.0 < s["Phi_ch"] < PHI_1


def test_phi_ch_above_lower_limit_except_slow_high_alpha_corner():
    # Only the slow (7500 ft/s), high (qbar 182.5 psf, ~135,000 ft), alpha = 5 deg
    # corner dips (to ~0.049) below Table I's Phi_0 = 0.05.
    for a, q, v in itertools.product(ALPHAS, QBARS, SPEEDS):
        if not (a > 4 * DEG and v < 8000.0):
            assert C.phi_ch_exact(a, q, v) > PHI_0


def test_monotonic_in_speed_and_alpha():
    for a, q in itertools.product(ALPHAS, QBARS):
        vals = [C.phi_ch_exact(a, q, v) for v in SPEEDS]
        assert all(x < y for x, y in zip(vals, vals[1:]))
    for q, v in itertools.product(QBARS, SPEEDS):
        vals = [C.phi_ch_exact(a, q, v) for a in ALPHAS]
        assert all(x > y for x, y in zip(vals, vals[1:]))


def test_station_physics():
    s = C.station_states(2 * DEG, 1800.0, 9000.0)
    # total temperature = T + V^2 / (2 cp)
    assert s["Tt"] == pytest.approx(s["T0_static"] + 9000.0 ** 2 / (2 * C.CP), rel=1e-12)
    assert s["h"] == pytest.approx(atm.altitude(1800.0, 9000.0))
    assert s["theta1"] == pytest.approx(C.TAU1 + 2 * DEG)
    assert s["A1_Astar"] * C.A2_A1 == pytest.approx(gd.area_ratio(s["M2"]), rel=1e-9)
    # energy balance at choking: (1 + f) cp T0* = cp T02 + eta f H_f
    f = s["f_ch"]
    assert (1 + f) * C.CP * s["Tt_star"] == pytest.approx(C.CP * s["Tt"] + C.ETA_C * f * C.H_F)
    assert s["Phi_ch"] == pytest.approx(f / C.F_ST)


def test_combustor_exit_mach_reaches_one_at_phi_ch():
    a, q, v = 2 * DEG, 1800.0, 9000.0
    phi = C.phi_ch_exact(a, q, v)
    assert C.combustor_exit_mach(a, q, v, phi * (1 - 1e-12)) == pytest.approx(1.0, abs=1e-4)
    m_half = C.combustor_exit_mach(a, q, v, 0.5 * phi)
    assert 1.0 < m_half < C.station_states(a, q, v)["M2"]
    with pytest.raises(ValueError):
        C.combustor_exit_mach(a, q, v, 1.05 * phi)


def test_unstart_outside_envelope():
    with pytest.raises(C.InletUnstart):
        C.station_states(8 * DEG, Q_LO, 6500.0)


def test_plot_command(tmp_path):
    out = tmp_path / "fig1.png"
    spline_fit.main(["plot", "--out", str(out)])
    assert out.stat().st_size > 10_000
