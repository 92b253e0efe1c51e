"""The closed loop as a diagram of components, stepped in one process (no FMI).

In the manner of Drake's Diagram: the same Component instances the FMUs wrap
(hypersonic.components.plant, controller, guidance, hedging), wired output to
input by port name and stepped on the master's schedule, so that a run is the
co-simulation's (orchestrator.master on the FMUs of those specs) bit for bit by
construction: the same Python methods of the same objects on the same doubles
in the same order. What the FMI layer does is mirrored here and nothing else:

* connections (`connections`): every input takes the output of the same name
  of exactly one other component (the rule of orchestrator.wiring, which
  writes the SSP's list; tests/test_loop.py checks that both lists agree);
* the order (`stepping_order`): producers before the components with an output
  that depends directly on the input they feed; ties in declaration order
  (orchestrator.graph.gauss_seidel_order's rule, for a loop without cycles);
* the adapter (fmus.framework.slave.PortSlave): initialisation runs setup()
  and compute_outputs() when outputs are read after a set, then once more at
  exitInitializationMode with the inputs set in the stepping order; after it,
  a feedthrough component that had its inputs set calls prepare_step() before
  step(); the outputs in `held_by_consumers` are tracked as `last_read` (at
  every read) and `held` (at every set); a Real input that is not finite is
  refused (ComponentError) before a step; a step returning False is refused;
* the master's schedule: Gauss-Seidel sets each component's inputs from the
  newest outputs just before its step; Jacobi sets every input from the
  outputs at t_k, then steps all (in declaration order); times are
  t_k = start + k * step, never accumulated.

A value copied from an output to an input is converted as the FMI call
converts it (a Real input receives a float, as fmi2SetReal gives it).

Diagram.run records any outputs, and connected inputs as their connection's
value at the same time (as the master records them).
"""
from __future__ import annotations

import math
from operator import itemgetter
from typing import NamedTuple

from .base import ComponentError
from .ports import PYTHON_TYPES, inputs, names, outputs


class Connection(NamedTuple):
    """An output of one component feeding the input of the same name of another."""
    source: str
    destination: str
    name: str

    @property
    def start(self) -> str:
        return f"{self.source}.{self.name}"

    @property
    def end(self) -> str:
        return f"{self.destination}.{self.name}"


def connections(components: dict) -> list[Connection]:
    """The connections of the components ({instance: spec or instance}), by port
    name: in declaration order of the destinations and of their inputs; an input
    nobody produces stays unconnected (its start value); two producers of one
    name are refused."""
    producers: dict[str, list[str]] = {}
    for instance, spec in components.items():
        for port in outputs(spec.PORTS):
            producers.setdefault(port.name, []).append(instance)
    found = []
    for instance, spec in components.items():
        for port in inputs(spec.PORTS):
            sources = [p for p in producers.get(port.name, ()) if p != instance]
            if len(sources) > 1:
                raise ValueError(f"input {instance}.{port.name} is ambiguous: it could come "
                                 f"from " + " and ".join(f"{s}.{port.name}" for s in sources))
            if sources:
                found.append(Connection(sources[0], instance, port.name))
    return found


def feedthrough_inputs(spec) -> set[str]:
    """The inputs some output of the spec depends on directly (depends_on None: all)."""
    every = set(names(inputs(spec.PORTS)))
    found = set()
    for port in outputs(spec.PORTS):
        found |= every if port.depends_on is None else set(port.depends_on)
    return found


def stepping_order(components: dict, wiring: list[Connection]) -> list[str]:
    """The Gauss-Seidel order: a component steps after the producers of the inputs
    its outputs depend on directly; ties keep the declaration order. A loop of
    such dependencies between components is refused (the master would break it
    in declaration order; none of our loops has one)."""
    declared = list(components)
    direct = {n: feedthrough_inputs(s) for n, s in components.items()}
    after = {n: set() for n in declared}
    for c in wiring:
        if c.name in direct[c.destination]:
            after[c.destination].add(c.source)
    order: list[str] = []
    while len(order) < len(declared):
        ready = [n for n in declared if n not in order and after[n] <= set(order)]
        if not ready:
            raise ValueError("the components' direct dependencies form a loop: "
                             + ", ".join(n for n in declared if n not in order))
        order.append(ready[0])
    return order


def _reader(keys):
    """A function of a dict returning the tuple of its values at keys."""
    keys = tuple(keys)
    if len(keys) == 1:
        key = keys[0]
        return lambda d: (d[key],)
    return itemgetter(*keys)


class Block:
    """One component in the diagram and the adapter's bookkeeping of it."""

    def __init__(self, name: str, component):
        self.name = name
        self.component = component
        self.d = component.__dict__
        ports = component.PORTS
        self.real_inputs = tuple(p.name for p in inputs(ports) if p.type == "Real")
        self.feedthrough = bool(inputs(ports)) and any(
            p.depends_on is None or p.depends_on for p in outputs(ports))
        held = component.held_by_consumers
        self.read_held = _reader(held) if held else None
        self.feeds: list[tuple] = []   # (source dict, reader, input names, conversion)
        self.dirty = False             # inputs set since the outputs were last made
        self.initializing = False
        self.deferred: BaseException | None = None

    def wire(self, blocks: dict[str, "Block"], wiring: list[Connection]) -> None:
        """The copy plan of this block's inputs: one reader per source and input type."""
        types = {p.name: p.type for p in inputs(self.component.PORTS)}
        groups: dict[tuple[str, str], list[str]] = {}
        for c in wiring:
            if c.destination == self.name:
                groups.setdefault((c.source, types[c.name]), []).append(c.name)
        self.feeds = [(blocks[source].d, _reader(keys), tuple(keys), PYTHON_TYPES[kind])
                      for (source, kind), keys in groups.items()]

    # ----- the adapter (fmus.framework.slave.PortSlave) ----------------------------------
    def reset(self, start: float) -> None:
        """A fresh instance: every input and output at its start value, the parameters
        kept (fmi2Instantiate, the parameters set, fmi2SetupExperiment)."""
        c, d = self.component, self.d
        for port in c.PORTS:
            if port.causality != "parameter":
                d[port.name] = port.initial_value
        c.start_time = start
        d["held"] = d["last_read"] = None
        self.dirty = self.initializing = False
        self.deferred = None

    def enter_initialization(self) -> None:
        self.initializing = self.dirty = True

    def set_inputs(self) -> None:
        """Copy the connected outputs into the inputs (fmi2SetXXX)."""
        if not self.feeds:
            return
        d = self.d
        for source, read, keys, convert in self.feeds:
            d.update(zip(keys, map(convert, read(source))))
        self.dirty = self.feedthrough or self.initializing
        if self.read_held is not None:
            d["held"] = d["last_read"]

    def read_outputs(self) -> None:
        """What a read of the outputs does (fmi2GetXXX): outputs made consistent with
        inputs set since (initialisation: setup() and outputs), the held values noted."""
        if self.dirty:
            if self.initializing:
                self._initialize()
            else:
                self.component.check_inputs()
                self.component.compute_outputs()
                self.dirty = False
        if self.read_held is not None:
            self.d["last_read"] = self.read_held(self.d)

    def _initialize(self) -> None:
        c = self.component
        c.check_parameters()
        c.setup()
        self.deferred = None
        try:
            c.check_inputs()
            c.compute_outputs()
        except Exception as error:  # noqa: BLE001 - raised at exit if it persists
            self.deferred = error
        self.dirty = False

    def exit_initialization(self) -> None:
        if self.dirty or self.deferred is not None:
            self._initialize()
        if self.deferred is not None:
            raise self.deferred
        self.initializing = self.dirty = False
        if self.read_held is not None:
            self.d["held"] = self.d["last_read"] = self.read_held(self.d)

    def step_plan(self) -> tuple:
        """What a step between communication points does with this block: (dict,
        feeds, held reader or None, (Real inputs reader, check_inputs) or None,
        prepare_step or None, step, name)."""
        c = self.component
        finite = (_reader(self.real_inputs), c.check_inputs) if self.real_inputs else None
        prepare = c.prepare_step if self.feedthrough and self.feeds else None
        return (self.d, self.feeds, self.read_held, finite, prepare, c.step, self.name)


def _do_step(d: dict, finite, prepare, step, name: str, t: float, dt: float) -> None:
    """fmi2DoStep of a block's step plan (Block.step_plan): a Real input that is not
    finite is refused (check_inputs raises ComponentError), a feedthrough block
    prepares the step from the inputs just set, the step runs; a step returning
    False is refused (ComponentError naming the block)."""
    if finite is not None and not math.isfinite(sum(finite[0](d))):
        finite[1]()
    if prepare is not None:
        prepare()
    if step(t, dt) is False:
        raise ComponentError(f"{name}: the step at t = {t:.6g} s was refused")


class Diagram:
    """Components ({instance: Component instance}, created and set up with their
    parameters), wired by name, stepped on the master's schedule (see the module
    docstring). jacobi: Jacobi instead of Gauss-Seidel."""

    def __init__(self, components: dict, jacobi: bool = False):
        self.components = dict(components)
        self.connections = connections(self.components)
        self.order = stepping_order(self.components, self.connections)
        self.jacobi = jacobi
        self.blocks = {n: Block(n, c) for n, c in self.components.items()}
        for block in self.blocks.values():
            block.wire(self.blocks, self.connections)
        # the master initialises in the Gauss-Seidel order whatever the schedule, and
        # steps in it or, Jacobi, in declaration order
        self.initial_sequence = [self.blocks[n] for n in self.order]
        self.sequence = (list(self.blocks.values()) if jacobi else self.initial_sequence)
        self.fed = {c.end: c for c in self.connections}
        self._plan = None   # made at the first step (Block.step_plan)

    @classmethod
    def create(cls, specs: dict[str, type], parameters: dict[str, dict] | None = None,
               jacobi: bool = False) -> "Diagram":
        """A diagram of new instances of the specs ({instance: spec}) with parameters
        {instance: {name: value}} (Component.create checks and sets them up)."""
        parameters = parameters or {}
        return cls({n: s.create(parameters.get(n)) for n, s in specs.items()}, jacobi)

    # ----- the master's initialisation and step --------------------------------------------
    def initialize(self, start: float = 0.0) -> None:
        """orchestrator.master.Master.initialize's sequence on the components."""
        blocks = self.blocks.values()
        for block in blocks:
            block.reset(start)
        for block in blocks:
            block.enter_initialization()
        for block in blocks:
            block.read_outputs()
        for block in self.initial_sequence:
            block.set_inputs()
            block.exit_initialization()
            block.read_outputs()

    def step(self, t: float, dt: float) -> None:
        """One communication step over [t, t + dt] (after initialize()).

        Block.set_inputs, fmi2DoStep (_do_step) and Block.read_outputs over a plan
        made once: between steps no block has inputs set that it has not stepped
        from, so a block prepares its step exactly when it is a feedthrough block
        with connected inputs, and no read recomputes outputs."""
        plan = self._plan
        if plan is None:
            plan = self._plan = [b.step_plan() for b in self.sequence]
        if self.jacobi:
            for d, feeds, held, finite, prepare, step, name in plan:
                for source, read, keys, convert in feeds:
                    d.update(zip(keys, map(convert, read(source))))
                if held is not None:
                    d["held"] = d["last_read"]
            for d, feeds, held, finite, prepare, step, name in plan:
                _do_step(d, finite, prepare, step, name, t, dt)
            for d, feeds, held, finite, prepare, step, name in plan:
                if held is not None:
                    d["last_read"] = held(d)
        else:
            for d, feeds, held, finite, prepare, step, name in plan:
                for source, read, keys, convert in feeds:
                    d.update(zip(keys, map(convert, read(source))))
                if held is not None:
                    d["held"] = d["last_read"]
                _do_step(d, finite, prepare, step, name, t, dt)
                if held is not None:
                    d["last_read"] = held(d)

    # ----- recording -------------------------------------------------------------------
    def columns(self) -> tuple[str, ...]:
        """Every output and connected input, per component (its outputs, then its
        inputs), as the master records them by default."""
        found = []
        for name, c in self.components.items():
            found += [f"{name}.{p.name}" for p in outputs(c.PORTS)]
            found += [q for q in (f"{name}.{p.name}" for p in inputs(c.PORTS)) if q in self.fed]
        return tuple(found)

    def port(self, column: str):
        """The Port of "instance.name"."""
        instance, _, name = column.partition(".")
        if instance not in self.components:
            raise KeyError(f"{column}: no component {instance!r}")
        for p in self.components[instance].PORTS:
            if p.name == name:
                return p
        raise KeyError(f"{column}: {instance} has no port {name!r}")

    def readers(self, columns) -> list[tuple]:
        """(dict, reader) pairs whose values, concatenated, are the columns' values: a
        connected input reads its source's output; consecutive columns of one dict
        share one reader."""
        runs: list[tuple[dict, list[str]]] = []
        for column in columns:
            p = self.port(column)
            instance, _, name = column.partition(".")
            if p.causality == "input":
                if column not in self.fed:
                    raise KeyError(f"cannot record {column}: an input is recorded as its "
                                   f"connection's value, and nothing feeds it")
                instance = self.fed[column].source
            elif p.causality != "output":
                raise KeyError(f"cannot record {column}: a {p.causality}")
            d = self.blocks[instance].d
            if runs and runs[-1][0] is d:
                runs[-1][1].append(name)
            else:
                runs.append((d, [name]))
        return [(d, _reader(keys)) for d, keys in runs]

    def watch(self, variable: str) -> tuple[str, dict, str]:
        """(variable, its component's dict, its name) of a Boolean or Integer output."""
        p = self.port(variable)
        if p.causality != "output" or p.type not in ("Boolean", "Integer"):
            raise KeyError(f"cannot watch {variable}: only Boolean or Integer outputs can "
                           f"be watched (it is a {p.causality} {p.type})")
        instance, _, name = variable.partition(".")
        return variable, self.blocks[instance].d, name

    def run(self, stop: float, step: float, record=None, record_every: int = 1,
            stop_when=(), start: float = 0.0, watch=()):
        """Initialise and step from start to the communication point at stop.

        record: the columns ("instance.name"; default self.columns()); stop_when:
        Boolean outputs, the run stopping at the first communication point where
        one is true (the step's row recorded even off record_every); watch: Boolean
        outputs noted at each point where one becomes true, the run going on (the
        master's watch(stop=False), simulate's keep_going). Returns (times, values,
        columns, events, steps): a row per recorded point, Booleans as 0.0 / 1.0;
        events [{"time", "variable", "kind", "stopped"}], as the master's."""
        import numpy as np

        if not step > 0.0:
            raise ValueError(f"step {step} must be positive")
        h = float(step)
        columns = tuple(self.columns() if record is None else record)
        readers = self.readers(columns)
        watched = [self.watch(v) for v in
                   ((stop_when,) if isinstance(stop_when, str) else stop_when)]
        noted = [(*self.watch(v), [False]) for v in ((watch,) if isinstance(watch, str) else watch)]
        end = max(0, math.ceil((stop - start) / h - 1e-9))
        rows = end // record_every + 2
        times = np.empty(rows)
        data = np.empty((rows, len(columns)))
        self.initialize(start)

        def row(n: int, t: float) -> None:
            values = []
            for d, read in readers:
                values += read(d)
            times[n] = t
            data[n] = values

        def stopping(t: float) -> bool:
            for variable, d, name in watched:
                if d[name]:
                    events.append({"time": t, "variable": variable, "kind": "became true",
                                   "stopped": True})
                    return True
            return False

        def noting(t: float) -> None:
            for variable, d, name, last in noted:
                value = bool(d[name])
                if value and not last[0]:
                    events.append({"time": t, "variable": variable, "kind": "became true",
                                   "stopped": False})
                last[0] = value

        events: list[dict] = []
        row(0, start)
        n, k = 1, 0
        if noted:
            noting(start)
        if watched and stopping(start):
            end = 0
        advance = self.step
        while k < end:
            advance(start + k * h, h)
            k += 1
            t = start + k * h
            if k % record_every == 0:
                row(n, t)
                n += 1
            if noted:
                noting(t)
            if watched and stopping(t):
                if k % record_every:
                    row(n, t)
                    n += 1
                break
        return times[:n], data[:n], columns, events, k

    def frame(self, stop: float, step: float, record=None, record_every: int = 1,
              stop_when=(), start: float = 0.0, watch=()):
        """run() as a DataFrame: time, then the columns (Booleans as bool); attrs
        "events", "run" (steps, end_time, wall_time_s)."""
        import time as clock

        import pandas as pd

        wall = clock.perf_counter()
        times, data, columns, events, k = self.run(stop, step, record, record_every,
                                                   stop_when, start, watch)
        frame = pd.DataFrame(data, columns=columns)
        frame.insert(0, "time", times)
        for column in columns:
            if self.port(column).type == "Boolean":
                frame[column] = frame[column] != 0.0
        frame.attrs["run"] = {"algorithm": "jacobi" if self.jacobi else "gauss-seidel",
                              "order": [b.name for b in self.sequence], "step": float(step),
                              "steps": k, "end_time": start + k * float(step),
                              "wall_time_s": clock.perf_counter() - wall}
        frame.attrs["events"] = events
        return frame


__all__ = ["Connection", "Diagram", "connections", "stepping_order", "feedthrough_inputs"]
