"""`python -m orchestrator climb`: the seed's climb (Sec. V) as a co-simulation.

    python -m orchestrator climb [--scenario seed] [--stop 300] [--uncertainty 0.1 --seed 3]
                                 [--actuators] [--out DIR]

runs a scenario's two simulations of plant + controller + guidance
(hypersonic.scenario; by default "seed", the seed's Sec. V; options such as
--v-final override its fields): guided (the adaptive guidance, eqs. 6-11, with
the seed's epsilon_1 = 0.1, epsilon_2 = 0.05, kappa_0 = 0, rho_0 = 1,
kappa_star = 75) and unguided (kappa fixed at 75, static saturations);
--actuators puts the plant's surfaces behind their actuators in both
(Scenario.actuators, docs/actuators.md). It writes into DIR:

    guided.parquet, unguided.parquet   every variable of each run (`orchestrator run`'s columns)
    guided.csv, unguided.csv           the variables the figures and the summary use
                                       (--record all: every variable)
    summary.json                       {"guided": ..., "unguided": ...}, see run_summary
    summary.txt                        the table of both runs it prints
    guided.ssp, unguided.ssp           the systems run, FMUs inside (not build/system.ssp,
                                       which holds both as its parameter sets)
    unguided_continued.csv             the unguided run continued past its choke (Fig. 2)
    fig1_phi_ch.png ... fig4_kappa_rho.png   the figures of studies.figures (Figs. 1-4)

    python -m orchestrator climb --no-guidance --kappa 75 --v-final 10500 --stop 400 --out DIR

runs the fixed-kappa climb only (the seed's reference without adaptive
guidance) and writes DIR/unguided.csv, DIR/summary.json (that run's summary
alone) and DIR/unguided.ssp. The orchestrator watches
plant.choked: by default the run stops at the first choke, as the seed says its
run should have (the scramjet no longer works), and the time is reported;
--keep-going notes the choke and continues. Set-points whose trim is not
feasible (Phi_0 < Phi_trim < Phi_ch, inside Table I) are refused before
anything runs (reading-the-paper.md, point 6); the guided run also refuses a
set-point whose steady-state Phi leaves (Phi_0, Phi_ch) for some theta1_hat in
Theta1 (the seed's definition) or for the perturbed true vehicle
(check_guided_setpoints), with the numbers.

Python API: run(scenario, case, out, options) -> (frame, summary), case
"guided" or "unguided", options a studies.records.RunOptions; run_guided(out,
stop=..., ...) and run_unguided(out, kappa=..., v_final=..., ...) take the
scenario's fields as keywords instead.
FMUs: taken from --build (default ./build), rebuilt there when missing or older
than their sources.
"""
from __future__ import annotations

import dataclasses
import json
import math
import random
import sys
import tempfile
from pathlib import Path

import numpy as np

from hypersonic import controller as law
from hypersonic.atmosphere import altitude
from hypersonic.components.plant import INITIAL_OFFSETS, initial_values, offset_state
from hypersonic.controller import DEFAULT_EPS, DEFAULT_WIDTH, NOMINAL, box_around, box_bounds
from hypersonic.design_model import THETA1, THETA2, THETA3
from hypersonic.envelope import violations
from hypersonic.guidance import (Deceleration, GuidanceParams, InfeasibleSetpoint,
                                 check_setpoints as feasible)
from hypersonic.model import Vehicle
from hypersonic.params import (DEG, DELTA_MAX, DELTA_RATE_MAX, ENGINE_NAMES, ENVELOPE, GROUPS,
                               PHI_0, perturbed)
from hypersonic.plant import VehicleSystem
from hypersonic.scenario import SCENARIOS, SEED, Scenario
from hypersonic.spline import functions
from hypersonic.trim import trim

from orchestrator import interrupt
from orchestrator.cli import at_least_one, finite, positive
from orchestrator.errors import OrchestratorError
from orchestrator.outdir import atomic, claim, write_text
from orchestrator.results import write_csv
from orchestrator.simulation import MAX_STEPS
from orchestrator.system_file import write_system

from .build import BUILD_DIR, ensure_fmus
from .figures import climb_figures, surfaces_figures
from .hedging_run import hedged_climb, hedged_table
from .records import RECORDS, RunOptions, simulate_record
from .parameter_sets import (COMPONENTS, GUIDED_STOP, STEP,  # noqa: F401 (the API's names)
                             ClimbError, case_parameters, guided_parameters, parameters)
TABLE_I_INPUTS = ("Phi", "delta_c", "delta_e")


# The set-points' ranges: Table I (hypersonic.params.ENVELOPE), checked before any
# trim is attempted (a trim at qbar = 0 or alpha = 90 deg divides by zero).
SETPOINT_RANGES = {"v_initial": ("V", "initial velocity", "ft/s", 1.0),
                   "v_final": ("V", "final velocity", "ft/s", 1.0),
                   "qbar": ("qbar", "dynamic pressure", "psf", 1.0),
                   "alpha": ("alpha", "angle of attack", "deg", DEG)}


def check_ranges(**values: float) -> None:
    """Refuse a set-point that is not a finite number inside its Table I range."""
    for name, value in values.items():
        key, label, unit, scale = SETPOINT_RANGES[name]
        lo, hi, _ = ENVELOPE[key]
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ClimbError(f"{label} {value!r} is not a number") from None
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ClimbError(f"{label} {v / scale:g} {unit} is outside Table I "
                             f"[{lo / scale:g}, {hi / scale:g}] {unit}")


# The largest kappa * step the climb accepts: 53 ln 2, where exp(-kappa step) drops
# below 2^-53, the relative precision of a double. The prefilter (6) gives
# V_ref - V_inf = (V0 - V_inf) exp(-kappa t) exactly, so past this V_ref reaches
# V_inf to the last bit within the first communication step: the reference is
# then a step in V whatever the gain, and a larger kappa changes nothing in it but
# multiplies the h_ref filter's substeps (their number grows with kappa step,
# hypersonic.reference.advance) and the reference's derivatives (kappa, kappa^2).
# The time constant 1/kappa must be at least step / KAPPA_STEP_MAX.
KAPPA_STEP_MAX = -math.log(sys.float_info.epsilon / 2.0)


def check_run(stop: float, step: float, kappa: float | None = None,
              record_every: int = 1, record: str = "figures") -> None:
    """Refuse a stop time, step, prefilter gain, record_every or record out of range,
    and a run of more communication steps, or of a larger kappa * step, than it can
    do in bounded time (MAX_STEPS, KAPPA_STEP_MAX)."""
    for label, value in (("stop time", stop), ("communication step", step)) + (
            (("prefilter gain kappa", kappa),) if kappa is not None else ()):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ClimbError(f"{label} {value!r} must be a finite number > 0")
    if step > stop:
        raise ClimbError(f"communication step {step:g} must be at most the stop time {stop:g}")
    if stop / step > MAX_STEPS:
        raise ClimbError(f"{stop / step:.3g} communication steps to {stop:g} s by {step:g} s: "
                         f"more than the {MAX_STEPS:.0e} a run may take (a typo in --step?)")
    if kappa is not None and kappa * step > KAPPA_STEP_MAX:
        raise ClimbError(
            f"prefilter gain kappa {kappa:g} 1/s is too large for the step {step:g} s: its "
            f"time constant 1/kappa = {1.0 / kappa:.3g} s is under step/{KAPPA_STEP_MAX:.3g}, "
            "so V_ref reaches V_inf to the last bit within one step (exp(-kappa step) < "
            "2^-53) and a larger gain only multiplies the reference filter's work; at most "
            f"{KAPPA_STEP_MAX / step:.4g} 1/s at this step")
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise ClimbError(f"record_every {record_every!r} must be an integer >= 1")
    if record not in RECORDS:
        raise ClimbError(f"record {record!r} must be one of {', '.join(RECORDS)}")


def check_setpoints(v_initial: float, v_final: float, qbar: float, alpha: float,
                    scenario: Scenario = SEED) -> None:
    """Refuse set-points whose trim (of the scenario's vehicle variant: the nominal
    vehicle for the seed) is outside Table I or not feasible."""
    check_ranges(v_initial=v_initial, v_final=v_final, qbar=qbar, alpha=alpha)
    vehicle = Vehicle(perturbed(scenario.plant_multipliers()) if scenario.multipliers else None)
    phi_ch = functions(scenario.engine)[0]
    for label, V in (("initial", v_initial), ("final", v_final)):
        t = trim(vehicle, V, qbar, alpha)
        values = dict(V=V, h=t.h, gamma=0.0, theta=alpha, Q=0.0, alpha=alpha, qbar=qbar,
                      Phi=t.Phi, delta_c=t.delta_c, delta_e=t.delta_e)
        limit = phi_ch(alpha, qbar, V)
        if not PHI_0 < t.Phi < limit:
            raise ClimbError(f"{label} set-point V = {V} ft/s, qbar = {qbar} psf, alpha = "
                             f"{alpha / DEG:g} deg is not feasible: trim Phi = {t.Phi:.4f} "
                             f"not inside (Phi_0 = {PHI_0}, Phi_ch = {limit:.4f})")
        bad = violations(values)
        if bad:
            raise ClimbError(f"{label} set-point V = {V} ft/s, qbar = {qbar} psf, alpha = "
                             f"{alpha / DEG:g} deg: its trim is outside Table I ({'; '.join(bad)})")


# --- off-trim starts (--initial-offset) ----------------------------------------------
# The rigid states an off-trim start may offset, in the command line's units:
# {state: (unit, scale to the plant's unit)}; inside, radians (params.DEG)
OFFSET_UNITS = {"V": ("ft/s", 1.0), "h": ("ft", 1.0), "gamma": ("deg", DEG),
                "theta": ("deg", DEG), "Q": ("deg/s", DEG)}
# the quantities of the initial state checked against Table I, with the units shown
_STATE_UNITS = {**OFFSET_UNITS, "alpha": ("deg", DEG), "qbar": ("psf", 1.0),
                "Mach": ("", 1.0)}


def parse_offsets(items) -> dict[str, float]:
    """{state: offset in the plant's units (ft/s, ft, rad, rad/s)} from
    --initial-offset NAME=VALUE texts in the command line's units (V ft/s, h ft,
    gamma and theta deg, Q deg/s). ClimbError naming a bad item."""
    offsets = {}
    for text in items:
        name, sep, value = (part.strip() for part in text.partition("="))
        if not sep or not name:
            raise ClimbError(f"--initial-offset takes STATE=VALUE, got {text!r}")
        if name not in OFFSET_UNITS:
            raise ClimbError(f"--initial-offset {text!r}: unknown state {name!r} "
                             f"(known: {', '.join(OFFSET_UNITS)})")
        if name in offsets:
            raise ClimbError(f"--initial-offset {name} is given twice")
        try:
            number = float(value)
        except ValueError:
            raise ClimbError(f"--initial-offset {text!r}: {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ClimbError(f"--initial-offset {text!r}: {value!r} is not finite")
        offsets[name] = number * OFFSET_UNITS[name][1]
    return offsets


def offset_parameters(offsets: dict[str, float]) -> dict[str, float]:
    """The plant's parameters of an off-trim start ({state: offset}, plant units)."""
    return {f"plant.{INITIAL_OFFSETS[name][0]}": float(v) for name, v in offsets.items()}


def check_offsets(offsets: dict[str, float], v_initial: float, qbar: float, alpha: float,
                  multipliers: dict[str, float] | None = None) -> None:
    """Refuse offsets that put the initial state (the trim of the true vehicle at
    the set-point, offset) outside Table I, naming the quantity in the command
    line's units."""
    if not any(offsets.values()):
        return
    system, t = VehicleSystem.trimmed(v_initial, qbar, alpha, multipliers)
    system.x = offset_state(system.x, offsets)
    values = initial_values(system, t.u)
    bad = []
    for name, (unit, scale) in _STATE_UNITS.items():
        lo, hi, _ = ENVELOPE[name]
        if name in values and not lo <= values[name] <= hi:
            bad.append(f"{name} = {values[name] / scale:.6g} {unit} outside "
                       f"[{lo / scale:g}, {hi / scale:g}]".replace("  ", " "))
    if bad:
        given = ", ".join(f"{n}={v / OFFSET_UNITS[n][1]:g}" for n, v in offsets.items())
        raise ClimbError(f"--initial-offset {given}: the initial state leaves Table I "
                         f"({'; '.join(bad)})")


# --- the run ----------------------------------------------------------------------
CASES = ("guided", "unguided")   # the runs of run(); "hedged": studies.hedging_run


def run(scenario: Scenario, case: str, out, options: RunOptions = RunOptions()):
    """Run the scenario's climb of that case: "guided" (the adaptive guidance,
    to stop_guided) or "unguided" (kappa fixed at the scenario's kappa_star, to
    stop_unguided). Writes out/<name>.csv (record "figures": CSV_COLUMNS; "all":
    every variable), out/<name>.parquet (every variable) and out/<name>.ssp;
    the unguided run also out/summary.json. Returns (frame, summary): the
    guided run's is run_summary, the unguided run's summarize (tracking from
    the scenario's assess_from). A run that fails part-way (e.g. the vehicle
    departs after a choke with keep_going) returns its results so far, with
    summary["error"] set. The run stops at the first choke unless keep_going."""
    if case == "guided":
        return _run_guided(scenario, Path(out), options)
    if case == "unguided":
        return _run_unguided(scenario, Path(out), options)
    raise ClimbError(f"run case {case!r} must be one of {', '.join(CASES)}")


def _replaced(scenario: Scenario, **fields) -> Scenario:
    """The scenario with the fields given that are not None."""
    given = {k: v for k, v in fields.items() if v is not None}
    return dataclasses.replace(scenario, **given) if given else scenario


def run_unguided(out, kappa: float | None = None, v_final: float | None = None,
                 stop: float | None = None, step: float | None = None, *,
                 v_initial: float | None = None, qbar: float | None = None,
                 alpha: float | None = None, saturate: bool | None = None,
                 multipliers: dict[str, float] | None = None, keep_going: bool = False,
                 assess_from: float | None = None, fmus: dict[str, Path] | None = None,
                 build_dir: Path | None = None, extra: dict[str, object] | None = None,
                 record_every: int = 1, quiet: bool = True, scenario: Scenario = SEED,
                 record: str = "figures"):
    """run(scenario, "unguided", out, ...) with the scenario's fields given here
    (kappa: its kappa_star, stop: its stop_unguided); those not given are the
    scenario's."""
    s = _replaced(scenario, kappa_star=kappa, V_inf=v_final, stop_unguided=stop, step=step,
                  V0=v_initial, qbar=qbar, alpha=alpha, saturate=saturate,
                  assess_from=assess_from)
    return run(s, "unguided", out, RunOptions(
        multipliers=multipliers, extra=extra, keep_going=keep_going, fmus=fmus,
        build_dir=build_dir, record_every=record_every, quiet=quiet, record=record))


def vehicle_variant(s: Scenario, multipliers, extra):
    """(multipliers, extra) with the scenario's vehicle variant under the ones given
    (given ones win); the seed's variant adds nothing (its parameter sets unchanged)."""
    if s.multipliers:
        multipliers = {**s.plant_multipliers(), **(multipliers or {})}
    if s.vehicle_parameters():
        extra = {**s.vehicle_parameters(), **(extra or {})}
    return multipliers, extra


def _run_unguided(s: Scenario, out: Path, o: RunOptions):
    name = o.name or "unguided"
    check_run(s.stop_unguided, s.step, s.kappa_star, o.record_every, o.record)
    check_setpoints(s.V0, s.V_inf, s.qbar, s.alpha, s)
    multipliers = vehicle_variant(s, o.multipliers, None)[0]
    values = case_parameters(s, "unguided", o.multipliers, o.extra)
    with claim(out):
        fmus = o.fmus or ensure_fmus(o.build_dir or BUILD_DIR)
        ssp = write_system(out, {n: fmus[n] for n in COMPONENTS}, values,
                           (0.0, s.stop_unguided, s.step), name=name)
        frame, error = simulate_climb(ssp, out / f"{name}.csv", s.stop_unguided, s.step,
                                      o.keep_going, o.quiet, o.record_every, o.record)
        widths = [float(values.get(f"controller.Theta{i}_width", DEFAULT_WIDTH))
                  for i in (1, 2, 3)]
        summary = summarize(frame, s.assess_from, widths)
        summary["error"] = error
        summary["scenario"] = dict(name=s.name, case="unguided", kappa=s.kappa_star, V0=s.V0,
                                   V_final=s.V_inf, qbar=s.qbar, alpha_deg=s.alpha / DEG,
                                   saturate=s.saturate, multipliers=multipliers or {},
                                   stop=s.stop_unguided, step=s.step,
                                   keep_going=o.keep_going, parameters=values)
        write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return frame, summary


def simulate_climb(ssp: Path, csv: Path, stop, step, keep_going, quiet, record_every,
                   record: str = "figures"):
    """simulate() one climb run and write its frame to csv (records.simulate_record
    with CSV_COLUMNS): (frame, error text or None)."""
    return simulate_record(ssp, csv, CSV_COLUMNS, stop, step, keep_going, quiet,
                           record_every, record)


# The CSV beside each run's Parquet record holds the variables the figures and
# the summary's tracking use (`--record all`: every variable, as the Parquet).
CSV_COLUMNS = ("time", "plant.V", "plant.h", "plant.alpha", "plant.qbar", "plant.Phi",
               "plant.Phi_ch", "plant.Phi_trim", "plant.delta_c", "plant.delta_e",
               "plant.choked", "plant.in_envelope", "controller.Phi_cmd", "controller.V_tilde",
               "controller.h_tilde", "guidance.V_ref", "guidance.h_ref", "guidance.alpha_ref",
               "guidance.kappa", "guidance.rho", "guidance.barrier_inside")


# --- the guided run (the seed's second simulation) ----------------------------------
def check_guided_setpoints(values: dict[str, object]) -> None:
    """Refuse the guided climb when a set-point is not feasible (reading-the-paper.md 6).

    Over Theta_1 (the seed's definition: for every theta1_hat in it) and for the
    true vehicle (its trim at both ends, when the plant is perturbed)."""
    d = GuidanceParams()   # the FMU's defaults: those of the seed's climb
    get = lambda k, default: float(values.get(k, default))  # noqa: E731
    p = GuidanceParams(V0_star=get("guidance.V0_star", d.V0_star),
                       Vinf_star=get("guidance.Vinf_star", d.Vinf_star),
                       qbar_star=get("guidance.qbar_star", d.qbar_star),
                       alpha_star=get("guidance.alpha_star", d.alpha_star),
                       engine=ENGINE_NAMES[int(values.get("guidance.engine", 0))])
    phi_ch = functions(p.engine)[0]
    width = get("controller.Theta1_width", law.DEFAULT_WIDTH)
    box = law.box_around(law.NOMINAL[0], width, get("controller.Theta_eps", law.DEFAULT_EPS))
    try:
        feasible(p, law.NOMINAL[0], law.box_bounds(box))
    except Deceleration as e:
        raise ClimbError(str(e)) from None
    except InfeasibleSetpoint as e:
        raise ClimbError(f"{e} (over Theta1 = nominal (1 +- {width:g}))") from None
    multipliers = {k[len("plant.k_"):]: float(v) for k, v in values.items()
                   if k.startswith("plant.k_")}
    if multipliers:
        vehicle = Vehicle(perturbed(multipliers))
        for label, V in (("initial", p.V0_star), ("final", p.Vinf_star)):
            t = trim(vehicle, V, p.qbar_star, p.alpha_star)
            limit = phi_ch(p.alpha_star, p.qbar_star, V)
            if not PHI_0 < t.Phi < limit:
                raise ClimbError(f"infeasible: {label} set-point V = {V:.1f} ft/s, qbar = "
                                 f"{p.qbar_star:.1f} psf, alpha = {p.alpha_star / DEG:.3f} deg: "
                                 f"the perturbed vehicle's trim Phi = {t.Phi:.4f} is not inside "
                                 f"(Phi_0 = {PHI_0:.4f}, Phi_ch = {limit:.4f})")


def run_guided(out, stop: float | None = None, step: float | None = None, *,
               v_initial: float | None = None, v_final: float | None = None,
               qbar: float | None = None, alpha: float | None = None,
               kappa_star: float | None = None, guidance: dict[str, float] | None = None,
               saturate: bool | None = None, multipliers: dict[str, float] | None = None,
               keep_going: bool = False, fmus: dict[str, Path] | None = None,
               build_dir: Path | None = None, extra: dict[str, object] | None = None,
               record_every: int = 1, quiet: bool = True, name: str = "guided",
               scenario: Scenario = SEED, record: str = "figures"):
    """run(scenario, "guided", out, ...) with the scenario's fields given here
    (stop: its stop_guided); those not given are the scenario's. Returns (frame,
    summary) with summary = run_summary(frame) and the run's scenario."""
    s = _replaced(scenario, stop_guided=stop, step=step, V0=v_initial, V_inf=v_final,
                  qbar=qbar, alpha=alpha, kappa_star=kappa_star, saturate=saturate)
    return run(s, "guided", out, RunOptions(
        multipliers=multipliers, extra=extra, guidance=guidance, keep_going=keep_going,
        fmus=fmus, build_dir=build_dir, record_every=record_every, quiet=quiet,
        record=record, name=name))


def _run_guided(s: Scenario, out: Path, o: RunOptions):
    name = o.name or "guided"
    check_run(s.stop_guided, s.step, s.kappa_star, o.record_every, o.record)
    check_setpoints(s.V0, s.V_inf, s.qbar, s.alpha, s)
    multipliers = vehicle_variant(s, o.multipliers, None)[0]
    values = case_parameters(s, "guided", o.multipliers, o.extra, guidance=o.guidance)
    check_guided_setpoints(values)
    with claim(out) as out:
        fmus = o.fmus or ensure_fmus(o.build_dir or BUILD_DIR)
        ssp = write_system(out, {n: fmus[n] for n in COMPONENTS}, values,
                           (0.0, s.stop_guided, s.step), name=name)
        frame, error = simulate_climb(ssp, out / f"{name}.csv", s.stop_guided, s.step,
                                      o.keep_going, o.quiet, o.record_every, o.record)
    summary = run_summary(frame, s.V_inf, s.qbar)
    summary["error"] = error
    summary["scenario"] = dict(name=s.name, case=name, kappa_star=s.kappa_star, V0=s.V0,
                               V_final=s.V_inf, qbar=s.qbar, alpha_deg=s.alpha / DEG,
                               saturate=s.saturate, multipliers=multipliers or {},
                               stop=s.stop_guided, step=s.step, parameters=values)
    return frame, summary


def real_time_factor(frame) -> float | None:
    """Simulated time over simulate()'s wall time, for a run that reached its stop
    time; None for one that stopped early (a choke at the first step would
    measure the start-up, not the simulation)."""
    run = frame.attrs.get("run", {})
    end, stop, step, wall = (run.get(k) for k in ("end_time", "stop", "step", "wall_time_s"))
    if not wall or end is None or stop is None or end < stop - 0.5 * (step or 0.0):
        return None
    return float(end) / wall


def run_summary(frame, v_final: float, qbar: float | None = None) -> dict:
    """The per-run numbers of summary.json (both runs): choke, Phi margins, final
    state, kappa and rho (peak, decay after the climb), wall time. trim_h_final
    is the trim altitude at (qbar, v_final); qbar not given: the run's first
    (an off-trim start's is not the set-point's)."""
    run = frame.attrs.get("run", {})
    t = frame["time"].to_numpy()
    phi = frame["plant.Phi"].to_numpy()               # applied (saturated if saturate)
    cmd = frame["controller.Phi_cmd"].to_numpy()      # law (3) before any saturation
    ch = frame["plant.Phi_ch"].to_numpy()
    c = choke(frame)
    last = frame.iloc[-1]
    qbar = float(frame["plant.qbar"].iloc[0]) if qbar is None else float(qbar)
    out = {"choked": c is not None, "choke_time": None if c is None else c["time"],
           "min_phi_margin": float(np.min(ch - phi)),
           "min_phi_margin_time": float(t[int(np.argmin(ch - phi))]),
           "min_phi_cmd_margin": float(np.min(ch - cmd)),
           "min_phi_cmd_above_phi0": float(np.min(cmd - PHI_0)),
           "steps_phi_cmd_outside": int(np.count_nonzero((cmd <= PHI_0) | (cmd >= ch))),
           # violations of each bound of Prop. 4.1, Phi_0 < Phi_cmd < Phi_ch, counted apart
           "steps_phi_cmd_below_phi0": int(np.count_nonzero(cmd <= PHI_0)),
           "steps_phi_cmd_above_phi_ch": int(np.count_nonzero(cmd >= ch)),
           "final_time": float(t[-1]), "final_V": float(last["plant.V"]),
           "final_h": float(last["plant.h"]), "final_alpha_deg": float(last["plant.alpha"] / DEG),
           "trim_h_final": altitude(qbar, v_final),
           "final_kappa": float(last["guidance.kappa"]),
           "final_rho": float(last["guidance.rho"]) if "guidance.rho" in frame else None,
           "wall_time_s": run.get("wall_time_s"),
           "real_time_factor": real_time_factor(frame),
           "choke": c}
    if "guidance.rho" in frame and frame["guidance.rho"].abs().max() > 0.0:
        rho = frame["guidance.rho"].to_numpy()
        V = frame["plant.V"].to_numpy()
        k = int(np.argmax(rho))
        near = np.flatnonzero(np.abs(V - v_final) > 1.0)   # climb over: V within 1 ft/s
        settled = int(near[-1]) + 1 if near.size else 0
        out.update({"rho_peak": float(rho[k]), "rho_peak_time": float(t[k]),
                    "rho_min": float(rho.min()),
                    "climb_over_time": float(t[settled]) if settled < len(t) else None,
                    "rho_at_climb_over": float(rho[settled]) if settled < len(t) else None,
                    "rho_monotone_after_climb": bool(np.all(np.diff(rho[settled:]) <= 0.0)),
                    "rho_final_over_peak": float(rho[-1] / rho[k]),
                    "kappa_max": float(frame["guidance.kappa"].max()),
                    "barrier_outside_steps": int((~frame["guidance.barrier_inside"]
                                                  .astype(bool)).sum())})
        # the decay like 1/t: rho(t) ~ b / (eps2 (t - t0)) at the end, fitted
        tail = slice(settled + (len(t) - settled) // 2, len(t))
        if len(t) - settled > 10:
            inv = 1.0 / rho[tail]
            slope = float(np.polyfit(t[tail], inv, 1)[0])
            out["inverse_rho_slope_late"] = slope       # d(1/rho)/dt, ~ eps2 / b
    return out


# --- summary ----------------------------------------------------------------------
def summarize(frame, assess_from: float, widths=(DEFAULT_WIDTH,) * 3) -> dict:
    """Choke, final tracking, input and estimate bounds of one run's frame."""
    run = frame.attrs.get("run", {})
    last = frame.iloc[-1]
    late = frame[frame["time"] >= assess_from - 1e-9]
    summary = {"end_time": float(last["time"]), "wall_time_s": run.get("wall_time_s"),
               "events": frame.attrs.get("events", []), "choke": choke(frame),
               "final": tracking(last), "inputs": input_ranges(frame),
               "estimates_inside_Theta": estimates_inside(frame, widths)}
    summary["inputs_inside_table_I"] = all(r["inside"] for r in summary["inputs"].values())
    summary["assessed_from"] = assess_from
    summary["max_errors_from_assessed"] = (None if late.empty else {
        "V_tilde": float(late["controller.V_tilde"].abs().max()),
        "h_tilde": float(late["controller.h_tilde"].abs().max()),
        "alpha_minus_ref_deg": float(((late["plant.alpha"] - late["guidance.alpha_ref"])
                                      .abs() / DEG).max())})
    return summary


def choke(frame) -> dict | None:
    for event in frame.attrs.get("events", []):
        if event["variable"] == "plant.choked":
            row = frame[frame["time"] >= event["time"] - 1e-12].iloc[0]
            return {"time": event["time"], "stopped": event["stopped"],
                    "Phi": float(row["plant.Phi"]), "Phi_ch": float(row["plant.Phi_ch"])}
    return None


def tracking(row) -> dict:
    return {"V": float(row["plant.V"]), "V_ref": float(row["guidance.V_ref"]),
            "h": float(row["plant.h"]), "h_ref": float(row["guidance.h_ref"]),
            "alpha_deg": float(row["plant.alpha"] / DEG),
            "V_tilde": float(row["controller.V_tilde"]),
            "h_tilde": float(row["controller.h_tilde"]), "qbar": float(row["plant.qbar"])}


def input_ranges(frame) -> dict:
    ranges = {}
    for name in TABLE_I_INPUTS:
        lo, hi, _ = ENVELOPE[name]
        column = frame[f"plant.{name}"]
        ranges[name] = {"min": float(column.min()), "max": float(column.max()),
                        "inside": bool(column.min() >= lo and column.max() <= hi)}
    return ranges


def estimates_inside(frame, widths) -> bool:
    """Every estimate inside its box Theta_i = nominal (1 +- width_i)."""
    for i, (names, width) in enumerate(zip((THETA1, THETA2, THETA3), widths)):
        box = box_around(NOMINAL[i], width, DEFAULT_EPS)
        for name, lo, hi, r in zip(names, *box_bounds(box), box.half_width):
            column = frame[f"controller.theta{i + 1}_{name}"]
            tol = 1e-12 * r   # rounding
            if column.min() < lo - tol or column.max() > hi + tol:
                return False
    return True


# --- command line -------------------------------------------------------------------
def register(subparsers) -> None:
    s = SEED   # the help texts give the seed's values; options not given are the scenario's
    p = subparsers.add_parser(
        "climb", help="the paper's climb at constant qbar (Sec. V)",
        description="The paper's two simulations of Sec. V (or another named scenario): the "
                    "climb without and with the adaptive guidance, their summary, table and "
                    "figures.")
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default=s.name,
                   help=f"the named climb (hypersonic.scenario) whose fields the options "
                        f"below override ({s.name})")
    p.add_argument("--no-guidance", action="store_true",
                   help="only the fixed-gain run (eq. 6 with kappa constant), no adaptive guidance")
    p.add_argument("--kappa", type=positive, default=None,
                   help=f"prefilter gain [1/s] of the unguided run, and kappa_star of the guided "
                        f"one ({s.kappa_star:g})")
    p.add_argument("--v-initial", type=finite, default=None,
                   help=f"initial trim V [ft/s] ({s.V0:g})")
    p.add_argument("--v-final", type=finite, default=None, help=f"final V [ft/s] ({s.V_inf:g})")
    p.add_argument("--qbar", type=finite, default=None,
                   help=f"dynamic pressure [psf] ({s.qbar:g})")
    p.add_argument("--alpha-deg", "--alpha", dest="alpha_deg", type=finite, default=None,
                   help=f"angle of attack [deg] ({s.alpha_deg:g})")
    p.add_argument("--stop", type=positive, default=None,
                   help=f"stop time [s] ({s.stop_guided:g}; {s.stop_unguided:g} with "
                        f"--no-guidance)")
    p.add_argument("--step", type=positive, default=None,
                   help=f"communication step [s] ({s.step:g})")
    p.add_argument("--no-saturation", action="store_true",
                   help="no static saturation of Phi, delta at the Table I limits")
    p.add_argument("--actuators", action="store_true",
                   help="the surfaces behind their actuators (rate and position limits, "
                        "first-order lag: docs/actuators.md), both runs")
    p.add_argument("--hedging", action="store_true",
                   help="one run with the hedging FMU in the guidance's place (pseudo-control "
                        "hedging, the baseline of docs/hedging.md) and the plant's fuel "
                        "limiter: DIR/hedged.csv, .parquet, .ssp, summary.json")
    p.add_argument("--perturb", action="append", default=[], metavar="GROUP=M",
                   help="multiply the plant's coefficient group GROUP by M (repeatable)")
    p.add_argument("--uncertainty", type=finite, default=0.0, metavar="LEVEL",
                   help="true vehicle: every coefficient group times U(1 - LEVEL, 1 + LEVEL)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the --uncertainty draw")
    p.add_argument("--initial-offset", action="append", default=[], metavar="STATE=VALUE",
                   help="start off the trim: add VALUE to the trimmed initial STATE (V ft/s, "
                        "h ft, gamma deg, theta deg, Q deg/s; repeatable, both runs)")
    p.add_argument("--keep-going", action="store_true",
                   help="report the first choke and continue instead of stopping")
    p.add_argument("--assess-from", type=finite, default=None,
                   help=f"summary: largest tracking errors from this time on [s] "
                        f"({s.assess_from:g})")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.VARIABLE=VALUE",
                   help="any other parameter (both runs)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--build", type=Path, default=BUILD_DIR,
                   help="folder of the FMUs and their system.ssp (default: ./build)")
    p.add_argument("--record-every", type=at_least_one, default=1, metavar="N",
                   help="keep every N-th communication point in the results (1)")
    p.add_argument("--record", choices=RECORDS, default="figures",
                   help="the variables of each run's CSV: those the figures and the summary "
                        "use (figures), or every one (all); RUN.parquet always holds every one")
    p.add_argument("--out", type=Path, default=Path("results") / "climb",
                   help="folder of the results, summary, table, SSP files and figures "
                        "(default: ./results/climb)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (there is none anyway when stderr is not a terminal)")
    p.set_defaults(func=command_climb)


def uncertainty_draw(level: float, seed: int) -> dict[str, float]:
    """Multipliers of the true vehicle: each coefficient group times U(1 - level,
    1 + level), drawn in params.GROUPS order by random.Random(seed). surface_drag
    keeps its default (0: the seed's drag model has no deflection drag)."""
    if not 0.0 <= level < 1.0:
        raise ClimbError(f"--uncertainty {level} must be in [0, 1)")
    if level == 0.0:
        return {}
    rng = random.Random(seed)
    return {g: rng.uniform(1.0 - level, 1.0 + level) for g in GROUPS if g != "surface_drag"}


def _pairs(items, convert):
    pairs = {}
    for text in items:
        key, sep, value = text.partition("=")
        if not sep:
            raise SystemExit(f"error: expected NAME=VALUE, got {text!r}")
        pairs[key.strip()] = convert(value.strip())
    return pairs


def scenario_from_args(args) -> Scenario:
    """The climb's scenario: the named one (--scenario) with the options given
    over its fields, dataclasses.replace(SCENARIOS[name], **given); the options
    not given (None) keep the scenario's. The climb's runs share one stop time:
    --stop, else the scenario's for the runs asked for (stop_unguided with
    --no-guidance, stop_guided otherwise)."""
    s = SCENARIOS[args.scenario]
    alpha = None if args.alpha_deg is None else args.alpha_deg * DEG
    given = {field: value for field, value in (
        ("kappa_star", args.kappa), ("V0", args.v_initial), ("V_inf", args.v_final),
        ("qbar", args.qbar), ("alpha", alpha), ("step", args.step),
        ("assess_from", args.assess_from)) if value is not None}
    if args.actuators:
        given["actuators"] = True
    if args.no_saturation:
        given["saturate"] = False
    stop = args.stop
    if stop is None:
        stop = s.stop_unguided if args.no_guidance else s.stop_guided
    return dataclasses.replace(s, **given, stop_guided=stop, stop_unguided=stop)


def command_climb(args) -> int:
    try:
        scenario = scenario_from_args(args)
        multipliers = {**uncertainty_draw(args.uncertainty, args.seed),
                       **_pairs(args.perturb, _multiplier)}
        offsets = parse_offsets(args.initial_offset)
        options = RunOptions(multipliers=multipliers,
                             extra={**offset_parameters(offsets), **_pairs(args.set, str)},
                             keep_going=args.keep_going, build_dir=args.build,
                             record_every=args.record_every, quiet=args.quiet,
                             record=args.record)
        s = scenario
        check_run(s.stop_guided, s.step, s.kappa_star, args.record_every)
        check_setpoints(s.V0, s.V_inf, s.qbar, s.alpha, s)
        check_offsets(offsets, s.V0, s.qbar, s.alpha, multipliers)
        with claim(args.out):  # checked writable and locked before anything runs
            for name in STALE:  # an earlier climb's results: never beside this one's
                (args.out / name).unlink(missing_ok=True)
            for figure in args.out.glob("fig*.png"):
                figure.unlink(missing_ok=True)
            if args.hedging:   # the baseline of docs/hedging.md: one run
                if args.no_guidance:
                    raise ClimbError("--hedging and --no-guidance exclude each other "
                                     "(--hedging runs one climb, with the hedging FMU)")
                # kappa: --kappa, else the hedging baseline's own gain (HEDGING_KAPPA)
                frame, summary = hedged_climb(s, args.out, options, args.kappa)
                summary.update(run_summary(frame, s.V_inf, s.qbar))
                write_text(args.out / "summary.json",
                           json.dumps({"hedged": summary}, indent=2, default=float) + "\n")
                print(hedged_table(summary) + f"\nwrote {args.out}/: hedged.csv, .parquet, "
                      f".ssp, summary.json")
                if summary["error"]:
                    print(f"error: {summary['error']}", file=sys.stderr)
                return 1 if summary["error"] else 0
            return climb_command(args, scenario, options)
    except OrchestratorError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:  # Ctrl-C, SIGTERM, SIGHUP (orchestrator.interrupt)
        print(f"{interrupt.describe(e)}: the results so far are in {args.out}/",
              file=sys.stderr)
        return interrupt.exit_code(e)


STALE = ("guided.csv", "unguided.csv", "guided.parquet", "unguided.parquet", "summary.json",
         "summary.txt", "unguided_continued.csv", "with_deflection_guidance.csv",
         "without_deflection_guidance.csv", "with_deflection_guidance.parquet",
         "without_deflection_guidance.parquet")


def _multiplier(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ClimbError(f"--perturb takes GROUP=M with a number M, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ClimbError(f"--perturb multiplier {text!r} must be a finite number > 0")
    return value


def climb_command(args, scenario: Scenario, options: RunOptions) -> int:
    """The climb's runs of the scenario (its stop times the one of the command),
    their summary.json, summary.txt, table and figures."""
    if scenario.compare_deflection_guidance and not args.no_guidance:
        return surfaces_command(args, scenario, options)
    unguided = unguided_options(options)
    runs, frames = {}, {}
    try:
        if not args.no_guidance:
            frames["guided"], runs["guided"] = run(scenario, "guided", args.out, options)
        frame, summary = run(scenario, "unguided", args.out, unguided)
    except KeyboardInterrupt as e:
        keep_finished(args.out, runs, "unguided" if runs or args.no_guidance else "guided", e)
        raise
    summary.update(run_summary(frame, scenario.V_inf, scenario.qbar))
    frames["unguided"], runs["unguided"] = frame, summary
    # summary.json: the unguided run's dict alone with --no-guidance (as before),
    # otherwise {"guided": ..., "unguided": ...}
    document = runs["unguided"] if args.no_guidance else runs
    write_text(args.out / "summary.json", json.dumps(document, indent=2, default=float) + "\n")
    if args.no_guidance:
        report(runs["unguided"], args.out)
    else:
        table = summary_table(runs)
        write_text(args.out / "summary.txt", table + "\n")
        print(table)
        print(f"wrote {args.out}/: guided and unguided .csv and .parquet, summary.json, "
              f"summary.txt (this table), guided.ssp, unguided.ssp")
    if not args.no_figures:
        shown = frames["unguided"]
        if runs["unguided"]["choked"] and not args.keep_going:
            # for the figures only: the fixed-kappa run continued past its choke
            continued = continued_unguided(args.out, scenario, unguided)
            shown = shown if continued is None else continued
        paths = climb_figures(args.out, frames.get("guided"), shown, scenario.qbar,
                              scenario.engine)
        print("figures: " + ", ".join(str(p) for p in paths))
    errors = [f"{name}: {r['error']}" for name, r in runs.items() if r.get("error")]
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    return 1 if errors else 0


def unguided_options(options: RunOptions) -> RunOptions:
    """The options of the command's unguided run: its --set values but those of
    the guidance FMU, which the guided run alone takes."""
    extra = {k: v for k, v in (options.extra or {}).items() if not k.startswith("guidance.")}
    return dataclasses.replace(options, extra=extra)


def keep_finished(out: Path, runs: dict, running: str, error: BaseException) -> None:
    """summary.json of an interrupted climb: the runs that finished, and which run was
    interrupted by what (its record so far is out/<running>.csv and .parquet)."""
    document = {**runs, "interrupted": {"run": running, "reason": interrupt.describe(error),
                                        "signal": interrupt.signal_name(
                                            interrupt.exit_code(error) - 128)}}
    write_text(out / "summary.json", json.dumps(document, indent=2, default=float) + "\n")


# --- the surfaces scenario: the guided climb without and with the deflection guidance ---
DEFLECTION_RUNS = (("without_deflection_guidance", False), ("with_deflection_guidance", True))


def surfaces_command(args, scenario: Scenario, options: RunOptions) -> int:
    """A scenario with compare_deflection_guidance (hypersonic.scenario.SURFACES):
    the guided climb twice, without and with guidance.deflection_guidance; writes
    out/<run>.csv, .parquet, .ssp for each, summary.json {run: run_summary plus
    surfaces_summary}, summary.txt and the figures (studies.figures.surfaces_figures)."""
    runs, frames = {}, {}
    for name, on in DEFLECTION_RUNS:
        frame, summary = run(scenario, "guided", args.out, dataclasses.replace(
            options, extra={"guidance.deflection_guidance": on, **options.extra}, name=name))
        summary.update(surfaces_summary(frame))
        frames[name], runs[name] = frame, summary
    write_text(args.out / "summary.json", json.dumps(runs, indent=2, default=float) + "\n")
    table = summary_table(runs, TABLE_ROWS + SURFACE_ROWS)
    write_text(args.out / "summary.txt", table + "\n")
    print(table)
    print(f"wrote {args.out}/: {', '.join(runs)} .csv, .parquet and .ssp, summary.json, "
          f"summary.txt (this table)")
    if not args.no_figures:
        paths = surfaces_figures(args.out, frames["without_deflection_guidance"],
                                 frames["with_deflection_guidance"])
        print("figures: " + ", ".join(str(p) for p in paths))
    errors = [f"{name}: {r['error']}" for name, r in runs.items() if r.get("error")]
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    return 1 if errors else 0


def surfaces_summary(frame) -> dict:
    """The surface numbers of one run, on the controller's commands (law (3) before
    any saturation or actuator: controller.delta_c_cmd, delta_e_cmd).

    saturated_time_s: the sum of the communication steps (t_k-1, t_k] at whose end
    a commanded position is outside +-DELTA_MAX or over which the commanded rate
    (the backward difference of consecutive commands over the step) exceeds
    DELTA_RATE_MAX. With the deflection guidance on, also its rate approximation's
    error: the guidance's recomputed law (3) and its backward difference against
    the commands' (max over the run) and the steps its barrier was outside."""
    t = frame["time"].to_numpy()
    dt = np.diff(t)
    dc = frame["controller.delta_c_cmd"].to_numpy()
    de = frame["controller.delta_e_cmd"].to_numpy()
    rc, re = np.diff(dc) / dt, np.diff(de) / dt
    position = (np.abs(dc) > DELTA_MAX) | (np.abs(de) > DELTA_MAX)
    rate = (np.abs(rc) > DELTA_RATE_MAX) | (np.abs(re) > DELTA_RATE_MAX)
    out = {"max_abs_delta_c_deg": float(np.max(np.abs(dc)) / DEG),
           "max_abs_delta_e_deg": float(np.max(np.abs(de)) / DEG),
           "max_abs_delta_rate_deg_s": float(max(np.max(np.abs(rc), initial=0.0),
                                                 np.max(np.abs(re), initial=0.0)) / DEG),
           "saturated_time_s": float(np.sum(dt[position[1:] | rate])),
           "position_outside_time_s": float(np.sum(dt[position[1:]])),
           "rate_outside_time_s": float(np.sum(dt[rate])),
           "delta_max_deg": DELTA_MAX / DEG, "delta_rate_max_deg_s": DELTA_RATE_MAX / DEG}
    if "guidance.kappa_h" in frame:
        kh = frame["guidance.kappa_h"].to_numpy()
        out.update({"kappa_h_min": float(kh.min()), "kappa_h_max": float(kh.max()),
                    "final_kappa_h": float(kh[-1]),
                    "rho_h_peak": float(frame["guidance.rho_h"].max())})
    if "guidance.delta_c_guidance" in frame and frame["guidance.delta_c_guidance"].notna().all():
        gc = frame["guidance.delta_c_guidance"].to_numpy()
        ge = frame["guidance.delta_e_guidance"].to_numpy()
        out["rate_approximation_error"] = {
            "max_abs_position_error_deg": float(max(np.max(np.abs(gc - dc)),
                                                    np.max(np.abs(ge - de))) / DEG),
            "max_abs_rate_error_deg_s": float(max(
                np.max(np.abs(np.diff(gc) / dt - rc), initial=0.0),
                np.max(np.abs(np.diff(ge) / dt - re), initial=0.0)) / DEG)}
        # a host that records Reals only (libcosim) has b_h: +inf outside
        if "guidance.deflection_inside" in frame:
            outside = ~frame["guidance.deflection_inside"].astype(bool)
        elif "guidance.b_h" in frame:
            outside = ~np.isfinite(frame["guidance.b_h"].to_numpy(float))
        else:
            outside = None
        if outside is not None:
            out["rate_approximation_error"]["deflection_outside_steps"] = int(outside.sum())
    return out


SURFACE_ROWS = (("max |delta_c_cmd| [deg]", "max_abs_delta_c_deg", "{:.3f}"),
                ("max |delta_e_cmd| [deg]", "max_abs_delta_e_deg", "{:.3f}"),
                ("max |d delta_cmd/dt| [deg/s]", "max_abs_delta_rate_deg_s", "{:.3f}"),
                ("saturated time [s]", "saturated_time_s", "{:.2f}"),
                ("min kappa_h [rad/s]", "kappa_h_min", "{:.4f}"))


FIGURE_CONTINUED = 10.0   # s: how long the figures show the unguided run past its choke (chosen)


def continued_unguided(out: Path, scenario: Scenario, options: RunOptions):
    """The unguided run continued past its first choke, up to FIGURE_CONTINUED s
    or until the vehicle leaves Table I (for the figures; None if it cannot
    run). Run in a temporary folder; out/unguided_continued.csv keeps what the
    figures draw."""
    stop = min(scenario.stop_unguided, FIGURE_CONTINUED)
    scenario = dataclasses.replace(scenario, stop_unguided=stop, assess_from=stop)
    options = dataclasses.replace(options, keep_going=True, quiet=True, record="figures")
    with tempfile.TemporaryDirectory(prefix=".continued-", dir=out) as tmp:
        try:
            frame, _ = run(scenario, "unguided", Path(tmp), options)
        except OrchestratorError:
            return None
    if "plant.in_envelope" in frame:  # draw it while the vehicle is inside Table I
        outside = frame.index[~frame["plant.in_envelope"].astype(bool)]
        if len(outside):
            frame = frame.loc[:outside[0]]
    with atomic(out / "unguided_continued.csv") as tmp:
        write_csv(tmp, frame[[c for c in CSV_COLUMNS if c in frame]])
    return frame


TABLE_ROWS = (("choked", "choked", "{}"), ("choke time [s]", "choke_time", "{:.3f}"),
              ("min Phi_ch - Phi", "min_phi_margin", "{:.4f}"),
              ("min Phi_ch - Phi_cmd", "min_phi_cmd_margin", "{:.4f}"),
              ("min Phi_cmd - Phi_0", "min_phi_cmd_above_phi0", "{:.4f}"),
              ("steps Phi_cmd <= Phi_0", "steps_phi_cmd_below_phi0", "{}"),
              ("steps Phi_cmd >= Phi_ch", "steps_phi_cmd_above_phi_ch", "{}"),
              ("end time [s]", "final_time", "{:.2f}"), ("final V [ft/s]", "final_V", "{:.3f}"),
              ("final h [ft]", "final_h", "{:.1f}"), ("trim h at V_final [ft]", "trim_h_final", "{:.1f}"),
              ("final alpha [deg]", "final_alpha_deg", "{:.4f}"),
              ("final kappa [1/s]", "final_kappa", "{:.4f}"), ("final rho", "final_rho", "{:.4f}"),
              ("peak rho", "rho_peak", "{:.4f}"), ("peak rho at [s]", "rho_peak_time", "{:.2f}"),
              ("climb over at [s]", "climb_over_time", "{:.2f}"),
              ("rho falls after it", "rho_monotone_after_climb", "{}"),
              ("wall time [s]", "wall_time_s", "{:.2f}"),
              ("real-time factor", "real_time_factor", "{:.1f}"))


def summary_table(runs: dict, rows=TABLE_ROWS) -> str:
    """The per-run numbers side by side (plain text)."""
    names = list(runs)
    w = max([14] + [len(n) + 2 for n in names])
    lw = max([26] + [len(label) + 1 for label, _, _ in rows])
    lines = [" " * lw + "".join(f"{n:>{w}s}" for n in names)]
    for label, key, fmt in rows:
        cells = []
        for n in names:
            v = runs[n].get(key)
            cells.append("-" if v is None else fmt.format(v))
        lines.append(f"{label:{lw}s}" + "".join(f"{c:>{w}s}" for c in cells))
    return "\n".join(lines)


def report(summary: dict, out: Path) -> None:
    c = summary["choke"]
    if c is not None:
        verb = "run stopped" if c["stopped"] else "run continued"
        print(f"choke: Phi = {c['Phi']:.4f} >= Phi_ch = {c['Phi_ch']:.4f} at t = "
              f"{c['time']:.6g} s ({verb})")
    f = summary["final"]
    print(f"t = {summary['end_time']:.6g} s: V = {f['V']:.3f} ft/s (V~ = {f['V_tilde']:.3g}), "
          f"h = {f['h']:.1f} ft (h~ = {f['h_tilde']:.3g}), alpha = {f['alpha_deg']:.4f} deg; "
          f"inputs inside Table I: {summary['inputs_inside_table_I']}; "
          f"estimates inside Theta: {summary['estimates_inside_Theta']}")
    print(f"wrote {out}/unguided.csv and {out}/summary.json")
