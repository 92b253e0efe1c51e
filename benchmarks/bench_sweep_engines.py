"""Campaign throughput of the two sweep engines: the FMUs' co-simulation and the diagram.

    python benchmarks/bench_sweep_engines.py [--samples 8] [--stop 400] [--workers 2]
                                             [--repeat 2] [--proposition] [--json FILE]

Runs the same campaign (the sweep's guided climbs, samples 0..N-1, --stop seconds
each, the seed's step, Gauss-Seidel) on engine "fmu" and engine "diagram",
alternately --repeat times each in fresh folders, on a LocalCluster of --workers
workers. Throughput = samples / span, the span running from the first sample's
start to the last one's end (the rows' finished_at - wall_time_s), so that the
cluster's start-up is left out, as in bench_sweep_scaling.py. Prints, for each
engine, the best throughput and the minutes a 1000-sample campaign would take at
it (issue 24's target: 15), their ratio, and whether the two engines' rows are
equal in every number but the timings (they must be: the diagram is the
co-simulation bit for bit).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from studies import climb  # noqa: E402
from studies.sweep import ENGINES, STOP, Campaign, differing_keys  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)
from bench_sweep_scaling import timed_campaign  # noqa: E402


def differing(a, b) -> list[str]:
    """Columns where two campaigns' rows differ (studies.sweep.differing_keys, by sample)."""
    found: set[str] = set()
    for row in a.to_dict("records"):
        other = b[b["sample"] == row["sample"]].to_dict("records")[0]
        found.update(differing_keys(row, other))
    return sorted(found)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--stop", type=float, default=STOP)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--proposition", action="store_true",
                        help="measure Proposition 4.1's claims too (the diagram records every "
                             "column then)")
    bench_args.add_json_option(parser)
    args = parser.parse_args(argv)
    bench_args.print_load(args)
    fmus = {k: str(v) for k, v in climb.ensure_fmus(ROOT / "build").items()}
    best, rows = {}, {}
    for _ in range(args.repeat):
        for engine in ENGINES:
            campaign = Campaign(stop=args.stop, proposition=args.proposition, engine=engine)
            r, frame = timed_campaign(args.samples, args.workers, campaign, fmus)
            rows[engine] = frame
            if engine not in best or r["throughput"] > best[engine]["throughput"]:
                best[engine] = r
    print(f"campaign of {args.samples} guided climbs of {args.stop:g} s on {args.workers} "
          f"workers, best of {args.repeat} alternating runs:")
    for engine in ENGINES:
        r = best[engine]
        print(f"  {engine:8s}: {r['throughput'] * 60:6.1f} samples/min (median "
              f"{r['per_sample']:.2f} s per sample); 1000 such samples in "
              f"{1000 / r['throughput'] / 60:.1f} min (target <= 15)")
    ratio = best["diagram"]["throughput"] / best["fmu"]["throughput"]
    print(f"diagram / fmu throughput: {ratio:.2f}")
    bad = differing(rows["fmu"], rows["diagram"])
    print("rows of the two engines: " + ("equal in every number but the timings" if not bad
                                         else "DIFFERENT in " + ", ".join(bad)))
    bench_args.write_json(args, "bench_sweep_engines", {
        "samples_per_min": {e: best[e]["throughput"] * 60 for e in ENGINES},
        "minutes_for_1000": {e: 1000 / best[e]["throughput"] / 60 for e in ENGINES},
        "ratio": ratio, "rows_equal": not bad})
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
