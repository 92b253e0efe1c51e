"""Run a benchmark on another commit's code and on today's, alternately, and compare.

    python benchmarks/against_commit.py COMMIT [--pairs 5] BENCHMARK [its options]
    python benchmarks/against_commit.py aea9413 bench_climb.py --repeat 1

Exports COMMIT's tracked files (`git archive`) into a temporary folder, builds
its FMUs there (its build_fmus.py), then runs benchmarks/BENCHMARK of COMMIT
and of this checkout `--pairs` times each, alternating which goes first, each
in a fresh process with `--json` (benchmarks/bench_args.py). The same machine
minutes apart: a gain is measured against the machine's drift, not against a
figure from another day. Prints, for every number of the benchmarks' results
that both report, the median of each side and today / COMMIT.

Each side imports its own packages: a benchmark puts its checkout first on
sys.path, and the FMUs it builds carry that checkout's modules.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def export(commit: str, dest: Path) -> Path:
    """COMMIT's tracked files in dest/COMMIT, with its FMUs built."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", commit],
                             capture_output=True, check=False)
    if archive.returncode != 0:
        raise SystemExit(f"against_commit: git archive {commit} failed: "
                         f"{archive.stderr.decode(errors='replace').strip()}")
    tree = dest / commit
    with tarfile.open(fileobj=BytesIO(archive.stdout)) as tar:
        tar.extractall(tree, filter="data")
    built = subprocess.run([sys.executable, "build_fmus.py"], cwd=tree, capture_output=True,
                           text=True)
    if built.returncode != 0:
        raise SystemExit(f"against_commit: {commit}'s build_fmus.py failed: "
                         f"{built.stderr.strip().splitlines()[-1:]}")
    return tree


def run(tree: Path, benchmark: str, options: list[str], out: Path) -> dict:
    """The benchmark's results (its --json record's "results") from one run in tree."""
    script = tree / "benchmarks" / benchmark
    done = subprocess.run([sys.executable, str(script), *options, "--json", str(out)],
                          cwd=tree, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"against_commit: {script} failed: "
                         f"{(done.stderr.strip().splitlines() or ['?'])[-1]}")
    return json.loads(out.read_text(encoding="utf-8"))["results"]


def numbers(results: dict, prefix: str = "") -> dict[str, float]:
    """The numbers of a results record, nested keys joined by '.'."""
    flat = {}
    for key, value in results.items():
        if isinstance(value, dict):
            flat.update(numbers(value, f"{prefix}{key}."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            flat[f"{prefix}{key}"] = float(value)
    return flat


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("commit", help="the commit to compare with (e.g. the day's start)")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="also write both sides' runs and the medians to FILE")
    parser.add_argument("benchmark", help="a script of benchmarks/, e.g. bench_climb.py")
    parser.add_argument("options", nargs=argparse.REMAINDER,
                        help="the benchmark's own options (not --json)")
    args = parser.parse_args(argv)
    if not (ROOT / "benchmarks" / args.benchmark).is_file():
        parser.error(f"no benchmark benchmarks/{args.benchmark}")
    runs: dict[str, list[dict[str, float]]] = {"base": [], "today": []}
    with tempfile.TemporaryDirectory(prefix="against-commit-") as work:
        trees = {"base": export(args.commit, Path(work)), "today": ROOT}
        for i in range(args.pairs):
            order = ("base", "today") if i % 2 == 0 else ("today", "base")
            for side in order:
                results = run(trees[side], args.benchmark, args.options,
                              Path(work) / f"{side}-{i}.json")
                runs[side].append(numbers(results))
                print(f"pair {i + 1}/{args.pairs} {side}: "
                      + ", ".join(f"{k} {v:.4g}" for k, v in list(runs[side][-1].items())[:3]),
                      flush=True)
    keys = [k for k in runs["today"][0] if all(k in r for r in runs["base"] + runs["today"])]
    medians = {}
    print(f"\n{args.benchmark} {' '.join(args.options)}: median of {args.pairs} alternating "
          f"pairs, {args.commit} and today")
    print(f"  {'figure':48s} {args.commit:>12s} {'today':>12s} {'today/base':>10s}")
    for key in keys:
        base = statistics.median(r[key] for r in runs["base"])
        today = statistics.median(r[key] for r in runs["today"])
        ratio = today / base if base else float("nan")
        medians[key] = {"base": base, "today": today, "ratio": ratio}
        print(f"  {key:48s} {base:12.4g} {today:12.4g} {ratio:10.3f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"benchmark": args.benchmark, "options": args.options,
                                         "commit": args.commit, "pairs": args.pairs,
                                         "runs": runs, "medians": medians}, indent=2) + "\n",
                             encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
