"""Uncertainty as the seed states it: each coefficient of the design model and
each vehicle parameter perturbed on its own, within Theta (docs/campaigns.md)."""
from __future__ import annotations

import math

import os

import numpy as np
import pandas as pd
import pytest

from fmi_run import SingleFmu  # noqa: I001 (tests/ is on sys.path)
from hypersonic.laws import controller as law
from hypersonic.components.plant import Plant
from hypersonic.laws.design_model import THETA1, THETA2, THETA3, theta_true
from hypersonic.params import COEFFICIENTS, GROUPS, TABLE, perturbed
from hypersonic.vehicle.plant import VehicleSystem
from studies import sweep
from studies.sweep import Campaign, campaign_names, draw_vehicle, run_campaign, theta_inside

LEVEL = 0.1


def inner_boxes():
    return [law.box_bounds(law.box_around(n, law.DEFAULT_WIDTH / math.sqrt(1 + law.DEFAULT_EPS),
                                          law.DEFAULT_EPS)) for n in law.NOMINAL]


# --- the names --------------------------------------------------------------------------
def test_the_sampled_coefficients_are_the_design_models_and_the_vehicles():
    design = set(THETA1 + THETA2 + THETA3) - {"g"}   # g: a known constant
    assert set(sweep.SAMPLED_COEFFICIENTS) == design | {"m", "Iyy", "S", "cbar", "zT"}
    assert len(sweep.SAMPLED_COEFFICIENTS) >= 20
    assert set(sweep.SAMPLED_COEFFICIENTS) <= set(COEFFICIENTS) <= set(TABLE)
    assert not set(COEFFICIENTS) & set(GROUPS)       # k_<name> never means two things


def test_a_coefficient_multiplier_scales_that_coefficient_alone():
    base = perturbed()   # the defaults (surface drag off)
    for name in COEFFICIENTS:
        got = perturbed({name: 1.07})
        changed = {k for k in base if got[k] != base[k]}
        assert changed <= {name}, name
        if base[name] != 0.0:
            assert got[name] == pytest.approx(1.07 * base[name]), name
    # with its group: the product
    both = perturbed({"thrust": 1.1, "CT_0": 0.9})
    assert both["CT_0"] == pytest.approx(0.99 * base["CT_0"])
    assert both["CT_a"] == pytest.approx(1.1 * base["CT_a"])
    with pytest.raises(KeyError, match="nosuch"):
        perturbed({"nosuch": 1.0})


def test_the_plant_declares_one_parameter_per_coefficient():
    params = {p.name: p for p in Plant.PORTS if p.causality == "parameter"}
    for name in COEFFICIENTS:
        p = params[f"k_{name}"]
        assert p.start == 1.0 and p.min <= 1 - 2 * LEVEL and p.max >= 1 + 2 * LEVEL
    for group in GROUPS:
        assert f"k_{group}" in params


def test_a_coefficient_multiplier_reaches_the_plant_fmu_by_name(plant_fmu):
    from fmpy import read_model_description

    names = {v.name for v in read_model_description(plant_fmu).modelVariables}
    assert {f"k_{c}" for c in COEFFICIENTS} <= names
    for name in ("CT_Phi_0", "S", "CM_0"):
        fmu = SingleFmu(plant_fmu, {f"k_{name}": 1.08})
        try:
            got = fmu.get("Phi_trim", "delta_e_trim")
        finally:
            fmu.close()
        trim = VehicleSystem.trimmed(9000.0, 1800.0, 2.0 * math.pi / 180, {name: 1.08})[1]
        nominal_trim = VehicleSystem.trimmed(9000.0, 1800.0, 2.0 * math.pi / 180)[1]
        assert got == pytest.approx((trim.Phi, trim.delta_e), rel=1e-12), name
        assert got[0] != nominal_trim.Phi or got[1] != nominal_trim.delta_e, name


# --- the draw ---------------------------------------------------------------------------
def test_each_coefficient_is_drawn_on_its_own_within_the_level():
    draws = [draw_vehicle(k, seed=11, level=LEVEL) for k in range(3000)]
    values = np.array([list(m.values()) for m, _ in draws])
    assert list(draws[0][0]) == list(sweep.SAMPLED_COEFFICIENTS)
    assert values.shape[1] == len(sweep.SAMPLED_COEFFICIENTS)
    assert values.min() >= 1 - LEVEL and values.max() <= 1 + LEVEL
    # every coefficient moves over the whole range, not in step with another
    assert (values.min(axis=0) < 1 - 0.9 * LEVEL).all() and (values.max(axis=0) > 1 + 0.9 * LEVEL).all()
    # drawn independently (as drawn, before Theta's cut) ...
    raw = np.array([list(draw_vehicle(k, seed=11, outside_theta="keep")[0].values())
                    for k in range(4000)])
    corr = np.corrcoef(raw.T)
    assert np.max(np.abs(corr - np.eye(len(corr)))) < 0.08
    # ... and the cut to Theta correlates only the vehicle parameters that share a
    # theta_j (S/m, zT S/Iyy, cbar S/Iyy), up to 0.28 (docs/campaigns.md)
    corr = np.abs(np.corrcoef(values.T) - np.eye(values.shape[1]))
    vehicle = [list(sweep.SAMPLED_COEFFICIENTS).index(c) for c in ("m", "Iyy", "S", "cbar", "zT")]
    rest = [i for i in range(values.shape[1]) if i not in vehicle]
    assert corr[np.ix_(rest, rest)].max() < 0.1 and corr.max() < 0.35
    # the coefficients untouched by Theta's cut stay uniform (mean 1, sd 0.2/sqrt 12)
    cl0 = values[:, list(sweep.SAMPLED_COEFFICIENTS).index("CL_0")]
    assert abs(cl0.mean() - 1.0) < 0.006 and cl0.std() == pytest.approx(0.2 / math.sqrt(12), rel=0.06)


def test_the_draw_is_seeded_and_reproducible():
    first = [draw_vehicle(k, seed=5) for k in range(40)]
    again = [draw_vehicle(k, seed=5) for k in reversed(range(120))][::-1][:40]
    assert first == again
    assert draw_vehicle(3, seed=5) != draw_vehicle(3, seed=6)
    assert draw_vehicle(3, seed=5) != draw_vehicle(4, seed=5)


def test_every_draw_is_inside_theta_and_those_outside_are_redrawn():
    boxes = inner_boxes()
    counts = []
    for k in range(300):
        m, draws = draw_vehicle(k, seed=2)
        counts.append(draws)
        assert theta_inside(m)
        for th, (lo, hi) in zip(theta_true(perturbed(m)), boxes):
            assert all(a <= t <= b for t, a, b in zip(th, lo, hi))
        # the kept draw is the generator's draws-th one, and the earlier ones left Theta
        rng = np.random.default_rng((2, k))
        names = sweep.SAMPLED_COEFFICIENTS
        for j in range(draws):
            raw = dict(zip(names, map(float, rng.uniform(1 - LEVEL, 1 + LEVEL, len(names)))))
            assert theta_inside(raw) == (j == draws - 1)
        assert raw == m
    counts = np.array(counts)
    assert (counts == 1).mean() > 0.5 and counts.max() > 1   # some leave Theta: redrawn
    kept, draws = draw_vehicle(int(np.argmax(counts)), seed=2, outside_theta="keep")
    assert draws == 1 and not theta_inside(kept)
    with pytest.raises(ValueError, match="inside Theta"):
        draw_vehicle(0, level=0.6)


def test_names_are_checked_and_the_command_line_picks_the_mode():
    with pytest.raises(ValueError, match="unknown coefficient"):
        draw_vehicle(0, coefficients=("CL_a", "nosuch"))
    with pytest.raises(ValueError, match="twice"):
        draw_vehicle(0, coefficients=("CL_a", "CL_a"))
    with pytest.raises(ValueError, match="nothing to perturb"):
        draw_vehicle(0, coefficients=())
    with pytest.raises(ValueError, match="outside_theta"):
        draw_vehicle(0, outside_theta="clip")
    assert campaign_names(None, None) == ((), sweep.SAMPLED_COEFFICIENTS)
    assert campaign_names([], None) == (sweep.SAMPLED_GROUPS, ())
    assert campaign_names(["thrust"], None) == (("thrust",), ())
    assert campaign_names(["flex"], []) == (("flex",), sweep.SAMPLED_COEFFICIENTS)
    assert campaign_names(None, ["CL_a", "m"]) == ((), ("CL_a", "m"))


# --- a short campaign -------------------------------------------------------------------
def test_a_short_campaign_has_one_column_per_coefficient(project_fmus, tmp_path):
    fmus = {k: str(v) for k, v in project_fmus.items()}
    campaign = Campaign(guided=True, stop=2.0, seed=4)
    frame = run_campaign(tmp_path / "c", 2, workers=1, campaign=campaign, fmus=fmus, figure=False)
    assert (frame["status"] == "ok").all(), frame["error"].tolist()
    k_columns = [c for c in frame.columns if c.startswith("k_")]
    assert k_columns == [f"k_{c}" for c in sweep.SAMPLED_COEFFICIENTS]
    for _, row in frame.iterrows():
        m, draws = campaign.draw(int(row["sample"]))
        assert [row[f"k_{c}"] for c in m] == list(m.values()) and row["draws"] == draws
    assert frame["inside_theta"].all()
    for column in ("min_phi_margin", "min_phi_cmd_above_phi0", "min_phi_cmd_margin"):
        assert (frame[column] > 0).all(), column
    assert (frame["steps_phi_cmd_below_phi0"] == 0).all()
    # the docs' tables and figure from the campaign folder (studies.campaign_report)
    from studies import campaign_report

    docs = tmp_path / "docs" / "campaigns.md"
    summaries = campaign_report.write(tmp_path / "c", docs, tmp_path / "docs" / "campaigns", 1, "t")
    assert summaries["t-1"]["samples"] == 1 and summaries["t-all"]["samples"] == 2
    assert summaries["t-all"]["failed"] == 0 and summaries["t-all"]["reach_phi0"] == 0
    text = docs.read_text()
    assert "<!-- campaign:t-1:begin -->" in text and "| failed samples | 0 | 0 |" in text
    rows = pd.read_csv(tmp_path / "docs" / "campaigns" / "t-all.csv")
    assert list(rows["sample"]) == [0, 1] and "min_phi_cmd_above_phi0" in rows
    campaign_report.write(tmp_path / "c", docs, tmp_path / "docs" / "campaigns", 1, "t")
    assert docs.read_text().count("campaign:t-1:begin") == 1   # rewritten in place
    # groups stay an option: k_<group> columns
    groups = Campaign(guided=False, kappa=0.005, stop=1.0, groups=("thrust", "mass"), coefficients=())
    frame = run_campaign(tmp_path / "g", 1, workers=1, campaign=groups, fmus=fmus, figure=False)
    assert (frame["status"] == "ok").all()
    assert [c for c in frame.columns if c.startswith("k_")] == ["k_thrust", "k_mass"]


# --- the acceptance campaign (long: -m slow) -------------------------------------------
# Seed 20261215 (the date the campaign was first run) was fixed before any
# per-coefficient climb ran; no setting was tuned on it. Sample k is the same
# vehicle whatever the campaign's size, so these are the first 200 vehicles of
# the 1000-vehicle campaign of docs/campaigns.md. UNCERT_CAMPAIGN_DIR reuses
# (and resumes) that campaign's folder; otherwise it runs in a temporary one
# (~200 x 12 s / 2 workers on a busy machine). UNCERT_CAMPAIGN_SAMPLES=1000 with
# the 1000-vehicle campaign's folder checks all of it (the 1000 vehicles).
ACCEPTANCE_SEED = 20261215
ACCEPTANCE_SAMPLES = int(os.environ.get("UNCERT_CAMPAIGN_SAMPLES", "200"))


@pytest.fixture(scope="module")
def acceptance_campaign(project_fmus, tmp_path_factory):
    folder = os.environ.get("UNCERT_CAMPAIGN_DIR") or tmp_path_factory.mktemp("acceptance")
    fmus = {k: str(v) for k, v in project_fmus.items()}
    frame = run_campaign(folder, ACCEPTANCE_SAMPLES, workers=2,
                         campaign=Campaign(seed=ACCEPTANCE_SEED), fmus=fmus, figure=False)
    return frame[frame["sample"] < ACCEPTANCE_SAMPLES]


@pytest.mark.slow
def test_acceptance_campaign_has_no_failure_and_keeps_below_the_choke(acceptance_campaign):
    f = acceptance_campaign
    assert len(f) == ACCEPTANCE_SAMPLES and len(Campaign().coefficients) >= 20
    assert (f["status"] == "ok").all(), f.loc[f["status"] != "ok", "error"].tolist()
    assert not f["choked"].any() and f["inside_theta"].all()
    assert (f["min_phi_margin"] > 0).all() and (f["min_phi_cmd_margin"] > 0).all()


@pytest.mark.slow
def test_acceptance_campaign_keeps_above_phi_0(acceptance_campaign):
    """Held by v1's step rule (docs/guidance.md, section 6b): before it, 24 of the
    first 200 vehicles dipped below Phi_0 after the climb."""
    f = acceptance_campaign
    assert (f["min_phi_cmd_above_phi0"] > 0).all()
    assert (f["steps_phi_cmd_below_phi0"] == 0).all()


@pytest.mark.parametrize("options, says", [
    (["--coefficients", "nosuch"], "unknown coefficient(s) ['nosuch']"),
    (["--groups", "nosuch"], "unknown coefficient group(s) ['nosuch']"),
    (["--coefficients", "m", "m"], "named twice"),
    (["--level", "0.6"], "inside Theta_i"),
])
def test_the_command_line_refuses_bad_names_in_one_line(tmp_path, capsys, options, says):
    from orchestrator import cli

    out = tmp_path / "c"
    rc = cli.main(["sweep", "--samples", "1", "--out", str(out), *options])
    err = capsys.readouterr().err
    assert rc == 1 and says in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
