"""PortBehaviour: what our FMUs do whichever FMI version carries them.

The version-neutral core of fmus.framework's two adapters: PortSlave
(fmus.framework.slave, on pythonfmu 0.7.0's Fmi2Slave, FMI 2.0) and PortSlave3
(fmus.framework.slave3, on pythonfmu3 0.3.4's Fmi3Slave, FMI 3.0) are this
behaviour plus the calls and statuses of their version, as the Modelica
Reference FMUs keep one model behind thin fmi2Functions.c / fmi3Functions.c.
This module imports no FMI library: an FMI 3.0 FMU needs pythonfmu3 only.

A PortBehaviour is mixed into a Component (hypersonic.components.base) and an
FMI slave class: `class PortSlave(PortBehaviour, Fmi2Slave, Component)`. It
has `PORTS`, `state_names` and `setup()`, `step(t, dt)`, `compute_outputs()`
from its spec (spec_class), or from a subclass that sets them itself
(tests/fmus/toy_*.py). Every port is an instance attribute of the same name
(plain attributes, no properties: get/set go straight to the instance
__dict__); value references are the PORTS order from 0 in both versions.
Names in `state_names` must exist after setup(); a name may be a dotted path
to an attribute of an attribute ("system.x").

What lives here:
- fast get/set (make_getter, make_setter: one dict lookup per value
  reference, the lists a host asks every step cached);
- outputs freshness. In initialization mode a get after a set (of a parameter
  or an input) runs setup() and compute_outputs() first, so a host that
  propagates initial values inside initialization mode (as Ecos does) reads
  consistent outputs. After initialization, an FMU with direct feedthrough
  recomputes its outputs when they are read after an input was set, and
  before a doStep that follows a set, so results never depend on whether the
  host read the outputs in between. FMUs without feedthrough pay nothing;
- held_by_consumers (the commands a consumer holds over the next step);
- input checks (every Real input finite before a step);
- the FMU state: get/set and their serialized form hold the ports and the
  state_names as data only (fmus.framework.state: floats, ints, bools, None,
  str, tuples, lists, NamedTuples), in a versioned format bound to the FMU
  (its GUID or instantiationToken, a layout digest) and checked before
  anything of it is applied: a crafted, damaged or foreign state is refused
  with an error status and a one-line message, never executed;
- the reference-count cure shared by pythonfmu 0.7.0 and pythonfmu3 0.3.4:
  on every Python exception their C++ layer Py_DECREFs the slave instance, its
  class and its log list (cleanPyObject() in handle_py_exception) and decrefs
  them again in the destructor, so the host later segfaults (use after free).
  Every callback adds one reference to those three objects before an
  exception leaves it (`survive_exceptions`, `compensate_decref`); an
  adapter's `_CALLBACKS` are wrapped automatically in its subclasses
  (__init_subclass__).
"""
from __future__ import annotations

import ctypes
import functools
import math
import operator
import xml.etree.ElementTree as ET
from pathlib import Path

from hypersonic.components.base import Component, ComponentError
from hypersonic.components.ports import inputs, outputs, parameters

from . import state as fmu_state

PORT_TYPES = ("Real", "Integer", "Boolean")

_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


# Raised inside a callback, the FMI layer turns it into an error status (the
# core's ComponentError under the name FMU scripts and tests know).
FmuError = ComponentError


def compensate_decref(slave, error: BaseException) -> None:
    """Give back the references pythonfmu (0.7.0, and pythonfmu3 0.3.4) drops on an
    exception (once per exception)."""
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
            if self._read_held is not None:   # see PortBehaviour._read_held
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
    reals = type_name == "Real"   # what a doStep checks for finite values (see below)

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
            # one C-level pass: a sum with a NaN or an infinity in it is not finite (a
            # finite sum proves every value finite; an overflow only costs a check)
            if reals and not math.isfinite(sum(values)):
                self._inputs_unchecked = True
            self._dirty = self._refresh_on_set
            if self._read_held is not None:   # see PortBehaviour._read_held
                self.held = self.last_read
        except BaseException as error:
            compensate_decref(self, error)
            raise

    set_._survives_exceptions = True
    return set_


def accessors() -> tuple:
    """The fast get and set callbacks of the three port types: (get Real, get
    Integer, get Boolean, set Real, set Integer, set Boolean), which an adapter
    binds to its version's names (get_real, get_float64, ...)."""
    return (make_getter("Real", float), make_getter("Integer", int), make_getter("Boolean", bool),
            make_setter("Real"), make_setter("Integer"), make_setter("Boolean"))


def refuse_type(kind: str):
    """A get or set callback of a variable type no port has: raises (error status)."""
    def refused(self, *args):
        raise TypeError(f"this FMU has no {kind} variables")

    return survive_exceptions(refused)


class PortBehaviour:
    """The version-neutral behaviour of our FMUs (see the module docstring); an
    adapter class puts it before its FMI slave class and Component."""

    # the adapter's FMI callbacks: wrapped by survive_exceptions in subclasses
    _CALLBACKS: tuple[str, ...] = ()
    # the modelDescription attribute that binds a state to its FMU (_model_guid)
    _TOKEN = "guid"
    # Component.held_by_consumers: outputs whose values a consumer holds over the
    # next step (the controller's commands, which the plant holds). A host reads
    # them, then sets this FMU's inputs for its next doStep: the values returned
    # by the last read before the last set are what the consumer holds,
    # `self.held`, whichever host runs us (Jacobi hosts read before their
    # transfer, and ecos reads again for its log after it; a container reads
    # after setting inputs once more). `last_read` is the last values read. Both
    # start as the outputs after initialisation.
    _read_held = None
    # Output freshness (see the module docstring).
    _initializing = False
    _dirty = False
    _refresh_on_set = False
    _deferred: BaseException | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "_CALLBACKS" in cls.__dict__:  # an adapter: its own callbacks stay as written
            return
        for name in cls._CALLBACKS:
            if name in cls.__dict__:
                setattr(cls, name, survive_exceptions(cls.__dict__[name]))

    def _init_ports(self) -> None:
        """The lookup tables of get/set, the input checks and the freshness rules,
        once the adapter has registered the ports (its __init__)."""
        self._getters = {t: self._vr_names(t, settable=False) for t in PORT_TYPES}
        self._fetchers = {}  # (type, value references) -> itemgetter over __dict__
        self._last_fetch = {t: None for t in PORT_TYPES}  # the last list asked, per type
        self._last_store = {t: None for t in PORT_TYPES}  # the last list set, per type
        self._setters = {t: self._vr_names(t, settable=True) for t in PORT_TYPES}
        self._real_inputs = tuple(p.name for p in inputs(self.PORTS) if p.type == "Real")
        # Whether an input may not be finite: the next doStep then checks each one
        # (check_inputs). Set at the start, by a Real set whose values are not all
        # finite, and by a restored FMU state; a passed check clears it.
        self._inputs_unchecked = True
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

    # ----- callbacks alike in FMI 2.0 and 3.0 -----------------------------------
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

    def _advance(self, current_time: float, step_size: float):
        """One step of the spec, after the input check and, with feedthrough, from
        outputs consistent with the inputs; the spec's step() result."""
        if self._inputs_unchecked:
            self.check_inputs()
            self._inputs_unchecked = False
        if self._dirty:
            self.prepare_step()
        self._dirty = False
        return self.step(current_time, step_size)

    def check_inputs(self) -> None:
        # Component.check_inputs over the Real inputs listed once (hot path)
        for name in self._real_inputs:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise FmuError(f"input {name} = {value} is not finite")

    # ----- FMU state: every port attribute and every name in state_names --------
    # Data only (fmus.framework.state): getFMUstate encodes the ports and the
    # state_names into the versioned format, setFMUstate decodes and checks it
    # against this FMU before it changes anything. pythonfmu(3) calls the two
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
        self._inputs_unchecked = True   # the state's inputs: checked at the next doStep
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
        """The GUID (FMI 2.0) or instantiationToken (FMI 3.0: _TOKEN) in this FMU's
        modelDescription.xml (None if it cannot be read)."""
        d = self.__dict__
        if "_guid_of_model" not in d:
            guid = None
            try:
                path = Path(self.resources).parent / "modelDescription.xml"
                guid = ET.parse(path).getroot().get(self._TOKEN)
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
    """What getFMUstate / deserializeFMUstate (FMI 2.0 and 3.0) hand to the host: the encoded
    state (fmus.framework.state), or why a serialized state was refused."""

    __slots__ = ("data", "error")

    def __init__(self, data: bytes = b"", error: str | None = None):
        self.data = data
        self.error = error


def spec_class(spec: type, base: type, suffix: str) -> type:
    """The class `spec + base` of a component spec (a Component subclass) and an
    adapter (PortSlave, PortSlave3), named spec name + suffix in the adapter's
    module: the spec's ports, state and behaviour, the adapter's FMI callbacks."""
    if not (isinstance(spec, type) and issubclass(spec, Component)):
        raise TypeError(f"{spec!r} is not a Component subclass")
    clash = [name for name in base._CALLBACKS + ("__init__",)
             if any(name in k.__dict__ for k in spec.__mro__ if k not in (Component, object))]
    if clash:
        raise TypeError(f"{spec.__name__} defines FMI callbacks {clash}: a spec implements "
                        "setup/compute_outputs/prepare_step/step only")
    name = f"{spec.__name__}{suffix}"
    return type(name, (spec, base), {"__module__": base.__module__, "__qualname__": name})
