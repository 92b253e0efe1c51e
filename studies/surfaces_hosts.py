"""The surfaces climb in every schedule and in ecos and libcosim: docs/surfaces.md, section 6b.

    python -m studies.surfaces_hosts [--build build] [--steps 0.005 0.01 0.02 0.04]
                                     [--hosts ecos libcosim] [--out FILE.md]

The surfaces scenario's guided climb (hypersonic.scenario.SURFACES, 300 s),
without and with the deflection guidance, as a co-simulation of the three FMUs
of --build: in our master under Gauss-Seidel in the climb's order (plant,
guidance, controller: PGC), in the order guidance, plant, controller (GPC) and
under Jacobi, at each step; and in ecos and libcosim (Jacobi hosts) at the
scenario's step. Each row gives the surfaces acceptance of issue 15 measured
on what the host recorded: saturated_time_s of both runs (the controller's
commands outside +-DELTA_MAX, or their backward-difference rate over
DELTA_RATE_MAX), and with the guidance max |delta_cmd|, the largest commanded
rate, the choke and min(Phi_ch - Phi). tests/test_surfaces_hosts.py asserts
them (slow).

The hosts' results begin after the first step (orchestrator.hosts): their
first commanded rate, over (0, dt], is measured against the command at t = 0
of our own run of the same system and step (the same initialisation, from
the same start values).

ecos records each FMU's outputs after it has set the step's new inputs, and the
controller's outputs are law (3) recomputed from its inputs (pythonfmu), so its
controller.delta_c_cmd is law (3) at the fresh inputs, not the command the plant
holds over the next step. The held command is the plant's input delta_c, which
is controller.delta_c: the command itself inside +-DELTA_MAX, the limit outside
it. For ecos the commands are taken from the plant's inputs, and one at the
limit (to ecos's 6 decimals) counts as outside (HELD_AT_LIMIT); libcosim and our
master record the controller's commands as the plant holds them.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from hypersonic.params import DEG, DELTA_MAX, DELTA_RATE_MAX
from hypersonic.scenario import SURFACES

from orchestrator import hosts
from orchestrator.simulation import simulate
from orchestrator.system_file import write_system

from .build import ensure_fmus
from .climb import surfaces_summary
from .host_table import ORDERS, reorder
from .parameter_sets import COMPONENTS, scenario_parameters

STOP, STEP = SURFACES.stop_guided, SURFACES.step
STEPS = (0.005, 0.01, STEP, 0.04)
HOSTS = ("ecos", "libcosim")
CASES = (("without_deflection_guidance", False), ("with_deflection_guidance", True))
# Real outputs only: libcosim records Reals (the choke is then Phi >= Phi_ch)
RECORD = ("plant.V", "plant.Phi", "plant.Phi_ch", "controller.delta_c_cmd",
          "controller.delta_e_cmd", "plant.delta_c", "plant.delta_e", "guidance.kappa_h",
          "guidance.rho_h", "guidance.delta_c_guidance", "guidance.delta_e_guidance",
          "guidance.b_h")


def parameter_set(on: bool) -> dict[str, object]:
    """The surfaces climb's guided parameter set, deflection guidance on or off
    (what `climb --scenario surfaces` runs)."""
    return scenario_parameters(SURFACES, True, extra={**SURFACES.vehicle_parameters(),
                                                      "guidance.deflection_guidance": on})


def systems(fmus: dict[str, Path], workdir: Path, step: float = STEP) -> dict[str, Path]:
    """{case: SSP} with one parameter set, named as the case (libcosim applies the
    first set listed, so each system holds only its own)."""
    return {case: write_system(workdir, {n: fmus[n] for n in COMPONENTS}, parameter_set(on),
                               (0.0, STOP, step), parameter_set=case, name=case)
            for case, on in CASES}


# ecos: a held command this close to +-DELTA_MAX (its CSV's 6 decimals) was
# commanded at or beyond the limit (the controller's saturation), counted outside
HELD_AT_LIMIT = 1e-6


@dataclass
class Run:
    schedule: str
    step: float
    case: str
    frame: pd.DataFrame
    seconds: float
    held: bool = False     # the commands from the plant's held inputs (ecos)

    def commands(self, initial=None) -> pd.DataFrame:
        """The frame with controller.delta_*_cmd the commands the plant held; initial:
        the row at t = 0 (a host's results start at t_1)."""
        frame = self.frame
        if initial is not None and frame["time"].iloc[0] > 0.5 * self.step:
            first = initial.to_frame().T[frame.columns].astype(float)
            frame = pd.concat([first, frame.astype(float)], ignore_index=True)
        if self.held:
            frame = frame.copy()
            for s in ("c", "e"):
                held = frame[f"plant.delta_{s}"].to_numpy(float)
                at_limit = np.abs(held) >= DELTA_MAX - HELD_AT_LIMIT
                frame[f"controller.delta_{s}_cmd"] = np.where(
                    at_limit, np.sign(held) * DELTA_MAX * (1.0 + 1e-9), held)
        return frame

    def metrics(self, initial=None) -> dict:
        """surfaces_summary of the commands and the Phi margin (see commands)."""
        frame = self.commands(initial)
        out = surfaces_summary(frame)
        phi, ch = frame["plant.Phi"].to_numpy(float), frame["plant.Phi_ch"].to_numpy(float)
        out.update(choked=bool(np.any(phi >= ch)), min_phi_margin=float(np.min(ch - phi)),
                   final_time=float(frame["time"].iloc[-1]),
                   final_V=float(frame["plant.V"].iloc[-1]), seconds=self.seconds)
        return out


def ours(ssp: Path, schedule: str, step: float, case: str, workdir: Path) -> Run:
    """Our master: schedule "Jacobi" or a Gauss-Seidel order of ORDERS (PGC, GPC)."""
    algorithm = "jacobi" if schedule == "Jacobi" else "gauss-seidel"
    if algorithm == "gauss-seidel":
        ssp = reorder(ssp, ORDERS[schedule], workdir / f"{case}-{schedule}.ssp")
    start = time.perf_counter()
    frame = simulate(ssp, stop=STOP, step=step, algorithm=algorithm, parameter_set=case,
                     record=RECORD + ("plant.choked",), stop_when="plant.choked", quiet=True,
                     out=workdir / f"{case}-{schedule}-{step}")
    return Run(schedule, step, case, frame, time.perf_counter() - start)


def theirs(ssp: Path, host: str, step: float, case: str) -> Run:
    start = time.perf_counter()
    frame = hosts.run_isolated(host, ssp, STOP, step, case, list(RECORD))
    return Run(host, step, case, frame, time.perf_counter() - start, held=host == "ecos")


def measure(fmus: dict[str, Path], workdir: Path, steps=STEPS, schedules=("PGC", "GPC", "Jacobi"),
            host_names=HOSTS) -> list[tuple[str, float, dict, dict]]:
    """[(schedule, step, without's metrics, with's metrics)] over our schedules x
    steps, then each host at the scenario's step."""
    rows, initial = [], {}
    for step in steps:
        ssps = systems(fmus, workdir / f"step-{step}", step)
        for schedule in schedules:
            m = {}
            for case, _ in CASES:
                run = ours(ssps[case], schedule, step, case, workdir)
                m[case] = run.metrics()
                if schedule == "Jacobi":
                    initial[(step, case)] = run.frame.iloc[0]
            rows.append((f"our master, {schedule_label(schedule)}", step,
                         m[CASES[0][0]], m[CASES[1][0]]))
    for host in host_names:
        step = STEP
        ssps = systems(fmus, workdir / f"step-{step}", step)
        m = {}
        for case, _ in CASES:
            if (step, case) not in initial:
                initial[(step, case)] = ours(ssps[case], "Jacobi", step, case,
                                             workdir).frame.iloc[0]
            m[case] = theirs(ssps[case], host, step, case).metrics(initial[(step, case)])
        rows.append((host, step, m[CASES[0][0]], m[CASES[1][0]]))
    return rows


def schedule_label(schedule: str) -> str:
    return "Jacobi" if schedule == "Jacobi" else "Gauss-Seidel " + schedule


def acceptance(without: dict, with_: dict) -> list[str]:
    """The surfaces acceptance of issue 15: what fails (empty: it holds)."""
    bad = []
    if not without["saturated_time_s"] > 1.0:
        bad.append(f"without: saturated {without['saturated_time_s']:.3f} s <= 1 s")
    if not with_["saturated_time_s"] == 0.0:
        bad.append(f"with: saturated {with_['saturated_time_s']:.3f} s")
    for key in ("max_abs_delta_c_deg", "max_abs_delta_e_deg"):
        if not with_[key] < DELTA_MAX / DEG:
            bad.append(f"with: {key} {with_[key]:.3f}")
    if not with_["max_abs_delta_rate_deg_s"] < DELTA_RATE_MAX / DEG:
        bad.append(f"with: max rate {with_['max_abs_delta_rate_deg_s']:.3f} deg/s")
    if with_["choked"] or not with_["min_phi_margin"] > 0.0:
        bad.append(f"with: choked {with_['choked']}, min margin {with_['min_phi_margin']:.4f}")
    if not abs(with_["final_V"] - SURFACES.V_inf) < 1.0 or with_["final_time"] < STOP - 1e-6:
        bad.append(f"with: not completed (t {with_['final_time']:.2f}, V {with_['final_V']:.3f})")
    return bad


def table(rows) -> str:
    lines = ["| schedule / host | step [s] | saturated_time_s without | saturated_time_s with "
             "| max abs(delta_cmd) with [deg] | max abs(rate) with [deg/s] | choked with "
             "| min(Phi_ch - Phi) with | max abs(recomputed - commanded delta) [deg] "
             "| max abs(rate error) [deg/s] | V(300 s) with [ft/s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, step, without, with_ in rows:
        err = with_.get("rate_approximation_error", {})
        lines.append(
            f"| {name} | {step:g} | {without['saturated_time_s']:.2f} "
            f"| {with_['saturated_time_s']:.2f} "
            f"| {max(with_['max_abs_delta_c_deg'], with_['max_abs_delta_e_deg']):.3f} "
            f"| {with_['max_abs_delta_rate_deg_s']:.3f} | {'yes' if with_['choked'] else 'no'} "
            f"| {with_['min_phi_margin']:.4f} "
            f"| {err.get('max_abs_position_error_deg', float('nan')):.3g} "
            f"| {err.get('max_abs_rate_error_deg_s', float('nan')):.3g} "
            f"| {with_['final_V']:.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.surfaces_hosts",
                                     description="The surfaces climb in every schedule and "
                                                 "in ecos and libcosim (a Markdown table).")
    parser.add_argument("--build", type=Path, default=Path("build"),
                        help="folder of the FMUs (built there when missing or stale)")
    parser.add_argument("--steps", type=float, nargs="*", default=list(STEPS),
                        help="communication steps of our master's rows [s]")
    parser.add_argument("--hosts", nargs="*", choices=HOSTS, default=list(HOSTS),
                        help="third-party hosts (at the scenario's step)")
    parser.add_argument("--out", type=Path, default=None, help="write the table here too")
    args = parser.parse_args(argv)
    for step in args.steps:
        n = round(STOP / step)
        if not (step > 0 and abs(n * step - STOP) < 1e-9 * STOP):
            parser.error(f"--steps {step:g} must be > 0 and divide {STOP:g} s")
    fmus = ensure_fmus(args.build)
    with tempfile.TemporaryDirectory() as work:
        rows = measure(fmus, Path(work), tuple(args.steps), host_names=tuple(args.hosts))
    text = table(rows)
    failed = [f"{name} {step:g}: {'; '.join(bad)}" for name, step, a, b in rows
              for bad in [acceptance(a, b)] if bad]
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    for line in failed:
        print(f"acceptance fails: {line}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
