"""The compiled kernels (hypersonic.compiled) against their Python source.

Each kernel is one source run two ways: numba's compiled code and the Python
function itself (`py_func`). The operations and libm are the same, so every
result must be equal bit for bit, on random draws and over a recorded climb.
"""
from __future__ import annotations

import ast
import inspect
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hypersonic import compiled
from hypersonic.vehicle import plant_kernel
from hypersonic.vehicle.plant import VehicleSystem, coefficients, modal_propagator

DEG = np.pi / 180.0
needs_numba = pytest.mark.skipif(not hasattr(plant_kernel.held_step, "py_func"),
                                 reason="numba is not available here: only the Python runs")


def python_twin(fn):
    return getattr(fn, "py_func", fn)


def draws(rng, flexible, count):
    """(coefficients as the kernel and as the twin take them, x, u, h, n) of
    perturbed vehicles about random trims with random disturbances."""
    for _ in range(count):
        multipliers = {g: float(rng.uniform(0.8, 1.2)) for g in ("thrust", "lift", "drag",
                                                                  "moment", "mass", "flex")}
        system, trim = VehicleSystem.trimmed(float(rng.uniform(7600, 10900)),
                                             float(rng.uniform(1200, 2200)),
                                             float(rng.uniform(-2, 4)) * DEG, multipliers,
                                             flexible)
        scale = np.array([1e3, 1e3, 1, 1, 1, 1, 10, 1, 10, 1, 10]) * 1e-3
        x = tuple(float(v) for v in np.array(trim.x) + rng.normal(0, 1, 11) * scale
                  * (1.0 if flexible else np.array([1.0] * 5 + [0.0] * 6)))
        u = (float(rng.uniform(0.05, 1.2)), float(rng.uniform(-0.3, 0.3)),
             float(rng.uniform(-0.3, 0.3)))
        n = int(rng.integers(1, 5))
        c = coefficients(system.vehicle)
        yield c, tuple(map(float, c)), x, u, float(rng.choice([0.001, 0.005, 0.01])), n


@needs_numba
@pytest.mark.parametrize("flexible", [True, False])
def test_compiled_plant_step_is_its_python_source_bit_for_bit(flexible):
    twin = python_twin(plant_kernel.held_step)
    for c, c_tuple, x, u, h, n in draws(np.random.default_rng(3), flexible, 200):
        got = plant_kernel.held_step(c, x, *u, h, n, flexible)
        want = twin(c_tuple, x, *u, h, n, flexible)
        assert got == want
        assert all(type(v) is float for v in want)


@needs_numba
def test_compiled_propagator_is_modal_propagator_bit_for_bit():
    rng = np.random.default_rng(5)
    for _ in range(500):
        omega, zeta, tau = rng.uniform(1, 60), rng.uniform(0, 0.99), rng.uniform(0, 0.05)
        assert plant_kernel.propagator(omega, zeta, tau) == modal_propagator(omega, zeta, tau)


@needs_numba
def test_a_recorded_climb_is_the_same_with_and_without_the_compiled_plant():
    """15,000 steps of 10 ms of a guided-like free run from a trim: the plant
    stepped by the compiled kernel and by its Python source, state by state."""
    system, _ = VehicleSystem.trimmed(7846.0, 2000.0, 1.5 * DEG)
    c = coefficients(system.vehicle)
    twin, c_tuple = python_twin(plant_kernel.held_step), tuple(map(float, c))
    x_fast = x_slow = system.x
    rng = np.random.default_rng(8)
    inputs = rng.uniform([0.1, -0.1, -0.1], [0.3, 0.1, 0.1], (1500, 3))
    for k in range(15000):
        u = tuple(float(v) for v in inputs[k // 10])
        x_fast = plant_kernel.held_step(c, x_fast, *u, 0.01, 1, True)
        x_slow = twin(c_tuple, x_slow, *u, 0.01, 1, True)
        assert x_fast == x_slow, k


def test_the_kernel_unpacks_the_coefficients_in_the_order_it_is_packed():
    """held_step unpacks its array in COEFFICIENTS + ATMOSPHERE order (by
    position): the names it binds may be shortened, but each must be its
    coefficient's (lower-cased where the Python step kept short names)."""
    source = textwrap.dedent(inspect.getsource(python_twin(plant_kernel.held_step)))
    body = ast.parse(source).body[0].body
    unpack = next(s for s in body if isinstance(s, ast.Assign)
                  and isinstance(s.value, ast.Name) and s.value.id == "c")
    bound = [e.id for e in unpack.targets[0].elts]
    packed = list(plant_kernel.COEFFICIENTS + plant_kernel.ATMOSPHERE)
    assert len(bound) == len(packed)
    short = {"Iyy": "iyy", "CL_eta1": "cl1", "CL_eta2": "cl2", "CL_eta3": "cl3",
             "CM_eta1": "cm1", "CM_eta2": "cm2", "CM_eta3": "cm3"}
    for name, got in zip(packed, bound):
        assert got in (name, short.get(name), name.lower()), (name, got)


def test_coefficients_check_each_modes_damping():
    system, _ = VehicleSystem.trimmed(7846.0, 2000.0, 1.5 * DEG)
    system.vehicle.zeta2 = 1.0
    with pytest.raises(ValueError, match="zeta"):
        system.step((0.2, 0.0, 0.0), 0.02)
    with pytest.raises(ValueError, match="zeta"):
        coefficients(system.vehicle)


def test_without_numba_the_python_kernels_run_and_say_so_once(tmp_path):
    """HYPERSONIC_COMPILED=0 runs the Python source silently; a numba that does
    not import gives one warning line and the same step."""
    code = ("import sys; from hypersonic.vehicle.plant import VehicleSystem;"
            "from hypersonic import compiled;"
            "s, _ = VehicleSystem.trimmed(7846.0, 2000.0, 0.026);"
            "s.step((0.2, 0.0, 0.01), 0.02); print(compiled.COMPILED, repr(s.x[0]))")
    env = dict(os.environ, HYPERSONIC_COMPILED="0")
    off = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    assert off.stdout.split()[0] == "False" and off.stderr == ""
    (tmp_path / "numba").mkdir()
    (tmp_path / "numba" / "__init__.py").write_text("raise ImportError('broken on purpose')\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path) + os.pathsep + os.environ.get(
        "PYTHONPATH", ""))
    broken = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                            text=True, check=True)
    assert broken.stdout == off.stdout
    lines = broken.stderr.splitlines()
    assert len(lines) == 1 and "pure-Python kernels" in lines[0] and "broken on purpose" in \
        lines[0], broken.stderr
    if compiled.COMPILED:  # this process compiled: the compiled step is the same number
        s, _ = VehicleSystem.trimmed(7846.0, 2000.0, 0.026)
        s.step((0.2, 0.0, 0.01), 0.02)
        assert repr(s.x[0]) == off.stdout.split()[1]


def test_the_cache_is_keyed_on_content_not_on_the_folder(tmp_path):
    """Two copies of the package in two folders (as two unpacked FMUs) share
    one cache entry: the second process loads, it does not compile."""
    if not compiled.COMPILED:
        pytest.skip("numba is not available here")
    import shutil

    import hypersonic

    src = os.path.dirname(hypersonic.__file__)
    code = ("import time; t = time.perf_counter(); import hypersonic.vehicle.plant_kernel as k;"
            "import hypersonic; print(hypersonic.__file__, k.held_step.stats.cache_hits)")
    outputs = []
    for copy in ("a", "b"):
        shutil.copytree(src, tmp_path / copy / "hypersonic",
                        ignore=shutil.ignore_patterns("__pycache__"))
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
                   PYTHONPATH=str(tmp_path / copy))
        run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True, cwd=tmp_path)
        outputs.append(run.stdout.split())
    assert outputs[0][0].startswith(str(tmp_path / "a"))
    assert outputs[1][0].startswith(str(tmp_path / "b"))
    assert outputs[0][1] == "Counter()"          # the first compiled
    assert outputs[1][1] != "Counter()", outputs  # the second loaded what the first wrote
    assert len(list((tmp_path / "cache").iterdir())) == 1
