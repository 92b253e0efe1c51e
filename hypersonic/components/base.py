"""Component: the spec of one block of the closed loop (pure Python, no FMI).

In the manner of Drake's LeafSystem and the Modelica Reference FMUs, a
subclass declares once:

    PORTS               inputs, outputs (units, description, direct feedthrough
                        in depends_on) and parameters (start, min, max)
    state_names         the attributes that make up its state (dotted paths
                        allowed: "system.x"); with the ports, what an FMU state
                        holds (fmus.framework.state)
    held_by_consumers   outputs a consumer holds over the next step (the
                        controller's commands: see fmus.framework.slave)

and implements the behaviour:

    setup()             parameters are final: build the core objects
    compute_outputs()   make the output attributes consistent with the state
                        and the inputs
    prepare_step()      before a step that follows a set of the inputs
                        (feedthrough components; default: compute_outputs())
    step(t, dt)         advance over [t, t + dt] and update the outputs

An instance is its own context: every port is an attribute of the same name
(the FMU adapter reads and writes them straight in the instance __dict__, no
copy per step), and `start_time` is the start of the run. Two users:
fmus.framework.slave.spec_slave(spec) makes it an FMU (its script under fmus/
is a two-line class), and Component.create(parameters) makes the core objects
of the monolithic references (hypersonic.closed_loop), through the same
setup().

A component never imports FMI: a warning goes through `warn(message)`, which
the FMU adapter maps to its log (fmi2Warning); a refusal raises ComponentError,
which the adapter turns into an error status.
"""
from __future__ import annotations

import logging
import math

from .ports import Port, check_ports, inputs, parameters

LOG = logging.getLogger("hypersonic.components")


class ComponentError(ValueError):
    """A component refuses its parameters, its inputs or a state (one line, naming it)."""


class Component:
    """Base of a spec: see the module docstring."""

    PORTS: tuple[Port, ...] = ()
    state_names: tuple[str, ...] = ()
    state_records: tuple[type, ...] = ()  # NamedTuple types a state may hold (besides
    # those found in the live state)
    # state_names whose floats may be inf or NaN (a barrier outside its domain,
    # a value not evaluated); a restored FMU state must hold finite floats in
    # every other one (fmus.framework.slave)
    nonfinite_state: tuple[str, ...] = ()
    held_by_consumers: tuple[str, ...] = ()
    description: str | None = None
    # the FMU's <DefaultExperiment> (start_time, stop_time, step_size, tolerance:
    # hypersonic.components.experiment.DefaultExperiment), None: none
    default_experiment = None
    start_time = 0.0

    # ----- construction outside FMI ----------------------------------------------
    @classmethod
    def create(cls, values: dict[str, object] | None = None, start_time: float = 0.0):
        """An instance with its ports at their start values, the parameters in
        `values` (by name) set, checked and set up."""
        self = cls()
        self.reset_ports()
        self.start_time = start_time
        known = cls.parameter_defaults()
        for name, value in (values or {}).items():
            if name not in known:
                raise KeyError(f"{name} is not a parameter of {cls.__name__}")
            setattr(self, name, value)
        self.check_parameters()
        self.setup()
        return self

    def reset_ports(self) -> None:
        """Every port attribute at its start value."""
        check_ports(self.PORTS)
        self.start_time = 0.0
        for port in self.PORTS:
            setattr(self, port.name, port.initial_value)

    @classmethod
    def parameter_defaults(cls) -> dict[str, object]:
        """{parameter: start value} as the spec declares them."""
        return {p.name: p.initial_value for p in parameters(cls.PORTS)}

    @classmethod
    def input_starts(cls) -> dict[str, object]:
        """{input: start value} as the spec declares them."""
        return {p.name: p.initial_value for p in inputs(cls.PORTS)}

    # ----- behaviour (subclasses) -------------------------------------------------
    def setup(self) -> None:
        """Parameters are final: build the model here."""

    def compute_outputs(self) -> None:
        """Make the output attributes consistent with state and inputs."""

    def prepare_step(self) -> None:
        """Before a step that follows a set of the inputs (feedthrough components):
        make the state the step starts from consistent with the inputs just set.
        Default: compute_outputs(); a component may skip writing outputs that
        step() rewrites."""
        self.compute_outputs()

    def step(self, t: float, dt: float) -> bool | None:
        """Advance over [t, t+dt] and update outputs. Return False to discard."""
        raise NotImplementedError

    def warn(self, message: str) -> None:
        """A warning (the FMU adapter logs it with fmi2Warning)."""
        LOG.warning("%s: %s", type(self).__name__, message)

    # ----- checks -----------------------------------------------------------------
    def check_inputs(self) -> None:
        for port in inputs(self.PORTS):
            if port.type == "Real":
                value = getattr(self, port.name)
                if not math.isfinite(value):
                    raise ComponentError(f"input {port.name} = {value} is not finite")

    def check_parameters(self) -> None:
        for port in parameters(self.PORTS):
            value = getattr(self, port.name)
            low = -math.inf if port.min is None else port.min
            high = math.inf if port.max is None else port.max
            if port.type == "Real" and not math.isfinite(value):
                raise ComponentError(f"parameter {port.name} = {value} is not finite")
            if not low <= value <= high:
                raise ComponentError(f"parameter {port.name} = {value} is outside [{low}, {high}]")
