"""Build the project's FMUs: each folder fmus/NAME/ holds one pythonfmu script
NAME.py, and its FMU is OUT/NAME.fmu (fmus.framework.build bundles the modules
of `hypersonic` and `fmus` that the script imports).

    from fmus.build import build_one, sources
    fmu, problems = build_one("plant", sources()["plant"], Path("build"))

The system file and the command line are the studies' (studies.build), which
know the scenarios the SSP's parameter sets come from.
"""
from __future__ import annotations

import os
import tempfile
import tomllib
from importlib import metadata
from pathlib import Path

from hypersonic import __file__ as _core_init

FMU_SOURCES = Path(__file__).resolve().parent
CORE = Path(_core_init).resolve().parent
DISTRIBUTION = "hypersonic-guidance"   # the project's name, in pyproject.toml
CHECKOUT = FMU_SOURCES.parent          # a source checkout's root (pyproject.toml, LICENSE)


def project_header() -> dict[str, str]:
    """The FMUs' version, copyright, license and author, read at build time
    (nothing of it goes into an FMU but its modelDescription.xml).

    Built from a source checkout (its pyproject.toml names the project): its
    pyproject.toml and LICENSE, which is what the sources are, whatever
    distribution is installed (an editable install of another checkout has
    another's metadata). Otherwise the installed distribution's metadata and
    license file. The copyright is the LICENSE's "Copyright" line."""
    pyproject = CHECKOUT / "pyproject.toml"
    project = {}
    if pyproject.is_file():
        with open(pyproject, "rb") as f:
            project = tomllib.load(f).get("project", {})
    if project.get("name") == DISTRIBUTION:
        license_text = (CHECKOUT / "LICENSE").read_text(encoding="utf-8")
        return header(project["version"], project["license"], project["authors"][0]["name"],
                      license_text)
    try:
        dist = metadata.distribution(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        raise LookupError(f"no version: {CHECKOUT} is not a {DISTRIBUTION} checkout and "
                          f"{DISTRIBUTION} is not installed") from None
    md = dist.metadata
    license_text = dist.read_text("licenses/LICENSE") or dist.read_text("LICENSE") or ""
    return header(md["Version"], md["License-Expression"] or md["License"], md["Author"],
                  license_text)


def header(version: str, license_: str, author: str, license_text: str) -> dict[str, str]:
    copyright_ = next((line.strip() for line in license_text.splitlines()
                       if line.strip().startswith("Copyright")), None)
    if not (version and license_ and author and copyright_):
        raise LookupError(f"incomplete project metadata: version {version!r}, license "
                          f"{license_!r}, author {author!r}, copyright line {copyright_!r}")
    return {"version": version, "copyright": copyright_, "license": license_, "author": author}


def sources(only=None) -> dict[str, Path]:
    """The FMU scripts, by component name (the folder's name); ValueError names
    the unknown ones."""
    found = {d.name: d / f"{d.name}.py" for d in sorted(FMU_SOURCES.iterdir())
             if (d / f"{d.name}.py").is_file()}
    if only:
        unknown = set(only) - set(found)
        if unknown:
            raise ValueError(f"no FMU source for {sorted(unknown)}; known: {sorted(found)}")
        found = {k: v for k, v in found.items() if k in only}
    return found


def newest_source(name: str) -> float:
    """The latest modification time of what NAME.fmu is built from: its script,
    the framework, the core (modules and data), the project's metadata."""
    files = [FMU_SOURCES / name / f"{name}.py"]
    files += [p for p in (CHECKOUT / "pyproject.toml", CHECKOUT / "LICENSE") if p.is_file()]
    for folder in (FMU_SOURCES, CORE):
        files += [p for p in folder.rglob("*") if p.suffix in (".py", ".json")
                  and "__pycache__" not in p.parts]
    return max(p.stat().st_mtime for p in files)


def is_stale(fmu: Path, name: str) -> bool:
    """True when FMU is missing or older than its sources."""
    fmu = Path(fmu)
    return not fmu.is_file() or fmu.stat().st_mtime < newest_source(name)


def build_one(name: str, script: Path, out: Path,
              fmi_version: str = "2.0") -> tuple[Path | None, list[str]]:
    """Build out/NAME.fmu (pythonfmu, FMI 2.0; with fmi_version "3.0" its
    FMI 3.0 variant, pythonfmu3, fmus.framework.build3): built in a temporary
    folder inside out/, then renamed into place, so that a run reading
    out/NAME.fmu never sees half an FMU. Returns (the FMU or None, the
    problems found building or validating it)."""
    # the builders here, not at the top: `python -m orchestrator` loads this
    # module (the studies' build step), and the builders load pythonfmu or pythonfmu3
    from fmus.framework.build import validate

    if fmi_version == "2.0":
        from fmus.framework.build import build_fmu
    elif fmi_version == "3.0":
        from fmus.framework.build3 import build_fmu3 as build_fmu
    else:
        raise ValueError(f"FMI version {fmi_version!r} is neither 2.0 nor 3.0")
    label = "build" if fmi_version == "2.0" else "FMI 3.0 build"
    Path(out).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".build-{name}-", dir=out) as tmp:
        try:
            fmu = build_fmu(script, Path(tmp) / f"{name}.fmu", header=project_header())
        except Exception as e:  # report and go on with the others
            return None, [f"{name}: {label} failed: {type(e).__name__}: {e}"]
        problems = [f"{name}: {p}" for p in validate(fmu)]
        os.replace(fmu, Path(out) / f"{name}.fmu")
    return Path(out) / f"{name}.fmu", problems
