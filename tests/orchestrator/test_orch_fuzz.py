"""Property tests (issue 11): mutated command lines and SSD files never give a traceback,
a crash (rc >= 128 or < 0), a file outside --out, a leftover temporary file, or a run
over 60 s.

Each example runs `python -m orchestrator run` in a subprocess, in a fresh working
folder (with TMPDIR inside it), on the loop system of tests/orchestrator/conftest.py
(four small FMUs). The default suite draws a few examples (the reproducible
hypothesis profile of tests/conftest.py); `pytest -m slow` draws many more.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT = 60.0
# numbers: refused, or runs of at most a few thousand steps (a legitimately long run
# is not a hang): stop <= 1, valid steps >= 1e-3 (1e-30 is refused: too many steps)
NUMBERS = ["-1", "0", "-0", "0.001", "0.05", "0.3", "1", "inf", "-inf", "nan", "abc", "",
           "1e308", "1e-30", "2.5e-1", "0x10", "1_0"]
NAMES = ["damper.c", "integ.x0", "ramp.flag_at", "flagger.flag", "damper.boost", "integ.x",
         "nope.x", "damper", "", ".", "../x", "damper.c.d"]


def numeric_option():
    return st.builds(lambda name, value: [f"{name}={value}"],
                     st.sampled_from(["--stop", "--start", "--step", "--checkpoint-at",
                                      "--record-every"]),
                     st.sampled_from(NUMBERS))


def cli_options():
    one = st.one_of(
        numeric_option(),
        st.sampled_from([["--jacobi"], ["--keep-going"], ["--quiet"]]),
        st.builds(lambda k, v: ["--set", f"{k}={v}"], st.sampled_from(NAMES),
                  st.sampled_from(NUMBERS + ["true", "false"])),
        st.builds(lambda k, v: ["--rate", f"{k}={v}"],
                  st.sampled_from(["damper", "integ", "nope", ""]),
                  st.sampled_from(["0", "1", "2", "3", "-1", "x", "1000000", "99991"])),
        st.builds(lambda v: ["--record", v], st.sampled_from(NAMES + ["ramp.flag"])),
        st.builds(lambda v: ["--stop-when", v], st.sampled_from(["ramp.flag", "integ.x",
                                                                  "nope.x", "ramp.ticks"])),
        st.builds(lambda v: [f"--parameter-set={v}"], st.sampled_from(["test", "", "nope"])),
        st.builds(lambda v: ["--fmu", f"damper={v}"],
                  st.sampled_from(["missing.fmu", "", "afile", "/dev/null"])),
        st.builds(lambda v: ["--resume", v], st.sampled_from(["missing.ckpt", "afile"])),
        st.builds(lambda v: ["--out", v], st.sampled_from(["out", "afile", "out/sub",
                                                           "afile/x", "."])),
    )
    return st.lists(one, max_size=5).map(lambda parts: [a for p in parts for a in p])


def tree(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in folder.rglob("*")}


def last_out(args: list[str]) -> str:
    out = "results"
    for i, a in enumerate(args):
        if a == "--out" and i + 1 < len(args):
            out = args[i + 1]
    return out


def run_cli(args: list[str], work: Path, command=None) -> subprocess.CompletedProcess:
    """Run the CLI (or `command`, for the checks' own test) in `work` (fresh); check
    the properties; return the result."""
    tmp = work / "tmp"
    tmp.mkdir()
    (work / "afile").write_text("a file, not a folder\n")
    before = tree(work)
    env = {**os.environ, "TMPDIR": str(tmp),
           "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    env.pop("ORCHESTRATOR_TRACEBACK", None)
    try:
        command = command or [sys.executable, "-m", "orchestrator", *args]
        result = subprocess.run(command, cwd=work, env=env,
                                capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"over {TIMEOUT:g} s: {args}")
    where = f"{args}\nrc {result.returncode}\n{result.stderr[-3000:]}"
    assert 0 <= result.returncode < 128, where
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr, where
    if result.returncode != 0:  # one line says what is wrong
        said = [line for line in result.stderr.splitlines()
                if line.startswith(("error:", "interrupted")) or ": error: " in line]
        assert len(said) == 1, where
    assert list(tmp.iterdir()) == [], f"no temporary folder left behind: {where}"
    out = (work / last_out(args)).resolve()
    after = tree(work)
    for name in set(before) | set(after):
        if before.get(name, "gone") == after.get(name, "gone"):
            continue
        path = (work / name).resolve()
        created_for_out = after.get(name, "gone") is None and path in out.parents
        assert path == out or out in path.parents or created_for_out, \
            f"{name} changed outside --out: {where}"
        assert ".tmp" not in Path(name).name, f"temporary file {name} left: {where}"
    return result


def cli_examples(examples: int):
    @settings(max_examples=examples, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])
    @given(options=cli_options())
    def check(loop_ssp, tmp_path_factory, options):
        work = tmp_path_factory.mktemp("fuzz")
        run_cli(["run", str(loop_ssp), "--stop", "0.05", *options], work)
    return check


test_mutated_command_lines = cli_examples(10)
test_mutated_command_lines_many = pytest.mark.slow(cli_examples(300))


# --- SSD files ---------------------------------------------------------------------
VALUES = ["", "nan", "-1", "1e400", "0", "abc", "../../outside", "/tmp/absolute", "a b",
          "x" * 300, "true", "ssd:Foo", "resources/ramp.fmu", "damper", "1.0.0", "\u00e9"]
ATTRIBUTE = re.compile(r'(\s[\w:]+=")([^"]*)(")')
TAGS = ["ssd:System", "ssd:Elements", "ssd:Component", "ssd:Connections", "ssd:Connection",
        "ssd:DefaultExperiment", "ssd:ParameterBindings", "ssv:Real", "ssv:Parameter",
        "ssd:Connectors", "ssc:Real"]


@st.composite
def mutations(draw):
    """(member, kind, index, value): one change to one XML member of the SSP."""
    member = draw(st.sampled_from(["SystemStructure.ssd", "resources/parameters/test/damper.ssv"]))
    kind = draw(st.sampled_from(["attribute", "attribute", "drop line", "rename tag",
                                 "drop element"]))
    return member, kind, draw(st.integers(0, 10_000)), draw(st.sampled_from(VALUES + TAGS))


def mutate(text: str, kind: str, index: int, value: str) -> str:
    if kind == "attribute":
        found = list(ATTRIBUTE.finditer(text))
        if not found:
            return text + " "
        m = found[index % len(found)]
        return text[:m.start(2)] + value.replace('"', "") + text[m.end(2):]
    if kind == "drop line":
        lines = text.splitlines(keepends=True)
        if not lines:
            return "<"
        del lines[index % len(lines)]
        return "".join(lines)
    present = [t for t in TAGS if f"<{t}" in text]
    if not present:
        return text[: index % (len(text) + 1)]  # cut short
    name = present[index % len(present)]
    if kind == "rename tag":
        return text.replace(f"<{name}", f"<{name}X").replace(f"</{name}>", f"</{name}X>")
    start = text.find(f"<{name}")  # drop element: its first occurrence, to its end
    close = text.find(f"</{name}>", start)
    end = close + len(f"</{name}>") if close >= 0 else text.find(">", start) + 1
    return text[:start] + text[end:]


def mutated_ssp(source: Path, dest: Path, changes) -> Path:
    with zipfile.ZipFile(source) as src:
        members = {i.filename: src.read(i.filename) for i in src.infolist()}
    for member, kind, index, value in changes:
        text = members[member].decode("utf-8")
        members[member] = mutate(text, kind, index, value).encode("utf-8")
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return dest


def ssd_examples(examples: int):
    @settings(max_examples=examples, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])
    @given(changes=st.lists(mutations(), min_size=1, max_size=3))
    def check(loop_ssp, tmp_path_factory, changes):
        work = tmp_path_factory.mktemp("fuzz-ssd")
        ssp = mutated_ssp(loop_ssp, work / "mutated.ssp", changes)
        run_cli(["run", "mutated.ssp", "--stop", "0.05", "--out", "out"], work)
    return check


test_mutated_ssd_files = ssd_examples(10)
test_mutated_ssd_files_many = pytest.mark.slow(ssd_examples(300))


@pytest.mark.parametrize("script, says", [
    ("raise ValueError('x')", "Traceback"),
    ("import os; os.kill(os.getpid(), 9)", "rc -9"),
    ("open('elsewhere', 'w').write('x')", "changed outside --out"),
    ("import os, tempfile; tempfile.mkdtemp()", "no temporary folder"),
    ("import os; os.makedirs('out'); open('out/.x.tmp-1', 'w')", "temporary file"),
])
def test_the_checks_can_fail(tmp_path, script, says):
    with pytest.raises(AssertionError, match=says):
        run_cli(["--out", "out"], tmp_path, command=[sys.executable, "-c", script])


# --- SSP archives, in this process (issue 21) --------------------------------------------
# Mutations of the archive itself, beside the XML ones above: flipped bytes (CRC
# errors, broken headers), a cut, and the central directory's declared sizes,
# method and name fields rewritten. read_ssp and resolve (which unpacks and reads
# every FMU's interface) must accept the file or raise an OrchestratorError of one
# line, in bounded time and memory; any other exception is a bug.
CENTRAL = b"PK\x01\x02"


def archive_mutation(data: bytes, draw) -> bytes:
    if not data:
        return data
    kind = draw(st.sampled_from(["flip", "flip", "cut", "size", "method", "name"]))
    if kind == "flip":
        at = draw(st.integers(0, len(data) - 1))
        return data[:at] + bytes([data[at] ^ draw(st.integers(1, 255))]) + data[at + 1:]
    if kind == "cut":
        return data[:draw(st.integers(0, len(data) - 1))]
    entries = [m.start() for m in re.finditer(re.escape(CENTRAL), data)]
    if not entries:
        return data
    at = draw(st.sampled_from(entries))
    blob = bytearray(data)
    if kind == "size":   # uncompressed size (offset 24) or compressed size (20)
        field = draw(st.sampled_from([20, 24]))
        blob[at + field:at + field + 4] = draw(st.sampled_from(
            [0, 1, 1000, 1 << 31, 0xFFFFFFFE, 0xFFFFFFFF])).to_bytes(4, "little")
    elif kind == "method":
        blob[at + 10:at + 12] = draw(st.sampled_from([0, 1, 8, 12, 14, 99])).to_bytes(2, "little")
    else:                # the name's first byte, or its length
        name_len = int.from_bytes(blob[at + 28:at + 30], "little")
        if draw(st.booleans()) and name_len:
            blob[at + 46] = draw(st.sampled_from(list(b"/.\\:\x00a")))
        else:
            blob[at + 28:at + 30] = draw(st.integers(0, 0xFFFF)).to_bytes(2, "little")
    return bytes(blob)


_MEMBERS: dict[Path, dict[str, bytes]] = {}


def xml_mutated(source: Path, changes) -> bytes:
    """The SSP's bytes with the XML changes made (mutate), its FMUs stored as they
    are (no recompression: fast)."""
    import io

    if source not in _MEMBERS:
        with zipfile.ZipFile(source) as src:
            _MEMBERS[source] = {i.filename: src.read(i.filename) for i in src.infolist()}
    members = dict(_MEMBERS[source])
    for member, kind, index, value in changes:
        members[member] = mutate(members[member].decode("utf-8"), kind, index,
                                 value).encode("utf-8")
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data, zipfile.ZIP_STORED if name.endswith(".fmu")
                        else zipfile.ZIP_DEFLATED)
    return buffer.getvalue()


def resolve_or_refuse(path: Path, work: Path) -> str:
    from orchestrator.errors import OrchestratorError
    from orchestrator.ssp import read_ssp
    from orchestrator.system import resolve

    try:
        resolve(read_ssp(path), work)
    except OrchestratorError as e:
        assert "\n" not in str(e) and "internal error" not in str(e), str(e)
        return "refused"
    return "accepted"


def archive_examples(examples: int):
    @settings(max_examples=examples, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])
    @given(data=st.data())
    def check(loop_ssp, tmp_path_factory, data):
        import time

        work = tmp_path_factory.mktemp("fuzz-zip")
        changes = data.draw(st.lists(mutations(), max_size=2))
        blob = xml_mutated(loop_ssp, changes)
        for _ in range(data.draw(st.integers(1, 3))):
            blob = archive_mutation(blob, data.draw)
        path = work / "mutated.ssp"
        path.write_bytes(blob)
        started = time.monotonic()
        resolve_or_refuse(path, work / "run")
        assert time.monotonic() - started < 10.0
    return check


test_mutated_ssp_archives = archive_examples(60)
test_mutated_ssp_archives_many = pytest.mark.slow(archive_examples(2000))
