"""The serialized FMU state is data: versioned, bound to its FMU, checked before use.

fmus.framework.state's format (header + tagged JSON) round-trips every allowed
type bit for bit; a pickle, a zeroed, truncated, re-versioned or foreign state
is refused with one line, through fmpy as an error status whose log message
names the problem, and the instance can still be terminated and freed.
"""
from __future__ import annotations

import hashlib
import json
import math
import pickle
import struct
from pathlib import Path
from typing import NamedTuple

import pytest
from fmpy.fmi1 import FMICallException

from fmus.framework import state as fs
from fmus.framework.build import build_fmu
from test_fmu_framework import instance, run, wobble

HERE = Path(__file__).resolve().parent


class Point(NamedTuple):
    x: float
    tags: tuple
    ok: bool
    note: str | None


RECORDS = {fs.record_name(Point): Point}
NAN_PAYLOAD = struct.unpack("<d", struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF))[0]


def bits(value):
    """Values with floats replaced by their bits, for exact comparison."""
    if isinstance(value, float):
        return ("float", struct.pack("<d", value))
    if isinstance(value, (tuple, list)):
        return (type(value), [bits(v) for v in value])
    if isinstance(value, dict):
        return {k: bits(v) for k, v in value.items()}
    return (type(value), value)


def roundtrip(values: dict) -> dict:
    data = fs.encode("M", "guid", "layout", {}, values)
    tree = fs.read_payload(data)
    return {n: fs.decode_value(v, n, RECORDS) for n, v in tree["state"].items()}


def test_every_allowed_type_round_trips_bit_for_bit():
    values = {
        "floats": (0.1, -0.0, 5e-324, 1.7976931348623157e308, math.inf, -math.inf, NAN_PAYLOAD),
        "ints": [0, -7, 2**62], "flags": (True, False), "nothing": None, "text": "ä\n\"x\"",
        "nested": ((1.0, (2.0, [3.0])), []),
        "record": Point(1.0 / 3.0, (0.5, None), True, None),
        "records": [Point(-2.5, (), False, "n")],
    }
    back = roundtrip(values)
    assert bits(back) == bits(values)
    assert type(back["record"]) is Point and back["record"].x == 1.0 / 3.0


@pytest.mark.parametrize("bad", [object(), {1: 2}, {1.0}, b"bytes", 2**70, Path("x")])
def test_the_encoder_refuses_what_it_does_not_store(bad):
    with pytest.raises(fs.StateError, match="state s"):
        fs.encode("M", None, "l", {}, {"s": bad})


class Evil:
    marker: Path = Path("/nonexistent")

    def __reduce__(self):
        return (eval, (f"open({str(self.marker)!r}, 'w').write('ran')",))


def valid_state() -> bytes:
    return fs.encode("M", "g", "l", {"p": 1.0}, {"s": (1.0, 2.0)})


def with_payload(payload: bytes, version: int = fs.FORMAT) -> bytes:
    return fs.HEADER.pack(fs.MAGIC, version, 0, len(payload),
                          hashlib.sha256(payload).digest()) + payload


@pytest.mark.parametrize("case, data, message", [
    ("pickle", pickle.dumps({"s": 1.0}), "a Python pickle"),
    ("zeroed", bytes(300), "zeroed"),
    ("empty", b"", "0 bytes"),
    ("header only", valid_state()[:40], "shorter than its 48-byte header"),
    ("truncated", valid_state()[:-5], "truncated"),
    ("longer", valid_state() + b"x", "announces"),
    ("bit flip", valid_state()[:-3] + b"X" + valid_state()[-2:], "SHA-256"),
    ("version", with_payload(b"{}", 2), "version 2"),
    ("not json", with_payload(b"{\"model\": "), "not valid JSON"),
    ("nan constant", with_payload(b'{"a": NaN}'), "not valid JSON"),
    ("fields", with_payload(b'{"model": 1}'), "top-level fields"),
])
def test_damaged_or_foreign_bytes_are_refused_with_one_line(case, data, message):
    with pytest.raises(fs.StateError, match=message) as info:
        fs.read_payload(data)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("node, message", [
    (["r", "os.system", {}], "not a record type"),
    (["r", fs.record_name(Point), {"x": ["f", "0" * 16]}], "has the fields"),
    (["f", "zz" * 8], "malformed"), (["f", 1.5], "malformed"), (["i", 1.5], "malformed"),
    (["i", True], "malformed"), (["b", 1], "malformed"), (["q", 1], "malformed"),
    ("text", "not a tagged value"), (["t", {"a": 1}], "malformed"),
    (["l", [["l", [["l", [["l", [["n"]]]]]]]]], None),
])
def test_the_decoder_builds_only_allowed_types(node, message):
    if message is None:  # nesting within the limit decodes
        assert fs.decode_value(node, "s", RECORDS) == [[[[None]]]]
        return
    with pytest.raises(fs.StateError, match=message):
        fs.decode_value(node, "s", RECORDS)


def test_deep_nesting_is_refused_not_a_recursion_error():
    node = ["n"]
    for _ in range(fs.MAX_DEPTH + 5):
        node = ["t", [node]]
    with pytest.raises(fs.StateError, match="nested deeper"):
        fs.decode_value(node, "s", RECORDS)


# ----- through fmpy: the FMU refuses a bad state and survives ----------------------------
def refused(inst, data: bytes) -> str:
    """setFMUstate(deSerializeFMUstate(data)) fails; return the log's last line."""
    state = inst.slave.deSerializeFMUstate(data)  # never fails: the check is in setFMUstate
    with pytest.raises(FMICallException) as info:
        inst.slave.setFMUstate(state)
    inst.slave.freeFMUstate(state)
    assert info.value.status >= 3
    return inst.log_text().strip().splitlines()[-1]


def test_a_crafted_pickle_is_refused_and_its_code_does_not_run(toy_integrator_fmu, tmp_path):
    marker = tmp_path / "ran.txt"
    Evil.marker = marker
    payload = pickle.dumps(Evil())
    with instance(toy_integrator_fmu, tmp_path) as inst:
        inst.init(x0=0.5)
        run(inst, 0.0, 3, 0.01, u=wobble)
        before = inst.get("x")
        line = refused(inst, payload)
        assert "FMU state refused" in line and "pickle" in line
        assert inst.get("x") == before  # nothing of it was applied
        run(inst, 0.03, 2, 0.01, u=wobble)  # and the instance is usable... as pythonfmu allows
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["zeroed", "truncated", "empty", "flipped"])
def test_a_damaged_state_is_an_error_status_not_a_crash(toy_integrator_fmu, tmp_path, damage):
    with instance(toy_integrator_fmu, tmp_path) as inst:
        inst.init(x0=0.5)
        run(inst, 0.0, 3, 0.01, u=wobble)
        state = inst.slave.getFMUstate()
        data = inst.slave.serializeFMUstate(state)
        inst.slave.freeFMUstate(state)
        bad = {"zeroed": bytes(len(data)), "truncated": data[:len(data) // 2], "empty": b"",
               "flipped": data[:60] + bytes([data[60] ^ 1]) + data[61:]}[damage]
        line = refused(inst, bad)
        assert "FMU state refused" in line
    # leaving the with block terminated and freed the instance: no crash


def test_a_state_of_another_fmu_or_build_is_refused(toy_fmus, tmp_path):
    # same class and ports, another GUID
    other_build = build_fmu(HERE / "fmus" / "toy_integrator.py", tmp_path / "rebuilt")
    with instance(toy_fmus["toy_integrator"], tmp_path, "a") as a, \
            instance(toy_fmus["toy_source"], tmp_path, "b") as b, \
            instance(other_build, tmp_path, "c") as c:
        for inst in (a, b, c):
            inst.init()
        state = a.slave.getFMUstate()
        data = a.slave.serializeFMUstate(state)
        a.slave.freeFMUstate(state)
        assert "of a 'ToyIntegrator' FMU, not of ToySource" in refused(b, data)
        assert "written by another ToyIntegrator FMU (GUID" in refused(c, data)


def test_a_valid_looking_state_with_wrong_names_or_types_is_refused(toy_integrator_fmu,
                                                                    tmp_path):
    with instance(toy_integrator_fmu, tmp_path) as inst:
        inst.init()
        state = inst.slave.getFMUstate()
        data = inst.slave.serializeFMUstate(state)
        inst.slave.freeFMUstate(state)
        tree = json.loads(data[fs.HEADER.size:])

        def crafted(change) -> bytes:
            t = json.loads(json.dumps(tree))
            change(t)
            return with_payload(json.dumps(t).encode())

        assert "missing history" in refused(inst, crafted(lambda t: t["state"].pop("history")))
        assert "unknown evil" in refused(inst, crafted(
            lambda t: t["state"].update(evil=["n"])))
        assert "port x holds a str, not a Real" in refused(inst, crafted(
            lambda t: t["ports"].update(x=["s", "1"])))
        assert "not a record type" in refused(inst, crafted(
            lambda t: t["state"].update(history=["r", "subprocess.Popen", {}])))
        assert "x0 = 500.0 is outside" in refused(inst, crafted(
            lambda t: t["ports"].update(x0=["f", struct.pack(">d", 500.0).hex()])))


@pytest.mark.parametrize("name", ["plant", "controller", "guidance"])
def test_the_project_fmus_serialize_data_only(project_fmus, name):
    from fmi_run import SingleFmu
    from test_controller import _operating_point

    fmu = SingleFmu(project_fmus[name])
    try:
        if name == "controller":
            fmu.set(_operating_point())
        for _ in range(3):
            fmu.step(0.02)
        state = fmu.fmu.getFMUstate()
        data = fmu.fmu.serializeFMUstate(state)
        fmu.fmu.freeFMUstate(state)
        tree = fs.read_payload(data)
        assert tree["guid"] == fmu.md.guid
        assert set(tree["state"]) and b"pickle" not in data
        fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(data))
    finally:
        fmu.close()


def test_a_plant_state_of_other_parameters_continues_as_its_own_vehicle(plant_fmu):
    from fmi_run import SingleFmu

    perturbed = SingleFmu(plant_fmu, {"k_thrust": 0.95})
    nominal = SingleFmu(plant_fmu)
    try:
        for _ in range(5):
            perturbed.step(0.02)
        state = perturbed.fmu.getFMUstate()
        data = perturbed.fmu.serializeFMUstate(state)
        perturbed.fmu.freeFMUstate(state)
        nominal.fmu.setFMUstate(nominal.fmu.deSerializeFMUstate(data))
        nominal.t = perturbed.t
        for _ in range(20):
            perturbed.step(0.02)
            nominal.step(0.02)
        names = ("V", "h", "gamma", "eta1", "k_thrust")
        assert nominal.get(*names) == perturbed.get(*names)
    finally:
        perturbed.close()
        nominal.close()


# ----- the project's system: bit-exact resume, and the two accepted mismatches ---------
def test_the_guided_system_resumes_bit_exactly_and_refuses_other_runs(project_fmus, tmp_path):
    from studies import build as build_fmus
    import numpy as np

    import orchestrator
    from orchestrator.errors import CheckpointError

    ssp = build_fmus.write_system_file(tmp_path, project_fmus)
    full = orchestrator.simulate(ssp, parameter_set="guided", stop=0.6, checkpoint_at=0.3,
                                 out=tmp_path / "full")
    checkpoint = full.attrs["run"]["checkpoints"][0]
    resumed = orchestrator.simulate(ssp, parameter_set="guided", stop=0.6,
                                    resume_from=checkpoint)
    tail = full[full["time"] >= resumed["time"].iloc[0]].reset_index(drop=True)
    assert len(resumed) == len(tail) == 16
    for column in full.columns:
        assert np.array_equal(resumed[column].to_numpy(), tail[column].to_numpy(),
                              equal_nan=column.startswith("guidance.")), column
    with pytest.raises(CheckpointError, match="parameter set 'guided', this run uses 'unguided'"):
        orchestrator.simulate(ssp, parameter_set="unguided", stop=0.6, resume_from=checkpoint)
    with pytest.raises(CheckpointError, match="plant.k_thrust unset in the checkpoint, = 0.95"):
        orchestrator.simulate(ssp, parameter_set="guided", stop=0.6, resume_from=checkpoint,
                              set={"plant.k_thrust": 0.95})


def test_mutated_states_are_applied_or_refused_never_another_exception():
    """A few hundred seeded mutations of a valid state (digest forged to match) into a
    live PortSlave in this process: FmuError or success, nothing else."""
    import random
    import sys

    sys.path.insert(0, str(HERE / "fmus"))
    try:
        from toy_integrator import ToyIntegrator
    finally:
        sys.path.pop(0)
    from fmus.framework.slave import FmuError, FmuState

    slave = ToyIntegrator(instance_name="fuzz")
    slave.setup()
    slave.compute_outputs()
    data = slave._get_fmu_state().data
    tree = json.loads(data[fs.HEADER.size:])
    rng = random.Random(11)
    junk = [["f", "7ff8000000000001"], ["i", -1], ["b", True], ["n"], ["s", "x"], ["t", []],
            ["l", [["n"]]], ["r", "x.Y", {}], ["q"], [], "s", 3, None, {"a": 1}, ["f", "12"]]
    outcomes = {"applied": 0, "refused": 0}
    for _ in range(300):
        t = json.loads(json.dumps(tree))
        section = rng.choice(["ports", "state", "top"])
        if section == "top":
            t[rng.choice(list(t))] = rng.choice(junk)
        else:
            t[section][rng.choice(list(t[section]))] = rng.choice(junk)
        payload = json.dumps(t).encode()
        blob = fs.HEADER.pack(fs.MAGIC, fs.FORMAT, 0, len(payload),
                              hashlib.sha256(payload).digest()) + payload
        state = ToyIntegrator._fmu_state_from_bytes(blob)
        assert isinstance(state, FmuState)
        try:
            slave._set_fmu_state(state)
            outcomes["applied"] += 1
        except FmuError as e:
            assert "\n" not in str(e) and str(e).startswith("FMU state refused")
            outcomes["refused"] += 1
        slave._set_fmu_state(ToyIntegrator._fmu_state_from_bytes(data))  # back to valid
    assert outcomes["refused"] > 200 and slave.history == [0.0]


# ----- fuzz (issue 21): mutated states of the project's specs, in this process ----------------
def live_slaves() -> dict:
    """A PortSlave of each project spec, initialised and stepped a few times (the
    state then holds evaluations and estimates, not only start values)."""
    from fmus.framework.slave import spec_slave
    from hypersonic.components.controller import Controller
    from hypersonic.components.guidance import Guidance
    from hypersonic.components.plant import Plant

    slaves = {}
    for spec in (Plant, Controller, Guidance):
        slave = spec_slave(spec)(instance_name="fuzz")
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        for k in range(3):
            assert slave.do_step(0.02 * k, 0.02)
        slaves[spec.__name__] = slave
    return slaves


def test_every_record_type_a_live_state_holds_is_declared():
    """A record type found only in the live state (PortBehaviour._state_records) is
    refused once a restored state held something else there: the valid state
    could then not be restored (the slow fuzzer's finding). Each project spec
    declares them all (Component.state_records)."""
    for name, slave in live_slaves().items():
        declared = {fs.record_name(t) for t in slave.state_records}
        assert set(slave._state_records()) == declared, name


def test_a_valid_state_restores_after_a_state_that_held_no_record():
    slave = live_slaves()["Guidance"]
    cls = type(slave)
    valid = slave._get_fmu_state().data
    slave.evaluation = None   # as an accepted state without the record leaves it
    slave._set_fmu_state(cls._fmu_state_from_bytes(valid))
    assert slave._get_fmu_state().data == valid


SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -0.0, 5e-324]
NODES = [["i", 1], ["i", 2**62], ["b", True], ["n"], ["s", "x"], ["t", []], ["l", []],
         ["f", "zz"], ["r", "builtins.object", {}], [], "f", None]


def nodes_of(node, path=()):
    """(path, node) of every tagged value in a tree, children before parents."""
    if isinstance(node, list) and node and node[0] in ("t", "l") and len(node) == 2 \
            and isinstance(node[1], list):
        for i, child in enumerate(node[1]):
            yield from nodes_of(child, path + (1, i))
    elif isinstance(node, list) and node and node[0] == "r" and len(node) == 3:
        for name, child in node[2].items():
            yield from nodes_of(child, path + (2, name))
    yield path, node


def replace_at(node, path, new):
    if not path:
        return new
    node[path[0]][path[1]] = replace_at(node[path[0]][path[1]], path[2:], new)
    return node


def mutation(tree: dict, data) -> None:
    """One change to a state's tree, drawn with hypothesis' data.draw."""
    section = data.draw(st.sampled_from(["ports", "state"]))
    name = data.draw(st.sampled_from(sorted(tree[section])))
    places = list(nodes_of(tree[section][name]))
    path, node = data.draw(st.sampled_from(places))
    how = data.draw(st.sampled_from(["special", "node", "shorter", "longer", "retag"]))
    if how == "special":
        new = ["f", struct.pack(">d", data.draw(st.sampled_from(SPECIAL))).hex()]
    elif how == "node":
        new = data.draw(st.sampled_from(NODES))
    elif how in ("shorter", "longer") and node and node[0] in ("t", "l") and len(node) == 2:
        items = list(node[1])
        new = [node[0], items[:-1] if how == "shorter" else items + items[-1:]]
    elif node and node[0] in ("t", "l", "r"):
        new = ["l" if node[0] == "t" else "t", list(node[2].values()) if node[0] == "r"
               else node[1]]
    else:
        new = ["f", struct.pack(">d", math.nan).hex()]
    tree[section][name] = replace_at(tree[section][name], path, new)


def checked_floats_are_finite(slave) -> None:
    """What an applied state leaves: finite inputs, parameters and checked state values."""
    for port in slave.PORTS:
        value = slave.__dict__[port.name]
        if port.causality in ("input", "parameter") and type(value) is float:
            assert math.isfinite(value), port.name
    for name in slave.state_names:
        if name not in slave.nonfinite_state:
            fs.check_finite(name, slave._state_value(name))


def state_fuzz(examples: int):
    from hypothesis import HealthCheck, given, settings

    slaves, initial = {}, {}

    @settings(max_examples=examples, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(data=st.data())
    def check(data):
        from fmus.framework.slave import FmuError

        if not slaves:
            slaves.update(live_slaves())
            initial.update((n, s._get_fmu_state().data) for n, s in slaves.items())
        name = data.draw(st.sampled_from(sorted(slaves)))
        slave = slaves[name]
        cls = type(slave)
        # every example from the same state, whatever the one before left (a failed
        # example's replay must draw what it drew: hypothesis checks it)
        valid = initial[name]
        slave._set_fmu_state(cls._fmu_state_from_bytes(valid))
        tree = fs.read_payload(valid)
        for _ in range(data.draw(st.integers(1, 3))):
            mutation(tree, data)
        payload = json.dumps(tree).encode()
        blob = fs.HEADER.pack(fs.MAGIC, fs.FORMAT, 0, len(payload),
                              hashlib.sha256(payload).digest()) + payload
        if data.draw(st.booleans()):  # and a flipped byte, the digest left as it is
            at = data.draw(st.integers(0, len(blob) - 1))
            blob = blob[:at] + bytes([blob[at] ^ data.draw(st.integers(1, 255))]) + blob[at + 1:]
        try:
            slave._set_fmu_state(cls._fmu_state_from_bytes(blob))
        except FmuError as e:
            assert "\n" not in str(e) and str(e).startswith("FMU state refused"), str(e)
        else:
            checked_floats_are_finite(slave)
            fs.read_payload(slave._get_fmu_state().data)  # and it serializes again
        slave._set_fmu_state(cls._fmu_state_from_bytes(valid))  # back to the valid state
        assert slave._get_fmu_state().data == valid
    return check


from hypothesis import strategies as st  # noqa: E402

test_mutated_states_of_the_project_specs = state_fuzz(150)
test_mutated_states_of_the_project_specs_many = pytest.mark.slow(state_fuzz(3000))
