"""Compiled step kernels: numba when it works, the same Python source when not.

    from hypersonic import compiled
    from hypersonic.compiled import kernel

    @kernel("UniTuple(float64, 11)(float64[::1], UniTuple(float64, 11), float64)")
    def step(c, x, h): ...

    compiled.load(module)   # module.step is numba's now (if numba serves)

A kernel is written once, in the subset of Python that numba compiles (floats,
ints, tuples, 1-D float arrays, the math module). `kernel` only marks it: the
module's functions stay Python until `load(module)` compiles every kernel of
the module for its signature, in the order they are defined (a kernel calls
the ones above it), and puts numba's dispatchers in their place. A
dispatcher's `py_func` is the readable Python of the same source:
tests/test_kernels.py holds the two to each other bit for bit (same
operations, same libm).

Compiled ahead of time. Where hypersonic.ahead_build has built the kernel modules
for this source (build_fmus.py does, once per machine), load() takes their
functions from those extension modules: no numba import, 3 ms, and the
components load them when they are made (ready()).

Who loads, and when, without those builds. Importing numba and loading the
kernels from its cache costs about 0.6-0.9 s per process; the compiled plant,
guidance, controller and reference filters save about 50 us per component
step (a co-simulated climb's step: about 250 us on the Python kernels, 95 us
compiled). So the components step on the Python kernels until the process has run
WARMUP_STEPS component steps (due(): the break-even, about 80 s of a
co-simulated climb at the seed's step), then load the compiled ones: a test
or a quick look never imports numba and loses nothing, and a longer run pays
the load once, when it has run long enough to have earned it back (at most
twice the best choice made knowing the run's length in advance).
A caller that knows the process will run long calls now() (a campaign's
worker: studies.sweep) or expect(n) with the component steps it is about to
run (the climb command: its 300 s climb loads at once instead of at 80 s),
and HYPERSONIC_COMPILED=1 does the same for a whole process (a benchmark of
the compiled speed).

When numba is missing or cannot compile, or HYPERSONIC_COMPILED=0 is set,
load() leaves the Python functions in place, after one warning line on stderr
(none when the switch asks for it): the same results, only slower.
HYPERSONIC_AHEAD=0 leaves the ahead-of-time builds unused (numba's JIT, as
without them: to test that path). `COMPILED` says whether this process has compiled
kernels; python(fn) is a kernel's readable Python, is_compiled(fn) whether
fn is compiled (a JIT dispatcher or a function of an ahead-of-time build).

Caching. numba keys its on-disk cache on the source file's folder, so an FMU
unpacked into a fresh temporary folder would compile again (about 3 s) at
every load. ContentCacheLocator keys the cache of our kernels on the source
file's content instead, and on the constants the kernels read from other
modules (compiled into the code: a changed constant must not load a stale
kernel), in one lasting per-user folder (ahead.cache_folder()): the first
process on a machine compiles and later ones, whichever folder their copy of
the package sits in, load.
"""
from __future__ import annotations

import functools
import hashlib
import os
import sys
from pathlib import Path

from . import ahead

SWITCH = "HYPERSONIC_COMPILED"  # "0": the Python kernels only; "1": compiled at once
AHEAD_SWITCH = "HYPERSONIC_AHEAD"  # "0": never the ahead-of-time builds
PACKAGE = __name__.partition(".")[0]  # kernels of this package use our locator

COMPILED = False  # True once load() compiled a module's kernels (or loaded them from the cache)
_warned = False


def _warn(reason: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        print(f"hypersonic: compiled kernels unavailable ({reason}); running the "
              "pure-Python kernels (same results, slower)", file=sys.stderr)


def _numba():
    """The numba module with our cache locator installed, or None (warned)."""
    if os.environ.get(SWITCH) == "0":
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
            # the source and the constants it reads from other modules (compiled in)
            module = sys.modules.get(py_func.__module__)
            baked = repr(ahead.baked_constants(module)).encode() if module else b""
            digest = hashlib.sha256(Path(py_file).read_bytes() + baked).hexdigest()[:20]
            self._cache_path = str(ahead.cache_folder() / f"{Path(py_file).stem}_{digest}")

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if py_func.__module__.partition(".")[0] != PACKAGE or not os.path.isfile(py_file):
                return None  # not ours: numba's own locators
            return super().from_function(py_func, py_file)

    return ContentCacheLocator


# Component steps a process runs on the Python kernels before it loads the
# compiled ones (chosen: the break-even of the module docstring, 0.6 s of load
# over about 50 us saved per component step, measured on this 2-core machine:
# docs/performance.md, "Compiled kernels").
WARMUP_STEPS = 12_000
_left = 0 if os.environ.get(SWITCH) == "1" else WARMUP_STEPS
_ahead_ready: dict[str, bool] = {}  # kernel module -> whether it has a build (ready)


def due() -> bool:
    """Counts one component step on the Python kernels; True once the process
    has run WARMUP_STEPS of them (at once after now() or with the switch at 1)."""
    global _left
    _left -= 1
    return _left <= 0


def _ahead_allowed() -> bool:
    return os.environ.get(SWITCH) != "0" and os.environ.get(AHEAD_SWITCH) != "0"


def ready(module=None) -> bool:
    """Whether components made now should load the compiled kernels at once: after
    the warm-up, or at once where `module` (their kernel module) has an
    ahead-of-time build for its source."""
    if _left <= 0:
        return True
    if module is None or not _ahead_allowed():
        return False
    name = module.__name__
    if name not in _ahead_ready:
        try:
            _ahead_ready[name] = ahead.path(module).is_file()
        except OSError:
            _ahead_ready[name] = False
    return _ahead_ready[name]


def now() -> None:
    """Load the compiled kernels at the next step: this process will run long."""
    global _left
    _left = 0


def expect(component_steps: int) -> None:
    """A caller that knows how many component steps it is about to run (a climb of
    n communication steps of three components: 3 n): load at once if they reach
    the break-even, WARMUP_STEPS, since loading first then costs least."""
    if component_steps >= WARMUP_STEPS:
        now()


_KERNELS: dict[str, list[tuple[str, str, object]]] = {}  # module -> [(name, signature, fn)]
_LOADED: dict[str, bool] = {}                    # module -> whether load() compiled it
_READABLE: dict[object, object] = {}             # ahead-of-time function -> its Python


def python(fn):
    """The readable Python of a kernel (fn itself when it runs as Python)."""
    readable = getattr(fn, "py_func", None)
    return readable if readable is not None else _READABLE.get(fn, fn)


def is_compiled(fn) -> bool:
    """Whether fn is a compiled kernel (numba's dispatcher or an ahead-of-time build's)."""
    return hasattr(fn, "py_func") or fn in _READABLE


def kernel(signature: str, memo: bool = False):
    """Decorator: marks the function as a kernel of its module for `signature`
    (nopython, cached, no fastmath: IEEE arithmetic as in Python), compiled by
    load(module). Returns the function itself, or with memo=True (a pure
    function called with few distinct arguments) its lru_cache while it runs as
    Python: the same values, computed once."""

    def mark(fn):
        _KERNELS.setdefault(fn.__module__, []).append((fn.__name__, signature, fn))
        return functools.lru_cache(maxsize=64)(fn) if memo else fn

    return mark


def loaded(module) -> bool:
    """Whether load(module) has compiled the module's kernels."""
    return _LOADED.get(module.__name__, False)


def load(module) -> bool:
    """Compile the module's kernels and put them in place of its functions, once;
    True if they are compiled now (module docstring)."""
    global COMPILED
    name = module.__name__
    if name in _LOADED:
        return _LOADED[name]
    _LOADED[name] = False
    if os.environ.get(SWITCH) == "0":
        return False
    kernels = _KERNELS.get(name, [])
    built = ahead.load(module) if _ahead_allowed() else None
    if built is not None and all(hasattr(built, f) for f, _, _ in kernels):
        for function, _, fn in kernels:
            compiled = getattr(built, function)
            _READABLE[compiled] = fn
            setattr(module, function, compiled)
        _LOADED[name] = COMPILED = True
        return True
    numba = _numba()
    if numba is None:
        return False
    originals = {f: getattr(module, f) for f, _, _ in kernels}
    try:
        for function, signature, fn in kernels:
            setattr(module, function, numba.njit(signature, cache=True)(fn))
    except Exception as e:  # noqa: BLE001 - any compile failure: Python runs
        for function, fn in originals.items():
            setattr(module, function, fn)
        _warn(f"{name}.{function} does not compile: {type(e).__name__}: "
              f"{str(e).splitlines()[0] if str(e) else ''}")
        return False
    _LOADED[name] = COMPILED = True
    return True


def pack(fn, values):
    """A flat sequence of floats as the kernel `fn` takes it: a contiguous float64
    array when compiled (one pointer to pass), a tuple of Python floats when
    Python runs it (numpy scalars would be slow and change the results' type)."""
    if is_compiled(fn):
        import numpy as np

        return np.array(values, dtype=np.float64)
    return tuple(float(v) for v in values)
