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
data-only FMU state are PortSlave's: its methods are used here as they are
(the same functions), so the FMI 2.0 and 3.0 FMUs compute the same numbers.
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
  (slave.compensate_decref), as PortSlave does.
- The use after free at process exit of pythonfmu 0.7.0 (a static shared_ptr
  released again by the library's destructor) is there too: valgrind shows the
  same invalid read in finalizePythonInterpreter. exit_guard3.install() guards
  the FMI 3.0 libraries as exit_guard does the FMI 2.0 ones.
- The script is imported (PyImport_ImportModule), not re-run at each
  instantiation: the module-dict reference bug of pythonfmu 0.7.0 is gone.
"""
from __future__ import annotations

import operator
import xml.etree.ElementTree as ET
from pathlib import Path

from pythonfmu3 import Fmi3Slave, Fmi3StepResult
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.variables import Boolean, Float64, Int32

from hypersonic.components.base import Component, ComponentError
from hypersonic.components.ports import Port, inputs, outputs

from . import exit_guard3
from .slave import (FmuError, PortSlave, compensate_decref, make_getter, make_setter,
                    survive_exceptions)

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

# PortSlave's methods that hold no FMI 2.0 specifics: shared as they are
SHARED = (
    "enter_initialization_mode", "exit_initialization_mode", "_initialize", "_refresh",
    "terminate", "_inputs_finite", "check_inputs", "_fetcher", "_vr_names",
    "_get_fmu_state", "_decode_state", "_state_layout", "_check_layout",
    "_state_value", "_set_state_value", "_state_records", "_fmu_state_to_bytes",
    "_fmu_state_from_bytes", "_remember_shapes",
)


def make_variable(port: Port):
    initial = {"parameter": Fmi3Initial.exact, "output": Fmi3Initial.calculated}.get(port.causality)
    kwargs = dict(causality=Fmi3Causality[port.causality],
                  variability=Fmi3Variability[port.variability], initial=initial,
                  description=port.description or None)
    if port.type == "Real" and port.unit:
        kwargs["unit"] = port.unit
    return VARIABLE_CLASSES[port.type](port.name, **kwargs)


class PortSlave3(Fmi3Slave, Component):
    """Base class of our FMI 3.0 FMUs. See the module docstring."""

    _read_held = None
    _initializing = False
    _dirty = False
    _refresh_on_set = False
    _deferred: BaseException | None = None
    _stepped = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for name in CALLBACKS:
            if name in cls.__dict__:
                setattr(cls, name, survive_exceptions(cls.__dict__[name]))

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
        self._getters = {t: self._vr_names(t, settable=False) for t in VARIABLE_CLASSES}
        self._getters["Real"][len(self.PORTS)] = "time"
        self._fetchers = {}
        self._last_fetch = {t: None for t in VARIABLE_CLASSES}
        self._last_store = {t: None for t in VARIABLE_CLASSES}
        self._setters = {t: self._vr_names(t, settable=True) for t in VARIABLE_CLASSES}
        self._real_inputs = tuple(p.name for p in inputs(self.PORTS) if p.type == "Real")
        self._port_names = tuple(p.name for p in self.PORTS)
        if self.held_by_consumers:
            self._read_held = operator.itemgetter(*self.held_by_consumers)
        self.held = self.last_read = None
        self._feedthrough = any(p.depends_on is None or p.depends_on
                                for p in outputs(self.PORTS)) and bool(inputs(self.PORTS))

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
            if self._real_inputs and not self._inputs_finite():
                self.check_inputs()
            if self._dirty:
                self.prepare_step()
            self._dirty = False
            if self.step(current_time, step_size) is False:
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
        PortSlave._set_fmu_state(self, state)
        # a restored state continues a run: its next doStep may start anywhere
        # (a resumed checkpoint), so the start-time check is done
        self._stepped = True

    get_float64 = make_getter("Real", float)
    get_int32 = make_getter("Integer", int)
    get_boolean = make_getter("Boolean", bool)
    set_float64 = make_setter("Real")
    set_int32 = make_setter("Integer")
    set_boolean = make_setter("Boolean")

    @survive_exceptions
    def get_int64(self, vrs):
        raise TypeError("this FMU has no Int64 variables")

    @survive_exceptions
    def get_uint64(self, vrs):
        raise TypeError("this FMU has no UInt64 variables")

    @survive_exceptions
    def get_string(self, vrs):
        raise TypeError("this FMU has no String variables")

    @survive_exceptions
    def set_int64(self, vrs, values):
        raise TypeError("this FMU has no Int64 variables")

    @survive_exceptions
    def set_uint64(self, vrs, values):
        raise TypeError("this FMU has no UInt64 variables")

    @survive_exceptions
    def set_string(self, vrs, values):
        raise TypeError("this FMU has no String variables")

    def _model_guid(self) -> str | None:
        """The instantiationToken in this FMU's modelDescription.xml (None if unreadable)."""
        d = self.__dict__
        if "_guid_of_model" not in d:
            token = None
            try:
                path = Path(self.resources).parent / "modelDescription.xml"
                token = ET.parse(path).getroot().get("instantiationToken")
            except Exception:  # noqa: BLE001 - then the layout alone binds the state
                pass
            d["_guid_of_model"] = token
        return d["_guid_of_model"]


for _name in SHARED:
    setattr(PortSlave3, _name, PortSlave.__dict__[_name])
del _name


def spec_slave3(spec: type) -> type:
    """The PortSlave3 of a component spec (a Component subclass): the FMI 3.0
    counterpart of fmus.framework.slave.spec_slave."""
    if not (isinstance(spec, type) and issubclass(spec, Component)):
        raise TypeError(f"{spec!r} is not a Component subclass")
    clash = [name for name in CALLBACKS + ("__init__",)
             if any(name in k.__dict__ for k in spec.__mro__ if k not in (Component, object))]
    if clash:
        raise TypeError(f"{spec.__name__} defines FMI callbacks {clash}: a spec implements "
                        "setup/compute_outputs/prepare_step/step only")
    return type(f"{spec.__name__}Slave3", (spec, PortSlave3),
                {"__module__": __name__, "__qualname__": f"{spec.__name__}Slave3"})
