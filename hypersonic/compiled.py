"""Compiled step kernels: numba when it works, the same Python source when not.

    from hypersonic.compiled import kernel

    @kernel("UniTuple(float64, 11)(float64[::1], UniTuple(float64, 11), float64)")
    def step(c, x, h): ...

A kernel is written once, in the subset of Python that numba compiles (floats,
ints, tuples, 1-D float arrays, the math module). `kernel` compiles it for the
given signature at import (eagerly, so that a failure shows at once and the
first step costs no compile) and returns numba's dispatcher, whose `py_func`
is the readable Python of the same source: tests/test_kernels.py holds the two
to each other bit for bit (same operations, same libm).

When numba is missing, cannot compile, or HYPERSONIC_COMPILED=0 is set, the
Python function itself is returned, after one warning line on stderr (none
when the switch asks for it): results are the same, only slower.
`COMPILED` says which path this process took.

Caching. numba keys its on-disk cache on the source file's folder, so an FMU
unpacked into a fresh temporary folder would compile again (about 3 s) at
every instantiation. ContentCacheLocator keys the cache of our kernels on the
source file's content instead, in one lasting per-user folder
(cache_folder()): the first process on a machine compiles and later ones,
whichever folder their copy of the package sits in, load in well under a
second.
"""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

SWITCH = "HYPERSONIC_COMPILED"  # "0": run the Python kernels (no numba import)
PACKAGE = __name__.partition(".")[0]  # kernels of this package use our locator

COMPILED = False  # True once a kernel compiled (or loaded from the cache)
_warned = False


def cache_folder() -> Path:
    """Where compiled kernels are kept: $NUMBA_CACHE_DIR if set, else
    $XDG_CACHE_HOME (or ~/.cache) / hypersonic-kernels."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hypersonic-kernels"


def _warn(reason: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        print(f"hypersonic: compiled kernels unavailable ({reason}); running the "
              "pure-Python kernels (same results, slower)", file=sys.stderr)


def _numba():
    """The numba module with our cache locator installed, or None (warned)."""
    if os.environ.get(SWITCH, "1") == "0":
        return None
    try:
        import numba
        from numba.core import caching
    except Exception as e:  # noqa: BLE001 - any failure to import means: no numba
        _warn(f"numba does not import: {type(e).__name__}: {e}")
        return None
    try:  # numba's locator list is internal (CacheImpl; _CacheImpl before 0.62)
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
        if not any(c.__name__ == "ContentCacheLocator" for c in impl._locator_classes):
            impl._locator_classes.insert(0, _locator_class(caching))
    except Exception as e:  # noqa: BLE001 - numba's own caching still works, per folder
        print(f"hypersonic: kernels cached by numba's own rules ({type(e).__name__}: {e}); "
              "a freshly unpacked FMU compiles again", file=sys.stderr)
    return numba


def _locator_class(caching):
    """A numba cache locator keyed on the source's content (module docstring)."""

    class ContentCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            digest = hashlib.sha256(Path(py_file).read_bytes()).hexdigest()[:20]
            self._cache_path = str(cache_folder() / f"{Path(py_file).stem}_{digest}")

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if py_func.__module__.partition(".")[0] != PACKAGE or not os.path.isfile(py_file):
                return None  # not ours: numba's own locators
            return super().from_function(py_func, py_file)

    return ContentCacheLocator


def kernel(signature: str):
    """Decorator: the function compiled by numba for `signature` (nopython,
    cached, no fastmath: IEEE arithmetic as in Python), or the function itself
    (module docstring)."""

    def wrap(fn):
        global COMPILED
        numba = _numba()
        if numba is None:
            return fn
        try:
            compiled = numba.njit(signature, cache=True)(fn)
        except Exception as e:  # noqa: BLE001 - any compile failure: Python runs
            _warn(f"{fn.__qualname__} does not compile: {type(e).__name__}: "
                  f"{str(e).splitlines()[0] if str(e) else ''}")
            return fn
        COMPILED = True
        return compiled

    return wrap


def packer(fn):
    """How `fn` (a kernel) takes a flat sequence of floats: a contiguous float64
    array when compiled (one pointer to pass), a tuple when Python runs it (a
    tuple's items are Python floats: numpy scalars would be slow and would
    change the results' type)."""
    if hasattr(fn, "py_func"):
        import numpy as np

        return lambda values: np.array(values, dtype=np.float64)
    return tuple
