"""The kernels compiled ahead of time (hypersonic.ahead): found by content, loaded
without numba, the same numbers as their Python source, never a stale build."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hypersonic import ahead, ahead_build, compiled
from hypersonic.laws import guidance_kernel, reference_kernel

ROOT = Path(__file__).resolve().parents[1]
SMALL = "hypersonic.laws.reference_kernel"   # the quickest to build: about 5 s


def run(code: str, cache: Path, **env) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items()
                   if k not in (compiled.SWITCH, compiled.AHEAD_SWITCH)}
    environment.update(NUMBA_CACHE_DIR=str(cache), **env)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=environment,
                          capture_output=True, text=True, timeout=600, cwd=ROOT)


def test_every_module_with_kernels_is_listed():
    found = set()
    for file in (ROOT / "hypersonic").rglob("*.py"):
        if re.search(r"^@kernel\(", file.read_text(), re.M):
            found.add(".".join(file.relative_to(ROOT).with_suffix("").parts))
    assert found == set(ahead.KERNEL_MODULES)


def test_a_build_is_named_for_its_source_and_the_constants_compiled_in(monkeypatch):
    before = ahead.path(guidance_kernel)
    assert before.parent == ahead.folder() and guidance_kernel.__name__.rpartition(".")[2] \
        in before.name
    monkeypatch.setattr(guidance_kernel, "V1_SCALE_HALVINGS",
                        guidance_kernel.V1_SCALE_HALVINGS + 1)
    assert ahead.path(guidance_kernel) != before   # a changed constant: another build
    monkeypatch.undo()
    assert ahead.path(guidance_kernel) == before
    assert ahead.path(reference_kernel) != before


CHECK = """
    import sys, random
    from hypersonic import compiled
    from hypersonic.laws import reference_kernel as k
    python = k.filters
    print(compiled.load(k), compiled.is_compiled(k.filters), compiled.python(k.filters) is python,
          "numba" in sys.modules)
    rng = random.Random(4)
    u = rng.uniform
    for _ in range(300):
        args = (u(-500, 500), u(8e4, 9e4), u(-50, 50), u(-5, 5), u(-0.05, 0.05), u(-0.1, 0.1),
                u(0.0, 0.1), u(0.005, 0.04), rng.randint(1, 4), u(7000, 11000), u(1000, 2500),
                u(0.01, 5), u(0.01, 5), u(0.01, 5), u(0.01, 5), u(0.01, 5), u(-0.05, 0.05))
        assert k.filters(*args) == python(*args), args
    print("same")
"""


def test_a_build_loads_without_numba_and_computes_what_its_source_does(tmp_path):
    """Built into an empty cache, the module loads in a fresh process without
    importing numba, and its functions give their Python source's numbers. The
    build leaves nothing in the temporary folder (the compiler's probes go in its
    own work folder)."""
    shared = tmp_path / "tmp"
    shared.mkdir()
    built = run(f"from hypersonic import ahead_build; print(ahead_build.build(names=[{SMALL!r}]))",
                tmp_path, TMPDIR=str(shared))
    assert built.returncode == 0 and built.stdout.splitlines()[-1] == "True", built.stderr
    assert list(shared.iterdir()) == []
    assert list((tmp_path / "ahead").glob("reference_kernel_*")) == \
        [tmp_path / "ahead" / ahead.path(reference_kernel).name]
    check = run(CHECK, tmp_path)
    assert check.returncode == 0, check.stderr
    assert check.stdout.split() == ["True", "True", "True", "False", "same"]
    assert check.stderr == ""
    again = run(f"from hypersonic import ahead_build; print(ahead_build.build(names=[{SMALL!r}]))",
                tmp_path)
    assert again.stdout.strip() == "True" and again.stderr == ""   # built: nothing to do


def test_a_build_that_does_not_load_gives_one_line_and_the_jit_serves(tmp_path):
    (tmp_path / "ahead").mkdir()
    (tmp_path / "ahead" / ahead.path(reference_kernel).name).write_bytes(b"not a library")
    check = run(CHECK, tmp_path)
    assert check.returncode == 0, check.stderr
    assert check.stdout.split() == ["True", "True", "True", "True", "same"]   # numba's JIT
    lines = check.stderr.splitlines()
    assert len(lines) == 1 and "does not load" in lines[0] and "JIT" in lines[0], lines


def test_without_a_compiler_nothing_is_tried_and_one_line_says_why(tmp_path, monkeypatch,
                                                                  capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(ahead_build.shutil, "which", lambda name: None)
    assert ahead_build.why_not().startswith("no C compiler")
    assert ahead_build.build(names=[SMALL]) is False
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "no C compiler" in err[0]
    assert not (tmp_path / "ahead").exists()


def test_a_module_that_failed_to_build_is_not_tried_again(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: pytest.fail("built again"))
    marker = ahead_build.failed_marker(reference_kernel)
    marker.parent.mkdir(parents=True)
    marker.write_text("it failed\n")
    assert ahead_build.build(names=[SMALL]) is False
    assert capsys.readouterr().err == ""   # said once, when it failed


def test_the_command_line_refuses_what_is_not_a_kernel_module(tmp_path):
    done = subprocess.run([sys.executable, "-m", "hypersonic.ahead_build", "--one", "os", str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and done.stderr.strip() == "error: os is not a kernel module"
    with pytest.raises(ValueError, match="os is not a kernel module"):
        ahead_build.build(names=["os"])
