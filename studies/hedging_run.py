"""The hedged climb: the scenario's climb with the hedging FMU in the guidance's
place (pseudo-control hedging, Johnson and Calise: docs/hedging.md), and the
numbers the comparison with the adaptive guidance reads (metrics).

`python -m orchestrator climb --hedging` runs it (studies.climb calls
hedged_climb); `python -m studies.hedging_compare` compares it with the
adaptive guidance. The run: plant + controller + the hedging FMU as the
instance "guidance", the parameter set of studies.parameter_sets.
hedging_parameters (the fixed-kappa set at HEDGING_KAPPA, the plant's fuel
limiter, the controller at the applied inputs, the scenario's actuators).
This module imports neither studies.climb nor studies.sweep (they import it or
its users: the layers have no cycle).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hypersonic.params import DEG, DELTA_MAX, DELTA_RATE_MAX, PHI_0
from hypersonic.scenario import SEED, Scenario

from orchestrator.outdir import claim
from orchestrator.system_file import write_system

from .build import ensure_fmus as ensure
from .parameter_sets import COMPONENTS, HEDGING_KAPPA, hedging_parameters
from .records import RunOptions, simulate_record

V_BAND = 1.0              # ft/s: "reached V_inf" (the 1 ft/s)
FUEL_LIMITER = {"plant.fuel_limiter": True}
RUNS = ("adaptive", "hedging")
# the hedged run's CSV (--record all: every column; the Parquet always has every one)
CSV_COLUMNS = ("time", "plant.V", "plant.h", "plant.alpha", "plant.Phi_applied", "plant.Phi_ch",
               "plant.delta_c_applied", "plant.delta_e_applied", "plant.choked",
               "controller.Phi_cmd", "controller.delta_c_cmd", "controller.delta_e_cmd",
               "controller.V_tilde", "controller.h_tilde", "guidance.V_ref", "guidance.h_ref",
               "guidance.alpha_ref", "guidance.nu_V", "guidance.nu_gamma", "guidance.nu_Q")

BUILD_DIR = Path("build")


def ensure_fmus(build_dir: Path, names=COMPONENTS) -> dict[str, Path]:
    return ensure(build_dir, names)


def hedging_fmus(build_dir: Path = BUILD_DIR) -> dict[str, Path]:
    """{instance: FMU} of the hedged climb: the hedging FMU as "guidance"."""
    fmus = ensure_fmus(build_dir, COMPONENTS + ("hedging",))
    return {"plant": fmus["plant"], "controller": fmus["controller"],
            "guidance": fmus["hedging"]}


def run_hedged(out, scenario: Scenario = SEED, options: RunOptions = RunOptions(),
               kappa: float | None = None):
    """The scenario's climb to its stop_guided with the hedging FMU in the
    guidance's place, at the prefilter gain kappa (else HEDGING_KAPPA): write
    out/<name>.csv, .parquet, .ssp (name: options.name, else "hedged"); return
    (frame, error text or None). A run that fails part-way returns (and writes)
    its results so far. Of the options, `guidance` has no use here (there is no
    guidance FMU); fmus replace the hedged climb's components by instance."""
    s = scenario
    name = options.name or "hedged"
    values = hedging_parameters(s, options.multipliers, options.extra,
                                kappa=HEDGING_KAPPA if kappa is None else kappa)
    fmus = {**hedging_fmus(options.build_dir or BUILD_DIR), **(options.fmus or {})}
    out = Path(out)
    with claim(out):
        ssp = write_system(out, fmus, values, (0.0, s.stop_guided, s.step), name=name)
        return simulate_record(ssp, out / f"{name}.csv", CSV_COLUMNS, s.stop_guided, s.step,
                               options.keep_going, options.quiet, options.record_every,
                               options.record)


def settling_time(t, V, v_final: float, band: float) -> float:
    """First time after which |V - v_final| <= band for good; NaN when the last
    point is outside."""
    outside = np.flatnonzero(np.abs(np.asarray(V) - v_final) > band)
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.nan
    return float(t[outside[-1] + 1])


def metrics(frame, scenario: Scenario = SEED, rate_max: float = DELTA_RATE_MAX,
            delta_max: float = DELTA_MAX) -> dict:
    """The comparison's numbers of one run (defined in studies.hedging_compare's
    docstring), from its results."""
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
    applied = frame["plant.Phi_applied" if "plant.Phi_applied" in frame
                    else "plant.Phi"].to_numpy()
    return {
        "end_time": float(t[-1]),
        "choked": bool(frame["plant.choked"].astype(bool).any()),
        # each communication point after the start stands for the step ending there
        "fuel_violation_s": float(np.count_nonzero(fuel_bad[1:]) * dt),
        "surface_violation_s": float(np.count_nonzero((pos_bad | rate_bad)[1:]) * dt),
        "max_abs_delta_c_cmd_deg": float(np.max(np.abs(d[0])) / DEG),
        "max_abs_delta_e_cmd_deg": float(np.max(np.abs(d[1])) / DEG),
        "max_abs_delta_rate_cmd_deg_s": float(np.max(np.abs(rate)) / DEG),
        "time_to_V_inf_s": settling_time(t, V, scenario.V_inf, V_BAND),
        "max_abs_V_tilde": float(np.max(vt)),
        "max_abs_h_tilde": float(np.max(ht)),
        "max_abs_V_tilde_late": float(np.max(vt[late])) if late.any() else math.nan,
        "max_abs_h_tilde_late": float(np.max(ht[late])) if late.any() else math.nan,
        "min_phi_applied_margin": float(np.min(ch - applied)),
        "margin_fuel": m_fuel, "margin_position": m_pos, "margin_rate": m_rate,
        "margin_sum": m_fuel + m_pos + m_rate,
    }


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

def _cell(fmt: str, value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return fmt.format(value)


def hedged_climb(scenario: Scenario, out, options: RunOptions = RunOptions(),
                 kappa: float | None = None):
    """`climb --hedging`: the scenario's climb (the command's, its options over
    the named one's fields) to its stop_guided, run with the hedging FMU at the
    prefilter gain kappa (--kappa, else HEDGING_KAPPA) and the options'
    multipliers, extra, build folder and recording. Returns (frame, summary:
    metrics, error, scenario)."""
    kappa = HEDGING_KAPPA if kappa is None else kappa
    frame, error = run_hedged(out, scenario, options, kappa)
    summary = {**metrics(frame, scenario), "error": error,
               "scenario": {"name": scenario.name, "case": "hedged", "kappa": kappa,
                            "stop": scenario.stop_guided, "step": scenario.step,
                            "saturate": scenario.saturate}}
    return frame, summary


def hedged_table(summary: dict) -> str:
    """The comparison's rows of one run (plain text)."""
    return "\n".join(f"{label:48s} {_cell(fmt, summary.get(key)):>12s}"
                     for label, key, fmt in ROWS)
