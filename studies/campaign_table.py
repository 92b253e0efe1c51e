"""The results table of a campaign: one row per finished sample, crash-safe.

Layout in the campaign folder DIR:

    DIR/samples/part-<stamp>-<n>.parquet   one file per appended batch of rows
    DIR/traces/part-<stamp>-<n>.parquet    the samples' downsampled time series
                                           (long format: sample, time, columns)

(`.csv` instead of `.parquet` when pyarrow is not installed.) Each part is
written to a temporary name and renamed into place, so a row is either wholly
in the table or not at all, whatever kills the process: a campaign interrupted
at any moment keeps every sample appended before. `read()` concatenates the
parts; a sample recorded twice (a failed sample retried) keeps its latest row.
`compact()` merges the parts into one (the merged file is renamed into place
before the merged parts are removed; a crash in between leaves duplicates,
which `read()` drops).

Only one process writes a table: the campaign's client (studies/sweep.py).
Read it with `read_table(DIR)` (or pandas.read_parquet(DIR / "samples") when no
sample was retried).
"""
from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

KEY = "sample"
TEXT_COLUMNS = ("status", "error", "worker", "algorithm")


def parquet_available() -> bool:
    try:  # the import is the probe (and keeps pyarrow out of the module's import)
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


class PartTable:
    """A folder of part files forming one table (see the module docstring)."""

    def __init__(self, folder: Path, fmt: str | None = None):
        self.folder = Path(folder)
        self.fmt = fmt or ("parquet" if parquet_available() else "csv")
        if self.fmt not in ("parquet", "csv"):
            raise ValueError(f"table format {self.fmt!r}: parquet or csv")
        self.folder.mkdir(parents=True, exist_ok=True)
        self._counter = itertools.count()

    def parts(self) -> list[Path]:
        return sorted(p for p in self.folder.iterdir()
                      if p.name.startswith("part-") and p.suffix == f".{self.fmt}")

    def _name(self, tag: str = "") -> Path:
        stamp = f"{time.time_ns():020d}-{os.getpid()}-{next(self._counter):06d}"
        return self.folder / f"part-{stamp}{tag}.{self.fmt}"

    def _write(self, frame, path: Path) -> Path:
        tmp = path.with_name(f".tmp-{path.name}")
        if self.fmt == "parquet":
            frame.to_parquet(tmp, index=False)
        else:
            frame.to_csv(tmp, index=False)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        return path

    def append(self, frame) -> Path | None:
        """Write the rows of `frame` as one new part; return its path."""
        if frame is None or len(frame) == 0:
            return None
        return self._write(frame, self._name())

    def _read_part(self, path: Path):
        # pandas here and below, not at the top: `python -m orchestrator` loads
        # this module (through sweep's subcommand), and pandas is slow to import
        import pandas as pd

        if self.fmt == "parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path, keep_default_na=False, na_values=[""])

    def read_parts(self, parts=None):
        import pandas as pd  # not at the top: see _read_part

        frames = [self._read_part(p) for p in (self.parts() if parts is None else parts)]
        frames = [f for f in frames if len(f)]
        if not frames:
            return pd.DataFrame()
        return pd.concat(frames, ignore_index=True)

    def compact(self, dedupe=None) -> Path | None:
        """Merge every part into one (dedupe(frame) -> frame applied first)."""
        parts = self.parts()
        if len(parts) <= 1:
            return parts[0] if parts else None
        frame = self.read_parts(parts)
        if dedupe is not None:
            frame = dedupe(frame)
        merged = self._write(frame, self._name("-compact"))
        for p in parts:
            p.unlink(missing_ok=True)
        return merged


class CampaignTable:
    """Sample rows (keyed by `sample`) and their traces, in a campaign folder."""

    def __init__(self, folder, fmt: str | None = None):
        self.folder = Path(folder)
        self.samples = PartTable(self.folder / "samples", fmt)
        self.traces = PartTable(self.folder / "traces", self.samples.fmt)

    @property
    def fmt(self) -> str:
        return self.samples.fmt

    def append(self, row: dict, trace=None) -> None:
        """Record one finished sample: its trace first, then its row (the row is
        what marks the sample finished, so a crash between the two only leaves
        an orphan trace, which read_traces ignores)."""
        import pandas as pd  # not at the top: see PartTable._read_part

        if trace is not None and len(trace):
            trace = trace.copy()
            trace.insert(0, KEY, int(row[KEY]))
            trace.insert(1, "recorded_at", float(row["finished_at"]))
            self.traces.append(trace)
        self.samples.append(pd.DataFrame([row]))

    def read(self):
        """One row per sample (the latest when a sample was recorded twice), by sample."""
        frame = latest_rows(self.samples.read_parts())
        for column in TEXT_COLUMNS:  # CSV reads "" back as missing
            if column in frame:
                values = frame[column].astype(object)
                frame[column] = values.where(values.notna(), "").astype(str)
        return frame

    def finished(self, include_failed: bool = True) -> set[int]:
        frame = self.read()
        if frame.empty:
            return set()
        if not include_failed:
            frame = frame[frame["status"] == "ok"]
        return {int(s) for s in frame[KEY]}

    def read_traces(self):
        """Traces of the samples in read(), each from the same recording as its row."""
        traces = self.traces.read_parts()
        rows = self.read()
        if traces.empty or rows.empty:
            return traces
        keep = rows.set_index(KEY)["finished_at"]
        wanted = traces[KEY].map(keep)
        return traces[(traces["recorded_at"] - wanted).abs() < 1e-6].reset_index(drop=True)

    def compact(self) -> None:
        self.samples.compact(latest_rows)
        rows = self.read()
        if rows.empty:
            return
        keep = rows.set_index(KEY)["finished_at"]

        def current(traces):
            wanted = traces[KEY].map(keep)
            return traces[(traces["recorded_at"] - wanted).abs() < 1e-6]

        self.traces.compact(current)


def latest_rows(frame):
    if frame.empty:
        return frame
    frame = frame.sort_values([KEY, "finished_at"], kind="stable")
    return frame.drop_duplicates(KEY, keep="last").reset_index(drop=True)


def read_table(folder):
    """The sample table of a campaign folder (see CampaignTable.read)."""
    folder = Path(folder)
    fmt = "parquet" if any((folder / "samples").glob("part-*.parquet")) else "csv"
    return CampaignTable(folder, fmt).read()
