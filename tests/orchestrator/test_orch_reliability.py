"""Issue 11, reliability: options refused before anything runs, --out claimed (writable,
locked, atomic, never mixed with an earlier run), SIGINT ends with rc 130 and the
results so far, FMU builds into one folder serialised."""
from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import orchestrator
from orchestrator import cli as cli_module
from orchestrator import outdir, results
from orchestrator.errors import OptionError, OrchestratorError
from test_orch_errors import cli

ROOT = Path(__file__).resolve().parents[2]


def files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in Path(folder).rglob("*")}


def one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr
    assert lines and "error:" in lines[-1], stderr
    assert len([line for line in lines if "error" in line]) == 1, stderr
    return lines[-1]


def run_main(capsys, *args) -> tuple[int, str]:
    """cli.main in this process: (rc, stderr); argparse's refusals exit with rc 2."""
    try:
        rc = cli_module.main([str(a) for a in args])
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else 1
    return rc, capsys.readouterr().err


# --- numeric options -------------------------------------------------------------
@pytest.mark.parametrize("options, says", [
    (["--stop", "inf"], "argument --stop: expected a finite number"),
    (["--stop", "nan"], "argument --stop: expected a finite number"),
    (["--start=-inf"], "argument --start: expected a finite number"),
    (["--record-every", "0"], "argument --record-every: expected an integer >= 1"),
    (["--step", "0"], "argument --step: expected a number > 0"),
    (["--step=-0.01"], "argument --step: expected a number > 0"),
    (["--checkpoint-at", "nan"], "argument --checkpoint-at: expected a finite number"),
    (["--stop=-1"], "stop time -1 must be after the start time 0"),
    (["--start", "5", "--stop", "2"], "stop time 2 must be after the start time 5"),
    (["--step", "5", "--stop", "2"], "communication step 5 must be > 0 and at most stop - start = 2"),
    (["--step", "1e-30"], "more than 1e+07"),
    (["--step", "1e-9", "--stop", "1"], "1e+09 communication steps from 0 to 1 by 1e-09: more "
                                        "than 1e+07"),
    (["--checkpoint-at", "7"], "checkpoint time 7.0 is outside the run (after 0, up to 1)"),
    (["--checkpoint-at", "0"], "checkpoint time 0.0 is outside the run"),
    (["--rate", "damper=0"], "--rate takes INSTANCE=M with an integer M >= 1"),
])
def test_bad_numbers_are_refused_before_anything_is_written(loop_ssp, tmp_path, capsys,
                                                            options, says):
    out = tmp_path / "out"
    rc, err = run_main(capsys, "run", loop_ssp, *options, "--out", out)
    assert 1 <= rc <= 127
    assert says in one_error_line(err)
    assert not out.exists()


def test_the_api_checks_the_same_numbers(loop_ssp):
    for bad in (dict(stop=float("inf")), dict(stop=float("nan")), dict(stop=-1.0),
                dict(start=5.0, stop=2.0), dict(step=5.0, stop=2.0), dict(record_every=0),
                dict(record_every=1.5), dict(checkpoint_at=[2.0])):
        with pytest.raises(OptionError) as e:
            orchestrator.simulate(loop_ssp, **bad)
        assert "\n" not in str(e.value) and e.value.results is None


def test_a_checkpoint_at_the_stop_time_is_inside_the_run(loop_ssp, tmp_path):
    frame = orchestrator.simulate(loop_ssp, stop=0.2, checkpoint_at=0.2, out=tmp_path)
    assert frame.attrs["run"]["checkpoints"] and frame["time"].iloc[-1] == pytest.approx(0.2)


@pytest.mark.parametrize("options, says", [
    (["--qbar", "0"], "dynamic pressure 0 psf is outside Table I [182.5, 2200] psf"),
    (["--alpha", "90"], "angle of attack 90 deg is outside Table I [-5, 5] deg"),
    (["--v-final", "nan"], "argument --v-final: expected a finite number"),
    (["--v-initial", "20000"], "initial velocity 20000 ft/s is outside Table I"),
    (["--uncertainty", "2"], "--uncertainty 2.0 must be in [0, 1)"),
    (["--kappa", "0"], "argument --kappa: expected a number > 0"),
    (["--stop", "0"], "argument --stop: expected a number > 0"),
    (["--stop", "1", "--step", "5"], "communication step 5 must be at most the stop time 1"),
    (["--record-every", "0"], "argument --record-every: expected an integer >= 1"),
    (["--perturb", "mass=x"], "--perturb takes GROUP=M with a number M, got 'x'"),
    (["--perturb=mass=-1"], "--perturb multiplier '-1' must be a finite number > 0"),
])
def test_climb_options_are_refused_before_anything_runs(tmp_path, capsys, options, says):
    out = tmp_path / "climb"
    rc, err = run_main(capsys, "climb", "--quiet", "--no-figures", "--build", tmp_path / "b",
                       *options, "--out", out)
    assert 1 <= rc <= 127
    assert says in one_error_line(err)
    assert not out.exists() and not (tmp_path / "b").exists()


@pytest.mark.parametrize("workers", ["0", "-1"])
def test_sweep_refuses_no_workers(tmp_path, capsys, workers):
    rc, err = run_main(capsys, "sweep", "--samples", "1", "--workers", workers,
                       "--out", tmp_path / "c")
    assert rc == 2 and "argument --workers: expected an integer >= 1" in one_error_line(err)
    from studies.sweep import run_campaign
    with pytest.raises(ValueError, match="workers 0 must be an integer >= 1"):
        run_campaign(tmp_path / "c", 1, workers=0)
    assert not (tmp_path / "c").exists()


# --- --out ----------------------------------------------------------------------
def test_missing_ssp_writes_nothing(tmp_path):
    result = cli("run", "missing.ssp", cwd=tmp_path)
    assert result.returncode == 1
    assert "system file not found: missing.ssp" in one_error_line(result.stderr)
    assert files(tmp_path) == set()


@pytest.mark.parametrize("where, says", [("file", "is not a folder (it is a file)"),
                                         ("file/sub", "cannot create output folder")])
def test_out_that_is_a_file_is_refused_before_the_run(loop_ssp, tmp_path, capsys, where, says):
    (tmp_path / "file").write_text("mine")
    rc, err = run_main(capsys, "run", loop_ssp, "--out", tmp_path / where)
    assert rc == 1 and says in one_error_line(err)
    assert files(tmp_path) == {"file"} and (tmp_path / "file").read_text() == "mine"


def test_read_only_out_is_refused_before_the_run(loop_ssp, tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        undo = lambda: folder.chmod(0o755)  # noqa: E731
    else:  # root writes through permissions: make the folder immutable instead
        made = subprocess.run(["chattr", "+i", str(folder)], capture_output=True)
        if made.returncode != 0:
            pytest.skip("root, and chattr +i is not available here")
        undo = lambda: subprocess.run(["chattr", "-i", str(folder)])  # noqa: E731
    try:
        called = []
        original = orchestrator.simulation._simulate
        orchestrator.simulation._simulate = lambda **kw: called.append(kw)
        try:
            rc, err = run_main(capsys, "run", loop_ssp, "--out", folder)
        finally:
            orchestrator.simulation._simulate = original
        assert rc == 1 and "is not writable" in one_error_line(err)
        assert called == []  # refused before the run
        assert files(folder) == set()
    finally:
        undo()


def test_a_failed_run_leaves_no_earlier_results(loop_ssp, tmp_path):
    orchestrator.simulate(loop_ssp, stop=0.2, out=tmp_path)
    assert {"results.csv", "run.json"} <= files(tmp_path)
    with pytest.raises(OrchestratorError):
        orchestrator.simulate(loop_ssp, stop=0.2, set={"nope.x": 1}, out=tmp_path)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["error"] and "nope" in run["error"]["message"] and run["files"] == {}
    assert not (tmp_path / "results.csv").exists() and not (tmp_path / "results.parquet").exists()


def test_a_failed_write_leaves_no_half_file_and_no_earlier_results(loop_ssp, tmp_path,
                                                                   monkeypatch):
    """Issue 21 changed this one: the earlier run's results go when a run starts (none is
    left looking current), and a run whose Parquet file cannot be written keeps its
    results.csv, with run.json naming the failure."""
    import errno

    orchestrator.simulate(loop_ssp, stop=0.2, out=tmp_path)

    def broken(self, close):
        close()
        self.parquet_tmp.write_bytes(b"half a file")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    original = results.ResultStream.finish

    def finish(self):
        writer = self.parquet
        writer.close = lambda close=writer.close: broken(self, close)
        return original(self)

    monkeypatch.setattr(results.ResultStream, "finish", finish)
    with pytest.raises(OrchestratorError, match="results.parquet: no space left on device"):
        orchestrator.simulate(loop_ssp, stop=0.5, out=tmp_path)
    assert not (tmp_path / "results.parquet").exists()
    assert len(pd.read_csv(tmp_path / "results.csv")) == 51   # this run's, kept
    run = json.loads((tmp_path / "run.json").read_text())
    assert "no space left on device" in run["error"]["message"] and run["status"] == "failed"
    assert run["files"] == {"csv": "results.csv"}
    assert {p for p in files(tmp_path) if ".tmp-" in p} == set()


def test_claims_are_exclusive_across_processes_and_reentrant_within_one(tmp_path):
    with outdir.claim(tmp_path / "o", command="the holder"):
        with outdir.claim(tmp_path / "o"):  # the climb claims, then its runs claim again
            assert outdir.held(tmp_path / "o")
        probe = ("import fcntl, sys; f = open(sys.argv[1]); "
                 "fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)")
        taken = subprocess.run([sys.executable, "-c", probe, str(tmp_path / "o" / ".lock")],
                               capture_output=True, text=True)
        assert taken.returncode != 0 and "BlockingIOError" in taken.stderr
        holder = json.loads((tmp_path / "o" / ".lock").read_text())
        assert holder["pid"] == os.getpid() and holder["command"] == "the holder"
    assert not outdir.held(tmp_path / "o")
    with outdir.claim(tmp_path / "o"):  # released
        pass


def long_run(ssp, out: Path, cwd: Path) -> subprocess.Popen:
    """A run that lasts (1e6 steps of the loop), once it holds out/.lock."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(ssp), "--stop", "10000",
                          "--step", "0.01", "--record-every", "100", "--out", str(out)],
                         cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    lock = out / ".lock"
    for _ in range(600):  # the claim comes after the imports and the SSP's checks
        if lock.is_file() and lock.read_text().strip() or p.poll() is not None:
            break
        time.sleep(0.1)
    assert p.poll() is None, p.communicate()
    return p


def interrupt(p: subprocess.Popen, after: float = 1.0) -> tuple[int, str]:
    time.sleep(after)  # into the stepping
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    return p.returncode, err


def check_interrupted(rc: int, err: str, out: Path) -> None:
    assert rc == 130, err
    assert "Traceback" not in err and "fatal" not in err
    assert err.strip().startswith("interrupted: the results so far") and len(err.splitlines()) == 1
    run = json.loads((out / "run.json").read_text())
    assert run["error"]["type"] == "Interrupted"
    if run["end_time"] is not None:  # interrupted while stepping: the rows so far
        frame = pd.read_parquet(out / "results.parquet")
        assert frame["time"].iloc[-1] <= run["end_time"] + 1e-9


def test_a_busy_out_is_refused_naming_its_holder_and_sigint_ends_with_130(loop_ssp, tmp_path):
    out = tmp_path / "out"
    first = long_run(loop_ssp, out, tmp_path)
    try:
        second = cli("run", loop_ssp, "--stop", "0.1", "--out", out)
        assert second.returncode == 1
        line = one_error_line(second.stderr)
        assert f"is in use by pid {first.pid} on " in line and "orchestrator run" in line
    finally:
        rc, err = interrupt(first, after=0.5)
    check_interrupted(rc, err, out)
    # an interrupted run keeps the CSV it streamed beside the Parquet file
    assert files(tmp_path) == {"out", "out/.lock", "out/run.json", "out/results.parquet",
                               "out/results.csv"}


@pytest.mark.slow
def test_sigint_ends_with_130_every_time(loop_ssp, tmp_path):
    for k in range(5):
        out = tmp_path / f"out{k}"
        rc, err = interrupt(long_run(loop_ssp, out, tmp_path), after=0.5 + 0.3 * k)
        check_interrupted(rc, err, out)
        assert json.loads((out / "run.json").read_text())["end_time"] is not None


# --- FMU builds -----------------------------------------------------------------
def test_fmu_builds_into_one_folder_wait_for_each_other(tmp_path):
    holder = ("import sys, time; sys.path.insert(0, sys.argv[2]); "
              "from orchestrator.outdir import build_lock\n"
              "with build_lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", holder, str(tmp_path), str(ROOT)],
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        with open(tmp_path / outdir.BUILD_LOCK_NAME) as f:
            with pytest.raises(BlockingIOError):
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        p.kill()
        p.wait()
    with outdir.build_lock(tmp_path):  # free again once the holder is gone
        pass


def test_build_one_renames_a_whole_fmu_into_place(tmp_path):
    from studies import build as build_fmus

    fmu, problems = build_fmus.build_one("plant", build_fmus.sources(["plant"])["plant"], tmp_path)
    assert fmu == tmp_path / "plant.fmu" and problems == []
    assert files(tmp_path) == {"plant.fmu"}  # no temporary folder left


@pytest.mark.slow
def test_two_builds_at_once_both_succeed(tmp_path):
    command = [sys.executable, str(ROOT / "build_fmus.py"), "--out", str(tmp_path)]
    runs = [subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for p in runs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    from fmus.framework.build import validate
    for name in ("plant", "controller", "guidance"):
        assert validate(tmp_path / f"{name}.fmu") == []
    assert {p for p in files(tmp_path) if p.startswith(".build-")} == set()
