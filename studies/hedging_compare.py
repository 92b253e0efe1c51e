"""`python -m studies.hedging_compare`: the adaptive guidance against pseudo-control
hedging (PCH, Johnson and Calise), a baseline from the literature (docs/hedging.md).

    python -m studies.hedging_compare [--scenario seed] [--samples 30] [--workers 1]
                                      [--kappa K] [--out results/hedging] [--doc docs/hedging.md]

Runs the scenario's climb twice on the same plant, with the engine's fuel
limiter on (plant.fuel_limiter; the scenario's actuators when it has them):
with the adaptive guidance (the guidance FMU, eqs. 6-11) and with the hedging
FMU in the guidance's place (the seed's reference, kappa fixed, hedged; the
controller's adaptive element at the applied inputs: controller.applied_inputs).
Then, with --samples N > 0, the same two over an N-vehicle campaign
(studies.sweep: the same draws, vehicle k the same in both). It writes OUT/
(each run's records and summary, OUT/campaign-adaptive/, OUT/campaign-hedging/,
OUT/comparison.json) and the table between the markers of --doc.

Measured on the controller's commands (law 3 before any saturation), as the
issue's saturated_time_s is: the time with Phi_cmd >= Phi_ch or <= Phi_0, the
time with a commanded deflection past delta_max or a commanded rate (backward
difference over the step) past the rate limit; the time to reach V_inf (V
within 1 ft/s of it for good); the largest tracking errors |V - V_ref|,
|h - h_ref| over the run and after the transient (t >= the scenario's
assess_from); the margins, each the smallest over the run of the distance to
the bound over the bound's scale: fuel min(Phi_ch - Phi_cmd, Phi_cmd - Phi_0) /
(Phi_ch - Phi_0), position (delta_max - |delta_cmd|) / delta_max, rate
(rate_max - |rate_cmd|) / rate_max, and their sum (negative: a bound is
crossed).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from hypersonic.params import DEG, DELTA_MAX, DELTA_RATE_MAX, PHI_0
from hypersonic.scenario import SCENARIOS, SEED, Scenario

from orchestrator.errors import OrchestratorError
from orchestrator.outdir import claim, write_text

from .parameter_sets import HEDGING_KAPPA, COMPONENTS, ClimbError, hedging_parameters

# (studies.build and the FMU build step are imported where they are used: a
# campaign's worker processes import this module again as their main module)
BUILD_DIR = Path("build")


def ensure_fmus(build_dir: Path, names=COMPONENTS) -> dict[str, Path]:
    from .build import ensure_fmus as ensure

    return ensure(build_dir, names)

V_BAND = 1.0              # ft/s: "reached V_inf" (the 1 ft/s)
FUEL_LIMITER = {"plant.fuel_limiter": True}
RUNS = ("adaptive", "hedging")


def hedging_fmus(build_dir: Path = BUILD_DIR) -> dict[str, Path]:
    """{instance: FMU} of the hedged climb: the hedging FMU as "guidance"."""
    fmus = ensure_fmus(build_dir, COMPONENTS + ("hedging",))
    return {"plant": fmus["plant"], "controller": fmus["controller"],
            "guidance": fmus["hedging"]}


def run_hedged(out, scenario: Scenario = SEED, *, kappa: float | None = None,
               stop: float | None = None, multipliers=None, extra=None,
               build_dir: Path = BUILD_DIR, keep_going: bool = False, quiet: bool = True,
               record: str = "figures", name: str = "hedged"):
    """The scenario's climb with the hedging FMU in the guidance's place: write
    out/<name>.csv, .parquet, .ssp; return (frame, error text or None)."""
    from orchestrator.system_file import write_system

    from .climb import check_setpoints, simulate_climb

    s = scenario
    stop = s.stop_guided if stop is None else stop
    check_setpoints(s.V0, s.V_inf, s.qbar, s.alpha, s)
    values = hedging_parameters(s, multipliers, extra,
                                kappa=HEDGING_KAPPA if kappa is None else kappa)
    out = Path(out)
    with claim(out):
        ssp = write_system(out, hedging_fmus(build_dir), values, (0.0, stop, s.step), name=name)
        return simulate_climb(ssp, out / f"{name}.csv", stop, s.step, keep_going, quiet, 1,
                              record)


def run_adaptive(out, scenario: Scenario = SEED, *, build_dir: Path = BUILD_DIR,
                 quiet: bool = True):
    """The scenario's guided climb (the adaptive guidance) with the fuel limiter on."""
    from .climb import run_guided

    frame, summary = run_guided(out, scenario=scenario, extra=dict(FUEL_LIMITER),
                                build_dir=build_dir, quiet=quiet, name="adaptive")
    return frame, summary.get("error")


def metrics(frame, scenario: Scenario = SEED, rate_max: float = DELTA_RATE_MAX,
            delta_max: float = DELTA_MAX) -> dict:
    """The comparison's numbers of one run (module docstring)."""
    import numpy as np

    from .sweep import settling_time

    t = frame["time"].to_numpy()
    dt = float(np.median(np.diff(t))) if len(t) > 1 else scenario.step
    cmd = frame["controller.Phi_cmd"].to_numpy()
    ch = frame["plant.Phi_ch"].to_numpy()
    d = np.vstack([frame["controller.delta_c_cmd"].to_numpy(),
                   frame["controller.delta_e_cmd"].to_numpy()])
    rate = np.zeros_like(d)
    rate[:, 1:] = np.diff(d, axis=1) / np.diff(t)
    fuel_bad = (cmd >= ch) | (cmd <= PHI_0)
    pos_bad = np.any(np.abs(d) > delta_max, axis=0)
    rate_bad = np.any(np.abs(rate) > rate_max, axis=0)
    V = frame["plant.V"].to_numpy()
    vt = np.abs(frame["controller.V_tilde"].to_numpy())
    ht = np.abs(frame["controller.h_tilde"].to_numpy())
    late = t >= scenario.assess_from
    m_fuel = float(np.min(np.minimum(ch - cmd, cmd - PHI_0) / (ch - PHI_0)))
    m_pos = float(np.min((delta_max - np.abs(d)) / delta_max))
    m_rate = float(np.min((rate_max - np.abs(rate)) / rate_max))
    applied = frame.get("plant.Phi_applied", frame["plant.Phi"]).to_numpy()
    band = V_BAND / abs(scenario.V_inf - scenario.V0)
    return {
        "end_time": float(t[-1]),
        "choked": bool(frame["plant.choked"].astype(bool).any()),
        # each communication point after the start stands for the step ending there
        "fuel_violation_s": float(np.count_nonzero(fuel_bad[1:]) * dt),
        "surface_violation_s": float(np.count_nonzero((pos_bad | rate_bad)[1:]) * dt),
        "max_abs_delta_c_cmd_deg": float(np.max(np.abs(d[0])) / DEG),
        "max_abs_delta_e_cmd_deg": float(np.max(np.abs(d[1])) / DEG),
        "max_abs_delta_rate_cmd_deg_s": float(np.max(np.abs(rate)) / DEG),
        "time_to_V_inf_s": settling_time(t, V, scenario.V0, scenario.V_inf, band),
        "max_abs_V_tilde": float(np.max(vt)),
        "max_abs_h_tilde": float(np.max(ht)),
        "max_abs_V_tilde_late": float(np.max(vt[late])) if late.any() else math.nan,
        "max_abs_h_tilde_late": float(np.max(ht[late])) if late.any() else math.nan,
        "min_phi_applied_margin": float(np.min(ch - applied)),
        "margin_fuel": m_fuel, "margin_position": m_pos, "margin_rate": m_rate,
        "margin_sum": m_fuel + m_pos + m_rate,
    }


def run_campaigns(out: Path, scenario: Scenario, samples: int, workers: int, kappa: float,
                  build_dir: Path = BUILD_DIR, quiet: bool = True) -> dict:
    """The two campaigns (studies.sweep, the same vehicles): {run: summary}."""
    from .sweep import Campaign, run_campaign

    common = dict(v_initial=scenario.V0, v_final=scenario.V_inf, qbar=scenario.qbar,
                  alpha_deg=scenario.alpha_deg, stop=scenario.stop_guided)
    variant = scenario.vehicle_parameters()
    adaptive = Campaign(guided=True, kappa=scenario.kappa_star,
                        extra={**variant, **FUEL_LIMITER}, **common)
    # the hedging FMU takes the fixed-kappa parameter set; hedge_fuel names it in
    # campaign.json (the guidance FMU has no such parameter: a mix-up is refused)
    hedged = Campaign(guided=False, kappa=kappa,
                      extra={**variant, **FUEL_LIMITER, "controller.applied_inputs": True,
                             "guidance.hedge_fuel": True}, **common)
    fmus = ensure_fmus(build_dir, COMPONENTS + ("hedging",))
    result = {}
    for label, campaign, system in (
            ("adaptive", adaptive, {n: fmus[n] for n in COMPONENTS}),
            ("hedging", hedged, {"plant": fmus["plant"], "controller": fmus["controller"],
                                 "guidance": fmus["hedging"]})):
        table = run_campaign(out / f"campaign-{label}", samples, workers, campaign=campaign,
                             fmus=system, quiet=quiet, figure=False)
        result[label] = campaign_summary(table.iloc[:samples] if len(table) else table,
                                         scenario)
    return result


def campaign_summary(table, scenario: Scenario) -> dict:
    """Counts and extremes of a campaign's rows (studies.sweep's columns)."""
    import numpy as np

    ok = table[table["status"] == "ok"] if len(table) else table
    dt = scenario.step
    cmd_steps = (ok["steps_phi_cmd_above_phi_ch"] + ok["steps_phi_cmd_below_phi0"]) \
        if len(ok) else np.array([0])
    return {
        "samples": int(len(table)),
        "failed": int(len(table) - len(ok)),
        "choked": int(ok["choked"].astype(bool).sum()) if len(ok) else 0,
        "with_fuel_violation": int(np.count_nonzero(cmd_steps)),
        "max_fuel_violation_s": float(np.max(cmd_steps) * dt) if len(ok) else math.nan,
        "min_phi_applied_margin": float(ok["min_phi_margin"].min()) if len(ok) else math.nan,
        "median_settling_time_s": float(ok["settling_time"].median()) if len(ok) else math.nan,
        "max_settling_time_s": float(ok["settling_time"].max()) if len(ok) else math.nan,
        "max_abs_final_V_error": float(ok["final_V_error"].abs().max()) if len(ok) else math.nan,
    }


def hedging_command(args, scenario: Scenario, multipliers, extra,
                    kappa: float | None = None) -> int:
    """`climb --hedging`: the scenario's climb (with the options' set-points) with the
    hedging FMU (kappa: --kappa, else HEDGING_KAPPA), its summary.json
    {"hedged": ...} and table."""
    import dataclasses

    from .climb import run_summary

    if args.no_guidance:
        raise ClimbError("--hedging and --no-guidance exclude each other (--hedging runs "
                         "one climb, with the hedging FMU)")
    kappa = HEDGING_KAPPA if kappa is None else kappa
    scenario = dataclasses.replace(
        scenario, V0=args.v_initial, V_inf=args.v_final, qbar=args.qbar, alpha=args.alpha,
        step=args.step, assess_from=args.assess_from,
        saturate=scenario.saturate and not args.no_saturation)
    frame, error = run_hedged(args.out, scenario, kappa=kappa, stop=args.stop,
                              multipliers=multipliers, extra=extra, build_dir=args.build,
                              keep_going=args.keep_going, quiet=args.quiet, record=args.record)
    summary = {**run_summary(frame, scenario.V_inf, scenario.qbar), **metrics(frame, scenario),
               "error": error,
               "scenario": {"name": scenario.name, "case": "hedged", "kappa": kappa,
                            "stop": args.stop, "step": scenario.step}}
    write_text(Path(args.out) / "summary.json",
               json.dumps({"hedged": summary}, indent=2, default=float) + "\n")
    for label, key, fmt in ROWS:
        print(f"{label:48s} {_cell(fmt, summary.get(key)):>12s}")
    print(f"wrote {args.out}/: hedged.csv, hedged.parquet, hedged.ssp, summary.json")
    if error:
        print(f"error: {error}", file=sys.stderr)
    return 1 if error else 0


# --- the table ---------------------------------------------------------------------
ROWS = (("end time [s]", "end_time", "{:.2f}"), ("choked", "choked", "{}"),
        ("time Phi_cmd >= Phi_ch or <= Phi_0 [s]", "fuel_violation_s", "{:.2f}"),
        ("time delta_cmd or its rate past a limit [s]", "surface_violation_s", "{:.2f}"),
        ("max abs delta_c_cmd [deg]", "max_abs_delta_c_cmd_deg", "{:.2f}"),
        ("max abs delta_e_cmd [deg]", "max_abs_delta_e_cmd_deg", "{:.2f}"),
        ("max abs commanded rate [deg/s]", "max_abs_delta_rate_cmd_deg_s", "{:.2f}"),
        ("time to V_inf (1 ft/s) [s]", "time_to_V_inf_s", "{:.2f}"),
        ("max abs V - V_ref [ft/s]", "max_abs_V_tilde", "{:.3g}"),
        ("max abs h - h_ref [ft]", "max_abs_h_tilde", "{:.3g}"),
        ("max abs V - V_ref after the transient [ft/s]", "max_abs_V_tilde_late", "{:.3g}"),
        ("max abs h - h_ref after the transient [ft]", "max_abs_h_tilde_late", "{:.3g}"),
        ("min Phi_ch - Phi_applied", "min_phi_applied_margin", "{:.4f}"),
        ("fuel margin (relative)", "margin_fuel", "{:.4g}"),
        ("position margin (relative)", "margin_position", "{:.4f}"),
        ("rate margin (relative)", "margin_rate", "{:.4f}"),
        ("sum of the margins", "margin_sum", "{:.4g}"))
CAMPAIGN_ROWS = (("samples", "samples", "{}"), ("failed", "failed", "{}"),
                 ("choked", "choked", "{}"),
                 ("with Phi_cmd >= Phi_ch or <= Phi_0", "with_fuel_violation", "{}"),
                 ("longest such time [s]", "max_fuel_violation_s", "{:.2f}"),
                 ("min Phi_ch - Phi_applied", "min_phi_applied_margin", "{:.4f}"),
                 ("settling time (1%), median [s]", "median_settling_time_s", "{:.2f}"),
                 ("settling time (1%), max [s]", "max_settling_time_s", "{:.2f}"),
                 ("max abs final V - V_inf [ft/s]", "max_abs_final_V_error", "{:.3g}"))
START, END = "<!-- hedging-table:start -->", "<!-- hedging-table:end -->"


def _cell(fmt: str, value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return fmt.format(value)


def table_text(document: dict) -> str:
    """The markdown table of comparison.json's document."""
    s, runs = document["scenario"], document["runs"]
    lines = [f"Scenario `{s['name']}`, fuel limiter on (margin {s['fuel_limiter_margin']:g}), "
             f"actuators {'on' if s['actuators'] else 'off'}; hedging at kappa = "
             f"{s['hedging_kappa']:g} 1/s (the adaptive guidance: kappa_star = "
             f"{s['kappa_star']:g}). Generated by `python -m studies.hedging_compare"
             f"{document['command']}`.", "",
             "| | adaptive guidance | hedging (PCH) |", "|---|---:|---:|"]
    for label, key, fmt in ROWS:
        lines.append(f"| {label} | " + " | ".join(_cell(fmt, runs[r].get(key)) for r in RUNS)
                     + " |")
    c = document.get("campaign")
    if c:
        lines += ["", f"Campaign of {c['adaptive']['samples']} vehicles each (studies.sweep's "
                      f"draws, seed 0, the same vehicles in both):", "",
                  "| | adaptive guidance | hedging (PCH) |", "|---|---:|---:|"]
        for label, key, fmt in CAMPAIGN_ROWS:
            lines.append(f"| {label} | " + " | ".join(_cell(fmt, c[r].get(key)) for r in RUNS)
                         + " |")
    return "\n".join(lines)


def write_table(doc: Path, text: str) -> None:
    """Replace the block between START and END of doc (ClimbError without them)."""
    body = doc.read_text(encoding="utf-8")
    if START not in body or END not in body:
        raise ClimbError(f"{doc} has no {START} ... {END} block for the table")
    head, rest = body.split(START, 1)
    _, tail = rest.split(END, 1)
    write_text(doc, f"{head}{START}\n{text}\n{END}{tail}")


def main(argv=None) -> int:
    from hypersonic.components.plant import FUEL_LIMITER_MARGIN

    p = argparse.ArgumentParser(prog="python -m studies.hedging_compare",
                                description=__doc__.splitlines()[0])
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default=SEED.name)
    p.add_argument("--samples", type=int, default=0, metavar="N",
                   help="vehicles of each campaign (0: the nominal climbs only)")
    p.add_argument("--workers", type=int, default=1, metavar="K")
    p.add_argument("--kappa", type=float, default=HEDGING_KAPPA,
                   help=f"the hedging reference's prefilter gain [1/s] ({HEDGING_KAPPA:g})")
    p.add_argument("--build", type=Path, default=BUILD_DIR)
    p.add_argument("--out", type=Path, default=Path("results") / "hedging")
    p.add_argument("--doc", type=Path, default=None,
                   help="markdown file whose table block is rewritten (e.g. docs/hedging.md)")
    args = p.parse_args(argv)
    if args.samples < 0 or args.workers < 1:
        p.error("--samples must be >= 0 and --workers >= 1")
    if not (math.isfinite(args.kappa) and args.kappa > 0.0):
        p.error(f"--kappa {args.kappa} must be a finite number > 0")
    scenario = SCENARIOS[args.scenario]
    try:
        campaign = None
        # the campaigns first: their worker processes start with this process's
        # sys.path, to which loading an FMU here (the nominal runs) adds the FMU's
        # resources (its bundled copy of the fmus package, without the build step)
        if args.samples:
            try:
                campaign = run_campaigns(args.out, scenario, args.samples, args.workers,
                                         args.kappa, args.build)
            except (OrchestratorError, KeyboardInterrupt):
                raise
            except Exception as e:  # the cluster (dask) cannot start: one line, no traceback
                raise ClimbError(f"the campaigns cannot run: {type(e).__name__}: {e}") from None
        runs = {}
        frame, error = run_adaptive(args.out / "adaptive", scenario, build_dir=args.build)
        runs["adaptive"] = {**metrics(frame, scenario), "error": error}
        frame, error = run_hedged(args.out / "hedging", scenario, kappa=args.kappa,
                                  build_dir=args.build)
        runs["hedging"] = {**metrics(frame, scenario), "error": error}
        document = {"scenario": {"name": scenario.name, "kappa_star": scenario.kappa_star,
                                 "hedging_kappa": args.kappa,
                                 "fuel_limiter_margin": FUEL_LIMITER_MARGIN,
                                 "actuators": bool(scenario.vehicle_parameters().get(
                                     "plant.actuators", False))},
                    "runs": runs, "command": _command(args)}
        if campaign is not None:
            document["campaign"] = campaign
        write_text(args.out / "comparison.json",
                   json.dumps(document, indent=2, default=float) + "\n")
        text = table_text(document)
        print(text)
        if args.doc is not None:
            write_table(args.doc, text)
            print(f"wrote the table into {args.doc}")
    except OrchestratorError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def _command(args) -> str:
    parts = []
    if args.scenario != SEED.name:
        parts.append(f"--scenario {args.scenario}")
    if args.samples:
        parts.append(f"--samples {args.samples}")
    if args.kappa != HEDGING_KAPPA:
        parts.append(f"--kappa {args.kappa:g}")
    return "".join(" " + p for p in parts)


if __name__ == "__main__":
    sys.exit(main())
