"""Regenerate the figures the README quotes, from the runs and benchmarks that measure them.

    python scripts/readme_figures.py [--climb DIR] [--bench] [--check]

The README's numbers sit in blocks between `<!-- generated: NAME -->` and
`<!-- end generated: NAME -->`; this script rewrites each block, and nothing
else, from:

- trim: hypersonic.vehicle.trim at the seed's two set-points;
- climb: the seed's climb, as `python -m orchestrator climb` writes it (DIR, or
  a fresh run in a temporary folder): DIR/summary.json, DIR/guided.parquet and
  the unguided run continued past its choke (DIR/unguided_continued.csv);
- performance: docs/bench/*.json, which the benchmarks write with `--json`
  (--bench runs them first, which takes a few minutes).

--check writes nothing and exits 1 when a block differs from what it would
write (tests/test_climb.py runs the same comparison on its own climb).
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from hypersonic.params import DEG  # noqa: E402

README = ROOT / "README.md"
BENCH = ROOT / "docs" / "bench"
BENCHMARKS = ("bench_climb", "bench_cosim_vs_monolithic", "bench_vs_ecos", "bench_sweep_scaling")
SURFACE_LIMIT = 20.0 * DEG  # Table I, |delta_c|, |delta_e| <= 20 deg
BLOCK = re.compile(r"(<!-- generated: (\w+) -->\n)(.*?)(<!-- end generated: \2 -->)", re.S)


# ----- the blocks -------------------------------------------------------------------
def trim_block() -> str:
    from hypersonic.vehicle.model import Vehicle
    from hypersonic.scenario import SEED
    from hypersonic.vehicle.spline import phi_ch
    from hypersonic.vehicle.trim import trim

    qbar, alpha = SEED.qbar, SEED.alpha
    rows = ["| V [ft/s] | h [ft] | Phi | delta_c [deg] | delta_e [deg] | Phi_ch |",
            "|---|---|---|---|---|---|"]
    for V in (SEED.V0, SEED.V_inf):
        t = trim(Vehicle(), V, qbar, alpha)
        rows.append(f"| {V:.0f} | {t.h:,.0f} | {t.Phi:.4f} | {t.delta_c / DEG:.2f} | "
                    f"{t.delta_e / DEG:.2f} | {phi_ch(alpha, qbar, V):.3f} |")
    return "\n".join(rows) + "\n"


def climb_figures(summary: dict, guided, unguided) -> dict[str, str]:
    """The climb's quoted numbers, formatted, from its outputs."""
    import numpy as np

    g, u = guided, unguided
    t = g["time"].to_numpy()
    margin = (g["plant.Phi_ch"] - g["plant.Phi"]).to_numpy()
    v_inf = float(summary["guided"]["scenario"]["V_final"])
    reached = t[np.nonzero(v_inf - g["guidance.V_ref"].to_numpy() < 1.0)[0][0]]
    climbing = t <= reached
    kappa = g["guidance.kappa"].to_numpy()[climbing]
    choke = summary["unguided"]["choke_time"]
    at_choke = u.index[u["time"] >= choke][0]
    saturated = np.nonzero((np.abs(u["plant.delta_c"]) >= SURFACE_LIMIT * (1 - 1e-9))
                           & (np.abs(u["plant.delta_e"]) >= SURFACE_LIMIT * (1 - 1e-9)))[0]
    s = summary["guided"]
    return {
        "unguided: first choke": f"t = {choke:.3g} s",
        "unguided: Phi and Phi_ch there": f"{u['plant.Phi'][at_choke]:.3g} and "
                                          f"{u['plant.Phi_ch'][at_choke]:.3g}",
        "unguided, continued: leaves Table I at": f"t = {u['time'].iloc[-1]:.2g} s",
        "unguided: both surfaces at +-20 deg from":
            f"t = {u['time'].iloc[saturated[0]]:.2g} s" if len(saturated) else "never",
        "guided: the trim's Phi, Phi at t = 0": f"{g['plant.Phi_trim'].iloc[0]:.3f}, "
                                                f"{g['plant.Phi'].iloc[0]:.3f}",
        "guided: Phi_ch - Phi at t = 0": f"{margin[0]:.3f}",
        "guided: smallest Phi_ch - Phi": f"{s['min_phi_margin']:.3f} at "
                                         f"t = {s['min_phi_margin_time']:.3g} s",
        "guided: smallest Phi - Phi_0 (commanded)": f"{s['min_phi_cmd_above_phi0']:.4f}",
        "guided: delta_c": f"{g['plant.delta_c'].min() / DEG:.1f} to "
                           f"{g['plant.delta_c'].max() / DEG:.1f} deg",
        "guided: delta_e": f"{g['plant.delta_e'].min() / DEG:.1f} to "
                           f"{g['plant.delta_e'].max() / DEG:.1f} deg",
        "guided: V_ref within 1 ft/s of V_inf": f"t = {reached:.0f} s",
        "guided: largest abs(V - V_ref)":
            f"{(g['plant.V'] - g['guidance.V_ref']).abs().max():.2g} ft/s",
        "guided: kappa during the climb": f"{kappa.min():.2g} to {kappa.max():.2g} 1/s",
        "guided: rho's peak": f"{s['rho_peak']:.2g} at t = {s['rho_peak_time']:.0f} s",
        "guided: rho when the climb is over": f"{s['rho_at_climb_over']:.2g} "
                                              f"(t = {s['climb_over_time']:.0f} s)",
        "guided: rho, kappa at the end": f"{s['final_rho']:.2g}, {s['final_kappa']:.4g} 1/s "
                                         f"(t = {s['final_time']:.0f} s)",
        "guided: V at the end": f"{s['final_V']:.2f} ft/s",
    }


def climb_block(summary: dict, guided, unguided) -> str:
    rows = ["| quantity | value |", "|---|---|"]
    rows += [f"| {k} | {v} |" for k, v in climb_figures(summary, guided, unguided).items()]
    return "\n".join(rows) + "\n"


def read_climb(folder: Path):
    import pandas as pd

    folder = Path(folder)
    summary = json.loads((folder / "summary.json").read_text())
    guided = pd.read_parquet(folder / "guided.parquet")
    continued = folder / "unguided_continued.csv"
    unguided = pd.read_csv(continued if continued.is_file() else folder / "unguided.csv")
    return summary, guided, unguided


def performance_block(bench: Path = BENCH) -> str:
    """The benchmarks' headline figures, from their --json records."""
    def load(name):
        path = bench / f"{name}.json"
        return json.loads(path.read_text()) if path.is_file() else None

    rows = ["| target | measured | by | when (1-min load before) |", "|---|---|---|---|"]
    lines = (
        ("bench_climb", "guided climb real-time factor >= 100",
         lambda r: f"{r['real_time_factor']:.1f} ({r['us_per_step']:.0f} us per step)"),
        ("bench_cosim_vs_monolithic", "co-simulation / monolithic (a) <= 1.5",
         lambda r: f"{r['ratio_like_for_like']:.2f} like for like, "
                   f"{r['ratio_recording_all']:.2f} recording everything"),
        ("bench_vs_ecos", "orchestrator / ecos <= 1.0",
         lambda r: f"{r['ratio_jacobi']:.2f} (Jacobi, like for like)"),
        ("bench_sweep_scaling", "2-worker scaling efficiency >= 80%",
         lambda r: f"{100 * r['efficiency']:.0f}%"),
    )
    for name, target, text in lines:
        record = load(name)
        if record is None:
            rows.append(f"| {target} | not measured | `python benchmarks/{name}.py` | |")
            continue
        rows.append(f"| {target} | {text(record['results'])} | "
                    f"`python benchmarks/{name}.py` | {record['date']} "
                    f"({record['machine']['load']:.2f}) |")
    return "\n".join(rows) + "\n"


# ----- the README -------------------------------------------------------------------
def blocks(text: str) -> dict[str, str]:
    return {m.group(2): m.group(3) for m in BLOCK.finditer(text)}


def rewrite(text: str, new: dict[str, str]) -> str:
    missing = set(new) - set(blocks(text))
    if missing:
        raise SystemExit(f"readme_figures: README has no block {sorted(missing)}")
    return BLOCK.sub(lambda m: m.group(1) + new.get(m.group(2), m.group(3)) + m.group(4), text)


def run_climb(folder: Path) -> Path:
    # with the figures: drawing them continues the unguided run past its choke
    # (unguided_continued.csv), which the climb block quotes
    subprocess.run([sys.executable, "-m", "orchestrator", "climb", "--out", str(folder),
                    "--quiet"], cwd=ROOT, check=True)
    return folder


def run_benchmarks() -> None:
    BENCH.mkdir(parents=True, exist_ok=True)
    for name in BENCHMARKS:
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / f"{name}.py"),
                        "--json", str(BENCH / f"{name}.json")], cwd=ROOT, check=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--climb", type=Path, metavar="DIR",
                        help="a climb's output folder (default: run the climb afresh)")
    parser.add_argument("--bench", action="store_true",
                        help="run the benchmarks first (writes docs/bench/*.json)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 when a block is not current")
    args = parser.parse_args(argv)
    if args.bench:
        run_benchmarks()
    with tempfile.TemporaryDirectory(prefix="readme-climb-") as tmp:
        folder = args.climb or run_climb(Path(tmp) / "climb")
        new = {"trim": trim_block(), "climb": climb_block(*read_climb(folder)),
               "performance": performance_block()}
    text = README.read_text(encoding="utf-8")
    updated = rewrite(text, new)
    if args.check:
        stale = [k for k, v in new.items() if blocks(text).get(k) != v]
        print("README figures: " + (f"stale blocks {stale}" if stale else "current"))
        return 1 if stale else 0
    README.write_text(updated, encoding="utf-8")
    print(f"rewrote {len(new)} blocks of {README.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
