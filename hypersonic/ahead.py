"""Step kernels compiled ahead of time: extension modules that load in milliseconds.

    python -m hypersonic.ahead_build [--jobs 2]   # build what is missing (build_fmus.py does)

numba's just-in-time path (hypersonic.compiled) costs about 0.9 s in every
process that loads the kernels, even from its cache: 0.4 s to import numba and
0.5 s to set up its code generator. A co-simulated climb of 100 s saves less
than that, and a test or a stranger's host that runs a few seconds never wins.
numba's ahead-of-time compiler (numba.pycc) turns the same kernel source into
an ordinary CPython extension module that needs neither numba nor a compiler
to load: 3 ms for the five kernel modules, measured.

One extension per kernel module (KERNEL_MODULES), named for the module's stem
and `digest(module)`, in cache_folder()/ahead (the per-user folder of the JIT
cache). The digest covers what the compiled code is made of: the module's
source, the constants it reads from other modules (compiled into the code),
and the Python and numpy it is built for. A source or constant that changes
gives a new name, so a stale build is never loaded; the first process that
finds no build falls back on the JIT path (compiled.load).

This module finds and loads the builds (what an FMU needs: it is bundled in
each); hypersonic.ahead_build makes them (not bundled). A build's functions
do not check their arguments' types as numba's dispatchers do (a wrong type
is undefined behaviour, not a TypeError): they are called only by the
readable code's callers with the arguments it packs (compiled.pack).
"""
from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import platform
import sys
import sysconfig
from pathlib import Path

# The modules that define kernels (tests/test_ahead.py checks the list is complete).
KERNEL_MODULES = ("hypersonic.vehicle.spline_kernel", "hypersonic.vehicle.plant_kernel",
                  "hypersonic.laws.reference_kernel", "hypersonic.laws.controller_kernel",
                  "hypersonic.laws.guidance_kernel")
FORMAT = 1  # raise when the way a build is made or named changes


def cache_folder() -> Path:
    """Where compiled kernels are kept: $NUMBA_CACHE_DIR if set, else
    $XDG_CACHE_HOME (or ~/.cache) / hypersonic-kernels."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hypersonic-kernels"


def folder() -> Path:
    return cache_folder() / "ahead"


def baked_constants(module) -> list[tuple[str, object]]:
    """The module's globals that a compiled kernel may read as constants: numbers,
    and tuples of numbers (sorted by name)."""
    def constant(v):
        if isinstance(v, bool) or not isinstance(v, (int, float, tuple)):
            return False
        return not isinstance(v, tuple) or all(constant(e) for e in v)

    return sorted((k, v) for k, v in vars(module).items()
                  if not k.startswith("__") and constant(v))


def digest(module) -> str:
    """20 hex digits over what a build of the module is made of (module docstring)."""
    import numpy

    h = hashlib.sha256()
    h.update(Path(module.__file__).read_bytes())
    h.update(repr(baked_constants(module)).encode())
    h.update(repr((FORMAT, sys.implementation.cache_tag, platform.machine(),
                   numpy.__version__.rsplit(".", 1)[0])).encode())
    return h.hexdigest()[:20]


def extension_name(module) -> str:
    return f"{module.__name__.rpartition('.')[2]}_{digest(module)}"


def path(module) -> Path:
    """Where the module's build is (or would be)."""
    return folder() / (extension_name(module) + sysconfig.get_config_var("EXT_SUFFIX"))


_FOUND: dict[str, object] = {}  # module name -> its loaded extension, or None


def load(module):
    """The module's built extension (its functions: the kernels), or None if there is
    none for this source or it does not load."""
    name = module.__name__
    if name not in _FOUND:
        _FOUND[name] = None
        try:
            file = path(module)
            if file.is_file():
                loader = importlib.machinery.ExtensionFileLoader(file.stem.partition(".")[0],
                                                                 str(file))
                spec = importlib.util.spec_from_file_location(loader.name, file, loader=loader)
                extension = importlib.util.module_from_spec(spec)
                loader.exec_module(extension)
                _FOUND[name] = extension
        except Exception as e:  # noqa: BLE001 - a build that does not load: the JIT path
            print(f"hypersonic: the ahead-of-time build of {name} does not load "
                  f"({type(e).__name__}: {e}); using numba's JIT", file=sys.stderr)
    return _FOUND[name]
