"""The master: Gauss-Seidel and Jacobi semantics, initialisation, step multiples,
one FMI call per type per FMU per step, events, and the causality rules."""
from __future__ import annotations

import ctypes
import gc
import tracemalloc

import numpy as np
import pytest

import orchestrator
from orch_helpers import (CHAIN_LINK, boost_at, chain_components, chain_connections, edit_ssd,
                          gauss_seidel_loop, jacobi_loop, make_ssp)
from orchestrator.errors import CausalityError, WiringError
from orchestrator.master import Master, make_schedule
from orchestrator.ssp import Connection, read_ssp
from orchestrator.system import resolve


def test_gauss_seidel_follows_the_dependency_order_exactly(loop_ssp):
    frame = orchestrator.simulate(loop_ssp)
    assert frame.attrs["run"]["order"] == ["ramp", "integ", "flagger", "damper"]
    assert frame["integ.x"].tolist() == gauss_seidel_loop(100)
    # the damper's output is consistent with the integrator's output at every point
    assert np.array_equal(frame["damper.u"], -2.0 * frame["integ.x"] *
                          np.where(frame["ramp.flag"], 2.0, 1.0))


def test_jacobi_uses_the_outputs_at_the_start_of_each_step(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, algorithm="jacobi")
    assert frame.attrs["run"]["algorithm"] == "jacobi"
    assert frame["integ.x"].tolist() == jacobi_loop(100)


def test_initial_values_propagate_in_dependency_order(chain_ssp):
    frame = orchestrator.simulate(chain_ssp, stop=0.05)
    first = frame.iloc[0]
    # the damper (downstream, feedthrough) was initialised after the integrator
    assert first["integ.x"] == 100.0 and first["damper.x"] == 100.0
    assert first["damper.u"] == -200.0
    assert first["ramp.v"] == 3000.0 and first["integ.u"] == 3000.0


def test_columns_are_time_then_instance_variable(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, stop=0.1)
    assert frame.columns[0] == "time"
    assert frame["time"].tolist() == [k * 0.01 for k in range(11)]
    assert {"integ.x", "integ.n_steps", "damper.u", "damper.x", "damper.boost",
            "ramp.flag", "ramp.ticks"} <= set(frame.columns)
    assert frame["ramp.flag"].dtype == bool and frame["ramp.ticks"].dtype == np.int64


def test_step_multiple_holds_outputs_between_steps(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, step_multiples={"damper": 5})
    assert frame.attrs["run"]["components"]["damper"]["step_multiple"] == 5
    x = [1.0]
    u = -2.0 * 1.0
    for k in range(100):
        x.append(x[k] + u * 0.01)
        if k % 5 == 0:  # the damper stepped after the integrator, from fresh values
            u = -2.0 * x[k + 1] * boost_at(k + 1)
    assert frame["integ.x"].tolist() == x
    assert frame["damper.calls"].iloc[-1] == 20
    assert frame["damper.calls"].tolist()[:7] == [0, 1, 1, 1, 1, 1, 2]


def test_step_multiple_from_the_ssp(fmus, tmp_path):
    path = make_ssp(tmp_path / "m.ssp", chain_components(fmus), chain_connections(),
                    step_multiples={"damper": 10})
    frame = orchestrator.simulate(path)
    assert frame["damper.calls"].iloc[-1] == 10


def test_record_every(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, record_every=10)
    assert len(frame) == 11 and frame["time"].iloc[-1] == pytest.approx(1.0)
    assert frame["integ.x"].tolist() == gauss_seidel_loop(100)[::10]


def test_record_reads_only_what_is_recorded_and_what_the_loop_needs(loop_ssp):
    full = orchestrator.simulate(loop_ssp)
    frame = orchestrator.simulate(loop_ssp, record=["integ.x", "damper.u", "integ.u"])
    assert list(frame.columns) == ["time", "integ.x", "integ.u", "damper.u"]
    for c in frame.columns:  # the same run: the selection changes what is read, not the loop
        assert np.array_equal(frame[c], full[c]), c
    assert frame.attrs["run"]["record"] == ["integ.x", "damper.u", "integ.u"]


def test_record_with_a_watch_reads_the_watched_output(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, record=["integ.x"], stop_when="ramp.flag")
    assert frame["time"].iloc[-1] == pytest.approx(0.5)
    assert "ramp.flag" in frame.columns


@pytest.mark.parametrize("variable, message", [("integ.nope", "nope"),
                                               ("damper.c", "only outputs and connected")])
def test_record_refuses_what_cannot_be_recorded(loop_ssp, variable, message):
    with pytest.raises(orchestrator.OrchestratorError, match=message):
        orchestrator.simulate(loop_ssp, record=[variable])


def counting(function, counter, key):
    def wrapper(*args):
        counter[key] = counter.get(key, 0) + 1
        return function(*args)
    return wrapper


def test_one_call_per_type_per_fmu_per_step_and_no_allocation(loop_ssp, tmp_path):
    plan = resolve(read_ssp(loop_ssp), tmp_path)
    master = Master(plan, 0.01, tmp_path, stop=20.0)  # results preallocated: no growth
    try:
        master.load()
        calls = {}
        for name, slave in master.slaves.items():
            slave.pulls = tuple((counting(p[0], calls, (name, "get")),) + p[1:]
                                for p in slave.pulls)
            slave.pushes = tuple(p[:5] + (counting(p[5], calls, (name, "set")),) + p[6:]
                                 for p in slave.pushes)
        master.initialize()
        calls.clear()
        for _ in range(10):
            master.step()
        per_step = {k: v / 10 for k, v in calls.items()}
        # ramp: Real, Integer, Boolean outputs; integ: Real, Integer; damper: Real, Integer;
        # flagger: Boolean. Inputs: integ Real; damper Real + Boolean; flagger Boolean.
        assert per_step == {("ramp", "get"): 3, ("integ", "get"): 2, ("integ", "set"): 1,
                            ("damper", "get"): 2, ("damper", "set"): 2,
                            ("flagger", "get"): 1, ("flagger", "set"): 1}
        # the master's own allocations: with the FMI functions replaced by stubs
        # (pythonfmu's C code allocates Python objects under the caller's frame)
        def stub(*args):
            return 0

        for slave in master.slaves.values():
            slave.do_step = stub
            slave.pulls = tuple((stub,) + p[1:] for p in slave.pulls)
            slave.pushes = tuple(p[:5] + (stub,) + p[6:] for p in slave.pushes)
        master.schedule = make_schedule(master.sequence, master.h)
        for _ in range(100):
            master.step()
        gc.collect()
        tracemalloc.start()
        before = tracemalloc.take_snapshot()
        for _ in range(1000):
            master.step()
        after = tracemalloc.take_snapshot()
        tracemalloc.stop()
        grown = sum(s.size_diff for s in after.compare_to(before, "filename")
                    if "tracemalloc" not in str(s.traceback))
        top = [str(s) for s in after.compare_to(before, "lineno")[:3]]
        assert grown < 1024, f"the master kept {grown} bytes more after 1000 steps: {top}"
    finally:
        master.close()


# ----- events -------------------------------------------------------------------------
def test_stop_when_a_boolean_becomes_true(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, stop_when="ramp.flag")
    assert frame["time"].iloc[-1] == pytest.approx(0.5)
    assert frame["ramp.flag"].iloc[-1] and not frame["ramp.flag"].iloc[-2]
    [event] = frame.attrs["events"]
    assert event["variable"] == "ramp.flag" and event["time"] == pytest.approx(0.5)
    assert event["stopped"] and frame.attrs["run"]["stopped_by"] == event


def test_keep_going_notes_the_event_and_continues(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, stop_when=["ramp.flag"], keep_going=True)
    assert frame["time"].iloc[-1] == pytest.approx(1.0)
    assert [e["time"] for e in frame.attrs["events"]] == [pytest.approx(0.5)]
    assert not frame.attrs["events"][0]["stopped"]


def test_on_event_hook_decides(loop_ssp):
    seen = []

    def hook(event, master):
        seen.append((event.variable, master.time))
        return True  # stop

    frame = orchestrator.simulate(loop_ssp, stop_when="flagger.boost", keep_going=True,
                                  on_event=hook)
    assert seen == [("flagger.boost", pytest.approx(0.5))]
    assert frame["time"].iloc[-1] == pytest.approx(0.5)


def test_only_boolean_or_integer_outputs_can_be_watched(loop_ssp):
    with pytest.raises(WiringError, match="integ.x"):
        orchestrator.simulate(loop_ssp, stop_when="integ.x")


# ----- parameters and causality --------------------------------------------------------
def test_set_overrides_the_parameter_set(loop_ssp):
    frame = orchestrator.simulate(loop_ssp, set={"damper.c": "3", "integ.x0": 2.0})
    assert frame["integ.x"].tolist() == gauss_seidel_loop(100, x0=2.0, c=3.0)
    assert frame.attrs["run"]["parameters"]["damper.c"] == 3.0


def test_setting_an_unconnected_input_gives_its_start_value(fmus, tmp_path):
    components = {"integ": fmus["integrator"], "damper": fmus["damper"]}
    path = make_ssp(tmp_path / "u.ssp", components, parameters={"integ.x0": 1.0})
    frame = orchestrator.simulate(path, stop=0.1, set={"damper.boost": "true"})
    assert frame.attrs["run"]["unconnected_inputs"] == ["damper.boost"]
    assert frame["damper.u"].iloc[0] == -2.0  # c = 1, boosted


@pytest.mark.parametrize("key, value, message", [
    ("integ.x", "1", r"integ\.x.*output"),
    ("damper.u", "1", r"damper\.u.*output"),
    ("damper.nope", "1", r"damper has no variable 'nope'"),
    ("nobody.c", "1", r"no component named 'nobody'"),
    ("damper.c", "abc", r"'abc' is not a Real"),
    ("damper.boost", "maybe", r"'maybe' is not a Boolean"),
])
def test_writes_that_break_the_rules_are_refused(loop_ssp, key, value, message):
    with pytest.raises((CausalityError, WiringError), match=message):
        orchestrator.simulate(loop_ssp, set={key: value})


def test_connection_into_an_output_is_refused(chain_ssp, tmp_path):
    path = edit_ssd(chain_ssp, tmp_path / "c.ssp", CHAIN_LINK,
                    CHAIN_LINK.replace('endConnector="x"', 'endConnector="u"'))
    with pytest.raises(WiringError) as e:
        orchestrator.simulate(path)
    assert "integ.x -> damper.u: damper.u is an output, not an input" in str(e.value)
    assert (e.value.component, e.value.variable) == ("damper", "u")


def test_an_input_fed_twice_is_refused(chain_ssp, tmp_path):
    twice = f"<ssd:Connection {CHAIN_LINK} />\n    <ssd:Connection {CHAIN_LINK} />"
    path = edit_ssd(chain_ssp, tmp_path / "t.ssp", f"<ssd:Connection {CHAIN_LINK} />", twice)
    with pytest.raises(WiringError, match="damper.x is fed twice"):
        orchestrator.simulate(path)


def test_write_ssp_refuses_what_the_master_would_refuse(fmus, tmp_path):
    with pytest.raises(WiringError, match="damper.u is an output"):
        make_ssp(tmp_path / "w.ssp", chain_components(fmus),
                 chain_connections() + [Connection("ramp", "v", "damper", "u")])


def test_inputs_take_their_connections_value_and_transform(fmus, tmp_path):
    connections = chain_connections()
    connections[0] = Connection("ramp", "v", "integ", "u", factor=0.5, offset=1.0)
    path = make_ssp(tmp_path / "t.ssp", chain_components(fmus), connections,
                    {"ramp.offset": 4.0, "integ.x0": 0.0})
    frame = orchestrator.simulate(path, stop=0.1)
    assert np.array_equal(frame["integ.u"], frame["ramp.v"] * 0.5 + 1.0)
    assert np.array_equal(frame["damper.x"], frame["integ.x"])
    assert np.array_equal(frame["damper.boost"], frame["ramp.flag"])
    # Gauss-Seidel: the integrator steps after the ramp and sees its output at t = 0.01
    assert frame["integ.x"].iloc[1] == ((4.0 + 1.0 * 0.01) * 0.5 + 1.0) * 0.01


def test_one_frozen_options_value_runs_as_the_keywords_do(loop_ssp):
    """simulate(ssp, options=Options(...)) is the keyword call; keywords given
    beside it replace its fields, and the value cannot be changed in place."""
    import dataclasses
    options = orchestrator.Options(stop=1.0, step=0.1, record_every=2)
    by_keywords = orchestrator.simulate(loop_ssp, stop=1.0, step=0.1, record_every=2)
    assert orchestrator.simulate(loop_ssp, options=options).equals(by_keywords)
    assert len(orchestrator.simulate(loop_ssp, options=options, record_every=1)) \
        > len(by_keywords)
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.stop = 2.0
    with pytest.raises(TypeError):
        orchestrator.simulate(loop_ssp, options=options, stpo=1.0)


def test_a_pythonfmu_fmus_per_step_calls_keep_the_gil_and_others_release_it(loop_ssp, tmp_path):
    """pythonfmu FMUs run their Python code in the calling thread: their per-step
    calls go through ctypes.PyDLL (the GIL kept, about 2 us a call saved); an FMU
    without pythonfmu's marker keeps CDLL, which releases the GIL for threads of
    its own (orchestrator/slave.per_step_library)."""
    from orchestrator.slave import per_step_library

    keeps_gil = ctypes._FUNCFLAG_PYTHONAPI
    plan = resolve(read_ssp(loop_ssp), tmp_path)
    master = Master(plan, 0.01, tmp_path, stop=1.0)
    try:
        master.load()
        master.initialize()
        for slave in master.slaves.values():
            assert slave.embeds_python
            for function in (*slave.get.values(), *slave.set.values()):
                assert function._flags_ & keeps_gil
            master.step()
        dll = next(iter(master.slaves.values())).fmu.dll
        released = per_step_library(dll, embeds_python=False)
        assert not released.fmi2GetReal._flags_ & keeps_gil
        assert per_step_library(dll, embeds_python=True).fmi2GetReal._flags_ & keeps_gil
    finally:
        master.close()
