"""Build the step kernels ahead of time (hypersonic.ahead finds and loads them).

    python -m hypersonic.ahead_build [--jobs 2] [--force]

build() compiles each kernel module that has no build for its current source
(ahead.path) in a process of its own (`--one`): numba.pycc compiles a
module's kernels with the kernels above them as numba functions, which
changes the module in the building process. Every kernel keeps its signature
(the `kernel` decorator's), so the exported functions take and return what
the JIT dispatchers do, and they run the same operations (no fastmath): the
same numbers to the last bit (tests/test_kernels.py, tests/test_ahead.py).
About 30 s on this 2-core machine for all five, two at a time.

Building needs numba with numba.pycc (deprecated by numba, present in 0.61 to
0.68) and a C compiler; without them build() says why in one line and
numba's JIT serves. A module whose build failed for a source is not tried
again for it (failed_marker) unless --force. Not bundled in the FMUs.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

from .ahead import KERNEL_MODULES, extension_name, folder, path

BUILD_TIMEOUT = 600.0  # s for one module (chosen; about 20 s here: guidance_kernel)


def build_one(name: str, out: Path) -> Path:
    """Compile the kernel module `name` into the folder `out` (in this process: it
    changes the module, see the module docstring); the extension's path."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
        import numba
        from numba.pycc import CC

    from . import compiled

    module = importlib.import_module(name)
    cc = CC(extension_name(module))
    cc.output_dir = str(out)
    cc.verbose = False
    for function, signature, fn in compiled._KERNELS[name]:
        cc.export(function, signature)(fn)
        setattr(module, function, numba.njit(signature)(fn))  # the kernels below call it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cc.compile()
    built = Path(out) / (cc.name + sysconfig.get_config_var("EXT_SUFFIX"))
    if not built.is_file():
        raise RuntimeError(f"numba.pycc wrote no {built.name}")
    return built


def _build_in_child(name: str, work: Path, env: dict) -> tuple[str, str | None]:
    """Build one module in a process of its own and put it in place: (name, None),
    or (name, why not)."""
    out = work / name
    out.mkdir()
    command = [sys.executable, "-m", "hypersonic.ahead_build", "--one", name, str(out)]
    try:
        result = subprocess.run(command, env=env, cwd=work, capture_output=True, text=True,
                                timeout=BUILD_TIMEOUT)
    except subprocess.TimeoutExpired:
        return name, f"no result after {BUILD_TIMEOUT:.0f} s"
    final = path(importlib.import_module(name))
    built = out / final.name
    if result.returncode != 0 or not built.is_file():
        lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
        return name, lines[-1].strip() if lines else f"exit code {result.returncode}"
    os.replace(built, final)  # atomic: a reader sees the whole file or none
    return name, None


def why_not() -> str | None:
    """Why nothing can be built here (no numba.pycc, no C compiler), or None."""
    spec = importlib.util.find_spec("numba")  # finds, does not import (0.4 s)
    if spec is None or not spec.submodule_search_locations:
        return "numba is not installed"
    if not any((Path(p) / "pycc").is_dir() for p in spec.submodule_search_locations):
        return "this numba has no numba.pycc"
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:
        return f"no C compiler ({compiler})"
    return None


def failed_marker(module) -> Path:
    """Left by a build that failed for this source: not tried again (but --force)."""
    return path(module).with_suffix(".failed")


def build(jobs: int = 2, force: bool = False, quiet: bool = False,
          names=KERNEL_MODULES) -> bool:
    """Build every kernel module (of `names`) that has no build for its source, `jobs`
    at a time; True if all have one after. Prints a line per module built (unless quiet) and
    one line per failure; a module that failed to build for this source is not
    tried again (failed_marker) unless force."""
    unknown = [n for n in names if n not in KERNEL_MODULES]
    if unknown:
        raise ValueError(f"{unknown[0]} is not a kernel module (ahead.KERNEL_MODULES)")
    modules = {n: importlib.import_module(n) for n in names}
    missing = [n for n, m in modules.items() if force or not path(m).is_file()]
    if not missing:
        return True
    if not force and all(failed_marker(modules[n]).is_file() for n in missing):
        return False   # said when it failed
    reason = why_not()
    if reason is not None:
        print(f"hypersonic: cannot compile the kernels ahead of time ({reason}); "
              "numba's JIT will serve", file=sys.stderr)
        return False
    target = folder()
    target.mkdir(parents=True, exist_ok=True)
    root = str(Path(__file__).resolve().parents[1])  # this copy of the package
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    with tempfile.TemporaryDirectory(prefix="ahead-", dir=target) as work:
        # the compiler's probes (numba.pycc's distutils: temp.c, temp.o) go in here too,
        # not in /tmp, where they were left at every build
        env = dict(env, TMPDIR=work)
        started = time.perf_counter()
        # the longest first (guidance_kernel: about 20 s of the 30), so the jobs end together
        order = sorted(missing, key=KERNEL_MODULES.index, reverse=True)
        with concurrent.futures.ThreadPoolExecutor(max(1, jobs)) as pool:
            results = pool.map(lambda name: _build_in_child(name, Path(work), env), order)
            ok = True
            for name, error in results:
                if error is None:
                    if not quiet:
                        print(f"hypersonic: compiled {name} ahead of time "
                              f"({time.perf_counter() - started:.0f} s)")
                    continue
                ok = False
                print(f"hypersonic: cannot compile {name} ahead of time ({error}); "
                      "numba's JIT will serve", file=sys.stderr)
                failed_marker(modules[name]).write_text(error + "\n")
    return ok


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hypersonic.ahead_build",
                                     description="Compile the step kernels ahead of time.")
    parser.add_argument("--jobs", type=int, default=2, help="modules compiled at once")
    parser.add_argument("--force", action="store_true", help="rebuild what is built")
    parser.add_argument("--one", nargs=2, metavar=("MODULE", "FOLDER"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        if args.one[0] not in KERNEL_MODULES:
            print(f"error: {args.one[0]} is not a kernel module", file=sys.stderr)
            return 2
        build_one(args.one[0], Path(args.one[1]))
        return 0
    if args.jobs < 1:
        print("error: --jobs must be at least 1", file=sys.stderr)
        return 2
    return 0 if build(args.jobs, args.force) else 1


if __name__ == "__main__":
    sys.exit(main())
