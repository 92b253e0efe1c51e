"""Issue 21, inputs: every accepted input is bounded in memory and time, every refused
one is refused with its reason (one line, no traceback, nothing run).

Archive reads are capped (orchestrator.archive: declared sizes first, the bytes
actually decompressed counted); damaged members, non-regular files, integers out of
their FMI type's range, model descriptions and SSD connections lacking a required
attribute, and restored states holding non-finite or misshapen values are each one
line naming what is wrong. Peak memory is measured in a process of its own
(resource.getrusage(RUSAGE_CHILDREN) of a wrapper that runs only the command).
"""
from __future__ import annotations

import io
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from orch_helpers import edit_ssd
from orchestrator import archive
from orchestrator.errors import SystemFileError
from test_orch_errors import cli
from test_orch_security import assert_one_line_error, rewrite

ROOT = Path(__file__).resolve().parents[2]

MEASURE = """
import resource, subprocess, sys
result = subprocess.run(sys.argv[1:], capture_output=True, text=True, timeout=100)
sys.stderr.write(result.stderr)
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(result.returncode, peak)
"""


def measured(*args, cwd=None):
    """(CompletedProcess with the command's rc and stderr, its peak RSS in MiB)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    wrapper = subprocess.run([sys.executable, "-c", MEASURE, sys.executable, "-m",
                              "orchestrator", *map(str, args)], cwd=cwd, env=env,
                             capture_output=True, text=True, timeout=120)
    rc, peak_kib = map(int, wrapper.stdout.split())
    return subprocess.CompletedProcess(args, rc, "", wrapper.stderr), peak_kib / 1024


# ----- a zip written by hand: any declared size, any CRC ----------------------------------
def raw_zip(path: Path, members: list[tuple]) -> Path:
    """A zip of (name, stored bytes, method, crc, declared size) members, written as
    given: the declared size and the CRC may lie about the data."""
    out, central = io.BytesIO(), io.BytesIO()
    for name, data, method, crc, size in members:
        offset = out.tell()
        encoded = name.encode()
        out.write(struct.pack("<4s5H3L2H", b"PK\x03\x04", 20, 0, method, 0, 0x21, crc,
                              len(data), size, len(encoded), 0) + encoded + data)
        central.write(struct.pack("<4s6H3L5H2L", b"PK\x01\x02", 20, 20, 0, method, 0, 0x21,
                                  crc, len(data), size, len(encoded), 0, 0, 0, 0, 0o644 << 16,
                                  offset) + encoded)
    start, body = out.tell(), central.getvalue()
    n = len(members)
    path.write_bytes(out.getvalue() + body + struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, n, n,
                                                         len(body), start, 0))
    return path


def members_of(fmu: Path) -> list[tuple]:
    with zipfile.ZipFile(fmu) as zf:
        return [(i.filename, zlib.compress(zf.read(i))[2:-4], 8, i.CRC, i.file_size)
                for i in zf.infolist()]


def zeros_deflated(mib: int) -> tuple[bytes, int]:
    """A raw deflate stream of `mib` MiB of zeros (a few kB per MiB) and its CRC."""
    chunk = bytes(1 << 20)
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)
    again = c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)
    crc = 0
    for _ in range(mib):
        crc = zlib.crc32(chunk, crc)
    return block + again * (mib - 1) + c.flush(), crc


def files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in Path(folder).rglob("*")} if folder.exists() \
        else set()


# ----- caps on what an archive unpacks ------------------------------------------------------
def test_an_fmu_holding_a_3_gib_resource_is_refused_before_unpacking(loop_ssp, fmus, tmp_path):
    stream, crc = zeros_deflated(3 << 10)
    big = raw_zip(tmp_path / "ramp.fmu", members_of(fmus["ramp"])
                  + [("resources/big.bin", stream, 8, crc, 3 << 30)])
    result, peak = measured("run", loop_ssp, "--fmu", f"ramp={big}", "--out", tmp_path / "out",
                            cwd=tmp_path)
    line = assert_one_line_error(result, "ramp.fmu: member resources/big.bin declares "
                                 "3221225472 bytes (3 GiB)", "more than the 1073741824 bytes")
    assert result.returncode == 1 and "internal error" not in line
    assert peak < 300, peak
    assert not any("big.bin" in p for p in files(tmp_path))


def test_a_resource_whose_declared_size_lies_unpacks_no_more_than_declared(loop_ssp, fmus,
                                                                           tmp_path):
    stream, _ = zeros_deflated(64)  # 64 MiB of zeros declared as 1 kB
    liar = raw_zip(tmp_path / "ramp.fmu", members_of(fmus["ramp"])
                   + [("resources/liar.bin", stream, 8, 0, 1000)])
    result, peak = measured("run", loop_ssp, "--fmu", f"ramp={liar}", "--out", tmp_path / "out",
                            cwd=tmp_path)
    assert_one_line_error(result, "ramp.fmu: member resources/liar.bin is damaged")
    assert peak < 300, peak


def test_unpacking_counts_the_bytes_it_writes(tmp_path, monkeypatch):
    stream, crc = zeros_deflated(1)
    fmu = raw_zip(tmp_path / "x.fmu", [("a.bin", stream, 8, crc, 1 << 20),
                                      ("b.bin", stream, 8, crc, 1 << 20)])
    # each member under its cap, both over the cap in all: refused from the declared sizes
    monkeypatch.setattr(archive, "MAX_UNPACKED_BYTES", (1 << 20) + 1)
    with pytest.raises(SystemFileError, match=r"its members declare 2097152 bytes \(2 MiB\) in "
                                              r"all, more than the 1048577 bytes \(1 MiB\) allowed"):
        archive.safe_extract(fmu, tmp_path / "x")
    assert not (tmp_path / "x").exists()
    # the copy counts what it decompresses: past its limit it stops and leaves nothing
    with zipfile.ZipFile(fmu) as zf:
        with pytest.raises(SystemFileError, match="member a.bin unpacks to more than the "
                                                  "524288 bytes allowed"):  # noqa: E501
            archive.copy_capped(zf, "x.fmu", zf.getinfo("a.bin"), tmp_path / "a.bin", 1 << 19)
    assert not (tmp_path / "a.bin").exists()


def test_an_ssd_that_inflates_past_its_cap_is_refused_in_bounded_memory(loop_ssp, tmp_path):
    text = zipfile.ZipFile(loop_ssp).read("SystemStructure.ssd")
    padded = text.replace(b"<ssd:System ", b"<!--" + b" " * (80 << 20) + b"--><ssd:System ", 1)
    bomb = tmp_path / "bomb.ssp"
    shutil.copy(loop_ssp, bomb)
    with zipfile.ZipFile(loop_ssp) as src, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            out.writestr(info.filename, padded if info.filename == "SystemStructure.ssd"
                         else src.read(info))
    result, peak = measured("run", bomb, "--out", tmp_path / "out", cwd=tmp_path)
    assert_one_line_error(result, "bomb.ssp: member SystemStructure.ssd declares", "(80 MiB)",
                          "more than the 67108864 bytes (64 MiB) allowed")
    assert peak < 250, peak
    assert not (tmp_path / "out").exists()


def test_a_huge_checkpoint_json_is_refused_before_it_is_read(loop_ssp, tmp_path):
    full = tmp_path / "full"
    run = cli("run", loop_ssp, "--checkpoint-at", "0.3", "--out", full)
    assert run.returncode == 0, run.stderr
    good = next(full.glob("*.ckpt"))
    with zipfile.ZipFile(good) as zf:
        meta = json.loads(zf.read("checkpoint.json"))
    meta["watches"] = {"x": [0] * (40 << 20)}
    bad = rewrite(good, tmp_path / "huge.ckpt", {"checkpoint.json": json.dumps(meta).encode()})
    result, peak = measured("run", loop_ssp, "--resume", bad, "--out", tmp_path / "out")
    assert_one_line_error(result, "checkpoint.json is", "more than the 16777216 it can be")
    assert peak < 250, peak


# ----- damaged members (CRC) ---------------------------------------------------------------
def flip_member_byte(source: Path, dest: Path, member: str) -> Path:
    """A copy of a zip with one byte of member's compressed data flipped."""
    data = bytearray(source.read_bytes())
    with zipfile.ZipFile(source) as zf:
        info = zf.getinfo(member)
    name_len, extra_len = struct.unpack_from("<2H", data, info.header_offset + 26)
    at = info.header_offset + 30 + name_len + extra_len + info.compress_size // 2
    data[at] ^= 0x01
    dest.write_bytes(bytes(data))
    return dest


def test_a_crc_error_in_an_fmu_member_names_the_member(loop_ssp, fmus, tmp_path):
    with zipfile.ZipFile(fmus["ramp"]) as zf:
        member = max((i for i in zf.infolist() if i.filename.startswith("binaries/")),
                     key=lambda i: i.compress_size).filename
    bad = flip_member_byte(fmus["ramp"], tmp_path / "ramp.fmu", member)
    result = cli("run", loop_ssp, "--fmu", f"ramp={bad}", "--out", tmp_path / "out")
    line = assert_one_line_error(result, f"ramp.fmu: member {member} is damaged")
    assert "internal error" not in line and result.returncode == 1


def test_a_crc_error_in_an_ssp_member_is_not_a_missing_fmu(loop_ssp, tmp_path):
    bad = flip_member_byte(loop_ssp, tmp_path / "bad.ssp", "resources/integ.fmu")
    result = cli("run", bad, "--out", tmp_path / "out")
    line = assert_one_line_error(result, "bad.ssp: member resources/integ.fmu is damaged")
    assert "not found" not in line


# ----- files that are not regular ------------------------------------------------------------
def test_a_device_as_an_fmu_is_refused_not_read_forever(loop_ssp, tmp_path):
    result = cli("run", loop_ssp, "--fmu", "damper=/dev/zero", "--out", tmp_path / "out")
    assert_one_line_error(result, "damper", "FMU /dev/zero is a device, not a regular file")


@pytest.mark.parametrize("member", ["SystemStructure.ssd", "resources/integ.fmu",
                                    "resources/parameters/test/integ.ssv"])
def test_a_fifo_in_an_unpacked_ssp_is_refused_not_waited_on(loop_ssp, tmp_path, member):
    folder = tmp_path / "unpacked"
    zipfile.ZipFile(loop_ssp).extractall(folder)
    (folder / member).unlink()
    os.mkfifo(folder / member)
    result = cli("run", folder, "--out", tmp_path / "out")
    assert_one_line_error(result, f"{member} in unpacked is a FIFO, not a regular file")


def test_a_fifo_as_the_ssp_or_the_checkpoint_is_refused(loop_ssp, tmp_path):
    os.mkfifo(tmp_path / "pipe")
    assert_one_line_error(cli("run", tmp_path / "pipe", "--out", tmp_path / "a"),
                          "is a FIFO, not a regular file")
    assert_one_line_error(cli("run", loop_ssp, "--resume", tmp_path / "pipe",
                              "--out", tmp_path / "b"), "is not a regular file")


# ----- integers in their FMI type's range -------------------------------------------------------
@pytest.mark.parametrize("value", ["4294967297", "2147483648", "-2147483649"])
def test_an_integer_parameter_out_of_int32_is_refused_not_wrapped(built_system, tmp_path, value):
    out = tmp_path / "out"
    result = cli("run", built_system, "--parameter-set", "guided", "--stop", "0.04",
                 "--set", f"plant.engine={value}", "--out", out)
    assert_one_line_error(result, f"cannot set plant.engine = {value}: it is Integer, a 32-bit "
                                  "integer in [-2147483648, 2147483647]")
    assert not (out / "results.csv").exists()
    assert "32-bit integer" in json.loads((out / "run.json").read_text())["error"]["message"]


# ----- model descriptions and connections lacking a required attribute --------------------------
def edited_fmu(source: Path, dest: Path, old: str, new: str) -> Path:
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                assert old in text, old
                data = text.replace(old, new, 1).encode()
            out.writestr(info, data)
    return dest


@pytest.mark.parametrize("attribute, says", [
    ("guid", "lacks the attribute guid (FMI 2.0)"),
    ("fmiVersion", "lacks the attribute fmiVersion"),
    ("valueReference", "lacks the attribute valueReference"),
    ("modelIdentifier", "<CoSimulation> lacks the attribute modelIdentifier"),
])
def test_a_model_description_lacking_an_attribute_says_which(loop_ssp, fmus, tmp_path,
                                                              attribute, says):
    text = zipfile.ZipFile(fmus["damper"]).read("modelDescription.xml").decode()
    old = re.search(rf'\s{attribute}="[^"]*"', text).group(0)
    bad = edited_fmu(fmus["damper"], tmp_path / "damper.fmu", old, "")
    result = cli("run", loop_ssp, "--fmu", f"damper={bad}", "--out", tmp_path / "out")
    line = assert_one_line_error(result, "modelDescription.xml of damper.fmu", says)
    assert "NoneType" not in line and "internal error" not in line


def test_a_connection_without_an_end_connector_says_so(loop_ssp, tmp_path):
    bad = edit_ssd(loop_ssp, tmp_path / "bad.ssp", 'endElement="damper" endConnector="x"',
                   'endElement="damper"')
    result = cli("run", bad, "--out", tmp_path / "out")
    line = assert_one_line_error(result, "lacks its endConnector attribute, which SSP 1.0 "
                                 "requires", "endElement='damper'")
    assert "system's own connectors" not in line


# ----- restored states: finite and of the FMU's shape -------------------------------------------
@pytest.fixture(scope="module")
def climb_checkpoint(built_system, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("climb_ckpt")
    result = cli("run", built_system, "--parameter-set", "guided", "--stop", "0.2",
                 "--checkpoint-at", "0.1", "--out", out)
    assert result.returncode == 0, result.stderr
    return next(out.glob("*.ckpt"))


def edited_state(checkpoint: Path, component: str, edit) -> bytes:
    """The component's state in the checkpoint with edit(tree) applied, its header
    and digest made to match (as an attacker would)."""
    from fmus.framework import state as fs
    import hashlib

    with zipfile.ZipFile(checkpoint) as zf:
        tree = fs.read_payload(zf.read(f"states/{component}.bin"))
    edit(tree)
    payload = json.dumps(tree).encode()
    return fs.HEADER.pack(fs.MAGIC, fs.FORMAT, 0, len(payload),
                          hashlib.sha256(payload).digest()) + payload


def bits(value: float) -> list:
    return ["f", struct.pack(">d", value).hex()]


def first_float(node):
    """The first float node of a tagged value (a list to edit in place)."""
    if node[0] == "f":
        return node
    children = node[2].values() if node[0] == "r" else node[1] if node[0] in "tl" else ()
    for child in children:
        found = first_float(child)
        if found is not None:
            return found
    return None


@pytest.mark.parametrize("component, edit, says", [
    ("controller", lambda t: first_float(t["state"]["estimates"]).__setitem__(1, bits(-np.inf)[1]),
     "state estimates"),
    ("plant", lambda t: t["ports"].__setitem__("Phi", bits(np.nan)),
     "state port Phi (an input) holds nan, not a finite number"),
    ("plant", lambda t: t["state"]["system.x"].__setitem__(1, t["state"]["system.x"][1][:3]),
     "state system.x is a tuple of 3, not a tuple of 11 (misshapen)"),
    ("guidance", lambda t: first_float(t["state"]["state"]).__setitem__(1, bits(np.inf)[1]),
     "state state[0] holds inf, not a finite number"),
])
def test_a_non_finite_or_misshapen_state_is_refused_naming_member_and_variable(
        built_system, climb_checkpoint, tmp_path, component, edit, says):
    bad = rewrite(climb_checkpoint, tmp_path / "bad.ckpt",
                  {f"states/{component}.bin": edited_state(climb_checkpoint, component, edit)},
                  fix_digests=True)
    result = cli("run", built_system, "--parameter-set", "guided", "--stop", "0.2",
                 "--resume", bad, "--out", tmp_path / "out")
    line = assert_one_line_error(result, f"the FMU refused states/{component}.bin", says)
    assert line.startswith(f"error: {component} ")
    if component == "controller":
        assert "not a finite number" in line and "plant.Phi" not in line


def test_a_non_finite_connected_output_in_the_arrays_is_refused(built_system, climb_checkpoint,
                                                                tmp_path):
    with zipfile.ZipFile(climb_checkpoint) as zf:
        meta = json.loads(zf.read("checkpoint.json"))
        array = np.load(io.BytesIO(zf.read("arrays/Real.npy")))
    array[meta["variables"]["Real"].index("controller.Phi")] = -np.inf
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    bad = rewrite(climb_checkpoint, tmp_path / "bad.ckpt", {"arrays/Real.npy": buffer.getvalue()})
    result = cli("run", built_system, "--parameter-set", "guided", "--stop", "0.2",
                 "--resume", bad, "--out", tmp_path / "out")
    line = assert_one_line_error(result, "arrays/Real.npy holds controller.Phi = -inf, not a "
                                 "finite number (a connected output)")
    assert line.startswith("error: controller ")


# ----- options whose work cannot finish in reasonable time ------------------------------------
@pytest.mark.parametrize("options, says", [
    (["--kappa", "1e9"], "prefilter gain kappa 1e+09 1/s is too large for the step 0.02 s: its "
                         "time constant 1/kappa = 1e-09 s is under step/36.7"),
    (["--kappa", "1e12", "--no-guidance"], "at most 1837 1/s at this step"),
    (["--kappa", "1000", "--step", "0.04"], "at most 918.4 1/s at this step"),
    (["--step", "1e-9", "--stop", "1"], "1e+09 communication steps to 1 s by 1e-09 s: more "
                                        "than the 1e+07 a run may take"),
])
def test_climb_options_that_cannot_finish_are_refused_up_front(tmp_path, options, says):
    out, build = tmp_path / "climb", tmp_path / "build"
    result = subprocess.run([sys.executable, "-m", "orchestrator", "climb", "--quiet",
                             "--no-figures", "--build", str(build), *options, "--out", str(out)],
                            env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
                            text=True, timeout=60)
    assert_one_line_error(result, says)
    assert not out.exists() and not build.exists()


def test_the_limit_on_kappa_keeps_the_seed_and_its_steps():
    from hypersonic.scenario import SCENARIOS
    from studies.climb import KAPPA_STEP_MAX, check_run

    for scenario in SCENARIOS.values():
        for step in (0.01, 0.02, 0.04, scenario.step):
            check_run(scenario.stop_guided, step, scenario.kappa_star)
    assert 36 < KAPPA_STEP_MAX < 37 and np.exp(-KAPPA_STEP_MAX) == pytest.approx(2.0 ** -53)
    # past it V_ref - V_inf (1500 ft/s at most in Table I) vanishes against V_inf in one step
    assert 9000.0 + 1500.0 * np.exp(-KAPPA_STEP_MAX) == 9000.0


# ----- a read-only checkout -------------------------------------------------------------------------
@pytest.fixture
def read_only_build(project_fmus, tmp_path):
    """A build folder of fresh FMUs that nobody, root included, can write
    (chattr +i: immutable); made writable again afterwards."""
    from studies.build import write_system_file

    build = tmp_path / "build"
    build.mkdir()
    fmus = {name: Path(shutil.copy(fmu, build / fmu.name)) for name, fmu in project_fmus.items()
            if name in ("plant", "controller", "guidance")}
    write_system_file(build, fmus)
    (build / ".build.lock").touch()
    frozen = [build / ".build.lock", build]
    if subprocess.run(["chattr", "+i", *map(str, frozen)], capture_output=True).returncode:
        pytest.skip("chattr +i is not available here")
    try:
        yield build
    finally:
        subprocess.run(["chattr", "-i", *map(str, frozen)], check=True)


def climb_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator", "climb", "--quiet",
                           "--no-figures", *map(str, args)], cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
                          text=True, timeout=120)


def test_a_read_only_build_folder_of_fresh_fmus_runs(read_only_build, tmp_path):
    result = climb_cli("--build", read_only_build, "--stop", "0.1", "--out", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "out" / "summary.json").is_file()


def test_a_read_only_build_folder_of_stale_fmus_says_it_cannot_build(read_only_build, tmp_path):
    subprocess.run(["chattr", "-i", str(read_only_build)], check=True)
    os.utime(read_only_build / "plant.fmu", (946684800, 946684800))  # older than its sources
    subprocess.run(["chattr", "+i", str(read_only_build)], check=True)
    result = climb_cli("--build", read_only_build, "--stop", "0.1", "--out", tmp_path / "out")
    line = assert_one_line_error(result, f"cannot build plant.fmu into {read_only_build}: "
                                         "Operation not permitted")
    assert "internal error" not in line
