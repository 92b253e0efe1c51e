"""The numbers of one climb run from its frame: run_summary (each run's
summary.json) and summarize (the unguided run's choke, tracking, input and
estimate bounds)."""
from __future__ import annotations

import numpy as np

from hypersonic.vehicle.atmosphere import altitude
from hypersonic.laws.controller import DEFAULT_EPS, DEFAULT_WIDTH, NOMINAL, box_around, box_bounds
from hypersonic.laws.design_model import THETA1, THETA2, THETA3
from hypersonic.params import DEG, ENVELOPE, PHI_0


TABLE_I_INPUTS = ("Phi", "delta_c", "delta_e")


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


# --- the unguided run's summary ---------------------------------------------------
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
            # the first record at or after the event; with --record-every the run can
            # stop (at the event) between records: then the last record
            after = frame[frame["time"] >= event["time"] - 1e-12]
            row = after.iloc[0] if len(after) else frame.iloc[-1]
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
