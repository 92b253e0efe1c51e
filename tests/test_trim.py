"""Trim of the seed's climb end points (issue 2 acceptance), and the trim at
(V, h) of `python -m hypersonic.vehicle.trim` against Parker et al. 2007 (issue 13)."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from hypersonic.vehicle.envelope import violations
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG
from hypersonic.vehicle.trim import main as trim_cli, trim, trim_at


@pytest.mark.parametrize("flexible", [True, False])
@pytest.mark.parametrize("V, h_paper", [(9000.0, 94000.0), (10500.0, 100500.0)])
def test_trim_at_climb_end_points(V, h_paper, flexible):
    t = trim(Vehicle(flexible=flexible), V, 1800.0, 2 * DEG)
    assert t.residual < 1e-9
    # the seed (Sec. V): about 9.4e4 ft and 10.05e4 ft
    assert abs(t.h - h_paper) < 0.005 * h_paper
    values = {"V": t.V, "h": t.h, "gamma": 0.0, "theta": t.x[3], "Q": 0.0, "alpha": t.alpha,
              "qbar": t.qbar, "Phi": t.Phi, "delta_c": t.delta_c, "delta_e": t.delta_e}
    assert violations(values) == []


def test_trim_zeroes_every_derivative_relative_to_its_terms():
    v = Vehicle()
    t = trim(v, 9000.0, 1800.0, 2 * DEG)
    f = v.derivatives(t.x, t.u)
    s = v.derivative_scales(t.x, t.u)
    assert max(abs(a) / b for a, b in zip(f, s)) < 1e-9
    assert abs(f[0]) < 1e-9 * 10  # V_dot [ft/s^2]
    assert all(abs(e) < 2.0 for e in t.eta)  # static bending stays small


def test_trim_inputs_do_not_depend_on_speed_at_constant_qbar():
    v = Vehicle()
    a, b = trim(v, 9000.0, 1800.0, 2 * DEG), trim(v, 10500.0, 1800.0, 2 * DEG)
    assert a.u == pytest.approx(b.u, rel=1e-9)
    assert b.h > a.h


def test_rigid_trim_has_no_bending():
    t = trim(Vehicle(flexible=False), 9000.0, 1800.0, 2 * DEG)
    assert t.eta == (0.0, 0.0, 0.0)


# --- trim at (V, h), canard held; python -m hypersonic.vehicle.trim ---------------------------
PARKER = {"alpha_deg": 1.5153, "delta_e_deg": 11.4635, "Phi": 0.2514}   # h = 85,000 ft,
PARKER_V, PARKER_H = 7702.0808, 85000.0                                # gamma = 0
TOLERANCE = {"alpha_deg": 0.25, "delta_e_deg": 1.5, "Phi": 0.03}       # issue 13


def run_cli(capsys, *argv):
    rc = trim_cli(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("model", ["--flexible", "--rigid"])
def test_cli_trim_at_parkers_point_with_deflection_drag(capsys, model):
    """Parker et al. 2007's trim, within the issue's tolerances. Expected
    difference (measured): flexible alpha 1.5355 deg (+0.020), delta_e 12.546 deg
    (+1.08), Phi 0.2674 (+0.016); rigid 1.6443 deg (+0.129), 12.539 deg (+1.08),
    0.2681 (+0.017). Parker's numbers are for his flexible first-principles model;
    ours is the control-oriented model, whose coefficients are his curve fits of
    that model's forces (its bending couplings are chosen here, not his); delta_e
    sits about 1 deg high in both, so the chosen couplings do not cause that."""
    rc, out, err = run_cli(capsys, "--V", str(PARKER_V), "--h", str(PARKER_H),
                           "--surface-drag", model, "--json")
    assert rc == 0 and err == ""
    r = json.loads(out)
    assert r["model"] == model[2:] and r["surface_drag"] is True
    assert r["delta_c_deg"] == 0.0 and r["gamma_deg"] == 0.0 and r["residual"] < 1e-12
    assert r["table_I_violations"] == []
    for key, want in PARKER.items():
        assert abs(r[key] - want) <= TOLERANCE[key], (key, r[key], want)
    assert r["qbar_psf"] == pytest.approx(2000.0, abs=0.05)       # Parker's fit point


def test_cli_without_deflection_drag_misses_parkers_phi(capsys):
    """The seed's drag D = qbar S C_D(alpha) (the default) leaves Phi far below
    Parker's: the deflection drag of delta_e ~ 12 deg is what his Phi pays for."""
    rc, out, _ = run_cli(capsys, "--V", str(PARKER_V), "--h", str(PARKER_H), "--json")
    r = json.loads(out)
    assert rc == 0 and r["surface_drag"] is False
    assert r["Phi"] == pytest.approx(0.0877, abs=5e-4)
    assert abs(r["Phi"] - PARKER["Phi"]) > 5 * TOLERANCE["Phi"]


@pytest.mark.parametrize("flexible", [True, False])
@pytest.mark.parametrize("V, h, dc_deg", [(7702.0808, 85000.0, 0.0), (9000.0, 94000.0, 3.0),
                                          (10500.0, 120000.0, -5.0)])
def test_trim_at_holds_the_canard_and_zeroes_every_derivative(V, h, dc_deg, flexible):
    v = Vehicle(flexible=flexible)
    t = trim_at(v, V, h, dc_deg * DEG)
    assert t.residual < 1e-12 and t.h == h and t.x[2] == 0.0 and t.x[3] == t.alpha
    assert t.delta_c == dc_deg * DEG
    # at that alpha, trim() (canard free, linear without deflection drag) finds the
    # same inputs: the two solvers agree
    other = trim(v, V, t.qbar, t.alpha)
    assert other.u == pytest.approx(t.u, rel=1e-8, abs=1e-10)
    assert other.eta == pytest.approx(t.eta, rel=1e-8, abs=1e-10)


def test_cli_table_is_labelled_with_units(capsys):
    rc, out, _ = run_cli(capsys, "--V", "9000", "--h", "94000", "--delta-c", "2")
    assert rc == 0
    assert "flexible model, deflection drag off" in out
    for label in ("alpha", "delta_c (held)", "delta_e", "Phi", "Mach"):
        assert label in out
    assert "deg" in out and "ft/s" in out and "psf" in out


@pytest.mark.parametrize("argv, what", [
    (["--V", "-5", "--h", "85000"], "--V: expected a speed > 0"),
    (["--V", "abc", "--h", "85000"], "--V: expected a number, got 'abc'"),
    (["--V", "inf", "--h", "85000"], "--V: expected a finite number"),
    (["--V", "7700", "--h", "400000"], "--h: 400000 ft is outside the atmosphere model"),
    (["--V", "7700", "--h", "-1"], "--h: -1 ft is outside the atmosphere model"),
    (["--V", "7700", "--h", "85000", "--delta-c", "x"], "--delta-c: expected a number"),
    (["--V", "7700"], "required: --h"),
    (["--V", "7700", "--h", "85000", "--rigid", "--flexible"], "not allowed with"),
])
def test_cli_bad_input_is_one_line_rc_2(capsys, argv, what):
    with pytest.raises(SystemExit) as e:
        trim_cli(argv)
    _, err = capsys.readouterr()
    assert e.value.code == 2
    assert what in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("argv", [["--V", "100", "--h", "85000"], ["--V", "1e300", "--h", "85000"]])
def test_cli_no_trim_is_one_line_rc_1(capsys, argv):
    rc, out, err = run_cli(capsys, *argv)
    assert rc == 1 and out == "" and err.startswith("error: ") and err.count("\n") == 1


def test_module_entry_point(tmp_path):
    root = Path(__file__).resolve().parents[1]
    ok = subprocess.run([sys.executable, "-m", "hypersonic.vehicle.trim", "--V", "7702.0808", "--h",
                         "85000", "--surface-drag", "--json"], cwd=root, capture_output=True,
                        text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert set(PARKER) | {"delta_c_deg"} <= set(json.loads(ok.stdout))
    bad = subprocess.run([sys.executable, "-m", "hypersonic.vehicle.trim", "--V", "-1", "--h", "85000"],
                         cwd=root, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stdout == "" and bad.stderr.count("\n") == 1
