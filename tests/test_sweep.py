"""Robustness campaigns: sampling, the results table, resume, failures, dead workers."""
from __future__ import annotations

import io
import os
import signal
import time

import numpy as np
import pandas as pd
import pytest

from studies import sweep
from studies.campaign_table import CampaignTable, read_table
from studies.sweep import Campaign, draw_multipliers, run_campaign, settling_time, theta_inside

# Short climbs that do not choke (kappa = 0.005 1/s; the seed's 75 chokes at once).
SHORT = dict(guided=False, kappa=0.005, stop=1.0)


# --- sampling ------------------------------------------------------------------------
def test_sample_k_is_the_same_vehicle_whatever_the_campaign_size():
    first = [draw_multipliers(k, seed=7) for k in range(50)]
    again = [draw_multipliers(k, seed=7) for k in reversed(range(200))][::-1][:50]
    assert first == again
    assert draw_multipliers(3, seed=7) != draw_multipliers(4, seed=7)
    assert draw_multipliers(3, seed=7) != draw_multipliers(3, seed=8)
    assert set(first[0]) == set(sweep.SAMPLED_COEFFICIENTS)   # each coefficient on its own


GROUPS_ONLY = dict(groups=sweep.SAMPLED_GROUPS, coefficients=())   # the former default


def test_multipliers_are_uniform_within_the_level():
    """Group draws at 0.1 are all inside Theta: none redrawn, uniform on the cube
    (per-coefficient draws: tests/test_uncertainty.py)."""
    values = np.array([list(draw_multipliers(k, seed=1, level=0.1, **GROUPS_ONLY).values())
                       for k in range(4000)])
    assert values.min() >= 0.9 and values.max() <= 1.1
    # uniform on [0.9, 1.1]: mean 1, standard deviation 0.2 / sqrt(12) = 0.0577
    assert abs(values.mean() - 1.0) < 0.002
    assert values.std() == pytest.approx(0.2 / np.sqrt(12.0), rel=0.03)
    # independent groups: sample correlations near zero
    corr = np.corrcoef(values.T)
    assert np.max(np.abs(corr - np.eye(len(corr)))) < 0.06
    assert draw_multipliers(5, level=0.0, **GROUPS_ONLY) == {g: 1.0 for g in sweep.SAMPLED_GROUPS}
    with pytest.raises(ValueError, match="unknown coefficient group"):
        draw_multipliers(0, groups=("nosuch",))


def test_level_0_1_stays_inside_theta_and_larger_spreads_leave_it():
    corners = [{g: (0.9 if (i >> j) & 1 else 1.1) for j, g in enumerate(sweep.SAMPLED_GROUPS)}
               for i in range(2 ** len(sweep.SAMPLED_GROUPS))]
    assert all(theta_inside(m) for m in corners)
    assert not theta_inside({"thrust": 1.3})
    assert not theta_inside({"mass": 0.8, "thrust": 1.1})


def test_settling_time():
    t = np.arange(0.0, 10.0, 1.0)
    # band: 1% of 1500 ft/s = 15 ft/s; 10400 is the last point outside it
    V = np.array([9000, 9500, 10000, 10400, 10490, 10510, 10505, 10500, 10500, 10500.0])
    assert settling_time(t, V, 9000.0, 10500.0) == 4.0
    V2 = V.copy()
    V2[5] = 10530.0
    assert settling_time(t, V2, 9000.0, 10500.0) == 6.0
    V3 = V.copy()
    V3[-1] = 10400.0
    assert np.isnan(settling_time(t, V3, 9000.0, 10500.0))


# --- the table ------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_table_appends_rows_as_whole_parts_and_keeps_the_latest(fmt, tmp_path):
    table = CampaignTable(tmp_path, fmt)
    row = dict(sample=0, status="failed", error="boom", min_phi_margin=float("nan"),
               finished_at=1.0)
    table.append(row, pd.DataFrame({"time": [0.0, 0.5], "V": [9000.0, 9001.0],
                                    "phi_ratio": [0.1, 0.2]}))
    table.append(dict(row, sample=1, status="ok", error="", min_phi_margin=0.3, finished_at=2.0))
    table.append(dict(row, status="ok", error="", min_phi_margin=0.4, finished_at=3.0),
                 pd.DataFrame({"time": [0.0], "V": [9000.0], "phi_ratio": [0.15]}))
    # a half-written part (a crash during the write) is not part of the table
    (tmp_path / "samples" / f".tmp-part-x.{fmt}").write_text("garbage")
    frame = table.read()
    assert list(frame["sample"]) == [0, 1]
    assert list(frame["status"]) == ["ok", "ok"] and frame["min_phi_margin"].iloc[0] == 0.4
    assert table.finished() == {0, 1}
    traces = table.read_traces()
    assert list(traces["phi_ratio"]) == [0.15]          # the retried sample's trace only
    table.compact()
    assert len(table.samples.parts()) == 1
    assert read_table(tmp_path).equals(frame)
    assert list(table.read_traces()["phi_ratio"]) == [0.15]


# --- campaigns -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus(project_fmus):
    return {k: str(v) for k, v in project_fmus.items()}


def test_campaign_resumes_without_redoing_finished_samples(fmus, tmp_path):
    seen = []

    def interrupt_after_two(row):
        seen.append(row["sample"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    campaign = Campaign(**SHORT)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(tmp_path, 5, workers=2, campaign=campaign, fmus=fmus,
                     on_row=interrupt_after_two)
    first = read_table(tmp_path)
    assert sorted(first["sample"]) == sorted(seen)       # every finished sample kept
    rerun = []
    frame = run_campaign(tmp_path, 5, workers=2, campaign=campaign, fmus=fmus,
                         on_row=lambda row: rerun.append(row["sample"]))
    assert sorted(rerun) == sorted(set(range(5)) - set(seen))
    assert sorted(frame["sample"]) == list(range(5))
    assert (frame["status"] == "ok").all()
    kept = frame.set_index("sample").loc[first["sample"], "finished_at"].to_numpy()
    assert np.array_equal(kept, first["finished_at"].to_numpy())   # not redone
    # the row's numbers are the climb's: its multipliers, and a V that moved
    for _, row in frame.iterrows():
        m = draw_multipliers(int(row["sample"]), campaign.seed, campaign.level)
        assert all(row[f"k_{g}"] == v for g, v in m.items())
    assert (frame["final_V"] > 9000.0).all() and (frame["end_time"] == 1.0).all()
    assert (frame["min_phi_margin"] > 0.0).all() and not frame["choked"].any()
    # both bounds on the commanded Phi, beside the applied one's margin
    columns = list(frame.columns)
    assert columns.index("min_phi_cmd_above_phi0") == columns.index("min_phi_margin") + 1
    assert (frame["min_phi_cmd_above_phi0"] > 0.0).all() and (frame["min_phi_cmd_margin"] > 0.0).all()
    assert (frame["steps_phi_cmd_below_phi0"] == 0).all()
    assert (frame["steps_phi_cmd_above_phi_ch"] == 0).all()
    assert (tmp_path / "envelope.png").stat().st_size > 10_000
    # other settings in the same folder are refused
    with pytest.raises(sweep.CampaignMismatch):
        run_campaign(tmp_path, 5, campaign=Campaign(**dict(SHORT, seed=1)), fmus=fmus)


def test_a_campaign_is_one_schedule_recorded_in_every_row(fmus, tmp_path):
    """sweep --jacobi and --step: each row says which algorithm and step ran it,
    a folder refuses a resume in another schedule, and a campaign.json written
    before the setting existed is the Gauss-Seidel one it ran."""
    import json

    jacobi = Campaign(**dict(SHORT, algorithm="jacobi", step=0.01))
    frame = run_campaign(tmp_path / "j", 2, workers=1, campaign=jacobi, fmus=fmus, figure=False)
    assert (frame["status"] == "ok").all(), frame["error"].tolist()
    assert (frame["algorithm"] == "jacobi").all() and (frame["step"] == 0.01).all()
    assert (frame["steps"] == 100).all()            # 1 s at 0.01 s
    with pytest.raises(sweep.CampaignMismatch, match="algorithm"):
        run_campaign(tmp_path / "j", 2, campaign=Campaign(**dict(SHORT, step=0.01)), fmus=fmus)
    with pytest.raises(sweep.CampaignMismatch, match="step"):
        run_campaign(tmp_path / "j", 2, campaign=Campaign(**dict(SHORT, algorithm="jacobi")),
                     fmus=fmus)
    gs = Campaign(**SHORT)
    frame = run_campaign(tmp_path / "g", 1, workers=1, campaign=gs, fmus=fmus, figure=False)
    assert frame["algorithm"].tolist() == ["gauss-seidel"] and frame["step"].tolist() == [0.02]
    # the two schedules give different climbs of the same vehicle (not the same run twice)
    j = run_campaign(tmp_path / "j1", 1, workers=1,
                     campaign=Campaign(**dict(SHORT, algorithm="jacobi")), fmus=fmus, figure=False)
    assert frame["final_V"].iloc[0] != j["final_V"].iloc[0]
    old = json.loads((tmp_path / "g" / "campaign.json").read_text())
    del old["algorithm"]
    (tmp_path / "g" / "campaign.json").write_text(json.dumps(old))
    again = run_campaign(tmp_path / "g", 1, workers=1, campaign=gs, fmus=fmus, figure=False)
    assert len(again) == 1
    with pytest.raises(ValueError, match="algorithm"):
        run_campaign(tmp_path / "x", 1, campaign=Campaign(**dict(SHORT, algorithm="newton")),
                     fmus=fmus)


def test_failing_samples_are_recorded_and_the_campaign_goes_on(fmus, tmp_path):
    """level 0.6 draws multipliers outside the plant FMU's declared range
    [0.5, 1.5]: those samples fail in the FMU, with its message (groups, kept
    outside Theta: the draws as drawn)."""
    keep = dict(GROUPS_ONLY, outside_theta="keep")
    campaign = Campaign(**dict(SHORT, level=0.6, seed=3, **keep))
    n = 6
    expected = {k for k in range(n)
                if any(not 0.5 <= v <= 1.5 for v in draw_multipliers(k, 3, 0.6, **keep).values())}
    assert 0 < len(expected) < n
    frame = run_campaign(tmp_path, n, workers=2, campaign=campaign, fmus=fmus, figure=False)
    failed = frame[frame["status"] == "failed"]
    assert set(failed["sample"]) == expected
    assert failed["error"].str.contains("outside").all()
    assert (frame[frame["status"] == "ok"]["error"] == "").all()


def test_our_workers_event_loop_wakes_seldom_while_a_sample_holds_the_gil(monkeypatch):
    """cluster_config: a worker of our cluster runs without the statistical
    profiler (a wake every 10 ms) and with the event-loop tick and the memory
    monitor at 1 s; run_sample runs its climb at SAMPLE_SWITCH_INTERVAL and gives
    the interpreter's switch interval back after, also when the climb raises."""
    import sys

    import dask
    from distributed import Client, LocalCluster

    def callbacks(dask_worker):
        return {k: v.callback_time for k, v in dask_worker.periodic_callbacks.items()}

    with dask.config.set(sweep.cluster_config()):
        cluster = sweep.local_cluster(LocalCluster, 1)
    try:
        with Client(cluster) as client:
            (running,) = client.run(callbacks).values()
    finally:
        cluster.close()
    assert "profile" not in running
    assert running["tick"] == running["memory_monitor"] == 1000
    seen = []
    before = sys.getswitchinterval()

    def climb(task):
        seen.append(sys.getswitchinterval())
        if len(seen) == 2:
            raise RuntimeError("a climb that raises")
        return {}, None

    monkeypatch.setattr(sweep, "_run_sample", climb)
    sweep.run_sample(None)
    with pytest.raises(RuntimeError):
        sweep.run_sample(None)
    assert seen == pytest.approx([sweep.SAMPLE_SWITCH_INTERVAL] * 2, rel=1e-9)   # in microseconds
    assert sys.getswitchinterval() == before


def test_a_killed_worker_loses_no_finished_sample(fmus, tmp_path):
    import dask
    from distributed import Client, LocalCluster

    # started as the sweep starts its own (start_cluster): without the FMU bundles that
    # an earlier in-process run of this session put on sys.path, which a worker would
    # inherit and import a partial hypersonic from
    with dask.config.set(sweep.cluster_config()), sweep.without_bundles_on_path():
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    client = Client(cluster)
    pids = client.run(os.getpid)
    killed = {}

    def kill_a_busy_worker(row):
        if killed:
            return
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if busy:
                worker, keys = next(iter(busy.items()))
                killed["key"] = next(iter(keys))
                os.kill(pids[worker], signal.SIGKILL)
                return
            time.sleep(0.01)

    try:
        campaign = Campaign(**dict(SHORT, stop=4.0))
        frame = run_campaign(tmp_path, 4, scheduler=cluster.scheduler_address,
                             campaign=campaign, fmus=fmus, on_row=kill_a_busy_worker,
                             figure=False)
    finally:
        client.close()
        cluster.close()
    assert killed, "no worker was busy"
    assert sorted(frame["sample"]) == [0, 1, 2, 3]
    dead = frame[frame["status"] == "failed"]
    assert len(dead) >= 1
    assert dead["error"].str.contains("KilledWorker").all(), dead["error"].tolist()
    victim = int(killed["key"].split("-")[1])
    assert victim in set(dead["sample"])
    ok = frame[frame["status"] == "ok"]
    assert len(ok) >= 2 and (ok["end_time"] == 4.0).all()
    # the rerun with --retry-failed completes the killed sample(s)
    again = run_campaign(tmp_path, 4, workers=1, campaign=campaign, fmus=fmus,
                         retry_failed=True, figure=False)
    assert (again["status"] == "ok").all()


def test_guided_samples_run_the_adaptive_guidance_below_the_choke(fmus, tmp_path):
    frame = run_campaign(tmp_path, 2, workers=1, campaign=Campaign(guided=True, stop=3.0),
                         fmus=fmus, figure=False)
    assert (frame["status"] == "ok").all(), frame["error"].tolist()
    assert not frame["choked"].any()
    assert (frame["min_phi_margin"] > 0).all()
    assert (frame["final_V"] > 9000.0).all()  # the reference moved: the guidance let it


def test_ctrl_c_keeps_the_finished_samples_and_prints_one_line(tmp_path):
    """Ctrl-C in a terminal sends SIGINT to the whole process group, workers too:
    the command exits 130 with one line (the workers ignore SIGINT and are closed
    by the client), and a rerun finishes the campaign."""
    import subprocess
    import sys

    out = tmp_path / "campaign"
    command = [sys.executable, "-m", "orchestrator", "sweep", "--samples", "40",
               "--workers", "2", "--no-guidance", "--kappa", "0.005", "--stop", "20",
               "--out", str(out), "--quiet"]
    p = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    deadline = time.monotonic() + 120
    while not list((out / "samples").glob("part-*")) and time.monotonic() < deadline:
        time.sleep(0.05)   # a finished sample's part (written under .tmp-*, then renamed)
    os.killpg(p.pid, signal.SIGINT)
    text, _ = p.communicate(timeout=120)
    assert p.returncode == 130, text
    assert "interrupted: the finished samples are in" in text
    assert "Traceback" not in text and "WARNING" not in text, text
    kept = read_table(out)
    assert 0 < len(kept) < 40
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert sorted(read_table(out)["sample"]) == list(range(40))
    assert set(read_table(out)["engine"]) == {"diagram"}   # the command line's auto


# --- bounded submission (issue 21) ------------------------------------------------------
class FakeCompleted:
    """distributed.as_completed over futures that complete in submission order."""

    def __init__(self, futures):
        self.queue = list(futures)

    def add(self, future):
        self.queue.append(future)

    def __iter__(self):
        while self.queue:
            yield self.queue.pop(0)


def test_the_window_draws_a_sample_only_when_one_is_collected():
    import itertools

    submitted, outstanding, peak = [], set(), [0]

    def submit(k):
        submitted.append(k)
        outstanding.add(k)
        peak[0] = max(peak[0], len(outstanding))
        return k

    collected = []
    for future in sweep.windowed(itertools.count(), submit, 4, FakeCompleted):
        outstanding.discard(future)
        collected.append(future)
        if len(collected) == 1000:
            break
    assert collected == list(range(1000))     # an endless iterator: only what was asked
    assert peak[0] == 4 and len(submitted) == 1003
    assert list(sweep.windowed(iter([]), submit, 4, FakeCompleted)) == []


def test_a_billion_samples_run_in_the_memory_of_a_few(tmp_path):
    """The samples are neither listed nor submitted up front: with --samples 10**9 the
    client's peak memory (VmHWM, read while it runs) stays that of a short campaign,
    the first samples finish, and SIGINT keeps them (it took GBs in seconds before)."""
    import subprocess
    import sys

    out = tmp_path / "campaign"
    command = [sys.executable, "-m", "orchestrator", "sweep", "--samples", str(10 ** 9),
               "--workers", "1", "--no-guidance", "--kappa", "0.005", "--stop", "1",
               "--out", str(out), "--quiet"]
    p = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    peak_mib, deadline = 0, time.monotonic() + 120
    try:
        while time.monotonic() < deadline and p.poll() is None:
            with open(f"/proc/{p.pid}/status") as status:
                peak_mib = max([int(line.split()[1]) // 1024 for line in status
                                if line.startswith("VmHWM")] + [peak_mib])
            if peak_mib > 1024 or list((out / "samples").glob("part-*")):
                break
            time.sleep(0.05)
    finally:
        os.killpg(p.pid, signal.SIGINT)
        text, _ = p.communicate(timeout=120)
    assert peak_mib < 400, f"client peak {peak_mib} MiB"
    assert p.returncode == 130, text
    assert "interrupted: the finished samples are in" in text and "Traceback" not in text
    assert len(read_table(out)) >= 1


@pytest.fixture
def fake_server():
    """fake_server(reply): a TCP server on localhost that accepts, writes reply (None:
    nothing) and keeps the connection open; yields its tcp:// address."""
    import socket
    import threading

    servers = []

    def start(reply):
        listener = socket.socket()
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        held = []

        def serve():
            while True:
                try:
                    conn, _ = listener.accept()
                except OSError:
                    return
                held.append(conn)
                if reply is not None:
                    conn.sendall(reply)

        threading.Thread(target=serve, daemon=True).start()
        servers.append((listener, held))
        return f"tcp://127.0.0.1:{listener.getsockname()[1]}"

    yield start
    for listener, held in servers:
        listener.close()
        for conn in held:
            conn.close()


def closed_port() -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


@pytest.mark.parametrize("server, says", [
    ("closed", "no Dask scheduler at tcp://127.0.0.1:"),
    ("http", "is not a Dask scheduler: its first bytes b'HTTP/1.1' are no Dask handshake"),
    ("silent", "no answer within 5 s"),
])
def test_a_scheduler_that_is_not_one_fails_fast_with_one_line(tmp_path, fake_server, server,
                                                              says):
    """It took 32 s before (and a non-Dask server had distributed allocate the length
    its first bytes spell): now a few seconds, one line, a small peak, nothing written."""
    import subprocess
    import sys

    address = closed_port() if server == "closed" else fake_server(
        {"http": b"HTTP/1.1 400 Bad Request\r\n\r\n", "silent": None}[server])
    out = tmp_path / "campaign"
    measure = ("import resource, subprocess, sys, time; t = time.monotonic(); "
               "r = subprocess.run(sys.argv[1:], capture_output=True, text=True, timeout=120); "
               "sys.stderr.write(r.stderr); print(r.returncode, time.monotonic() - t, "
               "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    result = subprocess.run([sys.executable, "-c", measure, sys.executable, "-m", "orchestrator",
                             "sweep", "--samples", "1", "--scheduler", address,
                             "--out", str(out), "--quiet"], capture_output=True, text=True,
                            timeout=180)
    rc, seconds, peak_kib = result.stdout.split()
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert int(rc) == 1 and len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert says in lines[0] and "internal error" not in lines[0]
    assert float(seconds) < 15.0 and int(peak_kib) < 400 << 10
    assert not out.exists()


def test_a_server_closing_at_once_is_no_scheduler():
    import socket
    import threading

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()

    def close_each():
        conn, _ = listener.accept()
        conn.close()

    threading.Thread(target=close_each, daemon=True).start()
    try:
        with pytest.raises(sweep.SchedulerError, match="closed the connection without a "
                                                       "handshake"):
            sweep.check_scheduler(f"127.0.0.1:{listener.getsockname()[1]}")
    finally:
        listener.close()
    with pytest.raises(sweep.SchedulerError, match="is not an address"):
        sweep.check_scheduler("tcp://no port here")


def test_the_campaign_bar_is_the_orchestrator_bar():
    """One progress bar in the project: the campaign's line drawn by
    orchestrator.progress.Bar, on a terminal only."""
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    stream = Terminal()
    bar = sweep.CampaignProgress(4, 1, quiet=False, stream=stream)
    bar.update({"status": "ok"})
    bar.update({"status": "failed"})
    bar.close()
    last = stream.getvalue().rstrip("\n").split("\r")[-1]
    assert last.startswith("[" + "#" * 22 + "-" * 8 + "] 3/4 samples, 1 failed, ")
    quiet = Terminal()
    sweep.CampaignProgress(4, 0, quiet=True, stream=quiet).close()
    assert quiet.getvalue() == ""


def test_the_claims_need_a_climb_longer_than_their_tail():
    """--proposition measures the last 100 s: a shorter campaign is refused up front."""
    with pytest.raises(ValueError, match="the stop time 50 s must be longer"):
        sweep.check_campaign(Campaign(stop=50.0, proposition=True), 1, 1)
    sweep.check_campaign(Campaign(stop=50.0), 1, 1)


def test_the_rule_count_is_of_steps_not_of_the_start_row():
    """steps_v1_scaled_*: the communication steps where v1's rule let through less
    than all of v1; the first row (the outputs before any step) is not one."""
    frame = pd.DataFrame({"time": [0.0, 0.02, 0.04, 0.06], "plant.Phi": 0.3, "plant.Phi_ch": 0.6,
                          "plant.V": 9000.0, "plant.h": 85000.0, "controller.Phi_cmd": 0.3,
                          "controller.V_tilde": 0.0, "controller.h_tilde": 0.0,
                          "controller.v1_scale": [0.0, 1.0, 0.5, 1.0],
                          "guidance.v1_scale": [1.0, 0.25, 0.5, 1.0]})
    row = sweep.summarize(frame, Campaign())
    assert row["steps_v1_scaled_controller"] == 1 and row["steps_v1_scaled_guidance"] == 2


# --- the diagram engine ----------------------------------------------------------------
@pytest.mark.parametrize("algorithm, proposition, stop", [("gauss-seidel", True, sweep.STOP / 3),
                                                           ("jacobi", False, sweep.STOP / 8)])
def test_the_diagram_engine_gives_the_rows_of_the_fmus(fmus, algorithm, proposition, stop):
    """sweep --engine diagram steps the FMUs' component specs in one process on the
    campaign's schedule: a guided sample's row (its margins, rule counts, final
    state) equals the co-simulation's in every number, and so do the traces: under
    Gauss-Seidel with Proposition 4.1's columns (the diagram records every column),
    under Jacobi without them (it records only SUMMARY_COLUMNS)."""
    from dataclasses import replace

    c = Campaign(seed=20261215, stop=stop, algorithm=algorithm, proposition=proposition)
    m, draws = c.draw(3)
    rows = {}
    for engine in sweep.ENGINES:
        task = sweep.SampleTask(3, m, replace(c, engine=engine), fmus, draws)
        rows[engine] = sweep.run_sample(task)
    (fmu, fmu_trace), (diagram, diagram_trace) = rows["fmu"], rows["diagram"]
    assert fmu["status"] == diagram["status"] == "ok", (fmu["error"], diagram["error"])
    assert (fmu["engine"], diagram["engine"]) == ("fmu", "diagram")
    assert any(k.startswith("p41_") for k in fmu) == proposition
    assert fmu["steps"] == round(c.stop / 0.02)
    assert {k: (fmu[k], diagram[k]) for k in sweep.differing_keys(fmu, diagram)} == {}
    assert fmu_trace.equals(diagram_trace)


def test_a_campaign_resumes_on_the_other_engine_and_refuses_what_it_cannot_step(fmus,
                                                                             tmp_path):
    """The engine is in each row, not in the campaign's key (both give the same rows,
    the test above); the diagram steps Gauss-Seidel and Jacobi only."""
    first = run_campaign(tmp_path, 2, workers=1, campaign=Campaign(**SHORT), fmus=fmus,
                         figure=False)
    both = run_campaign(tmp_path, 4, workers=1, campaign=Campaign(**SHORT, engine="diagram"),
                        fmus=fmus, figure=False).set_index("sample")
    assert both.loc[[0, 1], "engine"].tolist() == ["fmu", "fmu"]
    assert both.loc[[2, 3], "engine"].tolist() == ["diagram", "diagram"]
    assert (both["status"] == "ok").all() and len(first) == 2
    with pytest.raises(ValueError, match="engine"):
        run_campaign(tmp_path / "x", 1, campaign=Campaign(**SHORT, engine="numba"), fmus=fmus)
    from orchestrator import algorithms

    class Toy:
        name = "toy-engine-test"
    algorithms.REGISTRY[Toy.name] = Toy()
    try:
        with pytest.raises(ValueError, match="diagram engine steps gauss-seidel or jacobi"):
            run_campaign(tmp_path / "y", 1, fmus=fmus,
                         campaign=Campaign(**SHORT, engine="diagram", algorithm=Toy.name))
    finally:
        del algorithms.REGISTRY[Toy.name]


def test_the_command_lines_engine_is_the_diagram_where_it_can_step_the_schedule():
    """--engine auto (the default): the diagram for Gauss-Seidel and Jacobi (the same
    rows, the test above), the FMUs for any other registered algorithm; a named
    engine is kept."""
    from orchestrator.cli import build_parser

    args = build_parser().parse_args(["sweep", "--samples", "1", "--out", "x"])
    assert args.engine == "auto" and args.algorithm == "gauss-seidel"
    assert sweep.engine_for(args.engine, args.algorithm) == "diagram"
    assert sweep.engine_for("auto", "jacobi") == "diagram"
    assert sweep.engine_for("auto", "toy-engine-test") == "fmu"
    assert sweep.engine_for("fmu", "jacobi") == "fmu"


def test_a_climb_that_goes_on_after_a_choke_has_the_masters_events(fmus, tmp_path):
    """--keep-going: the diagram notes plant.choked each time it becomes true and goes
    on (Diagram.run's watch, the master's watch(stop=False)); the seed's gain 75
    without guidance chokes at once, and both engines give the same events and row."""
    from dataclasses import replace

    c = Campaign(guided=False, stop=1.0, keep_going=True)
    m, draws = c.draw(0)
    task = sweep.SampleTask(0, m, c, fmus, draws)
    fmu, _, _ = sweep.run_climb(task, tmp_path)
    diagram, error, _ = sweep.run_climb_diagram(task, tmp_path)
    assert error is None
    events = diagram.attrs["events"]
    assert events and all(e["variable"] == "plant.choked" and not e["stopped"] for e in events)
    assert events == fmu.attrs["events"]
    assert diagram["time"].iloc[-1] == fmu["time"].iloc[-1] == 1.0   # it went on
    rows = [sweep.run_sample(replace(task, campaign=replace(c, engine=e)))[0]
            for e in sweep.ENGINES]
    assert rows[0]["choked"] and sweep.differing_keys(*rows) == []


def test_one_system_declares_the_components_in_one_order():
    """A map of FMUs in any order (a test's build is alphabetical) gives the SSP's
    components in COMPONENTS order: the Gauss-Seidel order's ties follow it, and the
    same vehicle otherwise climbs differently (0.12 ft/s at 133 s, found by the
    diagram engine's test)."""
    from studies.parameter_sets import one_system

    given = {"controller": "c", "guidance": "g", "hedging": "x", "plant": "p", "other": "o"}
    assert list(one_system(given)) == ["plant", "controller", "guidance", "other"]
