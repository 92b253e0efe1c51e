"""The master's own cost per communication step, next to pythonfmu's per-call cost.

    python benchmarks/bench_master.py [--fmus 3] [--steps 20000]

Builds a trivial pythonfmu FMU (one Real input, one Real output, y = u in
doStep), wires N instances in a ring (a.y -> b.u -> ... -> a.u), and in one run:

1. times the master stepping the ring (Gauss-Seidel and Jacobi, results kept);
2. times, on the same loaded FMUs and buffers, the FMI calls alone that one
   step makes (doStep, fmi2GetReal, fmi2SetReal per FMU) in tight loops;
3. prints master cost = time per step - time of those calls, and the calls'
   per-call costs. For comparison it also times fmpy's FMU2Slave.getReal
   (which builds ctypes arrays on every call).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmus.framework.build import build_fmu  # noqa: E402
from orchestrator.master import Master  # noqa: E402
from orchestrator.ssp import Connection, read_ssp, write_ssp  # noqa: E402
from orchestrator.system import resolve  # noqa: E402

NODE = '''"""Benchmark node: y = u, updated in doStep (no direct feedthrough)."""
from fmus.framework.ports import Port
from fmus.framework.slave import PortSlave


class BenchNode(PortSlave):
    description = "trivial benchmark FMU"
    PORTS = (
        Port("u", "input", start=1.0),
        Port("y", "output", depends_on=()),
    )

    def compute_outputs(self):
        self.y = self.u

    def step(self, t, dt):
        self.y = self.u
'''


def build_ring(folder: Path, count: int) -> Path:
    script = folder / "bench_node.py"
    script.write_text(NODE)
    fmu = build_fmu(script, folder)
    names = [f"n{i}" for i in range(count)]
    connections = [Connection(a, "y", b, "u") for a, b in zip(names, names[1:] + names[:1])]
    return write_ssp(folder / "ring.ssp", {n: fmu for n in names}, connections,
                     default_experiment=(0.0, 1.0, 0.001))


def time_master(ssp: Path, workdir: Path, steps: int, algorithm: str, repeats: int = 3):
    best = None
    for repeat in range(repeats):
        folder = workdir / str(repeat)  # never overwrite a loaded library
        plan = resolve(read_ssp(ssp), folder)
        master = Master(plan, 0.001, folder, stop=steps * 0.001, algorithm=algorithm)
        master.load()
        master.initialize()
        for _ in range(200):  # warm up
            master.step()
        start = time.perf_counter()
        for _ in range(steps):
            master.step()
        elapsed = (time.perf_counter() - start) / steps
        best = elapsed if best is None else min(best, elapsed)
        if repeat < repeats - 1:
            master.close()
    return best, master


def per_call(function, args, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        function(*args)
    return (time.perf_counter() - start) / calls


def time_calls(master: Master, calls: int) -> dict[str, float]:
    """Per-call cost of the FMI functions one step makes, on the master's own buffers."""
    costs = {"fmi2DoStep": 0.0, "fmi2GetReal": 0.0, "fmi2SetReal": 0.0}
    t = master.time
    for slave in master.slaves.values():
        costs["fmi2DoStep"] += per_call(slave.do_step, (slave.instance, t, 0.0, 1), calls)
        for function, instance, vrs, n, pointer, _ in slave.pulls:
            costs["fmi2GetReal"] += per_call(function, (instance, vrs, n, pointer), calls)
        for push in slave.pushes:
            function, instance, vrs, n, pointer = push[5:10]
            costs["fmi2SetReal"] += per_call(function, (instance, vrs, n, pointer), calls)
    count = len(master.slaves)
    return {k: v / count for k, v in costs.items()}


def time_fmpy_get(master: Master, calls: int) -> float:
    slave = next(iter(master.slaves.values()))
    vr = [slave.interface.variables["y"].value_reference]
    return per_call(slave.fmu.getReal, (vr,), calls)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=int, default=3)
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-") as tmp:
        tmp = Path(tmp)
        ssp = build_ring(tmp, args.fmus)
        print(f"{args.fmus} trivial pythonfmu FMUs in a ring, {args.steps} communication steps"
              " (best of 3)\n")
        for algorithm, name in (("gauss-seidel", "Gauss-Seidel"), ("jacobi", "Jacobi")):
            step, master = time_master(ssp, tmp / algorithm, args.steps, algorithm)
            calls = time_calls(master, args.steps)
            fmpy_get = time_fmpy_get(master, args.steps)
            fmi = args.fmus * sum(calls.values())
            own = step - fmi
            print(f"{name}:")
            print(f"  per communication step      {step * 1e6:7.2f} us")
            print(f"  FMI calls of one step       {fmi * 1e6:7.2f} us  "
                  f"({args.fmus} x (doStep + getReal + setReal))")
            print(f"  master's own cost           {own * 1e6:7.2f} us  "
                  f"({own / args.fmus * 1e6:.2f} us per FMU)")
            print("  pythonfmu per call          " + ", ".join(
                f"{k} {v * 1e6:.2f} us" for k, v in calls.items()))
            print(f"  (fmpy FMU2Slave.getReal     {fmpy_get * 1e6:7.2f} us per call, "
                  "allocating ctypes arrays)\n")
            master.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
