"""`python -m orchestrator accuracy`: co-simulation error against the continuous loop.

    python -m orchestrator accuracy [--stop 100] [--steps 0.1 0.05 0.025 0.02 0.01 0.005]
                                    [--substeps 0.002 0.005 0.01] [--out docs]
    python -m orchestrator accuracy --guided --stop 30 --steps 0.05 0.025 0.02 0.01 0.005
                                    --substeps --out docs/guided

Runs the climb as a co-simulation (the FMUs under the orchestrator) at each
communication step, and the monolithic reference (b) of hypersonic.closed_loop
(the same closed loop as one continuous system, DOP853 at rtol 1e-10) once;
the error of V, h and Phi (the fuel ratio the plant receives) is the largest
difference from (b) over the points t = 0, 0.1, 0.2, ... s (common to every
step in --steps: each must divide 0.1 s). The observed order between two
steps dt1 > dt2 is log(e1 / e2) / log(dt1 / dt2). The reference's own error is
estimated by its distance to the same integration at rtol 1e-8 (reported).
A second table varies the plant FMU's RK4 substep at the chosen step.

Writes OUT/accuracy.csv (both tables), OUT/accuracy.png (errors against step,
log-log) and prints the tables in Markdown (docs/accuracy.md quotes them).

Scenario: the fixed-kappa climb (guidance.fixed_kappa = true) with
kappa = --kappa (default 0.005 1/s, chosen: the largest round gain whose
start, V_ref_dot = 7.5 ft/s^2, stays inside the Phi margin at 9000 ft/s, so
that the run neither chokes nor saturates and measures the co-simulation's
error, not the saturation's), from 9000 to 10500 ft/s at 1800 psf, alpha 2 deg.

--guided: the guided climb instead (the adaptive guidance on: the parameter
set of studies.climb.guided_parameters, the seed's second simulation,
kappa_star = 75, from 9000 to 10500 ft/s at 1800 psf, alpha 2 deg); the
reference (b) is then integrated by LSODA (the kappa law is stiff), and the
tables add the errors of kappa and rho. --kappa does not apply.

Python API: study(...) -> (step table, substep table, reference info).
"""
from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hypersonic.closed_loop import ContinuousLoop, SampledLoop
from hypersonic.scenario import SEED

from orchestrator.cli import positive
from orchestrator.errors import OrchestratorError
from orchestrator.outdir import atomic, claim
from orchestrator.simulation import simulate
from orchestrator.system_file import write_system

from .build import BUILD_DIR, ensure_fmus
from .parameter_sets import one_system, scenario_parameters

GRID = 0.1            # s: comparison points, chosen: a multiple of every step studied
STEPS = (0.1, 0.05, 0.025, 0.02, 0.01, 0.005)
SUBSTEPS = (0.002, 0.005, 0.01)
SLOW_KAPPA = 0.005    # 1/s, see the module docstring
# Tolerances that choose the default step (chosen): the co-simulation's own error
# well below what a study of the climb looks at: V to 0.01 ft/s (1e-6 of V, under
# a thousandth of the 15 ft/s settling band), h to 1 ft (1e-5 of h, under the h_ref
# filter's own lag of several ft), Phi to 1e-4 (under 0.1% of the Phi margin, about
# 0.3 to 0.5 on the climb).
TOLERANCE = {"V": 0.01, "h": 1.0, "Phi": 1e-4}
NYQUIST_MODE = 109.1  # rad/s, the third bending mode (params omega3)
COLUMNS = {"V": "plant.V", "h": "plant.h", "Phi": "plant.Phi"}
GUIDED_COLUMNS = {**COLUMNS, "kappa": "guidance.kappa", "rho": "guidance.rho"}


def climb_values(kappa: float, multipliers=None) -> dict:
    """The seed's climb with kappa held fixed at `kappa`."""
    return scenario_parameters(SEED, guided=False, multipliers=multipliers, kappa=kappa)


def guided_values(multipliers=None) -> dict:
    """The seed's guided climb."""
    return scenario_parameters(SEED, guided=True, multipliers=multipliers)


def on_grid(frame, grid: float = GRID):
    t = frame["time"].to_numpy()
    k = np.round(t / grid)
    keep = np.abs(t - k * grid) < 1e-9
    return frame[keep].reset_index(drop=True)


def errors(frame, reference, columns=None) -> dict[str, float]:
    columns = columns or (GUIDED_COLUMNS if "guidance.rho" in reference else COLUMNS)

    a, b = on_grid(frame), on_grid(reference)
    if len(a) != len(b) or np.max(np.abs(a["time"].to_numpy() - b["time"].to_numpy())) > 1e-9:
        raise ValueError("the run and the reference do not share the comparison points")
    return {name: float(np.max(np.abs(a[c].to_numpy() - b[c].to_numpy())))
            for name, c in columns.items()}


def cosimulate(values: dict, stop: float, step: float, fmus: dict, workdir: Path):
    ssp = write_system(workdir, one_system(fmus), values, (0.0, stop, step))
    return simulate(ssp, stop=stop, step=step, quiet=True)


def study(stop: float = 100.0, steps=STEPS, substeps=SUBSTEPS, kappa: float = SLOW_KAPPA,
          fmus: dict | None = None, rtol: float = 1e-10, engine: str = "cosim",
          log=None, guided: bool = False):
    """Run the study; return (step rows, substep rows, reference info).

    engine "cosim" runs the FMUs under the orchestrator; "monolithic" runs the
    sampled loop (a) instead (equal to rounding, tests/test_monolithic.py).
    guided: the guided climb (adaptive guidance; kappa does not apply)."""
    log = log or (lambda text: None)
    for dt in steps:
        if abs(GRID / dt - round(GRID / dt)) > 1e-9:
            raise ValueError(f"step {dt} does not divide the comparison grid {GRID} s")
    values = guided_values() if guided else climb_values(kappa)
    keys = GUIDED_COLUMNS if guided else COLUMNS
    t_eval = np.arange(0.0, stop + 1e-9, GRID)
    wall = time.perf_counter()
    reference = ContinuousLoop(values).run(stop, t_eval, rtol=rtol)
    ref_wall = time.perf_counter() - wall
    method = reference.attrs["run"]["engine"].rsplit("-", 1)[-1]
    loose = ContinuousLoop(values).run(stop, t_eval, method=method, rtol=rtol * 100.0)
    info = {"rtol": rtol, "wall_time_s": ref_wall, "method": method, "guided": guided,
            "rhs_evaluations": reference.attrs["run"]["rhs_evaluations"],
            "self_error": errors(loose, reference), "stop": stop,
            "kappa": float(values["guidance.kappa_star"])}
    log(f"reference (b): {method} rtol {rtol:g}, {ref_wall:.1f} s, "
        f"{info['rhs_evaluations']} evaluations")
    if engine == "cosim":
        fmus = {n: Path(p) for n, p in (fmus or ensure_fmus(BUILD_DIR)).items()}

    def run(step, extra=None):
        v = dict(values, **(extra or {}))
        if engine == "cosim":
            with tempfile.TemporaryDirectory(prefix="accuracy-") as work:
                return cosimulate(v, stop, step, fmus, Path(work))
        return SampledLoop(v).run(stop, step)

    rows = []
    for dt in sorted(steps, reverse=True):
        t0 = time.perf_counter()
        e = errors(run(dt), reference)
        rows.append({"step": dt, **{f"err_{k}": v for k, v in e.items()},
                     "wall_time_s": time.perf_counter() - t0})
        log(f"step {dt:g} s: " + ", ".join(f"{k} {v:.3g}" for k, v in e.items()))
    for prev, row in zip(rows, rows[1:]):
        ratio = math.log(prev["step"] / row["step"])
        for k in keys:
            a, b = prev[f"err_{k}"], row[f"err_{k}"]
            row[f"order_{k}"] = math.log(a / b) / ratio if a > 0 and b > 0 else math.nan
    if rows:
        for k in keys:
            rows[0][f"order_{k}"] = math.nan
    chosen = choose_step(rows)
    sub_rows = []
    if chosen is not None:
        first = None
        for h in sorted(substeps):
            t0 = time.perf_counter()
            frame = run(chosen, {"plant.substep": h})
            wall_h = time.perf_counter() - t0
            e = errors(frame, reference)
            first = frame if first is None else first
            d = errors(frame, first)  # against the smallest substep: the RK4's own share
            sub_rows.append({"step": chosen, "substep": h,
                             **{f"err_{k}": v for k, v in e.items()},
                             **{f"diff_{k}": v for k, v in d.items()},
                             "wall_time_s": wall_h})
            log(f"step {chosen:g} s, plant substep {h:g} s: "
                + ", ".join(f"{k} {v:.3g}" for k, v in e.items()))
    info["chosen_step"] = chosen
    return rows, sub_rows, info


def choose_step(rows) -> float | None:
    """The largest step within TOLERANCE whose Nyquist frequency pi/step is above
    the third bending mode (the controller must not alias the structural modes)."""
    ok = [r["step"] for r in rows
          if all(r[f"err_{k}"] <= TOLERANCE[k] for k in COLUMNS)
          and math.pi / r["step"] > NYQUIST_MODE]
    return max(ok) if ok else None


def markdown(rows, sub_rows, info) -> str:
    def fmt(v, spec=".3g"):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)

    guided = info.get("guided", False)
    extra = ("kappa", "rho") if guided else ()
    head = "| step [s] | V error [ft/s] | order | h error [ft] | order | Phi error | order "
    head += "".join(f"| {k} error{' [1/s]' if k == 'kappa' else ''} | order " for k in extra)
    lines = [head + "| wall [s] |", "|---" * (8 + 2 * len(extra)) + "|"]
    for r in rows:
        cells = "".join(f" {fmt(r[f'err_{k}'])} | {fmt(r.get(f'order_{k}'), '.2f')} |"
                        for k in extra)
        lines.append(f"| {r['step']:g} | {fmt(r['err_V'])} | {fmt(r.get('order_V'), '.2f')} | "
                     f"{fmt(r['err_h'])} | {fmt(r.get('order_h'), '.2f')} | {fmt(r['err_Phi'])} | "
                     f"{fmt(r.get('order_Phi'), '.2f')} |{cells} {r['wall_time_s']:.1f} |")
    if sub_rows:
        h0 = sub_rows[0]["substep"]
        lines += ["", f"| step [s] | plant substep [s] | V error [ft/s] | h error [ft] | Phi error "
                  f"| V vs {h0:g} s [ft/s] | h vs {h0:g} s [ft] | Phi vs {h0:g} s | wall [s] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in sub_rows:
            lines.append(f"| {r['step']:g} | {r['substep']:g} | {fmt(r['err_V'])} | "
                         f"{fmt(r['err_h'])} | {fmt(r['err_Phi'])} | {fmt(r['diff_V'])} | "
                         f"{fmt(r['diff_h'])} | {fmt(r['diff_Phi'])} | {r['wall_time_s']:.1f} |")
    s = info["self_error"]
    more = "".join(f", {k} {s[k]:.2g}" for k in extra)
    lines += ["", f"Reference (b): {info.get('method', 'DOP853')}, rtol {info['rtol']:g}, "
              f"{info['rhs_evaluations']} "
              f"right-hand-side evaluations, {info['wall_time_s']:.1f} s; its distance to "
              f"rtol {info['rtol'] * 100:g}: V {s['V']:.2g} ft/s, h {s['h']:.2g} ft, "
              f"Phi {s['Phi']:.2g}{more}.",
              f"Chosen step: {fmt(info['chosen_step'], 'g')} s."]
    return "\n".join(lines)


def figure(rows, path: Path, info) -> Path:
    # matplotlib here, not at the top: `python -m orchestrator` loads this module
    # for its subcommand, and only the figure needs matplotlib
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([r["step"] for r in rows])
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6))
    for ax, (k, unit) in zip(axes, (("V", "ft/s"), ("h", "ft"), ("Phi", "1"))):
        e = np.array([r[f"err_{k}"] for r in rows])
        ax.loglog(steps, e, "o-", label="co-simulation vs (b)")
        ax.loglog(steps, e[-1] * steps / steps[-1], "k--", lw=0.8, label="order 1")
        ax.axhline(TOLERANCE[k], color="tab:red", lw=0.8, ls=":", label="tolerance")
        if info.get("chosen_step"):
            ax.axvline(info["chosen_step"], color="tab:green", lw=0.8, label="chosen step")
        ax.set_xlabel("communication step [s]")
        ax.set_ylabel(f"max |{k} - {k}_ref| [{unit}]")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    scenario = (f"guided climb, kappa_star = {info['kappa']:g} 1/s" if info.get("guided")
                else f"fixed kappa = {info['kappa']:g} 1/s")
    fig.suptitle(f"Co-simulation error against the continuous loop ({scenario}, "
                 f"0..{info['stop']:g} s)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
    return Path(path)


def write_csv(rows, sub_rows, path: Path) -> Path:
    # pandas here, not at the top: `python -m orchestrator` loads this module for
    # its subcommand, and pandas is slow to import
    import pandas as pd

    frame = pd.concat([pd.DataFrame(rows).assign(table="step"),
                       pd.DataFrame(sub_rows).assign(table="substep")], ignore_index=True)
    frame.to_csv(path, index=False)
    return path


# --- command line -----------------------------------------------------------------
def register(subparsers) -> None:
    p = subparsers.add_parser(
        "accuracy", help="co-simulation error against the continuous loop",
        description="The co-simulation's error against the continuous closed loop as the "
                    "communication step varies, and its observed order.")
    p.add_argument("--stop", type=positive, default=100.0, help="stop time [s] (100)")
    p.add_argument("--steps", type=positive, nargs="+", default=list(STEPS),
                   help="communication steps [s], each dividing 0.1 s")
    p.add_argument("--substeps", type=positive, nargs="*", default=list(SUBSTEPS),
                   help="plant RK4 substeps [s] tried at the chosen step")
    p.add_argument("--kappa", type=positive, default=SLOW_KAPPA, help="prefilter gain [1/s]")
    p.add_argument("--rtol", type=positive, default=1e-10, help="reference tolerance (1e-10)")
    p.add_argument("--guided", action="store_true",
                   help="the guided climb (adaptive guidance on) instead of the fixed-kappa one")
    p.add_argument("--engine", choices=("cosim", "monolithic"), default="cosim",
                   help="co-simulation (FMUs) or the monolithic sampled loop (a)")
    p.add_argument("--out", type=Path, default=Path("docs"), help="folder for the table and figure")
    p.set_defaults(func=command_accuracy)


def command_accuracy(args) -> int:
    try:
        for dt in args.steps:
            if dt > args.stop:
                raise ValueError(f"communication step {dt:g} must be at most the stop "
                                 f"time {args.stop:g}")
        with claim(args.out):  # checked writable and locked before the study runs
            rows, sub_rows, info = study(args.stop, args.steps, args.substeps, args.kappa,
                                         rtol=args.rtol, engine=args.engine,
                                         log=lambda s: print(s, file=sys.stderr),
                                         guided=args.guided)
            with atomic(args.out / "accuracy.csv") as tmp:
                write_csv(rows, sub_rows, tmp)
            with atomic(args.out / "accuracy.png") as tmp:
                figure(rows, tmp, info)
    except (OrchestratorError, ValueError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(markdown(rows, sub_rows, info))
    print(f"wrote {args.out}/accuracy.csv and {args.out}/accuracy.png")
    return 0
