"""`python -m orchestrator climb`: the seed's two simulations, measured against
Proposition 4.1 (the issue's acceptance).

Cost (measured, one core): a guided 300 s climb at the 20 ms step is about 6 s
of wall time (~0.4 ms per communication step for the three FMUs and the
master); the command (both runs, the figures) about 11 s; the eight perturbed
climbs about 50 s.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hypersonic.laws import controller as law
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.laws.design_model import THETA1
from hypersonic.laws.guidance import GuidanceParams, sensitivities, steady_state_phi_range
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG, PHI_0, perturbed
from hypersonic.vehicle.spline import phi_ch
from hypersonic.vehicle.trim import trim
from orchestrator.ssp import read_ssp
from studies.climb import (CSV_COLUMNS, GUIDED_STOP, ClimbError, guided_parameters, run_guided,
                                uncertainty_draw)

V_FINAL, QBAR = 10500.0, 1800.0
TRIM_H = altitude(QBAR, V_FINAL)     # trim altitude of 10500 ft/s at 1800 psf
# seeds 0, 1 and 6 by default (6 is the draw that commands Phi to Phi_0, the docstring
# below), the other five under -m slow: the campaigns (docs/campaigns.md) cover the
# perturbed vehicle by the thousand, and the default suite must stay under 10 minutes
SEEDS = [0, 1, 6] + [pytest.param(s, marks=pytest.mark.slow) for s in (2, 3, 4, 5, 7)]


@pytest.fixture(scope="module")
def command(project_fmus, tmp_path_factory):
    """The whole command, as a user runs it (default stop, both runs, figures)."""
    out = tmp_path_factory.mktemp("climb")
    build = project_fmus["plant"].parent
    done = subprocess.run([sys.executable, "-m", "orchestrator", "climb", "--out", str(out),
                           "--build", str(build), "--quiet"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    return (out, done.stdout, summary, pd.read_parquet(out / "guided.parquet"),
            pd.read_parquet(out / "unguided.parquet"))


def assert_converges(frame, s, v_final=V_FINAL, falling_from=None):
    """The convergence Proposition 4.1 claims, as the issue measures it.

    rho must fall monotonically from the end of the climb (V within 1 ft/s of
    V_inf for good) on, or from `falling_from` [s] when given."""
    t = frame["time"].to_numpy()
    assert not s["choked"] and s["choke_time"] is None and s["error"] is None
    assert t[-1] == pytest.approx(GUIDED_STOP)
    assert abs(s["final_V"] - v_final) < 1.0
    assert abs(s["final_h"] - TRIM_H) < 10.0
    late = frame[frame["time"] >= 200.0]                      # after the transient
    assert ((late["plant.alpha"] - 2 * DEG).abs() / DEG).max() < 0.05
    assert abs(s["final_kappa"] - 75.0) < 0.75
    rho = frame["guidance.rho"].to_numpy()
    assert rho.min() > 0.0
    # once the climb is over (V within 1 ft/s of V_inf for good) rho falls monotonically
    over = s["climb_over_time"]
    assert over is not None and over < 250.0
    after = rho[t >= (over if falling_from is None else falling_from) - 1e-9]
    assert np.all(np.diff(after) <= 0.0)
    assert s["rho_monotone_after_climb"] or falling_from is not None
    assert rho[-1] < 0.1 * rho.max()
    assert s["rho_peak"] == pytest.approx(rho.max()) and s["final_rho"] == pytest.approx(rho[-1])


def test_guided_climb_keeps_phi_inside_and_converges(command):
    out, stdout, summary, frame, _ = command
    s = summary["guided"]
    phi, cmd, ch = frame["plant.Phi"], frame["controller.Phi_cmd"], frame["plant.Phi_ch"]
    assert ((phi > PHI_0) & (phi < ch)).all()                  # every step, applied
    assert ((cmd > PHI_0) & (cmd < ch)).all()                  # and the law before saturation
    assert s["min_phi_margin"] == pytest.approx(float((ch - phi).min())) and s["min_phi_margin"] > 0
    assert s["steps_phi_cmd_outside"] == 0 and s["barrier_outside_steps"] == 0
    assert frame["guidance.barrier_inside"].all()
    assert_converges(frame, s)
    # the prefilter is slowed down during the climb (kappa far below kappa_star) ...
    climbing = frame[(frame["time"] > 1.0) & (frame["time"] < 100.0)]
    assert climbing["guidance.kappa"].max() < 0.05
    # ... and the climb takes the time the thrust margin allows, not 1/kappa_star
    assert 100.0 < s["climb_over_time"] < 250.0


def test_rho_decays_like_one_over_t_at_the_rate_the_law_predicts(command):
    """Near the end the law is rho_dot = -rho (eps2 rho + l0 + l1.th1 + l2.th2) / (rho^2 + b):
    with the tracking errors settled on their rho-biased values (V~ = -c1 rho / sigma1,
    l1 = c1 w1), l1.th1_hat = c1 (-k_V V~) and l0 ~ 0, so d(1/rho)/dt ->
    (eps2 + k_V c1^2 / sigma1) / b: a 1/t decay, faster than eps2 alone."""
    out, stdout, summary, frame, _ = command
    s, p = summary["guided"], GuidanceParams()
    last = frame.iloc[-1]
    x = tuple(last[f"plant.{n}"] for n in ("V", "h", "gamma", "theta", "Q"))
    th1 = tuple(last[f"controller.theta1_{n}"] for n in THETA1)
    vref, kappa = last["guidance.V_ref"], last["guidance.kappa"]
    sens = sensitivities(x, th1, (last["plant.delta_c"], last["plant.delta_e"]),
                         last["guidance.Phi_guidance"], vref, kappa * (V_FINAL - vref), kappa,
                         V_FINAL, law.DEFAULT_GAINS.k_V)
    c1 = sens.l1[7] / sens.w1[7]                       # l1 = c1 w1 (CT_0 component)
    predicted = (p.eps2 + law.DEFAULT_GAINS.k_V * c1 * c1 / p.sigma1) / last["guidance.b"]
    assert s["inverse_rho_slope_late"] == pytest.approx(predicted, rel=0.1)
    assert s["inverse_rho_slope_late"] > p.eps2 / last["guidance.b"]   # v1 speeds it up
    # the velocity error is the rho bias the tuning input v1 leaves
    assert last["controller.V_tilde"] == pytest.approx(-c1 * last["guidance.rho"] / p.sigma1, rel=0.1)


def test_unguided_climb_chokes_within_ten_seconds(command):
    out, stdout, summary, _, frame = command
    s = summary["unguided"]
    assert s["choked"] and 0.0 < s["choke_time"] <= 10.0
    assert s["choke"]["Phi"] >= s["choke"]["Phi_ch"] and s["choke"]["stopped"]
    assert frame["time"].iloc[-1] == pytest.approx(s["choke_time"])
    assert (frame["guidance.kappa"] == 75.0).all() and (frame["guidance.rho"] == 0.0).all()
    assert frame["plant.Phi"].max() <= 1.5                    # the static saturation
    assert f"{s['choke_time']:.3f}" in stdout                  # reported with its time


def test_command_writes_runs_summary_table_and_figures(command):
    out, stdout, summary, guided, unguided = command
    assert set(summary) == {"guided", "unguided"}
    for s in summary.values():
        for key in ("choked", "choke_time", "min_phi_margin", "final_V", "final_h",
                    "final_kappa", "final_rho", "wall_time_s"):
            assert key in s
    assert summary["guided"]["wall_time_s"] > 0
    assert list(guided.columns[:3]) == ["time", "plant.V", "plant.h"]
    assert list(guided.columns) == list(unguided.columns)     # the columns `orchestrator run` writes
    for line in ("choked", "min Phi_ch - Phi", "final V [ft/s]", "final rho", "real-time factor"):
        assert line in stdout
    for name in ("fig1_phi_ch.png", "fig2_inputs.png", "fig3_velocity.png", "fig4_kappa_rho.png"):
        assert (out / name).stat().st_size > 10_000
    # each run's system is named after its run (not "system", the build step's
    # file of both runs), and holds that run's parameters
    assert not (out / "system.ssp").exists()
    for name, fixed_kappa in (("guided", False), ("unguided", True)):
        system = read_ssp(out / f"{name}.ssp")
        assert system.name == name
        (values,) = system.parameter_sets.values()
        # a false Boolean that is also the FMU's start value is left out of a set
        # (fmpy.ssp reads any Boolean text as true: orchestrator.ssp)
        assert values.get("guidance.fixed_kappa", False) == fixed_kappa, name
    table = (out / "summary.txt").read_text()
    assert table.strip() and table.strip() in stdout             # the printed table, kept
    # the unguided run chokes at its first step: a real-time factor would measure
    # the start-up, so there is none
    assert summary["unguided"]["real_time_factor"] is None
    assert summary["guided"]["real_time_factor"] > 0


def test_default_outputs_stay_small_and_the_csv_is_the_parquet(command):
    """Under 25 MB in all; the CSV holds the figures' and the summary's variables,
    equal to the Parquet's, which holds every variable."""
    out, _, _, guided, _ = command
    total = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    assert total < 25e6, f"{total / 1e6:.1f} MB"
    csv = pd.read_csv(out / "guided.csv")
    assert list(csv.columns) == [c for c in CSV_COLUMNS if c in guided]
    assert len(csv.columns) == len(CSV_COLUMNS) and len(guided.columns) > 150
    for column in csv.columns:
        assert (csv[column].to_numpy() == guided[column].to_numpy()).all(), column


def test_record_all_writes_every_variable_to_the_csv(project_fmus, tmp_path):
    frame, _ = run_guided(tmp_path, stop=0.2, fmus=project_fmus, record="all")
    csv = pd.read_csv(tmp_path / "guided.csv")
    assert list(csv.columns) == list(frame.columns)
    assert (csv["plant.V"].to_numpy() == frame["plant.V"].to_numpy()).all()
    with pytest.raises(ClimbError, match="record 'some' must be one of figures, all"):
        run_guided(tmp_path / "x", stop=0.2, fmus=project_fmus, record="some")


@pytest.mark.parametrize("seed", SEEDS)
def test_guided_climb_with_a_perturbed_vehicle(project_fmus, tmp_path, seed):
    """Every coefficient group of the true vehicle scaled by U(0.9, 1.1) (seeded):
    the commanded Phi stays inside both bounds throughout and the climb converges
    as the nominal one.

    In some draws (seed 6) the vehicle runs ~2 ft/s ahead of V_ref as V_ref
    arrives at V_inf, law (3) asks Phi down to Phi_0, where the prefilter has no
    lever left, and the seed's v1 drove Phi through Phi_0; v1's step rule holds
    it (docs/guidance.md, section 6b). rho must fall monotonically over the last
    100 s (from the climb's end too, but that is not what is asserted here)."""
    draw = uncertainty_draw(0.1, seed)
    assert len(draw) == 7 and all(0.9 <= v <= 1.1 for v in draw.values())
    frame, s = run_guided(tmp_path, multipliers=draw, fmus=project_fmus)
    assert (frame["plant.Phi"] < frame["plant.Phi_ch"]).all()
    assert (frame["controller.Phi_cmd"] < frame["plant.Phi_ch"]).all()
    assert (frame["controller.Phi_cmd"] > PHI_0).all()
    assert s["steps_phi_cmd_below_phi0"] == 0 and s["steps_phi_cmd_above_phi_ch"] == 0
    assert s["min_phi_cmd_above_phi0"] > 0.0
    assert s["min_phi_margin"] > 0.03
    assert_converges(frame, s, falling_from=GUIDED_STOP - 100.0)


def theta1_box(width=law.DEFAULT_WIDTH):
    return law.box_bounds(law.box_around(law.NOMINAL[0], width, law.DEFAULT_EPS))


def test_infeasible_set_points_are_refused_before_running(project_fmus, tmp_path):
    # nominal trims feasible (the unguided command's check passes), but the
    # steady-state Phi leaves (Phi_0, Phi_ch) somewhere in Theta1: below Phi_0 at
    # alpha = 1 deg, above Phi_ch at 7600 ft/s and alpha = 3.5 deg
    for kw, V in ((dict(alpha=1.0 * DEG), 9000.0),
                  (dict(v_initial=7600.0, alpha=3.5 * DEG), 7600.0)):
        lo, hi = steady_state_phi_range(*theta1_box(), kw["alpha"], QBAR)
        with pytest.raises(ClimbError, match=r"infeasible: initial set-point.*over Theta1") as e:
            run_guided(tmp_path, fmus=project_fmus, **kw)
        msg = str(e.value)
        assert f"V = {V:.1f} ft/s" in msg and f"[{lo:.4f}, {hi:.4f}]" in msg
        assert f"Phi_0 = {PHI_0:.4f}" in msg and f"Phi_ch = {phi_ch(kw['alpha'], QBAR, V):.4f}" in msg
        assert lo < PHI_0 or hi > phi_ch(kw["alpha"], QBAR, V)
    # feasible nominally and over Theta1, but not for the true vehicle: thrust
    # halved and drag up by half put its trim Phi above Phi_ch
    m, alpha = {"thrust": 0.5, "drag": 1.5}, 3.0 * DEG
    true_phi = trim(Vehicle(perturbed(m)), 7600.0, QBAR, alpha).Phi
    assert true_phi > phi_ch(alpha, QBAR, 7600.0)
    with pytest.raises(ClimbError, match=r"initial set-point V = 7600.0 ft/s.*perturbed "
                                         rf"vehicle's trim Phi = {true_phi:.4f}"):
        run_guided(tmp_path, v_initial=7600.0, alpha=alpha, multipliers=m, fmus=project_fmus)
    assert not (tmp_path / "guided.csv").exists()


def test_shared_controller_parameters_go_to_both_fmus():
    values = guided_parameters(9000.0, 10500.0, 1800.0, 2 * DEG, True, None,
                               extra={"controller.k_V": 0.7})
    assert values["guidance.k_V"] == values["controller.k_V"] == 0.7
    assert values["guidance.fixed_kappa"] is False and values["guidance.eps2"] == 0.05
    # one value, the controller's: the guidance's copy is not set on its own
    with pytest.raises(ClimbError, match="guidance.Gamma1 is the controller's parameter"):
        guided_parameters(9000.0, 10500.0, 1800.0, 2 * DEG, True, None,
                          extra={"controller.Gamma1": 0.01, "guidance.Gamma1": 0.02})


def test_the_readme_quotes_this_climb(command):
    """The README's figures are generated (scripts/readme_figures.py) from the climb's
    own outputs and the benchmarks' records: a change that moves them must
    regenerate them."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        import readme_figures as rf
    finally:
        sys.path.pop(0)
    out = command[0]
    current = rf.blocks(rf.README.read_text(encoding="utf-8"))
    assert current["trim"] == rf.trim_block()
    assert current["climb"] == rf.climb_block(*rf.read_climb(out))
    assert current["performance"] == rf.performance_block()


def test_a_choke_between_records_reads_the_last_record():
    """With --record-every the unguided run can stop at its choke (0.02 s) before
    the next record: the summary reads the last record instead of failing with an
    IndexError (`climb --stop 5 --record-every 2` did)."""
    import pandas as pd

    from studies.climb.summaries import choke

    frame = pd.DataFrame({"time": [0.0], "plant.Phi": [0.1], "plant.Phi_ch": [0.6]})
    frame.attrs["events"] = [{"variable": "plant.choked", "time": 0.02, "stopped": True}]
    assert choke(frame) == {"time": 0.02, "stopped": True, "Phi": 0.1, "Phi_ch": 0.6}
    frame = pd.DataFrame({"time": [0.0, 0.02], "plant.Phi": [0.1, 1.5], "plant.Phi_ch": [0.6, 0.6]})
    frame.attrs["events"] = [{"variable": "plant.choked", "time": 0.02, "stopped": True}]
    assert choke(frame)["Phi"] == 1.5
