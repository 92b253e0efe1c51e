"""The climb's runs: run(scenario, case, out, options) for the guided and the
unguided case, and run_guided and run_unguided, its keyword views (the
scenario's fields as keywords) that the studies and tests call."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from hypersonic import compiled
from hypersonic.laws.controller import DEFAULT_WIDTH
from hypersonic.params import DEG
from hypersonic.scenario import SEED, Scenario

from orchestrator.outdir import claim, write_text
from orchestrator.system_file import write_system

from ..build import BUILD_DIR, ensure_fmus
from ..parameter_sets import COMPONENTS, ClimbError, case_parameters
from ..records import RunOptions, simulate_record

from .checks import check_guided_setpoints, check_run, check_setpoints
from .summaries import run_summary, summarize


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
    # the three components' steps: a climb past the break-even loads the kernels first
    compiled.expect(3 * round(stop / step))
    return simulate_record(ssp, csv, CSV_COLUMNS, stop, step, keep_going, quiet,
                           record_every, record)


# The CSV beside each run's Parquet record holds the variables the figures and
# the summary's tracking use (`--record all`: every variable, as the Parquet).
CSV_COLUMNS = ("time", "plant.V", "plant.h", "plant.alpha", "plant.qbar", "plant.Phi",
               "plant.Phi_ch", "plant.Phi_trim", "plant.delta_c", "plant.delta_e",
               "plant.choked", "plant.in_envelope", "controller.Phi_cmd", "controller.V_tilde",
               "controller.h_tilde", "guidance.V_ref", "guidance.h_ref", "guidance.alpha_ref",
               "guidance.kappa", "guidance.rho", "guidance.barrier_inside")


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
