"""build/system.ssp: written by build_fmus.py, read by our orchestrator and by Ecos."""
import subprocess

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from studies import build as build_fmus
from orchestrator.ssp import read_ssp
import orchestrator
from orchestrator.hosts.ecos import ecos_environment, ecos_executable, read_ecos_csv

STEP, STOP = 0.02, 2.0


@pytest.fixture(scope="module")
def system_ssp(project_fmus, tmp_path_factory):
    return build_fmus.write_system_file(tmp_path_factory.mktemp("system"), project_fmus)


def test_system_has_the_three_components_every_connection_and_both_runs(system_ssp):
    ssd = read_ssd(str(system_ssp), validate=True)  # against the SSP 1.0 schema
    names = {c.name for c in ssd.system.elements}
    assert names == {"plant", "controller", "guidance"}
    ends = {(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in ssd.system.connections}
    for link in (("controller", "Phi", "plant", "Phi"), ("plant", "V", "controller", "V"),
                 ("guidance", "V_ref", "controller", "V_ref"),
                 ("controller", "theta1_CT_Phi_0", "guidance", "theta1_CT_Phi_0"),
                 ("plant", "gamma", "guidance", "gamma"),
                 # the sample times and the applied Phi (docs/guidance.md, section 4b)
                 ("plant", "t_x", "guidance", "t_x"), ("plant", "t_x", "controller", "t_x"),
                 ("guidance", "t_ref", "controller", "t_ref"),
                 ("controller", "Phi", "guidance", "Phi")):
        assert link in ends, link
    system = orchestrator.ssp.read_ssp(system_ssp)
    assert {"guided", "unguided"} <= set(system.parameter_sets)


@pytest.mark.skipif(ecos_executable() is None, reason="ecos (ecospy + libtbb12) not installed")
def test_ecos_runs_system_ssp_and_matches_our_jacobi_run(system_ssp, tmp_path):
    command = [str(ecos_executable()), "simulate", "--path", str(system_ssp),
               "--stepSize", repr(STEP), "--stopTime", repr(STOP + STEP / 2),
               "--parameterSet", "guided", "--logLevel", "warn"]
    with ecos_environment() as env:
        result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True,
                                timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    ecos = read_ecos_csv(tmp_path / f"{system_ssp.stem}.csv")
    ours = orchestrator.simulate(system_ssp, stop=STOP, step=STEP, algorithm="jacobi",
                                 parameter_set="guided")
    V_ecos, V_ours = np.array(ecos["plant.V"]), ours["plant.V"].to_numpy()
    assert len(V_ecos) == len(V_ours) == round(STOP / STEP) + 1
    assert np.ptp(V_ours) > 1.0  # the vehicle accelerates: a real comparison
    assert np.max(np.abs(V_ecos / V_ours - 1)) < 1e-9
    h_ecos = np.array(ecos["plant.h"])
    assert np.max(np.abs(h_ecos / ours["plant.h"].to_numpy() - 1)) < 1e-9


def test_the_system_file_lists_the_components_in_one_order(project_fmus, tmp_path):
    """Written by the build step (FMUs in name order) or by the climb (COMPONENTS
    order), build/system.ssp is the same file: its component order breaks the
    Gauss-Seidel order's ties, so a result must not depend on who wrote it."""
    from studies.parameter_sets import COMPONENTS

    by_name = dict(sorted(project_fmus.items()))
    by_loop = {n: project_fmus[n] for n in COMPONENTS}
    assert list(by_name) != list(by_loop)
    a = build_fmus.write_system_file(tmp_path / "a", by_name)
    b = build_fmus.write_system_file(tmp_path / "b", by_loop)
    assert list(read_ssp(a).components) == list(COMPONENTS)
    assert a.read_bytes() == b.read_bytes()


RUN_SIZE_LIMIT = 25e6   # bytes: what a plain `run` may write, as the climb (chosen)


def test_a_plain_run_of_the_whole_climb_writes_under_25_mb(built_system, tmp_path):
    """`python -m orchestrator run build/system.ssp --parameter-set guided` at the
    SSD's default length (the whole 300 s climb), every variable recorded: the
    Parquet file and run.json, no CSV unless --csv."""
    import json
    import sys

    import pandas as pd

    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(built_system),
                           "--parameter-set", "guided", "--quiet", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    run = json.loads((out / "run.json").read_text())
    assert run["files"] == {"parquet": "results.parquet"} and not (out / "results.csv").exists()
    assert run["end_time"] == pytest.approx(read_ssp(built_system).default_experiment.stop)
    frame = pd.read_parquet(out / "results.parquet")
    assert len(frame) == run["steps"] + 1 and len(frame.columns) > 150
    total = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    assert total < RUN_SIZE_LIMIT, f"{total / 1e6:.1f} MB"
