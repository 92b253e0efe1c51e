"""`python -m orchestrator sweep`: robustness campaigns over the uncertainty set Theta.

    python -m orchestrator sweep --samples 100 --workers 2 --out campaign/
    python -m orchestrator sweep --samples 1000 --scheduler tcp://host:8786 --out campaign/

Runs N climbs (co-simulations of plant + controller + guidance, as
`python -m orchestrator climb` runs them), each with the plant's true
coefficients scaled by multipliers drawn within Theta, on dask.distributed: a
LocalCluster of --workers processes (one thread each: pythonfmu FMUs hold the
interpreter lock, so threads would not run in parallel), or the existing Dask
cluster whose scheduler --scheduler names (its workers must see this folder's
FMUs and the campaign folder's paths, and have this package installed).

Sampling distribution (`draw_vehicle`, docs/campaigns.md): for sample k, one
independent multiplier per perturbed name, uniform in [1 - level, 1 + level],
from numpy's default generator seeded with (seed, k): sample k is the same
vehicle whatever N, the order of completion or the number of workers. By
default each of SAMPLED_COEFFICIENTS is perturbed on its own (the seed: "all
the coefficients of the control design model and all vehicle parameters are
subject to uncertainty"): every coefficient of the design model's theta_i
(lift, drag, moment, thrust; g is a known constant) and the vehicle's mass,
inertia and geometry (m, Iyy, S, cbar, zT) - 25 multipliers, k_<coefficient>
in the table. --groups perturbs coefficient groups of hypersonic.params.GROUPS
instead (SAMPLED_GROUPS with no names: the former default, k_<group>);
--coefficients and --groups together perturb both (the products). The bending
couplings (flex, not in theta: the unmodelled dynamics) stay nominal and the
deflection drag stays at its default, off, unless named.

Within Theta: the seed assumes theta in Theta. A true theta_j is a product of
up to four multipliers (theta3 = zT S / Iyy * CT_j), which at level 0.1 can
reach nominal (1 +- 0.48), outside the controller's boxes Theta_i (nominal
(1 +- 0.25)). A draw whose true theta (hypersonic.laws.design_model.theta_true) is
not inside the inner boxes (half-width 0.25 / sqrt(1 + eps) = 0.228: where the
projection is inactive) is redrawn from the same generator, so the vehicles
are uniform on the cube of multipliers cut down to Theta (about 70% of the
cube at level 0.1 with 25 coefficients; every group draw at 0.1 is inside);
the row records `draws` (1 = the first draw was kept) and `inside_theta`.
With outside_theta = "keep" (--outside-theta keep) the first draw is kept
whatever its theta, and inside_theta says where the seed's claim applies.

Each finished sample's summary is appended at once to the table in DIR
(studies/campaign_table.py: Parquet parts, CSV without pyarrow), by this
(client) process only. Columns: sample, status (ok / failed), error (text, ""
if none), the multipliers k_<group> then k_<coefficient>, inside_theta, draws,
min_phi_margin (smallest Phi_ch - Phi over the communication points),
min_phi_cmd_above_phi0 and min_phi_cmd_margin (the commanded Phi's distance
to Phi_0 and to Phi_ch), the steps at or past each bound, max_phi_ratio (largest
Phi / Phi_ch), choked, choke_time, settling_time (first time after which
|V - V_final| stays within SETTLING_BAND of the commanded change), final V, h,
V_tilde, h_tilde, V - V_final, end_time, steps, sim_wall_time_s (simulate()),
with --proposition p41_<claim> and p41_<claim>_holds (studies.claims),
wall_time_s and cpu_time_s (the whole sample on its worker: wall
clock and the worker process's CPU time), worker, finished_at.
A rerun with the same --out skips the samples already in the table (with
--retry-failed, it reruns those that failed); its settings must match the
folder's campaign.json (only --samples may change). A sample whose climb
raises, or whose worker dies (dask's KilledWorker: the scheduler is told to
allow no retry on another worker), is recorded with its error and the
campaign goes on. DIR/envelope.png: the envelope of V(t) and Phi/Phi_ch(t)
across the samples.

Python API: run_campaign(out, samples, workers=2, ...) -> DataFrame of the table.
"""
from __future__ import annotations

import contextlib
import itertools
import json
import logging
import math
import os
import socket
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from hypersonic import compiled
from hypersonic.params import COEFFICIENTS, DEG, GROUPS
from hypersonic.scenario import SEED

from .campaign_table import CampaignTable
from .parameter_sets import one_system
from orchestrator import algorithms
from orchestrator.errors import OrchestratorError
from orchestrator.outdir import claim
from orchestrator.progress import Bar

SAMPLED_GROUPS = ("mass", "inertia", "thrust", "lift", "drag", "moment")
# Every coefficient of the design model's theta_i but g, and the vehicle parameters.
SAMPLED_COEFFICIENTS = ("m", "Iyy", "S", "cbar", "zT") + tuple(
    k for k in COEFFICIENTS if k.startswith(("CL_", "CD_", "CM_", "CT_"))
    and k not in ("CD_de2", "CD_de", "CD_dc2", "CD_dc"))
OUTSIDE_THETA = ("redraw", "keep")
# what steps a sample's components (Campaign.engine)
ENGINES = ("fmu", "diagram")
# the schedules the diagram engine steps (hypersonic.components.loop.Diagram)
DIAGRAM_ALGORITHMS = ("gauss-seidel", "jacobi")
MAX_DRAWS = 1000             # redraws before a sample is refused (a level too wide for Theta)
DEFAULT_LEVEL = 0.1          # chosen: the spread the controller's sets Theta_i contain
SETTLING_BAND = 0.01         # chosen: 1% of |V_final - V0| (15 ft/s on the seed's climb)
TRACE_EVERY = 0.5            # s, chosen: trace points for the envelope (800 per 400 s climb)
STOP = max(SEED.stop_guided, SEED.stop_unguided)   # each climb: as long as the seed's longer run


# --- sampling ---------------------------------------------------------------------
def check_names(groups=(), coefficients=()) -> None:
    """ValueError (one line) for an unknown group or coefficient, a repeated one, or none."""
    unknown = set(groups) - set(GROUPS)
    if unknown:
        raise ValueError(f"unknown coefficient group(s) {sorted(unknown)}; known: {sorted(GROUPS)}")
    unknown = set(coefficients) - set(COEFFICIENTS)
    if unknown:
        raise ValueError(f"unknown coefficient(s) {sorted(unknown)}; known: {list(COEFFICIENTS)}")
    names = list(groups) + list(coefficients)
    if len(set(names)) != len(names):
        raise ValueError(f"a group or coefficient is named twice: {names}")
    if not names:
        raise ValueError("nothing to perturb: name at least one group or coefficient")


def draw_vehicle(sample: int, seed: int = 0, level: float = DEFAULT_LEVEL, groups=(),
                 coefficients=SAMPLED_COEFFICIENTS,
                 outside_theta: str = "redraw") -> tuple[dict[str, float], int]:
    """({name: multiplier}, draws) of sample k: independent uniform in
    [1 - level, 1 + level], groups first, then coefficients, in the order given.

    Drawn from numpy.random.default_rng((seed, sample)): the same (seed,
    sample, level, names, outside_theta) always give the same vehicle. With
    outside_theta "redraw", a draw whose true theta leaves the inner boxes of
    Theta_i (theta_inside) is replaced by the generator's next one; `draws`
    counts the draws made (ValueError after MAX_DRAWS)."""
    import numpy as np

    if not 0.0 <= level < 1.0:
        raise ValueError(f"level {level} must be in [0, 1)")
    check_names(groups, coefficients)
    if outside_theta not in OUTSIDE_THETA:
        raise ValueError(f"outside_theta {outside_theta!r} must be one of {OUTSIDE_THETA}")
    if sample < 0:
        raise ValueError(f"sample index {sample} must be >= 0")
    names = tuple(groups) + tuple(coefficients)
    rng = np.random.default_rng((int(seed), int(sample)))
    for draws in range(1, MAX_DRAWS + 1):
        values = rng.uniform(1.0 - level, 1.0 + level, size=len(names))
        multipliers = {g: float(v) for g, v in zip(names, values)}
        if outside_theta == "keep" or theta_inside(multipliers):
            return multipliers, draws
    raise ValueError(f"level {level:g}: no draw of sample {sample} in {MAX_DRAWS} has its "
                     "theta inside Theta_i; use a smaller level or --outside-theta keep")


def draw_multipliers(sample: int, seed: int = 0, level: float = DEFAULT_LEVEL, groups=(),
                     coefficients=SAMPLED_COEFFICIENTS,
                     outside_theta: str = "redraw") -> dict[str, float]:
    """{name: multiplier} of sample k (draw_vehicle without the count)."""
    return draw_vehicle(sample, seed, level, groups, coefficients, outside_theta)[0]


def theta_inside(multipliers: dict[str, float], widths=None, eps=None) -> bool:
    """The true theta of these multipliers inside the inner boxes of Theta_i
    (where the projection is inactive, the seed's assumption)."""
    from hypersonic.laws import controller as law
    from hypersonic.laws.design_model import theta_true
    from hypersonic.params import perturbed

    widths = widths or (law.DEFAULT_WIDTH,) * 3
    eps = law.DEFAULT_EPS if eps is None else eps
    for true, nominal, width in zip(theta_true(perturbed(multipliers)), law.NOMINAL, widths):
        # the inner box: half-widths r / sqrt(1 + eps) (hypersonic.laws.controller)
        lo, hi = law.box_bounds(law.box_around(nominal, width / math.sqrt(1.0 + eps), eps))
        if not all(a <= t <= b for t, a, b in zip(true, lo, hi)):
            return False
    return True


# --- one sample (runs on a worker) ---------------------------------------------------
@dataclass(frozen=True)
class Campaign:
    """Settings shared by every sample of a campaign (stored in DIR/campaign.json)."""
    seed: int = 0
    level: float = DEFAULT_LEVEL
    groups: tuple[str, ...] = ()
    coefficients: tuple[str, ...] = SAMPLED_COEFFICIENTS
    outside_theta: str = "redraw"
    guided: bool = True
    kappa: float = SEED.kappa_star     # the seed's climb (hypersonic.scenario)
    v_initial: float = SEED.V0
    v_final: float = SEED.V_inf
    qbar: float = SEED.qbar
    alpha_deg: float = SEED.alpha_deg
    stop: float = STOP
    step: float | None = None
    keep_going: bool = False
    extra: dict = field(default_factory=dict)
    # the master algorithm, a name of orchestrator.algorithms.REGISTRY ("gauss-seidel" in
    # the climb's plant-first order, or "jacobi", how ecos and libcosim step): a campaign
    # is one schedule, recorded in every row
    algorithm: str = "gauss-seidel"
    # also measure Proposition 4.1's claims (studies.claims.measure) on each sample
    # that ran to its stop: columns p41_<claim> (the value) and p41_<claim>_holds
    proposition: bool = False
    # what steps the components (ENGINES): "fmu", the co-simulation of the built FMUs
    # by orchestrator.simulate, or "diagram", the same component specs stepped in one
    # process on the same schedule (hypersonic.components.loop.Diagram: bit for bit the
    # co-simulation, tests/test_loop.py and tests/test_sweep_engine.py). Recorded in
    # every row, not in the campaign's key: both give the same rows, so a campaign may
    # be resumed on the other
    engine: str = "fmu"

    def key(self) -> dict:
        d = asdict(self)
        del d["engine"]
        d["groups"] = list(self.groups)
        d["coefficients"] = list(self.coefficients)
        return d

    @property
    def names(self) -> tuple[str, ...]:
        """The perturbed names, groups first: the table's k_<name> columns."""
        return tuple(self.groups) + tuple(self.coefficients)

    def draw(self, sample: int) -> tuple[dict[str, float], int]:
        return draw_vehicle(sample, self.seed, self.level, self.groups, self.coefficients,
                            self.outside_theta)



@dataclass(frozen=True)
class SampleTask:
    sample: int
    multipliers: dict
    campaign: Campaign
    fmus: dict
    draws: int = 1


# The interpreter's switch interval while a sample runs (chosen; Python's default is
# 5 ms): how long another thread of the worker (its event loop) waits before the
# sample's thread hands it the GIL. At 50 ms the wakes that cluster_config leaves
# cost a third of the context switches they cost at 5 ms; the worker's heartbeats
# (every second) still go out in time.
SAMPLE_SWITCH_INTERVAL = 0.05


@contextlib.contextmanager
def switch_interval(seconds: float):
    """sys.setswitchinterval(seconds) for the block (the process's, restored after)."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(seconds)
    try:
        yield
    finally:
        sys.setswitchinterval(before)


def run_sample(task: SampleTask) -> tuple[dict, object]:
    """Run one climb; return (row, trace). Never raises for a failing climb:
    the error text goes into the row."""
    with switch_interval(SAMPLE_SWITCH_INTERVAL):
        return _run_sample(task)


def _run_sample(task: SampleTask) -> tuple[dict, object]:
    compiled.now()   # a worker runs sample after sample: the compiled kernels pay at once
    wall, cpu = time.perf_counter(), time.process_time()
    c = task.campaign
    row = {"sample": task.sample, "status": "ok", "error": ""}
    row.update({f"k_{g}": task.multipliers.get(g, float("nan")) for g in c.names})
    row["inside_theta"] = theta_inside(task.multipliers)
    row["draws"] = task.draws
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["algorithm"] = c.algorithm
    row["step"] = c.step or SEED.step
    row["engine"] = c.engine
    frame, error = None, None
    values = None
    try:
        with without_bundles_on_path():   # a worker started by someone else (--scheduler)
            from . import climb  # noqa: F401 (imports fmus.build from the project, not an FMU)
            if c.proposition:
                from . import claims  # noqa: F401 (the core's laws, not an FMU's subset)
        with tempfile.TemporaryDirectory(prefix=f"sweep-{task.sample}-") as out:
            run = run_climb if c.engine == "fmu" else run_climb_diagram
            frame, error, values = run(task, Path(out))
    except Exception as e:  # the campaign records the failure and goes on
        error = f"{type(e).__name__}: {e}"
    if error:
        row["status"], row["error"] = "failed", error
    row.update(summarize(frame, c))
    if c.proposition and not error and row["end_time"] >= c.stop - 1e-9:
        try:
            row.update(proposition_columns(frame, values, task.multipliers))
        except Exception as e:  # recorded like a climb's failure, never raised
            row["status"] = "failed"
            row["error"] = f"Proposition 4.1's measurement: {type(e).__name__}: {e}"
    row["wall_time_s"] = time.perf_counter() - wall
    row["cpu_time_s"] = time.process_time() - cpu
    row["finished_at"] = time.time()
    return row, trace_of(frame)


def proposition_columns(frame, values: dict, multipliers: dict) -> dict:
    """Proposition 4.1's claims on one sample's record: p41_<key> (the claim's
    value, studies.claims) and p41_<key>_holds."""
    # here, not at the top: a worker imports this module before without_bundles_on_path
    # can act, and an FMU bundle on sys.path holds only part of hypersonic (run_sample
    # imports claims under that guard first)
    from .claims import measure

    out = {}
    for r in measure(frame, values, multipliers):
        out[f"p41_{r.key}"] = float(r.value)
        out[f"p41_{r.key}_holds"] = bool(r.passed)
    return out


def sample_values(c: Campaign, multipliers: dict[str, float] | None) -> dict[str, object]:
    """The SSP parameter set of one sample's climb: the campaign's set-points (the
    seed's guided climb with kappa_star = c.kappa, or the fixed-gain one) for
    the vehicle of these multipliers (refused set-points raise ClimbError)."""
    from . import climb

    alpha = c.alpha_deg * DEG
    climb.check_setpoints(c.v_initial, c.v_final, c.qbar, alpha)
    if not c.guided:
        return climb.parameters(c.kappa, c.v_initial, c.v_final, c.qbar, alpha, SEED.saturate,
                                multipliers, c.extra)
    values = climb.guided_parameters(c.v_initial, c.v_final, c.qbar, alpha, SEED.saturate,
                                     multipliers, kappa_star=c.kappa, extra=c.extra)
    climb.check_guided_setpoints(values)
    return values


def run_climb(task: SampleTask, out: Path):
    """The co-simulation of one sample: (results frame or None, error text or None,
    the run's SSP parameter values)."""
    from . import climb
    from orchestrator.simulation import simulate
    from orchestrator.system_file import write_system

    c = task.campaign
    step = c.step or climb.STEP
    values = sample_values(c, task.multipliers)
    fmus = {n: Path(p) for n, p in one_system(task.fmus).items()}
    ssp = write_system(out, fmus, values, (0.0, c.stop, step))
    # what the row needs, as run_climb_diagram records: the master then reads only
    # these and the connections' sources (every column for Proposition 4.1's claims)
    record = None if c.proposition else sorted(SUMMARY_COLUMNS)
    try:
        frame = simulate(ssp, stop=c.stop, step=step, stop_when="plant.choked",
                         keep_going=c.keep_going, quiet=True,
                         algorithm=c.algorithm, record=record)
    except OrchestratorError as e:
        if e.results is None or e.results.empty:
            return None, str(e), values
        return e.results, str(e), values
    return frame, None, values


def run_climb_diagram(task: SampleTask, out: Path):
    """run_climb on the diagram engine: the FMUs' component specs with the same
    parameter set, stepped in one process on the campaign's schedule and
    recording what the master records (every output and connected input). A
    refused step ends the climb without its partial record (out is unused)."""
    from hypersonic.closed_loop import SPECS, component_parameters
    from hypersonic.components.loop import Diagram

    c = task.campaign
    values = sample_values(c, task.multipliers)
    diagram = Diagram.create(SPECS, component_parameters(values), c.algorithm == "jacobi")
    step = c.step or SEED.step
    # what the row needs: every column for Proposition 4.1's claims, else the summary's
    # (recording all of the ~230 columns is about a sixth of a step)
    record = None if c.proposition else [n for n in diagram.columns() if n in SUMMARY_COLUMNS]
    choked = ("plant.choked",)   # the master's stop_when, or its keep_going watch
    try:
        frame = diagram.frame(c.stop, step, record, stop_when=() if c.keep_going else choked,
                              watch=choked if c.keep_going else ())
    except Exception as e:  # the row records it, as run_climb records a master's error
        return None, f"{type(e).__name__}: {e}", values
    return frame, None, values


# the columns summarize and trace_of read
SUMMARY_COLUMNS = frozenset((
    "plant.Phi", "plant.Phi_ch", "plant.V", "plant.h", "controller.Phi_cmd",
    "controller.V_tilde", "controller.h_tilde", "guidance.v1_scale", "controller.v1_scale"))
# a row's columns that time the run rather than describe the climb: the two engines'
# rows agree in every other one (differing_keys)
TIMING_KEYS = frozenset(("engine", "worker", "wall_time_s", "cpu_time_s", "finished_at",
                         "sim_wall_time_s"))


def differing_keys(a: dict, b: dict) -> list[str]:
    """The keys of row a whose values differ in row b (NaN equals NaN), timings aside."""
    def equal(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and x != x and y != y)
    return [k for k in a if k not in TIMING_KEYS and not equal(a[k], b[k])]


def summarize(frame, c: Campaign) -> dict:
    """The row's numbers from a climb's results (NaN where there are none)."""
    import numpy as np

    nan = float("nan")
    out = {"min_phi_margin": nan, "min_phi_cmd_above_phi0": nan, "min_phi_cmd_margin": nan,
           "steps_phi_cmd_below_phi0": 0, "steps_phi_cmd_above_phi_ch": 0,
           "steps_v1_scaled_guidance": 0, "steps_v1_scaled_controller": 0,
           "max_phi_ratio": nan, "choked": False, "choke_time": nan,
           "settling_time": nan, "final_V": nan, "final_h": nan, "final_V_tilde": nan,
           "final_h_tilde": nan, "final_V_error": nan, "end_time": nan, "steps": 0,
           "sim_wall_time_s": nan}
    if frame is None or frame.empty:
        return out
    t = frame["time"].to_numpy()
    phi = frame["plant.Phi"].to_numpy()
    ch = frame["plant.Phi_ch"].to_numpy()
    V = frame["plant.V"].to_numpy()
    out["min_phi_margin"] = float(np.min(ch - phi))
    # both bounds of Prop. 4.1 on the controller's command (law 3, before saturation)
    from hypersonic.params import PHI_0
    cmd = frame["controller.Phi_cmd"].to_numpy()
    out["min_phi_cmd_above_phi0"] = float(np.min(cmd - PHI_0))
    out["min_phi_cmd_margin"] = float(np.min(ch - cmd))
    out["steps_phi_cmd_below_phi0"] = int(np.count_nonzero(cmd <= PHI_0))
    out["steps_phi_cmd_above_phi_ch"] = int(np.count_nonzero(cmd >= ch))
    out["max_phi_ratio"] = float(np.max(phi / ch))
    # how often v1's sampled-data step rule acts (docs/guidance.md, section 6b-2): the
    # rows after the first, which holds the outputs before any step was taken
    for side in ("guidance", "controller"):
        column = f"{side}.v1_scale"
        if column in frame:
            scale = frame[column].to_numpy()[1:]
            out[f"steps_v1_scaled_{side}"] = int(np.count_nonzero(scale < 1.0))
    for event in frame.attrs.get("events", []):
        if event["variable"] == "plant.choked":
            out["choked"], out["choke_time"] = True, float(event["time"])
            break
    out["settling_time"] = settling_time(t, V, c.v_initial, c.v_final)
    last = frame.iloc[-1]
    out.update(final_V=float(last["plant.V"]), final_h=float(last["plant.h"]),
               final_V_tilde=float(last["controller.V_tilde"]),
               final_h_tilde=float(last["controller.h_tilde"]),
               final_V_error=float(last["plant.V"] - c.v_final), end_time=float(t[-1]))
    run = frame.attrs.get("run", {})
    out["steps"] = int(run.get("steps") or len(frame) - 1)
    out["sim_wall_time_s"] = float(run.get("wall_time_s", nan))
    return out


def settling_time(t, V, v_initial: float, v_final: float, band: float = SETTLING_BAND) -> float:
    """First time after which |V - v_final| <= band |v_final - v_initial| for good;
    NaN when the last point is outside the band."""
    import numpy as np

    tol = band * abs(v_final - v_initial)
    outside = np.flatnonzero(np.abs(np.asarray(V) - v_final) > tol)
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("nan")
    return float(t[outside[-1] + 1])


def trace_of(frame, every: float = TRACE_EVERY):
    """V and Phi/Phi_ch at multiples of `every` (and the last point), or None."""
    import numpy as np
    import pandas as pd

    if frame is None or frame.empty:
        return None
    t = frame["time"].to_numpy()
    grid = np.round(t / every)
    keep = np.flatnonzero(np.abs(t - grid * every) < 1e-9)
    keep = np.union1d(keep, [len(t) - 1])
    sub = frame.iloc[keep]
    return pd.DataFrame({"time": sub["time"].to_numpy(), "V": sub["plant.V"].to_numpy(),
                         "phi_ratio": (sub["plant.Phi"] / sub["plant.Phi_ch"]).to_numpy()})


def failure_row(task: SampleTask, error: str) -> dict:
    """The row of a sample whose worker never returned (e.g. it died)."""
    row = {"sample": task.sample, "status": "failed", "error": error}
    row.update({f"k_{g}": task.multipliers.get(g, float("nan")) for g in task.campaign.names})
    row["inside_theta"] = theta_inside(task.multipliers)
    row["draws"] = task.draws
    row["worker"] = ""
    row.update(summarize(None, task.campaign))
    row["wall_time_s"] = row["cpu_time_s"] = float("nan")
    row["finished_at"] = time.time()
    return row


# --- the campaign (client side) --------------------------------------------------------
class CampaignMismatch(OrchestratorError):
    """The folder holds a campaign with other settings."""


def check_campaign_file(out: Path, campaign: Campaign) -> None:
    path = out / "campaign.json"
    key = campaign.key()
    if path.is_file():
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise CampaignMismatch(f"{path} cannot be read ({e}); use another --out") from None
        if not isinstance(stored, dict):
            raise CampaignMismatch(f"{path} is not a campaign's settings; use another --out")
        # a folder written before a setting existed ran with its default
        stored = {**json.loads(json.dumps(Campaign().key())), **stored}
        if stored != json.loads(json.dumps(key)):
            diff = {k: (stored.get(k), v) for k, v in json.loads(json.dumps(key)).items()
                    if stored.get(k) != v}
            raise CampaignMismatch(f"{out} holds a campaign with other settings "
                                   f"(stored, given): {diff}; use another --out")
        return
    out.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(".campaign.json.tmp")
    tmp.write_text(json.dumps(key, indent=2) + "\n")
    os.replace(tmp, path)


def cluster_config():
    """Settings of our LocalCluster: no retry of a task whose worker died (it is
    recorded as failed instead), one task per worker thread at a time (so that a
    dying worker takes only its running sample with it), and a worker's event
    loop that wakes seldom.

    A sample runs in a worker's task thread and holds the GIL; each time the
    worker's event loop wakes, the GIL changes hands, and the sample runs slower
    for it (docs/performance.md, "Issue 24, step 5"). Most wakes are three
    periodic callbacks: the statistical profiler every 10 ms (whose records only
    a dashboard shows, and ours has none), the event-loop tick every 20 ms and
    the memory monitor every 100 ms. Here the profiler is off and the other two
    run every second (chosen: the heartbeat's period; SAMPLE_SWITCH_INTERVAL does the
    rest, run_sample)."""
    return {"distributed.scheduler.allowed-failures": 0,
            "distributed.scheduler.worker-saturation": 1.0,
            "distributed.worker.profile.enabled": False,
            "distributed.admin.tick.interval": "1s",
            "distributed.worker.memory.monitor-interval": "1s"}


def quiet_logger(name: str, level: int) -> None:
    """On a worker of our cluster (client.run): raise a logger's level. Tasks that
    an interrupted campaign cancels, and the errors of the cluster's closing
    (heartbeats to a scheduler already gone), are expected."""
    logging.getLogger(name).setLevel(level)


def local_cluster(factory, workers: int):
    """A LocalCluster of `workers` single-thread processes that ignore SIGINT.

    Ctrl-C in a terminal reaches the whole process group: the campaign's client
    (this process) handles it (the finished samples are kept, the cluster is
    closed), and the workers, started with SIGINT ignored (an ignored signal
    stays ignored in a child), do not die printing tracebacks of their own."""
    import signal
    import threading

    main = threading.current_thread() is threading.main_thread()  # signals: main thread only
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        with without_bundles_on_path():
            return factory(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def without_bundles_on_path():
    """sys.path without the FMU bundles, while the workers start (or a worker
    imports the campaign's code: run_sample).

    A worker process starts with this process's sys.path. An FMU instantiated in
    this process (a nominal run, a test) has put its resources folder there,
    with its bundled copies of our packages, which hold only the modules that
    FMU imports (hypersonic._bundles.MARKER marks them): a worker would import
    `fmus` from there and miss `fmus.build`. The bundles serve FMUs, not the
    campaign's own code, so the workers start without them."""
    from hypersonic._bundles import MARKER

    saved = list(sys.path)
    sys.path[:] = [e for e in saved
                   if not any((Path(e or ".") / package / MARKER).is_file()
                              for package in ("hypersonic", "fmus"))]
    try:
        yield
    finally:
        sys.path[:] = saved


def run_campaign(out, samples: int, workers: int = 2, scheduler: str | None = None,
                 campaign: Campaign | None = None, *, retry_failed: bool = False,
                 fmus: dict | None = None, build_dir: Path | None = None,
                 quiet: bool = True, figure: bool = True, on_row=None):
    """Run the samples 0..samples-1 not yet in out's table; return the table.

    on_row(row): called in this process after each row is written. The folder is
    claimed (outdir.claim: writable, locked) for the campaign."""
    campaign = campaign or Campaign()
    out = Path(out)
    check_campaign(campaign, samples, workers)
    campaign.draw(0)  # checks
    if scheduler:
        check_scheduler(scheduler)
    with claim(out):  # one campaign at a time writes a folder's table
        return _run_campaign(out, samples, workers, scheduler, campaign, retry_failed, fmus,
                             build_dir, quiet, figure, on_row)


def _run_campaign(out, samples, workers, scheduler, campaign, retry_failed, fmus, build_dir,
                  quiet, figure, on_row):
    import dask
    from distributed import Client, LocalCluster, as_completed

    from . import climb

    check_campaign_file(out, campaign)
    table = CampaignTable(out)
    table.compact()
    done = table.finished(include_failed=not retry_failed)
    already = sum(1 for k in done if 0 <= k < samples)
    todo = (k for k in range(samples) if k not in done)  # drawn as the window asks
    fmus = {n: str(p) for n, p in (fmus or climb.ensure_fmus(build_dir or climb.BUILD_DIR)).items()}
    progress = CampaignProgress(samples, already, quiet)
    cluster = client = None
    interrupted = True
    try:
        if already < samples:
            with dask.config.set(cluster_config()):
                if scheduler:
                    client = connect(Client, scheduler)
                else:
                    cluster = local_cluster(LocalCluster, workers)
                    client = Client(cluster)
                    client.run(quiet_logger, "distributed.worker.state_machine", logging.ERROR)
                tasks = {}

                def submit(k):
                    multipliers, draws = campaign.draw(k)
                    task = SampleTask(k, multipliers, campaign, fmus, draws)
                    future = client.submit(run_sample, task, key=f"sample-{k}-{time.time_ns()}",
                                           pure=False, retries=0)
                    tasks[future.key] = task
                    return future

                window = submission_window(client, workers)
                for future in windowed(todo, submit, window, as_completed):
                    task = tasks.pop(future.key)
                    if future.status == "finished":
                        row, trace = future.result()
                    else:
                        row, trace = failure_row(task, describe_failure(future)), None
                    table.append(row, trace)
                    progress.update(row)
                    if on_row is not None:
                        on_row(row)
                    future.release()
        interrupted = False
    finally:
        progress.close()
        if interrupted:  # the cluster's shutdown of cancelled tasks is expected: no tracebacks
            quiet_logger("distributed", logging.CRITICAL)
            if cluster is not None and client is not None:
                try:  # our workers too (a heartbeat may meet the closing scheduler)
                    client.run(quiet_logger, "distributed", logging.CRITICAL)
                except Exception:  # noqa: BLE001 - best effort while shutting down
                    pass
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        table.compact()
    frame = table.read()
    if figure and not frame.empty:
        envelope_figure(table, out / "envelope.png", campaign)
    return frame


class SchedulerError(ValueError):
    """--scheduler names no Dask scheduler that answers."""


# How long a scheduler may take to accept a connection and to answer it (chosen):
# one on the same network answers in milliseconds.
SCHEDULER_TIMEOUT = 5.0
# The largest first message a Dask scheduler sends (its handshake is a few hundred
# bytes; chosen with a wide margin): the first 8 bytes are its length, and
# another server's first bytes read as one are absurd ("HTTP/1.1" is 3.5e18).
MAX_HANDSHAKE = 1 << 20


def check_scheduler(address: str) -> None:
    """Refuse in SCHEDULER_TIMEOUT an address where no Dask scheduler answers: nothing
    listening, a host that does not answer, or another server (which distributed
    would wait on for its own timeout, or read a length from and try to allocate
    it). A Dask scheduler writes its handshake as soon as it accepts: an 8-byte
    length, then the message. Only tcp:// (the default) is probed; another scheme
    is left to the client's own timeout."""
    import struct
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme != "tcp":
            return
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as e:
        raise SchedulerError(f"--scheduler {address!r} is not an address of a Dask "
                             f"scheduler (tcp://HOST:PORT): {e}") from None
    try:
        with socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT) as sock:
            head = b""
            while len(head) < 8:
                block = sock.recv(8 - len(head))
                if not block:
                    break
                head += block
    except socket.timeout:
        raise SchedulerError(f"no Dask scheduler answers at {address}: no answer within "
                             f"{SCHEDULER_TIMEOUT:g} s") from None
    except OSError as e:
        raise SchedulerError(f"no Dask scheduler at {address}: {e.strerror or e}") from None
    if len(head) < 8:
        raise SchedulerError(f"{address} is not a Dask scheduler: it closed the connection "
                             "without a handshake")
    (length,) = struct.unpack("Q", head)  # as distributed.comm.tcp reads it
    if not 0 < length <= MAX_HANDSHAKE:
        raise SchedulerError(f"{address} is not a Dask scheduler: its first bytes "
                             f"{head!r} are no Dask handshake")


def connect(Client, address: str):
    """A client of the scheduler at address; SchedulerError if it cannot connect in
    SCHEDULER_TIMEOUT (it answered check_scheduler a moment before)."""
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError) as e:
        raise SchedulerError(f"cannot connect to the Dask scheduler at {address}: "
                             f"{' '.join(str(e).split()) or type(e).__name__}") from None


# Samples submitted and not yet collected, per worker thread (chosen): one running
# and one queued behind it, so that no worker waits for the client between two
# samples, and the samples beyond the window are neither drawn nor submitted:
# the client's memory does not depend on --samples.
WINDOW_PER_THREAD = 2


def submission_window(client, workers: int) -> int:
    """How many samples may be submitted and not collected at once: WINDOW_PER_THREAD
    per worker thread of the cluster (as the scheduler counts them at the start;
    `workers` if it cannot say)."""
    try:
        threads = sum(client.nthreads().values())
    except Exception:  # noqa: BLE001 - a scheduler that cannot say: our own count
        threads = 0
    return WINDOW_PER_THREAD * max(threads, workers, 1)


def windowed(items, submit, window: int, as_completed):
    """Yield the futures of submit(item) for every item as they complete, with at most
    `window` submitted and not yet handled: an item is taken from `items` (an
    iterator, possibly endless) only once the caller has handled a future."""
    items = iter(items)
    first = [submit(item) for item in itertools.islice(items, window)]
    if not first:
        return
    pending = as_completed(first)
    for future in pending:
        yield future
        for item in itertools.islice(items, 1):
            pending.add(submit(item))


def describe_failure(future) -> str:
    try:
        error = future.exception()
    except Exception as e:  # cancelled, or lost with the scheduler
        return f"{type(e).__name__}: {e}"
    name = type(error).__name__
    if name == "KilledWorker":
        return f"KilledWorker: the worker running this sample died ({error})"
    return f"{name}: {error}"


class CampaignProgress:
    """The campaign's bar (orchestrator.progress.Bar, a terminal only): done/N,
    failures, rate, ETA."""

    def __init__(self, total: int, done: int, quiet: bool, stream=None, width: int = 30):
        self.bar = Bar(quiet, stream, width)
        self.total, self.done, self.failed = total, done, 0
        self.started = time.perf_counter()
        self.new = 0
        self.draw()

    def update(self, row: dict) -> None:
        self.done += 1
        self.new += 1
        self.failed += row["status"] != "ok"
        self.draw()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.started
        rate = self.new / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        return (f"{self.done}/{self.total} samples, {self.failed} failed, "
                f"{rate * 60:.1f}/min, {elapsed:.0f} s, ~{left:.0f} s left")

    def draw(self) -> None:
        self.bar.draw(self.done / self.total if self.total else 1.0, self.line())

    def close(self) -> None:
        self.bar.close()


# --- figure ----------------------------------------------------------------------------
def envelope_figure(table: CampaignTable, path: Path, campaign: Campaign,
                    first: int | None = None) -> Path | None:
    """V(t) and Phi/Phi_ch(t): min-max band, 5-95% band and median across samples
    (the samples 0..first-1 only, when first is given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    traces = table.read_traces()
    if traces.empty:
        return None
    rows = table.read()
    if first is not None:
        traces, rows = traces[traces["sample"] < first], rows[rows["sample"] < first]
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    for ax, column, label in ((axes[0], "V", "V [ft/s]"), (axes[1], "phi_ratio", r"$\Phi/\Phi_{ch}$")):
        wide = traces.pivot_table(index="time", columns="sample", values=column)
        t = wide.index.to_numpy()
        v = wide.to_numpy()
        with np.errstate(all="ignore"):
            lo, hi = np.nanmin(v, axis=1), np.nanmax(v, axis=1)
            p5, p50, p95 = np.nanpercentile(v, [5, 50, 95], axis=1)
        ax.fill_between(t, lo, hi, color="tab:blue", alpha=0.2, label="min-max")
        ax.fill_between(t, p5, p95, color="tab:blue", alpha=0.35, label="5-95%")
        ax.plot(t, p50, color="tab:blue", lw=1.2, label="median")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if column == "phi_ratio":
            ax.axhline(1.0, color="tab:red", lw=1.0, ls="--", label="choking")
        ax.legend(loc="best", fontsize=8)
    axes[1].set_xlabel("time [s]")
    failed = int((rows["status"] != "ok").sum())
    choked = int(rows["choked"].astype(bool).sum())
    mode = "guided" if campaign.guided else f"fixed kappa = {campaign.kappa:g}"
    what = (f"{len(campaign.coefficients)} coefficients" if campaign.coefficients else "") + \
        (" and " if campaign.coefficients and campaign.groups else "") + \
        (f"{len(campaign.groups)} groups" if campaign.groups else "")
    axes[0].set_title(f"{len(rows)} samples ({mode}), {what} each in 1 +- {campaign.level:g}: "
                      f"{choked} choked, {failed} failed", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# --- command line -----------------------------------------------------------------------
def register(subparsers) -> None:
    from orchestrator.cli import (add_algorithm_options, at_least_one, finite, integer_at_least,
                                  positive)

    non_negative = integer_at_least(0)
    p = subparsers.add_parser(
        "sweep", help="robustness campaign over the uncertainty set (dask)",
        description="Guided climbs of randomly perturbed vehicles on a Dask cluster; each "
                    "finished sample is kept, and a rerun resumes where it stopped.")
    p.add_argument("--samples", type=non_negative, required=True, metavar="N", help="number of samples")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=at_least_one, default=2, metavar="K",
                       help="worker processes of a local Dask cluster (2)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="use the existing Dask cluster of this scheduler instead")
    p.add_argument("--level", type=finite, default=DEFAULT_LEVEL,
                   help=f"multipliers uniform in [1 - level, 1 + level] ({DEFAULT_LEVEL})")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (0)")
    p.add_argument("--coefficients", nargs="*", default=None, metavar="NAME",
                   help="coefficients to perturb each on its own (default, and with no "
                        f"names: the {len(SAMPLED_COEFFICIENTS)} of the design model and the "
                        "vehicle, " + " ".join(SAMPLED_COEFFICIENTS) + ")")
    p.add_argument("--groups", nargs="*", default=None, metavar="GROUP",
                   help="perturb coefficient groups instead, one multiplier each (with no "
                        f"names: {' '.join(SAMPLED_GROUPS)}); with --coefficients too, both")
    p.add_argument("--outside-theta", choices=OUTSIDE_THETA, default="redraw",
                   help="a draw whose true theta leaves Theta_i: redraw it (default) or keep it")
    p.add_argument("--no-guidance", action="store_true",
                   help="fixed prefilter gain --kappa instead of the adaptive guidance")
    d = Campaign()   # the seed's climb (hypersonic.scenario)
    p.add_argument("--kappa", type=positive, default=d.kappa,
                   help=f"prefilter gain [1/s] with --no-guidance ({d.kappa:g})")
    p.add_argument("--v-initial", type=finite, default=d.v_initial,
                   help=f"initial trim V of every climb [ft/s] ({d.v_initial:g})")
    p.add_argument("--v-final", type=finite, default=d.v_final,
                   help=f"final V of every climb [ft/s] ({d.v_final:g})")
    p.add_argument("--qbar", type=finite, default=d.qbar,
                   help=f"dynamic pressure held over the climb [psf] ({d.qbar:g})")
    p.add_argument("--alpha-deg", type=finite, default=d.alpha_deg,
                   help=f"angle of attack held over the climb [deg] ({d.alpha_deg:g})")
    p.add_argument("--stop", type=positive, default=d.stop,
                   help=f"stop time of each climb [s] ({d.stop:g})")
    p.add_argument("--step", type=positive, default=None,
                   help="communication step [s] (the climb's default)")
    add_algorithm_options(p, jacobi_help="step every FMU from the same inputs (Jacobi, as "
                          "ecos and libcosim do) instead of Gauss-Seidel in the climb's order")
    p.add_argument("--keep-going", action="store_true", help="do not stop a climb at its first choke")
    p.add_argument("--engine", choices=ENGINES + ("auto",), default="auto",
                   help="diagram: the FMUs' components stepped in one process on the "
                        "campaign's schedule, bit for bit the co-simulation and about twice "
                        "as fast; fmu: the co-simulation of the built FMUs; auto (default): "
                        "diagram for " + " and ".join(DIAGRAM_ALGORITHMS) + ", else fmu")
    p.add_argument("--proposition", action="store_true",
                   help="also measure Proposition 4.1's claims on every sample (p41_* columns)")
    p.add_argument("--retry-failed", action="store_true",
                   help="rerun the samples recorded as failed")
    p.add_argument("--build", type=Path, default=None, help="folder of the FMUs (./build)")
    p.add_argument("--out", type=Path, required=True, help="campaign folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=command_sweep)




def check_campaign(campaign: Campaign, samples: int, workers: int) -> None:
    """Refuse settings out of range before any worker starts (ValueError, one line)."""
    from . import climb
    from .claims import TAIL

    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise ValueError(f"samples {samples!r} must be an integer >= 0")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers {workers!r} must be an integer >= 1")
    if campaign.algorithm not in algorithms.REGISTRY:
        raise ValueError(f"algorithm {campaign.algorithm!r} must be one of "
                         f"{', '.join(algorithms.names())}")
    if campaign.engine not in ENGINES:
        raise ValueError(f"engine {campaign.engine!r} must be one of {', '.join(ENGINES)}")
    if campaign.engine == "diagram" and campaign.algorithm not in DIAGRAM_ALGORITHMS:
        raise ValueError(f"the diagram engine steps gauss-seidel or jacobi, not "
                         f"{campaign.algorithm!r} (use --engine fmu)")
    climb.check_run(campaign.stop, campaign.step or climb.STEP, campaign.kappa)
    if campaign.proposition and not campaign.stop > TAIL:
        raise ValueError(f"--proposition measures the claims over the last {TAIL:g} s: "
                         f"the stop time {campaign.stop:g} s must be longer")
    climb.check_ranges(v_initial=campaign.v_initial, v_final=campaign.v_final,
                       qbar=campaign.qbar, alpha=campaign.alpha_deg * DEG)
    if campaign.guided:   # set-points every sample shares (a deceleration, say): once, here
        climb.check_setpoints(campaign.v_initial, campaign.v_final, campaign.qbar,
                              campaign.alpha_deg * DEG)
        climb.check_guided_setpoints(climb.guided_parameters(
            campaign.v_initial, campaign.v_final, campaign.qbar, campaign.alpha_deg * DEG,
            SEED.saturate, None, kappa_star=campaign.kappa, extra=campaign.extra))


def campaign_names(groups, coefficients) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(groups, coefficients) of the command line: None is an option not given, []
    one given without names (its default list). Neither given: each coefficient
    on its own; --groups alone: groups only (the former default)."""
    if groups is not None and not groups:
        groups = list(SAMPLED_GROUPS)
    if coefficients is not None and not coefficients:
        coefficients = list(SAMPLED_COEFFICIENTS)
    if coefficients is None:
        coefficients = [] if groups else list(SAMPLED_COEFFICIENTS)
    return tuple(groups or ()), tuple(coefficients)


def engine_for(engine: str, algorithm: str) -> str:
    """The command line's --engine: "auto" is the diagram engine where it can step the
    schedule (the same rows in about half the time: docs/performance.md, "Issue 24,
    step 5"), else the FMUs."""
    if engine != "auto":
        return engine
    return "diagram" if algorithm in DIAGRAM_ALGORITHMS else "fmu"


def command_sweep(args) -> int:
    groups, coefficients = campaign_names(args.groups, args.coefficients)
    campaign = Campaign(seed=args.seed, level=args.level, groups=groups,
                        coefficients=coefficients, outside_theta=args.outside_theta,
                        guided=not args.no_guidance, kappa=args.kappa,
                        v_initial=args.v_initial, v_final=args.v_final, qbar=args.qbar,
                        alpha_deg=args.alpha_deg, stop=args.stop, step=args.step,
                        keep_going=args.keep_going,
                        algorithm=args.algorithm, proposition=args.proposition,
                        engine=engine_for(args.engine, args.algorithm))
    try:
        frame = run_campaign(args.out, args.samples, args.workers, args.scheduler, campaign,
                             retry_failed=args.retry_failed, build_dir=args.build,
                             quiet=args.quiet)
    except (OrchestratorError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted: the finished samples are in {args.out}/samples "
              "(rerun the same command to continue)", file=sys.stderr)
        return 130
    report(frame, args.out)
    return 0


def report(frame, out: Path) -> None:
    if frame.empty:
        print(f"no samples in {out}")
        return
    ok = frame[frame["status"] == "ok"]
    print(f"{len(frame)} samples in {out}/samples: {len(ok)} ok, {len(frame) - len(ok)} failed, "
          f"{int(frame['choked'].astype(bool).sum())} choked")
    if len(ok) and "min_phi_cmd_above_phi0" in ok:
        low = int((ok["steps_phi_cmd_below_phi0"] > 0).sum())
        high = int((ok["steps_phi_cmd_above_phi_ch"] > 0).sum())
        print(f"commanded Phi: {low} samples reach Phi_0 (min Phi_cmd - Phi_0 "
              f"{ok['min_phi_cmd_above_phi0'].min():.4f}), {high} reach Phi_ch (min Phi_ch - "
              f"Phi_cmd {ok['min_phi_cmd_margin'].min():.4f})")
    if len(ok):
        print(f"min Phi margin {ok['min_phi_margin'].min():.4f}, largest Phi/Phi_ch "
              f"{ok['max_phi_ratio'].max():.4f}, settling time median "
              f"{ok['settling_time'].median():.1f} s, wall time per sample median "
              f"{ok['wall_time_s'].median():.2f} s")
    if (out / "envelope.png").is_file():
        print(f"figure: {out}/envelope.png")
