"""`python -m orchestrator doctor`: what a non-Python FMI tool needs to load our FMUs.

Our FMUs are pythonfmu FMUs: their binary embeds this host's Python but does
not link libpython, and the FMU carries no interpreter nor numpy. A C/C++
host (Ecos, FMPy's C tools, OMSimulator, ...) therefore needs:

    LD_PRELOAD   this interpreter's shared libpython3.x.so
    PYTHONHOME   sys.base_prefix (the standard library)
    PYTHONPATH   the site-packages holding pythonfmu, numpy and scipy

The doctor prints those values, checks each (the library loads, the standard
library is there, a clean interpreter with only these variables imports the
packages), and with --ecos runs an FMU in the `ecos` program as a real test.
"""
from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from fmpy.validation import validate_fmu

from .hosts.ecos import (HOST_PACKAGES, ecos_executable, external_host_env, libpython,
                       read_ecos_csv, run_ecos)

PROBE = '''"""Doctor's probe FMU: y = 2*u."""
from fmus.framework.ports import Port
from fmus.framework.slave import PortSlave


class DoctorProbe(PortSlave):
    description = "orchestrator doctor probe"
    PORTS = (
        Port("u", "input", start=1.0),
        Port("y", "output", depends_on=("u",)),
    )

    def compute_outputs(self):
        self.y = 2.0 * self.u

    def step(self, t, dt):
        self.compute_outputs()
'''


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    required: bool = True


def host_env() -> dict[str, str]:
    return external_host_env()


def check_libpython() -> Check:
    try:
        path = libpython()
    except FileNotFoundError as e:
        return Check("libpython", False, str(e))
    try:
        ctypes.CDLL(str(path)).Py_Initialize
    except (OSError, AttributeError) as e:
        return Check("libpython", False, f"{path} does not load as libpython: {e}")
    return Check("libpython", True, str(path))


def check_pythonhome(home: str) -> Check:
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    stdlib = Path(home) / "lib" / version
    missing = [p for p in (stdlib / "os.py", stdlib / "lib-dynload") if not p.exists()]
    if missing:
        return Check("PYTHONHOME", False, f"{home}: no {missing[0]}")
    return Check("PYTHONHOME", True, f"{home} (standard library in {stdlib})")


def check_pythonpath(env: dict[str, str]) -> Check:
    code = ("import importlib, sys\n"
            f"for n in {HOST_PACKAGES!r}:\n"
            "    m = importlib.import_module(n)\n"
            "    print(n, getattr(m, '__version__', '?'), m.__file__)\n")
    clean = {"PATH": os.environ.get("PATH", ""), "PYTHONHOME": env["PYTHONHOME"],
             "PYTHONPATH": env["PYTHONPATH"], "PYTHONNOUSERSITE": "1"}
    result = subprocess.run([sys.executable, "-S", "-c", code], env=clean, capture_output=True,
                            text=True, timeout=60)
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ["?"])[-1]
        return Check("PYTHONPATH", False, f"{env['PYTHONPATH']}: {last}")
    found = ", ".join(" ".join(line.split()[:2]) for line in result.stdout.splitlines())
    return Check("PYTHONPATH", True, f"{env['PYTHONPATH']} ({found})")


def check_pythonfmu_binary() -> Check:
    # pythonfmu here, not at the top: `python -m orchestrator` imports this module
    # for its subcommand, and only this check needs pythonfmu
    import pythonfmu

    binary = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / \
        "libpythonfmu-export.so"
    if not binary.exists():
        return Check("pythonfmu binary", False, f"missing: {binary}")
    try:
        out = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, timeout=30)
        links = "libpython" in out.stdout
    except OSError:
        links = False
    detail = "links libpython" if links else "does not link libpython: LD_PRELOAD is needed"
    return Check("pythonfmu binary", True, f"{binary.name} {detail}", required=False)


def check_ecos(required: bool) -> Check:
    ecos = ecos_executable()
    if ecos is None:
        return Check("ecos", False, "not available (pip install ecospy; apt-get install "
                     "libtbb12)", required)
    return Check("ecos", True, str(ecos), required)


def run_in_ecos(fmu: Path | None) -> Check:
    """Run an FMU (by default a freshly built probe) in ecos with the host env."""
    with tempfile.TemporaryDirectory(prefix="doctor-") as tmp:
        tmp = Path(tmp)
        if fmu is None:
            fmu = build_probe(tmp)
        try:
            csv = run_ecos(Path(fmu), 0.1, 1.0, tmp, timeout=120)
            columns = read_ecos_csv(csv)
        except Exception as e:
            return Check("ecos run", False, f"{Path(fmu).name}: {str(e).strip()[:300]}")
    rows = len(columns.get("time", []))
    return Check("ecos run", rows > 0, f"{Path(fmu).name}: {rows} rows from ecos")


def build_probe(folder: Path) -> Path:
    # here, not at the top: the master imports no FMU framework (the layers'
    # one exception, pyproject.toml), and the builder loads pythonfmu
    from fmus.framework.build import build_fmu

    script = folder / "doctor_probe.py"
    script.write_text(PROBE)
    return build_fmu(script, folder)


def check_fmu(fmu: Path) -> Check:
    if not fmu.exists():
        return Check("FMU", False, f"not found: {fmu}")
    problems = validate_fmu(str(fmu))
    if problems:
        return Check("FMU", False, f"{fmu.name}: {len(problems)} problems: {problems[0]}")
    return Check("FMU", True, f"{fmu.name}: modelDescription.xml valid (fmpy)")


def doctor(fmu: Path | None = None, run_ecos: bool = False, stream=None) -> int:
    stream = stream or sys.stdout
    env = {}
    checks = [check_libpython()]
    try:
        env = host_env()
    except FileNotFoundError as e:
        checks.append(Check("environment", False, str(e)))
    if env:
        checks += [check_pythonhome(env["PYTHONHOME"]), check_pythonpath(env)]
    checks.append(check_pythonfmu_binary())
    if fmu is not None:
        checks.append(check_fmu(Path(fmu)))
    checks.append(check_ecos(required=run_ecos))
    if run_ecos and checks[-1].ok and env:
        checks.append(run_in_ecos(fmu))
    for c in checks:
        status = "OK  " if c.ok else ("FAIL" if c.required else "note")
        print(f"{status} {c.name:17s} {c.detail}", file=stream)
    if env:
        print("\nA non-Python FMI tool on this host loads our FMUs with:", file=stream)
        for key in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH"):
            print(f"  export {key}={env[key]}", file=stream)
    failed = [c for c in checks if c.required and not c.ok]
    return 1 if failed else 0
