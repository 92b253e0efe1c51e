"""`python -m studies.actuator_effect`: what the surface actuators change in the
seed's guided climb, how exactly the plant integrates them, and what the fuel
limiter does (issue 15, item 2; writes docs/actuators.md).

    python -m studies.actuator_effect [--out docs] [--stop 300] [--build build]

1. The seed's guided climb (the co-simulation of the three FMUs, as `python -m
   orchestrator climb` runs it) with the plant's actuators off and on
   (`climb --actuators`): the acceptance of each run (no choke, min Phi_ch -
   Phi > 0, min Phi_cmd - Phi_0 > 0, V within 1 ft/s of V_inf at the end) and
   their differences.
2. The integration error of the actuated plant (hypersonic.vehicle.plant.actuated_step)
   on an open-loop manoeuvre that saturates the rate of both surfaces, at the
   plant's substeps against the same scheme at 0.1 ms; the seed's plant (the
   actuators off) on the same commands for comparison.
3. The fuel limiter on the unguided climb (the run that chokes at once without
   it): whether it chokes, and the largest fall of Phi_ch over one step while
   the vehicle is inside Table I (what the margin has to cover).

It writes OUT/actuators.md (the model and the choices, with every figure
measured here) and OUT/actuators.json (the figures).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from hypersonic.components.plant import FUEL_LIMITER_MARGIN, Plant
from hypersonic.params import ACTUATOR_BANDWIDTH, DEG, DELTA_MAX, DELTA_RATE_MAX
from hypersonic.vehicle.plant import H_MAX
from hypersonic.scenario import SEED
from hypersonic.scenario import SURFACES as SURFACES_SCENARIO

from orchestrator.errors import OrchestratorError

from .build import BUILD_DIR
from .climb import DEFLECTION_RUNS, run_guided, run_unguided, surfaces_summary

SURFACES = ("delta_c", "delta_e")

# --- 2. the integration error -------------------------------------------------------
# The manoeuvre (chosen): doublets on both surfaces about the trim, the canard
# +-CANARD, the elevator -+ELEVATOR, each reversal a slew at the rate limit, over
# 1.5 s (the open-loop airframe is unstable in pitch: alpha grows by about 2 deg).
CANARD, ELEVATOR = 3.0 * DEG, 2.5 * DEG
MANOEUVRE_STOP = 1.5           # s
REFERENCE_SUBSTEP = 1e-4       # s, the fine reference
SUBSTEPS = (H_MAX, H_MAX / 2, H_MAX / 4)
ERROR_STATES = ("V", "h", "alpha", "Q", "eta1")
ERROR_UNITS = {"V": "ft/s", "h": "ft", "alpha": "rad", "Q": "rad/s", "eta1": "1"}


def manoeuvre(t: float) -> tuple[float, float]:
    """(canard, elevator) offsets from the trim commanded at t [rad]."""
    dc = CANARD if 0.1 <= t < 0.5 else -CANARD if 0.5 <= t < 0.9 else 0.0
    de = -ELEVATOR if 0.2 <= t < 0.6 else ELEVATOR if 0.6 <= t < 1.0 else 0.0
    return dc, de


def open_loop(substep: float, actuators: bool, step: float = SEED.step) -> np.ndarray:
    """Rows (V, h, alpha, Q, eta1, delta_c_applied, delta_e_applied) after each
    communication step of the plant spec under the manoeuvre."""
    plant = Plant.create({"actuators": actuators, "substep": substep})
    phi, dc0, de0 = plant.trim.u
    rows = []
    for k in range(round(MANOEUVRE_STOP / step)):
        dc, de = manoeuvre(k * step)
        plant.Phi, plant.delta_c, plant.delta_e = phi, dc0 + dc, de0 + de
        plant.step(k * step, step)
        rows.append([getattr(plant, n) for n in ERROR_STATES]
                    + [plant.delta_c_applied, plant.delta_e_applied])
    return np.array(rows)


def integration_error() -> dict:
    """Largest error of each state at each substep against REFERENCE_SUBSTEP, with
    the actuators on and off (same commands), and each state's range."""
    out = {}
    for actuators in (True, False):
        ref = open_loop(REFERENCE_SUBSTEP, actuators)
        errors = {}
        for h in SUBSTEPS:
            e = np.abs(open_loop(h, actuators) - ref).max(axis=0)
            errors[f"{h:g}"] = dict(zip(ERROR_STATES + SURFACES, map(float, e)))
        out["on" if actuators else "off"] = {
            "errors": errors,
            "range": dict(zip(ERROR_STATES + SURFACES, map(float, np.ptp(ref, axis=0)))),
            "max_rate_deg_s": float(np.abs(np.diff(ref[:, 5:], axis=0)).max()
                                    / SEED.step / DEG)}
    return out


# --- 1. the guided climb, actuators off and on --------------------------------------
def climbs(stop: float, build: Path, work: Path) -> dict:
    frames = {}
    for name, actuators, limiter in (("off", False, False), ("on", True, False),
                                     ("limiter", False, True)):
        scenario = dataclasses.replace(SEED, actuators=actuators, fuel_limiter=limiter)
        frame, summary = run_guided(work / name, stop, scenario=scenario, build_dir=build)
        if summary.get("error"):
            raise RuntimeError(f"the guided climb with the actuators {name} failed: "
                               f"{summary['error']}")
        frames[name] = (frame, summary)
    return frames


def acceptance(frame, summary) -> dict:
    return {"choked": bool(summary["choked"]),
            "min_phi_margin": summary["min_phi_margin"],
            "min_phi_margin_time": summary["min_phi_margin_time"],
            "min_phi_cmd_above_phi0": summary["min_phi_cmd_above_phi0"],
            "final_V": summary["final_V"], "final_time": summary["final_time"],
            "final_V_error": summary["final_V"] - SEED.V_inf,
            "climb_over_time": summary.get("climb_over_time"),
            "rho_peak": summary.get("rho_peak"),
            "accepted": bool(not summary["choked"] and summary["min_phi_margin"] > 0.0
                             and summary["min_phi_cmd_above_phi0"] > 0.0
                             and abs(summary["final_V"] - SEED.V_inf) < 1.0)}


# The start transient (chosen): the controller's first commands differ from the trim
# the actuators start at; figures "after START" leave the first second out.
START = 1.0   # s


def rates(frame, step: float) -> dict:
    """Largest |commanded rate| of each surface (the command's change over one
    step) [deg/s] and when, over the run and after START."""
    t = frame["time"].to_numpy()
    out = {}
    for s in SURFACES:
        r = np.abs(np.diff(frame[f"plant.{s}"].to_numpy())) / step
        k = int(np.argmax(r))
        late = t[1:] >= START
        j = int(np.flatnonzero(late)[np.argmax(r[late])])
        out[s] = {"deg_s": float(r[k] / DEG), "time": float(t[k + 1]),
                  "after_start_deg_s": float(r[j] / DEG), "after_start_time": float(t[j + 1])}
    return out


def differences(off, on, step: float) -> dict:
    """The effect of the actuators on the climb: largest differences over the run,
    at the end, the lag of each surface, the commanded and achieved rates."""
    t = on["time"].to_numpy()
    n = min(len(off), len(on))
    d = {}
    for name, column in (("Phi", "plant.Phi"), ("V", "plant.V"), ("h", "plant.h"),
                         ("alpha", "plant.alpha")):
        diff = np.abs(on[column].to_numpy()[:n] - off[column].to_numpy()[:n])
        k = int(np.argmax(diff))
        d[name] = {"max": float(diff[k]), "time": float(t[k]), "final": float(diff[-1])}
    lag = {}
    for s in SURFACES:
        # the command held over the step that ends at t_k (recorded at t_k-1) against
        # the position the actuator reached at t_k
        cmd, pos = on[f"plant.{s}"].to_numpy(), on[f"plant.{s}_applied"].to_numpy()
        gap = np.abs(cmd[:-1] - pos[1:])
        k = int(np.argmax(gap))
        late = t[1:] >= START
        j = int(np.flatnonzero(late)[np.argmax(gap[late])])
        achieved = np.abs(np.diff(pos)) / step
        at_limit = achieved >= DELTA_RATE_MAX * (1.0 - 1e-9)
        lag[s] = {"max_deg": float(gap[k] / DEG), "time": float(t[k + 1]),
                  "after_start_max_deg": float(gap[j] / DEG),
                  "after_start_time": float(t[j + 1]),
                  "max_achieved_rate_deg_s": float(achieved.max() / DEG),
                  "after_start_max_achieved_rate_deg_s": float(achieved[late].max() / DEG),
                  "steps_at_rate_limit": int(np.count_nonzero(at_limit)),
                  "last_step_at_rate_limit": (float(t[1:][at_limit][-1])
                                              if at_limit.any() else None)}
    return {"differences": d, "lag": lag, "commanded_rates": {"off": rates(off, step),
                                                              "on": rates(on, step)}}


# --- 3. the fuel limiter --------------------------------------------------------------
def limiter(build: Path, work: Path) -> dict:
    scenario = dataclasses.replace(SEED, fuel_limiter=True)
    frame, summary = run_unguided(work / "limiter", scenario=scenario, keep_going=True,
                                  build_dir=build)
    inside = frame["plant.in_envelope"].to_numpy().astype(bool)
    left = int(np.argmin(inside)) if not inside.all() else len(frame)
    part = frame.iloc[:left]
    ch, applied = part["plant.Phi_ch"].to_numpy(), part["plant.Phi_applied"].to_numpy()
    choked = frame["plant.choked"].to_numpy().astype(bool)
    return {"left_table_I_at": None if left == len(frame) else float(frame["time"].iloc[left]),
            "end_time": float(frame["time"].iloc[-1]), "error": summary.get("error"),
            "choked_inside_table_I": bool(choked[:left].any()),
            "first_choke": None if not choked.any() else float(frame["time"][choked].iloc[0]),
            "max_phi_ch_fall_per_step": float(max(0.0, -np.diff(ch).min())) if left > 1 else None,
            "min_margin_end_of_step": float((ch[1:] - applied[1:]).min()) if left > 1 else None,
            "limited_steps": int(np.count_nonzero(
                applied[1:] < part["plant.Phi"].to_numpy()[:-1]))}


# --- 4. the surfaces scenario with the actuators ------------------------------------------
def surfaces(stop: float, build: Path, work: Path) -> dict:
    """The surfaces scenario (hypersonic.scenario.SURFACES) with the plant's actuators
    on, without and with the deflection guidance, as `climb --scenario surfaces
    --actuators` runs it: the surface figures on the commands (studies.climb.
    surfaces_summary) and what the actuators then deliver."""
    scenario = dataclasses.replace(SURFACES_SCENARIO, actuators=True)
    out = {}
    for name, on in DEFLECTION_RUNS:
        frame, summary = run_guided(work / f"surfaces-{name}", stop, scenario=scenario,
                                    build_dir=build, keep_going=False,
                                    extra={"guidance.deflection_guidance": on}, name=name)
        numbers = surfaces_summary(frame)
        applied = {sname: float(np.abs(frame[f"plant.{sname}_applied"].to_numpy()).max() / DEG)
                   for sname in SURFACES}
        out[name] = {
            "choked": bool(summary["choked"]), "choke_time": summary.get("choke_time"),
            "final_time": summary["final_time"], "final_V": summary["final_V"],
            "min_phi_margin": summary["min_phi_margin"],
            "min_phi_cmd_above_phi0": summary["min_phi_cmd_above_phi0"],
            "error": summary.get("error"),
            **{k: numbers[k] for k in ("max_abs_delta_c_deg", "max_abs_delta_e_deg",
                                       "max_abs_delta_rate_deg_s", "saturated_time_s")},
            "max_abs_applied_deg": applied}
    return out


# --- the page ---------------------------------------------------------------------------
def markdown(r: dict, command: str) -> str:
    e, c, lim = r["integration"], r["climb"], r["limiter"]
    acc = c["acceptance"]
    eff = c["effect"]
    lines = [
        "# Surface actuators and the fuel limiter (issue 15, item 2)",
        "",
        f"Generated by `{command}` (studies/actuator_effect.py); every figure below is "
        "measured by it. The data: actuators.json.",
        "",
        "## The model",
        "",
        "Each surface follows its command through a first-order lag with position and "
        "rate saturation (hypersonic/vehicle/actuator.py):",
        "",
        "    d(delta)/dt = sat_R(omega_a (sat_P(delta_cmd) - delta)),   |delta| <= P",
        "",
        f"with omega_a = ACTUATOR_BANDWIDTH = {ACTUATOR_BANDWIDTH:g} rad/s, R = "
        f"DELTA_RATE_MAX = {DELTA_RATE_MAX / DEG:g} deg/s, P = DELTA_MAX = "
        f"{DELTA_MAX / DEG:g} deg (hypersonic/params.py, which says why: P is Table I's; R "
        "and omega_a are chosen, no source we have gives them for this vehicle). The rate "
        f"limit acts while |sat_P(delta_cmd) - delta| > R / omega_a = "
        f"{DELTA_RATE_MAX / ACTUATOR_BANDWIDTH / DEG:.3f} deg.",
        "",
        "**Where: in the plant** (parameter `actuators`, default false), not in an FMU "
        "of its own between controller and plant. An actuator FMU would make the "
        "result depend on the master's schedule (a Jacobi master, as ecos and "
        "libcosim are, hands its output to the plant a communication step later, and "
        "so does a Gauss-Seidel master unless it steps the actuator between the "
        "controller and the plant), and the plant would receive the position as a "
        "staircase held over each step; "
        "in the plant the lag and the rate limit act within the step, and no host's "
        "schedule changes them. The actuator positions are plant state (`actuator`, "
        "in `state_names`, so in the FMU state) and start at the trim deflections.",
        "",
        "**Ports** of the plant (hypersonic/components/plant.py):",
        "",
        "| port | kind | unit | meaning |",
        "|---|---|---|---|",
        "| `actuators` | parameter, Boolean | | false (default): the paper's plant |",
        f"| `actuator_bandwidth` | parameter | rad/s | omega_a ({ACTUATOR_BANDWIDTH:g}) |",
        f"| `delta_rate_max` | parameter | rad/s | R ({DELTA_RATE_MAX:.6g}) |",
        f"| `delta_max` | parameter | rad | P ({DELTA_MAX:.6g}) |",
        "| `fuel_limiter` | parameter, Boolean | | false (default): no limiter |",
        f"| `fuel_limiter_margin` | parameter | 1 | {FUEL_LIMITER_MARGIN:g} (below) |",
        "| `Phi_applied` | output | 1 | Phi the engine applied over the last step |",
        "| `delta_c_applied`, `delta_e_applied` | output | rad | the deflection the "
        "vehicle has at t_x (the actuator's position) |",
        "",
        "With both options off the applied values are the inputs the plant held over "
        "its last step, and every result is the paper's plant's bit for bit (the plant "
        "steps through the unchanged path; tests/test_actuator.py). In a recorded "
        "frame the input columns at t_k are the values set at t_k for the next step "
        "(the master records a connection's value), so `X_applied` at t_k equals the "
        "input `X` of the row before; before the first step they are the inputs as "
        "the plant had them at initialisation.",
        "",
        "`python -m orchestrator climb --actuators` runs any scenario with the "
        "actuators on (Scenario.actuators; Scenario.fuel_limiter likewise, through "
        "Scenario.vehicle_parameters()).",
        "",
        "## Integration",
        "",
        "For a command held over an interval the lag has a closed-form piecewise "
        "solution: a slew at +-R until |e| = R / omega_a, then e decays as "
        "exp(-omega_a t), with e = sat_P(delta_cmd) - delta. hypersonic.vehicle.actuator.advance "
        "integrates it exactly, with the exact mean of delta over the interval. The "
        "plant's step is cut into the same equal sub-intervals as its substeps "
        "(<= `substep`, 10 ms by default); over each the actuators advance exactly and "
        "the vehicle takes one substep of hypersonic.vehicle.plant.held_input_step with each "
        "deflection held at its mean over it (hypersonic.vehicle.plant.actuated_step). The "
        "deflections enter eq. (1) linearly but for the deflection drag, so holding the "
        "mean keeps the integral of each deflection over the sub-interval exact; the scheme is of order 2 in "
        "the substep (the vehicle's own RK4 is of order 4). The position limit holds "
        "exactly (delta moves monotonically from its start towards sat_P(delta_cmd)), "
        "and so does the rate limit (the slew is at R, the exponential is slower).",
        "",
        f"Its error, on an open-loop manoeuvre from the paper's initial trim: doublets "
        f"of +-{CANARD / DEG:g} deg on the canard and -+{ELEVATOR / DEG:g} deg on the "
        f"elevator over {MANOEUVRE_STOP:g} s, "
        "every reversal a slew at the rate limit (largest rate "
        f"{e['on']['max_rate_deg_s']:.1f} deg/s), 0.02 s communication steps, against "
        f"the same scheme at {REFERENCE_SUBSTEP * 1e3:g} ms substeps; the paper's plant "
        "(actuators off) on the same commands for comparison:",
        "",
        "| substep | actuators | " + " | ".join(
            f"max error {s} [{ERROR_UNITS[s]}]" for s in ERROR_STATES) + " |",
        "|---|---|" + "---|" * len(ERROR_STATES),
    ]
    for h in SUBSTEPS:
        for mode in ("on", "off"):
            err = e[mode]["errors"][f"{h:g}"]
            lines.append(f"| {h * 1e3:g} ms | {mode} | " + " | ".join(
                f"{err[s]:.2g}" for s in ERROR_STATES) + " |")
    rng = e["on"]["range"]
    err10 = e["on"]["errors"][f"{H_MAX:g}"]
    halved = [e["on"]["errors"][f"{a:g}"]["alpha"] / e["on"]["errors"][f"{b:g}"]["alpha"]
              for a, b in zip(SUBSTEPS, SUBSTEPS[1:])]
    lines += [
        "| range of the motion | on | " + " | ".join(f"{rng[s]:.3g}" for s in ERROR_STATES)
        + " |",
        "",
        f"At the default substep ({H_MAX * 1e3:g} ms) the error is "
        f"{err10['alpha'] / rng['alpha']:.1e} of alpha's excursion and "
        f"{err10['eta1'] / rng['eta1']:.1e} of eta1's; alpha's falls by "
        + " and ".join(f"{q:.2f}" for q in halved) + " over the halvings (order 2). The actuator positions themselves agree with the reference to "
        f"{max(err10['delta_c'], err10['delta_e']):.1e} rad (rounding).",
        "",
        "## The fuel limiter",
        "",
        "Option `fuel_limiter` (default false): the engine's fuel control applies "
        "Phi clamped to [Phi_0, Phi_ch(alpha, qbar, V) - margin] over each step, "
        "Phi_ch from the plant's choking model at the state at the step's start "
        "(where Phi_ch - margin < Phi_0 the upper bound wins: the vehicle does not "
        "choke). `Phi_applied` is what it applied, `choked` compares it with Phi_ch at "
        f"the step's end. The margin, chosen: **{FUEL_LIMITER_MARGIN:g}**. It is below "
        "the paper's guided climb's smallest margin (0.0561, docs/guidance.md), so the "
        "limiter leaves that climb alone (with the limiter on it clamped Phi on "
        f"{lim['guided_climb']['limited_steps']} steps, and V differs from the run "
        f"without it by at most {lim['guided_climb']['max_abs_dV']:.3g} ft/s), and it "
        "covers the fall of Phi_ch over one "
        "step: on the unguided climb with the limiter on (the run that chokes at once "
        "without it, `climb --no-guidance --set plant.fuel_limiter=true --keep-going`), "
        f"Phi_ch fell by at most {lim['max_phi_ch_fall_per_step']:.4f} over one step "
        "while the vehicle was inside Table I, and the smallest Phi_ch - Phi_applied at "
        f"a step's end was {lim['min_margin_end_of_step']:.4f} "
        f"(limited on {lim['limited_steps']} steps; choked inside Table I: "
        f"{'yes' if lim['choked_inside_table_I'] else 'no'}).",
        "",
        f"That run does not survive: with Phi held below its command, and the elevator "
        f"at its limit, the unguided loop departs in pitch; it leaves Table I at "
        f"t = {lim['left_table_I_at']} s and the model's domain at "
        f"{lim['end_time']:.2f} s (a choke is then reported at "
        f"{lim['first_choke']} s, outside Table I, where Phi_ch collapses within a step). "
        "The limiter is a limited input for a hedging law to hedge against, not a "
        "guidance.",
        "",
        "## The paper's guided climb with the actuators",
        "",
        f"The co-simulation of the three FMUs over {r['stop']:g} s, as `python -m "
        "orchestrator climb` (actuators off) and `climb --actuators` run it.",
        "",
        "| | actuators off | actuators on |",
        "|---|---|---|",
        f"| choked | {acc['off']['choked']} | {acc['on']['choked']} |",
        f"| min Phi_ch - Phi | {acc['off']['min_phi_margin']:.4f} (at "
        f"{acc['off']['min_phi_margin_time']:.2f} s) | {acc['on']['min_phi_margin']:.4f} "
        f"(at {acc['on']['min_phi_margin_time']:.2f} s) |",
        f"| min Phi_cmd - Phi_0 | {acc['off']['min_phi_cmd_above_phi0']:.4f} | "
        f"{acc['on']['min_phi_cmd_above_phi0']:.4f} |",
        f"| V({acc['off']['final_time']:g} s) - {SEED.V_inf:g} [ft/s] | "
        f"{acc['off']['final_V_error']:.3g} | {acc['on']['final_V_error']:.3g} |",
        f"| climb over (V within 1 ft/s) [s] | {acc['off']['climb_over_time']} | "
        f"{acc['on']['climb_over_time']} |",
        f"| peak rho | {acc['off']['rho_peak']:.4f} | {acc['on']['rho_peak']:.4f} |",
        f"| acceptance holds | {acc['off']['accepted']} | {acc['on']['accepted']} |",
    ]
    for s in SURFACES:
        off, on = eff["commanded_rates"]["off"][s], eff["commanded_rates"]["on"][s]
        lines.append(f"| largest commanded {s} rate [deg/s] | {off['deg_s']:.2f} (at "
                     f"{off['time']:.2f} s) | {on['deg_s']:.2f} (at {on['time']:.2f} s) |")
        lines.append(f"| the same after {START:g} s | {off['after_start_deg_s']:.2f} (at "
                     f"{off['after_start_time']:.2f} s) | {on['after_start_deg_s']:.2f} (at "
                     f"{on['after_start_time']:.2f} s) |")
    d = eff["differences"]
    lines += [
        "",
        "The differences (actuators on minus off), largest over the run and at its end:",
        "",
        "| signal | max abs difference | at [s] | at the end |",
        "|---|---|---|---|",
        f"| Phi | {d['Phi']['max']:.3g} | {d['Phi']['time']:.2f} | {d['Phi']['final']:.3g} |",
        f"| V [ft/s] | {d['V']['max']:.3g} | {d['V']['time']:.2f} | {d['V']['final']:.3g} |",
        f"| h [ft] | {d['h']['max']:.3g} | {d['h']['time']:.2f} | {d['h']['final']:.3g} |",
        f"| alpha [deg] | {d['alpha']['max'] / DEG:.3g} | {d['alpha']['time']:.2f} | "
        f"{d['alpha']['final'] / DEG:.3g} |",
        "",
        "The lag of each surface with the actuators on: the command held over a step "
        "against the position reached at its end, and the largest rate achieved:",
        "",
        "| surface | max abs(delta_cmd - delta_applied) [deg] | at [s] | "
        f"the same after {START:g} s [deg] | at [s] | largest achieved rate [deg/s] | "
        f"after {START:g} s | steps at the rate limit | the last ends at [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in SURFACES:
        g = eff["lag"][s]
        lines.append(f"| {s} | {g['max_deg']:.3g} | {g['time']:.2f} | "
                     f"{g['after_start_max_deg']:.3g} | {g['after_start_time']:.2f} | "
                     f"{g['max_achieved_rate_deg_s']:.2f} | "
                     f"{g['after_start_max_achieved_rate_deg_s']:.2f} | "
                     f"{g['steps_at_rate_limit']} | {g['last_step_at_rate_limit']} |")
    lines += [
        "",
        "Before the first step the actuators are at the trim, and the controller's "
        "first commands differ from it: the start is where the lag is largest. The "
        f"rate limit is {DELTA_RATE_MAX / DEG:g} deg/s.",
        "",
    ]
    lines += surfaces_markdown(r["surfaces"], r["stop"])
    return "\n".join(lines)


def surfaces_markdown(surf: dict, stop: float) -> list[str]:
    """Section: the surfaces scenario (docs/surfaces.md) with the actuators on."""
    w, g = surf["without_deflection_guidance"], surf["with_deflection_guidance"]

    def ended(x):
        return (f"choked at {x['choke_time']:.2f} s" if x["choked"]
                else f"no choke, t = {x['final_time']:g} s")

    rows = [
        ("run", ended(w), ended(g)),
        ("V at the end [ft/s]", f"{w['final_V']:.2f}", f"{g['final_V']:.2f}"),
        ("min Phi_ch - Phi", f"{w['min_phi_margin']:.4f}", f"{g['min_phi_margin']:.4f}"),
        ("min Phi_cmd - Phi_0", f"{w['min_phi_cmd_above_phi0']:.4f}",
         f"{g['min_phi_cmd_above_phi0']:.4f}"),
        ("max abs commanded delta_c [deg]", f"{w['max_abs_delta_c_deg']:.2f}",
         f"{g['max_abs_delta_c_deg']:.2f}"),
        ("max abs commanded delta_e [deg]", f"{w['max_abs_delta_e_deg']:.2f}",
         f"{g['max_abs_delta_e_deg']:.2f}"),
        ("max abs commanded rate [deg/s]", f"{w['max_abs_delta_rate_deg_s']:.2f}",
         f"{g['max_abs_delta_rate_deg_s']:.2f}"),
        ("saturated_time_s (commands)", f"{w['saturated_time_s']:.2f}",
         f"{g['saturated_time_s']:.2f}"),
    ] + [(f"max abs applied {s} [deg]", f"{w['max_abs_applied_deg'][s]:.2f}",
          f"{g['max_abs_applied_deg'][s]:.2f}") for s in SURFACES]
    lines = [
        "## The surfaces scenario with the actuators",
        "",
        "`python -m orchestrator climb --scenario surfaces --actuators`: the manoeuvre "
        "of docs/surfaces.md (the paper's climb with the dynamic pressure going from "
        f"{SURFACES_SCENARIO.qbar0:g} to {SURFACES_SCENARIO.qbar:g} psf) with the surfaces "
        f"behind their actuators, over {stop:g} s. The surface figures are on the controller's commands, as in "
        "docs/surfaces.md; the applied ones are the actuators' positions.",
        "",
        "| | without the deflection guidance | with it |",
        "|---|---|---|",
    ] + [f"| {a} | {b} | {c} |" for a, b, c in rows] + [""]
    held = (not g["choked"] and g["saturated_time_s"] == 0.0 and g["min_phi_margin"] > 0.0)
    if w["choked"] and held:
        lines += ["Without the deflection guidance the commands leave their limits, the "
                  "actuators cannot follow them, and the climb is lost (it chokes): with "
                  "actuators the saturation of docs/surfaces.md becomes a loss of the "
                  "vehicle. With the deflection guidance the commands stay inside both "
                  "limits and the climb completes without choking.", ""]
    elif held:
        lines += ["With the deflection guidance the commands stay inside both limits and "
                  "the climb completes without choking.", ""]
    else:
        lines += ["**With the deflection guidance the acceptance does not hold here** "
                  "(see the table).", ""]
    return lines


def study(stop: float, build: Path) -> dict:
    with tempfile.TemporaryDirectory(prefix="actuator-effect-") as tmp:
        work = Path(tmp)
        runs = climbs(stop, build, work)
        lim = limiter(build, work)
        surf = surfaces(stop, build, work)
    (off, s_off), (on, s_on) = runs["off"], runs["on"]
    guarded = runs["limiter"][0]
    lim["guided_climb"] = {
        "limited_steps": int(np.count_nonzero(guarded["plant.Phi_applied"].to_numpy()[1:]
                                              != guarded["plant.Phi"].to_numpy()[:-1])),
        "max_abs_dV": float(np.abs(guarded["plant.V"].to_numpy()
                                   - off["plant.V"].to_numpy()).max())}
    return {"stop": stop,
            "climb": {"acceptance": {"off": acceptance(off, s_off), "on": acceptance(on, s_on)},
                      "effect": differences(off, on, SEED.step)},
            "limiter": lim, "surfaces": surf,
            "integration": integration_error()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.actuator_effect",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs"),
                        help="folder of actuators.md and actuators.json (docs)")
    parser.add_argument("--stop", type=float, default=SEED.stop_guided,
                        help=f"stop time of the guided climbs [s] ({SEED.stop_guided:g})")
    parser.add_argument("--build", type=Path, default=BUILD_DIR,
                        help="folder of the FMUs (default: ./build; built when missing)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.stop) and args.stop >= 10 * SEED.step):
        print(f"error: --stop {args.stop} must be a finite number >= {10 * SEED.step:g} s",
              file=sys.stderr)
        return 2
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"error: cannot create {args.out}: {e}", file=sys.stderr)
        return 1
    try:
        result = study(args.stop, args.build)
    except (OrchestratorError, RuntimeError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    command = "python -m studies.actuator_effect" + (
        f" --stop {args.stop:g}" if args.stop != SEED.stop_guided else "")
    (args.out / "actuators.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    (args.out / "actuators.md").write_text(markdown(result, command))
    print(f"wrote {args.out}/actuators.md, {args.out}/actuators.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
