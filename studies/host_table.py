"""The guided climb in every schedule and every host: docs/hosts.md.

    python -m studies.host_table [--ssp build/system.ssp] [--out docs/hosts.md]

Runs build/system.ssp (parameter set "guided", 300 s) in our master under
Gauss-Seidel in both orders the SSD can give (plant before guidance: PGC;
guidance before plant: GPC) and under Jacobi, at communication steps of 0.01,
0.02 and 0.04 s, and in ecos, libcosim, fmpy.ssp and a container FMU
(orchestrator.hosts) at 0.02 s, with a reference run (PGC at 0.005 s). Each
row gives what issue 10 asks of it (tests/test_hosts.py asserts the same
figures): no choke, min(Phi_ch - Phi) and min(Phi - Phi_0) for the
controller's Phi_cmd (law 3 before saturation, as each host records it),
V(300 s), the largest |V - V_Jacobi(0.02 s)| over the run, and the largest
factor between rho and the reference's rho for t <= 200 s.
"""
from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hypersonic.params import PHI_0
from hypersonic.scenario import SEED

from orchestrator import hosts
from orchestrator.simulation import simulate
from orchestrator.ssp import NS, read_ssp, replace_in_zip, xml_bytes

STOP, STEP = SEED.stop_guided, SEED.step   # system.ssp's guided run (the seed's climb)
STEPS = (STEP / 2, STEP, 2 * STEP)
REFERENCE_STEP = 0.005
RHO_UNTIL = 200.0
RECORD = ("plant.V", "plant.Phi_ch", "plant.choked", "controller.Phi_cmd", "guidance.rho")
ORDERS = {"PGC": ("plant", "guidance", "controller"), "GPC": ("guidance", "plant", "controller")}


def reorder(ssp: Path, order, dest: Path) -> Path:
    """A copy of the SSP whose SSD lists its components in `order` (the Gauss-Seidel
    order of our master keeps the declaration order where feedthrough allows)."""
    root = ET.fromstring(read_ssp(ssp).read_member("SystemStructure.ssd"))
    elements = root.find("ssd:System/ssd:Elements", NS)
    by_name = {c.get("name"): c for c in elements.findall("ssd:Component", NS)}
    if set(by_name) != set(order):
        raise ValueError(f"order {order} does not name the components {sorted(by_name)}")
    for component in by_name.values():
        elements.remove(component)
    for name in order:
        elements.append(by_name[name])
    return replace_in_zip(Path(ssp), "SystemStructure.ssd", xml_bytes(root), dest)


@dataclass
class Row:
    name: str
    step: float
    frame: object
    seconds: float

    def column(self, name):
        return self.frame[name].to_numpy(dtype=float)

    def metrics(self, jacobi=None, reference=None) -> dict:
        t = self.column("time")
        cmd, ch = self.column("controller.Phi_cmd"), self.column("plant.Phi_ch")
        choked = bool(np.any(self.column("plant.choked") > 0.5)) if "plant.choked" in self.frame \
            else bool(np.any(cmd >= ch))
        out = {"choked": choked, "min_phi_margin": float(np.min(ch - cmd)),
               "min_phi_above_phi0": float(np.min(cmd - PHI_0)),
               "final_V": float(self.column("plant.V")[-1]), "seconds": self.seconds}
        if jacobi is not None:
            out["max_dV"] = max_difference(t, self.column("plant.V"), jacobi.column("time"),
                                           jacobi.column("plant.V"))
        if reference is not None:
            out["rho_factor"] = rho_factor(t, self.column("guidance.rho"),
                                           reference.column("time"), reference.column("guidance.rho"))
        return out


def common(t_a, t_b):
    """Indices of the times the two grids share (to a microsecond)."""
    keys_a = {round(x * 1e6): i for i, x in enumerate(t_a)}
    pairs = [(keys_a[round(x * 1e6)], j) for j, x in enumerate(t_b) if round(x * 1e6) in keys_a]
    ia, ib = zip(*pairs)
    return np.array(ia), np.array(ib)


def max_difference(t_a, a, t_b, b) -> float:
    ia, ib = common(t_a, t_b)
    return float(np.max(np.abs(a[ia] - b[ib])))


def rho_factor(t, rho, t_ref, rho_ref, until: float = RHO_UNTIL) -> float:
    """max over t <= until of max(rho / rho_ref, rho_ref / rho)."""
    ia, ib = common(t, t_ref)
    keep = t[ia] <= until + 1e-9
    r, q = rho[ia][keep], rho_ref[ib][keep]
    return float(np.max(np.maximum(r / q, q / r)))


def ours(ssp: Path, name: str, step: float, algorithm: str, workdir: Path) -> Row:
    start = time.perf_counter()
    frame = simulate(ssp, stop=STOP, step=step, algorithm=algorithm, parameter_set="guided",
                     record=RECORD, out=workdir / f"{name}-{step}", quiet=True)
    return Row(name, step, frame, time.perf_counter() - start)


def theirs(ssp: Path, host: str, step: float = STEP) -> Row:
    start = time.perf_counter()
    frame = hosts.run_isolated(host, ssp, STOP, step, "guided", None if host == "ecos"
                               else [r for r in RECORD if r != "plant.choked"])
    return Row(host, step, frame, time.perf_counter() - start)


def our_rows(ssp: Path, workdir: Path, steps=STEPS) -> list[Row]:
    rows = []
    for order, step in itertools.product(ORDERS, steps):
        ordered = reorder(ssp, ORDERS[order], workdir / f"system-{order}.ssp")
        rows.append(ours(ordered, f"Gauss-Seidel {order}", step, "gauss-seidel", workdir))
    rows += [ours(ssp, "Jacobi", step, "jacobi", workdir) for step in steps]
    return rows


def table(rows: list[Row], jacobi: Row, reference: Row) -> str:
    lines = ["| run | step [s] | choked | min(Phi_ch - Phi) | min(Phi - Phi_0) | V(300 s) [ft/s] "
             "| max abs(V - V_Jacobi) [ft/s] | rho factor, t <= 200 s | wall [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        m = row.metrics(jacobi, reference)
        lines.append(f"| {row.name} | {row.step:g} | {'yes' if m['choked'] else 'no'} "
                     f"| {m['min_phi_margin']:.4f} | {m['min_phi_above_phi0']:.4f} "
                     f"| {m['final_V']:.3f} | {m['max_dV']:.3g} | {m['rho_factor']:.4f} "
                     f"| {m['seconds']:.1f} |")
    return "\n".join(lines)


def measure(ssp: Path, workdir: Path) -> tuple[list[Row], Row, Row]:
    """(rows, our Jacobi run at 0.02 s, the reference run)."""
    reference = ours(reorder(ssp, ORDERS["PGC"], workdir / "system-ref.ssp"),
                     "reference: Gauss-Seidel PGC", REFERENCE_STEP, "gauss-seidel", workdir)
    rows = our_rows(ssp, workdir)
    rows += [theirs(ssp, host) for host in hosts.HOSTS]
    jacobi = next(r for r in rows if r.name == "Jacobi" and r.step == STEP)
    return [reference] + rows, jacobi, reference


HEADER = """# The guided climb in every schedule and every FMI host

Generated by `python -m studies.host_table` (do not edit by hand): the paper's
guided climb, `build/system.ssp` with the parameter set `guided`, 300 s. Phi is
the controller's `Phi_cmd` (law (3) before saturation) as each host records it;
Phi_0 = 0.05 (Table I). The last columns compare with our Jacobi run at 0.02 s
(V, on the times both grids share) and with the reference run (rho, the
largest of rho / rho_ref and rho_ref / rho for t <= 200 s). Wall times are of
this machine at the time of the run. How the schedules and hosts differ, and
why the bounds hold in each: docs/guidance.md, section 4b.

The FMUs' defaults are this climb, so a host needs no parameter set. ecos by
hand, with the three `export` lines that `python -m orchestrator doctor`
prints and ECOS the path it shows: `ECOS simulate --path build/system.ssp
--stepSize 0.02 --stopTime 300.01` (ecos adds the step to t and stops before t
would pass stopTime: `--stopTime 300` ends at 299.98 s). libcosim takes the
step from the SSD (`CosimExecution.from_ssp_file("build/system.ssp")`). Each
host driven through its own API alone: tests/test_hosts_without_us.py,
docs/hosts_without_us.md.

"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.host_table",
                                     description="Measure the guided climb in every "
                                                 "schedule and host; write docs/hosts.md.")
    parser.add_argument("--ssp", type=Path, default=Path("build/system.ssp"),
                        help="the system (default: build/system.ssp)")
    parser.add_argument("--out", type=Path, default=Path("docs/hosts.md"),
                        help="the Markdown file to write (default: docs/hosts.md)")
    args = parser.parse_args(argv)
    if not args.ssp.is_file():
        parser.error(f"no SSP file {args.ssp}: run `python build_fmus.py` first")
    with tempfile.TemporaryDirectory() as work:
        rows, jacobi, reference = measure(args.ssp, Path(work))
        text = HEADER + table(rows, jacobi, reference) + "\n"
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
