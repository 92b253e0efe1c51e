"""PortSlave: a pythonfmu Fmi2Slave driven by a PORTS declaration.

The FMI adapter of the components (hypersonic.components): an FMU script is

    from hypersonic.components.plant import Plant as PlantSpec
    from fmus.framework.slave import spec_slave

    class Plant(spec_slave(PlantSpec)):
        pass

(pythonfmu instantiates the class defined in the script). PortSlave is the
FMI 2.0 adapter of fmus.framework.behaviour.PortBehaviour, which holds what
does not depend on the FMI version (ports, fast get/set, outputs freshness,
held commands, input checks, the data-only FMU state, the reference-count
cure); fmus.framework.slave3.PortSlave3 is the FMI 3.0 one. This module adds
pythonfmu 0.7.0's variables and statuses, fmi2SetupExperiment
(`self.start_time` holds its start time), do_step's FMI 2.0 statuses, the
logger flag and the script-globals cure below.

Call sequence (pythonfmu 0.7.0 calls these Python methods):
  __init__          at fmi2Instantiate (and at build time: keep it side-effect free)
  exit_initialization_mode -> check parameters -> setup() -> compute_outputs()
  do_step(t, dt)    -> check inputs finite -> step(t, dt)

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

pythonfmu 0.7.0 bugs worked around: the reference counts its C++ layer drops on
every Python exception (PortBehaviour, compensate_decref).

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
import sys

from pythonfmu import Fmi2Slave
from pythonfmu._version import __version__ as PYTHONFMU_VERSION
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from hypersonic.components.base import Component, ComponentError
from hypersonic.components.ports import Port

from . import exit_guard
from .behaviour import (FmuError, FmuState, PortBehaviour, _incref,  # noqa: F401 - API
                        accessors, compensate_decref, make_getter, make_setter, refuse_type,
                        spec_class, survive_exceptions)

VARIABLE_CLASSES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}


CALLBACKS = (
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode",
    "do_step", "terminate", "get_real", "get_integer", "get_boolean", "get_string",
    "set_real", "set_integer", "set_boolean", "set_string", "_get_fmu_state",
    "_set_fmu_state",
)
# The layout of pythonfmu 0.7.0's C++ logger is known here (PortSlave.host_logs)
LOGGER_LAYOUT = sys.platform.startswith("linux") and PYTHONFMU_VERSION == "0.7.0"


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


class PortSlave(PortBehaviour, Fmi2Slave, Component):
    """Base class for our FMI 2.0 FMUs. See the module docstring."""

    _CALLBACKS = CALLBACKS
    _TOKEN = "guid"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.__module__ != __name__:   # a class of an FMU script (not spec_slave's)
            _keep_script_globals(cls)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if "logger" in kwargs:  # fmi2Instantiate (the builder's instance has no logger)
            exit_guard.install()  # pythonfmu's use after free at exit: see exit_guard.py
        self._logger_address = kwargs.get("logger")   # see host_logs()
        self.reset_ports()
        for port in self.PORTS:
            self.register_variable(make_variable(port))
        self._init_ports()

    def warn(self, message: str) -> None:
        """A component's warning: logged with fmi2Warning."""
        self.log(message, Fmi2Status.warning)

    # ----- pythonfmu callbacks of FMI 2.0 only (the others: PortBehaviour) -----
    @survive_exceptions
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = start_time

    def do_step(self, current_time: float, step_size: float) -> bool:
        # PortBehaviour._advance written out: the hot path of a run
        try:
            if self._inputs_unchecked:
                self.check_inputs()
                self._inputs_unchecked = False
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

    # ----- fast get/set (one dict lookup per value reference) --------------------
    get_real, get_integer, get_boolean, set_real, set_integer, set_boolean = accessors()
    get_string = set_string = refuse_type("String")


def spec_slave(spec: type) -> type:
    """The PortSlave of a component spec (a Component subclass): the spec's
    ports, state and behaviour, the FMI callbacks of PortSlave. An FMU script
    subclasses it (`class Plant(spec_slave(PlantSpec)): pass`), as pythonfmu
    instantiates a class defined in the script."""
    return spec_class(spec, PortSlave, "Slave")
