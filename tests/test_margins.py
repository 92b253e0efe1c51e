"""Issue 20's generated tables. The margin table (studies/margins.py,
docs/guidance.md section 6b-3): the sampled-data loop keeps at least half of the
continuous-time design's margin to Phi_0 for the Jacobi campaign's thinnest
vehicles and the nominal one, in both schedules. The host table
(studies/host_vehicles.py, docs/hosts.md): perturbed vehicles in ecos and
libcosim stay inside (Phi_0, Phi_ch). The slow tests rerun them."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from studies import host_vehicles, margins, rule_vs_step
from studies.generated import read_block

DOCS = Path(__file__).resolve().parents[1] / "docs"
TABLES = {"margins": (margins, "guidance.md"), "host_vehicles": (host_vehicles, "hosts.md"),
          "rule_vs_step": (rule_vs_step, "campaigns.md")}


def table(name: str = "margins") -> dict:
    return json.loads((DOCS / f"{name}.json").read_text())


@pytest.mark.parametrize("name", TABLES)
def test_the_doc_shows_the_json_table(name):
    """The generated block of the doc is the markdown of the study's JSON file."""
    module, doc = TABLES[name]
    assert read_block(DOCS / doc, module.BEGIN, module.END) == module.markdown(table(name)).strip()


def test_the_table_meets_the_acceptance():
    """Every vehicle of the table holds Phi_0 < Phi_cmd < Phi_ch in both schedules,
    with at least half of the continuous loop's margin to Phi_0."""
    result = table()
    assert len(result["rows"]) == result["count"] + 1
    assert result["rows"][0]["sample"] == -1  # the nominal vehicle
    for row in result["rows"]:
        for name in ("jacobi", "gauss-seidel"):
            assert row[name]["status"] == "ok", (row["sample"], name)
            assert row[name]["above_phi0"] > 0.0 and row[name]["below_phi_ch"] > 0.0
            assert row[f"{name}_ratio"] >= 0.5, (row["sample"], name)


def test_a_stall_at_the_barrier_ends_the_continuous_run(monkeypatch):
    """The stall rule ends a run whose steps stay shorter than STALL_STEP: with a
    threshold above every step the nominal climb takes, it ends after STALL_STEPS."""
    monkeypatch.setattr(margins, "STALL_STEP", math.inf)
    monkeypatch.setattr(margins, "STALL_STEPS", 50)
    m = margins.continuous_margin(None, stop=5.0)
    assert m.steps == 50 and m.end_time < 5.0
    assert m.failure.startswith("stalled at t = ")
    assert m.above_phi0 > 0.0 and m.below_phi_ch > 0.0


@pytest.mark.slow
def test_the_table_is_what_the_code_measures():
    """Rerun each vehicle (the continuous loop and the co-simulation in both
    schedules): the figures of docs/margins.json to 1e-9 (the co-simulation's to
    the bit), so the table and its acceptance are the code's."""
    result = table()
    for row in result["rows"]:
        again = margins.measure(row["sample"], result["settings"], result["rtol"])
        for name in ("jacobi", "gauss-seidel"):
            assert again[name] == row[name], (row["sample"], name)
        for key in ("above_phi0", "below_phi_ch", "end_time"):
            assert again["continuous"][key] == pytest.approx(row["continuous"][key],
                                                             rel=1e-9, abs=1e-12)


def test_every_vehicle_stays_inside_in_both_hosts():
    result = table("host_vehicles")
    assert {r["host"] for r in result["rows"]} == set(host_vehicles.HOSTS)
    for r in result["rows"]:
        assert r["status"] == "ok", r
        assert r["end_time"] == pytest.approx(result["stop"]), r
        assert r["steps_outside"] == 0 and r["above_phi0"] > 0.0 and r["below_phi_ch"] > 0.0, r


@pytest.mark.slow
@pytest.mark.parametrize("host", host_vehicles.HOSTS)
def test_the_thinnest_vehicle_flies_the_same_again(host, project_fmus):
    result = table("host_vehicles")
    thinnest = min((r for r in result["rows"] if r["host"] == host),
                   key=lambda r: r["above_phi0"])
    again = host_vehicles.fly(host, thinnest["sample"], result["settings"], project_fmus,
                              result["stop"])
    assert again == thinnest


def test_the_step_table_is_the_campaigns_rows():
    """docs/rule_vs_step.json is what the campaigns' CSV files beside the doc give."""
    assert rule_vs_step.compare(DOCS / "campaigns") == table("rule_vs_step")
