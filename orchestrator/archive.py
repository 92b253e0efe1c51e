"""Safe unpacking of FMU and SSP archives (zip files).

An entry is refused when it would land outside the target folder: absolute
paths, drive letters, backslashes, '..' components, and symbolic links.
"""
from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import stat
import tempfile
import threading
import zipfile
from pathlib import Path, PurePosixPath

from .errors import SystemFileError, UnsafeArchiveError


def unsafe_reason(info: zipfile.ZipInfo) -> str | None:
    """Why this entry would unpack outside its folder (None if it is safe)."""
    name = info.filename
    if "\\" in name:
        return "contains a backslash"
    if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return "is an absolute path"
    if ".." in PurePosixPath(name).parts:
        return "climbs out with '..'"
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "is a symbolic link"
    return None


def check_archive(path: Path, component: str | None = None) -> list[str]:
    """Return the member names; raise UnsafeArchiveError for an unsafe entry."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except FileNotFoundError:
        raise SystemFileError(f"file not found: {path}", component) from None
    except zipfile.BadZipFile:
        raise SystemFileError(f"not a zip archive: {path}", component) from None
    for info in infos:
        reason = unsafe_reason(info)
        if reason:
            raise UnsafeArchiveError(
                f"archive {path.name}: entry {info.filename!r} {reason}: "
                "it would unpack outside its folder", component)
    return [info.filename for info in infos]


def safe_extract(path: Path, dest: Path, component: str | None = None) -> Path:
    """Unpack the archive at `path` into `dest` after checking every entry."""
    check_archive(path, component)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    root = dest.resolve()
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            target = (root / info.filename).resolve()
            if root != target and root not in target.parents:
                raise UnsafeArchiveError(
                    f"archive {Path(path).name}: entry {info.filename!r} "
                    "would unpack outside its folder", component)
            zf.extract(info, root)
    return dest


# --- unpacked FMUs, once per content and process ------------------------------------
_UNPACKED: dict[str, Path] = {}
_LOCK = threading.Lock()
_CACHE_ROOT: list[Path] = []


_DIGESTS: dict[tuple, str] = {}


def digest(path: Path) -> str:
    """sha256 of a file's bytes (hex), remembered per (path, size, mtime): a run
    asks it of each FMU twice (its interface, its unpacked folder)."""
    st = os.stat(path)
    key = (str(Path(path).resolve()), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def unpacked(path: Path, component: str | None = None) -> Path:
    """The folder holding the archive at `path`, unpacked (safe_extract) once per
    content per process: every run of a campaign or a benchmark in one process
    unpacks the same FMU bytes once (about 11 ms per FMU saved per run). The
    folders live in one temporary directory removed when the process exits."""
    key = digest(path)
    with _LOCK:  # threads of one worker process may load the same FMU at once
        folder = _UNPACKED.get(key)
        if folder is not None and folder.is_dir():
            return folder
        if not _CACHE_ROOT:
            root = Path(tempfile.mkdtemp(prefix="orchestrator-unpacked-"))
            atexit.register(shutil.rmtree, root, True)
            _CACHE_ROOT.append(root)
        folder = safe_extract(path, _CACHE_ROOT[0] / key, component)
        _UNPACKED[key] = folder
        return folder
