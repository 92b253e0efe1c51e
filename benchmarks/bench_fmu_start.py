"""How long each FMU takes to start in a fresh process (issue 24: under 1 s each).

    python benchmarks/bench_fmu_start.py [--repeat 5] [--json FILE]

For each of build/'s plant, controller and guidance FMUs, --repeat times: a new
Python process unpacks the FMU (fmpy.extract, into a new folder, as a host
does), reads its model description, then instantiates it, initialises it and
takes one 0.02 s step (fmpy's FMU2Slave). Prints the median and the largest
time from instantiation to the end of that first step, which includes loading
the compiled kernels (hypersonic.compiled: from the per-user cache; the first
process on a machine compiles them, and is not counted: one warm-up run per
FMU comes first).
"""
from __future__ import annotations

import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from studies import climb  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)

CHILD = """
import sys, time
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
unzipped, md = extract(fmu), read_model_description(fmu)
t = time.perf_counter()
s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="start")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
s.doStep(0.0, 0.02)
print(time.perf_counter() - t)
s.terminate()
s.freeInstance()
"""


def start_time(fmu: Path) -> float:
    done = subprocess.run([sys.executable, "-c", CHILD, str(fmu)], capture_output=True,
                          text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_fmu_start: {fmu.name} did not start: "
                         f"{(done.stderr.strip().splitlines() or ['?'])[-1]}")
    return float(done.stdout.split()[-1])


def main(argv=None) -> int:
    args = bench_args.parse(__doc__, argv, stop=0.02, step=0.02, repeat=5)
    fmus = climb.ensure_fmus(ROOT / "build")
    results = {}
    for name in ("plant", "controller", "guidance"):
        start_time(fmus[name])   # warm-up: a first process may compile the kernels
        times = [start_time(fmus[name]) for _ in range(args.repeat)]
        results[f"{name}_median_s"] = statistics.median(times)
        results[f"{name}_max_s"] = max(times)
        print(f"  {name:10s} instantiate + initialise + first step: median "
              f"{statistics.median(times):.3f} s, largest {max(times):.3f} s "
              f"(target < 1 s: {'met' if max(times) < 1.0 else 'MISSED'})")
    bench_args.write_json(args, "bench_fmu_start", results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
