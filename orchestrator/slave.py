"""One loaded FMU: fmpy's FMU2Slave (FMI 2.0) or FMU3Slave (FMI 3.0) plus raw
FMI calls on preallocated buffers.

fmpy's FMU2Slave.getReal/setReal build new ctypes arrays on every call. The
master instead calls the FMI functions themselves (the ctypes functions fmpy
loaded, `fmu.dll.fmi2GetReal` ...) with value-reference arrays and value
pointers prepared once (see `Transfer`), and checks the returned status.

One `Slave` drives both versions from a table of the version's calls
(`FmiCalls`: FMI2, FMI3): the function names, the fmpy class and how it is
instantiated, the doStep and get/set calls as the master calls them, whether
the start time goes to setupExperiment or enterInitializationMode.
`open_slave` picks the table by the FMU's fmiVersion.

Log messages of all FMI 2.0 FMUs go to one logger callback that keeps the
last messages of each instance, so that an error can quote what the FMU said
(an FMI 3.0 logger is told no instance name: each FMI 3.0 instance gets a
callback of its own).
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


def check_pythonfmu_script(unzip: Path, component: str, fmu_name: str) -> bool:
    """Refuse a pythonfmu script that differs from one of the same name already loaded;
    True for a pythonfmu FMU (it has resources/slavemodule.txt, pythonfmu's marker).

    All pythonfmu FMUs of a process share one interpreter and sys.modules: a
    second, different script of the same module name would silently run the
    first one's code.
    """
    marker = Path(unzip) / "resources" / "slavemodule.txt"
    if not marker.is_file():
        return False
    module = marker.read_text(errors="replace").strip()
    if not module.isidentifier():
        raise SystemFileError(f"resources/slavemodule.txt of {fmu_name} names {module[:80]!r}, "
                              "not a Python module name", component)
    script = marker.parent / f"{module}.py"
    if not script.is_file():
        return True
    digest = hashlib.sha256(script.read_bytes()).hexdigest()
    known = SCRIPTS.setdefault(module, (digest, f"{component} ({fmu_name})"))
    if known[0] != digest:
        raise SystemFileError(
            f"its pythonfmu script {module}.py differs from the {module}.py already loaded "
            f"in this process by {known[1]}: pythonfmu FMUs share one interpreter, so run it "
            "in a new process (or rename the script)", component)
    return True


def per_step_library(dll, embeds_python: bool):
    """The FMU's library again (same handle), for the calls the master makes every step.

    Its function objects are not fmpy's: the get/set ones carry no argtypes, so
    ctypes converts no argument (about 0.9 us a call measured); bind() passes
    each one as the C type itself (c_void_p, c_size_t, the arrays).

    A pythonfmu FMU's functions are called through ctypes.PyDLL, which keeps the
    GIL: such a function takes the GIL at once (PyGILState_Ensure) to run the
    FMU's Python code in this thread, and CDLL's release and retake cost about
    2 us a call measured (half of the FMI layer's time in the guided climb).
    Another FMU keeps CDLL, which releases the GIL: its native code may wait for
    threads of its own that call back into Python (the logger).
    """
    kind = ctypes.PyDLL if embeds_python else ctypes.CDLL
    return kind(dll._name, handle=dll._handle)


def bare_like(bare, dll, name: str):
    """bare's function `name`, with the argument and result types fmpy gave it."""
    function = getattr(bare, name)
    template = getattr(dll, name)
    function.argtypes, function.restype = template.argtypes, template.restype
    return function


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


class FmiCalls:
    """The calls of one FMI version, as the master's Slave makes them.

    fmi_version; prefix of the C functions (fmi2, fmi3); access: port type ->
    the name fmpy and the C functions give it (fmi2GetReal / fmi3GetFloat64,
    fmpy setReal / setFloat64); renamed: fmpy's FMI 2.0 method names -> this
    version's; instantiate: the C function named when loading fails;
    open(slave, unzip): the instantiated fmpy FMU; do_step(slave, raw): the
    function the master calls as do_step(instance, t, dt, noSetPrior), made
    of the raw fmi2DoStep or fmi3DoStep;
    transfer(raw, t, get): the function the master calls as f(instance, vrs,
    n, pointer) for the Transfer t (get: an output); setup_experiment: the
    start and stop time go to setupExperiment (FMI 2.0) or else to
    enterInitializationMode (FMI 3.0)."""

    def __init__(self, fmi_version, prefix, access, renamed, instantiate, open, do_step,
                 transfer, setup_experiment):
        self.fmi_version, self.prefix = fmi_version, prefix
        self.access, self.renamed = access, renamed
        self.instantiate, self.open, self.do_step = instantiate, open, do_step
        self.transfer, self.setup_experiment = transfer, setup_experiment

    def function_name(self, kind: str, type_name: str) -> str:
        """The C function of a get or set (kind "Get", "Set") of a port type."""
        return f"{self.prefix}{kind}{self.access[type_name]}"


def _open_fmi2(slave: Slave, unzip: Path):
    interface = slave.interface
    fmu = FMU2Slave(guid=interface.guid, unzipDirectory=str(unzip),
                    modelIdentifier=interface.model_identifier, instanceName=slave.name)
    fmu.instantiate(callbacks=CALLBACKS, loggingOn=True)
    return fmu


def _open_fmi3(slave: Slave, unzip: Path):
    from fmpy.fmi3 import FMU3Slave

    messages = MESSAGES.setdefault(slave.name, collections.deque(maxlen=20))

    def log(env, status, category, message):  # FMI 3.0 passes no instance name
        messages.append((status, message.decode("utf-8", "replace") if message else ""))

    interface = slave.interface
    fmu = FMU3Slave(guid=interface.guid, unzipDirectory=str(unzip),
                    modelIdentifier=interface.model_identifier, instanceName=slave.name)
    fmu.instantiate(loggingOn=True, logMessage=log)
    return fmu


def _do_step_fmi3(slave: Slave, raw_step):
    """fmi3DoStep with its four out-arguments prepared once; terminateSimulation
    turns the step into a failure (status discard)."""
    from fmpy.fmi3 import fmi3Boolean, fmi3Float64

    messages = MESSAGES.setdefault(slave.name, collections.deque(maxlen=20))
    event, terminate, early, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
    slave._step_flags = (event, terminate, early, last)  # kept alive with the slave
    pointers = tuple(ctypes.byref(f) for f in slave._step_flags)

    def do_step(instance, t, dt, no_set_prior):
        status = raw_step(instance, t, dt, no_set_prior, *pointers)
        if status <= 1 and terminate.value:
            messages.append((2, "the FMU asked to terminate the simulation "
                                "(terminateSimulation)"))
            return 2
        return status

    return do_step


def _transfer_fmi3(raw, t: Transfer, get: bool):
    """fmi3Get/SetXXX take nValues as well; fmi3Boolean is a C bool (1 byte) while
    the master keeps Booleans as int32 (fmi2Boolean): Booleans go through a bool
    buffer of their own (kept alive with the transfer)."""
    if t.type != "Boolean":
        def call(instance, vrs, n, pointer):
            return raw(instance, vrs, n, pointer, n)
        return call
    staging = t.staging = np.zeros(t.n, dtype=np.bool_)
    bools = staging.ctypes.data_as(ctypes.POINTER(ctypes.c_bool))
    view = t.view
    if get:
        def call(instance, vrs, n, pointer):
            status = raw(instance, vrs, n, bools, n)
            if status <= 1:
                view[:] = staging
            return status
    else:
        def call(instance, vrs, n, pointer):
            staging[:] = view
            return raw(instance, vrs, n, bools, n)
    return call


FMI2 = FmiCalls(
    "2.0", "fmi2",
    {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"},
    {}, "fmi2Instantiate", _open_fmi2, lambda slave, raw: raw,
    lambda raw, t, get: raw, setup_experiment=True)
FMI3 = FmiCalls(
    "3.0", "fmi3",
    {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"},
    {"setReal": "setFloat64", "getReal": "getFloat64", "setInteger": "setInt32",
     "getInteger": "getInt32", "getFMUstate": "getFMUState", "setFMUstate": "setFMUState",
     "freeFMUstate": "freeFMUState", "serializeFMUstate": "serializeFMUState",
     "deSerializeFMUstate": "deserializeFMUState"},
    "fmi3InstantiateCoSimulation", _open_fmi3, _do_step_fmi3, _transfer_fmi3,
    setup_experiment=False)
FMI_CALLS = {"2.0": FMI2, "3.0": FMI3}


class Slave:
    """An instantiated FMU with its raw FMI functions; `fmi`: the version's calls
    (FMI2 or FMI3), the master drives both alike."""

    def __init__(self, name: str, fmu_path: Path, interface: Interface, workdir: Path,
                 fmi: FmiCalls = FMI2):
        self.name = name
        self.interface = interface
        self.fmi = fmi
        self.step_multiple = 1
        unzip = unpacked(Path(fmu_path), name) \
            if Path(fmu_path).is_file() else Path(fmu_path)
        self.embeds_python = check_pythonfmu_script(unzip, name, Path(fmu_path).name)
        MESSAGES.pop(name, None)  # messages of an earlier instance of that name
        try:
            self.fmu = fmi.open(self, unzip)
        except Exception as e:
            raise FMUCallError(f"cannot load {Path(fmu_path).name}: {e}", name,
                               function=fmi.instantiate) from None
        self.instance = self.fmu.component
        dll = self.fmu.dll
        bare = per_step_library(dll, self.embeds_python)
        self.get = {t: getattr(bare, fmi.function_name("Get", t)) for t in NP_TYPES}
        self.set = {t: getattr(bare, fmi.function_name("Set", t)) for t in NP_TYPES}
        self.do_step = fmi.do_step(self, bare_like(bare, dll, f"{fmi.prefix}DoStep"))
        self.step_function = f"{fmi.prefix}DoStep"  # named in a failed step's error
        self.outputs: list[Transfer] = []
        self.inputs: list[Transfer] = []
        self.terminated = False
        self.worst = 0  # the worst status a call returned (FMI_ERROR, FMI_FATAL: see close)
        self.start_time, self.stop_time = 0.0, None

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
        """Call an fmpy method by its FMU2Slave name (the version's name is called);
        FMI errors become FMUCallError."""
        if function == "enterInitializationMode" and not self.fmi.setup_experiment:
            args = (None, self.start_time, self.stop_time)  # FMI 3.0: the times go here
        try:
            return getattr(self.fmu, self.fmi.renamed.get(function, function))(*args)
        except FMICallException as e:
            raise self.failure(e.function, e.status, time) from None

    # ----- life cycle -------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        self.start_time, self.stop_time = start, stop
        if self.fmi.setup_experiment:  # FMI 3.0 has none: see call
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
            try:
                getattr(self.fmu, f"set{self.fmi.access[kind]}")(vrs, vals)
            except FMICallException as e:
                names = [n for n in values if self.interface.variables[n].transport == kind]
                raise self.failure(e.function, e.status, time,
                                   names[0] if len(names) == 1 else None) from None

    def read(self, names: list[str]) -> dict[str, object]:
        """Get named variables (outside the hot path)."""
        result = {}
        for name in names:
            v = self.interface.variables[name]
            try:
                result[name] = getattr(self.fmu, f"get{self.fmi.access[v.transport]}")(
                    [v.value_reference])[0]
            except FMICallException as e:
                raise self.failure(e.function, e.status, None, name) from None
        return result

    def bind(self, arrays: dict[str, np.ndarray]) -> None:
        """Prepare the per-step call lists (after the master laid out its arrays).

        pulls: (get, instance, vrs, n, pointer, name)
        pushes: (source array, sources, view, factor, offset, set, instance,
                 vrs, n, pointer, name)
        get, set: called as f(instance, vrs, n, pointer) with instance a c_void_p and
        n a c_size_t (the functions have no argtypes), the raw fmi2Get/SetXXX
        itself (FMI 2.0) or what the version's table makes of fmi3Get/SetXXX
        (FmiCalls.transfer); name: the C function, named in an error.
        """
        for t in self.outputs:
            t.function = self.get[t.type]
        for t in self.inputs:
            t.function = self.set[t.type]
        fmi = self.fmi
        instance = ctypes.c_void_p(self.instance)   # the functions have no argtypes
        self.pulls = tuple((fmi.transfer(t.function, t, True), instance, t.vrs,
                            ctypes.c_size_t(t.n), t.pointer, fmi.function_name("Get", t.type))
                           for t in self.outputs)
        self.pushes = tuple((arrays[t.type], t.sources, t.view, t.factor, t.offset,
                             fmi.transfer(t.function, t, False), instance, t.vrs,
                             ctypes.c_size_t(t.n), t.pointer, fmi.function_name("Set", t.type))
                            for t in self.inputs)

    def pull(self, time: float | None) -> None:
        """Read all outputs into the master's arrays."""
        for function, instance, vrs, n, pointer, name in self.pulls:
            status = function(instance, vrs, n, pointer)
            if status > 1:
                raise self.failure(name, status, time)

    def push(self, time: float | None) -> None:
        """Copy connected values into the inputs and set them."""
        # view[:] = array[sources], not array.take(sources, out=view): take releases the
        # GIL whatever the size, and in a process with other Python threads (a Dask
        # worker's event loop, a host's GUI) each release hands the GIL over, at about
        # ten times the cost of the copy (docs/performance.md, "Issue 24, step 5"); the
        # fancy index keeps it (numpy releases it there only above 500 elements), at the
        # price of a small temporary array per push, as fast as take here
        for array, sources, view, factor, offset, function, instance, vrs, n, pointer, name \
                in self.pushes:
            view[:] = array[sources]
            if factor is not None:
                view *= factor
                view += offset
            status = function(instance, vrs, n, pointer)
            if status > 1:
                raise self.failure(name, status, time)

    def fill_inputs(self) -> None:
        """Copy connected values into the input slots without setting them."""
        for array, sources, view, factor, offset, *_ in self.pushes:
            view[:] = array[sources]   # as push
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


def open_slave(name: str, fmu_path: Path, interface: Interface, workdir: Path) -> Slave:
    """The Slave of an FMU, with the calls of its FMI version (FMI3 for an FMI 3.0
    FMU, FMI2 otherwise)."""
    fmi = FMI3 if interface.fmi_version == "3.0" else FMI2
    return Slave(name, fmu_path, interface, workdir, fmi)
