"""Build the FMUs into a folder, validate each, and write its system.ssp.

    python -m studies.build [--out build] [--only plant ...]
    python build_fmus.py ...          (the same, from a source checkout)

OUT/NAME.fmu for each folder fmus/NAME/ (fmus.build). OUT/system.ssp (SSP 1.0)
holds the three FMUs, every connection (derived by port name,
orchestrator.wiring) and the seed's two runs of Sec. V as parameter sets:
"guided" (adaptive guidance, eps1 = 0.1, eps2 = 0.05, kappa0 = 0, rho0 = 1,
kappa* = 75; equal to the FMUs' start values, so a host that applies no set
runs it too) and "unguided" (kappa fixed at 75, static saturations).
Third-party tools read it as it is, e.g.
`ecos simulate --path build/system.ssp --stepSize 0.02 --stopTime 300.01` (ecos
stops before t would pass stopTime: 300 would end at 299.98 s), or libcosim's
`CosimExecution.from_ssp_file("build/system.ssp")` (the step from the SSD).
OUT/fmi3/NAME.fmu are the FMUs' FMI 3.0 variants (pythonfmu3, from the same
specs: fmus.framework.build3) and OUT/fmi3/system.ssp the same system of them
(its SSD written from their descriptions, so it equals OUT/system.ssp's);
`--no-fmi3` skips them.
Then the step kernels are compiled ahead of time, where they are not yet for
this source (hypersonic.ahead_build: about 30 s once per machine; `--no-kernels`
skips it): the FMUs, the master and the studies then load them in
milliseconds in every process. Without them numba's JIT serves.
Exits non-zero, listing the problems, when an FMU fails to build or validate.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fmus.build import build_one, is_stale, sources
from hypersonic import ahead, ahead_build
from hypersonic.scenario import SEED
from orchestrator.outdir import build_lock
from orchestrator.system_file import write_system

from .parameter_sets import (ALTERNATIVES, COMPONENTS, ClimbError, hedging_parameters,
                             scenario_parameters)

BUILD_DIR = Path("build")  # relative to the working folder, like `python build_fmus.py`'s


def ensure_fmus(build_dir: Path = BUILD_DIR, names=COMPONENTS) -> dict[str, Path]:
    """{component: FMU} from build_dir, (re)building the missing or stale ones,
    and build_dir/system.ssp when it is missing or older than an FMU.

    Under build_dir's build lock (outdir.build_lock): two commands that find the
    FMUs missing or stale build them one after the other (the second finds them
    fresh), and each FMU is renamed into place whole (fmus.build.build_one)."""
    build_dir = Path(build_dir)
    try:
        build_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ClimbError(f"cannot create the FMU folder {build_dir}: {e.strerror or e}") from None
    scripts, fmus = sources(tuple(names)), {}
    with build_lock(build_dir):
        for name in names:
            fmu = build_dir / f"{name}.fmu"
            if is_stale(fmu, name):
                try:
                    built, problems = build_one(name, scripts[name], build_dir)
                except OSError as e:  # a folder we may read but not write (a read-only checkout)
                    raise ClimbError(f"cannot build {name}.fmu into {build_dir}: "
                                     f"{e.strerror or e}") from None
                if built is None or problems:
                    raise ClimbError(f"cannot build {name}.fmu: {'; '.join(problems)}")
            fmus[name] = fmu
        system = build_dir / "system.ssp"
        if not system.is_file() or any(system.stat().st_mtime < fmus[n].stat().st_mtime
                                       for n in COMPONENTS if n in fmus):
            try:
                write_system_file(build_dir, fmus)
            except OSError as e:
                raise ClimbError(f"cannot write {system}: {e.strerror or e}") from None
    ensure_kernels()
    return fmus


def ensure_kernels() -> bool:
    """The step kernels compiled ahead of time for this source (hypersonic.ahead),
    built if missing, under the kernel folder's lock (two commands build once);
    False (after one line on stderr: numba's JIT serves) where they cannot be."""
    try:
        with build_lock(ahead.folder()):
            return ahead_build.build()
    except OSError as e:
        print(f"hypersonic: cannot compile the kernels ahead of time ({e.strerror or e}); "
              "numba's JIT will serve", file=sys.stderr)
        return False


def write_system_file(out: Path, fmus: dict[str, Path]) -> Path:
    """out/system.ssp: the climb's components, their wiring and the seed's two runs
    (hypersonic.scenario.SEED). The components are listed in COMPONENTS order
    whoever calls (the build step, the climb's ensure_fmus): the SSD's order
    breaks the ties of the Gauss-Seidel order, so it must not depend on that."""
    guided = scenario_parameters(SEED, guided=True)
    unguided = scenario_parameters(SEED, guided=False)
    fmus = {**{n: fmus[n] for n in COMPONENTS if n in fmus},
            **{n: f for n, f in fmus.items() if n not in ALTERNATIVES}}
    return write_system(out, fmus, guided, (0.0, SEED.stop_guided, SEED.step),
                        parameter_set="guided", more_sets={"unguided": unguided})


def write_hedging_file(out: Path, fmus: dict[str, Path]) -> Path:
    """out/hedging.ssp: the climb with the hedging FMU in the guidance's place (the
    instance "guidance"), the seed's climb with the plant's fuel limiter as its
    parameter set "hedging" (studies.parameter_sets.hedging_parameters)."""
    system = {n: fmus[n] for n in COMPONENTS}
    system["guidance"] = fmus["hedging"]
    return write_system(out, system, hedging_parameters(SEED),
                        (0.0, SEED.stop_guided, SEED.step), parameter_set="hedging",
                        name="hedging")


FMI3_DIR = "fmi3"  # OUT/fmi3/: the FMI 3.0 variants and their system.ssp


def build(out: Path, only=None, fmi3: bool = True, kernels: bool = True) -> int:
    """Build (and validate) the FMUs into out, and with fmi3 their FMI 3.0
    variants into out/fmi3; the system files too unless `only`; with kernels,
    the kernels ahead of time (ensure_kernels: a failure there is not the
    build's, numba's JIT serves)."""
    problems = []
    targets = [("2.0", Path(out))] + ([("3.0", Path(out) / FMI3_DIR)] if fmi3 else [])
    systems = []
    for version, folder in targets:
        built = {}
        for name, script in sources(only).items():
            t0 = time.perf_counter()
            fmu, found = build_one(name, script, folder, fmi_version=version)
            problems += found
            if fmu is not None:
                built[name] = fmu
                status = "ok" if not found else f"{len(found)} problem(s)"
                print(f"built {shown(fmu)} in {time.perf_counter() - t0:.1f} s: {status}")
        systems.append((folder, built))
    if problems:
        print("build_fmus: problems:", *problems, sep="\n  ", file=sys.stderr)
        return 1
    if not only:
        for folder, built in systems:
            print(f"wrote {shown(write_system_file(folder, built))}")
            if "hedging" in built and all(n in built for n in COMPONENTS):
                print(f"wrote {shown(write_hedging_file(folder, built))}")
    if kernels:
        ensure_kernels()
    return 0


def shown(path: Path) -> Path:
    """path relative to the working folder when it is inside it."""
    path = Path(path).resolve()
    return path.relative_to(Path.cwd()) if path.is_relative_to(Path.cwd()) else path


def main(argv=None, default_out: Path = BUILD_DIR) -> int:
    parser = argparse.ArgumentParser(prog="build_fmus.py", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=default_out,
                        help=f"folder of the FMUs and system.ssp (default: {default_out})")
    parser.add_argument("--only", nargs="*", metavar="NAME",
                        help=f"build only these components (of {', '.join(sources())}); "
                             f"the system file is then left alone")
    parser.add_argument("--no-fmi3", dest="fmi3", action="store_false",
                        help=f"do not build the FMI 3.0 variants into OUT/{FMI3_DIR}/")
    parser.add_argument("--no-kernels", dest="kernels", action="store_false",
                        help="do not compile the step kernels ahead of time "
                             "(hypersonic.ahead_build; numba's JIT then serves)")
    args = parser.parse_args(argv)
    try:
        sources(args.only)
        args.out.mkdir(parents=True, exist_ok=True)
    except ValueError as e:
        parser.error(str(e))
    except OSError as e:
        parser.error(f"cannot create {args.out}: {e.strerror or e}")
    with build_lock(args.out):  # one build at a time into a folder (the climb's too)
        return build(args.out, args.only, args.fmi3, args.kernels)


if __name__ == "__main__":
    sys.exit(main())
