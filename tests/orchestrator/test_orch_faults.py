"""Issue 21: a foreign FMU's fault never crashes the master or loses the run.

Deliver 1 (FMU faults contained), 2 (SIGTERM, SIGHUP), 3 (results stream to disk:
memory independent of --stop) and 4 (disk full, unwritable --out, resume into the
original --out). The foreign FMU is a plain pythonfmu slave
(foreign/foreign_faulty.py), without fmus.framework's workarounds of pythonfmu's
bugs: after a Python exception in its doStep, any further FMI call on it is a use
after free in pythonfmu's C++ layer (a segfault of the master).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from orch_helpers import make_ssp
from orchestrator.ssp import Connection

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent


def env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def orchestrator(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], env=env(),
                          capture_output=True, text=True, timeout=timeout)


def start(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "orchestrator", *map(str, args)], env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def one_line(stderr: str) -> str:
    """The one line on stderr (no traceback)."""
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


def run_json(out: Path) -> dict:
    return json.loads((out / "run.json").read_text())


def leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in Path(out).iterdir() if ".tmp-" in p.name)


@pytest.fixture(scope="module")
def foreign_fmu(tmp_path_factory) -> Path:
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("foreign")
    return Path(FmuBuilder.build_FMU(HERE / "foreign" / "foreign_faulty.py", dest=dest))


@pytest.fixture(scope="module")
def foreign_ssp(fmus, foreign_fmu, tmp_path_factory) -> Path:
    """ramp.v -> foreign.u, foreign.y -> integ.u (integ: fmus.framework, checks its input)."""
    path = tmp_path_factory.mktemp("foreign_ssp") / "foreign.ssp"
    components = {"ramp": fmus["ramp"], "foreign": foreign_fmu, "integ": fmus["integrator"]}
    return make_ssp(path, components, [Connection("ramp", "v", "foreign", "u"),
                                       Connection("foreign", "y", "integ", "u")],
                    {"ramp.slope": 1.0, "foreign.fail_at": 0.5})


# --- Deliver 1: FMU faults are contained ------------------------------------------
@pytest.mark.parametrize("mode, says", [
    (1, "foreign (t=0.5, stepping): fmi2DoStep failed (fatal): "
        "RuntimeError('ForeignFaulty gave up at t = 0.5')"),
    (2, "foreign (t=0.5, stepping): fmi2DoStep failed (discard)"),
    # the NaN reaches the framework's integrator, which refuses it in its next step
    (3, "integ.u (t=0.5, stepping): fmi2DoStep failed (fatal): ComponentError('input u = nan "
        "is not finite')"),
])
def test_a_failing_foreign_fmu_ends_the_run_with_its_results(foreign_ssp, tmp_path, mode, says):
    out = tmp_path / "out"
    p = orchestrator("run", foreign_ssp, "--stop", "1", "--set", f"foreign.mode={mode}",
                     "--out", out, "--quiet")
    assert p.returncode == 1, (p.returncode, p.stderr)
    frame = pd.read_csv(out / "results.csv")
    assert one_line(p.stderr) == (f"error: {says} (results up to the failure, {len(frame)} "
                                  f"rows, in {out}/)")
    run = run_json(out)
    assert run["error"]["message"] == says
    assert frame["time"].iloc[-1] == pytest.approx(run["end_time"])
    assert run["end_time"] == pytest.approx(0.5) and len(frame) == 51
    assert leftovers(out) == []


def test_a_hanging_fmu_ends_at_the_second_ctrl_c_with_the_results_so_far(foreign_ssp, tmp_path):
    out = tmp_path / "out"
    p = start("run", foreign_ssp, "--stop", "1", "--set", "foreign.mode=4", "--out", out,
              "--quiet")
    time.sleep(3)  # loaded and hanging in the doStep from t = 0.5
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)  # noted, between steps: the FMU never gets there
    time.sleep(0.5)
    assert p.poll() is None
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    frame = pd.read_csv(out / "results.csv")
    assert one_line(err) == f"interrupted: the results so far ({len(frame)} rows) are in {out}/"
    run = run_json(out)
    assert run["error"]["type"] == "Interrupted" and run["end_time"] == pytest.approx(0.5)
    assert frame["time"].iloc[-1] == pytest.approx(0.5) and leftovers(out) == []
