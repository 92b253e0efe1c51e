"""Sweep throughput on 2 workers over 1: the campaign's scaling efficiency.

    python benchmarks/bench_sweep_scaling.py [--samples 8] [--stop 60] [--fixed-kappa]

Runs the same campaign (samples 0..N-1, the sweep's guided climbs of --stop
seconds; with --fixed-kappa, climbs at kappa = 0.005 1/s) twice in fresh folders:
on a LocalCluster of 1 worker, then of 2. Throughput = samples / span, the span
running from the first sample's start to the last one's end (taken from the
rows: finished_at - wall_time_s, on this machine's clock), so that the
cluster's start-up (a few seconds, paid once per campaign) is excluded; the
whole campaign's wall time is printed too. Prints

    scaling efficiency = throughput(2) / (2 throughput(1))      (target >= 80%)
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

from studies import climb  # noqa: E402
from studies.sweep import Campaign, run_campaign  # noqa: E402
import bench_args  # noqa: E402 (benchmarks/ is the script's folder)

KAPPA = 0.005  # 1/s: the fixed gain that does not choke (studies/accuracy.py)


def timed_campaign(samples: int, workers: int, campaign: Campaign, fmus) -> tuple[dict, object]:
    """One campaign in a fresh folder: (its throughput figures, its table)."""
    with tempfile.TemporaryDirectory(prefix=f"bench-sweep-{workers}-") as out:
        start = time.perf_counter()
        frame = run_campaign(out, samples, workers=workers, campaign=campaign, fmus=fmus,
                             figure=False)
        wall = time.perf_counter() - start
    if (frame["status"] != "ok").any():
        raise RuntimeError(f"failed samples: {frame[frame['status'] != 'ok']['error'].tolist()}")
    begin = (frame["finished_at"] - frame["wall_time_s"]).min()
    span = frame["finished_at"].max() - begin
    return {"wall": wall, "span": span, "throughput": samples / span,
            "per_sample": frame["wall_time_s"].median(),
            "cpu_share": frame["cpu_time_s"].sum() / frame["wall_time_s"].sum()}, frame


def campaign_throughput(samples: int, workers: int, campaign: Campaign, fmus) -> dict:
    return timed_campaign(samples, workers, campaign, fmus)[0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--stop", type=float, default=60.0)
    parser.add_argument("--fixed-kappa", action="store_true",
                        help="fixed-kappa climbs (kappa = 0.005 1/s) instead of guided ones")
    bench_args.add_json_option(parser)
    args = parser.parse_args(argv)
    bench_args.print_load(args)
    campaign = Campaign(guided=not args.fixed_kappa, kappa=KAPPA, stop=args.stop)
    fmus = {k: str(v) for k, v in climb.ensure_fmus(ROOT / "build").items()}
    one = campaign_throughput(args.samples, 1, campaign, fmus)
    two = campaign_throughput(args.samples, 2, campaign, fmus)
    mode = f"fixed kappa = {KAPPA}" if args.fixed_kappa else "guided"
    print(f"campaign of {args.samples} climbs ({mode}, {args.stop:g} s each):")
    for name, r in (("1 worker", one), ("2 workers", two)):
        print(f"  {name:9s}: {r['throughput'] * 60:6.1f} samples/min over {r['span']:.1f} s "
              f"(median {r['per_sample']:.2f} s per sample; whole campaign {r['wall']:.1f} s "
              f"with the cluster's start-up); CPU time / wall time per sample "
              f"{r['cpu_share'] * 100:.0f}%")
    efficiency = two["throughput"] / (2.0 * one["throughput"])
    print(f"scaling efficiency, 2 workers over 1: {efficiency * 100:.0f}%  (target >= 80%: "
          f"{'met' if efficiency >= 0.8 else 'MISSED'})")
    print("  (a CPU share well below 100% with 2 workers means they wait for a core: other "
          "processes on the machine, not the campaign, hold back the scaling)")
    whole = one["wall"] / (2.0 * two["wall"])
    print(f"  (with start-up, whole campaigns: {whole * 100:.0f}%)")
    bench_args.write_json(args, "bench_sweep_scaling", {
        "mode": mode, "efficiency": efficiency, "efficiency_whole_campaigns": whole,
        "samples_per_min": {"1 worker": one["throughput"] * 60, "2 workers": two["throughput"] * 60}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
