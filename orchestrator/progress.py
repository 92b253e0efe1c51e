"""The one progress bar: a line on stderr, redrawn in place, on a terminal only.

Bar draws `[####------] text`; Progress is the run's bar (simulate(): the
fraction of the stop time, shown only for runs longer than a second), and the
studies' campaigns draw their own text on a Bar.
"""
from __future__ import annotations

import sys
import time


def on_terminal(quiet: bool, stream=None) -> bool:
    """Whether a bar is drawn at all: not quiet and the stream is a terminal."""
    stream = stream or sys.stderr
    return not quiet and hasattr(stream, "isatty") and stream.isatty()


class Bar:
    def __init__(self, quiet: bool = False, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width
        self.show = on_terminal(quiet, self.stream)
        self.shown = False

    def draw(self, fraction: float, text: str) -> None:
        if not self.show:
            return
        filled = int(self.width * min(1.0, max(0.0, fraction)))
        self.stream.write(f"\r[{'#' * filled}{'-' * (self.width - filled)}] {text}  ")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


class Progress(Bar):
    """A run's bar: t of the stop time, drawn after `delay` seconds, at most ten
    times a second."""

    def __init__(self, stop: float, stream=None, delay: float = 1.0, width: int = 30):
        super().__init__(False, stream, width)
        self.show = True  # the caller asked Progress.wanted()
        self.stop = stop
        self.delay = delay
        self.started = time.perf_counter()
        self.last_draw = 0.0

    @staticmethod
    def wanted(quiet: bool, stream=None) -> bool:
        return on_terminal(quiet, stream)

    def update(self, fraction: float, t: float) -> None:
        now = time.perf_counter()
        elapsed = now - self.started
        if elapsed < self.delay or (now - self.last_draw < 0.1 and fraction < 1.0):
            return
        self.last_draw = now
        self.draw(fraction, f"{100 * fraction:5.1f}%  t={t:.6g}/{self.stop:.6g}  "
                            f"{elapsed:6.1f} s")
