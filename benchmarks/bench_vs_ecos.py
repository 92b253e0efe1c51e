"""Our orchestrator over the `ecos` program (ecospy's C++ engine), same system.ssp, same step.

    python benchmarks/bench_vs_ecos.py [--stop 100] [--step STEP] [--repeat 3] [--fixed-kappa]

Writes the guided climb's system.ssp once (--fixed-kappa: the climb at
kappa = 0.005 1/s), then runs it, alternately and
`repeat` times each, as two programs started the same way:

    python -m orchestrator run system.ssp --stop T --step h [--jacobi] --csv --out DIR --quiet
    ecos simulate --path system.ssp --stepSize h --stopTime T --parameterSet climb

(both load the three pythonfmu FMUs, step them and write a CSV of every
variable; ecos is a Jacobi master, so our Jacobi run is the like-for-like
one, and our default Gauss-Seidel is printed too). Prints the best wall times
and  orchestrator / ecos  (target <= 1.0). Needs ecos (ecospy + libtbb12).
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from orchestrator.hosts.ecos import ecos_executable, external_host_env  # noqa: E402
from studies import climb  # noqa: E402
from orchestrator.system_file import write_system  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)



def timed(command, cwd, env=None) -> float:
    start = time.perf_counter()
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        raise RuntimeError(f"{command[0]} failed ({result.returncode}): "
                           f"{result.stdout[-2000:]}{result.stderr[-2000:]}")
    return wall


def main(argv=None) -> int:
    args = bench_args.parse(__doc__, argv, stop=100.0, step=climb.STEP, repeat=3,
                            fixed_kappa=True)
    ecos = ecos_executable()
    if ecos is None:
        print("ecos not available (needs the ecospy package and Debian's libtbb12)")
        return 1
    name, values = bench_args.climb_case(args.fixed_kappa)
    fmus = climb.ensure_fmus(ROOT / "build")
    with tempfile.TemporaryDirectory(prefix="bench-ecos-") as work:
        work = Path(work)
        ssp = write_system(work, fmus, values, (0.0, args.stop, args.step))
        ours = [sys.executable, "-m", "orchestrator", "run", str(ssp), "--stop", repr(args.stop),
                "--step", repr(args.step), "--csv", "--quiet", "--out", str(work / "ours")]
        theirs = [str(ecos), "simulate", "--path", str(ssp), "--stepSize", repr(args.step),
                  # ecos stops before passing stopTime: half a step of slack (host.run_ecos)
                  "--stopTime", repr(args.stop + 0.5 * args.step), "--parameterSet", "climb",
                  "--logLevel", "warn"]
        # TMPDIR in the bench's folder: ecos leaves each SSP it unpacks there (hosts.ecos)
        env = {**os.environ, **external_host_env(), "TMPDIR": str(work)}
        # our command runs from the checkout, installed or not
        ours_env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p])}
        times = {"ecos": [], "orchestrator (Jacobi)": [], "orchestrator (Gauss-Seidel)": []}
        for _ in range(args.repeat):
            times["ecos"].append(timed(theirs, work, env))
            times["orchestrator (Jacobi)"].append(timed(ours + ["--jacobi"], work, ours_env))
            times["orchestrator (Gauss-Seidel)"].append(timed(ours, work, ours_env))
        rows = sum(1 for _ in open(work / "system.csv")) - 1
    steps = round(args.stop / args.step)
    print(f"{name} system.ssp, {args.stop:g} s at step {args.step:g} s "
          f"({steps} steps; ecos wrote {rows} rows), whole programs, best of {args.repeat}:")
    best = {k: min(v) for k, v in times.items()}
    for name, wall in best.items():
        print(f"  {name:28s} {wall:7.3f} s  ({wall / steps * 1e6:6.1f} us/step incl. start-up)")
    ratio = best["orchestrator (Jacobi)"] / best["ecos"]
    print(f"orchestrator / ecos (Jacobi, like for like): {ratio:.2f}  (target <= 1.0: "
          f"{'met' if ratio <= 1.0 else 'MISSED'})")
    print(f"orchestrator (Gauss-Seidel, our default) / ecos: "
          f"{best['orchestrator (Gauss-Seidel)'] / best['ecos']:.2f}")
    bench_args.write_json(args, "bench_vs_ecos", {
        "ratio_jacobi": ratio,
        "ratio_gauss_seidel": best["orchestrator (Gauss-Seidel)"] / best["ecos"],
        "wall_s": best})
    return 0


if __name__ == "__main__":
    sys.exit(main())
