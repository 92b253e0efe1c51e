"""What a run needs to be reproduced: software versions and file digests."""
from __future__ import annotations

import functools
import hashlib
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGES = ("hypersonic-guidance", "fmpy", "pythonfmu", "numpy", "pandas", "scipy", "ecospy",
            "pyarrow")


def versions() -> dict[str, str | None]:
    """Python, platform, package versions and the git commit (looked up once per
    process: a run costs the metadata scan and a git subprocess, about 13 ms, only once)."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str | None], ...]:
    result = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in PACKAGES:
        try:
            result[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            result[name] = None
    result["git_commit"] = git_commit()
    return tuple(result.items())


def git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def sha256(path: Path) -> str | None:
    path = Path(path)
    if not path.is_file():
        return None
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
