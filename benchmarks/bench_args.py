"""The command line every benchmark shares: --stop, --step, --repeat, and the load line."""
from __future__ import annotations

import argparse
import os


def parse(doc: str, argv, stop: float, step: float, repeat: int,
          fixed_kappa: bool = False) -> argparse.Namespace:
    """Parse the shared options and print the machine's load before measuring
    (fixed_kappa: offer --fixed-kappa, the climb without the adaptive guidance)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--stop", type=float, default=stop)
    parser.add_argument("--step", type=float, default=step)
    parser.add_argument("--repeat", type=int, default=repeat)
    if fixed_kappa:
        parser.add_argument("--fixed-kappa", action="store_true",
                            help="the fixed-kappa climb (kappa = 0.005 1/s) instead of the "
                                 "guided one")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"(machine: {os.cpu_count()} cores, 1-minute load average {load:.2f} before the "
          "benchmark: other processes share the cores)")
    return args
