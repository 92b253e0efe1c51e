"""The v2 study (studies/v2_study.py, docs/v2.md): the printed weight departs,
the default one holds; the table in docs is the script's output."""
import math
from pathlib import Path

import pytest

from hypersonic.laws.guidance import SIGMA2
from studies import v2_study

DOCS = Path(__file__).resolve().parents[1] / "docs" / "v2.md"


def test_printed_weight_pins_theta2_hat_on_the_boundary_in_one_step():
    # v2 = Gamma2 c2 w2 rho with c2 ~ -12 per rad against gamma~ ~ 1e-3 rad:
    # the estimate is on Theta2's boundary (nominal (1 +- 0.25)) after 0.02 s
    r = v2_study.run_row(1.0, stop=0.02)
    assert r["theta2_rel_T"] == pytest.approx(0.25, abs=1e-9)
    off = v2_study.run_row(v2_study.OFF, stop=0.02)
    assert off["theta2_rel_T"] < 1e-3


def test_printed_weight_chokes_and_the_default_holds():
    printed = v2_study.run_row(1.0)
    assert printed["choked"] and not printed["stable"]
    assert 150.0 < printed["choke_time"] < 152.0
    assert printed["max_abs_h_tilde"] > 170.0
    default = v2_study.run_row(SIGMA2)
    assert default["stable"] and not default["choked"]
    assert default["min_phi_cmd_margin"] > 0.05 and default["min_phi_cmd_above_phi0"] > 0.0
    assert abs(default["h_tilde_T"]) < 0.2 and default["settling_time"] is not None
    # v2 acts (altitude), but the default's h~ is not that of v2 off
    assert default["max_abs_h_tilde"] > 5.0


def test_cli_refuses_a_bad_weight(capsys):
    with pytest.raises(SystemExit) as e:
        v2_study.main(["--sigma2", "-1"])
    assert e.value.code == 2
    assert "sigma2 must be > 0" in capsys.readouterr().err


@pytest.mark.slow
def test_docs_table_is_the_studys_output(tmp_path):
    """The whole sweep (~70 s): docs/v2.md is what the script writes today."""
    out = tmp_path / "v2.md"
    assert v2_study.main(["--out", str(out), "--quiet"]) == 0
    assert out.read_text() == DOCS.read_text()
    rows = v2_study.sweep([1.0, 1e4, v2_study.OFF], 300.0, 0.02)
    assert [r["stable"] for r in rows] == [False, True, True]
    assert math.isclose(rows[1]["min_phi_cmd_margin"], rows[2]["min_phi_cmd_margin"],
                        abs_tol=1e-3)
