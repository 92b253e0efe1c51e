"""PortSlave3: a pythonfmu3 (FMI 3.0 co-simulation) Fmi3Slave driven by a PORTS declaration.

The FMI 3.0 twin of fmus.framework.slave.PortSlave, from the same component
specs (hypersonic.components): no second copy of the ports. An FMI 3.0 FMU
script (the builder, fmus.framework.build3, generates it) is

    from hypersonic.components.plant import Plant as Spec
    from fmus.framework.slave3 import Fmi3Slave, spec_slave3

    _Base = spec_slave3(Spec)


    class Plant(_Base, Fmi3Slave):
        pass

Fmi3Slave must be named in the class statement: pythonfmu3 0.3.4 finds the
class with a regular expression over the script (`class X(... Fmi3Slave ...):`,
no parenthesis inside), both at build time and in the FMU's binary.

Behaviour, fast get/set, outputs freshness, held_by_consumers and the
data-only FMU state are fmus.framework.behaviour.PortBehaviour's, as for the
FMI 2.0 adapter (fmus.framework.slave.PortSlave): the same functions, so the
FMI 2.0 and 3.0 FMUs compute the same numbers. This module and what it imports
need pythonfmu3 only, not pythonfmu (the FMI 2.0 library).
Port types map to FMI 3.0 as Real -> Float64, Integer -> Int32, Boolean ->
Boolean; value references are the PORTS order from 0, as in the FMI 2.0 FMU.

What pythonfmu3 0.3.4 does differently (measured, see docs/fmi3.md):
- fmi3EnterInitializationMode drops its startTime: no Python callback sees the
  start time. `start_time` stays 0.0; the first doStep from another time is
  refused with a one-line error rather than run with a wrong start time.
- do_step may return a status: a ComponentError in a step is logged (category
  logStatusError; pythonfmu3 forwards it whether or not the host turned logging
  on) and returned as fmi3Error (pythonfmu 0.7.0's FMI 2.0 layer can give only
  discard or fatal: PortSlave returns discard). Callbacks other than
  do_step still turn an exception into fmi3Fatal.
- The reference-count bug of pythonfmu 0.7.0 is there too (handle_py_exception
  Py_DECREFs the instance, its class and its log list on every exception, the
  destructor again): without compensation the third exception in one instance
  segfaults the host. Every callback gives the references back
  (behaviour.compensate_decref), as PortSlave does.
- The use after free at process exit of pythonfmu 0.7.0 (a static shared_ptr
  released again by the library's destructor) is there too: valgrind shows the
  same invalid read in finalizePythonInterpreter. exit_guard3.install() guards
  the FMI 3.0 libraries as exit_guard does the FMI 2.0 ones.
- The script is imported (PyImport_ImportModule), not re-run at each
  instantiation: the module-dict reference bug of pythonfmu 0.7.0 is gone.
"""
from __future__ import annotations

from pythonfmu3 import Fmi3Slave, Fmi3StepResult
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.variables import Boolean, Float64, Int32

from hypersonic.components.base import Component, ComponentError
from hypersonic.components.ports import Port

from . import exit_guard3
from .behaviour import (FmuError, PortBehaviour, accessors, compensate_decref, refuse_type,
                        spec_class, survive_exceptions)

VARIABLE_CLASSES = {"Real": Float64, "Integer": Int32, "Boolean": Boolean}

# pythonfmu3 callbacks (the Python methods its binary calls)
CALLBACKS = (
    "enter_initialization_mode", "exit_initialization_mode", "do_step", "terminate",
    "get_float64", "get_int32", "get_int64", "get_uint64", "get_boolean", "get_string",
    "set_float64", "set_int32", "set_int64", "set_uint64", "set_boolean", "set_string",
    "_get_fmu_state", "_set_fmu_state",
)
# attributes Fmi3SlaveBase.__init__ sets on the instance: no port may have these names
RESERVED = ("vars", "event_indicators", "instance_name", "resources", "visible", "log_queue",
            "guid", "author", "license", "version", "copyright", "modelName", "description",
            "default_experiment", "type_definitions", "units", "time")


def make_variable(port: Port):
    initial = {"parameter": Fmi3Initial.exact, "output": Fmi3Initial.calculated}.get(port.causality)
    kwargs = dict(causality=Fmi3Causality[port.causality],
                  variability=Fmi3Variability[port.variability], initial=initial,
                  description=port.description or None)
    if port.type == "Real" and port.unit:
        kwargs["unit"] = port.unit
    return VARIABLE_CLASSES[port.type](port.name, **kwargs)


class PortSlave3(PortBehaviour, Fmi3Slave, Component):
    """Base class of our FMI 3.0 FMUs. See the module docstring."""

    _CALLBACKS = CALLBACKS
    _TOKEN = "instantiationToken"
    _stepped = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if "logger" in kwargs:  # fmi3Instantiate* (the builder's instance has none)
            exit_guard3.install()
        cls = type(self)
        clash = sorted({p.name for p in self.PORTS} & set(RESERVED))
        if clash:
            raise FmuError(f"{cls.__name__}: port names {clash} are reserved by pythonfmu3")
        # Fmi3SlaveBase.__init__ set these to None on the instance: the spec's
        for key in ("author", "description", "version", "license", "copyright"):
            setattr(self, key, getattr(cls, key, None))
        self.reset_ports()
        for port in self.PORTS:
            self.register_variable(make_variable(port), nested=False)
        # FMI 3.0 wants exactly one independent variable: `time` (the end of the
        # last step), after the ports, so that their value references are the
        # FMI 2.0 FMU's
        self.time = self.start_time
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       description="the end of the last step"), nested=False)
        self._init_ports()
        self._getters["Real"][len(self.PORTS)] = "time"

    def warn(self, message: str) -> None:
        """A component's warning: logged with fmi3Warning."""
        self.log(message, Fmi3Status.warning)

    def do_step(self, current_time: float, step_size: float):
        try:
            if not self._stepped:
                self._stepped = True
                if current_time != self.start_time:
                    raise FmuError(
                        f"the first doStep starts at t = {current_time!r}, but pythonfmu3 0.3.4 "
                        f"does not pass the start time of fmi3EnterInitializationMode to the "
                        f"model (start_time = {self.start_time!r}): start runs at t = 0")
            if self._advance(current_time, step_size) is False:
                return Fmi3StepResult(status=Fmi3Status.discard)
            self.time = current_time + step_size
            return Fmi3StepResult()
        except ComponentError as error:  # a refusal: fmi3Error and its message, no exception
            self.log(str(error), Fmi3Status.error, "logStatusError")
            return Fmi3StepResult(status=Fmi3Status.error)
        except BaseException as error:
            compensate_decref(self, error)
            raise

    @survive_exceptions
    def _set_fmu_state(self, state):
        PortBehaviour._set_fmu_state(self, state)
        # a restored state continues a run: its next doStep may start anywhere
        # (a resumed checkpoint), so the start-time check is done
        self._stepped = True

    get_float64, get_int32, get_boolean, set_float64, set_int32, set_boolean = accessors()
    get_int64 = set_int64 = refuse_type("Int64")
    get_uint64 = set_uint64 = refuse_type("UInt64")
    get_string = set_string = refuse_type("String")


def spec_slave3(spec: type) -> type:
    """The PortSlave3 of a component spec (a Component subclass): the FMI 3.0
    counterpart of fmus.framework.slave.spec_slave."""
    return spec_class(spec, PortSlave3, "Slave3")
