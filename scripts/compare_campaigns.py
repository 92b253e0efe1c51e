"""Are two campaigns' summary tables the same? Sample by sample, every shared column.

    python scripts/compare_campaigns.py CAMPAIGN_A CAMPAIGN_B [--rtol 1e-9]

Reads both campaign folders' tables (studies.campaign_table.CampaignTable) and
compares the rows of the samples both hold in every column both record, the
timings and the engine aside (studies.sweep.TIMING_KEYS): numbers to the
relative tolerance --rtol (NaN equals NaN), everything else exactly. Prints the
largest relative difference per numeric column and the columns one side lacks
(a campaign with --proposition records more); exits 1 if a row differs or the
samples differ. Issue 24: a faster engine or kernel must give the same table.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from studies.campaign_table import CampaignTable  # noqa: E402
from studies.sweep import TIMING_KEYS  # noqa: E402


def relative(a: float, b: float) -> float:
    if a == b or (a != a and b != b):
        return 0.0
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def compare(a, b, rtol: float) -> tuple[dict[str, float], list[str], list[str]]:
    """(largest relative difference per numeric column, columns that differ
    beyond rtol or in a non-number, the samples only one side holds)."""
    ra = {int(r["sample"]): r for r in a.to_dict("records")}
    rb = {int(r["sample"]): r for r in b.to_dict("records")}
    columns = [c for c in a.columns if c in b.columns and c not in TIMING_KEYS]
    worst: dict[str, float] = {}
    failing: set[str] = set()
    for sample in sorted(set(ra) & set(rb)):
        for c in columns:
            x, y = ra[sample][c], rb[sample][c]
            if isinstance(x, float) and isinstance(y, float):
                d = relative(x, y)
                worst[c] = max(worst.get(c, 0.0), d)
                if d > rtol or math.isnan(d):
                    failing.add(c)
            elif x != y and not (x != x and y != y):
                failing.add(c)
    only = sorted(set(ra) ^ set(rb))
    return worst, sorted(failing), [str(s) for s in only]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--rtol", type=float, default=1e-9)
    args = parser.parse_args(argv)
    tables = []
    for folder in (args.a, args.b):
        if not folder.is_dir():
            parser.error(f"no campaign folder {folder}")
        tables.append(CampaignTable(folder).read())
    a, b = tables
    worst, failing, only = compare(a, b, args.rtol)
    print(f"{args.a}: {len(a)} samples; {args.b}: {len(b)} samples; "
          f"{len(set(a['sample']) & set(b['sample']))} in both")
    for column, d in sorted(worst.items()):
        print(f"  {column:32s} largest relative difference {d:.3g}")
    lacking = sorted(set(a.columns) ^ set(b.columns))
    if lacking:
        print(f"  columns on one side only ({len(lacking)}): {', '.join(lacking[:12])}"
              + (" ..." if len(lacking) > 12 else ""))
    if failing or only:
        print(f"DIFFERENT: columns {failing or '-'}; samples on one side only: "
              f"{only[:10] or '-'}")
        return 1
    print(f"the same table to rtol {args.rtol:g} in every shared column")
    return 0


if __name__ == "__main__":
    sys.exit(main())
