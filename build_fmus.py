"""Build every FMU under fmus/ into build/, validate each, write build/system.ssp.

    python build_fmus.py [--out build] [--only plant ...]

Each folder fmus/NAME/ holds one pythonfmu script NAME.py; the FMU is
build/NAME.fmu and bundles the `hypersonic` core package in its resources.
Exits non-zero, listing the problems, when an FMU fails to build or validate.

build/system.ssp (SSP 1.0) holds the three FMUs, every connection (derived by
port name, orchestrator.wiring) and the seed's two runs of Sec. V as parameter
sets: "guided" (adaptive guidance, eps1 = 0.1, eps2 = 0.05, kappa0 = 0,
rho0 = 1, kappa* = 75; the default) and "unguided" (kappa fixed at 75, static
saturations). Third-party tools read it as it is, e.g.
`ecos simulate --path build/system.ssp --parameterSet guided --stepSize 0.02`.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
FMU_SOURCES = ROOT / "fmus"


def sources(only=None) -> dict[str, Path]:
    """The FMU scripts, by component name (the folder's name)."""
    found = {d.name: d / f"{d.name}.py" for d in sorted(FMU_SOURCES.iterdir())
             if (d / f"{d.name}.py").is_file()}
    if only:
        unknown = set(only) - set(found)
        if unknown:
            raise SystemExit(f"build_fmus: no FMU source for {sorted(unknown)}; known: {sorted(found)}")
        found = {k: v for k, v in found.items() if k in only}
    return found


def build_one(name: str, script: Path, out: Path) -> tuple[Path | None, list[str]]:
    """Build out/NAME.fmu: built in a temporary folder inside out/, then renamed
    into place, so that a run reading out/NAME.fmu never sees half an FMU."""
    import os
    import tempfile

    from hypersonic.fmu.build import PACKAGE_DIR, build_fmu, validate
    Path(out).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".build-{name}-", dir=out) as tmp:
        try:
            fmu = build_fmu(script, Path(tmp) / f"{name}.fmu", [PACKAGE_DIR])
        except Exception as e:  # report and go on with the others
            return None, [f"{name}: build failed: {type(e).__name__}: {e}"]
        problems = [f"{name}: {p}" for p in validate(fmu)]
        os.replace(fmu, Path(out) / f"{name}.fmu")
    return Path(out) / f"{name}.fmu", problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "build")
    parser.add_argument("--only", nargs="*", help="component names to build")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    from orchestrator.outdir import build_lock
    with build_lock(args.out):  # one build at a time into a folder (the climb's too)
        return build(args)


def build(args) -> int:
    built, problems = {}, []
    for name, script in sources(args.only).items():
        t0 = time.perf_counter()
        fmu, found = build_one(name, script, args.out)
        problems += found
        if fmu is not None:
            built[name] = fmu
            status = "ok" if not found else f"{len(found)} problem(s)"
            print(f"built {fmu.relative_to(Path.cwd()) if fmu.is_relative_to(Path.cwd()) else fmu}"
                  f" in {time.perf_counter() - t0:.1f} s: {status}")
    if problems:
        print("build_fmus: problems:", *problems, sep="\n  ", file=sys.stderr)
        return 1
    if not args.only:
        print(f"wrote {write_system_file(args.out, built)}")
    return 0


def write_system_file(out: Path, fmus: dict[str, Path]) -> Path:
    """out/system.ssp: the climb's components, their wiring and the seed's two runs."""
    from orchestrator.climb import (DEG, GUIDED_STOP, STEP, guided_parameters,
                                    parameters as unguided_parameters)
    from orchestrator.system_file import write_system

    scenario = dict(v_initial=9000.0, v_final=10500.0, qbar=1800.0, alpha=2.0 * DEG,
                    multipliers=None)  # the seed's Sec. V climb
    guided = guided_parameters(saturate=True, **scenario)
    unguided = unguided_parameters(kappa=75.0, saturate=True, **scenario)
    return write_system(out, fmus, guided, (0.0, GUIDED_STOP, STEP), parameter_set="guided",
                        more_sets={"unguided": unguided})


if __name__ == "__main__":
    sys.exit(main())
