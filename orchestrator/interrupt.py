"""Ctrl-C (SIGINT), SIGTERM and SIGHUP during a run: noticed between communication steps.

The FMUs' Python code runs in this process (pythonfmu calls it from fmi2DoStep
and the other FMI functions). Python's default SIGINT handler raises
KeyboardInterrupt wherever the interpreter happens to be, most often inside
such a callback, where pythonfmu turns it into fmi2Fatal: the run then ended
as "fmi2DoStep failed (fatal): KeyboardInterrupt()" with rc 1 in 4 of 5
tries. guard() installs, for the duration of a run, a handler that only sets a
flag; the master checks it after each step (outside every FMU call) and
raises Interrupted there, and simulate() writes the results so far. A second
signal raises Interrupted at once (for an FMU that does not return: raised in
the FMU's Python code, pythonfmu returns fatal, and the master calls nothing
more on that FMU); the run is then reported as interrupted too.

SIGTERM and SIGHUP are handled like Ctrl-C: `handle_termination()` (the
command line calls it first) makes them raise Interrupted outside a run, as
SIGINT raises KeyboardInterrupt, and guard() takes them over during a run. The
exit code of an interrupted command is 128 + the signal's number
(`exit_code`): 130, 143, 129.

Limit: a signal is handled by Python only when the interpreter runs. An FMU
hanging in native code that never returns to Python (not a pythonfmu FMU) is
ended by neither signal; SIGKILL is then the way out, and nothing is written.
"""
from __future__ import annotations

import contextlib
import signal
import threading

from .errors import format_time

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                if hasattr(signal, name))


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Interrupted(KeyboardInterrupt):
    """The run was interrupted by a signal (SIGINT, SIGTERM, SIGHUP); .results
    holds the results so far, .signum the signal."""

    results = None
    run = None  # what run.json holds (simulate)

    def __init__(self, message: str = "interrupted", signum: int = signal.SIGINT):
        super().__init__(message)
        self.signum = signum


def exit_code(error: BaseException) -> int:
    """128 + the signal's number (130 for Ctrl-C and a plain KeyboardInterrupt)."""
    return 128 + getattr(error, "signum", signal.SIGINT)


def describe(error: BaseException) -> str:
    """"interrupted" for Ctrl-C, "interrupted by SIGTERM" for the others."""
    signum = getattr(error, "signum", signal.SIGINT)
    return "interrupted" if signum == signal.SIGINT else f"interrupted by {signal_name(signum)}"


def raise_interrupted(signum, frame):
    raise Interrupted(f"interrupted by {signal_name(signum)}", signum)


def handle_termination() -> None:
    """SIGTERM and SIGHUP raise Interrupted (as SIGINT raises KeyboardInterrupt), in
    the main thread, where their handler is the default one."""
    if threading.current_thread() is not threading.main_thread():
        return
    for signum in SIGNALS:
        if signum != signal.SIGINT and signal.getsignal(signum) is signal.SIG_DFL:
            signal.signal(signum, raise_interrupted)


class Flag:
    """Set by the signal handler; `set` is read once per communication step."""

    def __init__(self):
        self.set = False
        self.signum = signal.SIGINT
        self.held = False  # True while the results are written: a second signal waits

    def __bool__(self) -> bool:
        return self.set

    def error(self, time: float | None = None, cause: str = "") -> Interrupted:
        where = "" if time is None else f" at t={format_time(time)}"
        name = "" if self.signum == signal.SIGINT else f" by {signal_name(self.signum)}"
        return Interrupted(f"interrupted{name}{where}{cause}", self.signum)

    def check(self, time: float | None = None) -> None:
        if self.set:
            raise self.error(time)


# the handlers guard() takes over: Python's defaults and handle_termination's
_TAKEN_OVER = (signal.default_int_handler, signal.SIG_DFL, raise_interrupted)


@contextlib.contextmanager
def guard():
    """A Flag that SIGINT, SIGTERM or SIGHUP sets while the block runs (main thread,
    signals whose handler is the default one or handle_termination's; elsewhere
    the flag stays unset and nothing changes)."""
    flag = Flag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag.set and not flag.held:
            raise flag.error()
        if not flag.set:
            flag.set = True
            flag.signum = signum

    previous = {}
    for signum in SIGNALS:
        if signal.getsignal(signum) in _TAKEN_OVER:
            previous[signum] = signal.signal(signum, handler)
    try:
        yield flag
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
