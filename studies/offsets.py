"""`python -m studies.offsets`: which off-trim starts of the guided climb keep both
bounds on Phi (issue 13, item 4).

    python -m studies.offsets [--out docs] [--jobs 2] [--stop 300] [--quick]

runs the seed's guided climb (studies.climb.guided_parameters, the scenario's
defaults) from the trim with offsets of the rigid states added (the plant's
d*_init parameters, `python -m orchestrator climb --initial-offset ...`):

    a 1-D sweep per state      V, h, gamma, theta, Q, each alone (AXES)
    a 2-D grid in V and h      GRID_V x GRID_H

and classifies each run (`classify`, in this order):

    departed        the run failed: the state left the model's domain
    choke           Phi >= Phi_ch at a communication point (the run stops there)
    left Table I    no choke, but the vehicle left Table I (plant.in_envelope
                    false at a communication point; theta or alpha past 5 deg
                    while the surfaces saturate)
    both violated   Phi_cmd left (Phi_0, Phi_ch) above and below
    upper violated  min(Phi_ch - Phi) <= 0 (summary.json's min_phi_margin)
    lower violated  min(Phi_cmd - Phi_0) <= 0 (min_phi_cmd_above_phi0)
    unsettled       bounds held, but |V(stop) - V_inf| > 1 ft/s
    held            both bounds held and V(stop) within 1 ft/s of V_inf

It writes into --out offsets.md (the tables, generated), offsets.png (the
figure) and offsets.json (every run's numbers). The margins are those of
studies.climb.run_summary (the climb's summary.json); "lower after t = 0" is
min(Phi_cmd - Phi_0) over t > 0, which tells the commanded Phi of the
initialisation (before the first step) from the rest of the run.

The runs use the monolithic reference hypersonic.closed_loop.SampledLoop, not
the FMUs: it is the co-simulation bit for bit (tests/test_monolithic.py; on the
acceptance climb V=20, h=100, theta=0.2 every recorded column is equal over
300 s) and takes about half its time (2.1 s against 4.1 s a climb here).
Offsets in the command line's units: V ft/s, h ft, gamma and theta deg, Q deg/s.

Python API: run_case(offsets) -> dict; classify(result) -> str; study(...).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from hypersonic.closed_loop import SampledLoop
from hypersonic.components.base import ComponentError
from hypersonic.params import PHI_0
from hypersonic.scenario import SEED

from .climb import guided_parameters, offset_parameters, parse_offsets, run_summary

# The sweeps (chosen): the ranges (V +-100 ft/s, h +-1000 ft, theta +-1 deg)
# and wider, gamma and Q over what keeps alpha and Q well inside Table I.
# V and h: finer near 0, where the class changes; theta up to alpha = 4.9 deg and Q to
# 9 deg/s (Table I: 5 deg, 10 deg/s).
AXES = {"V": tuple(sorted(set(np.arange(-200.0, 200.1, 25.0)) | {-20.0, -15.0, -10.0, -5.0,
                                                                   5.0, 10.0, 15.0, 20.0})),
        "h": tuple(sorted(set(np.arange(-2000.0, 2000.1, 250.0)) | {-100.0, 100.0, 350.0})),
        "gamma": tuple(np.round(np.arange(-1.0, 1.001, 0.125), 6)),
        "theta": tuple(np.round(np.arange(-4.0, 2.501, 0.5), 6)) + (2.9,),
        "Q": tuple(np.round(np.arange(-9.0, 9.001, 1.5), 6))}
GRID_V = tuple(np.arange(-100.0, 100.1, 25.0))
GRID_H = tuple(np.arange(-1000.0, 1000.1, 250.0))
QUICK = {"V": (-100.0, 0.0, 100.0), "h": (-1000.0, 0.0, 1000.0), "gamma": (-0.5, 0.5),
         "theta": (-1.0, 1.0), "Q": (-1.0, 1.0)}
UNITS = {"V": "ft/s", "h": "ft", "gamma": "deg", "theta": "deg", "Q": "deg/s"}
CLASSES = ("held", "lower violated", "upper violated", "both violated", "unsettled",
           "left Table I", "choke", "departed", "outside Table I")
MARK = {"held": "ok", "lower violated": "L", "upper violated": "U", "both violated": "UL",
        "unsettled": "~", "left Table I": "T", "choke": "C", "departed": "D",
        "outside Table I": "-"}
COLORS = {"held": "#2ca02c", "lower violated": "#ff7f0e", "upper violated": "#d62728",
          "both violated": "#9467bd", "unsettled": "#bcbd22", "left Table I": "#17becf",
          "choke": "#8c564b", "departed": "#000000", "outside Table I": "#cccccc"}
SETTLED = 1.0   # ft/s: the acceptance's "final V within 1 ft/s of V_inf"


def case_parameters(offsets: dict[str, float]) -> dict[str, object]:
    """The guided climb's parameters with these offsets (command-line units)."""
    s = SEED
    values = guided_parameters(s.V0, s.V_inf, s.qbar, s.alpha, s.saturate, None)
    values.update(offset_parameters(parse_offsets(f"{k}={v!r}" for k, v in offsets.items())))
    return values


def run_case(offsets: dict[str, float], stop: float = SEED.stop_guided,
             step: float = SEED.step) -> dict:
    """One guided climb from the trim plus offsets (command-line units): its
    margins, final V and class."""
    out = {"offsets": dict(offsets), "error": None}
    try:
        loop = SampledLoop(case_parameters(offsets))
    except ComponentError as e:   # the offset state is outside Table I
        out.update(error=str(e), status="outside Table I")
        return out
    try:
        frame = loop.run(stop, step, stop_when_choked=True)
    except (ComponentError, ArithmeticError, ValueError) as e:
        out.update(error=" ".join(str(e).split()), status="departed")
        return out
    summary = run_summary(frame, SEED.V_inf, SEED.qbar)
    cmd = frame["controller.Phi_cmd"].to_numpy()
    out.update({k: summary[k] for k in ("choked", "choke_time", "min_phi_margin",
                                        "min_phi_margin_time", "min_phi_cmd_margin",
                                        "min_phi_cmd_above_phi0", "final_time", "final_V")})
    k = int(np.argmin(cmd - PHI_0))
    out["min_phi_cmd_above_phi0_time"] = float(frame["time"].iloc[k])
    out["phi_cmd_0"] = float(cmd[0])
    out["kappa_0"] = float(frame["guidance.kappa"].iloc[0])
    k = 1 + int(np.argmin(cmd[1:] - PHI_0)) if len(cmd) > 1 else None
    out["lower_after_start"] = None if k is None else float(cmd[k] - PHI_0)
    out["lower_after_start_time"] = None if k is None else float(frame["time"].iloc[k])
    inside = frame["plant.in_envelope"].astype(bool).to_numpy()
    out["left_table_I"] = not bool(inside.all())
    out["left_table_I_time"] = (None if inside.all()
                                else float(frame["time"].iloc[int(np.argmin(inside))]))
    out["status"] = classify(out, stop)
    return out


def classify(r: dict, stop: float = SEED.stop_guided) -> str:
    """The class of a run_case result (module docstring)."""
    if r.get("status") in ("outside Table I", "departed") and "final_V" not in r:
        return r["status"]
    if r["choked"]:
        return "choke"
    if r["left_table_I"]:
        return "left Table I"
    upper = r["min_phi_margin"] <= 0.0 or r["min_phi_cmd_margin"] <= 0.0
    lower = r["min_phi_cmd_above_phi0"] <= 0.0
    if upper and lower:
        return "both violated"
    if upper:
        return "upper violated"
    if lower:
        return "lower violated"
    if abs(r["final_V"] - SEED.V_inf) > SETTLED or r["final_time"] < stop - 1e-9:
        return "unsettled"
    return "held"


def _run(args):
    offsets, stop, step = args
    return run_case(offsets, stop, step)


def study(axes=None, grid=(GRID_V, GRID_H), stop: float = SEED.stop_guided,
          step: float = SEED.step, jobs: int = 2) -> dict:
    """{"axes": {state: [results]}, "grid": [results]} (every case run once: the
    zero offset and the grid's axes are shared)."""
    axes = AXES if axes is None else axes
    cases = {}
    for name, values in axes.items():
        for v in values:
            cases.setdefault(_key({name: v}), {name: float(v)} if v else {})
    for v in grid[0]:
        for h in grid[1]:
            cases.setdefault(_key({"V": v, "h": h}),
                             {k: float(x) for k, x in (("V", v), ("h", h)) if x})
    keys = list(cases)
    work = [(cases[k], stop, step) for k in keys]
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = dict(zip(keys, pool.map(_run, work)))
    else:
        results = dict(zip(keys, map(_run, work)))
    return {"stop": stop, "step": step,
            "axes": {n: [results[_key({n: v})] for v in vals] for n, vals in axes.items()},
            "grid_V": list(map(float, grid[0])), "grid_h": list(map(float, grid[1])),
            "grid": [[results[_key({"V": v, "h": h})] for v in grid[0]] for h in grid[1]]}


def _key(offsets: dict[str, float]) -> tuple:
    return tuple(sorted((k, round(float(v), 9)) for k, v in offsets.items() if v))


# --- the report -------------------------------------------------------------------------
def _fmt(v, spec="{:.4f}"):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else spec.format(v)


def held_range(rows: list[dict], name: str, classes=("held",)) -> tuple[float, float] | None:
    """The offsets of `name` around 0 (contiguous, in the sweep) whose class is in
    `classes`: (lowest, highest), or None when the zero offset's is not."""
    values = [r["offsets"].get(name, 0.0) for r in rows]
    ok = [r["status"] in classes for r in rows]
    if 0.0 not in values or not ok[values.index(0.0)]:
        return None
    i = j = values.index(0.0)
    while i > 0 and ok[i - 1]:
        i -= 1
    while j < len(rows) - 1 and ok[j + 1]:
        j += 1
    return values[i], values[j]


def observations(result: dict) -> list[str]:
    """Generated lines: the ranges that hold, and what the starts that fail have
    in common at t = 0."""
    lines = ["| state | both bounds held, V(T) settled | no choke, inside Table I | sweep |",
             "|---|---|---|---|"]
    for name, rows in result["axes"].items():
        def shown(r):
            return "none" if r is None else f"[{r[0]:g}, {r[1]:g}] {UNITS[name]}"
        values = [r["offsets"].get(name, 0.0) for r in rows]
        lines.append(f"| {name} | {shown(held_range(rows, name))} | "
                     f"{shown(held_range(rows, name, ('held', 'lower violated', 'unsettled')))} "
                     f"| [{min(values):g}, {max(values):g}] {UNITS[name]} |")
    every = {_key(r["offsets"]): r for rows in result["axes"].values() for r in rows}
    every.update({_key(r["offsets"]): r for row in result["grid"] for r in row})  # each once
    runs = [r for r in every.values() if "phi_cmd_0" in r]
    low = [r for r in runs if r["phi_cmd_0"] <= PHI_0]
    high = [r for r in runs if r["choked"] and r["choke_time"] <= result["step"] + 1e-9]
    late = [r for r in runs if r["lower_after_start"] is not None
            and r["lower_after_start"] <= 0.0 and not r["choked"]]
    lines += ["",
              f"Of the {len(runs)} runs: {len(low)} start with Phi_cmd(0) <= Phi_0 "
              f"(kappa(0) = {_fmt(max((r['kappa_0'] for r in low), default=None), '{:g}')} "
              "at most among them); "
              f"{len(high)} choke at the first communication point (Phi_cmd(0) above "
              "Phi_ch, the applied Phi saturated at the Table I limit over the first step); "
              f"{len(late)} runs without a choke have min(Phi_cmd - Phi_0) <= 0 after t = 0 "
              f"too{_between(late)}.", ""]
    return lines


def _between(runs) -> str:
    times = [r["lower_after_start_time"] for r in runs if r.get("lower_after_start_time")]
    return f" (the minimum after t = 0 at t = {min(times):.2f} to {max(times):.2f} s)" \
        if times else ""


def markdown(result: dict, command: str) -> str:
    """docs/offsets.md: the tables of a study (generated)."""
    lines = [
        "# Off-trim starts of the guided climb",
        "",
        f"Generated by `{command}` (studies/offsets.py); do not edit by hand.",
        "",
        "The paper's guided climb (V 9000 -> 10500 ft/s at qbar = 1800 psf, alpha* = 2 deg, "
        f"{result['stop']:g} s, step {result['step']:g} s) started from its initial trim with "
        "offsets added to the rigid states (`python -m orchestrator climb --initial-offset "
        "STATE=VALUE`; the plant's `d*_init` parameters). The reference starts at the trim "
        "(V_ref(0) = V0*, h_ref(0) = trim h), so the tracking errors start at minus the "
        "offsets; alpha = theta - gamma follows a theta or gamma offset, the bending modes "
        "start at the trim's static deflection.",
        "",
        "Classes (first that applies): **D** departed (the state left the model's domain), "
        "**C** choke, **T** left Table I (no choke), "
        "**UL** both bounds violated, **U** upper violated (min(Phi_ch - Phi) or "
        "min(Phi_ch - Phi_cmd) <= 0), **L** lower violated (min(Phi_cmd - Phi_0) <= 0), "
        "**~** bounds held but V(T) not within 1 ft/s of 10500, **ok** both bounds held "
        "and V(T) within 1 ft/s, **-** the offset state is outside Table I (refused). "
        "`lower after t=0` is min(Phi_cmd - Phi_0) over t > 0: the commanded Phi at "
        "t = 0 is the initialisation's (kappa(0) settles on the slow manifold of (10), "
        "negative below V_ref(0): AdaptiveGuidance.start), the rest is the run's.",
        "",
        "![off-trim starts](offsets.png)",
        "",
        "## What holds",
        "",
        "Contiguous ranges around the zero offset, from the sweeps below:",
        "",
        *observations(result),
        "## One state at a time",
        "",
    ]
    for name, rows in result["axes"].items():
        lines += [f"### {name} [{UNITS[name]}]", "",
                  f"| offset {name} [{UNITS[name]}] | class | min Phi_ch - Phi | "
                  "min Phi_cmd - Phi_0 | at t [s] | lower after t=0 | Phi_cmd(0) | kappa(0) "
                  "[1/s] | final V [ft/s] | note |",
                  "|---:|:---:|---:|---:|---:|---:|---:|---:|---:|:---|"]
        for r in rows:
            v = r["offsets"].get(name, 0.0)
            note = (r["error"] or "")[:90]
            if r.get("choked"):
                note = f"choke at t = {r['choke_time']:.2f} s"
            if r.get("left_table_I_time") is not None:
                note += f"{'; ' if note else ''}left Table I at t = {r['left_table_I_time']:.2f} s"
            lines.append(f"| {v:g} | {MARK[r['status']]} | {_fmt(r.get('min_phi_margin'))} | "
                         f"{_fmt(r.get('min_phi_cmd_above_phi0'))} | "
                         f"{_fmt(r.get('min_phi_cmd_above_phi0_time'), '{:.2f}')} | "
                         f"{_fmt(r.get('lower_after_start'))} | {_fmt(r.get('phi_cmd_0'))} | "
                         f"{_fmt(r.get('kappa_0'), '{:.5f}')} | "
                         f"{_fmt(r.get('final_V'), '{:.3f}')} | {note} |")
        lines.append("")
    Vs, hs = result["grid_V"], result["grid_h"]
    lines += ["## V and h together", "",
              "Class of each start (rows: h offset [ft], columns: V offset [ft/s]); below, "
              "min(Phi_cmd - Phi_0) over t > 0 of the runs that reach the stop time.", "",
              "| h \\ V | " + " | ".join(f"{v:g}" for v in Vs) + " |",
              "|---:|" + ":---:|" * len(Vs)]
    for h, row in zip(hs, result["grid"]):
        lines.append(f"| {h:g} | " + " | ".join(MARK[r["status"]] for r in row) + " |")
    lines += ["", "| h \\ V | " + " | ".join(f"{v:g}" for v in Vs) + " |",
              "|---:|" + "---:|" * len(Vs)]
    for h, row in zip(hs, result["grid"]):
        lines.append(f"| {h:g} | " + " | ".join(
            "-" if r["status"] in ("choke", "departed", "outside Table I")
            else _fmt(r.get("lower_after_start")) for r in row) + " |")
    counts = {}
    every = [r for rows in result["axes"].values() for r in rows] + [
        r for row in result["grid"] for r in row]
    for r in every:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    lines += ["", "Runs by class (the sweeps and the grid, shared cases counted in each): "
              + ", ".join(f"{c} {counts[c]}" for c in CLASSES if c in counts) + ".", ""]
    return "\n".join(lines)


def figure(result: dict, path: Path) -> Path:
    """offsets.png: each state's sweep (both margins against the offset, coloured
    by class) and the V-h grid of classes."""
    # matplotlib here, not at the top: only the figure needs it (the worker
    # processes of the sweep and the tests of run_case load none)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    names = list(result["axes"])
    fig = plt.figure(figsize=(3.2 * len(names), 8.0))
    grid = fig.add_gridspec(2, len(names), height_ratios=(1.0, 1.25))
    stopped = ("choke", "departed", "outside Table I")   # no margins over a whole run
    for i, name in enumerate(names):
        ax = fig.add_subplot(grid[0, i])
        rows = result["axes"][name]
        x = [r["offsets"].get(name, 0.0) for r in rows]

        def series(key):
            return [math.nan if r["status"] in stopped or r.get(key) is None else r[key]
                    for r in rows]
        upper, lower = series("min_phi_margin"), series("lower_after_start")
        ax.plot(x, upper, "-", color="0.35", lw=1, label="min Phi_ch - Phi")
        ax.plot(x, lower, "--", color="0.35", lw=1, label="min Phi_cmd - Phi_0 (t > 0)")
        for r, xi, u, lo in zip(rows, x, upper, lower):
            if r["status"] in stopped:
                ax.plot(xi, 0.0, "x", ms=6, mew=1.5, color=COLORS[r["status"]])
            else:
                ax.plot([xi, xi], [u, lo], "o", ms=4, color=COLORS[r["status"]])
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xlabel(f"offset {name} [{UNITS[name]}]")
        if i == 0:
            ax.set_ylabel("margin (x: the run stopped, no margin)")
        ax.grid(alpha=0.3)
        if i == 0:
            handles, labels = ax.get_legend_handles_labels()
    ax = fig.add_subplot(grid[1, :max(1, len(names) - 2)])
    Vs, hs = result["grid_V"], result["grid_h"]
    codes = np.array([[CLASSES.index(r["status"]) for r in row] for row in result["grid"]])
    cmap = ListedColormap([COLORS[c] for c in CLASSES])
    dv = 0.5 * (Vs[1] - Vs[0]) if len(Vs) > 1 else 1.0   # half a cell (uniform grids)
    dh = 0.5 * (hs[1] - hs[0]) if len(hs) > 1 else 1.0
    ax.imshow(codes, origin="lower", cmap=cmap, vmin=-0.5, vmax=len(CLASSES) - 0.5,
              aspect="auto", extent=(Vs[0] - dv, Vs[-1] + dv, hs[0] - dh, hs[-1] + dh))
    for j, h in enumerate(hs):
        for i, v in enumerate(Vs):
            r = result["grid"][j][i]
            text = MARK[r["status"]]
            if r.get("lower_after_start") is not None and r["status"] not in stopped:
                text += f"\n{r['lower_after_start']:.3f}"
            ax.text(v, h, text, ha="center", va="center", fontsize=6.5,
                    color="white" if r["status"] in ("departed", "both violated", "choke") else "black")
    ax.set_xlabel("offset V [ft/s]")
    ax.set_ylabel("offset h [ft]")
    ax.set_title("V-h grid: class and, for runs to the stop time, min(Phi_cmd - Phi_0) over "
                 "t > 0", fontsize=9)
    legend = fig.add_subplot(grid[1, -2:])
    legend.axis("off")
    legend.legend(handles=handles + [Patch(color=COLORS[c], label=f"{MARK[c]}: {c}")
                                     for c in CLASSES],
                  labels=labels + [f"{MARK[c]}: {c}" for c in CLASSES], loc="center",
                  fontsize=9)
    fig.suptitle(f"Off-trim starts of the guided climb ({result['stop']:g} s): both bounds on "
                 "Phi", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.offsets",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs"),
                        help="folder of offsets.md, offsets.png, offsets.json (docs)")
    parser.add_argument("--jobs", type=int, default=2, help="processes (2)")
    parser.add_argument("--stop", type=float, default=SEED.stop_guided,
                        help=f"stop time [s] ({SEED.stop_guided:g})")
    parser.add_argument("--quick", action="store_true",
                        help="a few points per state and a 3 x 3 V-h grid")
    parser.add_argument("--replot", action="store_true",
                        help="no runs: redraw offsets.md and offsets.png from --out's offsets.json")
    args = parser.parse_args(argv)
    if args.jobs < 1 or not (math.isfinite(args.stop) and args.stop > 0):
        print("error: --jobs must be >= 1 and --stop a finite number > 0", file=sys.stderr)
        return 2
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"error: cannot create {args.out}: {e}", file=sys.stderr)
        return 1
    if args.replot:
        try:
            result = json.loads((args.out / "offsets.json").read_text())
            command = result.get("command", f"python -m studies.offsets --out {args.out}")
            result["axes"], result["grid"]   # noqa: B018 (a study's json)
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"error: --replot needs {args.out}/offsets.json of a study: {e}",
                  file=sys.stderr)
            return 1
        (args.out / "offsets.md").write_text(markdown(result, command))
        figure(result, args.out / "offsets.png")
        print(f"wrote {args.out}/offsets.md, offsets.png from offsets.json")
        return 0
    axes, grid = ((QUICK, ((-100.0, 0.0, 100.0), (-1000.0, 0.0, 1000.0))) if args.quick
                  else (AXES, (GRID_V, GRID_H)))
    result = study(axes, grid, args.stop, SEED.step, args.jobs)
    command = "python -m studies.offsets" + (" --quick" if args.quick else "") + (
        f" --stop {args.stop:g}" if args.stop != SEED.stop_guided else "") + f" --out {args.out}"
    result["command"] = command
    (args.out / "offsets.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    (args.out / "offsets.md").write_text(markdown(result, command))
    figure(result, args.out / "offsets.png")
    print(f"wrote {args.out}/offsets.md, offsets.png, offsets.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
