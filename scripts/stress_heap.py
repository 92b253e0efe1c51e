"""Run the known heap-corruption reproductions of issue 11 in a loop; fail on any abort.

    python scripts/stress_heap.py [--repeat 200] [--ecos-repeat 200] [--ecos-stop 2]
                                  [--cases run-9000,run-nan,ecos]

Cases (each run is a new process; its --out name, or its working folder for
ecos, changes length and characters every repetition, and so does the size of
its environment, since the abort depended on the heap's layout):

    run-9000  python -m orchestrator run build/system.ssp --parameter-set guided
              --quiet --stop 4 --set plant.V_init=9000 --out DIR     (expects rc 0)
    run-nan   the same with --set plant.V_init=nan                   (expects rc 1..127)
    ecos      the `ecos` run of benchmarks/bench_vs_ecos.py (the guided climb's
              system.ssp, step 0.02 s) cut to --ecos-stop s          (expects rc 0)

An abort is a return code >= 128 or negative (a signal: SIGABRT from glibc's
"corrupted double-linked list" is 134 / -6). Prints the counts per case and
exits 1 if any run aborted or returned an unexpected code. The mechanism and the
fix: fmus/framework/exit_guard.py.
"""
from __future__ import annotations

import argparse
import collections
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from hypersonic.scenario import SEED  # noqa: E402

CASES = ("run-9000", "run-nan", "ecos")
STEP = SEED.step   # system.ssp's guided run (the seed's climb)
ALPHABET = "abcdefghijklmnopqrstuvwxyz0123456789_-"


def varied_name(i: int) -> str:
    """A folder name whose length (1..97) and characters change with i."""
    length = 1 + (i * 37) % 97
    return "".join(ALPHABET[(i * 7 + k * 13) % len(ALPHABET)] for k in range(length))


def is_abort(rc: int) -> bool:
    return rc < 0 or rc >= 128


def expected(case: str, rc: int) -> bool:
    return 1 <= rc <= 127 if case == "run-nan" else rc == 0


def orchestrator_command(value: str, out: Path) -> list[str]:
    return [sys.executable, "-m", "orchestrator", "run", str(ROOT / "build" / "system.ssp"),
            "--parameter-set", "guided", "--quiet", "--stop", "4",
            "--set", f"plant.V_init={value}", "--out", str(out)]


def prepare_ecos(work: Path, stop: float):
    """(command, env) of bench_vs_ecos.py's ecos run, or None without ecos."""
    from orchestrator.hosts.ecos import ecos_executable, external_host_env
    from studies import climb
    from orchestrator.system_file import write_system
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_args
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))

    ecos = ecos_executable()
    if ecos is None:
        return None
    _, values = bench_args.climb_case(False)  # bench_vs_ecos.py's default: the guided climb
    fmus = climb.ensure_fmus(ROOT / "build")
    ssp = write_system(work, fmus, values, (0.0, stop, STEP))
    command = [str(ecos), "simulate", "--path", str(ssp), "--stepSize", repr(STEP),
               "--stopTime", repr(stop + 0.5 * STEP), "--parameterSet", "climb",
               "--logLevel", "warn"]
    # TMPDIR in the script's folder: ecos leaves each SSP it unpacks there (hosts.ecos)
    return command, {**os.environ, **external_host_env(), "TMPDIR": str(work)}


def run_case(case: str, repeat: int, work: Path, ecos_stop: float, verbose: bool):
    counts = collections.Counter()
    bad = []
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p])}
    if case == "ecos":
        prepared = prepare_ecos(work / "ecos-system", ecos_stop)
        if prepared is None:
            print("ecos: not available (needs ecospy and Debian's libtbb12): skipped")
            return None
        command, env = prepared
    start = time.perf_counter()
    for i in range(repeat):
        folder = work / case / varied_name(i)
        if case == "ecos":
            folder.mkdir(parents=True)
            cwd, cmd = folder, command
        else:
            folder.parent.mkdir(parents=True, exist_ok=True)
            cwd, cmd = ROOT, orchestrator_command(case.split("-", 1)[1], folder)
        # the environment's size moves the heap too (PYTHONFAULTHANDLER=1 hid the abort)
        run_env = {**env, "STRESS_HEAP_PAD": "x" * ((i * 53) % 301)}
        result = subprocess.run(cmd, cwd=cwd, env=run_env, capture_output=True, text=True,
                                timeout=600)
        rc = result.returncode
        counts[rc] += 1
        if is_abort(rc) or not expected(case, rc):
            bad.append((i, rc, (result.stderr or result.stdout)[-400:]))
            if verbose:
                print(f"  {case} #{i}: rc {rc}: {(result.stderr or result.stdout)[-400:]}", flush=True)
        shutil.rmtree(folder, ignore_errors=True)
    wall = time.perf_counter() - start
    aborts = sum(n for rc, n in counts.items() if is_abort(rc))
    unexpected = sum(n for rc, n in counts.items() if not is_abort(rc) and not expected(case, rc))
    codes = ", ".join(f"rc {rc}: {n}" for rc, n in sorted(counts.items()))
    print(f"{case}: {repeat} runs, {aborts} aborted, {unexpected} unexpected ({codes}); "
          f"{wall:.0f} s", flush=True)
    return aborts, unexpected, bad


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200,
                        help="runs of each orchestrator reproduction (default 200)")
    parser.add_argument("--ecos-repeat", type=int, default=None,
                        help="runs of the ecos reproduction (default: --repeat)")
    parser.add_argument("--ecos-stop", type=float, default=2.0,
                        help="simulated seconds of each ecos run (the abort was at exit)")
    parser.add_argument("--cases", default=",".join(CASES),
                        help=f"comma-separated subset of {','.join(CASES)}")
    parser.add_argument("--verbose", action="store_true", help="print every bad run")
    args = parser.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        parser.error(f"unknown case {unknown[0]!r} (choose from {', '.join(CASES)})")
    if args.repeat < 1 or (args.ecos_repeat is not None and args.ecos_repeat < 1):
        parser.error("--repeat and --ecos-repeat must be >= 1")
    if not (ROOT / "build" / "system.ssp").is_file():
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py")], cwd=ROOT, check=True)
    failed = False
    with tempfile.TemporaryDirectory(prefix="stress-heap-") as work:
        for case in cases:
            n = args.ecos_repeat or args.repeat if case == "ecos" else args.repeat
            outcome = run_case(case, n, Path(work), args.ecos_stop, args.verbose)
            if outcome is None:
                continue
            aborts, unexpected, bad = outcome
            if aborts or unexpected:
                failed = True
                for i, rc, tail in bad[:3]:
                    print(f"  first bad runs: #{i} rc {rc}: {tail.strip()[-300:]}")
    print("FAILED: a run aborted or returned an unexpected code" if failed
          else "ok: no run aborted")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
