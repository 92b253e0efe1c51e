"""Issue 20's margin table: the sampled-data loop's distance of law (3)'s Phi_cmd
to Phi_0 against the continuous-time design's, for the same vehicle.

The paper's Proposition 4.1 is a continuous-time claim (Phi_0 < Phi < Phi_ch for
every vehicle in Theta); the co-simulation samples it. For a vehicle of a
campaign, this module measures

- the continuous-time loop's margin: hypersonic.closed_loop.ContinuousLoop
  (the three components' laws as one ODE, LSODA), min over t of
  Phi_cmd - Phi_0 and Phi_ch - Phi_cmd, sampled on the co-simulation's grid, the
  integration ended by an event where Phi_cmd reaches a bound (the barrier of
  law (10) is undefined beyond it, and the solver stalls there): such a vehicle's
  continuous margin is 0 at that time;
- the sampled-data loop's margins: the co-simulation of the vehicle's climb
  (studies.sweep.run_sample, the campaign's own run) under plant-first
  Gauss-Seidel and Jacobi at the campaign's step.

The vehicles: the COUNT samples of a Jacobi campaign (`orchestrator sweep
--jacobi`) with the smallest min Phi_cmd - Phi_0, and the nominal vehicle.

    python -m studies.margins /work/camp/j1000 --docs docs/guidance.md

writes the table into docs/guidance.md between its `margins` markers and
every figure to docs/margins.json (tests/test_margins.py reruns them, -m slow).
"""
from __future__ import annotations

import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

from scipy.integrate import LSODA

from hypersonic.closed_loop import ContinuousLoop
from hypersonic.params import PHI_0
from hypersonic.scenario import SEED

from . import climb
from .campaign_table import CampaignTable
from .generated import run_study, study_parser
from .sweep import Campaign, SampleTask, draw_multipliers, run_sample, sample_values

# A stall (chosen): STALL_STEPS accepted steps in a row, each shorter than
# STALL_STEP, cover less than a millisecond: LSODA has met the barrier's
# singularity and would creep on without end. MAX_STEPS is a backstop, several
# times what the nominal 400 s climb takes (the table gives each run's count).
STALL_STEP, STALL_STEPS, MAX_STEPS = 1e-7, 5000, 500_000
# LSODA's relative tolerance (chosen: the continuous reference); the
# table states it and a slow test checks the margins move little at 1e-8.
RTOL = 1e-6


@dataclass(frozen=True)
class ContinuousMargin:
    above_phi0: float          # min Phi_cmd - Phi_0 over [0, end_time]
    below_phi_ch: float        # min Phi_ch - Phi_cmd
    end_time: float            # stop, or where the solver failed
    failure: str               # why it ended before stop, else ""
    steps: int                 # LSODA's accepted steps


def vehicle_values(multipliers: dict[str, float] | None,
                   settings: dict | None = None) -> dict[str, object]:
    """The parameter set a campaign's sample flies (studies.sweep.sample_values)
    for these coefficient multipliers; settings: the campaign.json's (default:
    the seed's guided climb, as `sweep` runs it)."""
    return sample_values(campaign_of(settings or {}), multipliers)


def campaign_of(settings: dict) -> Campaign:
    """The Campaign of a campaign.json's settings (fields it lacks: the defaults)."""
    known = {k: v for k, v in settings.items() if k in Campaign.__dataclass_fields__}
    for k in ("groups", "coefficients"):
        if k in known:
            known[k] = tuple(known[k])
    return Campaign(**known)


def continuous_margin(multipliers: dict[str, float] | None, stop: float, grid: float = 0.02,
                      rtol: float = RTOL, max_steps: int = MAX_STEPS,
                      settings: dict | None = None) -> ContinuousMargin:
    """The continuous-time loop's margins for one vehicle: the minima over the grid
    t_k = k grid (the solver's interpolant) and over the solver's own accepted
    points, which it places densely where the loop moves fast (next to a bound).

    The integration ends at stop, where the solver fails, where it stalls (next
    to the barrier's singularity LSODA's steps shrink without end: STALL_STEPS),
    or after max_steps steps; end_time and failure say which."""
    loop = ContinuousLoop(vehicle_values(multipliers, settings))

    def distances(z):
        ev = loop.evaluate(z)
        phi_cmd, phi_ch = ev[6].Phi_cmd, ev[7].phi_ch
        return phi_cmd - PHI_0, phi_ch - phi_cmd

    n = int(round(stop / grid))
    solver = LSODA(loop.rhs, 0.0, loop.initial_state(), n * grid, rtol=rtol,
                   atol=loop.tolerances(rtol))
    above, below = distances(solver.y)
    k, failure, steps, short = 1, "", 0, 0
    while solver.status == "running":
        message = solver.step()
        steps += 1
        if solver.status == "failed":
            failure = f"LSODA failed at t = {solver.t:.6f} s: {message}"
            break
        a, b = distances(solver.y)
        above, below = min(above, a), min(below, b)
        if k <= n and k * grid <= solver.t:
            interpolant = solver.dense_output()
            while k <= n and k * grid <= solver.t:
                a, b = distances(interpolant(k * grid))
                above, below = min(above, a), min(below, b)
                k += 1
        short = short + 1 if solver.step_size < STALL_STEP else 0
        if solver.status == "running" and (short >= STALL_STEPS or steps >= max_steps):
            failure = (f"stalled at t = {solver.t:.6f} s ({short} steps in a row shorter "
                       f"than {STALL_STEP:g} s)" if short >= STALL_STEPS else
                       f"took {steps} LSODA steps by t = {solver.t:.6f} s")
            break
    return ContinuousMargin(above, below, float(solver.t), failure, steps)


@dataclass(frozen=True)
class SampledMargin:
    above_phi0: float          # min Phi_cmd - Phi_0 over the run's communication points
    below_phi_ch: float        # min Phi_ch - Phi_cmd
    v1_scaled_steps: int       # steps where the controller's v1 rule acted
    status: str


def sampled_margin(multipliers: dict[str, float] | None, algorithm: str, stop: float,
                   step: float, seed: int = 0, level: float = 0.1,
                   fmus: dict | None = None, settings: dict | None = None) -> SampledMargin:
    """The co-simulated climb's margins for one vehicle, as a campaign runs it."""
    fmus = {n: str(p) for n, p in (fmus or climb.ensure_fmus(climb.BUILD_DIR)).items()}
    campaign = replace(campaign_of(settings or {"seed": seed, "level": level, "stop": stop}),
                       step=step, algorithm=algorithm)
    row, _ = run_sample(SampleTask(-1, dict(multipliers or {}), campaign, fmus))
    return SampledMargin(row["min_phi_cmd_above_phi0"], row["min_phi_cmd_margin"],
                         int(row["steps_v1_scaled_controller"]), row["status"])


def smallest(campaign_dir: Path, count: int):
    """The campaign's settings and its `count` ok samples of smallest Phi_cmd - Phi_0."""
    settings = json.loads((campaign_dir / "campaign.json").read_text())
    rows = CampaignTable(campaign_dir).read()
    if rows.empty:
        raise ValueError(f"{campaign_dir} has no finished sample")
    rows = rows[rows["status"] == "ok"].sort_values("min_phi_cmd_above_phi0")
    return settings, [int(k) for k in rows["sample"].head(count)], len(rows)


def measure(sample: int, settings: dict, rtol: float = RTOL, fmus: dict | None = None) -> dict:
    """One vehicle's row of the table: sample -1 is the nominal vehicle."""
    seed, level = settings["seed"], settings["level"]
    stop, step = settings["stop"], settings.get("step") or SEED.step
    m = None if sample < 0 else draw_multipliers(sample, seed, level)
    ct = continuous_margin(m, stop, grid=step, rtol=rtol, settings=settings)
    row = {"sample": sample, "continuous": ct.__dict__}
    for name in ("jacobi", "gauss-seidel"):
        row[name] = sampled_margin(m, name, stop, step, seed, level, fmus, settings).__dict__
        row[f"{name}_ratio"] = ratio(row[name]["above_phi0"], ct.above_phi0)
    return row


def ratio(sampled: float, continuous: float) -> float:
    """sampled / continuous margin; inf where the continuous loop reaches the bound."""
    return sampled / continuous if continuous > 0.0 else math.inf


# A continuous margin below this (chosen: far below any sampled margin, 1e-4 and up,
# and far above the 1e-15 where LSODA stalls) means the continuous loop itself
# came to Phi_0: there is no margin to keep half of, and the table says so.
AT_BOUND = 1e-9


def ratio_cell(value: float, continuous: float = 1.0) -> str:
    """A ratio as the table prints it."""
    if continuous < AT_BOUND:
        return "continuous at Phi_0"
    return f"{value:.2f}"


BEGIN = "<!-- BEGIN margins: python -m studies.margins CAMPAIGN --docs docs/guidance.md -->"
END = "<!-- END margins -->"


def markdown(result: dict) -> str:
    s = result["settings"]
    lines = [f"Vehicles: the {result['count']} samples of the Jacobi campaign (seed {s['seed']}, "
             f"level {s['level']}, {s['stop']:g} s, step {s.get('step') or SEED.step:g} s; "
             f"{result['finished']} finished samples) with the smallest min Phi_cmd - Phi_0, "
             f"and the nominal vehicle (sample -1). Continuous: ContinuousLoop, LSODA, "
             f"rtol {result['rtol']:g}, the minimum over the step's grid and the solver's "
             f"own points (a run that stalls next to the barrier reports its end time). "
             f"Sampled: the co-simulation of the FMUs. Ratio: "
             f"sampled / continuous margin to Phi_0 (the acceptance asks >= 0.5). "
             f"Generated by `python -m studies.margins`.", "",
             "| sample | continuous: Phi_cmd - Phi_0 | Phi_ch - Phi_cmd | end [s] | LSODA steps "
             "| Jacobi: Phi_cmd - Phi_0 | Phi_ch - Phi_cmd | ratio | rule steps "
             "| Gauss-Seidel: Phi_cmd - Phi_0 | Phi_ch - Phi_cmd | ratio | rule steps |",
             "|---" * 13 + "|"]
    notes = []
    for r in result["rows"]:
        c, j, g = r["continuous"], r["jacobi"], r["gauss-seidel"]
        cells = [str(r["sample"]), f"{c['above_phi0']:.3g}", f"{c['below_phi_ch']:.3g}",
                 f"{c['end_time']:.2f}", str(c["steps"])]
        if c["failure"]:
            notes.append(f"- sample {r['sample']}: the continuous loop {c['failure']}.")
        for side, key in ((j, "jacobi_ratio"), (g, "gauss-seidel_ratio")):
            cells += [f"{side['above_phi0']:.3g}", f"{side['below_phi_ch']:.3g}",
                      ratio_cell(r[key], c["above_phi0"]), str(side["v1_scaled_steps"])]
        lines.append("| " + " | ".join(cells) + " |")
    worst = min(min(r["jacobi_ratio"], r["gauss-seidel_ratio"]) for r in result["rows"])
    at_bound = sum(r["continuous"]["above_phi0"] < AT_BOUND for r in result["rows"])
    lines += ["", f"Smallest ratio: {worst:.2f}. The continuous loop comes to Phi_0 (within "
              f"{AT_BOUND:g}) for {at_bound} of the {len(result['rows'])} vehicles.",
              *([""] + notes if notes else [])]
    return "\n".join(lines)


def tabulate(campaign: Path, count: int, rtol: float = RTOL, workers: int = 1) -> dict:
    """The table's figures: the nominal vehicle and the campaign's count thinnest,
    measured in `workers` processes (each vehicle's row is independent)."""
    settings, samples, finished = smallest(campaign, count)
    if settings.get("algorithm") != "jacobi":
        raise ValueError(f"{campaign} is a {settings.get('algorithm')} campaign, not a Jacobi one")
    fmus = {n: str(p) for n, p in climb.ensure_fmus(climb.BUILD_DIR).items()}
    task = partial(measure, settings=settings, rtol=rtol, fmus=fmus)
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        rows = []
        for row in pool.map(task, [-1, *samples]):
            rows.append(row)
            print(json.dumps(row), flush=True)
    return {"settings": settings, "count": count, "finished": finished, "rtol": rtol,
            "rows": rows}


def main(argv=None) -> int:
    p = study_parser("margins", __doc__, "margins.json")
    p.add_argument("campaign", type=Path, help="a Jacobi campaign folder (orchestrator sweep)")
    p.add_argument("--count", type=int, default=10, help="its thinnest vehicles (10)")
    p.add_argument("--rtol", type=float, default=RTOL, help=f"LSODA's ({RTOL:g})")
    args = p.parse_args(argv)
    compute = partial(tabulate, args.campaign, args.count, args.rtol, args.workers)
    return run_study(compute, markdown, args.json, args.docs, BEGIN, END)


if __name__ == "__main__":
    sys.exit(main())
