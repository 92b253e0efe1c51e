"""The surfaces scenario (hypersonic.scenario.SURFACES): the guided climb without
and with the deflection guidance, and the surface numbers of each run."""
from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np

from hypersonic.params import DEG, DELTA_MAX, DELTA_RATE_MAX
from hypersonic.scenario import Scenario

from orchestrator.outdir import write_text

from ..figures import surfaces_figures
from ..records import RunOptions

from .runs import run
from .tables import TABLE_ROWS, summary_table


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
