"""Safe unpacking of FMU and SSP archives (zip files).

An entry is refused when it would land outside the target folder: absolute
paths, drive letters, backslashes, '..' components, and symbolic links.

What an archive may unpack is capped (the caps below), checked twice: against
the sizes the zip declares, before anything is read, and against the bytes
actually decompressed, which are counted while they are copied (declared sizes
can lie). A member that fails its CRC, a cap exceeded and a path that is not a
regular file (a device such as /dev/zero, a FIFO, a socket: reading one could
block forever) are each one line naming the member.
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
import zlib
from pathlib import Path, PurePosixPath

from .errors import SystemFileError, UnsafeArchiveError

# Caps (chosen): far above what the FMUs and systems we know hold, including FMUs
# with large tables or networks among their resources and the model descriptions
# of large Modelica models, and far below what fills the memory or the disk of a
# workstation (docs/architecture.md, "Caps").
MAX_MEMBER_BYTES = 1 << 30      # one member of an FMU or an SSP (an FMU inside an SSP)
MAX_UNPACKED_BYTES = 2 << 30    # all members of one FMU, uncompressed
MAX_XML_BYTES = 64 << 20        # an XML file read into memory: SSD, SSV, modelDescription.xml
MAX_MEMBERS = 100_000           # entries of one archive
COPY_BLOCK = 1 << 20
# What a damaged or truncated zip raises while a member is read.
READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError,
               ValueError, RuntimeError)


def size_text(n: int) -> str:
    """A byte count as messages print it: exact, and in MiB or GiB beside."""
    if n >= 1 << 30:
        return f"{n} bytes ({n / (1 << 30):.3g} GiB)"
    if n >= 1 << 20:
        return f"{n} bytes ({n / (1 << 20):.3g} MiB)"
    return f"{n} bytes"


def check_regular(path: Path, what: str, component: str | None = None,
                  folder_ok: bool = False) -> None:
    """Refuse a path that is not a regular file (or, if folder_ok, a folder):
    a device, a FIFO or a socket, whose reading may never end."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise SystemFileError(f"{what} not found: {path}", component) from None
    except OSError as e:
        raise SystemFileError(f"cannot read {what} {path}: {e.strerror or e}", component) \
            from None
    if stat.S_ISREG(mode) or (folder_ok and stat.S_ISDIR(mode)):
        return
    raise SystemFileError(f"{what} {path} is {kind_of(mode)}, not a regular file"
                          f"{' or folder' if folder_ok else ''}", component)


def kind_of(mode: int) -> str:
    """What a file that is not a regular one is, from its st_mode."""
    return ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def too_large(archive: str, name: str, size: int, limit: int, declared: bool,
              component: str | None) -> SystemFileError:
    if not declared:
        return SystemFileError(f"{archive}: member {name} unpacks to more than the "
                               f"{size_text(limit)} allowed (a cap of the orchestrator)",
                               component)
    return SystemFileError(f"{archive}: member {name} declares {size_text(size)}, more than the "
                           f"{size_text(limit)} allowed (a cap of the orchestrator)", component)


def member_info(zf: zipfile.ZipFile, archive: str, name: str, limit: int,
                component: str | None = None) -> zipfile.ZipInfo:
    """The member's ZipInfo (KeyError if absent), refused if it declares more than limit."""
    info = zf.getinfo(name)
    if info.file_size > limit:
        raise too_large(archive, name, info.file_size, limit, True, component)
    return info


def read_capped(zf: zipfile.ZipFile, archive: str, name: str, limit: int,
                component: str | None = None) -> bytes:
    """A member's bytes, at most limit of them (declared and counted); KeyError if
    it is absent, SystemFileError if it is too large or damaged (CRC, truncated)."""
    info = member_info(zf, archive, name, limit, component)
    try:
        with zf.open(info) as f:
            data = f.read(limit + 1)
    except READ_ERRORS as e:
        raise damaged(archive, name, e, component) from None
    if len(data) > limit:
        raise too_large(archive, name, limit, limit, False, component)
    return data


def copy_capped(zf: zipfile.ZipFile, archive: str, info: zipfile.ZipInfo, target: Path,
                limit: int, component: str | None = None, over=None) -> int:
    """Copy a member into target by blocks, counting its bytes; returns how many.
    Past limit: the error over() builds (default: this member is too large)."""
    over = over or (lambda: too_large(archive, info.filename, limit, limit, False, component))
    copied = 0
    try:
        with zf.open(info) as src, open(target, "wb") as dst:
            while True:
                block = src.read(COPY_BLOCK)
                if not block:
                    break
                copied += len(block)
                if copied > limit:
                    raise over()
                dst.write(block)
    except SystemFileError:
        target.unlink(missing_ok=True)
        raise
    except READ_ERRORS as e:
        target.unlink(missing_ok=True)
        if isinstance(e, OSError) and e.filename == str(target):
            raise SystemFileError(f"cannot write {target}: {e.strerror or e}", component) \
                from None
        raise damaged(archive, info.filename, e, component) from None
    return copied


def damaged(archive: str, name: str, error: Exception, component: str | None = None):
    text = " ".join(str(error).split()) or type(error).__name__
    return SystemFileError(f"{archive}: member {name} is damaged ({text})", component)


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
    check_regular(path, "file", component)
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except FileNotFoundError:
        raise SystemFileError(f"file not found: {path}", component) from None
    except (zipfile.BadZipFile, EOFError, ValueError, NotImplementedError, OSError):
        raise SystemFileError(f"not a zip archive: {path}", component) from None
    if len(infos) > MAX_MEMBERS:
        raise SystemFileError(f"archive {path.name} has {len(infos)} entries, more than the "
                              f"{MAX_MEMBERS} allowed (a cap of the orchestrator)", component)
    for info in infos:
        reason = unsafe_reason(info)
        if reason:
            raise UnsafeArchiveError(
                f"archive {path.name}: entry {info.filename!r} {reason}: "
                "it would unpack outside its folder", component)
    return [info.filename for info in infos]


def safe_extract(path: Path, dest: Path, component: str | None = None,
                 limit: int | None = None) -> Path:
    """Unpack the archive at `path` into `dest` after checking every entry, at most
    MAX_MEMBER_BYTES per member and `limit` (MAX_UNPACKED_BYTES) in all; a
    refused archive leaves nothing of it in dest."""
    limit = MAX_UNPACKED_BYTES if limit is None else limit
    check_archive(path, component)
    name = Path(path).name
    dest = Path(dest)
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
        per_member = min(MAX_MEMBER_BYTES, limit)
        for info in infos:
            if info.file_size > per_member:
                raise too_large(name, info.filename, info.file_size, per_member, True, component)
        declared = sum(info.file_size for info in infos)
        if declared > limit:
            raise SystemFileError(f"{name}: its members declare {size_text(declared)} in all, "
                                  f"more than the {size_text(limit)} allowed (a cap of the "
                                  "orchestrator)", component)
        dest.mkdir(parents=True, exist_ok=True)
        root = dest.resolve()
        total = 0
        try:
            for info in infos:
                target = (root / info.filename).resolve()
                if root != target and root not in target.parents:
                    raise UnsafeArchiveError(
                        f"archive {name}: entry {info.filename!r} "
                        "would unpack outside its folder", component)
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                left = limit - total
                over = None if per_member <= left else (lambda: SystemFileError(
                    f"{name}: its members unpack to more than the {size_text(limit)} "
                    "allowed in all (a cap of the orchestrator)", component))
                total += copy_capped(zf, name, info, target, min(per_member, left),
                                     component, over)
        except BaseException:
            shutil.rmtree(root, ignore_errors=True)
            raise
    return dest


# --- unpacked FMUs, once per content and process ------------------------------------
_UNPACKED: dict[str, Path] = {}
_LOCK = threading.Lock()
_CACHE_ROOT: list[Path] = []


_DIGESTS: dict[tuple, str] = {}


def digest(path: Path) -> str:
    """sha256 of a file's bytes (hex), remembered per (path, size, mtime): a run
    asks it of each FMU twice (its interface, its unpacked folder)."""
    check_regular(Path(path), "file")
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
