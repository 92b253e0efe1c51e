"""Errors of the orchestrator.

Every error is one line that names what is known of where it happened: the
component, the variable and the simulation time. The CLI prints it and exits
non-zero; the Python API raises it (with the results up to the failure
attached as `.results` when the run had started).
"""
from __future__ import annotations


def format_time(t: float) -> str:
    """A simulation time [s] as messages print it: rounded to 1e-9 s, which no
    communication step resolves finer, so that 110.26000000000001 prints 110.26."""
    return f"{round(float(t), 9):.15g}"


class OrchestratorError(Exception):
    """Base class: a one-line message with component, variable and time."""

    def __init__(self, message: str, component: str | None = None,
                 variable: str | None = None, time: float | None = None):
        super().__init__(message)
        self.message = message
        self.component = component
        self.variable = variable
        self.time = time
        self.phase: str | None = None  # loading, initialization, stepping
        self.results = None  # pandas.DataFrame up to the failure, when there is one
        self.run = None  # what run.json holds, for a failure in a run (simulate)

    def where(self) -> str:
        if self.component and self.variable:
            return f"{self.component}.{self.variable}"
        return self.component or self.variable or "system"

    def __str__(self) -> str:
        when = "before start" if self.time is None else f"t={format_time(self.time)}"
        if self.phase:
            when += f", {self.phase}"
        return " ".join(f"{self.where()} ({when}): {self.message}".split())


class OptionError(OrchestratorError):
    """An option (stop time, step, ...) out of its range: the message says which."""

    def __str__(self) -> str:
        return self.message


class SystemFileError(OrchestratorError):
    """The SSP file or an FMU file is missing, malformed or unsafe."""


class UnsafeArchiveError(SystemFileError):
    """A zip entry would unpack outside its folder."""


class WiringError(OrchestratorError):
    """A connection names an unknown port, mismatches type/unit/causality."""


class AlgebraicLoopError(OrchestratorError):
    """The outputs depend on themselves through direct feedthrough."""


class CausalityError(OrchestratorError):
    """A write that the FMI causality/variability rules forbid."""


class SwapError(OrchestratorError):
    """A replacement FMU lacks ports that its connections use."""


class FMUCallError(OrchestratorError):
    """An FMI function returned error or fatal (or discard)."""

    def __init__(self, message, component=None, variable=None, time=None,
                 function: str | None = None, status: int | None = None):
        super().__init__(message, component, variable, time)
        self.function = function
        self.status = status


class CheckpointError(OrchestratorError):
    """A checkpoint cannot be written or does not fit this system."""
