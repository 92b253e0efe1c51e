"""A one-line progress bar on stderr, shown only for runs longer than a second."""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, stop: float, stream=None, delay: float = 1.0, width: int = 30):
        self.stream = stream or sys.stderr
        self.stop = stop
        self.delay = delay
        self.width = width
        self.started = time.perf_counter()
        self.last_draw = 0.0
        self.shown = False

    @staticmethod
    def wanted(quiet: bool, stream=None) -> bool:
        stream = stream or sys.stderr
        return not quiet and hasattr(stream, "isatty") and stream.isatty()

    def update(self, fraction: float, t: float) -> None:
        now = time.perf_counter()
        elapsed = now - self.started
        if elapsed < self.delay or (now - self.last_draw < 0.1 and fraction < 1.0):
            return
        self.last_draw = now
        self.shown = True
        filled = int(self.width * min(1.0, fraction))
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r[{bar}] {100 * fraction:5.1f}%  t={t:.6g}/{self.stop:.6g}"
                          f"  {elapsed:6.1f} s  ")
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
