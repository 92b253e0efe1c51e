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
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from studies import climb  # noqa: E402
from studies.sweep import ENGINES, STOP, Campaign, run_campaign  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)

TIMINGS = {"engine", "worker", "wall_time_s", "cpu_time_s", "finished_at", "sim_wall_time_s"}


def campaign_run(samples: int, workers: int, campaign: Campaign, fmus) -> tuple[dict, object]:
    with tempfile.TemporaryDirectory(prefix=f"bench-engines-{campaign.engine}-") as out:
        start = time.perf_counter()
        frame = run_campaign(out, samples, workers=workers, campaign=campaign, fmus=fmus,
                             figure=False, quiet=True)
        wall = time.perf_counter() - start
    if (frame["status"] != "ok").any():
        raise RuntimeError(f"failed samples: {frame[frame['status'] != 'ok']['error'].tolist()}")
    begin = (frame["finished_at"] - frame["wall_time_s"]).min()
    span = frame["finished_at"].max() - begin
    return {"wall": wall, "span": span, "throughput": samples / span,
            "per_sample": float(frame["wall_time_s"].median())}, frame.set_index("sample")


def differing(a, b) -> list[str]:
    """Columns (timings aside) where two campaigns' rows differ (NaN equals NaN)."""
    out = []
    for column in a.columns:
        if column in TIMINGS:
            continue
        x, y = a[column].to_numpy(), b.loc[a.index, column].to_numpy()
        same = [(p == q) or (isinstance(p, float) and math.isnan(p) and math.isnan(q))
                for p, q in zip(x, y)]
        if not all(same):
            out.append(column)
    return out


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
            r, frame = campaign_run(args.samples, args.workers, campaign, fmus)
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
