"""The stepping master: fixed communication step, Gauss-Seidel, Jacobi or another algorithm.

Data layout: every value the master moves lives in one numpy array per FMI
type (Real: float64; Integer, Boolean: int32 as fmi2Integer/fmi2Boolean).
Each FMU's outputs occupy one contiguous slice of it, and so do its connected
inputs; fmi2GetXXX writes straight into the output slice, np.take copies the
connected outputs into the input slice, fmi2SetXXX reads from it. Per step
and per FMU that is one get and one set call per type in use, one doStep, and
no allocation (an FMI 3.0 slave, slave.Slave3, does the same with the fmi3
functions, its Booleans through a C-bool buffer of their own). A results row
is a copy of the output slices (an input's column is derived afterwards from
its connection: its value at t is the source's at t).

Time: t_k = start + k * step (never accumulated), so that a run resumed from
a checkpoint computes the same times as the run it continues.

The algorithm (orchestrator.algorithms: Gauss-Seidel, Jacobi, or one
registered there) gives the order the components step in, and steps the due
slaves of each communication step in one call: Gauss-Seidel in `plan.order`
(producers before the components whose outputs depend directly on them), each
setting its inputs from the newest outputs just before its doStep; Jacobi every
input from the outputs at t_k, all step, then all outputs are read. A component
with step multiple m steps at every m-th communication point, over m steps; in
between its outputs hold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from . import algorithms
from .errors import OrchestratorError, WiringError
from .interrupt import Flag
from .results import CHUNK, ResultBuffer
from .slave import FMI_FATAL, NP_TYPES, Slave, Transfer, open_slave
from .system import Plan

TYPES = ("Real", "Integer", "Boolean")


@dataclass
class Event:
    """Something the master noticed: a watched variable became true."""
    time: float
    variable: str
    kind: str = "became true"
    stopped: bool = False

    def as_dict(self) -> dict:
        return {"time": self.time, "variable": self.variable, "kind": self.kind,
                "stopped": self.stopped}


@dataclass
class Watch:
    variable: str
    array: np.ndarray
    index: int
    stop: bool
    last: bool = False


class StopRun(Exception):
    """Raised by an on_event hook to end the run at the current time."""


class Master:
    def __init__(self, plan: Plan, step: float, workdir: Path, start: float = 0.0,
                 stop: float | None = None, algorithm="gauss-seidel", record_every: int = 1,
                 record: Iterable[str] | None = None):
        if not (step > 0 and math.isfinite(step)):
            raise OrchestratorError(f"communication step {step} must be positive")
        self.plan = plan
        self.h = float(step)
        self.start = float(start)
        self.stop = stop
        self.algorithm = algorithms.get(algorithm)  # a name of algorithms.REGISTRY, or one
        self.workdir = Path(workdir)
        self.record_every = int(record_every)
        self.record = None if record is None else set(record)
        self.k = 0
        self.slaves: dict[str, Slave] = {}
        self.events: list[Event] = []
        self.watches: list[Watch] = []
        self.on_event: Callable[[Event, "Master"], object] | None = None
        self.checkpoint_steps: dict[int, Path] = {}
        self.checkpoints_written: list[Path] = []
        self.stopped_by: Event | None = None
        self.initialized = False
        self.interrupted = Flag()  # set by SIGINT during simulate() (orchestrator.interrupt)
        self.sink = None  # a results.ResultStream: the rows go to disk as the run goes
        self.keep_results = True  # with a sink: False drops the rows written (bounded memory)

    # ----- time -----------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.start + self.k * self.h

    def steps_to(self, t: float) -> int:
        """Index of the communication point at time t (rounding up past 1e-9 steps)."""
        return max(0, math.ceil((t - self.start) / self.h - 1e-9))

    # ----- loading and layout ------------------------------------------------------------
    def load(self) -> None:
        """Instantiate every FMU (one at a time) and lay out the value arrays."""
        for name, component in self.plan.components.items():
            slave = open_slave(name, component.fmu_path, component.interface,
                               self.workdir)
            slave.step_multiple = component.step_multiple
            self.slaves[name] = slave
        self.layout()
        self.sequence = [self.slaves[n]
                         for n in algorithms.check_order(self.algorithm, self.plan)]
        self.advance = self.algorithm.step  # bound once: the loop calls it every step
        self.schedule = make_schedule(self.sequence, self.h)
        self.period = len(self.schedule)

    def layout(self) -> None:
        """One array per type: the outputs read first (recorded), then connected inputs.

        Outputs read: all, or with `record` the recorded ones, the sources of the
        recorded inputs and of every connection (the loop needs them)."""
        fed = {c.end: c for c in self.plan.connections}
        self.reads = self.outputs_to_read(fed)
        outputs = {name: self.ports(name, "output", fed) for name in self.plan.components}
        inputs = {name: self.ports(name, "input", fed) for name in self.plan.components}
        names = {t: [] for t in TYPES}
        append_names(names, outputs)
        self.output_names = {t: list(names[t]) for t in TYPES}
        append_names(names, inputs)
        self.names = names
        self.arrays = {t: np.zeros(len(names[t]), dtype=NP_TYPES[t]) for t in TYPES}
        self.index = {t: {n: i for i, n in enumerate(names[t])} for t in TYPES}
        # results record the outputs (the first slots of each array); an input's
        # column is its connection's value at the same time
        self.recorded = {t: self.arrays[t][:len(self.output_names[t])] for t in TYPES}
        self.input_columns = {c.end: (c.start, c.factor, c.offset)
                              for c in self.plan.connections
                              if self.record is None or c.end in self.record}
        for name, slave in self.slaves.items():
            slave.outputs = [self.transfer(kind, name, vs) for kind, vs in outputs[name]]
            slave.inputs = [self.input_transfer(kind, name, vs, fed) for kind, vs in inputs[name]]
            slave.bind(self.arrays)

    def outputs_to_read(self, fed: dict) -> set[str] | None:
        """None (every output), or the outputs `record` and the connections need."""
        if self.record is None:
            return None
        reads = {c.start for c in self.plan.connections}
        for variable in sorted(self.record):
            instance, v = self.plan.variable(variable)
            if v.causality == "output":
                reads.add(variable)
            elif variable in fed:
                reads.add(fed[variable].start)
            else:
                raise WiringError(f"cannot record {variable}: only outputs and connected "
                                  f"inputs are recorded (it is a {v.causality} {v.type})",
                                  instance, v.name)
        return reads

    def ports(self, name: str, causality: str, fed: dict) -> list[tuple[str, list]]:
        """(type, variables) of a component's outputs read, or of its connected inputs."""
        interface = self.plan.components[name].interface
        reads = self.reads
        result = []
        for kind in TYPES:
            vs = [v for v in interface.of_causality(causality) if v.transport == kind
                  and (f"{name}.{v.name}" in fed if causality != "output" else
                       reads is None or f"{name}.{v.name}" in reads)]
            if vs:
                result.append((kind, vs))
        return result

    def input_transfer(self, kind: str, name: str, variables, fed: dict) -> Transfer:
        t = self.transfer(kind, name, variables)
        links = [fed[f"{name}.{v.name}"] for v in variables]
        t.sources = np.array([self.index[kind][c.start] for c in links], dtype=np.intp)
        if kind == "Real" and any(c.factor != 1.0 or c.offset != 0.0 for c in links):
            t.factor = np.array([c.factor for c in links])
            t.offset = np.array([c.offset for c in links])
        return t

    def transfer(self, kind: str, name: str, variables) -> Transfer:
        first = self.index[kind][f"{name}.{variables[0].name}"]
        return Transfer(kind, [v.value_reference for v in variables], self.arrays[kind], first,
                        [v.name for v in variables])

    # ----- watching ------------------------------------------------------------------
    def watch(self, variable: str, stop: bool = True) -> None:
        """Report (and by default stop at) the first time `variable` becomes true."""
        instance, v = self.plan.variable(variable)
        if v.causality != "output" or v.transport not in ("Boolean", "Integer"):
            raise WiringError(f"cannot watch {variable}: only Boolean or Integer outputs "
                              f"can be watched (it is a {v.causality} {v.type})", instance, v.name)
        if variable not in self.index[v.transport]:
            raise WiringError(f"cannot watch {variable}: it is not read (add it to the "
                              "recorded variables)", instance, v.name)
        self.watches.append(Watch(variable, self.arrays[v.transport],
                                  self.index[v.transport][variable], stop))

    def check_watches(self) -> bool:
        """Record events; return True when the run must stop."""
        stop = False
        for w in self.watches:
            value = bool(w.array[w.index])
            if value and not w.last:
                event = Event(self.time, w.variable, stopped=w.stop)
                self.events.append(event)
                try:
                    if self.on_event is not None and self.on_event(event, self):
                        event.stopped = True
                except StopRun:
                    event.stopped = True
                if event.stopped:
                    stop = True
                    self.stopped_by = event
            w.last = value
        return stop

    # ----- initialisation ------------------------------------------------------------
    def initialize(self) -> None:
        """Parameters, then initialisation in dependency order (see module doc)."""
        t0 = self.start
        for name, slave in self.slaves.items():
            slave.setup(t0, self.stop)
            values = self.plan.parameters.get(name, {})
            before = {k: v for k, v in values.items()
                      if slave.interface.variables[k].causality != "input"}
            slave.write(before, t0)
        for name, slave in self.slaves.items():
            slave.call("enterInitializationMode", t0)
            values = self.plan.parameters.get(name, {})
            slave.write({k: v for k, v in values.items()
                         if slave.interface.variables[k].causality == "input"}, t0)
        for slave in self.slaves.values():
            slave.pull(t0)
        for name in self.plan.order:
            slave = self.slaves[name]
            slave.push(t0)
            slave.call("exitInitializationMode", t0)
            slave.pull(t0)
        for slave in self.slaves.values():
            slave.fill_inputs()
        self.initialized = True
        rows = CHUNK if self.stop is None else self.steps_to(self.stop) // self.record_every + 2
        if self.sink is not None and not self.keep_results:
            rows = stream_rows(sum(len(n) for n in self.output_names.values()))
        self.buffer = ResultBuffer(self.output_names, min(max(rows, 16), 1 << 20), self.sink,
                                   self.keep_results)
        self.buffer.append(self.time, self.recorded)
        for w in self.watches:
            w.last = False
        self.check_watches()

    # ----- stepping ------------------------------------------------------------------
    def step(self) -> bool:
        """One communication step. Returns False when an event stopped the run."""
        k = self.k
        t = self.start + k * self.h
        self.advance(self.schedule[k % self.period], t)
        self.k = k = k + 1
        if k % self.record_every == 0:
            self.buffer.append(self.start + k * self.h, self.recorded)
        if self.k in self.checkpoint_steps:
            from .checkpoint import save_checkpoint
            self.checkpoints_written.append(save_checkpoint(self, self.checkpoint_steps[self.k]))
        if self.watches and self.check_watches():
            return False
        return True

    def run_until(self, stop: float, progress=None) -> None:
        """Step until the communication point at `stop` (or an event)."""
        end = self.steps_to(stop)
        total = max(1, end - self.k)
        first = self.k
        step = self.step
        interrupted = self.interrupted
        while self.k < end:
            if not step():
                break
            if interrupted.set:  # between steps, outside every FMU call
                interrupted.check(self.time)
            if progress is not None and (self.k & 255) == 0:
                progress.update((self.k - first) / total, self.time)
        if progress is not None:
            progress.update((self.k - first) / total, self.time)

    # ----- results and cleanup ---------------------------------------------------------
    def columns(self) -> list[str]:
        """Column order: per component, its outputs then its connected inputs (with
        `record`: those recorded)."""
        order = []
        recorded = {n for t in TYPES for n in self.output_names[t]} | set(self.input_columns)
        if self.record is not None:
            recorded &= self.record
        for name, component in self.plan.components.items():
            for v in component.interface.outputs + component.interface.inputs:
                q = f"{name}.{v.name}"
                if q in recorded:
                    order.append(q)
        return order

    def results(self):
        """The results as a DataFrame: time, then every output and connected input."""
        if not self.initialized:
            return None
        return self.buffer.frame(self.columns(), self.input_columns)

    def close(self) -> None:
        """Terminate and free every instance the FMI standard lets us (Slave.close):
        none of an FMU one of whose instances returned fatal, the others alike."""
        fatal = {s.interface.guid for s in self.slaves.values() if s.worst >= FMI_FATAL}
        for slave in self.slaves.values():
            slave.close(poisoned=slave.interface.guid in fatal)


# Bytes of one chunk of a streamed run's results (chosen): a few MB keep the
# Parquet row groups large enough to compress well and the memory small.
STREAM_CHUNK_BYTES = 4 << 20


def stream_rows(columns: int) -> int:
    """Rows of a streamed run's buffer: STREAM_CHUNK_BYTES of recorded values, at most
    CHUNK rows."""
    return max(256, min(CHUNK, STREAM_CHUNK_BYTES // (8 * (columns + 1))))


def append_names(names: dict[str, list[str]], ports: dict[str, list[tuple[str, list]]]) -> None:
    for name, by_type in ports.items():
        for kind, variables in by_type:
            names[kind] += [f"{name}.{v.name}" for v in variables]


def make_schedule(sequence: list[Slave], h: float) -> list[tuple[tuple, ...]]:
    """Which slaves step at each phase k mod L (L: the least common step multiple),
    in the sequence's order, each as the entry the algorithm's step takes
    (algorithms.DUE names its fields)."""
    period = 1
    for slave in sequence:
        period = math.lcm(period, slave.step_multiple)
    if period > 100_000:
        raise OrchestratorError(f"step multiples {[s.step_multiple for s in sequence]} "
                                "have a least common multiple above 100000")
    return [tuple((s, s.step_multiple * h, s.push, s.do_step, s.instance, s.pull)
                  for s in sequence if phase % s.step_multiple == 0)
            for phase in range(period)]

