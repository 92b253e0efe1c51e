"""Off-trim starts (issue 13, item 4): the plant's initial offsets, the climb's
--initial-offset option and its acceptance climb, the study's classes.

Cost (measured): the acceptance command (guided 300 s climb, the unguided run
chokes at its first step, no figures) about 6 s; the rest about 2 s.
"""
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from hypersonic.closed_loop import COLUMNS, GUIDED_COLUMNS, SampledLoop
from hypersonic.components.base import ComponentError
from hypersonic.components.plant import INITIAL_OFFSETS, Plant
from hypersonic.params import DEG, PHI_0
from hypersonic.vehicle.plant import VehicleSystem
from hypersonic.scenario import SEED
from orchestrator.cli import main
from studies.climb import ClimbError, offset_parameters, parse_offsets, run_guided
from studies.offsets import case_parameters, classify

ACCEPTANCE = ("--initial-offset", "V=20", "--initial-offset", "h=100",
              "--initial-offset", "theta=0.2")


@pytest.fixture(scope="module")
def acceptance(project_fmus, tmp_path_factory):
    """The issue's command, as a user runs it (figures off: they are not measured)."""
    out = tmp_path_factory.mktemp("offtrim")
    build = project_fmus["plant"].parent
    done = subprocess.run([sys.executable, "-m", "orchestrator", "climb", *ACCEPTANCE,
                           "--out", str(out), "--build", str(build), "--quiet", "--no-figures"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())["guided"]
    return summary, pd.read_parquet(out / "guided.parquet")


def test_the_off_trim_climb_starts_off_the_trim(acceptance):
    """The plant's outputs at t = 0 are the offset state; the reference is the
    trim's, so the errors start at the offsets."""
    summary, frame = acceptance
    first = frame.iloc[0]
    trim_h = VehicleSystem.trimmed(SEED.V0, SEED.qbar, SEED.alpha)[1].h
    assert first["plant.V"] == SEED.V0 + 20.0
    assert first["plant.h"] == pytest.approx(trim_h + 100.0, abs=1e-9)
    assert first["plant.theta"] == pytest.approx(SEED.alpha + 0.2 * DEG, abs=1e-15)
    assert first["plant.alpha"] == pytest.approx(SEED.alpha + 0.2 * DEG, abs=1e-15)
    assert first["plant.gamma"] == 0.0 and first["plant.Q"] == 0.0
    assert first["guidance.V_ref"] == SEED.V0
    assert first["controller.V_tilde"] == pytest.approx(20.0, abs=1e-9)
    assert first["controller.h_tilde"] == pytest.approx(100.0, abs=1e-6)
    assert summary["scenario"]["parameters"]["plant.dtheta_init"] == pytest.approx(0.2 * DEG)


def test_the_off_trim_climb_does_not_choke_and_reaches_v_inf(acceptance):
    """Acceptance: no choke, the upper margin > 0, V(300) within 1 ft/s of 10500."""
    summary, frame = acceptance
    assert not summary["choked"] and summary["error"] is None
    assert frame["time"].iloc[-1] == pytest.approx(SEED.stop_guided)
    assert summary["min_phi_margin"] > 0.0
    assert abs(summary["final_V"] - SEED.V_inf) < 1.0
    assert summary["trim_h_final"] == pytest.approx(100488.0, abs=1.0)   # the set-point's


def test_the_off_trim_climb_keeps_the_lower_bound(acceptance):
    """kappa(0) settles on the slow manifold although Phi at kappa0 = 0 is below
    Phi_0 (AdaptiveGuidance.start), and v1's step rule holds Phi_0 later."""
    summary, frame = acceptance
    assert summary["min_phi_cmd_above_phi0"] > 0.0
    assert frame["guidance.kappa"].iloc[0] > 0.0


def test_offsets_move_the_rigid_state_and_keep_the_modes_at_the_trim():
    base = Plant.create()
    base.compute_outputs()
    offsets = {"dV_init": 20.0, "dh_init": -50.0, "dgamma_init": 0.3 * DEG,
               "dtheta_init": 0.5 * DEG, "dQ_init": 0.1 * DEG}
    p = Plant.create(offsets)
    p.compute_outputs()
    assert p.V == base.V + 20.0 and p.h == base.h - 50.0
    assert p.gamma == 0.3 * DEG and p.Q == 0.1 * DEG
    assert p.theta == base.theta + 0.5 * DEG
    assert p.alpha == pytest.approx(base.alpha + 0.2 * DEG, abs=1e-15)   # theta - gamma
    assert p.system.x[5:] == base.system.x[5:]                          # modes: the trim's
    assert (p.Phi_trim, p.delta_e_trim) == (base.Phi_trim, base.delta_e_trim)
    assert set(INITIAL_OFFSETS) == {"V", "h", "gamma", "theta", "Q"}
    for name, (parameter, _, _) in INITIAL_OFFSETS.items():
        assert Plant.parameter_defaults()[parameter] == 0.0
    # no offset: the state is the trim's, exactly
    assert Plant.create({"dV_init": 0.0}).system.x == base.system.x


def test_an_offset_state_outside_table_i_is_refused_naming_it():
    with pytest.raises(ComponentError, match=r"dtheta_init = 0.1 leave Table I: theta = "):
        Plant.create({"dtheta_init": 0.1})
    with pytest.raises(ComponentError, match=r"h = 1\.09\d+e\+06 outside"):
        Plant.create({"dh_init": 1e6})   # beyond the atmosphere model too


def test_parse_offsets_takes_command_line_units():
    offsets = parse_offsets(["V=20", "h=-100", "gamma=0.5", " theta = 0.2", "Q=-1"])
    assert offsets == {"V": 20.0, "h": -100.0, "gamma": 0.5 * DEG, "theta": 0.2 * DEG,
                       "Q": -1.0 * DEG}
    assert offset_parameters(offsets)["plant.dQ_init"] == -DEG
    for bad, match in (("x=1", "unknown state 'x'"), ("V=abc", "'abc' is not a number"),
                       ("V=inf", "not finite"), ("V", "takes STATE=VALUE")):
        with pytest.raises(ClimbError, match=match):
            parse_offsets([bad])
    with pytest.raises(ClimbError, match="given twice"):
        parse_offsets(["V=1", "V=2"])


@pytest.mark.parametrize("item, message", [
    ("alpha=1", "unknown state 'alpha' (known: V, h, gamma, theta, Q)"),
    ("h=ten", "'ten' is not a number"),
    ("theta=4", "theta = 6 deg outside [-5, 5]"),
    ("h=1e6", "h = 1.0939e+06 ft outside [85000, 135000]"),
])
def test_bad_offsets_are_one_line_before_anything_runs(item, message, tmp_path, capsys):
    rc = main(["climb", "--initial-offset", item, "--out", str(tmp_path / "out"), "--quiet",
               "--no-figures", "--build", str(tmp_path / "no-build")])
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("error: --initial-offset") and message in err
    assert not (tmp_path / "out" / "summary.json").exists()
    assert not (tmp_path / "no-build").exists()   # refused before the FMUs were built


def test_the_sampled_loop_is_the_off_trim_cosimulation_bit_for_bit(project_fmus, tmp_path):
    """studies.offsets runs SampledLoop: equal to the co-simulation off the trim too."""
    offsets = {"V": -15.0, "h": 200.0, "gamma": 0.1, "theta": -0.3, "Q": 0.2}
    extra = offset_parameters(parse_offsets(f"{k}={v}" for k, v in offsets.items()))
    cosim, summary = run_guided(tmp_path, stop=2.0, fmus=project_fmus, extra=extra)
    assert summary["error"] is None and cosim["plant.V"].iloc[0] == SEED.V0 - 15.0
    mono = SampledLoop(case_parameters(offsets)).run(2.0, SEED.step, stop_when_choked=True)
    assert len(mono) == len(cosim)
    for column in ("time",) + COLUMNS + GUIDED_COLUMNS:
        a, b = mono[column].to_numpy(float), cosim[column].to_numpy(float)
        assert np.array_equal(a, b, equal_nan=True), column


def test_classes_of_the_study():
    held = {"choked": False, "left_table_I": False, "min_phi_margin": 0.05,
            "min_phi_cmd_margin": 0.05, "min_phi_cmd_above_phi0": 0.01,
            "final_V": SEED.V_inf - 0.5, "final_time": SEED.stop_guided}
    assert classify(held) == "held"
    assert classify({**held, "min_phi_cmd_above_phi0": -PHI_0}) == "lower violated"
    assert classify({**held, "min_phi_margin": -0.1}) == "upper violated"
    assert classify({**held, "min_phi_margin": -0.1, "min_phi_cmd_above_phi0": -1}) == \
        "both violated"
    assert classify({**held, "final_V": SEED.V_inf - 2.0}) == "unsettled"
    assert classify({**held, "left_table_I": True}) == "left Table I"
    assert classify({**held, "left_table_I": True, "choked": True}) == "choke"
    assert classify({"status": "departed"}) == "departed"


def test_the_study_writes_its_tables_and_figure(tmp_path):
    """The study's pipeline on a short horizon (2 s; the map itself is
    `python -m studies.offsets --out docs`, about 3 minutes on 2 processes)."""
    from studies import offsets

    assert offsets.main(["--quick", "--stop", "2", "--jobs", "1", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "offsets.json").read_text())
    text = (tmp_path / "offsets.md").read_text()
    assert (tmp_path / "offsets.png").stat().st_size > 10_000
    assert "python -m studies.offsets --quick --stop 2" in text and "| h \\ V |" in text
    v = {r["offsets"].get("V", 0.0): r for r in result["axes"]["V"]}
    # kappa(0) on the slow manifold puts Phi(0) inside its bounds for +-100 ft/s
    # (negative for V below V_ref(0)): 2 s later none has choked or crossed a bound
    for offset in (-100.0, 0.0, 100.0):
        assert PHI_0 < v[offset]["phi_cmd_0"] < 1.0 and v[offset]["status"] == "unsettled"
    assert v[-100.0]["kappa_0"] < 0.0 < v[100.0]["kappa_0"]
    assert offsets.main(["--replot", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "offsets.md").read_text() == text
