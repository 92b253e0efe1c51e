"""PortSlave: a pythonfmu Fmi2Slave driven by a PORTS declaration.

A subclass sets `PORTS` (tuple of Port) and `state_names`, and implements
`setup()`, `step(t, dt)` and optionally `compute_outputs()`. Every port is an
instance attribute of the same name (plain attributes, no properties: get/set
go straight to the instance __dict__). `self.start_time` holds the start time
given to fmi2SetupExperiment. Names in `state_names` must exist after setup();
they are deep-copied by get/set FMU state, ports are copied as values.
Serialized states are pickles: deserialize only states this FMU produced.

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

Errors: any exception raised in a callback makes pythonfmu log
"Fatal py exception encountered: [doStep] PyObject_CallMethod\\nFmuError('input u =
nan is not finite')" and return fmi2Fatal (fmpy: FMICallException, status 4);
pythonfmu 0.7.0 has no way to return fmi2Error from Python.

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
"""
from __future__ import annotations

import copy
import ctypes
import functools
import math
import operator
import pickle

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from . import exit_guard
from .ports import Port, check_ports, inputs, outputs, parameters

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


class FmuError(ValueError):
    """Raised inside a callback: pythonfmu turns it into an error status."""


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
        except BaseException as error:
            compensate_decref(self, error)
            raise

    set_._survives_exceptions = True
    return set_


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


class PortSlave(Fmi2Slave):
    """Base class for our FMUs. See the module docstring."""

    PORTS: tuple[Port, ...] = ()
    state_names: tuple[str, ...] = ()
    description: str | None = None  # becomes modelDescription.xml's description
    # Output freshness (see "Outputs and inputs" in the module docstring).
    _initializing = False
    _dirty = False
    _refresh_on_set = False
    _deferred: BaseException | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for name in CALLBACKS:
            if name in cls.__dict__:
                setattr(cls, name, survive_exceptions(cls.__dict__[name]))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if "logger" in kwargs:  # fmi2Instantiate (the builder's instance has no logger)
            exit_guard.install()  # pythonfmu's use after free at exit: see exit_guard.py
        check_ports(self.PORTS)
        self.start_time = 0.0
        for port in self.PORTS:
            setattr(self, port.name, port.initial_value)
            self.register_variable(make_variable(port))
        self._getters = {t: self._vr_names(t, settable=False) for t in VARIABLE_CLASSES}
        self._fetchers = {}  # (type, value references) -> itemgetter over __dict__
        self._last_fetch = {t: None for t in VARIABLE_CLASSES}  # the last list asked, per type
        self._last_store = {t: None for t in VARIABLE_CLASSES}  # the last list set, per type
        self._setters = {t: self._vr_names(t, settable=True) for t in VARIABLE_CLASSES}
        self._real_inputs = tuple(p.name for p in inputs(self.PORTS) if p.type == "Real")
        self._port_names = tuple(p.name for p in self.PORTS)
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

    # ----- hooks for subclasses -------------------------------------------------
    def setup(self) -> None:
        """Parameters are final: build the model here."""

    def compute_outputs(self) -> None:
        """Make the output attributes consistent with state and inputs."""

    def prepare_step(self) -> None:
        """Before a doStep that follows a set (feedthrough FMUs): make the state the
        step starts from consistent with the inputs just set. Default:
        compute_outputs(); an FMU may skip writing outputs that step() rewrites."""
        self.compute_outputs()

    def step(self, t: float, dt: float) -> bool | None:
        """Advance over [t, t+dt] and update outputs. Return False to discard."""
        raise NotImplementedError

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

    def _initialize(self) -> None:
        """Parameters and inputs as set so far -> setup() and outputs.

        Parameter errors raise at once; an output that cannot be computed yet
        (inputs still at their start values while a host propagates initial
        values) is deferred: it raises at exitInitializationMode if it persists.
        """
        self.check_parameters()
        self.setup()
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
        except BaseException as error:
            compensate_decref(self, error)
            raise

    def _inputs_finite(self) -> bool:
        """One C-level pass: a sum with a NaN or an infinity in it is not finite. A
        finite sum proves every term finite; an overflow only sends the caller to
        check_inputs, which looks at each input."""
        return math.isfinite(sum(map(self.__dict__.__getitem__, self._real_inputs)))

    def check_inputs(self) -> None:
        for name in self._real_inputs:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise FmuError(f"input {name} = {value} is not finite")

    def check_parameters(self) -> None:
        for port in parameters(self.PORTS):
            value = getattr(self, port.name)
            low = -math.inf if port.min is None else port.min
            high = math.inf if port.max is None else port.max
            if port.type == "Real" and not math.isfinite(value):
                raise FmuError(f"parameter {port.name} = {value} is not finite")
            if not low <= value <= high:
                raise FmuError(f"parameter {port.name} = {value} is outside [{low}, {high}]")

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
    @survive_exceptions
    def _get_fmu_state(self):
        d = self.__dict__
        state = {name: d[name] for name in self._port_names}
        for name in self.state_names:
            state[name] = copy.deepcopy(getattr(self, name))
        return state

    @survive_exceptions
    def _set_fmu_state(self, state):
        for name, value in state.items():
            setattr(self, name, copy.deepcopy(value))

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        # pickle: only deserialize states this FMU serialized itself.
        return pickle.loads(state)
