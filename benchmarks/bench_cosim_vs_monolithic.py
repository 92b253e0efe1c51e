"""Co-simulation over the monolithic reference (a), same system, same step.

    python benchmarks/bench_cosim_vs_monolithic.py [--stop 300] [--step STEP] [--repeat 3]
                                                   [--fixed-kappa]

Side by side in one process, best of `repeat` alternating runs: the climb as a
co-simulation (orchestrator.simulate on the climb's system.ssp: FMU loading,
initialisation, stepping, results frame) and as hypersonic.closed_loop's
SampledLoop (the same component specs in a hypersonic.components.loop.Diagram,
stepped in the same order with the same holds, no FMI). Their results are equal
bit for bit (tests/test_loop.py), so the ratio is the cost of the FMI layer and
the master. Prints

    co-simulation / monolithic (a) wall time        (target <= 1.5)

like for like, the co-simulation recording the same variables as (a)
(closed_loop.COLUMNS, simulate(record=...)), and with the co-simulation
recording every output and connected input (its default), and the per-step
differences. The system is the seed's guided climb
(studies.climb.guided_parameters), or with --fixed-kappa the climb with
kappa fixed at 0.005 1/s (no adaptive guidance).
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from hypersonic.closed_loop import COLUMNS, GUIDED_COLUMNS, SampledLoop  # noqa: E402
from hypersonic.scenario import SEED  # noqa: E402
from studies import climb  # noqa: E402
from orchestrator.simulation import simulate  # noqa: E402
from orchestrator.system_file import write_system  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)



def main(argv=None) -> int:
    args = bench_args.parse(__doc__, argv, stop=SEED.stop_guided, step=SEED.step, repeat=3,
                            fixed_kappa=True)
    name, values = bench_args.climb_case(args.fixed_kappa)
    same = list(COLUMNS) + ([] if args.fixed_kappa else list(GUIDED_COLUMNS))
    fmus = climb.ensure_fmus(ROOT / "build")
    steps = round(args.stop / args.step)
    cosim, cosim_all, mono = [], [], []
    with tempfile.TemporaryDirectory(prefix="bench-cosim-") as work:
        ssp = write_system(Path(work), fmus, values, (0.0, args.stop, args.step))
        simulate(ssp, stop=1.0, step=args.step)          # warm-up: imports, caches
        SampledLoop(values).run(1.0, args.step)
        for _ in range(args.repeat):
            t = time.perf_counter()
            simulate(ssp, stop=args.stop, step=args.step, record=same)
            cosim.append(time.perf_counter() - t)
            t = time.perf_counter()
            simulate(ssp, stop=args.stop, step=args.step)
            cosim_all.append(time.perf_counter() - t)
            t = time.perf_counter()
            SampledLoop(values).run(args.stop, args.step)
            mono.append(time.perf_counter() - t)
    c, a, m = min(cosim), min(cosim_all), min(mono)
    print(f"{name}, {args.stop:g} s at step {args.step:g} s ({steps} steps), "
          f"best of {args.repeat}:")
    print(f"  co-simulation, recording (a)'s {len(same)} variables: {c:.3f} s  "
          f"({c / steps * 1e6:.1f} us/step)")
    print(f"  co-simulation, recording everything:        {a:.3f} s  "
          f"({a / steps * 1e6:.1f} us/step)")
    print(f"  monolithic (a) (same core, no FMI):         {m:.3f} s  "
          f"({m / steps * 1e6:.1f} us/step)")
    ratio = c / m
    print(f"co-simulation / monolithic (a), like for like: {ratio:.2f}  (target <= 1.5: "
          f"{'met' if ratio <= 1.5 else 'MISSED'}); FMI layer + master "
          f"{(c - m) / steps * 1e6:.1f} us/step")
    print(f"  (recording every output and connected input: {a / m:.2f}, "
          f"{(a - m) / steps * 1e6:.1f} us/step)")
    bench_args.write_json(args, "bench_cosim_vs_monolithic", {
        "case": name, "ratio_like_for_like": ratio, "ratio_recording_all": a / m,
        "us_per_step": {"cosim_like_for_like": c / steps * 1e6,
                        "cosim_recording_all": a / steps * 1e6, "monolithic_a": m / steps * 1e6},
        "variables_like_for_like": len(same)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
