"""Output folders: claimed (checked writable and locked) before a run, written atomically.

    with claim(out, "run build/system.ssp ..."):   # OutputError when it cannot be used
        ...simulate...
        with atomic(out / "results.csv") as tmp:   # tmp: a temporary name in out/
            write(tmp)                             # renamed onto results.csv on success

claim(out) creates the folder, then takes an exclusive lock (fcntl.flock) on
out/.lock and writes the holder into it (pid, host, command, start time): a
second run into the same folder is refused at once with one line naming the
holder. The lock is released when the run ends, or when its process dies
(the kernel drops a dead process's flock: no stale lock to remove by hand).
A folder that is a file, or that cannot be written, is refused the same way,
before anything runs. Claims are re-entrant within one process (the climb
claims its folder, and its two runs claim it again).

atomic(path) yields a temporary name beside `path` (same folder, so the
rename is atomic) and os.replace()s it onto `path` when the block ends
without an exception; otherwise the temporary file is removed and `path`
keeps what it held.
"""
from __future__ import annotations

import contextlib
import errno
import json
import os
import socket
import sys
import time
from pathlib import Path

from .errors import OrchestratorError

LOCK_NAME = ".lock"
_held: dict[str, list] = {}   # resolved folder -> [open lock file, count]: this process's claims


class OutputError(OrchestratorError):
    """The output folder cannot be used: not a folder, not writable, or in use."""

    def __str__(self) -> str:
        return self.message


def command_line() -> str:
    """This process's command, as typed (`python -m orchestrator ...`)."""
    first = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python"
    if first == "__main__.py":
        first = f"python -m {Path(sys.argv[0]).parent.name}"
    return " ".join([first, *sys.argv[1:]])


def _key(folder: Path) -> str:
    return str(folder.resolve())


def holder(folder: Path) -> str:
    """Who holds folder's lock, as the lock file says (one line)."""
    try:
        info = json.loads((Path(folder) / LOCK_NAME).read_text())
        return (f"pid {info.get('pid')} on {info.get('host')} since {info.get('since')} "
                f"({info.get('command')})")
    except (OSError, ValueError, AttributeError):
        return "another process (its lock file names no holder)"


def prepare(folder: Path) -> Path:
    """Create folder if needed; refuse a path that is not a writable folder."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"output folder {folder} is not a folder (it is a file)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"output folder {folder}: a part of the path is a file") from None
    except OSError as e:
        raise OutputError(f"cannot create output folder {folder}: {e.strerror or e}") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {folder} is not writable")
    probe = folder / f".write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise OutputError(f"output folder {folder} is not writable: {e.strerror or e}") from None
    return folder


@contextlib.contextmanager
def claim(folder, command: str | None = None):
    """Hold folder (created, checked writable, locked) for the block; see module doc."""
    # fcntl here, not at the top: POSIX only, and the master imports this module
    import fcntl

    folder = prepare(Path(folder))
    key = _key(folder)
    if key in _held:
        _held[key][1] += 1
        try:
            yield folder
        finally:
            _held[key][1] -= 1
        return
    path = folder / LOCK_NAME
    try:
        lock = open(path, "a+")
    except OSError as e:
        raise OutputError(f"cannot lock output folder {folder}: {e.strerror or e}") from None
    try:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise OutputError(f"output folder {folder} is in use by {holder(folder)}; "
                          "wait for it or use another --out") from None
    except OSError as e:
        lock.close()
        raise OutputError(f"cannot lock output folder {folder}: {e.strerror or e}") from None
    try:
        lock.seek(0)
        lock.truncate()
        lock.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                               "command": command or command_line(),
                               "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n")
        lock.flush()
    except OSError:
        pass  # the lock holds without its description
    _held[key] = [lock, 1]
    try:
        yield folder
    finally:
        _held.pop(key, None)
        try:
            lock.seek(0)
            lock.truncate()
        except OSError:
            pass
        lock.close()  # releases the flock


BUILD_LOCK_NAME = ".build.lock"


@contextlib.contextmanager
def build_lock(folder):
    """Wait for, then hold, the lock of an FMU build folder (build_fmus.py and the
    climb's rebuild of missing or stale FMUs): two builds into one folder run one
    after the other, and the second finds the FMUs the first built."""
    import fcntl  # POSIX only, as in claim

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / BUILD_LOCK_NAME
    try:
        lock = open(path, "a+")
    except PermissionError:  # a read-only checkout (EACCES, EPERM; EROFS below)
        lock = None
    except OSError as e:
        if e.errno != errno.EROFS:
            raise
        lock = None
    if lock is None:
        # we cannot build into this folder, only read it: wait for a build by
        # someone who can (their lock file, opened for reading, locks as well)
        try:
            lock = open(path, "r")
        except OSError:
            yield folder  # no lock file, and none can be made: no build to wait for
            return
    with lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        try:
            yield folder
        finally:
            fcntl.flock(lock.fileno(), fcntl.LOCK_UN)


def held(folder) -> bool:
    """This process holds folder's claim."""
    return _key(Path(folder)) in _held


def temporary_name(path: Path) -> Path:
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextlib.contextmanager
def atomic(path):
    """A temporary name beside path, renamed onto path if the block succeeds."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text(path, text: str) -> Path:
    """path's new content, written atomically."""
    with atomic(path) as tmp:
        Path(tmp).write_text(text)
    return Path(path)
