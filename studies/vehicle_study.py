"""The vehicle study of docs/vehicle.md, section 3: the guided climb of the seed's
set-points with and without Parker's deflection drag, the seed's and the re-derived
engine, the design model as printed and with the deflection-drag term.

    python -m studies.vehicle_study [--out DIR] [--doc docs/vehicle.md]

Runs `python -m orchestrator climb` once per case (guided and unguided, no
figures) into DIR/<case>/, and writes the table of the guided runs' summaries
(summary.json, nothing typed) between the markers of the doc.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

CASES = (
    ("seed", "seed (default): D as printed, seed engine", []),
    ("drag", "deflection drag, seed engine, design model as printed",
     ["--perturb", "surface_drag=1"]),
    ("drag_dm", "deflection drag, seed engine, design model with the term",
     ["--perturb", "surface_drag=1", "--set", "controller.deflection_drag=true"]),
    ("parker_printed", "parker engine + deflection drag, design model as printed",
     ["--scenario", "parker", "--set", "controller.deflection_drag=false"]),
    ("parker", "`--scenario parker` (parker engine, drag, term in design model)",
     ["--scenario", "parker"]),
)
COLUMNS = (("choked", "choked", "{}"), ("min Phi_ch - Phi", "min_phi_margin", "{:.4f}"),
           ("min Phi_cmd - Phi_0", "min_phi_cmd_above_phi0", "{:.4f}"),
           ("V(T) [ft/s]", "final_V", "{:.2f}"), ("kappa(T)", "final_kappa", "{:.4f}"),
           ("rho(T)", "final_rho", "{:.4f}"), ("climb over [s]", "climb_over_time", "{:.1f}"))
BEGIN, END = "<!-- vehicle_study: begin -->", "<!-- vehicle_study: end -->"


def run(out: Path) -> list[tuple[str, dict]]:
    rows = []
    for key, label, args in CASES:
        d = out / key
        cmd = [sys.executable, "-m", "orchestrator", "climb", "--no-figures", "--quiet",
               "--out", str(d), *args]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        rows.append((label, json.loads((d / "summary.json").read_text())["guided"]))
    return rows


def table(rows) -> str:
    lines = ["| case | " + " | ".join(c[0] for c in COLUMNS) + " |",
             "|---" * (len(COLUMNS) + 1) + "|"]
    for label, s in rows:
        cells = ["-" if s.get(k) is None else f.format(s[k]) for _, k, f in COLUMNS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.vehicle_study")
    ap.add_argument("--out", type=Path, default=Path("results") / "vehicle_study")
    ap.add_argument("--doc", type=Path, default=Path("docs") / "vehicle.md")
    args = ap.parse_args(argv)
    text = table(run(args.out))
    print(text)
    doc = args.doc.read_text()
    if BEGIN in doc and END in doc:
        head, rest = doc.split(BEGIN, 1)
        doc = head + BEGIN + "\n" + text + "\n" + END + rest.split(END, 1)[1]
        args.doc.write_text(doc)
        print(f"wrote the table into {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
