"""One loaded FMU: fmpy's FMU2Slave (FMI 2.0) or FMU3Slave (FMI 3.0, Slave3)
plus raw FMI calls on preallocated buffers.

fmpy's FMU2Slave.getReal/setReal build new ctypes arrays on every call. The
master instead calls the FMI functions themselves (the ctypes functions fmpy
loaded, `fmu.dll.fmi2GetReal` ...) with value-reference arrays and value
pointers prepared once (see `Transfer`), and checks the returned status.

Log messages of all FMI 2.0 FMUs go to one logger callback that keeps the
last messages of each instance, so that an error can quote what the FMU said
(an FMI 3.0 logger is told no instance name: Slave3 gives each instance a
callback of its own). `open_slave` picks the class by the FMU's fmiVersion.
"""
from __future__ import annotations

import collections
import ctypes
import hashlib
import re
from pathlib import Path

import numpy as np
from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from .archive import unpacked
from .errors import FMUCallError, SystemFileError
from .variables import Interface

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
FMI_ERROR, FMI_FATAL = 3, 4
C_TYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}
NP_TYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}

MESSAGES: dict[str, collections.deque] = {}
SCRIPTS: dict[str, tuple[str, str]] = {}  # pythonfmu module -> (sha256, who loaded it)


def _log_message(env, instance_name, status, category, message):
    name = instance_name.decode("utf-8", "replace") if instance_name else "?"
    text = message.decode("utf-8", "replace") if message else ""
    MESSAGES.setdefault(name, collections.deque(maxlen=20)).append((status, text))


CALLBACKS = fmi2CallbackFunctions()
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_log_message)
CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
try:
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(ctypes.byref(CALLBACKS))
except Exception:  # pragma: no cover - without the proxy, messages lose their arguments
    pass


def last_message(instance: str) -> str | None:
    """The last warning-or-worse message of the instance, on one line."""
    for status, text in reversed(MESSAGES.get(instance, ())):
        if status >= 1:
            lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
            return lines[-1] if lines else None
    return None


def check_pythonfmu_script(unzip: Path, component: str, fmu_name: str) -> None:
    """Refuse a pythonfmu script that differs from one of the same name already loaded.

    All pythonfmu FMUs of a process share one interpreter and sys.modules: a
    second, different script of the same module name would silently run the
    first one's code.
    """
    marker = Path(unzip) / "resources" / "slavemodule.txt"
    if not marker.is_file():
        return
    module = marker.read_text(errors="replace").strip()
    if not module.isidentifier():
        raise SystemFileError(f"resources/slavemodule.txt of {fmu_name} names {module[:80]!r}, "
                              "not a Python module name", component)
    script = marker.parent / f"{module}.py"
    if not script.is_file():
        return
    digest = hashlib.sha256(script.read_bytes()).hexdigest()
    known = SCRIPTS.setdefault(module, (digest, f"{component} ({fmu_name})"))
    if known[0] != digest:
        raise SystemFileError(
            f"its pythonfmu script {module}.py differs from the {module}.py already loaded "
            f"in this process by {known[1]}: pythonfmu FMUs share one interpreter, so run it "
            "in a new process (or rename the script)", component)


class Transfer:
    """Values of one type moved between an FMU and a slice of a master array.

    vrs: value references; view: numpy view of the master's array where the
    values live; pointer: the same memory as a C pointer for fmi2Get/SetXXX.
    """

    def __init__(self, type_name: str, vrs: list[int], array: np.ndarray, start: int,
                 names: list[str]):
        self.type = type_name
        self.n = len(vrs)
        self.vrs = (ctypes.c_uint * self.n)(*vrs)
        self.view = array[start:start + self.n]
        self.pointer = self.view.ctypes.data_as(ctypes.POINTER(C_TYPES[type_name]))
        self.names = names
        self.sources = None  # numpy index array into the master's array (inputs)
        self.factor = None
        self.offset = None
        self.function = None  # the raw fmi2Get/SetXXX, bound by the slave


class Slave:
    """An instantiated FMU2Slave with its raw FMI functions."""

    def __init__(self, name: str, fmu_path: Path, interface: Interface, workdir: Path):
        self.name = name
        self.interface = interface
        self.step_multiple = 1
        unzip = unpacked(Path(fmu_path), name) \
            if Path(fmu_path).is_file() else Path(fmu_path)
        check_pythonfmu_script(unzip, name, Path(fmu_path).name)
        MESSAGES.pop(name, None)  # messages of an earlier instance of that name
        try:
            self.fmu = FMU2Slave(guid=interface.guid, unzipDirectory=str(unzip),
                                 modelIdentifier=interface.model_identifier, instanceName=name)
            self.fmu.instantiate(callbacks=CALLBACKS, loggingOn=True)
        except Exception as e:
            raise FMUCallError(f"cannot load {Path(fmu_path).name}: {e}", name,
                               function="fmi2Instantiate") from None
        self.instance = self.fmu.component
        dll = self.fmu.dll
        self.get = {"Real": dll.fmi2GetReal, "Integer": dll.fmi2GetInteger,
                    "Boolean": dll.fmi2GetBoolean}
        self.set = {"Real": dll.fmi2SetReal, "Integer": dll.fmi2SetInteger,
                    "Boolean": dll.fmi2SetBoolean}
        self.do_step = dll.fmi2DoStep
        self.step_function = "fmi2DoStep"  # named in a failed step's error
        self.outputs: list[Transfer] = []
        self.inputs: list[Transfer] = []
        self.terminated = False
        self.worst = 0  # the worst status a call returned (FMI_ERROR, FMI_FATAL: see close)

    # ----- errors ---------------------------------------------------------------------
    def failure(self, function: str, status: int, time: float | None,
                variable: str | None = None) -> FMUCallError:
        self.worst = max(self.worst, status)
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        said = last_message(self.name)
        if variable is None:
            variable = self.variable_in(said) or self.nonfinite_input()
        message = f"{function} failed ({label})"
        if said:
            message += f": {said}"
        return FMUCallError(message, self.name, variable, time, function, status)

    def variable_in(self, text: str | None) -> str | None:
        """The first of this FMU's variable names that the message mentions."""
        if not text:
            return None
        for name in self.interface.variables:
            if re.search(rf"(?<![\w.]){re.escape(name)}(?![\w])", text):
                return name
        return None

    def nonfinite_input(self) -> str | None:
        for transfer in self.inputs:
            if transfer.type == "Real":
                bad = np.flatnonzero(~np.isfinite(transfer.view))
                if bad.size:
                    return transfer.names[bad[0]]
        return None

    def call(self, function: str, time: float | None, *args):
        """Call an fmpy FMU2Slave method; FMI errors become FMUCallError."""
        try:
            return getattr(self.fmu, function)(*args)
        except FMICallException as e:
            raise self.failure(e.function, e.status, time) from None

    # ----- life cycle -------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        self.call("setupExperiment", start, None, start, stop)

    def write(self, values: dict[str, object], time: float | None) -> None:
        """Set named variables, one call per type (initialisation only)."""
        by_type: dict[str, tuple[list[int], list]] = {}
        for name, value in values.items():
            v = self.interface.variables[name]
            vrs, vals = by_type.setdefault(v.transport, ([], []))
            vrs.append(v.value_reference)
            vals.append(value)
        for kind, (vrs, vals) in by_type.items():
            method = {"Real": "setReal", "Integer": "setInteger", "Boolean": "setBoolean",
                      "String": "setString"}[kind]
            try:
                getattr(self.fmu, method)(vrs, vals)
            except FMICallException as e:
                names = [n for n in values if self.interface.variables[n].transport == kind]
                raise self.failure(e.function, e.status, time,
                                   names[0] if len(names) == 1 else None) from None

    def read(self, names: list[str]) -> dict[str, object]:
        """Get named variables (outside the hot path)."""
        result = {}
        for name in names:
            v = self.interface.variables[name]
            method = {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean",
                      "String": "getString"}[v.transport]
            try:
                result[name] = getattr(self.fmu, method)([v.value_reference])[0]
            except FMICallException as e:
                raise self.failure(e.function, e.status, None, name) from None
        return result

    def bind(self, arrays: dict[str, np.ndarray]) -> None:
        """Prepare the per-step call lists (after the master laid out its arrays).

        pulls: (fmi2GetXXX, instance, vrs, n, pointer, name)
        pushes: (source array, sources, view, factor, offset, fmi2SetXXX, instance,
                 vrs, n, pointer, name)
        """
        for t in self.outputs:
            t.function = self.get[t.type]
        for t in self.inputs:
            t.function = self.set[t.type]
        self.pulls = tuple((t.function, self.instance, t.vrs, t.n, t.pointer, f"fmi2Get{t.type}")
                           for t in self.outputs)
        self.pushes = tuple((arrays[t.type], t.sources, t.view, t.factor, t.offset, t.function,
                             self.instance, t.vrs, t.n, t.pointer, f"fmi2Set{t.type}")
                            for t in self.inputs)

    def pull(self, time: float | None) -> None:
        """Read all outputs into the master's arrays."""
        for function, instance, vrs, n, pointer, name in self.pulls:
            status = function(instance, vrs, n, pointer)
            if status > 1:
                raise self.failure(name, status, time)

    def push(self, time: float | None) -> None:
        """Copy connected values into the inputs and set them."""
        for array, sources, view, factor, offset, function, instance, vrs, n, pointer, name \
                in self.pushes:
            array.take(sources, out=view)
            if factor is not None:
                view *= factor
                view += offset
            status = function(instance, vrs, n, pointer)
            if status > 1:
                raise self.failure(name, status, time)

    def fill_inputs(self) -> None:
        """Copy connected values into the input slots without setting them."""
        for array, sources, view, factor, offset, *_ in self.pushes:
            array.take(sources, out=view)
            if factor is not None:
                view *= factor
                view += offset

    def get_state(self, time: float | None) -> bytes:
        if not self.interface.can_serialize_state:
            return None
        state = self.call("getFMUstate", time)
        try:
            return self.call("serializeFMUstate", time, state)
        finally:
            if self.worst < FMI_ERROR:  # after error or fatal: no more calls (see close)
                self.call("freeFMUstate", time, state)

    def set_state(self, data: bytes, time: float | None) -> None:
        state = self.call("deSerializeFMUstate", time, data)
        try:
            self.call("setFMUstate", time, state)
        finally:
            if self.worst < FMI_ERROR:
                self.call("freeFMUstate", time, state)

    def close(self, poisoned: bool = False) -> None:
        """End the instance as the FMI standard allows after its worst status; never raises.

        FMI 2.0 (section 2.1.3) and 3.0 alike: after fatal, no function may be
        called on any instance of that FMU, not even terminate or free (a
        pythonfmu FMU has then already freed its Python objects: one more call is
        a use after free, a segfault); the instance is left as it is (poisoned:
        another instance of the same FMU returned fatal). After error the
        simulation cannot go on with the instance and only reset or free may be
        called: it is freed, not terminated. Otherwise (ok, warning, discard: a
        step that failed) it is terminated, then freed."""
        if self.fmu is None:
            return
        fmu, self.fmu = self.fmu, None
        if poisoned or self.worst >= FMI_FATAL:
            self.abandoned = fmu  # never freed: kept referenced, its library stays loaded
            return
        try:
            if not self.terminated and self.worst < FMI_ERROR:
                fmu.terminate()
        except Exception:
            pass
        try:
            fmu.freeInstance()
        except Exception:
            pass


# FMI 2.0 names of the fmpy calls (Slave's), and their FMI 3.0 counterparts
FMI3_CALLS = {"setReal": "setFloat64", "getReal": "getFloat64", "setInteger": "setInt32",
              "getInteger": "getInt32", "getFMUstate": "getFMUState",
              "setFMUstate": "setFMUState", "freeFMUstate": "freeFMUState",
              "serializeFMUstate": "serializeFMUState",
              "deSerializeFMUstate": "deserializeFMUState"}
FMI3_ACCESS = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


class Slave3(Slave):
    """An instantiated FMI 3.0 co-simulation FMU (fmpy's FMU3Slave), with the
    interface of Slave: the master drives both alike.

    What differs from FMI 2.0: fmi3Get/SetXXX take nValues as well; fmi3Boolean
    is a C bool (1 byte) while the master keeps Booleans as int32 (fmi2Boolean),
    so Boolean transfers go through a bool buffer of their own; fmi3DoStep has
    four more out-arguments (prepared once; terminateSimulation turns the step
    into a failure, status discard); there is no setupExperiment: the start and
    stop time go to fmi3EnterInitializationMode; the FMU state functions are
    spelt with a capital S.
    """

    def __init__(self, name: str, fmu_path: Path, interface: Interface, workdir: Path):
        from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

        self.name = name
        self.interface = interface
        self.step_multiple = 1
        unzip = unpacked(Path(fmu_path), name) \
            if Path(fmu_path).is_file() else Path(fmu_path)
        check_pythonfmu_script(unzip, name, Path(fmu_path).name)
        MESSAGES.pop(name, None)
        messages = MESSAGES.setdefault(name, collections.deque(maxlen=20))

        def log(env, status, category, message):  # FMI 3.0 passes no instance name
            messages.append((status, message.decode("utf-8", "replace") if message else ""))

        try:
            self.fmu = FMU3Slave(guid=interface.guid, unzipDirectory=str(unzip),
                                 modelIdentifier=interface.model_identifier, instanceName=name)
            self.fmu.instantiate(loggingOn=True, logMessage=log)
        except Exception as e:
            raise FMUCallError(f"cannot load {Path(fmu_path).name}: {e}", name,
                               function="fmi3InstantiateCoSimulation") from None
        self.instance = self.fmu.component
        dll = self.fmu.dll
        self.get = {t: getattr(dll, f"fmi3Get{a}") for t, a in FMI3_ACCESS.items()
                    if t != "String"}
        self.set = {t: getattr(dll, f"fmi3Set{a}") for t, a in FMI3_ACCESS.items()
                    if t != "String"}
        event, terminate, early, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
        self._step_flags = (event, terminate, early, last)  # kept alive with the slave
        pointers = tuple(ctypes.byref(f) for f in self._step_flags)
        raw_step = dll.fmi3DoStep

        def do_step(instance, t, dt, no_set_prior):
            status = raw_step(instance, t, dt, no_set_prior, *pointers)
            if status <= 1 and terminate.value:
                messages.append((2, "the FMU asked to terminate the simulation "
                                    "(terminateSimulation)"))
                return 2
            return status

        self.do_step = do_step
        self.step_function = "fmi3DoStep"
        self.outputs = []
        self.inputs = []
        self.terminated = False
        self.worst = 0
        self.start_time, self.stop_time = 0.0, None

    def setup(self, start: float, stop: float | None) -> None:
        self.start_time, self.stop_time = start, stop  # FMI 3.0 has no setupExperiment

    def call(self, function: str, time: float | None, *args):
        if function == "enterInitializationMode":
            args = (None, self.start_time, self.stop_time)
        try:
            return getattr(self.fmu, FMI3_CALLS.get(function, function))(*args)
        except FMICallException as e:
            raise self.failure(e.function, e.status, time) from None

    def write(self, values: dict[str, object], time: float | None) -> None:
        by_type: dict[str, tuple[list[int], list]] = {}
        for name, value in values.items():
            v = self.interface.variables[name]
            vrs, vals = by_type.setdefault(v.transport, ([], []))
            vrs.append(v.value_reference)
            vals.append(value)
        for kind, (vrs, vals) in by_type.items():
            try:
                getattr(self.fmu, f"set{FMI3_ACCESS[kind]}")(vrs, vals)
            except FMICallException as e:
                names = [n for n in values if self.interface.variables[n].transport == kind]
                raise self.failure(e.function, e.status, time,
                                   names[0] if len(names) == 1 else None) from None

    def read(self, names: list[str]) -> dict[str, object]:
        result = {}
        for name in names:
            v = self.interface.variables[name]
            try:
                value = getattr(self.fmu, f"get{FMI3_ACCESS[v.transport]}")([v.value_reference])[0]
            except FMICallException as e:
                raise self.failure(e.function, e.status, None, name) from None
            result[name] = value
        return result

    def bind(self, arrays: dict[str, np.ndarray]) -> None:
        """As Slave.bind, with nValues and a bool buffer for Booleans:
        pulls: (fmi3GetXXX, instance, vrs, n, bool buffer or None, pointer, view, name)
        pushes: (source array, sources, view, factor, offset, fmi3SetXXX, instance,
                 vrs, n, bool buffer or None, pointer, name)"""
        for t in self.outputs:
            t.function = self.get[t.type]
        for t in self.inputs:
            t.function = self.set[t.type]

        def buffer(t):
            if t.type != "Boolean":
                return None, t.pointer
            staging = np.zeros(t.n, dtype=np.bool_)
            t.staging = staging  # kept alive with the transfer
            return staging, staging.ctypes.data_as(ctypes.POINTER(ctypes.c_bool))

        self.pulls = tuple((t.function, self.instance, t.vrs, t.n, *buffer(t), t.view,
                            f"fmi3Get{FMI3_ACCESS[t.type]}") for t in self.outputs)
        self.pushes = tuple((arrays[t.type], t.sources, t.view, t.factor, t.offset, t.function,
                             self.instance, t.vrs, t.n, *buffer(t),
                             f"fmi3Set{FMI3_ACCESS[t.type]}") for t in self.inputs)

    def pull(self, time: float | None) -> None:
        for function, instance, vrs, n, staging, pointer, view, name in self.pulls:
            status = function(instance, vrs, n, pointer, n)
            if status > 1:
                raise self.failure(name, status, time)
            if staging is not None:
                view[:] = staging

    def push(self, time: float | None) -> None:
        for array, sources, view, factor, offset, function, instance, vrs, n, staging, \
                pointer, name in self.pushes:
            array.take(sources, out=view)
            if factor is not None:
                view *= factor
                view += offset
            if staging is not None:
                staging[:] = view
            status = function(instance, vrs, n, pointer, n)
            if status > 1:
                raise self.failure(name, status, time)


def open_slave(name: str, fmu_path: Path, interface: Interface, workdir: Path) -> Slave:
    """The Slave of an FMU: Slave3 for an FMI 3.0 FMU, Slave for FMI 2.0."""
    cls = Slave3 if interface.fmi_version == "3.0" else Slave
    return cls(name, fmu_path, interface, workdir)
