"""The tuning input v2 of eq. (11): the seed's guided climb for a range of its weight sigma2.

    python -m studies.v2_study [--out docs/v2.md] [--stop 300] [--step 0.02]
                               [--sigma2 1 10 ...] [--quiet]

v2 = Gamma2 l2 rho / sigma2 (hypersonic/laws/guidance.py, SIGMA2); sigma2 = 1 is
eq. (11) as printed, "off" is v2 = 0 (sigma2 = inf). Each row is one run of
the monolithic sampled loop (hypersonic.closed_loop.SampledLoop: the
co-simulation's schedule and results, without the FMI layer), nominal vehicle,
static Table I saturations, stopped at the first choke. The table (markdown)
is written to --out with the definitions of its columns; docs/guidance.md
(section 3) draws the conclusion.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from hypersonic.closed_loop import SampledLoop
from hypersonic.laws.guidance import SIGMA2
from hypersonic.params import ENVELOPE, PHI_0
from hypersonic.scenario import SEED

from studies.climb import run_summary
from studies.parameter_sets import guided_parameters

# the sweep: eq. (11) as printed (1) to 1e12 by decades, then v2 off
DECADES = tuple(10.0 ** k for k in range(13))
# ... and the two principled weights (docs/guidance.md, section 3): the default
# g2 / g1 (equal relative parameter errors weigh equally in both loops) and
# V_inf*^2 (W in (ft/s)^2 throughout: gamma~ counted as the normal velocity error
# V gamma~ of the velocity vector)
PRINCIPLED = {"default g2/g1": None, "V_inf^2": SEED.V_inf ** 2}
# v2 off: the largest float (the FMU refuses inf): v2 = Gamma2 l2 rho / sigma2 is then
# below 1e-300, under the rounding of any nonzero rate it is added to
OFF = sys.float_info.max
V_TOL, H_TOL = 1.0, 1.0          # settling: |V - V_inf| <= 1 ft/s and |h - h_ref| <= 1 ft
SAT_TOL = 1e-9                   # a deflection within this of its Table I limit is saturated


def run_row(sigma2: float, stop: float = SEED.stop_guided, step: float = SEED.step,
            extra: dict | None = None) -> dict:
    """One guided climb with weight sigma2 (OFF: v2 off); its row of the table."""
    values = guided_parameters(SEED.V0, SEED.V_inf, SEED.qbar, SEED.alpha, SEED.saturate, None,
                               extra={"guidance.sigma2": sigma2, **(extra or {})})
    loop = SampledLoop(values)
    frame = loop.run(stop, step, stop_when_choked=True)
    return row_of(frame, sigma2, loop.parts, stop, SEED.V_inf)


def row_of(frame, sigma2: float, parts, stop: float, v_final: float) -> dict:
    """The table's columns from one run's frame (see COLUMNS)."""
    s = run_summary(frame, v_final)
    t = frame["time"].to_numpy()
    h_t = frame["controller.h_tilde"].to_numpy()
    V = frame["plant.V"].to_numpy()
    cmd = frame["controller.Phi_cmd"].to_numpy()
    ch = frame["plant.Phi_ch"].to_numpy()
    sat = 0
    for name in ("delta_c", "delta_e"):
        lo, hi = ENVELOPE[name][:2]
        d = frame[f"plant.{name}"].to_numpy()
        sat += int(np.count_nonzero((d <= lo + SAT_TOL) | (d >= hi - SAT_TOL)))
    far = np.flatnonzero((np.abs(V - v_final) > V_TOL) | (np.abs(h_t) > H_TOL))
    reached = t[-1] >= stop - 1e-9
    if not far.size:
        settle = 0.0
    elif far[-1] + 1 < len(t):
        settle = float(t[far[-1] + 1])
    else:
        settle = None
    theta2 = frame.attrs["estimates"][1]
    nominal = parts.theta0[1]
    rel = relative_distance(theta2, nominal)
    inside = bool(np.all((cmd > PHI_0) & (cmd < ch)))
    stable = bool(reached and not s["choked"] and inside and sat == 0)
    return {"sigma2": sigma2, "stable": stable, "choked": s["choked"],
            "choke_time": s["choke_time"], "end_time": float(t[-1]),
            "min_phi_cmd_margin": float(np.min(ch - cmd)),
            "min_phi_cmd_above_phi0": float(np.min(cmd - PHI_0)),
            "saturated_steps": sat, "max_abs_h_tilde": float(np.max(np.abs(h_t))),
            "h_tilde_T": float(h_t[-1]), "theta2_rel_T": rel, "rho_T": s["final_rho"],
            "settling_time": settle, "V_T": float(V[-1]), "theta2_T": tuple(theta2)}


def relative_distance(a, b) -> float:
    """max_j |a_j / b_j - 1|."""
    return max(abs(x / y - 1.0) for x, y in zip(a, b))


def principled() -> dict[float, str]:
    """{sigma2: name} of the principled weights."""
    return {(SIGMA2 if v is None else v): k for k, v in PRINCIPLED.items()}


def default_sigmas() -> list[float]:
    return sorted(set(DECADES) | set(principled())) + [OFF]


def label(sigma2: float) -> str:
    if sigma2 >= OFF:
        return "off (v2 = 0)"
    name = principled().get(sigma2)
    if name is not None:
        return f"**{sigma2:.4g} ({name})**"
    k = math.log10(sigma2)
    return f"1e{k:.0f}" if abs(k - round(k)) < 1e-12 else f"{sigma2:.3g}"


HEADER = ("| sigma2 | stable? | min Phi_ch - Phi_cmd | min Phi_cmd - Phi_0 | max abs h~ [ft] "
          "| h~(T) [ft] | theta2_hat(T) from nominal | theta2_hat(T) from v2 off | rho(T) | "
          "settling time [s] |\n|---|---|---|---|---|---|---|---|---|---|")


def table_line(r: dict, off: dict | None = None) -> str:
    if r["stable"]:
        st = "yes"
    elif r["choked"]:
        st = f"no: choke at {r['choke_time']:.2f} s"
    else:
        st = f"no ({r['saturated_steps']} saturated steps)" if r["saturated_steps"] else "no"
    settle = "not by T" if r["settling_time"] is None else f"{r['settling_time']:.1f}"
    from_off = "-" if off is None else f"{relative_distance(r['theta2_T'], off['theta2_T']):.3g}"
    return (f"| {label(r['sigma2'])} | {st} | {r['min_phi_cmd_margin']:.4f} | "
            f"{r['min_phi_cmd_above_phi0']:.4f} | {r['max_abs_h_tilde']:.3g} | "
            f"{r['h_tilde_T']:.3g} | {r['theta2_rel_T']:.3g} | {from_off} | {r['rho_T']:.3g} | "
            f"{settle} |")


def markdown(rows, stop: float, step: float) -> str:
    lines = [
        "# The tuning input v2: the paper's climb against its weight sigma2",
        "",
        "Generated by `python -m studies.v2_study --out docs/v2.md` (do not edit by "
        "hand); the conclusion is in docs/guidance.md, section 3.",
        "",
        f"Guided climb 9000 -> 10500 ft/s at 1800 psf, nominal vehicle, {stop:g} s, step "
        f"{step:g} s, static Table I saturations; monolithic sampled loop "
        "(hypersonic.closed_loop.SampledLoop, equal to the co-simulation bit for bit). "
        "v2 = Gamma2 l2 rho / sigma2; sigma2 = 1 is eq. (11) as printed.",
        "",
        HEADER,
    ]
    off = next((r for r in rows if r["sigma2"] >= OFF), None)
    lines += [table_line(r, off) for r in rows]
    lines += [
        "",
        "Columns:",
        "",
        "- stable?: ran to T without choke, the controller's commanded Phi (law 3, before "
        "saturation) strictly inside (Phi_0, Phi_ch) at every step, and neither surface "
        "at a Table I limit at any step.",
        "- min margins: over the run, of the commanded Phi (`controller.Phi_cmd`) against "
        "the plant's Phi_ch and against Phi_0 = 0.05.",
        "- h~ = h - h_ref (`controller.h_tilde`); T is the end of the run.",
        "- theta2_hat(T): max_j |theta2_hat_j / theta2_j - 1| at T; the vehicle is the "
        "nominal one, so theta2 (the truth) is the nominal, and Theta2 is nominal "
        "(1 +- 0.25): 0.25 is its boundary. \"from v2 off\": max_j |theta2_hat_j / "
        "theta2_hat_off_j - 1| against the v2-off run's theta2_hat(T), v2's own share "
        "(the rest is the gradient term's, on a plant whose bending the design model "
        "leaves out).",
        "- rho(T): the guidance's rho at T (rho(0) = 1).",
        f"- settling time: the first time after which |V - V_inf| <= {V_TOL:g} ft/s and "
        f"|h~| <= {H_TOL:g} ft until T; \"not by T\" if not so at T.",
        "",
    ]
    return "\n".join(lines)


def sweep(sigmas, stop: float, step: float, quiet: bool = True):
    rows = []
    for s2 in sigmas:
        r = run_row(s2, stop, step)
        rows.append(r)
        if not quiet:
            print(table_line(r), flush=True)
    return rows


def _sigma(text: str) -> float:
    if text.lower() in ("off", "inf"):
        return OFF
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"sigma2 must be a number or 'off', got {text!r}")
    if not v > 0.0:
        raise argparse.ArgumentTypeError(f"sigma2 must be > 0, got {text!r}")
    return v


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.v2_study", description=__doc__.split(
        "\n\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="markdown file to write the table to")
    ap.add_argument("--stop", type=_positive, default=300.0, help="stop time [s] (300)")
    ap.add_argument("--step", type=_positive, default=0.02, help="communication step [s] (0.02)")
    ap.add_argument("--sigma2", type=_sigma, nargs="+", default=None,
                    help="weights to run ('off': v2 = 0); default 1, 1e1, ..., 1e12, the "
                         "principled weights, off")
    ap.add_argument("--quiet", action="store_true",
                    help="do not print each row as its climb finishes")
    args = ap.parse_args(argv)
    sigmas = args.sigma2 or default_sigmas()
    if args.out is not None:
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.touch()
        except OSError as e:
            print(f"error: cannot write {args.out}: {e.strerror}", file=sys.stderr)
            return 1
    if not args.quiet:
        print(HEADER)
    rows = sweep(sigmas, args.stop, args.step, args.quiet)
    if args.out is not None:
        args.out.write_text(markdown(rows, args.stop, args.step))
        if not args.quiet:
            print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
