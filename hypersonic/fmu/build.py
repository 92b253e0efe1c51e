"""Build a PortSlave script into an FMU and fix its modelDescription.xml.

    from hypersonic.fmu.build import build_fmu, validate, PACKAGE_DIR
    fmu = build_fmu(Path("fmus/plant/plant.py"), Path("build"), [PACKAGE_DIR])
    assert validate(fmu) == []

The FMU file is named after the model class (pythonfmu's modelIdentifier),
e.g. build/Plant.fmu, unless dest is a path ending in ".fmu".
Project files/dirs land in the FMU's resources/ folder, which pythonfmu puts
first on sys.path when it instantiates the FMU: a bundled `hypersonic` package
shadows an installed copy unless `hypersonic` is already in sys.modules (then
the already-imported copy is used by every FMU in that process).
"""
from __future__ import annotations

import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from pythonfmu.builder import FmuBuilder, get_model_class

from .model_description import rewrite

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # the `hypersonic` package


def build_fmu(script: Path, dest: Path, project_files: list[Path]) -> Path:
    script, dest = Path(script).resolve(), Path(dest)
    model_class = load_model_class(script)
    saved_path = list(sys.path)
    try:
        fmu = FmuBuilder.build_FMU(
            script,
            dest=dest,
            project_files=[Path(p).resolve() for p in project_files],
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
    finally:
        sys.path[:] = saved_path
        sys.modules.pop(script.stem, None)  # let the FMU import its own copy
    rewrite_model_description(Path(fmu), model_class.PORTS, getattr(model_class, "description", None))
    return Path(fmu)


def load_model_class(script: Path):
    saved_path = list(sys.path)
    sys.path.insert(0, str(script.parent))
    sys.modules.pop(script.stem, None)
    try:
        return get_model_class(script)
    finally:
        sys.path[:] = saved_path


def rewrite_model_description(fmu: Path, ports, description: str | None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        new = Path(tmp) / fmu.name
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(new, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                data = src.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = rewrite(data, ports, description)
                dst.writestr(item.filename, data)
        shutil.move(new, fmu)


def validate(fmu: Path) -> list[str]:
    """Problems fmpy finds in the FMU's modelDescription.xml ([] when valid)."""
    from fmpy.validation import validate_fmu

    return validate_fmu(str(fmu))
