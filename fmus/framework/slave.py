"""PortSlave: a pythonfmu Fmi2Slave driven by a PORTS declaration.

The FMI adapter of the components (hypersonic.components): an FMU script is

    from hypersonic.components.plant import Plant as PlantSpec
    from fmus.framework.slave import spec_slave

    class Plant(spec_slave(PlantSpec)):
        pass

(pythonfmu instantiates the class defined in the script). A PortSlave is a
Component (hypersonic.components.base): it has `PORTS`, `state_names` and
`setup()`, `step(t, dt)`, `compute_outputs()` from its spec, or from a
subclass that sets them itself (tests/fmus/toy_*.py). Every port is an
instance attribute of the same name (plain attributes, no properties: get/set
go straight to the instance __dict__). `self.start_time` holds the start time
given to fmi2SetupExperiment. Names in `state_names` must exist after setup();
a name may be a dotted path to an attribute of an attribute ("system.x").
Get/set FMU state and their serialized form hold the ports and these values as
data only (fmus.framework.state: floats, ints, bools, None, str, tuples, lists,
NamedTuples), in a versioned format bound to the FMU (GUID, layout digest) and
checked before anything of it is applied: a crafted, damaged or foreign state
is refused with an error status and a one-line message, never executed.

Call sequence (pythonfmu 0.7.0 calls these Python methods):
  __init__          at fmi2Instantiate (and at build time: keep it side-effect free)
  exit_initialization_mode -> check parameters -> setup() -> compute_outputs()
  do_step(t, dt)    -> check inputs finite -> step(t, dt)

Outputs and inputs: in initialization mode a get after a set (of a parameter
or an input) runs setup() and compute_outputs() first, so a host that
propagates initial values inside initialization mode (as Ecos does) reads
consistent outputs. After initialization, an FMU with direct feedthrough
recomputes its outputs when they are read after an input was set, and before
a doStep that follows a set, so results never depend on whether the host read
the outputs in between. FMUs without feedthrough pay nothing for this.

Errors. pythonfmu 0.7.0's C++ layer (PySlaveInstance::Step, fmi2DoStep) gives
fmi2OK when the Python do_step returns a true value, fmi2Discard with the
slave's fmi2Terminated status set when it returns a false one, and fmi2Fatal
when it raises (the exception is a pythonfmu::fatal_error there); fmi2Error
comes only from a C++ exception of another kind, which Python cannot raise. A
refusal of a step (a ComponentError: an input that is not finite, the state
leaving the model's domain) leaves the instance valid, so do_step returns
False: fmi2Discard, "terminated", the instance still fit for fmi2Terminate,
fmi2Reset and fmi2FreeInstance. Its reason is logged with status fmi2Error at
category logStatusError and also written to standard error as one line
"[ERROR] instance: reason" when the host did not turn logging on (loggingOn,
fmi2SetDebugLogging; `fmpy simulate` does only with --debug-logging):
pythonfmu 0.7.0 forwards log messages only then (PortSlave.host_logs). Any
other exception in a callback (a bug, a state it cannot restore) makes
pythonfmu log "Fatal py exception encountered: [doStep] PyObject_CallMethod\\n..."
and return fmi2Fatal.

pythonfmu 0.7.0 bug worked around here: on every Python exception its C++ layer
Py_DECREFs the slave instance, its class and its log list (cleanPyObject() in
handle_py_exception) and decrefs them again in the destructor, so the host
later segfaults (use after free, typically at a garbage collection after
fmi2FreeInstance). Every callback here adds one reference to those three
objects before an exception leaves it (`survive_exceptions`), so terminate and
free work and the host survives. Subclass overrides of the callbacks are
wrapped automatically (__init_subclass__).

A second pythonfmu 0.7.0 bug, a use after free at process exit in its C++
static destructors (the glibc aborts "corrupted double-linked list" of issue
11), is kept from happening by exit_guard.install(), called at fmi2Instantiate.

A third one: at every fmi2Instantiate, pythonfmu 0.7.0's findClass re-runs the
script in the script module's globals and then Py_DECREFs that dict, a borrowed
reference. A script whose own functions hold no reference to its globals (a
two-line adapter over spec_slave) then has its module dict freed at the first
instantiation, and the next one in the process reads freed memory. Every
definition of a PortSlave subclass, which that re-run repeats, adds one
reference to the dict of the module it is defined in (`_keep_script_globals`,
from __init_subclass__): the drop is balanced; the first import leaks one
reference to a module dict, which is harmless.
"""
from __future__ import annotations

import ctypes
import functools
import math
import operator
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from pythonfmu import Fmi2Slave
from pythonfmu._version import __version__ as PYTHONFMU_VERSION
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from hypersonic.components.base import Component, ComponentError
from hypersonic.components.ports import Port, inputs, outputs, parameters

from . import exit_guard
from . import state as fmu_state

VARIABLE_CLASSES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}


CALLBACKS = (
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode",
    "do_step", "terminate", "get_real", "get_integer", "get_boolean", "get_string",
    "set_real", "set_integer", "set_boolean", "set_string", "_get_fmu_state",
    "_set_fmu_state",
)
_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


# Raised inside a callback, pythonfmu turns it into an error status (the core's
# ComponentError under the name FMU scripts and tests know).
FmuError = ComponentError
# The layout of pythonfmu 0.7.0's C++ logger is known here (PortSlave.host_logs)
LOGGER_LAYOUT = sys.platform.startswith("linux") and PYTHONFMU_VERSION == "0.7.0"


def compensate_decref(slave, error: BaseException) -> None:
    """Give back the references pythonfmu 0.7.0 drops on an exception (once per exception)."""
    if getattr(error, "_pythonfmu_compensated", False):
        return
    for obj in (slave, type(slave), slave.log_queue):
        _incref(obj)
    try:
        error._pythonfmu_compensated = True
    except AttributeError:
        pass


def survive_exceptions(method):
    if getattr(method, "_survives_exceptions", False):
        return method

    @functools.wraps(method)
    def guarded(self, *args):
        try:
            return method(self, *args)
        except BaseException as error:
            compensate_decref(self, error)
            raise

    guarded._survives_exceptions = True
    return guarded


def make_getter(type_name: str, convert):
    def get(self, vrs):
        try:
            if self._dirty:
                self._refresh()
            last = self._last_fetch[type_name]
            if last is not None and last[0] == vrs:  # hosts ask the same list every step
                fetch = last[1]
            else:
                key = (type_name, tuple(vrs))
                fetch = self._fetchers.get(key)
                if fetch is None:
                    fetch = self._fetcher(type_name, key[1])
                self._last_fetch[type_name] = (list(vrs), fetch)
            values = fetch(self.__dict__)
            if self._read_held is not None:   # see PortSlave.held_by_consumers
                self.last_read = self._read_held(self.__dict__)
            if convert is float:  # Reals are floats already (or ints, which the C layer takes)
                return list(values)
            return [convert(v) for v in values]
        except BaseException as error:
            compensate_decref(self, error)
            raise

    get._survives_exceptions = True
    return get


def make_setter(type_name: str):
    def set_(self, vrs, values):
        try:
            last = self._last_store[type_name]
            if last is not None and last[0] == vrs:  # hosts set the same list every step
                fields = last[1]
            else:
                names = self._setters[type_name]
                try:  # a bad reference raises before anything is written
                    fields = tuple(map(names.__getitem__, vrs))
                except KeyError as e:
                    raise TypeError(
                        f"valueReference {e.args[0]} is not a settable {type_name} variable"
                    ) from None
                self._last_store[type_name] = (list(vrs), fields)
            self.__dict__.update(zip(fields, values))
            self._dirty = self._refresh_on_set
            if self._read_held is not None:   # see PortSlave.held_by_consumers
                self.held = self.last_read
        except BaseException as error:
            compensate_decref(self, error)
            raise

    set_._survives_exceptions = True
    return set_


def _keep_script_globals(cls: type) -> None:
    """Give back the reference to the script module's dict that pythonfmu 0.7.0's
    findClass drops at each instantiation (see the module docstring)."""
    module = sys.modules.get(cls.__module__)
    if module is not None:
        _incref(vars(module))


def make_variable(port: Port):
    initial = Fmi2Initial.exact if port.causality == "parameter" else None
    if port.causality == "output":
        initial = Fmi2Initial.calculated
    return VARIABLE_CLASSES[port.type](
        port.name,
        causality=Fmi2Causality[port.causality],
        variability=Fmi2Variability[port.variability],
        initial=initial,
        description=port.description or None,
    )


class PortSlave(Fmi2Slave, Component):
    """Base class for our FMUs. See the module docstring."""

    # Component.held_by_consumers: outputs whose values a consumer holds over the next step (the controller's
    # commands, which the plant holds). A host reads them, then sets this FMU's
    # inputs for its next doStep: the values returned by the last read before the
    # last set are what the consumer holds, `self.held`, whichever host runs us
    # (Jacobi hosts read before their transfer, and ecos reads again for its log
    # after it; a container reads after setting inputs once more). `last_read` is
    # the last values read. Both start as the outputs after initialisation.
    _read_held = None
    # Output freshness (see "Outputs and inputs" in the module docstring).
    _initializing = False
    _dirty = False
    _refresh_on_set = False
    _deferred: BaseException | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.__module__ != __name__:   # a class of an FMU script (not spec_slave's)
            _keep_script_globals(cls)
        for name in CALLBACKS:
            if name in cls.__dict__:
                setattr(cls, name, survive_exceptions(cls.__dict__[name]))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if "logger" in kwargs:  # fmi2Instantiate (the builder's instance has no logger)
            exit_guard.install()  # pythonfmu's use after free at exit: see exit_guard.py
        self._logger_address = kwargs.get("logger")   # see host_logs()
        self.reset_ports()
        for port in self.PORTS:
            self.register_variable(make_variable(port))
        self._getters = {t: self._vr_names(t, settable=False) for t in VARIABLE_CLASSES}
        self._fetchers = {}  # (type, value references) -> itemgetter over __dict__
        self._last_fetch = {t: None for t in VARIABLE_CLASSES}  # the last list asked, per type
        self._last_store = {t: None for t in VARIABLE_CLASSES}  # the last list set, per type
        self._setters = {t: self._vr_names(t, settable=True) for t in VARIABLE_CLASSES}
        self._real_inputs = tuple(p.name for p in inputs(self.PORTS) if p.type == "Real")
        self._port_names = tuple(p.name for p in self.PORTS)
        if self.held_by_consumers:
            self._read_held = operator.itemgetter(*self.held_by_consumers)
        self.held = self.last_read = None
        self._feedthrough = any(p.depends_on is None or p.depends_on
                                for p in outputs(self.PORTS)) and bool(inputs(self.PORTS))

    def _fetcher(self, type_name: str, vrs: tuple[int, ...]):
        """A C-level getter of the attributes behind vrs (cached per request)."""
        names = self._getters[type_name]
        try:
            fields = [names[vr] for vr in vrs]
        except KeyError as e:
            raise TypeError(f"valueReference {e.args[0]} is not a {type_name} variable") from None
        getter = operator.itemgetter(*fields)
        fetch = getter if len(fields) != 1 else (lambda d: (getter(d),))
        if len(self._fetchers) < 64:  # hosts ask for the same few lists every step
            self._fetchers[(type_name, vrs)] = fetch
        return fetch

    def _vr_names(self, type_name: str, settable: bool) -> dict[int, str]:
        return {
            vr: port.name
            for vr, port in enumerate(self.PORTS)
            if port.type == type_name and not (settable and port.causality == "output")
        }

    # setup(), compute_outputs(), prepare_step(), step(t, dt): the spec's (Component)

    def warn(self, message: str) -> None:
        """A component's warning: logged with fmi2Warning."""
        self.log(message, Fmi2Status.warning)

    # ----- pythonfmu callbacks -------------------------------------------------
    @survive_exceptions
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = start_time

    @survive_exceptions
    def enter_initialization_mode(self):
        self._initializing = True
        self._dirty = self._refresh_on_set = True

    @survive_exceptions
    def exit_initialization_mode(self):
        if self._dirty or self._deferred is not None:
            self._initialize()
        if self._deferred is not None:
            raise self._deferred
        self._initializing = False
        self._refresh_on_set = self._feedthrough
        self._dirty = False
        if self._read_held is not None:
            self.held = self.last_read = self._read_held(self.__dict__)

    def _initialize(self) -> None:
        """Parameters and inputs as set so far -> setup() and outputs.

        Parameter errors raise at once; an output that cannot be computed yet
        (inputs still at their start values while a host propagates initial
        values) is deferred: it raises at exitInitializationMode if it persists.
        """
        self.check_parameters()
        self.setup()
        self._remember_shapes()
        self._deferred = None
        try:
            self.check_inputs()
            self.compute_outputs()
        except Exception as error:  # noqa: BLE001 - re-raised at exit if it persists
            self._deferred = error
        self._dirty = False

    def _refresh(self) -> None:
        """Outputs read after inputs were set: recompute them from those inputs."""
        if self._initializing:
            self._initialize()
        else:
            self.check_inputs()
            self.compute_outputs()
            self._dirty = False

    @survive_exceptions
    def terminate(self):
        pass

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self._real_inputs and not self._inputs_finite():
                self.check_inputs()
            if self._dirty:  # feedthrough: step from outputs consistent with the inputs
                self.prepare_step()
            self._dirty = False
            return self.step(current_time, step_size) is not False
        except ComponentError as error:  # a refusal: fmi2Discard + terminated, see above
            self.refuse_step(str(error))
            return False
        except BaseException as error:
            compensate_decref(self, error)
            raise

    def refuse_step(self, reason: str) -> None:
        """The reason a step was refused: logged (fmi2Error, logStatusError), and on
        standard error unless the host turned logging on (host_logs)."""
        self.log(reason, Fmi2Status.error, "logStatusError")
        if self.host_logs():
            return
        try:
            print(f"[ERROR] {self.instance_name}: {reason}", file=sys.stderr, flush=True)
        except (OSError, ValueError):   # no usable standard error: the log has it
            pass

    def host_logs(self) -> bool:
        """Whether pythonfmu forwards this instance's log messages to the host: its
        logger's flag (loggingOn of fmi2Instantiate, then fmi2SetDebugLogging).

        pythonfmu 0.7.0 hands the instance the address of its C++ logger
        (PyLogger: the vtable pointer, `bool debugLogging_`, `std::string
        instanceName_`, ...) and nothing else about logging. The flag is read
        only where that layout is verified: pythonfmu 0.7.0 on Linux (libstdc++:
        a string is its data pointer, then its size), the string at offset 16
        being this instance's name; otherwise False (standard error then)."""
        address = self._logger_address
        if not (LOGGER_LAYOUT and isinstance(address, int) and address > 0):
            return False
        name = str(self.instance_name).encode("utf-8")
        try:
            data = ctypes.c_void_p.from_address(address + 16).value
            size = ctypes.c_size_t.from_address(address + 24).value
            if not data or size != len(name) or ctypes.string_at(data, size) != name:
                return False
            return bool(ctypes.c_bool.from_address(address + 8).value)
        except (ValueError, OSError):
            return False

    def _inputs_finite(self) -> bool:
        """One C-level pass: a sum with a NaN or an infinity in it is not finite. A
        finite sum proves every term finite; an overflow only sends the caller to
        check_inputs, which looks at each input."""
        return math.isfinite(sum(map(self.__dict__.__getitem__, self._real_inputs)))

    def check_inputs(self) -> None:
        # Component.check_inputs over the Real inputs listed once (hot path)
        for name in self._real_inputs:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise FmuError(f"input {name} = {value} is not finite")

    # ----- fast get/set (one dict lookup per value reference) --------------------
    get_real = make_getter("Real", float)
    get_integer = make_getter("Integer", int)
    get_boolean = make_getter("Boolean", bool)
    set_real = make_setter("Real")
    set_integer = make_setter("Integer")
    set_boolean = make_setter("Boolean")

    @survive_exceptions
    def get_string(self, vrs):
        raise TypeError("this FMU has no String variables")

    @survive_exceptions
    def set_string(self, vrs, values):
        raise TypeError("this FMU has no String variables")

    # ----- FMU state: every port attribute and every name in state_names --------
    # Data only (fmus.framework.state): fmi2GetFMUstate encodes the ports and the
    # state_names into the versioned format, fmi2SetFMUstate decodes and checks it
    # against this FMU before it changes anything. pythonfmu calls the two
    # (de)serializers on the class, where an exception cannot be compensated
    # (survive_exceptions needs the instance): they never raise; a refused state
    # becomes an FmuState carrying the reason, which setFMUstate raises.
    @survive_exceptions
    def _get_fmu_state(self):
        d = self.__dict__
        ports = {name: d[name] for name in self._port_names}
        values = {name: self._state_value(name) for name in self.state_names}
        return FmuState(fmu_state.encode(type(self).__name__, self._model_guid(),
                                         type(self)._state_layout(), ports, values))

    @survive_exceptions
    def _set_fmu_state(self, state):
        if not isinstance(state, FmuState):
            raise FmuError(f"FMU state refused: a {type(state).__name__} is not a state of "
                           "this FMU")
        if state.error is not None:
            raise FmuError(f"FMU state refused: {state.error}")
        try:
            ports, values = self._decode_state(state.data)
        except fmu_state.StateError as e:
            raise FmuError(f"FMU state refused: {e}") from None
        d = self.__dict__
        changed = [p.name for p in parameters(self.PORTS) if ports[p.name] != d[p.name]]
        saved = {name: d[name] for name in changed}
        if changed:  # a state of an instance with other parameters: rebuild from them
            d.update((name, ports[name]) for name in changed)
            try:
                self.check_parameters()
            except FmuError as e:
                d.update(saved)
                raise FmuError(f"FMU state refused: {e}") from None
            self.setup()
            self._remember_shapes()
        try:  # against the shapes this FMU's own setup made, for these parameters
            shapes = d.get("_state_shapes") or self._remember_shapes()
            for name, value in values.items():
                fmu_state.check_shape(name, value, shapes.get(name))
        except fmu_state.StateError as e:
            if changed:
                d.update(saved)
                self.setup()
                self._remember_shapes()
            raise FmuError(f"FMU state refused: {e}") from None
        d.update(ports)
        for name, value in values.items():
            self._set_state_value(name, value)

    def _decode_state(self, data) -> tuple[dict, dict]:
        """(ports, state values) of a serialized state, checked against this FMU."""
        tree = fmu_state.read_payload(data)
        cls = type(self)
        cls._check_layout(tree)
        mine = self._model_guid()
        if mine is not None and tree["guid"] is not None and tree["guid"] != mine:
            raise fmu_state.StateError(f"the state was written by another {cls.__name__} FMU "
                                       f"(GUID {tree['guid']}, this FMU's {mine})")
        records = self._state_records()
        ports = {}
        for port in self.PORTS:
            value = fmu_state.decode_value(tree["ports"][port.name], port.name, records)
            fmu_state.check_port_value(port.name, port.type, value, port.causality)
            ports[port.name] = value
        values = {name: fmu_state.decode_value(tree["state"][name], name, records)
                  for name in self.state_names}
        for name, value in values.items():
            if name not in getattr(self, "nonfinite_state", ()):
                fmu_state.check_finite(name, value)
        return ports, values

    @classmethod
    def _state_layout(cls) -> str:
        layout = cls.__dict__.get("_layout_digest")
        if layout is None:
            layout = fmu_state.layout_digest(cls.__name__, cls.PORTS, cls.state_names)
            cls._layout_digest = layout
        return layout

    @classmethod
    def _check_layout(cls, tree: dict) -> None:
        if tree["model"] != cls.__name__:
            raise fmu_state.StateError(f"the state is of a {tree['model']!r} FMU, not of "
                                       f"{cls.__name__}")
        if tree["layout"] != cls._state_layout():
            raise fmu_state.StateError(f"the state was written by a {cls.__name__} FMU with "
                                       "other ports or state names (another version)")
        for key, names in (("ports", [p.name for p in cls.PORTS]), ("state", cls.state_names)):
            if set(tree[key]) != set(names):
                extra = sorted(set(tree[key]) - set(names))
                missing = sorted(set(names) - set(tree[key]))
                raise fmu_state.StateError(
                    f"the state's {key} differ from this FMU's: "
                    + "; ".join(x for x in (missing and "missing " + ", ".join(missing),
                                            extra and "unknown " + ", ".join(extra)) if x))

    def _remember_shapes(self) -> dict:
        """The shape of each state value as setup() made it (fmus.framework.state.
        shape_of), which a restored state must have: taken from the FMU's own
        values, never from a state restored since."""
        shapes = {}
        for name in self.state_names:
            try:
                shapes[name] = fmu_state.shape_of(self._state_value(name))
            except AttributeError:
                shapes[name] = None
        self.__dict__["_state_shapes"] = shapes
        return shapes

    def _state_value(self, name: str):
        value = self
        for part in name.split("."):
            value = getattr(value, part)
        return value

    def _set_state_value(self, name: str, value) -> None:
        owner, _, attribute = name.rpartition(".")
        setattr(self._state_value(owner) if owner else self, attribute, value)

    def _state_records(self) -> dict[str, type]:
        """The record types a state may hold: the class's state_records and those of
        the live state (types this FMU itself made)."""
        found = {fmu_state.record_name(t): t for t in self.state_records}
        pending = []
        for name in self.state_names:
            try:
                pending.append(self._state_value(name))
            except AttributeError:
                pass
        while pending:
            value = pending.pop()
            if isinstance(value, (tuple, list)):
                if fmu_state.is_record(value):
                    found.setdefault(fmu_state.record_name(type(value)), type(value))
                pending.extend(value)
        return found

    def _model_guid(self) -> str | None:
        """The GUID in this FMU's modelDescription.xml (None if it cannot be read)."""
        d = self.__dict__
        if "_guid_of_model" not in d:
            guid = None
            try:
                path = Path(self.resources).parent / "modelDescription.xml"
                guid = ET.parse(path).getroot().get("guid")
            except Exception:  # noqa: BLE001 - then the layout alone binds the state
                pass
            d["_guid_of_model"] = guid
        return d["_guid_of_model"]

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        # called on the class by pythonfmu: must not raise
        return state.data if isinstance(state, FmuState) else b""

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        # called on the class by pythonfmu: must not raise; the instance checks the rest
        try:
            cls._check_layout(fmu_state.read_payload(data))
            return FmuState(bytes(data))
        except BaseException as e:  # noqa: BLE001 - refused in _set_fmu_state
            return FmuState(error=str(e) or type(e).__name__)


class FmuState:
    """What fmi2GetFMUstate / fmi2DeSerializeFMUstate hand to the host: the encoded
    state (fmus.framework.state), or why a serialized state was refused."""

    __slots__ = ("data", "error")

    def __init__(self, data: bytes = b"", error: str | None = None):
        self.data = data
        self.error = error


def spec_slave(spec: type) -> type:
    """The PortSlave of a component spec (a Component subclass): the spec's
    ports, state and behaviour, the FMI callbacks of PortSlave. An FMU script
    subclasses it (`class Plant(spec_slave(PlantSpec)): pass`), as pythonfmu
    instantiates a class defined in the script."""
    if not (isinstance(spec, type) and issubclass(spec, Component)):
        raise TypeError(f"{spec!r} is not a Component subclass")
    clash = [name for name in CALLBACKS + ("__init__",)
             if any(name in k.__dict__ for k in spec.__mro__ if k not in (Component, object))]
    if clash:
        raise TypeError(f"{spec.__name__} defines FMI callbacks {clash}: a spec implements "
                        "setup/compute_outputs/prepare_step/step only")
    return type(f"{spec.__name__}Slave", (spec, PortSlave),
                {"__module__": __name__, "__qualname__": f"{spec.__name__}Slave"})
