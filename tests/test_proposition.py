"""Proposition 4.1, claim by claim (studies.proposition), each row of the table in
docs/guidance.md section 6c asserted here.

Cost (measured, one core): the nominal 400 s guided climb of the session fixture
~8 s; the rest of the default tests well under 1 s. Behind -m slow: the four
perturbed climbs and the whole table, ~45 s.
"""
import math

import numpy as np
import pytest

from hypersonic.laws.guidance import GuidanceParams, cost
from hypersonic.params import PHI_0
from studies import proposition as prop
from studies.climb import run_guided

DOCS = prop.Path(__file__).resolve().parents[1] / "docs" / "guidance.md"


@pytest.fixture(scope="session")
def seed_climb(project_fmus, tmp_path_factory):
    """The seed's guided climb (nominal vehicle) over the study's horizon, measured."""
    frame, summary = run_guided(tmp_path_factory.mktemp("proposition"), stop=prop.STOP,
                                fmus=project_fmus)
    assert summary["error"] is None
    parameters = summary["scenario"]["parameters"]
    rows = prop.measure(frame, parameters, {})
    return frame, parameters, {r.key: r for r in rows}, [r.key for r in rows]


def test_rows_are_the_claims_in_order(seed_climb):
    assert seed_climb[3] == list(prop.KEYS)
    assert len(set(prop.KEYS)) == len(prop.KEYS)


@pytest.mark.parametrize("key", prop.KEYS)
def test_claim_holds_along_the_seed_climb(seed_climb, key):
    row = seed_climb[2][key]
    assert row.passed, f"{row.claim}: {row.shown} (threshold {row.threshold})"


# --- the rows, recomputed another way ------------------------------------------------
def test_error_ratio_recomputed_and_why_the_horizon_is_400_s(seed_climb):
    frame, _, rows, _ = seed_climb
    t, e = frame["time"].to_numpy(), frame["controller.V_tilde"].abs().to_numpy()
    assert rows["error_V"].value == pytest.approx(e[t >= t[-1] - 100 - 1e-9].max() / e.max())
    # the run up to 300 s (the climb's default stop) is this run's prefix: there the
    # last 100 s start 15 s after the climb and V~, h~ are still > 10% of their peaks
    head = t <= 300 + 1e-9
    assert e[head & (t >= 200 - 1e-9)].max() / e[head].max() > prop.RATIO
    h = frame["controller.h_tilde"].abs().to_numpy()
    assert h[head & (t >= 200 - 1e-9)].max() / h[head].max() > prop.RATIO


def test_phi_margins_recomputed(seed_climb):
    frame, _, rows, _ = seed_climb
    cmd, ch = frame["controller.Phi_cmd"], frame["plant.Phi_ch"]
    assert rows["phi_above_phi0"].value == pytest.approx((cmd - PHI_0).min())
    assert rows["phi_below_phi_ch"].value <= (ch - cmd).min()


def test_lyapunov_terms_and_their_start(seed_climb):
    """W + J: every term >= 0; J is the guidance's J = cost(kappa, rho, b); at t = 0
    (the trim, estimates at the true nominal theta) only J and the flexible term
    (the static deflection's transient) are nonzero."""
    frame, parameters, _, _ = seed_climb
    ly = prop.lyapunov(frame, parameters, {})
    for name, column in ly.items():
        if name != "time":
            assert np.all(column >= 0.0), name
    k = frame.index[::500]
    for i in k:
        r = frame.loc[i]
        assert r["guidance.J"] == pytest.approx(
            cost(r["guidance.kappa"], r["guidance.rho"], r["guidance.b"], 75.0), rel=1e-12)
    start = {n: float(c[0]) for n, c in ly.items() if n not in ("time", "W")}
    k0, b0 = frame["guidance.kappa"].iloc[0], frame["guidance.b"].iloc[0]
    assert start["J"] == pytest.approx(0.5 * (k0 - 75.0) ** 2 + b0 + 1.0 / 3.0)  # rho0 = 1
    for name in ("theta1", "theta2", "theta3", "error1", "error2", "error3", "h", "theta"):
        assert start[name] == pytest.approx(0.0, abs=1e-12), name
    assert ly["W"][0] == pytest.approx(start["J"] + start["flex"])


def test_lyapunov_rises_where_the_kappa_term_hands_over_to_rho_b(seed_climb):
    """What the rows do not show: W + J falls at every step because the kappa term
    (2812 of W(0) = 2815) falls; the rest of it rises by ~112 during the climb
    (mostly rho^3 / 3 and rho b as rho climbs), which the proof allows (it bounds
    the sum)."""
    frame, parameters, _, _ = seed_climb
    ly = prop.lyapunov(frame, parameters, {})
    assert np.all(np.diff(ly["W"]) < 0.0)
    rest = ly["W"] - 0.5 * (frame["guidance.kappa"].to_numpy() - 75.0) ** 2
    rise, t1, t2 = prop.largest_rise(ly["time"], rest)
    assert 50.0 < rise < 0.1 * ly["W"][0] and 60.0 < t1 < t2 < 160.0


# --- the measurement functions -----------------------------------------------------------
def test_inverse_fit_recovers_a_one_over_t_law():
    t = np.linspace(300.0, 400.0, 501)
    a, t0, resid = prop.inverse_fit(t, 1.0 / (0.05 * (t - 187.0)))
    assert a == pytest.approx(0.05) and t0 == pytest.approx(187.0) and resid < 1e-9
    assert prop.inverse_fit(t, np.exp(-(t - 300.0) / 20.0))[2] > 0.02   # not 1/t


@pytest.mark.parametrize("power", [-1.0, -2.0, -0.5])
def test_decay_slope_recovers_the_power_through_zero_crossings(power):
    t = np.linspace(300.0, 400.0, 5001)
    e = (t - 150.0) ** power * np.cos(2.0 * t)          # crosses zero many times
    assert prop.decay_slope(t, e, 150.0) == pytest.approx(power, abs=0.05)
    assert math.isnan(prop.decay_slope(t, np.zeros_like(t), 150.0))


def test_largest_rise():
    t = np.arange(6.0)
    assert prop.largest_rise(t, np.array([5.0, 4.0, 3.0, 2.0, 1.0, 0.0]))[0] == 0.0
    assert prop.largest_rise(t, np.array([5.0, 1.0, 3.0, 0.0, 2.5, 0.0])) == (2.5, 3.0, 4.0)


def test_weights_sigma1_sigma2_are_the_guidances_own():
    w, p = prop.weights(), GuidanceParams()
    assert (w["sigma1"], w["sigma2"]) == (p.sigma1, p.sigma2)
    assert prop.weights({"guidance.sigma2": 7.0})["sigma2"] == 7.0


def test_rigid_part_of_w_decreases_over_the_climbs_speeds_and_table_i_gamma():
    """The cascade weights s_h, s_theta: the derivative of the rigid quadratic form
    along (5) is negative definite at every V_ref of the climb and |gamma| <= 3 deg,
    and s_h is half the largest admissible weight (twice it, or V_ref sqrt(2) V_inf,
    and the form is no longer decreasing)."""
    for V in (9000.0, 10500.0):
        for gamma in (-3.0 * prop.DEG, 0.0, 3.0 * prop.DEG):
            assert prop.rigid_form_margin(V=V, gamma=gamma) > 0.0
    assert prop.rigid_form_margin(V=10500.0 * math.sqrt(2.0) * 1.01) < 0.0


def test_measure_flags_a_violated_claim(seed_climb):
    frame, parameters, _, _ = seed_climb
    bad = frame.copy()
    k = bad.index[len(bad) // 2]
    bad.loc[k, "controller.Phi_cmd"] = PHI_0 - 1e-3
    bad.loc[k, "plant.V"] = 11001.0
    bad.loc[bad.index[-2000:], "guidance.rho"] = 1.0           # rho stops falling
    bad.loc[k, "controller.theta2_CL_a"] *= 2.0                # out of Theta2
    rows = {r.key: r for r in prop.measure(bad, parameters, {})}
    for key in ("phi_above_phi0", "bounded_V", "rho_limit", "rho_rate", "bounded_theta2"):
        assert not rows[key].passed, key


# --- the table and its command --------------------------------------------------------
def test_write_docs_replaces_only_the_block(tmp_path):
    doc = tmp_path / "d.md"
    doc.write_text(f"before\n{prop.BEGIN}\nold\n{prop.END}\nafter\n")
    prop.write_docs(doc, "new")
    assert doc.read_text() == f"before\n{prop.BEGIN}\nnew\n{prop.END}\nafter\n"
    doc.write_text("no markers\n")
    with pytest.raises(prop.PropositionError, match="markers"):
        prop.write_docs(doc, "new")


@pytest.mark.parametrize("argv, message", [
    (["--stop", "50"], "--stop 50 must be"), (["--vehicles", "-1"], "--vehicles -1"),
    (["--level", "1.5"], "--level 1.5"), (["--docs", "/nonexistent.md"], "no such file")])
def test_bad_options_get_one_line(tmp_path, capsys, argv, message):
    assert prop.main(argv + ["--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1


def test_docs_table_is_this_codes_nominal_column(seed_climb):
    """docs/guidance.md section 6c: the table the study generates, for this code
    (regenerate with `python -m studies.proposition --docs docs/guidance.md`)."""
    rows = seed_climb[2]
    block = DOCS.read_text().split(prop.BEGIN, 1)[1].split(prop.END, 1)[0]
    lines = [line for line in block.splitlines() if line.startswith("| ")][1:]
    assert len(lines) == len(prop.KEYS)
    for key, line in zip(prop.KEYS, lines):
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        assert cells[0] == prop.cell(rows[key].claim) and cells[3] == prop.cell(rows[key].shown), key


# --- perturbed vehicles (slow) ---------------------------------------------------------
SAMPLES = range(4)
# Measured and documented (docs/guidance.md 6c): with v1's step rule both bounds
# hold in every sample, kappa stays below kappa* and W + J never rises. What the
# rule leaves: while it binds (samples 1 and 3 near Phi_0 at the end of the
# climb) the cross term rho (1 - lambda) l1^T theta1~ is not cancelled, so the
# integrated dissipation inequality rises past its quadrature uncertainty there,
# and sample 1's h, gamma and alpha errors decay more slowly than the nominal
# band (slope about -0.4). strict: a change that removes these must shrink the list.
KNOWN_FAILURES = {(1, k) for k in ("decay_h", "decay_gamma", "decay_alpha",
                                   "lyapunov_dissipation")} | {(3, "lyapunov_dissipation")}


@pytest.fixture(scope="module")
def study(project_fmus, tmp_path_factory):
    return prop.run(tmp_path_factory.mktemp("proposition_study"), prop.STOP, len(SAMPLES),
                    fmus=project_fmus)


@pytest.mark.slow
@pytest.mark.parametrize("sample, key", [
    pytest.param(s, k, marks=pytest.mark.xfail(strict=True, reason="v1 step rule binding"))
    if (s, k) in KNOWN_FAILURES else (s, k) for s in SAMPLES for k in prop.KEYS])
def test_claim_along_a_perturbed_climb(study, sample, key):
    row = {r.key: r for r in study[f"sample {sample}"]["rows"]}[key]
    assert row.passed, f"{row.claim}: {row.shown} (threshold {row.threshold})"


@pytest.mark.slow
def test_docs_table_is_the_studys(study):
    block = DOCS.read_text().split(prop.BEGIN, 1)[1].split(prop.END, 1)[0]
    assert block.strip() == prop.table(study, prop.STOP).strip()


# --- over a campaign (sweep --proposition) ----------------------------------------------
def test_a_campaign_sample_carries_every_claim(seed_climb):
    """The sweep's columns are measure()'s rows: p41_<key> and p41_<key>_holds."""
    from studies.sweep import proposition_columns
    frame, parameters, rows, keys = seed_climb
    columns = proposition_columns(frame, parameters, {})
    assert list(columns) == [c for k in keys for c in (f"p41_{k}", f"p41_{k}_holds")]
    for key, row in rows.items():
        assert columns[f"p41_{key}"] == row.value and columns[f"p41_{key}_holds"] == row.passed


def test_the_campaign_table_counts_and_picks_the_worst(tmp_path):
    """Holds-in counts, and the worst value: a failing sample first, else the
    smallest for a margin and the largest for the others."""
    import json

    from studies.campaign_table import CampaignTable
    (tmp_path / "campaign.json").write_text(json.dumps(
        {"seed": 1, "level": 0.1, "algorithm": "jacobi", "step": 0.02, "stop": 400.0}))
    table = CampaignTable(tmp_path)
    for sample, (margin, ratio, ok) in enumerate([(0.01, 0.03, True), (0.002, 0.05, True),
                                                  (0.02, 0.2, False)]):
        row = {"sample": sample, "status": "ok", "finished_at": float(sample)}
        for key in prop.KEYS:
            row[f"p41_{key}"], row[f"p41_{key}_holds"] = 0.5, True
        row["p41_phi_above_phi0"], row["p41_error_V"] = margin, ratio
        row["p41_error_V_holds"] = ok
        table.append(row)
    lines = {line.split(" | ")[0][2:]: line for line in
             prop.campaign_table(tmp_path).splitlines() if line.startswith("| `")}
    assert lines["`phi_above_phi0`"] == "| `phi_above_phi0` | 3 of 3 | 0.002 (1) | 0.01 |"
    assert lines["`error_V`"] == "| `error_V` | 2 of 3 | 0.2 (2) | 0.05 |"
    assert len(lines) == len(prop.KEYS)


def test_a_campaign_without_the_claims_is_refused_in_one_line(tmp_path, capsys):
    import json

    from studies.campaign_table import CampaignTable
    (tmp_path / "campaign.json").write_text(json.dumps(
        {"seed": 1, "level": 0.1, "algorithm": "jacobi", "stop": 400.0}))
    CampaignTable(tmp_path).append({"sample": 0, "status": "ok", "finished_at": 0.0})
    assert prop.main(["--campaign", str(tmp_path)]) == 1
    assert capsys.readouterr().err.strip().endswith("(run the campaign with `sweep --proposition`)")
