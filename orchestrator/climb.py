"""`python -m orchestrator climb`: the seed's climb (Sec. V) as a co-simulation.

    python -m orchestrator climb --no-guidance --kappa 75 --v-final 10500 --stop 400 --out DIR

runs plant + controller + guidance (fixed-kappa mode: the seed's reference
without adaptive guidance) and writes DIR/unguided.csv (the columns `orchestrator
run` writes), DIR/summary.json and DIR/system.ssp. The orchestrator watches
plant.choked: by default the run stops at the first choke, as the seed says its
run should have (the scramjet no longer works), and the time is reported;
--keep-going notes the choke and continues. Set-points whose trim is not
feasible (Phi_0 < Phi_trim < Phi_ch, inside Table I) are refused before
anything runs (reading-the-paper.md, point 6).

Python API: run_unguided(out, kappa=..., v_final=..., ...) -> (frame, summary).
FMUs: taken from --build (default ./build), rebuilt there when missing or older
than their sources.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from hypersonic.controller import DEFAULT_WIDTH

from .errors import OrchestratorError

ROOT = Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0
COMPONENTS = ("plant", "controller", "guidance")
# Communication step (chosen, docs/controller.md): the largest round step whose
# Nyquist frequency (157 rad/s) is above the third bending mode (109.1 rad/s);
# 10, 20, 50 and 100 ms give the same tracking errors to 3e-5 ft/s and 3e-5 ft.
STEP = 0.02
TABLE_I_INPUTS = ("Phi", "delta_c", "delta_e")


class ClimbError(OrchestratorError):
    """A climb that cannot run (infeasible set-point, missing FMU)."""


# --- FMUs and system -------------------------------------------------------------
def _newest_source(name: str) -> float:
    files = [ROOT / "fmus" / name / f"{name}.py"]
    files += [p for p in (ROOT / "hypersonic").rglob("*") if p.suffix in (".py", ".json")]
    return max(p.stat().st_mtime for p in files)


def ensure_fmus(build_dir: Path) -> dict[str, Path]:
    """{component: FMU} from build_dir, (re)building the missing or stale ones."""
    sys.path.insert(0, str(ROOT))
    try:
        import build_fmus
    finally:
        sys.path.remove(str(ROOT))
    build_dir = Path(build_dir)
    build_dir.mkdir(parents=True, exist_ok=True)
    scripts, fmus = build_fmus.sources(COMPONENTS), {}
    for name in COMPONENTS:
        fmu = build_dir / f"{name}.fmu"
        if not fmu.is_file() or fmu.stat().st_mtime < _newest_source(name):
            built, problems = build_fmus.build_one(name, scripts[name], build_dir)
            if built is None or problems:
                raise ClimbError(f"cannot build {name}.fmu: {'; '.join(problems)}")
        fmus[name] = fmu
    return fmus


def check_setpoints(v_initial: float, v_final: float, qbar: float, alpha: float) -> None:
    """Refuse set-points whose nominal trim is outside Table I or not feasible."""
    from hypersonic.envelope import violations
    from hypersonic.model import Vehicle
    from hypersonic.params import PHI_0
    from hypersonic.spline import phi_ch
    from hypersonic.trim import trim

    vehicle = Vehicle()
    for label, V in (("initial", v_initial), ("final", v_final)):
        t = trim(vehicle, V, qbar, alpha)
        values = dict(V=V, h=t.h, gamma=0.0, theta=alpha, Q=0.0, alpha=alpha, qbar=qbar,
                      Phi=t.Phi, delta_c=t.delta_c, delta_e=t.delta_e)
        limit = phi_ch(alpha, qbar, V)
        if not PHI_0 < t.Phi < limit:
            raise ClimbError(f"{label} set-point V = {V} ft/s, qbar = {qbar} psf, alpha = "
                             f"{alpha / DEG:g} deg is not feasible: trim Phi = {t.Phi:.4f} "
                             f"not inside (Phi_0 = {PHI_0}, Phi_ch = {limit:.4f})")
        bad = violations(values)
        if bad:
            raise ClimbError(f"{label} set-point V = {V} ft/s, qbar = {qbar} psf, alpha = "
                             f"{alpha / DEG:g} deg: its trim is outside Table I ({'; '.join(bad)})")


def parameters(kappa: float, v_initial: float, v_final: float, qbar: float, alpha: float,
               saturate: bool, multipliers: dict[str, float] | None) -> dict[str, object]:
    values = {"plant.V_init": v_initial, "plant.qbar_init": qbar, "plant.alpha_init": alpha,
              "guidance.V0_star": v_initial, "guidance.Vinf_star": v_final,
              "guidance.qbar_star": qbar, "guidance.alpha0_star": alpha,
              "guidance.alpha_star": alpha, "guidance.kappa_star": kappa,
              "guidance.fixed_kappa": True, "controller.saturate": saturate}
    for group, factor in (multipliers or {}).items():
        values[f"plant.k_{group}"] = factor
    return values


# --- the run ----------------------------------------------------------------------
def run_unguided(out, kappa: float = 75.0, v_final: float = 10500.0, stop: float = 400.0,
                 step: float = STEP, *, v_initial: float = 9000.0, qbar: float = 1800.0,
                 alpha: float = 2.0 * DEG, saturate: bool = True,
                 multipliers: dict[str, float] | None = None, keep_going: bool = False,
                 assess_from: float = 200.0, fmus: dict[str, Path] | None = None,
                 build_dir: Path | None = None, extra: dict[str, object] | None = None,
                 record_every: int = 1, quiet: bool = True):
    """Run the fixed-kappa climb; write out/unguided.csv and out/summary.json.

    A run that fails part-way (e.g. the vehicle departs after a choke with
    keep_going) returns its results so far, with summary["error"] set."""
    from .simulation import simulate
    from .system_file import write_system

    check_setpoints(v_initial, v_final, qbar, alpha)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fmus = fmus or ensure_fmus(build_dir or ROOT / "build")
    values = parameters(kappa, v_initial, v_final, qbar, alpha, saturate, multipliers)
    values.update(extra or {})
    ssp = write_system(out, {n: fmus[n] for n in COMPONENTS}, values, (0.0, stop, step))
    error = None
    try:
        frame = simulate(ssp, stop=stop, step=step, stop_when="plant.choked",
                         keep_going=keep_going, quiet=quiet, record_every=record_every)
    except OrchestratorError as e:  # a run that fails part-way is still reported
        if e.results is None or e.results.empty:
            raise
        frame, error = e.results, str(e)
    frame.to_csv(out / "unguided.csv", index=False)
    widths = [float(values.get(f"controller.Theta{i}_width", DEFAULT_WIDTH)) for i in (1, 2, 3)]
    summary = summarize(frame, assess_from, widths)
    summary["error"] = error
    summary["scenario"] = dict(case="unguided", kappa=kappa, V0=v_initial, V_final=v_final,
                               qbar=qbar, alpha_deg=alpha / DEG, saturate=saturate,
                               multipliers=multipliers or {}, stop=stop, step=step,
                               keep_going=keep_going, parameters=values)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return frame, summary


# --- summary ----------------------------------------------------------------------
def summarize(frame, assess_from: float, widths=(DEFAULT_WIDTH,) * 3) -> dict:
    """Choke, final tracking, input and estimate bounds of one run's frame."""
    run = frame.attrs.get("run", {})
    last = frame.iloc[-1]
    late = frame[frame["time"] >= assess_from - 1e-9]
    summary = {"end_time": float(last["time"]), "wall_time_s": run.get("wall_time_s"),
               "events": frame.attrs.get("events", []), "choke": choke(frame),
               "final": tracking(last), "inputs": input_ranges(frame),
               "estimates_inside_Theta": estimates_inside(frame, widths)}
    summary["inputs_inside_table_I"] = all(r["inside"] for r in summary["inputs"].values())
    summary["assessed_from"] = assess_from
    summary["max_errors_from_assessed"] = (None if late.empty else {
        "V_tilde": float(late["controller.V_tilde"].abs().max()),
        "h_tilde": float(late["controller.h_tilde"].abs().max()),
        "alpha_minus_ref_deg": float(((late["plant.alpha"] - late["guidance.alpha_ref"])
                                      .abs() / DEG).max())})
    return summary


def choke(frame) -> dict | None:
    for event in frame.attrs.get("events", []):
        if event["variable"] == "plant.choked":
            row = frame[frame["time"] >= event["time"] - 1e-12].iloc[0]
            return {"time": event["time"], "stopped": event["stopped"],
                    "Phi": float(row["plant.Phi"]), "Phi_ch": float(row["plant.Phi_ch"])}
    return None


def tracking(row) -> dict:
    return {"V": float(row["plant.V"]), "V_ref": float(row["guidance.V_ref"]),
            "h": float(row["plant.h"]), "h_ref": float(row["guidance.h_ref"]),
            "alpha_deg": float(row["plant.alpha"] / DEG),
            "V_tilde": float(row["controller.V_tilde"]),
            "h_tilde": float(row["controller.h_tilde"]), "qbar": float(row["plant.qbar"])}


def input_ranges(frame) -> dict:
    from hypersonic.params import ENVELOPE

    ranges = {}
    for name in TABLE_I_INPUTS:
        lo, hi, _ = ENVELOPE[name]
        column = frame[f"plant.{name}"]
        ranges[name] = {"min": float(column.min()), "max": float(column.max()),
                        "inside": bool(column.min() >= lo and column.max() <= hi)}
    return ranges


def estimates_inside(frame, widths) -> bool:
    """Every estimate inside its box Theta_i = nominal (1 +- width_i)."""
    from hypersonic.controller import NOMINAL
    from hypersonic.design_model import THETA1, THETA2, THETA3

    for i, (names, width) in enumerate(zip((THETA1, THETA2, THETA3), widths)):
        for name, c in zip(names, NOMINAL[i]):
            column = frame[f"controller.theta{i + 1}_{name}"]
            if (column - c).abs().max() > width * abs(c) * (1.0 + 1e-12):  # rounding
                return False
    return True


# --- command line -------------------------------------------------------------------
def register(subparsers) -> None:
    p = subparsers.add_parser("climb", help="the seed's climb at constant qbar (Sec. V)")
    p.add_argument("--no-guidance", action="store_true",
                   help="fixed prefilter gain (eq. 6 with kappa constant), no adaptive guidance")
    p.add_argument("--kappa", type=float, default=75.0, help="prefilter gain [1/s] (75)")
    p.add_argument("--v-initial", type=float, default=9000.0, help="initial trim V [ft/s]")
    p.add_argument("--v-final", type=float, default=10500.0, help="final V [ft/s] (10500)")
    p.add_argument("--qbar", type=float, default=1800.0, help="dynamic pressure [psf] (1800)")
    p.add_argument("--alpha-deg", type=float, default=2.0, help="angle of attack [deg] (2)")
    p.add_argument("--stop", type=float, default=400.0, help="stop time [s] (400)")
    p.add_argument("--step", type=float, default=STEP, help=f"communication step [s] ({STEP})")
    p.add_argument("--no-saturation", action="store_true",
                   help="no static saturation of Phi, delta at the Table I limits")
    p.add_argument("--perturb", action="append", default=[], metavar="GROUP=M",
                   help="multiply the plant's coefficient group GROUP by M (repeatable)")
    p.add_argument("--keep-going", action="store_true",
                   help="report the first choke and continue instead of stopping")
    p.add_argument("--assess-from", type=float, default=200.0,
                   help="summary: largest tracking errors from this time on [s]")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.VARIABLE=VALUE",
                   help="any other parameter")
    p.add_argument("--build", type=Path, default=ROOT / "build", help="folder of the FMUs")
    p.add_argument("--record-every", type=int, default=1, metavar="N")
    p.add_argument("--out", type=Path, default=Path("results"))
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=command_climb)


def _pairs(items, convert):
    pairs = {}
    for text in items:
        key, sep, value = text.partition("=")
        if not sep:
            raise SystemExit(f"error: expected NAME=VALUE, got {text!r}")
        pairs[key.strip()] = convert(value.strip())
    return pairs


def command_climb(args) -> int:
    if not args.no_guidance:
        print("error: the adaptive guidance is not in the climb command yet; "
              "use --no-guidance", file=sys.stderr)
        return 2
    try:
        frame, summary = run_unguided(
            args.out, args.kappa, args.v_final, args.stop, args.step,
            v_initial=args.v_initial, qbar=args.qbar, alpha=args.alpha_deg * DEG,
            saturate=not args.no_saturation, multipliers=_pairs(args.perturb, float),
            keep_going=args.keep_going, assess_from=args.assess_from,
            build_dir=args.build, extra=_pairs(args.set, str),
            record_every=args.record_every, quiet=args.quiet)
    except OrchestratorError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    report(summary, args.out)
    if summary["error"]:
        print(f"error: {summary['error']}", file=sys.stderr)
        return 1
    return 0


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
