"""The component specs (hypersonic.components): pure Python, the single source of the
FMUs and of the monolithic references; what each FMU bundles."""
from __future__ import annotations

import math
import pkgutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

import hypersonic
from hypersonic import closed_loop
from hypersonic.components.base import Component, ComponentError
from hypersonic.components.controller import Controller
from hypersonic.components.guidance import Guidance
from hypersonic.components.plant import Plant
from fmus.framework.build import build_fmu, bundled_modules

ROOT = Path(__file__).resolve().parents[1]
SPECS = {"plant": Plant, "controller": Controller, "guidance": Guidance}


def core_modules() -> list[str]:
    """Every module of the physics core: hypersonic and hypersonic.*."""
    found = ["hypersonic"]
    found += [info.name for info in pkgutil.walk_packages(hypersonic.__path__, "hypersonic.")]
    return sorted(found)


def run_python(code: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def test_the_core_imports_without_pythonfmu_or_fmpy():
    modules = core_modules()
    assert {"hypersonic.closed_loop", "hypersonic.components.plant",
            "hypersonic.components.controller", "hypersonic.components.guidance"} <= set(modules)
    code = "; ".join(f"import {m}" for m in modules) + (
        "; import sys; bad = [m for m in ('pythonfmu', 'fmpy') if m in sys.modules]"
        "; assert not bad, bad")
    run = run_python(code)
    assert run.returncode == 0, run.stderr[-2000:]


def test_the_monolithic_reference_builds_its_parts_through_the_specs():
    P = closed_loop.Parts()
    plant, controller, guidance = (P.components[c] for c in ("plant", "controller", "guidance"))
    assert isinstance(plant, Plant) and isinstance(controller, Controller)
    assert P.plant is plant.system and P.loop is controller.loop and P.ref is guidance.ref
    assert P.theta0 == controller.estimates and P.s0 == guidance.state
    assert closed_loop.fmu_defaults("plant") == Plant.parameter_defaults()
    assert closed_loop.fmu_input_starts("controller") == Controller.input_starts()


def test_create_refuses_unknown_and_out_of_range_parameters():
    with pytest.raises(KeyError, match="no_such"):
        Plant.create({"no_such": 1.0})
    with pytest.raises(ComponentError, match=r"parameter substep = 1.0 is outside"):
        Plant.create({"substep": 1.0})


def test_a_spec_warns_through_its_hook_and_the_fmu_adapter_maps_it_to_the_fmi_log():
    controller = Controller.create()
    messages = []
    controller.warn = messages.append
    controller.V = 0.0                       # a host that starts every input at 0
    controller.compute_outputs()
    assert len(messages) == 1 and "input V = 0.0 at initialisation" in messages[0]
    assert math.isfinite(controller.Phi)

    from pythonfmu.enums import Fmi2Status

    from fmus.framework.slave import spec_slave
    slave = spec_slave(Controller)(instance_name="t", resources=None)
    slave.warn("a warning")
    assert [(m.status, m.msg) for m in slave.log_queue] == [(Fmi2Status.warning, "a warning")]


def test_spec_slave_refuses_a_spec_that_defines_fmi_callbacks():
    from fmus.framework.slave import spec_slave

    class Bad(Component):
        def do_step(self, t, dt):
            return True

    with pytest.raises(TypeError, match="do_step"):
        spec_slave(Bad)


# ----- what each FMU bundles -------------------------------------------------------
def bundled(fmu: Path) -> set[str]:
    """Dotted names of the hypersonic and fmus modules in the FMU's resources."""
    with zipfile.ZipFile(fmu) as z:
        files = [n.removeprefix("resources/") for n in z.namelist()
                 if n.startswith(("resources/hypersonic/", "resources/fmus/"))
                 and n.endswith(".py")]
    return {f.removesuffix(".py").removesuffix("/__init__").replace("/", ".") for f in files}


@pytest.mark.parametrize("name", ["plant", "controller", "guidance"])
def test_an_fmu_bundles_only_the_modules_its_script_imports(name, project_fmus, tmp_path):
    script = ROOT / "fmus" / name / f"{name}.py"
    inside = bundled(project_fmus[name])
    assert inside == bundled_modules(script)
    for absent in ("hypersonic.closed_loop", "orchestrator.hosts.ecos", "fmus.build",
                   "fmus.framework.build", "fmus.framework.model_description"):
        assert absent not in inside
    # the script, imported from the FMU's resources alone, loads its modules from there
    with zipfile.ZipFile(project_fmus[name]) as z:
        z.extractall(tmp_path)
    resources = tmp_path / "resources"
    run = run_python(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(resources)!r})
        import {name}
        loaded = {{m: getattr(mod, '__file__', '') for m, mod in sys.modules.items()
                  if m.split('.')[0] in ('hypersonic', 'fmus')}}
        outside = [m for m, f in loaded.items() if not f.startswith({str(resources)!r})]
        assert not outside, outside
        print(' '.join(sorted(loaded)))
        """), cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    assert set(run.stdout.split()) <= inside


def test_an_fmu_instantiates_many_times_in_one_process(plant_fmu):
    """pythonfmu 0.7.0's findClass drops a reference to the script's globals at each
    instantiation (fmus.framework.slave): a two-line script must survive it."""
    code = textwrap.dedent(f"""
        import gc, sys
        sys.path.insert(0, {str(ROOT / 'tests')!r})
        from fmi_run import SingleFmu
        for _ in range(6):
            f = SingleFmu({str(plant_fmu)!r})
            f.step(0.02)
            f.close()
            gc.collect()
        print("ok")
        """)
    run = run_python(code, cwd=ROOT / "tests")
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]


def test_fmus_that_share_a_process_import_what_the_first_bundle_lacks(project_fmus):
    """The first FMU loaded supplies the process's `hypersonic` package (one
    sys.modules); the plant's bundle has no guidance modules: the guidance FMU
    loaded after it imports them from its own bundle (hypersonic._bundles)."""
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT / 'tests')!r})
        from fmi_run import SingleFmu
        runs = [SingleFmu(p) for p in ({str(project_fmus['plant'])!r},
                                       {str(project_fmus['controller'])!r},
                                       {str(project_fmus['guidance'])!r})]
        for run in runs:
            run.step(0.02)
        import hypersonic, hypersonic.components.guidance as g
        assert hypersonic.__file__.startswith(str(runs[0].dir)), hypersonic.__file__
        assert g.__file__.startswith(str(runs[2].dir)), g.__file__
        for run in runs:
            run.close()
        print("ok")
        """)
    run = run_python(code, cwd=ROOT / "tests")
    # the guidance alone (adaptive, its default) warns that t_x is not connected
    lines = run.stdout.strip().splitlines()
    assert run.returncode == 0 and lines[-1] == "ok", run.stderr[-2000:]
    assert all(line.startswith("[WARNING]") for line in lines[:-1]), lines


# ----- a new plant output is one edit to the plant's spec -------------------------
VARIANT = '''
from hypersonic.components.plant import Plant as PlantSpec
from hypersonic.components.ports import Port
from fmus.framework.slave import spec_slave


class PlantWithQbarRatio(PlantSpec):   # the one edit: a port and its value
    PORTS = PlantSpec.PORTS + (Port("qbar_over_V", "output", unit="lbf.s/ft3", depends_on=(),
                                    description="qbar / V"),)

    def compute_outputs(self):
        super().compute_outputs()
        self.qbar_over_V = self.qbar / self.V


class Plant(spec_slave(PlantWithQbarRatio)):
    pass
'''


def test_a_new_plant_output_is_one_edit_to_the_spec(tmp_path, project_fmus, monkeypatch):
    """One subclass of the plant's spec (a port and its value) and nothing else: the
    FMU declares and computes the output, the co-simulation records it, and both
    monolithic references record it (their plant columns come from the spec's
    ports), equal to the co-simulation's; no other column moves."""
    import importlib

    import numpy as np
    import pandas as pd
    from fmpy import read_model_description

    from orchestrator.simulation import simulate
    from orchestrator.system_file import write_system

    sys.path.insert(0, str(ROOT / "tests"))
    from fmi_run import SingleFmu

    folder = tmp_path / "variant"
    folder.mkdir()
    (folder / "plant_variant.py").write_text(VARIANT)
    fmu = build_fmu(folder / "plant_variant.py", tmp_path / "PlantVariant.fmu")
    md = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    assert md["qbar_over_V"].causality == "output" and md["qbar_over_V"].unit == "lbf.s/ft3"
    assert set(md) == {p.name for p in Plant.PORTS} | {"qbar_over_V"}
    run = SingleFmu(fmu)
    try:
        run.step(0.02)
        qbar, V, ratio = run.get("qbar", "V", "qbar_over_V")
        assert ratio == qbar / V and math.isfinite(ratio)
    finally:
        run.close()

    # the same spec in this process, for the monolithic references
    monkeypatch.syspath_prepend(str(folder))
    spec = importlib.import_module("plant_variant").PlantWithQbarRatio
    values = {"guidance.kappa_star": 0.005, "controller.saturate": True}
    new = "plant.qbar_over_V"
    sampled = closed_loop.SampledLoop(values, specs={"plant": spec}).run(0.2, 0.02)
    base = closed_loop.SampledLoop(values).run(0.2, 0.02)
    assert set(sampled.columns) - set(base.columns) == {new}
    assert list(sampled.columns) == ["time"] + list(closed_loop.plant_columns(spec)) + [
        c for c in base.columns if not c.startswith(("time", "plant."))]
    pd.testing.assert_frame_equal(sampled[list(base.columns)], base)
    assert (sampled[new] == sampled["plant.qbar"] / sampled["plant.V"]).all()
    continuous = closed_loop.ContinuousLoop(values, specs={"plant": spec}).run(0.1, [0.0, 0.1])
    assert (continuous[new] == continuous["plant.qbar"] / continuous["plant.V"]).all()
    assert continuous["plant.t_x"].tolist() == [0.0, 0.1]

    # the co-simulation with the variant FMU records it too, equal to (a)'s
    from studies.parameter_sets import COMPONENTS   # (not the alternatives: hedging)

    ssp = write_system(tmp_path / "system", {**{n: project_fmus[n] for n in COMPONENTS},
                                             "plant": fmu}, values,
                       (0.0, 0.2, 0.02))
    cosim = simulate(ssp, stop=0.2, step=0.02)
    assert np.array_equal(cosim[new].to_numpy(float), sampled[new].to_numpy(float))


def test_the_bundle_finder_comes_before_finders_other_installs_add():
    """An editable install's finder (appended to sys.meta_path at start-up) must
    not hand an FMU another copy's module before the bundles are searched."""
    run = run_python(textwrap.dedent("""
        import sys
        from importlib.machinery import PathFinder

        class OtherInstall:          # what an editable install appends
            def find_spec(self, name, path=None, target=None):
                return None
        sys.meta_path.append(OtherInstall())
        from hypersonic import _bundles
        _bundles.install("hypersonic")
        _bundles.install("fmus")
        kinds = [type(f).__name__ if not isinstance(f, type) else f.__name__ for f in sys.meta_path]
        assert kinds.index("BundleFinder") == kinds.index("PathFinder") + 1, kinds
        assert kinds.index("BundleFinder") < kinds.index("OtherInstall"), kinds
        assert kinds.count("BundleFinder") == 1
        """))
    assert run.returncode == 0, run.stderr[-2000:]
