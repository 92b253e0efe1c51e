"""Each error: a one-line message naming component, variable and time, a non-zero
exit code from the CLI, and the results up to the failure written."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest

import orchestrator
from orch_helpers import CHAIN_LINK, edit_ssd, make_ssp
from orchestrator.errors import (FMUCallError, OrchestratorError, SystemFileError,
                                 UnsafeArchiveError, WiringError)
from orchestrator.ssp import Connection

ROOT = Path(__file__).resolve().parents[2]


def cli(*args, cwd=None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=120)


def one_line(error: OrchestratorError) -> str:
    text = str(error)
    assert "\n" not in text
    return text


@pytest.fixture(scope="module")
def faulty_ssp(fmus, tmp_path_factory):
    path = tmp_path_factory.mktemp("faulty") / "faulty.ssp"
    components = {"ramp": fmus["ramp"], "faulty": fmus["faulty"], "integ": fmus["integrator"]}
    return make_ssp(path, components,
                    [Connection("ramp", "v", "faulty", "u"), Connection("faulty", "y", "integ", "u")],
                    {"faulty.fail_at": 0.5, "ramp.slope": 1.0})


def test_fmu_failing_mid_run(faulty_ssp, tmp_path):
    with pytest.raises(FMUCallError) as e:
        orchestrator.simulate(faulty_ssp, out=tmp_path)
    text = one_line(e.value)
    assert text.startswith("faulty.fail_at (t=0.5, stepping): fmi2DoStep failed")
    assert "deliberate failure" in text
    assert (e.value.component, e.value.time) == ("faulty", 0.5)
    # results up to the failure: returned with the error and written
    assert e.value.results["time"].iloc[-1] == pytest.approx(0.5)
    written = pd.read_csv(tmp_path / "results.csv")
    assert len(written) == 51 and written["time"].iloc[-1] == pytest.approx(0.5)
    pd.testing.assert_frame_equal(written, e.value.results, check_dtype=False)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["error"]["component"] == "faulty" and run["error"]["time"] == 0.5
    assert run["end_time"] == 0.5


def test_fmu_failing_mid_run_from_the_cli(faulty_ssp, tmp_path):
    result = cli("run", faulty_ssp, "--out", tmp_path / "out")
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert lines[0].startswith("error: faulty.fail_at (t=0.5, stepping): fmi2DoStep failed")
    assert len(pd.read_parquet(tmp_path / "out" / "results.parquet")) == 51


def test_nonfinite_value_names_the_variable(faulty_ssp):
    with pytest.raises(FMUCallError) as e:
        orchestrator.simulate(faulty_ssp, set={"ramp.slope": "nan"})
    text = one_line(e.value)
    assert text.startswith("ramp.slope (t=0, initialization): fmi2")  # first get or exit
    assert "not finite" in text


def test_missing_fmu_in_the_ssp(faulty_ssp, tmp_path):
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(faulty_ssp) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            if item.filename != "resources/integ.fmu":
                dst.writestr(item, src.read(item.filename))
    with pytest.raises(SystemFileError) as e:
        orchestrator.simulate(broken)
    assert one_line(e.value) == ("integ (t=0, loading): FMU file not found: "
                                 "resources/integ.fmu in broken.ssp")
    result = cli("run", broken, "--out", tmp_path / "out")
    assert result.returncode == 1 and "FMU file not found" in result.stderr
    assert json.loads((tmp_path / "out" / "run.json").read_text())["error"]["component"] == "integ"


def test_missing_replacement_fmu_file(faulty_ssp, tmp_path):
    with pytest.raises(SystemFileError) as e:
        orchestrator.simulate(faulty_ssp, fmus={"integ": tmp_path / "nowhere.fmu"})
    assert one_line(e.value).startswith("integ (t=0, loading): FMU file not found:")


def test_missing_system_file(tmp_path):
    result = cli("run", tmp_path / "none.ssp", "--out", tmp_path / "out")
    assert result.returncode == 1
    assert "system file not found" in result.stderr


def test_connection_naming_an_unknown_port(chain_ssp, tmp_path):
    path = edit_ssd(chain_ssp, tmp_path / "p.ssp", CHAIN_LINK,
                    CHAIN_LINK.replace('endConnector="x"', 'endConnector="nope"'))
    with pytest.raises(WiringError) as e:
        orchestrator.simulate(path)
    assert one_line(e.value) == ("damper.nope (t=0, loading): connection integ.x -> damper.nope:"
                                 " damper has no variable 'nope'")


def test_type_mismatch(chain_ssp, tmp_path):
    path = edit_ssd(chain_ssp, tmp_path / "t.ssp",
                    'startElement="ramp" startConnector="v" endElement="integ"',
                    'startElement="ramp" startConnector="flag" endElement="integ"')
    with pytest.raises(WiringError) as e:
        orchestrator.simulate(path)
    assert one_line(e.value) == ("integ.u (t=0, loading): connection ramp.flag -> integ.u: "
                                 "type mismatch (Boolean -> Real)")


def test_unit_mismatch(chain_ssp, tmp_path):
    path = edit_ssd(chain_ssp, tmp_path / "u.ssp", CHAIN_LINK,
                    CHAIN_LINK.replace('startElement="integ" startConnector="x"',
                                       'startElement="ramp" startConnector="v"'))
    with pytest.raises(WiringError) as e:
        orchestrator.simulate(path)
    assert one_line(e.value) == ("damper.x (t=0, loading): connection ramp.v -> damper.x: "
                                 "unit mismatch (m/s -> m)")


def evil_copy(fmu: Path, dest: Path) -> Path:
    shutil.copyfile(fmu, dest)
    with zipfile.ZipFile(dest, "a") as zf:
        zf.writestr("../evil", "outside")
    return dest


def test_fmu_archive_unpacking_outside_its_folder(chain_ssp, fmus, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    evil = evil_copy(fmus["damper"], work / "evil.fmu")
    with pytest.raises(UnsafeArchiveError) as e:
        orchestrator.simulate(chain_ssp, fmus={"damper": evil})
    assert one_line(e.value) == ("damper (t=0, loading): archive evil.fmu: entry '../evil' "
                                 "climbs out with '..': it would unpack outside its folder")
    assert not (tmp_path / "evil").exists()
    result = cli("run", chain_ssp, "--fmu", f"damper={evil}", "--out", tmp_path / "out")
    assert result.returncode == 1 and "would unpack outside its folder" in result.stderr


def test_fmu_inside_the_ssp_unpacking_outside(chain_ssp, fmus, tmp_path):
    from orchestrator.ssp import replace_in_zip

    evil = evil_copy(fmus["damper"], tmp_path / "evil.fmu")
    path = replace_in_zip(chain_ssp, "resources/damper.fmu", evil.read_bytes(),
                          tmp_path / "evil.ssp")
    with pytest.raises(UnsafeArchiveError, match="damper"):
        orchestrator.simulate(path)


def test_ssp_archive_unpacking_outside(chain_ssp, tmp_path):
    evil = evil_copy(chain_ssp, tmp_path / "evil.ssp")
    with pytest.raises(UnsafeArchiveError, match="'../evil'"):
        orchestrator.simulate(evil)
