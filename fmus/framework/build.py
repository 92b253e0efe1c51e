"""Build a PortSlave script into an FMU and fix its modelDescription.xml.

    from fmus.framework.build import build_fmu, validate
    fmu = build_fmu(Path("fmus/plant/plant.py"), Path("build"))
    assert validate(fmu) == []

The FMU file is named after the model class (pythonfmu's modelIdentifier),
e.g. build/Plant.fmu, unless dest is a path ending in ".fmu".
The FMU's resources/ folder, which pythonfmu puts first on sys.path when it
instantiates the FMU, holds the modules of the BUNDLED packages (the physics
core `hypersonic` and this framework's package `fmus`) that the script
imports (bundled_modules: the closure of its imports, function-local ones
included, found by reading the sources; and the packages on the way), with
the packages' data files: not the monolithic references, the hosts, this
builder or the studies. A bundled copy shadows an installed one unless the
package is already in sys.modules (then the already-imported copy serves
every FMU of that process); a marker file (BUNDLED) in each copy lets FMUs
that share a process import each other's modules (hypersonic._bundles).
Further project files or folders land in resources/ as they are.
"""
from __future__ import annotations

import ast
import importlib.util
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from fmpy.validation import validate_fmu
from pythonfmu.builder import FmuBuilder, get_model_class

from hypersonic._bundles import MARKER

from .model_description import rewrite

BUNDLED = ("hypersonic", "fmus")  # the packages an FMU carries the needed modules of


def package_dirs(names=BUNDLED) -> dict[str, Path]:
    """{package: its folder}, as this interpreter imports them."""
    found = {}
    for name in names:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise ModuleNotFoundError(f"package {name!r} is not importable", name=name)
        found[name] = Path(list(spec.submodule_search_locations)[0]).resolve()
    return found


def build_fmu(script: Path, dest: Path, project_files: list[Path] = (),
              header: dict[str, str] | None = None) -> Path:
    """header: the modelDescription's version, copyright, license and author
    (fmus.build.project_header); the DefaultExperiment is the model class's
    `default_experiment` (None: none)."""
    script, dest = Path(script).resolve(), Path(dest)
    model_class = load_model_class(script)
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory() as staging:
        files = stage_packages(script, Path(staging))
        files += [Path(p).resolve() for p in project_files]
        try:
            fmu = FmuBuilder.build_FMU(
                script,
                dest=dest,
                project_files=files,
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
        finally:
            sys.path[:] = saved_path
            sys.modules.pop(script.stem, None)  # let the FMU import its own copy
    rewrite_model_description(Path(fmu), model_class.PORTS, getattr(model_class, "description", None),
                              header, getattr(model_class, "default_experiment", None))
    return Path(fmu)


def bundled_modules(script: Path, packages: dict[str, Path] | None = None) -> set[str]:
    """Dotted names of the packages' modules `script` imports, transitively:
    every import statement, module-level or in a function, of the script and of
    each such module; `from pkg import name` counts name when it is a module;
    the packages of each (their __init__) too."""
    packages = package_dirs() if packages is None else packages
    found: set[str] = set()
    pending = [(Path(script), script.stem, False)]
    while pending:
        path, module, is_package = pending.pop()
        for name in _imports(path, module, is_package):
            if name.split(".")[0] not in packages:
                continue
            parts = name.split(".")
            for i in range(1, len(parts) + 1):
                sub = ".".join(parts[:i])
                file = _module_file(sub, packages)
                if file is not None and sub not in found:
                    found.add(sub)
                    pending.append((file, sub, file.name == "__init__.py"))
    return found


def _imports(path: Path, module: str, is_package: bool):
    """The absolute names each import statement of a source file may load."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[:None if is_package else -1]
                base = base[:len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            yield name
            yield from (f"{name}.{alias.name}" for alias in node.names)


def _module_file(name: str, packages: dict[str, Path]) -> Path | None:
    top, _, rest = name.partition(".")
    base = packages[top].joinpath(*rest.split(".")) if rest else packages[top]
    for file in (base / "__init__.py", base.with_suffix(".py")):
        if file.is_file():
            return file
    return None


def stage_packages(script: Path, staging: Path,
                   packages: dict[str, Path] | None = None) -> list[Path]:
    """Copies under `staging` of the packages `script` imports, each with only
    the modules it imports (bundled_modules) and the package's data files;
    returns their folders."""
    packages = package_dirs() if packages is None else packages
    modules = bundled_modules(script, packages)
    roots = []
    for package, package_dir in packages.items():
        if package not in modules:
            continue
        root = staging / package
        for name in modules:
            if name == package or name.startswith(package + "."):
                source = _module_file(name, packages)
                target = root / source.relative_to(package_dir)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target)
        for source in package_dir.rglob("*"):
            relative = source.relative_to(package_dir)
            if (source.is_file() and source.suffix not in (".py", ".pyc")
                    and "__pycache__" not in relative.parts and source.name != MARKER):
                target = root / relative
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target)
        # marks a bundle: other FMUs of a process may import their modules from it
        (root / MARKER).write_text(f"modules of {package} that {script.name} imports\n",
                                   encoding="utf-8")
        roots.append(root)
    return roots


def load_model_class(script: Path):
    saved_path = list(sys.path)
    sys.path.insert(0, str(script.parent))
    sys.modules.pop(script.stem, None)
    try:
        return get_model_class(script)
    finally:
        sys.path[:] = saved_path


def rewrite_model_description(fmu: Path, ports, description: str | None,
                              header: dict[str, str] | None = None,
                              default_experiment=None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        new = Path(tmp) / fmu.name
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(new, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                data = src.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = rewrite(data, ports, description, header, default_experiment)
                dst.writestr(item.filename, data)
        shutil.move(new, fmu)


def validate(fmu: Path) -> list[str]:
    """Problems fmpy finds in the FMU's modelDescription.xml ([] when valid)."""
    return validate_fmu(str(fmu))
