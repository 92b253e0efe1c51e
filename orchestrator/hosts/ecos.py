"""Run our pythonfmu FMUs in a non-Python FMI host: the `ecos` program (ecospy).

Recipe (measured with ecospy 0.7.2, pythonfmu 0.7.0, Python 3.11, Linux):

    with ecos_environment() as env:
        subprocess.run([ecos_executable(), "simulate", "--path", "ToyIntegrator.fmu",
                        "--stepSize", "0.01", "--stopTime", "1"], cwd=workdir, env=env)

- external_host_env() gives LD_PRELOAD (this interpreter's libpython3.x.so),
  PYTHONHOME (sys.base_prefix) and PYTHONPATH (the site-packages holding
  pythonfmu, numpy, scipy). pythonfmu's binary does not link libpython, so
  without them ecos dies with a segmentation fault.
- ecos needs Debian's libtbb12 (libtbb.so.12) and nothing else.
- ecos unpacks every SSP it runs into $TMPDIR/ecos_ssp_<uuid> and never removes
  it (2.7 MB for the climb's system.ssp: 327 of them, 835 MB, had gathered in
  this machine's /tmp). ecos_environment() gives it a TMPDIR of its own,
  removed after the run.
- The wheel installs the binary ecospy/binaries/ecos without the execute bit
  and no `ecos` on PATH: ecos_executable() copies it once into
  ~/.cache/hypersonic/ and makes the copy executable.
- CSV: written to the *current working directory* as `<fmu file stem>.csv`
  (e.g. ToyIntegrator.csv; the log line "Wrote CSV data to file: ..." names it).
  Header: `iterations, time, instance::<name>[REAL], ..., instance::<name>[INT]`
  (separator ", "; the single FMU's instance is called "instance"; Booleans
  are tagged [BOOL]). One row per communication point including t=0. Reals are
  printed with "%f": 6 decimals only. read_ecos_csv() parses it.
- ecos adds stepSize repeatedly and stops when t would pass stopTime, so with
  stepSize 0.01, stopTime 1 the last step (t=1) is missing: 100 rows, not 101.
  run_ecos() passes stopTime + stepSize/2.
- ecos crashes with SIGFPE (exit code 136) when stopTime/stepSize < 10
  (its progress report divides by steps // 10). run_ecos() refuses such runs.
"""
from __future__ import annotations

import contextlib
import csv
import ctypes.util
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

HOST_PACKAGES = ("pythonfmu", "numpy", "scipy")
CACHE_DIR = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hypersonic"


def libpython() -> Path:
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and ".so" in name and (libdir / name).exists():
            return libdir / name
    raise FileNotFoundError("this Python has no shared libpython (built without --enable-shared)")


def site_packages(packages=HOST_PACKAGES) -> list[str]:
    """Directories holding the given packages, in order, without duplicates."""
    dirs = []
    for name in packages:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            continue
        parent = str(Path(list(spec.submodule_search_locations)[0]).parent)
        if parent not in dirs:
            dirs.append(parent)
    return dirs


def external_host_env() -> dict[str, str]:
    """Environment additions a non-Python host needs to run pythonfmu FMUs."""
    return {
        "LD_PRELOAD": str(libpython()),
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": os.pathsep.join(site_packages()),
    }


@contextlib.contextmanager
def ecos_environment():
    """The environment of an ecos process: os.environ, external_host_env(), and
    TMPDIR in a temporary folder of its own, removed when the block ends (with the
    unpacked SSP ecos leaves there)."""
    with tempfile.TemporaryDirectory(prefix="ecos-tmp-") as tmp:
        yield {**os.environ, **external_host_env(), "TMPDIR": tmp}


def ecos_executable() -> Path | None:
    """Path of a runnable `ecos` binary, or None (no ecospy, or no libtbb12)."""
    if ctypes.util.find_library("tbb") is None:
        return None
    found = shutil.which("ecos")
    if found:
        return Path(found)
    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        return None
    binary = Path(list(spec.submodule_search_locations)[0]) / "binaries" / "ecos"
    if not binary.is_file():
        return None
    if os.access(binary, os.X_OK):
        return binary
    return executable_copy(binary)


def executable_copy(binary: Path) -> Path:
    target = CACHE_DIR / f"ecos-{binary.stat().st_size}" / "ecos"
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(f".tmp{os.getpid()}")
        shutil.copy2(binary, tmp)
        tmp.chmod(0o755)
        tmp.replace(target)
    return target


def run_ecos(path: Path, step_size: float, stop_time: float, workdir: Path,
             timeout: float = 300, extra_args: tuple[str, ...] = ()) -> Path:
    """Run `ecos simulate` on an FMU or SSP in workdir; return the CSV path.

    extra_args go to `ecos simulate` as they are (e.g. --scenarioConfig FILE)."""
    if stop_time / step_size < 10 - 1e-9:
        raise ValueError("ecos crashes (SIGFPE) with fewer than 10 steps")
    ecos = ecos_executable()
    if ecos is None:
        raise FileNotFoundError("ecos (ecospy + libtbb12) not available")
    path, workdir = Path(path).resolve(), Path(workdir)
    # ecos accumulates t += dt and stops when t would pass stopTime: with
    # dt = 0.01 and stopTime = 1 it drops the last step. Half a step of slack
    # gives exactly round(stop_time / step_size) steps.
    command = [str(ecos), "simulate", "--path", str(path), "--stepSize", repr(step_size),
               "--stopTime", repr(stop_time + 0.5 * step_size), "--logLevel", "warn",
               *extra_args]
    with ecos_environment() as env:
        result = subprocess.run(command, cwd=workdir, env=env, capture_output=True, text=True,
                                timeout=timeout)
    if result.returncode != 0:
        raise RuntimeError(f"ecos failed ({result.returncode}): {result.stdout}{result.stderr}")
    return workdir / f"{path.stem}.csv"


def read_ecos_csv(csv_path: Path) -> dict[str, list[float]]:
    """Columns of an ecos CSV keyed by plain names: 'time', 'x', ... (instance
    prefix and type tag dropped; for SSP runs the key is '<instance>.<name>')."""
    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f, skipinitialspace=True))
    keys = [column_key(h) for h in rows[0]]
    columns = {k: [] for k in keys}
    for row in rows[1:]:
        for key, value in zip(keys, row):
            columns[key].append(float(value))
    return columns


def column_key(header: str) -> str:
    name = header.split("[")[0].strip()
    instance, _, variable = name.partition("::")
    if not variable:
        return instance
    return variable if instance == "instance" else f"{instance}.{variable}"
