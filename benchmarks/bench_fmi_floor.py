"""The floor of co-simulation / monolithic: the guided climb's interface with no work.

    python benchmarks/bench_fmi_floor.py [--stop 400] [--step STEP] [--repeat 3]

Builds, next to the climb's three FMUs, three "null" FMUs: each the same
component spec (hypersonic.components: the same ports, parameters, types and
connections, built by the same framework and pythonfmu) whose prepare_step,
step and compute_outputs do nothing. Wired by the same system_file.write_system
and run by the same master, recording what bench_cosim_vs_monolithic.py's
like-for-like run records, a step of the null system costs what the FMI layer
(pythonfmu's C++ calls, our FMU framework, ctypes and the master) costs the
climb with none of the vehicle, laws or guidance. Prints, best of `repeat`
alternating runs,

    null system                      us per step  (the FMI layer with no work)
    its FMI calls of one step        us           (each call timed in a loop)
    climb, co-simulation             us per step
    climb, monolithic (a)            us per step  (the same specs, no FMI)

and the co-simulation / monolithic ratio next to the layer's allowance under
a target ratio r: (r - 1) x monolithic. The FMI calls of one step (pythonfmu's
C++ around our framework's get, set and doStep callbacks, each doing nothing
here) are made in the same number, with the same values, by the climb, so
they are a floor of its FMI layer that no core and no master can go below.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmus.framework.build import build_fmu  # noqa: E402
from hypersonic.closed_loop import COLUMNS, GUIDED_COLUMNS, SPECS, SampledLoop  # noqa: E402
from hypersonic.scenario import SEED  # noqa: E402
from orchestrator.master import Master  # noqa: E402
from orchestrator.simulation import simulate  # noqa: E402
from orchestrator.ssp import read_ssp  # noqa: E402
from orchestrator.system import resolve  # noqa: E402
from orchestrator.system_file import write_system  # noqa: E402
from studies import climb  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)

NULL = '''"""The {name} FMU's interface with no work (benchmarks/bench_fmi_floor.py)."""
from {module} import {spec} as Spec
from fmus.framework.slave import spec_slave


class {cls}(spec_slave(Spec)):
    def prepare_step(self):
        pass

    def step(self, t, dt):
        return True

    def compute_outputs(self):
        pass
'''


def build_null(folder: Path) -> dict[str, Path]:
    """{component: null FMU} of the climb's three specs."""
    fmus = {}
    for name, spec in SPECS.items():
        script = folder / f"null_{name}.py"
        script.write_text(NULL.format(name=name, module=spec.__module__, spec=spec.__name__,
                                      cls=f"Null{spec.__name__}"))
        fmus[name] = build_fmu(script, folder)
    return fmus


def calls_of_one_step(ssp: Path, record: list[str], step: float, work: Path,
                      loops: int = 20000) -> tuple[float, int]:
    """(seconds, count) of the FMI calls one Gauss-Seidel step of the system makes
    (each slave's sets, doStep and gets, as the master binds them), each timed in
    a loop of `loops` calls on the master's own buffers."""
    master = Master(resolve(read_ssp(ssp), work), step, work, stop=1.0, record=record)
    try:
        master.load()
        master.initialize()
        total, count = 0.0, 0
        t = master.time
        for slave in master.slaves.values():
            calls = [(slave.do_step, (slave.instance, t, 0.0, 1))]
            calls += [(p[0], p[1:5]) for p in slave.pulls]
            calls += [(p[5], p[6:10]) for p in slave.pushes]
            for function, arguments in calls:
                start = time.perf_counter()
                for _ in range(loops):
                    function(*arguments)
                total += (time.perf_counter() - start) / loops
                count += 1
        return total, count
    finally:
        master.close()


def timed(run) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def main(argv=None) -> int:
    args = bench_args.parse(__doc__, argv, stop=SEED.stop_guided, step=SEED.step, repeat=3)
    _, values = bench_args.climb_case(False)
    record = list(COLUMNS) + list(GUIDED_COLUMNS)
    steps = round(args.stop / args.step)
    with tempfile.TemporaryDirectory(prefix="bench-floor-") as work:
        work = Path(work)
        experiment = (0.0, args.stop, args.step)
        null_ssp = write_system(work, build_null(work), values, experiment, name="null")
        climb_ssp = write_system(work, climb.ensure_fmus(ROOT / "build"), values, experiment)
        runs = {
            "null": lambda: simulate(null_ssp, stop=args.stop, step=args.step, record=record),
            "cosim": lambda: simulate(climb_ssp, stop=args.stop, step=args.step, record=record),
            "mono": lambda: SampledLoop(values).run(args.stop, args.step),
        }
        for run in runs.values():   # warm-up: imports, unpacking, kernels
            run()
        walls = {k: [] for k in runs}
        for _ in range(args.repeat):
            for name, run in runs.items():
                walls[name].append(timed(run))
        calls = [calls_of_one_step(null_ssp, record, args.step, work / f"calls{i}")
                 for i in range(args.repeat)]
    us = {k: min(v) / steps * 1e6 for k, v in walls.items()}
    us["null_calls"] = min(c[0] for c in calls) * 1e6
    count = calls[0][1]
    ratio = us["cosim"] / us["mono"]
    print(f"guided climb's interface, {args.stop:g} s at step {args.step:g} s ({steps} steps), "
          f"recording {len(record)} variables, best of {args.repeat}:")
    print(f"  null system (the FMI layer, no work)  {us['null']:6.1f} us per step")
    print(f"  its {count} FMI calls of one step        {us['null_calls']:6.1f} us")
    print(f"  climb, co-simulation                  {us['cosim']:6.1f} us per step")
    print(f"  climb, monolithic (a)                 {us['mono']:6.1f} us per step")
    print(f"co-simulation / monolithic: {ratio:.2f} (FMI layer and master "
          f"{us['cosim'] - us['mono']:.1f} us per step)")
    for target in (1.5, 1.25):
        allowed = (target - 1.0) * us["mono"]
        print(f"  a ratio of {target:g} allows the layer {allowed:.1f} us per step: the calls "
              f"alone are {us['null_calls'] / allowed:.2f} times that")
    bench_args.write_json(args, "bench_fmi_floor", {
        "us_per_step": us, "ratio": ratio, "calls_per_step": count,
        "variables_recorded": len(record)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
