"""Issue 20's campaigns in every schedule and step, as docs/campaigns.md
(section 3b-2) reports them: every sample's row (docs/campaigns/NAME-all.csv,
written by studies.campaign_report from the campaign folder) ran in the named
schedule and step, finished, never choked and kept Phi_0 < Phi_cmd < Phi_ch at
every step. The campaigns themselves are long runs (the commands are in the
doc); this checks what they left."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

ASSETS = Path(__file__).resolve().parents[1] / "docs" / "campaigns"
# name: (algorithm, step [s], samples) as the doc's commands ran them
CAMPAIGNS = {
    "jacobi": ("jacobi", 0.02, 1000),
    "jacobi-s040": ("jacobi", 0.04, 100),
    "gs-s040": ("gauss-seidel", 0.04, 100),
    "jacobi-s010": ("jacobi", 0.01, 100),
    "gs-s010": ("gauss-seidel", 0.01, 100),
    "jacobi-s005": ("jacobi", 0.005, 10),
    "gs": ("gauss-seidel", 0.02, 1000),
}


@pytest.mark.parametrize("name", CAMPAIGNS)
def test_every_vehicle_keeps_both_bounds(name):
    algorithm, step, samples = CAMPAIGNS[name]
    rows = pd.read_csv(ASSETS / f"{name}-all.csv")
    assert len(rows) == samples and rows["sample"].is_unique
    assert set(rows["algorithm"]) == {algorithm}
    assert rows["step"].tolist() == pytest.approx([step] * samples)
    assert (rows["status"] == "ok").all() and not rows["choked"].any()
    assert (rows["steps_phi_cmd_below_phi0"] == 0).all()
    assert (rows["steps_phi_cmd_above_phi_ch"] == 0).all()
    assert (rows["min_phi_cmd_above_phi0"] > 0).all() and (rows["min_phi_cmd_margin"] > 0).all()
