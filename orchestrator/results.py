"""Results: a preallocated buffer filled per step, and the files of a run.

DIR/results.parquet  column `time`, then one column per variable `instance.variable`
DIR/results.csv    the same table as text, when asked for (`formats`), or when
                   pyarrow is not installed
DIR/run.json       what was run: parameters, step, algorithm, versions, wall time,
                   events, and the error if the run failed
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

CHUNK = 4096
NP_TYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}


class ResultBuffer:
    """Rows of (time, Real values, Integer values, Boolean values), growing in chunks.

    `names` per type are the recorded variables (outputs); `frame()` adds the
    connected inputs as copies of their connection's source (with its linear
    transformation): the value an input has at t is what its connection delivers at t.
    """

    def __init__(self, names: dict[str, list[str]], capacity: int = CHUNK):
        self.names = names
        self.rows = 0
        self.times = np.empty(capacity)
        self.data = {t: np.empty((capacity, len(n)), dtype=NP_TYPES[t]) for t, n in names.items()}
        self.filled = [(t, d) for t, d in self.data.items() if d.shape[1]]  # types with columns

    def append(self, time: float, arrays: dict[str, np.ndarray]) -> None:
        row = self.rows
        if row == len(self.times):
            self.grow()
        self.times[row] = time
        for kind, data in self.filled:
            data[row] = arrays[kind]
        self.rows = row + 1

    def grow(self) -> None:
        capacity = 2 * len(self.times)
        times = np.empty(capacity)
        times[:self.rows] = self.times[:self.rows]
        self.times = times
        for kind, data in self.data.items():
            bigger = np.empty((capacity, data.shape[1]), dtype=data.dtype)
            bigger[:self.rows] = data[:self.rows]
            self.data[kind] = bigger
        self.filled = [(t, d) for t, d in self.data.items() if d.shape[1]]

    def frame(self, columns: list[str] | None = None, inputs: dict | None = None):
        """DataFrame of the rows; inputs: {input: (source, factor, offset)}."""
        import pandas as pd

        n = self.rows
        table = {"time": self.times[:n].copy()}
        for kind, data in self.data.items():
            by_column = np.ascontiguousarray(data[:n].T)  # one copy; rows are the columns
            for j, name in enumerate(self.names[kind]):
                column = by_column[j]
                if kind == "Boolean":
                    table[name] = column != 0
                elif kind == "Integer":
                    table[name] = column.astype(np.int64)
                else:
                    table[name] = column
        for name, (source, factor, offset) in (inputs or {}).items():
            column = table[source]
            table[name] = column * factor + offset if (factor, offset) != (1.0, 0.0) \
                else column.copy()
        if columns is not None:
            table = {"time": table["time"], **{c: table[c] for c in columns}}
        return pd.DataFrame(table, copy=False)


RESULT_FILES = ("results.csv", "results.parquet")


RESULT_FILES = {"csv": "results.csv", "parquet": "results.parquet"}


# What write_results writes by default (simulate's `formats`). The command line's
# `run` writes Parquet only unless --csv: at full precision a long run's CSV is
# several times the size of its Parquet file (README, "The orchestrator").
FORMATS = ("csv", "parquet")


def check_formats(formats) -> tuple[str, ...]:
    """formats as a tuple of known result formats (OptionError naming an unknown one)."""
    from .errors import OptionError

    chosen = (formats,) if isinstance(formats, str) else tuple(formats)
    unknown = [f for f in chosen if f not in RESULT_FILES]
    if unknown or not chosen:
        raise OptionError(f"result formats {list(chosen)!r}: expected one or more of "
                          f"{', '.join(RESULT_FILES)}")
    return chosen


def write_results(out: Path, frame, run_info: dict,
                  formats: tuple[str, ...] = FORMATS) -> dict[str, Path]:
    """Write the results in `formats` ("csv", "parquet") and run.json into `out`.

    Without pyarrow the Parquet file cannot be written: the CSV is written in its
    place when it was the only format asked for, so that no results are lost.

    Each file is written to a temporary name in `out`, then renamed into place
    (atomic): a reader never sees half a file. The old run.json goes first and
    the new one comes last, and a results file this run does not write (no
    frame, no pyarrow) is removed: the folder never holds another run's
    results beside this run's run.json."""
    from .outdir import prepare, temporary_name

    out = prepare(Path(out))
    staged: dict[str, Path] = {}
    temporary = [temporary_name(out / n) for n in (*RESULT_FILES.values(), "run.json")]
    try:
        if frame is not None:
            if "parquet" in formats and write_parquet(temporary[1], frame):
                staged["parquet"] = temporary[1]
            if "csv" in formats or "parquet" not in staged:
                staged["csv"] = write_csv(temporary[0], frame)
        run_info = dict(run_info, files={k: RESULT_FILES[k] for k in staged})
        staged["json"] = temporary[2]
        staged["json"].write_text(json.dumps(clean(run_info), indent=2) + "\n")
    except BaseException:
        for tmp in temporary:
            tmp.unlink(missing_ok=True)
        raise
    (out / "run.json").unlink(missing_ok=True)
    written = {}
    for kind, name in RESULT_FILES.items():
        if kind in staged:
            written[kind] = out / name
            os.replace(staged[kind], written[kind])
        else:
            (out / name).unlink(missing_ok=True)
    written["json"] = out / "run.json"
    os.replace(staged["json"], written["json"])
    return written


def write_csv(path: Path, frame) -> Path:
    """frame as CSV, every float to full precision (round-trips exactly).

    pyarrow's C++ writer when pyarrow is installed (a 400 s climb's 20,000 rows
    of ~150 columns: ~0.3 s instead of pandas' ~3 s), else pandas."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        frame.to_csv(path, index=False)
        return Path(path)
    pacsv.write_csv(pa.Table.from_pandas(frame, preserve_index=False), str(path))
    return Path(path)


ZSTD_LEVEL = 12


def write_parquet(path: Path, frame) -> Path | None:
    """frame as Parquet (None without pyarrow): zstd, with the floats' bytes split
    into streams first, which compresses smooth signals about twice as well (a
    300 s climb's 200 columns: 13 MB instead of 25 MB); values are exact. Level
    ZSTD_LEVEL (chosen): 5% smaller than zstd's default for 0.3 s more on that
    record; higher levels gain 1% more for several seconds."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    table = pa.Table.from_pandas(frame, preserve_index=False)
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    pq.write_table(table, str(path), compression="zstd", compression_level=ZSTD_LEVEL,
                   use_dictionary=False, use_byte_stream_split=floats or False)
    return Path(path)


def clean(value):
    """JSON-safe copy: non-finite floats become strings, paths strings."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return clean(value.item())
    if isinstance(value, Path):
        return str(value)
    return value
