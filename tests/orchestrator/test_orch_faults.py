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
                          capture_output=True, text=True, errors="surrogateescape",
                          timeout=timeout)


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


def build_foreign(name: str, dest: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    return Path(FmuBuilder.build_FMU(HERE / "foreign" / f"{name}.py", dest=dest))


@pytest.fixture(scope="module")
def foreign_fmu(tmp_path_factory) -> Path:
    return build_foreign("foreign_faulty", tmp_path_factory.mktemp("foreign"))


@pytest.fixture(scope="module")
def wide_ssp(fmus, tmp_path_factory) -> Path:
    """ramp.v -> wide.u; wide has 200 outputs."""
    folder = tmp_path_factory.mktemp("wide")
    return make_ssp(folder / "wide.ssp", {"ramp": fmus["ramp"],
                                          "wide": build_foreign("foreign_wide", folder)},
                    [Connection("ramp", "v", "wide", "u")], {"ramp.slope": 1.0})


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
    # (a refusal is fmi2Discard with terminated, its reason the FMU's own message)
    (3, "integ.u (t=0.5, stepping): fmi2DoStep failed (discard): input u = nan is not finite"),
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


class Recorder:
    """An FMU2Slave stand-in that records the calls close() makes."""

    def __init__(self):
        self.calls = []

    def terminate(self):
        self.calls.append("terminate")

    def freeInstance(self):
        self.calls.append("freeInstance")


def closed_slave(worst: int, guid: str = "g"):
    from types import SimpleNamespace

    from orchestrator.slave import Slave

    slave = Slave.__new__(Slave)
    slave.fmu, slave.worst, slave.terminated = Recorder(), worst, False
    slave.interface = SimpleNamespace(guid=guid)
    return slave


@pytest.mark.parametrize("worst, calls", [
    (0, ["terminate", "freeInstance"]), (1, ["terminate", "freeInstance"]),
    (2, ["terminate", "freeInstance"]),   # discard: a failed step may be terminated
    (3, ["freeInstance"]),                # error: reset or free only
    (4, []),                              # fatal: nothing
])
def test_close_calls_only_what_fmi_allows_after_the_worst_status(worst, calls):
    slave = closed_slave(worst)
    fmu = slave.fmu
    slave.close()
    slave.close()  # once only
    assert fmu.calls == calls and slave.fmu is None


def test_after_a_fatal_no_instance_of_that_fmu_is_called_the_others_are_closed():
    from orchestrator.master import Master

    master = Master.__new__(Master)
    master.slaves = {"a": closed_slave(4, "one"), "b": closed_slave(0, "one"),
                     "c": closed_slave(0, "two")}
    fmus = {n: s.fmu for n, s in master.slaves.items()}
    master.close()
    assert {n: f.calls for n, f in fmus.items()} == {
        "a": [], "b": [], "c": ["terminate", "freeInstance"]}


@pytest.fixture(scope="module")
def foreign3_ssp(fmus, tmp_path_factory) -> Path:
    """As foreign_ssp, the foreign FMU an FMI 3.0 one (pythonfmu3)."""
    builder = pytest.importorskip("pythonfmu3").FmuBuilder
    folder = tmp_path_factory.mktemp("foreign3")
    fmu = Path(builder.build_FMU(HERE / "foreign" / "foreign_faulty3.py", dest=folder))
    components = {"ramp": fmus["ramp"], "foreign": fmu, "integ": fmus["integrator"]}
    return make_ssp(folder / "foreign3.ssp", components,
                    [Connection("ramp", "v", "foreign", "u"),
                     Connection("foreign", "y", "integ", "u")],
                    {"ramp.slope": 1.0, "foreign.fail_at": 0.5})


@pytest.mark.parametrize("mode, says", [
    (1, "foreign (t=0.5, stepping): fmi3DoStep failed (fatal): "
        "RuntimeError('ForeignFaulty3 gave up at t = 0.5')"),
    (2, "foreign (t=0.5, stepping): fmi3DoStep failed (error): "
        "ForeignFaulty3 refuses the step at t = 0.5"),
])
def test_a_failing_fmi3_fmu_ends_the_run_with_its_results(foreign3_ssp, tmp_path, mode, says):
    out = tmp_path / "out"
    p = orchestrator("run", foreign3_ssp, "--stop", "1", "--set", f"foreign.mode={mode}",
                     "--out", out, "--quiet")
    assert p.returncode == 1, (p.returncode, p.stderr)
    assert one_line(p.stderr) == (f"error: {says} (results up to the failure, 51 rows, "
                                  f"in {out}/)")
    assert len(pd.read_csv(out / "results.csv")) == 51
    run = run_json(out)
    assert run["status"] == "failed" and run["error"]["component"] == "foreign"


def test_a_hanging_fmu_ends_at_the_second_ctrl_c_with_the_results_so_far(foreign_ssp, tmp_path):
    out, marker = tmp_path / "out", tmp_path / "hanging"
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", foreign_ssp, "--stop",
                          "1", "--set", "foreign.mode=4", "--out", out, "--quiet"],
                         env={**env(), "FOREIGN_HANG_MARKER": str(marker)},
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for _ in range(1200):  # until the FMU hangs in its doStep from t = 0.5
        if marker.exists() or p.poll() is not None:
            break
        time.sleep(0.05)
    time.sleep(0.2)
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


def test_an_fmu_that_ends_the_process_leaves_the_rows_streamed_and_a_running_run_json(
        foreign_ssp, tmp_path):
    """os._exit in an FMU ends the master's process too (the FMU runs in it): nothing
    runs after it. What is saved: results.csv up to the last chunk written (the
    rows stream to disk), and run.json saying "running", not an earlier run's."""
    out = tmp_path / "out"
    orchestrator("run", foreign_ssp, "--stop", "0.2", "--out", out, "--quiet")  # an earlier run
    p = orchestrator("run", foreign_ssp, "--stop", "100", "--set", "foreign.mode=5",
                     "--set", "foreign.fail_at=60", "--out", out, "--quiet")
    assert p.returncode == 3, (p.returncode, p.stderr)  # the FMU's exit code, no segfault
    run = run_json(out)
    assert run["status"] == "running" and run["pid"] and run["error"] is None
    frame = pd.read_csv(out / "results.csv")
    assert len(frame) == 4096 and frame["time"].iloc[-1] == pytest.approx(40.95)
    assert not (out / "results.parquet").exists()
    again = orchestrator("run", foreign_ssp, "--stop", "0.2", "--out", out, "--quiet")
    assert again.returncode == 0 and leftovers(out) == []  # the killed run's temporary files
    assert run_json(out)["status"] == "finished"


# --- Deliver 2: SIGTERM and SIGHUP --------------------------------------------------
def wait_for_running(p: subprocess.Popen, out: Path) -> None:
    """Until run.json says this run is running (its earlier run's is gone)."""
    for _ in range(600):
        try:
            if run_json(out).get("pid") == p.pid or p.poll() is not None:
                break
        except (OSError, ValueError):
            pass
        time.sleep(0.05)
    assert p.poll() is None, p.communicate()


@pytest.mark.parametrize("signum, rc", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_end_a_run_like_ctrl_c(foreign_ssp, tmp_path, signum, rc):
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    tmp.mkdir()
    orchestrator("run", foreign_ssp, "--stop", "0.2", "--out", out, "--quiet")  # an earlier run
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", foreign_ssp, "--stop",
                          "10000", "--out", out, "--quiet"], env={**env(), "TMPDIR": str(tmp)},
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_running(p, out)
    assert run_json(out)["status"] == "running" and not (out / "results.csv").exists()
    time.sleep(1.0)
    p.send_signal(signum)
    _, err = p.communicate(timeout=60)
    assert p.returncode == rc, err
    name = signal.Signals(signum).name
    frame = pd.read_csv(out / "results.csv")
    assert one_line(err) == (f"interrupted by {name}: the results so far ({len(frame)} rows) "
                             f"are in {out}/")
    run = run_json(out)
    assert run["status"] == "interrupted" and run["error"]["signal"] == name
    assert run["rows"] == len(frame) > 1 and frame["time"].iloc[-1] <= run["end_time"] + 1e-9
    assert (out / "results.parquet").is_file() and leftovers(out) == []
    assert list(tmp.iterdir()) == []  # the unpacked FMUs and the run's work folder: removed


def test_a_killed_run_leaves_no_earlier_results_looking_current(foreign_ssp, tmp_path):
    out = tmp_path / "out"
    orchestrator("run", foreign_ssp, "--stop", "0.2", "--out", out, "--quiet")
    assert run_json(out)["status"] == "finished"
    p = start("run", foreign_ssp, "--stop", "10000", "--out", out, "--quiet")
    wait_for_running(p, out)
    time.sleep(0.5)
    p.kill()  # SIGKILL: nothing of the master runs
    p.communicate(timeout=30)
    run = run_json(out)
    assert run["status"] == "running" and run["pid"] == p.pid
    assert not (out / "results.parquet").exists()


CLIMB_DRIVER = """
import os, signal, sys
from orchestrator.interrupt import SIGNALS, raise_interrupted
import studies.climb.command as command
for signum in SIGNALS[1:]:
    signal.signal(signum, raise_interrupted)
original = command.run
def run(scenario, case, *args, **kwargs):
    if case == "unguided":  # the guided run has finished: SIGHUP now
        os.kill(os.getpid(), signal.SIGHUP)
    return original(scenario, case, *args, **kwargs)
command.run = run
from orchestrator.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_climb_ended_by_sighup_keeps_its_finished_run(project_fmus, tmp_path):
    out = tmp_path / "climb"
    p = subprocess.run([sys.executable, "-c", CLIMB_DRIVER, "climb", "--out", out, "--build",
                        project_fmus["plant"].parent, "--stop", "1", "--no-figures", "--quiet"],
                       env=env(), capture_output=True, text=True, timeout=300)
    assert p.returncode == 129, p.stderr
    assert one_line(p.stderr) == f"interrupted by SIGHUP: the results so far are in {out}/"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == {"run": "unguided", "reason": "interrupted by SIGHUP",
                                      "signal": "SIGHUP"}
    assert summary["guided"]["final_time"] == pytest.approx(1.0)
    assert len(pd.read_csv(out / "guided.csv")) == 51
    assert leftovers(out) == [] and not (out / "unguided.csv").exists()


def test_sigterm_during_the_guided_climb(project_fmus, tmp_path):
    out, tmp = tmp_path / "climb", tmp_path / "tmp"
    tmp.mkdir()
    # a 3000 s climb (150,000 steps): with the compiled kernels the seed's 300 s run
    # can end within the 2 s below, and this test is about a run cut short
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", "climb", "--out", out,
                          "--build", project_fmus["plant"].parent, "--no-figures", "--quiet",
                          "--stop", "3000"],
                         env={**env(), "TMPDIR": str(tmp)}, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    for _ in range(600):
        if (out / "guided.ssp").is_file() or p.poll() is not None:
            break
        time.sleep(0.05)
    time.sleep(2.0)  # stepping the guided run
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert one_line(err) == f"interrupted by SIGTERM: the results so far are in {out}/"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"]["run"] == "guided"
    guided = pd.read_csv(out / "guided.csv")
    assert 1 < len(guided) < 150001
    assert leftovers(out) == [] and list(tmp.iterdir()) == []


# --- Deliver 3: results stream to disk ------------------------------------------------
PEAK = """
import resource, subprocess, sys
subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, check=True)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def peak_rss_mb(*args) -> float:
    """Peak resident memory [MB] of `python -m orchestrator ARGS` (a child of a child,
    so that no other child of the test counts)."""
    p = subprocess.run([sys.executable, "-c", PEAK, sys.executable, "-m", "orchestrator",
                        *map(str, args)], env=env(), capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    return int(p.stdout.split()[-1]) / 1024.0


def test_memory_does_not_grow_with_the_stop_time(wide_ssp, tmp_path):
    """Peak memory of a run of 3000 rows (past the first chunk written) and of one of
    12000: the rows (about 1.6 kB each) stream to disk. Before, the longer run took
    about 34 MB more (the rows, their DataFrame and the tables written from it)."""
    short = peak_rss_mb("run", wide_ssp, "--stop", "30", "--out", tmp_path / "short",
                        "--quiet", "--csv")
    long = peak_rss_mb("run", wide_ssp, "--stop", "120", "--out", tmp_path / "long",
                       "--quiet", "--csv")
    frame = pd.read_parquet(tmp_path / "long" / "results.parquet")
    assert len(frame) == 12001 and frame.shape[1] == 1 + 3 + 200 + 1   # ~19 MB of values
    print(f"peak RSS: stop 30 {short:.0f} MB, stop 120 {long:.0f} MB")
    assert long - short < 8.0, (short, long)
    csv = pd.read_csv(tmp_path / "long" / "results.csv")
    pd.testing.assert_frame_equal(csv, frame, check_dtype=False, check_exact=True)


# --- Deliver 4: disk full, unwritable outputs, resume into the original --out --------
@pytest.fixture
def small_disk(tmp_path):
    """A 1 MB file system (tmpfs; root only, else the test is skipped)."""
    folder = tmp_path / "small"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1M", "tmpfs", str(folder)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def test_disk_full_names_the_file_and_keeps_what_was_written(loop_ssp, small_disk):
    out = small_disk / "out"
    p = orchestrator("run", loop_ssp, "--stop", "500", "--out", out, "--quiet")
    assert p.returncode == 1, p.stderr
    assert one_line(p.stderr) == f"error: cannot write {out}/results.csv: no space left on device"
    lines = (out / "results.csv").read_text().splitlines()
    assert lines[0].startswith('"time",') and len(lines) > 4096  # the chunks that fitted
    assert not (out / "results.parquet").exists() and leftovers(out) == []


def test_an_out_that_is_not_utf8_is_written(loop_ssp, tmp_path):
    out = Path(os.fsdecode(bytes(tmp_path) + b"/out\xff\xfe"))
    p = orchestrator("run", loop_ssp, "--stop", "0.2", "--out", out, "--quiet", "--csv")
    assert p.returncode == 0, p.stderr
    with open(out / "results.parquet", "rb") as f:  # pyarrow cannot encode the path
        assert len(pd.read_parquet(f)) == 21
    assert len(pd.read_csv(out / "results.csv")) == 21
    assert run_json(out)["status"] == "finished"


def test_an_out_whose_files_are_too_long_names_the_file(loop_ssp, tmp_path):
    """A folder whose path is so long that it can be created and claimed but the
    temporary Parquet file's name passes PATH_MAX (4095 bytes): one line naming it;
    results.csv and run.json, whose names are shorter, are written."""
    base = str(tmp_path)
    parts, length = [], len(base)
    while length < 4072 - 201:
        parts.append("d" * 200)
        length += 201
    parts.append("e" * (4072 - length - 1))
    out = Path(base, *parts)
    assert len(str(out)) == 4072
    p = orchestrator("run", loop_ssp, "--stop", "0.2", "--out", out, "--quiet")
    assert p.returncode == 1, p.stderr
    assert one_line(p.stderr) == f"error: cannot write {out}/results.parquet: file name too long"
    assert len(pd.read_csv(out / "results.csv")) == 21
    run = run_json(out)
    assert run["status"] == "failed" and "file name too long" in run["error"]["message"]


def test_resume_into_the_original_out_is_refused(loop_ssp, tmp_path):
    out = tmp_path / "out"
    first = orchestrator("run", loop_ssp, "--stop", "1", "--checkpoint-at", "0.5", "--out",
                         out, "--quiet", "--csv")
    assert first.returncode == 0, first.stderr
    before = (out / "results.csv").read_bytes()
    checkpoint = next(out.glob("checkpoint_*.ckpt"))
    p = orchestrator("run", loop_ssp, "--stop", "2", "--resume", checkpoint, "--out", out,
                     "--quiet")
    assert p.returncode == 1
    assert one_line(p.stderr) == (
        f"error: --out {out} holds the results of a run (results.csv, results.parquet): "
        "resuming there would replace them with the resumed segment; resume into another "
        "--out")
    assert (out / "results.csv").read_bytes() == before
    elsewhere = orchestrator("run", loop_ssp, "--stop", "2", "--resume", checkpoint, "--out",
                             tmp_path / "resumed", "--quiet")
    assert elsewhere.returncode == 0, elsewhere.stderr
