"""`python -m studies.hedging_compare`: the adaptive guidance against pseudo-control
hedging (PCH, Johnson and Calise), a baseline from the literature (docs/hedging.md).

    python -m studies.hedging_compare [--scenario seed] [--samples 30] [--workers 1]
                                      [--kappa K] [--out results/hedging] [--doc docs/hedging.md]
    python -m studies.hedging_compare --table-only --out DIR --doc docs/hedging.md

Runs the scenario's climb twice on the same plant, with the engine's fuel
limiter on (plant.fuel_limiter; the scenario's actuators when it has them):
with the adaptive guidance (the guidance FMU, eqs. 6-11) and with the hedging
FMU in the guidance's place (the seed's reference, kappa fixed, hedged; the
controller's adaptive element at the applied inputs: controller.applied_inputs).
Then, with --samples N > 0, the same two over an N-vehicle campaign
(studies.sweep: the same draws, vehicle k the same in both). It writes OUT/
(each run's records and summary, OUT/campaign-adaptive/, OUT/campaign-hedging/,
OUT/comparison.json) and the table between the markers of --doc (the seed's
block `hedging-table`, another scenario's `hedging-NAME`); --table-only writes
the table of an OUT/comparison.json again without running anything. The
campaigns run first: their worker processes start with this process's
sys.path, and the nominal runs load FMUs into it.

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

import numpy as np

from hypersonic.components.plant import FUEL_LIMITER_MARGIN
from hypersonic.scenario import SCENARIOS, SEED, Scenario

from orchestrator.errors import OrchestratorError
from orchestrator.outdir import write_text

from .hedging_run import (BUILD_DIR, FUEL_LIMITER, HEDGING_KAPPA, ROWS, RUNS, _cell,
                          ensure_fmus, metrics, run_hedged)
from .climb import run_guided
from .parameter_sets import COMPONENTS, ClimbError
from .records import RunOptions
from .sweep import Campaign, run_campaign


def adaptive_extra(scenario: Scenario) -> dict[str, object]:
    """The adaptive run's parameters beyond the scenario's guided set: the fuel
    limiter, and the deflection guidance (docs/surfaces.md) on a scenario made for
    it (compare_deflection_guidance: the surfaces scenario)."""
    extra = dict(FUEL_LIMITER)
    if scenario.compare_deflection_guidance:
        extra["guidance.deflection_guidance"] = True
    return extra


def run_adaptive(out, scenario: Scenario = SEED, *, build_dir: Path = BUILD_DIR,
                 quiet: bool = True):
    """The scenario's guided climb (the adaptive guidance) with the fuel limiter on."""
    frame, summary = run_guided(out, scenario=scenario, extra=adaptive_extra(scenario),
                                build_dir=build_dir, quiet=quiet, name="adaptive")
    return frame, summary.get("error")


def run_campaigns(out: Path, scenario: Scenario, samples: int, workers: int, kappa: float,
                  build_dir: Path = BUILD_DIR, quiet: bool = True) -> dict:
    """The two campaigns (studies.sweep, the same vehicles): {run: summary}."""
    common = dict(v_initial=scenario.V0, v_final=scenario.V_inf, qbar=scenario.qbar,
                  alpha_deg=scenario.alpha_deg, stop=scenario.stop_guided)
    variant = scenario.vehicle_parameters()
    adaptive = Campaign(guided=True, kappa=scenario.kappa_star,
                        extra={**variant, **adaptive_extra(scenario)}, **common)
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
        # (sweep's min_phi_margin: of plant.Phi, the plant's input, not Phi_applied)
        "min_phi_applied_margin": float(ok["min_phi_margin"].min()) if len(ok) else math.nan,
        "median_settling_time_s": float(ok["settling_time"].median()) if len(ok) else math.nan,
        "max_settling_time_s": float(ok["settling_time"].max()) if len(ok) else math.nan,
        "max_abs_final_V_error": float(ok["final_V_error"].abs().max()) if len(ok) else math.nan,
    }


# --- the table ---------------------------------------------------------------------
CAMPAIGN_ROWS = (("samples", "samples", "{}"), ("failed", "failed", "{}"),
                 ("choked", "choked", "{}"),
                 ("with Phi_cmd >= Phi_ch or <= Phi_0", "with_fuel_violation", "{}"),
                 ("longest such time [s]", "max_fuel_violation_s", "{:.2f}"),
                 ("min Phi_ch - Phi, the plant's input (before its limiter)",
                  "min_phi_applied_margin", "{:.4f}"),
                 ("settling time (1%), median [s]", "median_settling_time_s", "{:.2f}"),
                 ("settling time (1%), max [s]", "max_settling_time_s", "{:.2f}"),
                 ("max abs final V - V_inf [ft/s]", "max_abs_final_V_error", "{:.3g}"))
def markers(scenario: str) -> tuple[str, str]:
    """The start and end markers of the scenario's table block in the markdown."""
    block = "hedging-table" if scenario == SEED.name else f"hedging-{scenario}"
    return f"<!-- {block}:start -->", f"<!-- {block}:end -->"


def table_text(document: dict) -> str:
    """The markdown table of comparison.json's document."""
    s, runs = document["scenario"], document["runs"]
    lines = [f"Scenario `{s['name']}`, fuel limiter on (margin {s['fuel_limiter_margin']:g}), "
             f"actuators {'on' if s['actuators'] else 'off'}; hedging at kappa = "
             f"{s['hedging_kappa']:g} 1/s (the adaptive guidance: kappa_star = "
             f"{s['kappa_star']:g}); after the transient: t >= "
             f"{SCENARIOS[s['name']].assess_from:g} s. Generated by `python -m "
             f"studies.hedging_compare{document['command']}`.", "",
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


def write_table(doc: Path, text: str, scenario: str = SEED.name) -> None:
    """Replace the scenario's block (markers) of doc (ClimbError without it)."""
    START, END = markers(scenario)
    try:
        body = doc.read_text(encoding="utf-8")
    except OSError as e:
        raise ClimbError(f"cannot read {doc}: {e.strerror or e}") from None
    if START not in body or END not in body:
        raise ClimbError(f"{doc} has no {START} ... {END} block for the table")
    head, rest = body.split(START, 1)
    _, tail = rest.split(END, 1)
    write_text(doc, f"{head}{START}\n{text}\n{END}{tail}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.hedging_compare",
                                description="The adaptive guidance against pseudo-control "
                                            "hedging (PCH), a baseline from the literature "
                                            "(docs/hedging.md).")
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default=SEED.name,
                   help=f"the climb compared (hypersonic.scenario; {SEED.name})")
    p.add_argument("--samples", type=int, default=0, metavar="N",
                   help="vehicles of each campaign (0: the nominal climbs only)")
    p.add_argument("--workers", type=int, default=1, metavar="K",
                   help="worker processes of the campaigns' local Dask cluster (1)")
    p.add_argument("--kappa", type=float, default=HEDGING_KAPPA,
                   help=f"the hedging reference's prefilter gain [1/s] ({HEDGING_KAPPA:g})")
    p.add_argument("--build", type=Path, default=BUILD_DIR,
                   help="folder of the FMUs (default: ./build; built when missing)")
    p.add_argument("--out", type=Path, default=Path("results") / "hedging",
                   help="folder of the runs, the campaigns and comparison.json "
                        "(results/hedging)")
    p.add_argument("--doc", type=Path, default=None,
                   help="markdown file whose table block is rewritten (e.g. docs/hedging.md)")
    p.add_argument("--table-only", action="store_true",
                   help="run nothing: print (and with --doc write) the table of "
                        "OUT/comparison.json")
    args = p.parse_args(argv)
    if args.table_only:
        return table_only(args.out / "comparison.json", args.doc)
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
        frame, error = run_hedged(args.out / "hedging", scenario,
                                  RunOptions(build_dir=args.build), args.kappa)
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
            write_table(args.doc, text, scenario.name)
            print(f"wrote the table into {args.doc}")
    except OrchestratorError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def table_only(path: Path, doc: Path | None) -> int:
    """The table of a comparison.json written before (--table-only)."""
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        text = table_text(document)
        print(text)
        if doc is not None:
            write_table(doc, text, document["scenario"]["name"])
            print(f"wrote the table into {doc}")
    except OSError as e:
        print(f"error: cannot read {path}: {e.strerror or e}", file=sys.stderr)
        return 1
    except (ValueError, KeyError, TypeError) as e:
        print(f"error: {path} is not a comparison of this script ({type(e).__name__}: {e})",
              file=sys.stderr)
        return 1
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
