"""The climb's wall time and real-time factor, with the per-step cost of each part.

    python benchmarks/bench_climb.py [--stop 400] [--step STEP] [--repeat 2]

Runs the guided climb (studies.climb.run_guided; the fixed-kappa climb
with a gain that does not choke when the guided one is not there) as a
co-simulation of the three FMUs, `repeat` times (the first run also pays the
imports), and prints for the best run:

    real-time factor = simulated time / wall time of simulate()   (target >= 100)

and the same with the whole command's wall time (writing the CSV and the
summary). Then, side by side in the same process, the wall time per
communication step of the core objects alone at the climb's start (plant
step + measure, controller law and update, guidance), so that what the FMI
layer and the master add is the remainder.
"""
from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from hypersonic.scenario import SEED  # noqa: E402
from studies import climb  # noqa: E402
from studies.parameter_sets import scenario_parameters  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)

# the benchmark's length: the seed's longer run
STOP = max(SEED.stop_guided, SEED.stop_unguided)
UNGUIDED_KAPPA = 0.005  # 1/s: a fixed gain that does not choke (see studies/accuracy.py)


def run_once(out: Path, stop: float, step: float, fmus):
    start = time.perf_counter()
    if hasattr(climb, "run_guided"):
        frame, summary = climb.run_guided(out, stop=stop, step=step, fmus=fmus)
        mode = "guided"
    else:
        frame, summary = climb.run_unguided(out, kappa=UNGUIDED_KAPPA, stop=stop, step=step,
                                            fmus=fmus)
        mode = f"fixed kappa = {UNGUIDED_KAPPA} (no guided climb in studies.climb yet)"
    total = time.perf_counter() - start
    run = frame.attrs["run"]
    return {"mode": mode, "total": total, "simulate": run["wall_time_s"],
            "steps": run.get("steps"), "end": float(frame["time"].iloc[-1]),
            "error": summary.get("error")}


def per_step_core(step: float, repeat: int = 2000) -> dict[str, float]:
    """Wall time per communication step of the core objects alone [us]."""
    from hypersonic.closed_loop import Parts, plant_inputs

    P = Parts(scenario_parameters(SEED, guided=False, kappa=UNGUIDED_KAPPA))
    sig = P.ref.signals(P.s0, P.kappa)
    ev = P.loop.evaluate(P.x0[:5], sig, P.theta0)
    u = plant_inputs(ev)
    out = {}

    def timed(name, fn):
        t = time.perf_counter()
        for _ in range(repeat):
            fn()
        out[name] = (time.perf_counter() - t) / repeat * 1e6

    def plant():
        P.plant.x = P.x0
        P.plant.step(u, step)
        P.plant.measure(u)

    timed("plant step + measure", plant)
    # twice per step: at the inputs just set (before the update) and after it
    timed("controller law (3), x2", lambda: (P.loop.evaluate(P.x0[:5], sig, P.theta0),
                                             P.loop.evaluate(P.x0[:5], sig, P.theta0)))
    timed("controller update (4)", lambda: P.loop.advance(P.theta0, ev, step, P.v1, P.v2))
    timed("reference filters", lambda: P.ref.advance(P.s0, P.kappa, step, P.ref_substep))
    try:
        guided = guidance_step_cost(P, ev, step, repeat)
    except Exception as e:  # the guided core's API is not there (yet)
        guided = None
        out["guidance (adaptive)"] = float("nan")
        print(f"  (adaptive guidance core not timed: {type(e).__name__}: {e})")
    if guided is not None:
        out["guidance (adaptive)"] = guided
    return out


def guidance_step_cost(P, ev, step, repeat):
    from hypersonic.laws import guidance as g

    p = g.GuidanceParams()
    guid = g.AdaptiveGuidance(p, P.ref, P.loop.gains.k_V, P.loop.gamma[0], P.loop.gamma[1],
                              P.loop.boxes[0], P.ref_substep)
    s, kappa, rho = guid.initial_state(SEED.alpha)
    x = P.x0[:5]
    delta = (ev.delta_c, ev.delta_e)
    t = time.perf_counter()
    for _ in range(repeat // 4):
        guid.advance(s, kappa, rho, x, P.theta0[0], P.theta0[1], delta, step)
    return (time.perf_counter() - t) / (repeat // 4) * 1e6


def main(argv=None) -> int:
    args = bench_args.parse(__doc__, argv, stop=STOP, step=SEED.step, repeat=2)
    fmus = climb.ensure_fmus(ROOT / "build")
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench-climb-") as work:
        for i in range(args.repeat):
            runs.append(run_once(Path(work) / f"run{i}", args.stop, args.step, fmus))
    best = min(runs, key=lambda r: r["simulate"])
    print(f"climb: {best['mode']}, stop {args.stop:g} s, step {args.step:g} s, "
          f"{best['steps']} steps, reached t = {best['end']:g} s"
          + (f" (error: {best['error']})" if best["error"] else ""))
    print(f"  simulate(): {best['simulate']:.3f} s wall, "
          f"{best['simulate'] / max(best['steps'] or 1, 1) * 1e6:.1f} us per step")
    print(f"  whole climb command (with CSV and summary): {best['total']:.3f} s wall")
    rtf = best["end"] / best["simulate"]
    print(f"real-time factor (simulated / simulate() wall): {rtf:.1f}  (target >= 100: "
          f"{'met' if rtf >= 100 else 'MISSED'})")
    print(f"real-time factor (simulated / whole command wall): {best['end'] / best['total']:.1f}")
    print("core objects alone, per communication step [us]:")
    core = per_step_core(args.step)
    for name, us in core.items():
        print(f"  {name:28s} {us:8.1f}")
    used = [k for k in core if best["mode"] == "guided" or not k.startswith("guidance")]
    total_core = sum(core[k] for k in used if math.isfinite(core[k]))
    per_step = best["simulate"] / max(best["steps"] or 1, 1) * 1e6
    print(f"  {'sum of the parts this climb runs':28s} {total_core:8.1f}   (co-simulation: {per_step:.1f} per step; "
          f"FMI layer + master ~ {per_step - total_core:.1f})")
    bench_args.write_json(args, "bench_climb", {
        "mode": best["mode"], "real_time_factor": rtf, "us_per_step": per_step,
        "real_time_factor_whole_command": best["end"] / best["total"],
        "core_us_per_step": core})
    return 0


if __name__ == "__main__":
    sys.exit(main())
