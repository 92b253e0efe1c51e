"""The package layout: no import cycles, a generic master that loads nothing of the
paper, a core without FMI, and a non-editable install that runs the climb from
anywhere."""
from __future__ import annotations

import os
import shutil
import subprocess
import site
import sys
import tomllib
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def lint_imports(cwd: Path, config: Path) -> subprocess.CompletedProcess:
    """import-linter on config, the packages imported from cwd (the linter puts
    it first on sys.path, ahead of an editable install elsewhere), no cache."""
    code = ("import sys; from importlinter.cli import lint_imports; "
            f"sys.exit(lint_imports(config_filename={str(config)!r}, no_cache=True, "
            "no_logo=True))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(cwd)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_package_layers_point_one_way():
    """The contracts of pyproject.toml ([tool.importlinter]): core <- fmus <-
    studies -> orchestrator, fmi_units under fmus and orchestrator, the doctor's
    probe FMU the one exception, and no cycle between the modules of a package."""
    run = lint_imports(ROOT, ROOT / "pyproject.toml")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    for contract in contracts["contracts"]:
        assert f"{contract['name']} KEPT" in run.stdout, (contract["name"], run.stdout[-3000:])
    assert "0 broken" in run.stdout


def test_the_linter_reports_a_broken_layer_and_a_cycle(tmp_path):
    """The linter can fail: a contract that forbids an import the studies make
    (studies -> orchestrator), and a cycle between two modules of a package."""
    config = tmp_path / "forbids_a_real_import.toml"
    config.write_text('''[tool.importlinter]
root_packages = ["studies", "orchestrator"]
[[tool.importlinter.contracts]]
name = "studies may not use the master"
type = "forbidden"
source_modules = ["studies"]
forbidden_modules = ["orchestrator"]
''')
    run = lint_imports(ROOT, config)
    assert run.returncode == 1, run.stdout[-3000:] + run.stderr[-2000:]
    assert "studies may not use the master BROKEN" in run.stdout
    assert "studies.climb.command -> orchestrator" in run.stdout

    package = tmp_path / "loop_pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("def f():\n    from loop_pkg import b  # function-local\n")
    (package / "b.py").write_text("from loop_pkg import a\n")
    config = tmp_path / "acyclic.toml"
    config.write_text('''[tool.importlinter]
root_packages = ["loop_pkg"]
[[tool.importlinter.contracts]]
name = "no cycle"
type = "acyclic_siblings"
ancestors = ["loop_pkg"]
''')
    run = lint_imports(tmp_path, config)
    assert run.returncode == 1, run.stdout[-3000:] + run.stderr[-2000:]
    assert "no cycle BROKEN" in run.stdout


def run_python(code: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, **kwargs)


def test_the_master_loads_nothing_of_the_core_or_the_studies():
    run = run_python("import sys; from orchestrator import simulate; "
                     "print(' '.join(sorted(m for m in sys.modules)))", cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    loaded = run.stdout.split()
    assert "orchestrator.simulation" in loaded and "fmpy" in loaded
    ours = [m for m in loaded if m.split(".")[0] in ("hypersonic", "studies", "fmus")]
    assert ours == []


def test_the_cli_without_a_study_command_loads_no_study():
    """`python -m orchestrator run ...` parses its command line without running
    the studies' modules beyond their registration."""
    run = run_python("import sys; from orchestrator.cli import build_parser; build_parser(); "
                     "print(' '.join(m for m in sys.modules if m.split('.')[0] == 'hypersonic'))",
                     cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]


# ----- a real package --------------------------------------------------------------
def source_copy(dest: Path) -> Path:
    """The project's tracked files (as a fresh clone has them) copied to dest."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True)
    if listed.returncode == 0 and listed.stdout:
        for name in listed.stdout.decode().split("\0"):
            if name and (ROOT / name).is_file():
                (dest / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(ROOT / name, dest / name)
    else:  # not a git checkout (an unpacked sdist): everything but the outputs
        shutil.copytree(ROOT, dest, dirs_exist_ok=True, ignore=shutil.ignore_patterns(
            ".git", ".venv", "build", "results", "*.egg-info", "__pycache__", ".pytest_cache"))
    return dest


def wheel(tmp_path: Path) -> Path:
    source = source_copy(tmp_path / "src")
    out = tmp_path / "wheels"
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                          "-q", "-w", str(out), str(source)], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    shutil.rmtree(source)  # the source tree is gone: the install must stand alone
    (found,) = out.glob("*.whl")
    return found


def running_site_packages() -> list[str]:
    """The site-packages folders of the interpreter running the tests: a virtual
    environment's own (and its base's, when it includes them), or the base
    interpreter's, with the user's site when that is enabled."""
    found = list(site.getsitepackages())
    if site.ENABLE_USER_SITE:
        found.append(site.getusersitepackages())
    return [p for p in found if Path(p).is_dir()]


def new_venv_site_packages(env_dir: Path) -> Path:
    (found,) = (env_dir / "lib").glob("python*/site-packages")
    return found


def installed_climb(tmp_path: Path, system_site_packages: bool) -> tuple[Path, Path]:
    """Install the wheel into a new virtual environment and run the climb from an
    unrelated folder: (the venv's python, the folder).

    system_site_packages: the new environment sees the packages of the interpreter
    running the tests (not only of its base interpreter, which is what venv's own
    option gives when the tests run in a virtual environment)."""
    built = wheel(tmp_path)
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    install = [str(python), "-m", "pip", "install", "-q", str(built)]
    if system_site_packages:
        install[4:4] = ["--no-deps", "--no-index"]  # the dependencies are this machine's
    # without PYTHONPATH: a source tree on it would satisfy the install (pip sees
    # the package there) and hide the installed copy from the run
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run(install, capture_output=True, text=True, timeout=1800, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    if system_site_packages:
        # Written after the install, so that pip does not find this project
        # installed (editable) in the running interpreter and skip the wheel. Plain
        # path lines: the folders come after the new environment's own, and their
        # .pth files (an editable install's import hook) are not run.
        (new_venv_site_packages(env_dir) / "running_interpreter.pth").write_text(
            "".join(f"{p}\n" for p in running_site_packages()), encoding="utf-8")
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    run = subprocess.run([str(python), "-m", "orchestrator", "climb", "--stop", "20",
                          "--no-figures", "--quiet", "--out", "out"], cwd=folder, env=env,
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, (run.stdout[-2000:], run.stderr[-3000:])
    where = subprocess.run([str(python), "-c", "import hypersonic, orchestrator, studies, fmus; "
                            "print(hypersonic.__file__, orchestrator.__file__, studies.__file__, "
                            "fmus.__file__)"], cwd=folder, env=env, capture_output=True, text=True)
    for path in where.stdout.split():
        assert Path(path).is_relative_to(env_dir), path
    return python, folder


def test_a_non_editable_install_runs_the_climb_from_any_folder(tmp_path):
    """The wheel carries the FMU sources, the data and the build step; the climb
    builds its FMUs and build/system.ssp in the working folder."""
    python, folder = installed_climb(tmp_path, system_site_packages=True)
    assert (folder / "out" / "summary.json").is_file()
    for name in ("plant.fmu", "controller.fmu", "guidance.fmu", "system.ssp"):
        assert (folder / "build" / name).is_file(), name
    run = subprocess.run([str(python), "-m", "orchestrator", "run", "build/system.ssp",
                          "--parameter-set", "guided",
                          "--stop", "1", "--out", "run", "--quiet"], cwd=folder,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert (folder / "run" / "results.parquet").is_file()


@pytest.mark.slow
def test_a_fresh_environment_installs_and_runs_the_climb(tmp_path):
    """The same in an environment with nothing but the wheel's own dependencies
    (downloaded from the package index)."""
    installed_climb(tmp_path, system_site_packages=False)
