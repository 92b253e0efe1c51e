"""The climb's plain-text outputs: the runs' numbers side by side (summary.txt)
and the --no-guidance report."""
from __future__ import annotations

from pathlib import Path


TABLE_ROWS = (("choked", "choked", "{}"), ("choke time [s]", "choke_time", "{:.3f}"),
              ("min Phi_ch - Phi", "min_phi_margin", "{:.4f}"),
              ("min Phi_ch - Phi_cmd", "min_phi_cmd_margin", "{:.4f}"),
              ("min Phi_cmd - Phi_0", "min_phi_cmd_above_phi0", "{:.4f}"),
              ("steps Phi_cmd <= Phi_0", "steps_phi_cmd_below_phi0", "{}"),
              ("steps Phi_cmd >= Phi_ch", "steps_phi_cmd_above_phi_ch", "{}"),
              ("end time [s]", "final_time", "{:.2f}"), ("final V [ft/s]", "final_V", "{:.3f}"),
              ("final h [ft]", "final_h", "{:.1f}"), ("trim h at V_final [ft]", "trim_h_final", "{:.1f}"),
              ("final alpha [deg]", "final_alpha_deg", "{:.4f}"),
              ("final kappa [1/s]", "final_kappa", "{:.4f}"), ("final rho", "final_rho", "{:.4f}"),
              ("peak rho", "rho_peak", "{:.4f}"), ("peak rho at [s]", "rho_peak_time", "{:.2f}"),
              ("climb over at [s]", "climb_over_time", "{:.2f}"),
              ("rho falls after it", "rho_monotone_after_climb", "{}"),
              ("wall time [s]", "wall_time_s", "{:.2f}"),
              ("real-time factor", "real_time_factor", "{:.1f}"))


def summary_table(runs: dict, rows=TABLE_ROWS) -> str:
    """The per-run numbers side by side (plain text)."""
    names = list(runs)
    w = max([14] + [len(n) + 2 for n in names])
    lw = max([26] + [len(label) + 1 for label, _, _ in rows])
    lines = [" " * lw + "".join(f"{n:>{w}s}" for n in names)]
    for label, key, fmt in rows:
        cells = []
        for n in names:
            v = runs[n].get(key)
            cells.append("-" if v is None else fmt.format(v))
        lines.append(f"{label:{lw}s}" + "".join(f"{c:>{w}s}" for c in cells))
    return "\n".join(lines)


def report(summary: dict, out: Path) -> None:
    c = summary["choke"]
    if c is not None:
        verb = "run stopped" if c["stopped"] else "run continued"
        print(f"choke: Phi = {c['Phi']:.4f} >= Phi_ch = {c['Phi_ch']:.4f} at t = "
              f"{c['time']:.6g} s ({verb})")
    f = summary["final"]
    print(f"t = {summary['end_time']:.6g} s: V = {f['V']:.3f} ft/s (V~ = {f['V_tilde']:.3g}), "
          f"h = {f['h']:.1f} ft (h~ = {f['h_tilde']:.3g}), alpha = {f['alpha_deg']:.4f} deg; "
          f"inputs inside Table I: {summary['inputs_inside_table_I']}; "
          f"estimates inside Theta: {summary['estimates_inside_Theta']}")
    print(f"wrote {out}/unguided.csv and {out}/summary.json")
