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

from hypersonic import ahead, compiled
from hypersonic.laws import controller_kernel, guidance_kernel, reference_kernel
from hypersonic.vehicle import plant_kernel, spline_kernel
from hypersonic.vehicle.plant import VehicleSystem, coefficients, modal_propagator

DEG = np.pi / 180.0
KERNEL_MODULES = (plant_kernel, spline_kernel, guidance_kernel, controller_kernel,
                  reference_kernel)
HERE = all([compiled.load(m) for m in KERNEL_MODULES])   # this process compiles them
needs_numba = pytest.mark.skipif(not HERE, reason="numba is not available here: only the "
                                                  "Python runs")


def python_twin(fn):
    return compiled.python(fn)


@pytest.fixture
def pure(monkeypatch):
    """Inside a twin, the kernels it calls are their Python source too."""
    from hypersonic.vehicle import spline_kernel

    monkeypatch.setattr(plant_kernel, "propagator", python_twin(plant_kernel.propagator))
    monkeypatch.setattr(spline_kernel, "locate", python_twin(spline_kernel.locate))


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
def test_compiled_plant_step_is_its_python_source_bit_for_bit(flexible, pure):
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
def test_a_recorded_climb_is_the_same_with_and_without_the_compiled_plant(pure):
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
        coefficients(system.vehicle)


def test_without_numba_the_python_kernels_run_and_say_so_once(tmp_path):
    """HYPERSONIC_COMPILED=0 runs the Python source silently; a numba that does
    not import gives one warning line and the same step."""
    code = ("import sys; from hypersonic.vehicle.plant import VehicleSystem;"
            "from hypersonic import compiled;"
            "s, _ = VehicleSystem.trimmed(7846.0, 2000.0, 0.026); s.load_kernels();"
            "s.step((0.2, 0.0, 0.01), 0.02); print(compiled.COMPILED, repr(s.x[0]))")
    env = dict(os.environ, HYPERSONIC_COMPILED="0")
    off = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    assert off.stdout.split()[0] == "False" and off.stderr == ""
    (tmp_path / "numba").mkdir()
    (tmp_path / "numba" / "__init__.py").write_text("raise ImportError('broken on purpose')\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path) + os.pathsep + os.environ.get(
        "PYTHONPATH", ""))
    env.pop(compiled.SWITCH, None)
    if all(ahead.path(m).is_file() for m in (plant_kernel, spline_kernel)):
        # the ahead-of-time builds need no numba: they still load
        built = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True)
        assert built.stdout.split() == ["True", off.stdout.split()[1]] and built.stderr == ""
    env[compiled.AHEAD_SWITCH] = "0"
    broken = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                            text=True, check=True)
    assert broken.stdout == off.stdout
    lines = broken.stderr.splitlines()
    assert len(lines) == 1 and "pure-Python kernels" in lines[0] and "broken on purpose" in \
        lines[0], broken.stderr
    if HERE:  # this process compiled: the compiled step is the same number
        s, _ = VehicleSystem.trimmed(7846.0, 2000.0, 0.026)
        assert s.kernel[0] is plant_kernel.held_step and compiled.is_compiled(s.kernel[0])
        s.step((0.2, 0.0, 0.01), 0.02)
        assert repr(s.x[0]) == off.stdout.split()[1]


def test_the_cache_is_keyed_on_content_not_on_the_folder(tmp_path):
    """Two copies of the package in two folders (as two unpacked FMUs) share
    one cache entry: the second process loads, it does not compile."""
    if not HERE:
        pytest.skip("numba is not available here")
    import shutil

    import hypersonic

    src = os.path.dirname(hypersonic.__file__)
    code = ("import hypersonic, hypersonic.vehicle.plant_kernel as k;"
            "from hypersonic import compiled; assert compiled.load(k);"
            "print(hypersonic.__file__, k.held_step.stats.cache_hits)")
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


# --- the choking spline (hypersonic/vehicle/spline_kernel.py) ------------------------
def spline_points(rng, count):
    """Random (alpha, qbar, V) over Table I and beyond it on every side (the end
    cells' extension), break points themselves included."""
    from hypersonic.vehicle import spline

    points = [(a, math_exp(lq), v) for a, lq, v in zip(spline._BA, spline._BQ, spline._BV)]
    lo = np.array([spline._BA[0], spline._BQ[0], spline._BV[0]])
    hi = np.array([spline._BA[-1], spline._BQ[-1], spline._BV[-1]])
    span = hi - lo
    for a, lq, v in rng.uniform(lo - 0.2 * span, hi + 0.2 * span, (count, 3)):
        points.append((float(a), math_exp(float(lq)), float(v)))
    return points


def math_exp(x):
    import math

    return math.exp(x)


@needs_numba
def test_compiled_spline_is_the_readable_evaluator_bit_for_bit():
    from hypersonic.vehicle import spline

    phi_ch, with_gradient = spline.functions("seed")
    assert phi_ch is not spline.phi_ch   # the compiled pair serves here
    for alpha, qbar, V in spline_points(np.random.default_rng(13), 3000):
        assert phi_ch(alpha, qbar, V) == spline.phi_ch(alpha, qbar, V)
        assert with_gradient(alpha, qbar, V) == spline.phi_ch_with_gradient(alpha, qbar, V)


@needs_numba
def test_compiled_spline_of_another_engine_is_its_readable_evaluator():
    from hypersonic.params import ENGINES
    from hypersonic.vehicle import spline

    others = [e for e in ENGINES if e != "seed" and spline.data_path(e).exists()]
    if not others:
        pytest.skip("no other engine's table here")
    phi_ch, with_gradient = spline.functions(others[0])
    readable = spline.EngineSpline(others[0])
    for alpha, qbar, V in spline_points(np.random.default_rng(17), 500):
        assert phi_ch(alpha, qbar, V) == readable.phi_ch(alpha, qbar, V)
        assert with_gradient(alpha, qbar, V) == readable.phi_ch_with_gradient(alpha, qbar, V)


def test_the_spline_kernels_python_source_is_the_readable_evaluator(pure):
    """Where numba is missing the readable evaluators serve; the kernels' own
    Python source must still be the same function (it is what numba compiles)."""
    from hypersonic.vehicle import spline, spline_kernel

    ba, bq, bv = (tuple(b) for b in (spline._BA, spline._BQ, spline._BV))
    flat = tuple(spline_kernel.flat_cells(spline._CELLS))
    nq, nv = len(bq) - 1, len(bv) - 1
    value = python_twin(spline_kernel.value)
    with_gradient = python_twin(spline_kernel.with_gradient)
    for alpha, qbar, V in spline_points(np.random.default_rng(19), 300):
        assert value(alpha, qbar, V, ba, bq, bv, flat, nq, nv) == spline.phi_ch(alpha, qbar, V)
        assert with_gradient(alpha, qbar, V, ba, bq, bv, flat, nq, nv) == \
            spline.phi_ch_with_gradient(alpha, qbar, V)


# --- the guidance's kappa root (hypersonic/laws/guidance_kernel.py) ---------------------
@needs_numba
def test_compiled_kappa_root_is_its_python_source_bit_for_bit():
    """Random held states inside the barrier, steps from 1 ms to the slow manifold
    (h = inf), rho from 0 up, slopes of both signs."""
    from hypersonic.laws.guidance_kernel import kappa_root

    twin = python_twin(kappa_root)
    rng = np.random.default_rng(23)
    for _ in range(3000):
        phi_0, ch = 0.05, float(rng.uniform(0.2, 1.5))
        phi_n = float(rng.uniform(phi_0, ch))
        args = (float(rng.uniform(0.0, 150.0)), float(rng.choice([1e-3, 0.02, 0.04, np.inf])),
                float(rng.choice([0.0, rng.uniform(0, 10)])), float(rng.normal(0, 1e-3)), ch,
                phi_n, 0.1, 75.0, phi_0, 1e-13, 100)
        assert kappa_root(*args) == twin(*args)
    empty = (75.0, 0.02, 1.0, 1e-3, 0.05, 0.05, 0.1, 75.0, 0.05, 1e-13, 100)
    assert np.isnan(kappa_root(*empty)) and np.isnan(twin(*empty))


def test_an_empty_barrier_domain_is_named():
    from hypersonic.laws import guidance

    s = guidance.Sensitivity(0.05, 0.05, *([0.0] * 9), 1e-3, (), ())
    with pytest.raises(ValueError, match="barrier domain empty: Phi_0 = 0.05, Phi_ch = 0.05"):
        guidance.kappa_backward_euler(75.0, 0.02, 1.0, s, 0.1, 75.0, 0.05)


# --- when the compiled kernels are loaded (hypersonic.compiled.due) ------------------
SWITCH_CODE = textwrap.dedent("""
    import sys
    from hypersonic import compiled
    compiled.WARMUP_STEPS = compiled._left = 600   # a short warm-up for the test
    from hypersonic.vehicle.plant import VehicleSystem
    s, t = VehicleSystem.trimmed(7846.0, 2000.0, 0.026)
    u = tuple(t.u)
    for _ in range(599):
        s.step(u, 0.02)
    print("numba" in sys.modules)
    for _ in range(200):
        s.step(u, 0.02)
    late, _ = VehicleSystem.trimmed(7846.0, 2000.0, 0.026)   # made after the load
    print(compiled.COMPILED, compiled.is_compiled(late.kernel[0]), repr(s.x),
          repr(s.phi_ch(0.03, 1800.0, 9000.0)))
""")


def test_a_short_run_imports_no_numba_and_a_long_one_switches_without_a_trace():
    """In a fresh process: a plant through one step less than the warm-up leaves
    numba unimported; the next step loads the kernels, and a plant made later
    starts on them; the states are bit for bit those of a run on the Python
    kernels throughout (HYPERSONIC_COMPILED=0)."""
    runs = []
    for switch in (None, "0"):
        env = {k: v for k, v in os.environ.items() if k != compiled.SWITCH}
        env[compiled.AHEAD_SWITCH] = "0"   # the JIT's warm-up: as without the ahead builds
        if switch:
            env[compiled.SWITCH] = switch
        done = subprocess.run([sys.executable, "-c", SWITCH_CODE], env=env,
                              capture_output=True, text=True, check=True)
        runs.append(done.stdout.splitlines())
    (short, on), (short_off, off) = runs
    assert short == "False" and short_off == "False"
    on_compiled, on_late, on_rest = on.split(None, 2)
    off_compiled, off_late, off_rest = off.split(None, 2)
    assert on_compiled == on_late and on_compiled in ("True", "False")
    assert off_compiled == off_late == "False"
    assert on_rest == off_rest   # the same states and Phi_ch, to every digit


@needs_numba
def test_the_switch_at_1_loads_at_once():
    code = ("import sys; from hypersonic.vehicle.plant import VehicleSystem;"
            "from hypersonic import compiled;"
            "s, _ = VehicleSystem.trimmed(7846.0, 2000.0, 0.026);"
            "print(compiled.is_compiled(s.kernel[0]))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, env=dict(os.environ, HYPERSONIC_COMPILED="1"))
    assert done.stdout.strip() == "True"


def test_a_guidance_made_after_the_kernels_loaded_uses_them_at_once():
    from hypersonic.closed_loop import Parts
    from hypersonic.laws import guidance as g
    from hypersonic.vehicle import spline

    if not HERE:
        pytest.skip("numba is not available here")
    P = Parts()
    guid = g.AdaptiveGuidance(g.GuidanceParams(), P.ref, P.loop.gains.k_V, P.loop.gamma[0],
                              P.loop.gamma[1], P.loop.boxes[0], P.ref_substep)
    assert guid._warmup is False and guid._ch is not spline.phi_ch_with_gradient
    assert guid._ch(0.03, 1800.0, 9000.0) == spline.phi_ch_with_gradient(0.03, 1800.0, 9000.0)
    assert compiled.is_compiled(guidance_kernel.kappa_root)


# --- the guidance's step (guidance_kernel.advance against AdaptiveGuidance's Python) ----
def floats(value):
    """Every float in a (nested) result, as its bits (NaN == NaN, -0.0 != 0.0)."""
    if isinstance(value, (tuple, list)):
        return tuple(b for v in value for b in floats(v))
    return (np.float64(value).tobytes(),) if isinstance(value, float) else (value,)


def test_the_guidance_kernels_constants_are_the_readable_ones():
    from hypersonic import params
    from hypersonic.laws import guidance

    assert guidance_kernel.RHO_LOG_STEP_MIN == guidance.RHO_LOG_STEP_MIN
    assert guidance_kernel.V1_SCALE_HALVINGS == params.V1_SCALE_HALVINGS


def guidance_for(drag: bool):
    from hypersonic.closed_loop import Parts
    from hypersonic.laws import controller as law, guidance as g

    P = Parts()
    guid = g.AdaptiveGuidance(g.GuidanceParams(), P.ref, P.loop.gains.k_V, P.loop.gamma[0],
                              P.loop.gamma[1], P.loop.boxes[0], P.ref_substep,
                              law.NOMINAL_DEFLECTION_DRAG if drag else None)
    return P, guid


@needs_numba
@pytest.mark.parametrize("drag", [False, True])
def test_compiled_guidance_step_is_the_readable_one_bit_for_bit_on_random_draws(drag):
    """Random held inputs about the climb: estimates anywhere in Theta_1 and
    Theta_2, V_ref between the set-points, kappa and rho over their ranges,
    states near both barriers (v1's step rule binds, Phi leaves the domain)."""
    from hypersonic.laws.controller import box_bounds
    from hypersonic.params import PHI_0

    P, guid = guidance_for(drag)
    guid.load_kernels()
    assert guid._kernel is not None
    rng = np.random.default_rng(29)
    lo1, hi1 = box_bounds(P.loop.boxes[0])
    lo2, hi2 = box_bounds(P.loop.boxes[1])
    seen = {"scaled": 0, "outside": 0, "refused": 0}
    s0, _, _ = guid.initial_state(P.x0[3] - P.x0[2])
    for _ in range(3000):
        x = tuple(float(v) for v in np.array(P.x0[:5]) + rng.normal(0, 1, 5)
                  * [rng.choice([1.0, 30.0]), 200.0, 0.005, 0.01, 0.01])
        th1 = tuple(float(v) for v in rng.uniform(lo1, hi1))
        th2 = tuple(float(v) for v in rng.uniform(lo2, hi2))
        delta = (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2)))
        s = (float(rng.uniform(7800.0, 9100.0)),) + tuple(s0[1:])
        kappa = float(rng.choice([0.0, rng.uniform(0.0, 150.0), 750.0]))
        rho = float(rng.choice([1e-300, rng.uniform(0.0, 2.0), 50.0]))
        dt = float(rng.choice([0.005, 0.02, 0.04]))
        fast = guid._advance_compiled(s, kappa, rho, x, th1, th2, delta, dt)
        try:
            slow = guid.advance_readable(s, kappa, rho, x, th1, th2, delta, dt)
        except ValueError:
            assert fast is None
            seen["refused"] += 1
            continue
        assert fast is not None
        assert floats(fast) == floats(slow)
        seen["scaled"] += slow[3].v1_scale < 1.0
        seen["outside"] += not slow[3].inside
    # the two refusals: theta1_hat^T B1 = 0 and Phi_ch at Phi_0 (an empty domain)
    x, th2 = tuple(P.x0[:5]), tuple(P.theta0[1])
    for th1, ch in (((0.0,) * 12, guid._ch),
                    (tuple(P.theta0[0]), lambda *a: (PHI_0, 0.0, 0.0, 0.0))):
        guid._ch = ch
        assert guid._advance_compiled(s0, 0.1, 1.0, x, th1, th2, (0.0, 0.0), 0.02) is None
        with pytest.raises(ValueError, match="must be positive|barrier domain empty"):
            guid.advance_readable(s0, 0.1, 1.0, x, th1, th2, (0.0, 0.0), 0.02)
        seen["refused"] += 1
    assert min(seen.values()) > 0, seen   # every branch was taken


@needs_numba
@pytest.mark.parametrize("jacobi", [False, True])
def test_a_guided_climb_steps_its_guidance_the_same_compiled_and_readable(jacobi, monkeypatch):
    """Every step of 60 s of the seed's guided climb on a perturbed vehicle: the
    compiled step gives what the readable one gives, to the bit."""
    from hypersonic.closed_loop import SampledLoop
    from hypersonic.laws import guidance as g
    from studies.climb import guided_parameters

    compiled_step = g.AdaptiveGuidance._advance_compiled
    steps = []

    def both(self, s, kappa, rho, x, th1, th2, delta, dt):
        fast = compiled_step(self, s, kappa, rho, x, th1, th2, delta, dt)
        assert floats(fast) == floats(self.advance_readable(s, kappa, rho, x, th1, th2,
                                                            delta, dt))
        steps.append(fast[3].v1_scale)
        return fast

    monkeypatch.setattr(g.AdaptiveGuidance, "_advance_compiled", both)
    monkeypatch.setattr(compiled, "_left", 0)   # the kernels at the first step
    values = guided_parameters(9000.0, 10500.0, 1800.0, 2.0 * DEG, True,
                               {"thrust": 0.9, "drag": 1.1, "lift": 0.95})
    SampledLoop(values).run(60.0, 0.02, jacobi=jacobi)
    assert len(steps) == 3000


# --- the inner loop's law (3) and update (4) (controller_kernel) ------------------------
def test_the_controller_kernels_constants_are_the_readable_ones():
    from hypersonic.laws import controller as law, controller_kernel as k, design_model as dm

    assert (k.B2C_AT, k.B2E_AT, k.B3C_AT, k.B3E_AT) == (dm.B2C_AT, dm.B2E_AT, dm.B3C_AT,
                                                        dm.B3E_AT)
    assert k.SIZES == (dm.P1, dm.P2, dm.P3) and k.N_THETA == sum(k.SIZES)
    assert (k.DRAG_PASSES, k.DRAG_TOL) == (law.InnerLoop.DRAG_PASSES, law.InnerLoop.DRAG_TOL)


@needs_numba
@pytest.mark.parametrize("saturate,drag", [(False, False), (True, False), (True, True)])
def test_compiled_inner_loop_is_the_readable_one_bit_for_bit(saturate, drag):
    """Law (3) with and without regressors and applied inputs, and update (4) with
    and without tuning inputs, at random states, references and estimates
    anywhere in Theta_i (the projection and the clip both act)."""
    from hypersonic.closed_loop import Parts
    from hypersonic.laws import controller as law

    P = Parts()
    loop = law.make_inner_loop(saturate=saturate, deflection_drag=drag)
    loop.load_kernels()
    assert loop._kernel is not None
    rng = np.random.default_rng(31)
    bounds = [law.box_bounds(b) for b in loop.boxes]
    clipped = saturated = 0
    for _ in range(2000):
        x = tuple(float(v) for v in np.array(P.x0[:5]) + rng.normal(0, 1, 5)
                  * [30.0, 300.0, 0.01, 0.02, 0.02])
        ref = tuple(float(v) for v in np.array(P.ref.signals(P.s0, 0.01))
                    + rng.normal(0, 1, 10) * [30, 5, 1, 300, 10, 1, 0.1, 0.01, 0.01, 0.01])
        theta = tuple(tuple(float(v) for v in rng.uniform(lo, hi)) for lo, hi in bounds)
        applied = None if rng.random() < 0.5 else (float(rng.uniform(0.05, 1.5)),
                                                   float(rng.uniform(-0.3, 0.3)),
                                                   float(rng.uniform(-0.3, 0.3)))
        for regressors in (False, True):   # the second, with regressors, is updated from
            fast = loop.evaluate(x, ref, theta, regressors, applied)
            assert floats(fast) == floats(loop.evaluate_readable(x, ref, theta, regressors,
                                                                 applied))
        saturated += fast.Phi != fast.Phi_cmd
        v1 = tuple(float(v) for v in rng.normal(0, 1e-4, 12))
        v2 = tuple(float(v) for v in rng.normal(0, 1e-4, 13))
        dt = float(rng.choice([0.005, 0.02, 0.04, 5.0]))
        for v in ((None, None), (v1, v2), (v1, None)):
            new = loop.advance(theta, fast, dt, *v)
            assert floats(new) == floats(loop.advance_readable(theta, fast, dt, *v))
        clipped += any(t in (lo, hi) for t, lo, hi in zip(new[0], *bounds[0]))
    assert clipped > 0 and (saturated > 0 or not saturate)


@needs_numba
@pytest.mark.parametrize("jacobi", [False, True])
def test_a_guided_climb_is_the_same_on_the_compiled_kernels_and_the_readable_code(
        jacobi, monkeypatch):
    """60 s of the seed's guided climb (a perturbed vehicle, the deflection drag in
    the design model): every recorded column, step by step, the same to the bit
    with all the compiled kernels and with the readable Python throughout."""
    from hypersonic.closed_loop import SampledLoop
    from studies.climb import guided_parameters

    values = guided_parameters(9000.0, 10500.0, 1800.0, 2.0 * DEG, True,
                               {"thrust": 0.9, "drag": 1.1, "lift": 0.95})
    values.update({"controller.deflection_drag": True})
    with monkeypatch.context() as m:
        m.setattr(compiled, "_left", 0)   # every component loads at its start
        fast = SampledLoop(values).run(60.0, 0.02, jacobi=jacobi)
    with monkeypatch.context() as m:   # nothing loads: the readable code runs
        m.setattr(compiled, "_LOADED", {})
        m.setattr(compiled, "load", lambda module: False)
        m.setattr(compiled, "_left", 10 ** 9)
        for module in KERNEL_MODULES:   # and kernels loaded earlier in this process
            for name, _, _ in compiled._KERNELS.get(module.__name__, []):
                m.setattr(module, name, python_twin(getattr(module, name)))
        slow = SampledLoop(values).run(60.0, 0.02, jacobi=jacobi)
    assert list(fast.columns) == list(slow.columns) and len(fast) == 3001
    for column in fast.columns:
        a, b = fast[column].to_numpy(), slow[column].to_numpy()
        assert a.tobytes() == b.tobytes(), column


# --- the reference filters (reference_kernel) -----------------------------------------
def test_the_reference_kernels_altitude_is_the_atmospheres():
    from hypersonic.laws import reference_kernel
    from hypersonic.vehicle import atmosphere

    rng = np.random.default_rng(37)
    for qbar, V in zip(rng.uniform(500, 3000, 500), rng.uniform(6000, 12000, 500)):
        want = atmosphere.altitude(float(qbar), float(V))
        assert python_twin(reference_kernel.altitude)(float(qbar), float(V)) == want
        if HERE:
            assert reference_kernel.altitude(float(qbar), float(V)) == want


@needs_numba
def test_compiled_reference_filters_are_their_python_source_bit_for_bit(monkeypatch):
    """Reference.advance through the compiled filters and through their Python source
    (the kernels it calls included), from random states, gains and steps (many
    substeps where kappa is large far from V_inf)."""
    from hypersonic.closed_loop import Parts
    from hypersonic.laws import reference_kernel

    compiled.load(reference_kernel)
    ref = Parts().ref
    rng = np.random.default_rng(41)
    cases = []
    for _ in range(1500):
        s = (float(rng.uniform(8000, 10600)), float(rng.uniform(85000, 100000)),
             float(rng.normal(0, 30)), float(rng.normal(0, 3)), float(rng.normal(0.03, 0.01)),
             float(rng.normal(0, 0.01)))
        cases.append((s, float(rng.choice([0.0, rng.uniform(0, 1), 75.0, 750.0])),
                      float(rng.choice([0.005, 0.02, 0.04])), float(rng.choice([0.01, 0.02])),
                      None if rng.random() < 0.5 else float(rng.uniform(0.05, 1.0))))
    fast = [ref.advance(*case) for case in cases]
    for name in ("filters", "altitude", "_jerk", "_accel"):
        monkeypatch.setattr(reference_kernel, name, python_twin(getattr(reference_kernel, name)))
    slow = [ref.advance(*case) for case in cases]
    assert floats(fast) == floats(slow)


def test_a_caller_expecting_a_long_run_loads_at_once(monkeypatch):
    monkeypatch.setattr(compiled, "_left", compiled.WARMUP_STEPS)
    # as without the ahead-of-time builds
    monkeypatch.setattr(compiled, "_ahead_ready", {plant_kernel.__name__: False})
    compiled.expect(compiled.WARMUP_STEPS - 1)   # short of the break-even: the warm-up
    assert not compiled.ready(plant_kernel) and not compiled.ready()
    compiled.expect(compiled.WARMUP_STEPS)
    assert compiled.ready(plant_kernel) and compiled.ready()


def test_a_kernel_module_with_an_ahead_build_is_ready_at_once(monkeypatch):
    monkeypatch.setattr(compiled, "_left", compiled.WARMUP_STEPS)
    monkeypatch.setattr(compiled, "_ahead_ready", {})
    assert compiled.ready(plant_kernel) == ahead.path(plant_kernel).is_file()
    monkeypatch.setenv(compiled.AHEAD_SWITCH, "0")
    monkeypatch.setattr(compiled, "_ahead_ready", {})
    assert not compiled.ready(plant_kernel)


@needs_numba
def test_the_compiled_guidance_follows_parameters_set_after_it_loaded():
    """AdaptiveGuidance.p replaced after load_kernels: the compiled step packs the new
    parameters, and still gives what the readable step gives."""
    import dataclasses

    P, guid = guidance_for(False)
    guid.load_kernels()
    s, kappa, rho = guid.initial_state(P.x0[3] - P.x0[2])
    args = (kappa, rho, tuple(P.x0[:5]), tuple(P.theta0[0]), tuple(P.theta0[1]), (0.0, 0.0),
            0.02)
    before = guid._advance_compiled(s, *args)
    guid.p = dataclasses.replace(guid.p, eps2=10.0 * guid.p.eps2)
    after = guid._advance_compiled(s, *args)
    assert floats(after) == floats(guid.advance_readable(s, *args))
    assert after[3].rho_dot != before[3].rho_dot
