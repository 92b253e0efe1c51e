"""Shared fixtures: the toy FMUs of tests/fmus/, built once per session."""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmus.framework.build import build_fmu  # noqa: E402

# Property tests draw the same examples on every run (a CI run is reproducible);
# HYPOTHESIS_PROFILE=explore draws fresh random examples each run, to look for
# new counterexamples.
settings.register_profile("reproducible", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reproducible"))


TOY_DIR = Path(__file__).resolve().parent / "fmus"
TOYS = ("toy_source", "toy_gain", "toy_integrator", "toy_faulty")
BUILD_SECONDS: dict[str, float] = {}


@pytest.fixture(scope="session", autouse=True)
def session_temporary_folder(tmp_path_factory):
    """TMPDIR and tempfile's folder, for this process and every process it starts,
    inside pytest's base temporary folder, which pytest prunes to the last three
    runs: what tests, fmpy (its extract() never removes what it unpacks), the
    hosts and the compilers leave behind goes with it. Each test session used to
    leave about 40 unpacked FMUs in /tmp (1.7 GB had gathered on this machine)."""
    folder = tmp_path_factory.mktemp("tmp")
    saved = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"] = str(folder)
    tempfile.tempdir = str(folder)
    yield folder
    if saved[0] is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = saved[0]
    tempfile.tempdir = saved[1]


@pytest.fixture(scope="session", autouse=True)
def kernels_ahead_of_time(session_temporary_folder):
    """The step kernels compiled ahead of time, as `python build_fmus.py` and the
    climb leave them (about 30 s once per machine; hypersonic.ahead_build), so
    that every test, in this process, in subprocesses and in other hosts, runs
    the kernels a user's run does. Where they cannot be built, one line says
    why and the JIT serves. The JIT's own paths are tested with
    HYPERSONIC_AHEAD=0 (tests/test_kernels.py)."""
    from studies.build import ensure_kernels

    t0 = time.perf_counter()
    if not ensure_kernels():
        return
    BUILD_SECONDS["kernels (ahead of time)"] = time.perf_counter() - t0


@pytest.fixture(scope="session")
def toy_fmus(tmp_path_factory) -> dict[str, Path]:
    """{'toy_gain': Path('.../ToyGain.fmu'), ...}, each bundling `hypersonic`."""
    dest = tmp_path_factory.mktemp("toy_fmus")
    fmus = {}
    for name in TOYS:
        start = time.perf_counter()
        fmus[name] = build_fmu(TOY_DIR / f"{name}.py", dest)
        BUILD_SECONDS[name] = time.perf_counter() - start
    return fmus


def toy_fixture(name: str):
    """A session fixture giving the path of one toy FMU of toy_fmus."""
    @pytest.fixture(scope="session", name=f"{name}_fmu")
    def fixture(toy_fmus):
        return toy_fmus[name]
    return fixture


toy_source_fmu = toy_fixture("toy_source")
toy_gain_fmu = toy_fixture("toy_gain")
toy_integrator_fmu = toy_fixture("toy_integrator")
toy_faulty_fmu = toy_fixture("toy_faulty")


def pytest_terminal_summary(terminalreporter):
    if BUILD_SECONDS:
        times = ", ".join(f"{k} {v:.3f}" for k, v in BUILD_SECONDS.items())
        terminalreporter.write_line(f"build times (s): {times}")


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory) -> dict[str, Path]:
    """{'plant': Path('.../plant.fmu'), ...}: every FMU of fmus/, built once."""
    from studies import build as build_fmus

    dest = tmp_path_factory.mktemp("project_fmus")
    fmus = {}
    for name, script in build_fmus.sources().items():
        fmu, problems = build_fmus.build_one(name, script, dest)
        assert fmu is not None, problems
        fmus[name] = fmu
    return fmus


@pytest.fixture(scope="session")
def plant_fmu(project_fmus):
    return project_fmus["plant"]


@pytest.fixture(scope="session")
def built_system(project_fmus, tmp_path_factory) -> Path:
    """system.ssp of the project's FMUs (as `python build_fmus.py` writes it), built once."""
    from studies import build as build_fmus

    return build_fmus.write_system_file(tmp_path_factory.mktemp("built_system"), project_fmus)
