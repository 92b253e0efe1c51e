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

from .errors import OptionError
from .outdir import OutputError, prepare, temporary_name

CHUNK = 4096
RESULT_FILES = {"csv": "results.csv", "parquet": "results.parquet"}
NP_TYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}


class ResultBuffer:
    """Rows of (time, Real values, Integer values, Boolean values), growing in chunks.

    `names` per type are the recorded variables (outputs); `frame()` adds the
    connected inputs as copies of their connection's source (with its linear
    transformation): the value an input has at t is what its connection delivers at t.

    With a `sink` (a ResultStream) every full buffer is written to it before the
    buffer grows; with keep=False as well, the rows written are then dropped and
    the buffer starts again from its first row: memory stays at one buffer
    whatever the run's length (`total` counts every row, `frame()` holds those
    not dropped). Per step the cost is the same test as without.
    """

    def __init__(self, names: dict[str, list[str]], capacity: int = CHUNK, sink=None,
                 keep: bool = True):
        self.names = names
        self.rows = 0
        self.times = np.empty(capacity)
        self.data = {t: np.empty((capacity, len(n)), dtype=NP_TYPES[t]) for t, n in names.items()}
        self.filled = [(t, d) for t, d in self.data.items() if d.shape[1]]  # types with columns
        self.sink = sink
        self.keep = keep
        self.flushed = 0  # rows [0, flushed) of the buffer are written to the sink
        self.dropped = 0  # rows written and dropped before the buffer's first row

    @property
    def total(self) -> int:
        return self.dropped + self.rows

    def append(self, time: float, arrays: dict[str, np.ndarray]) -> None:
        row = self.rows
        if row == len(self.times):
            self.grow()
            row = self.rows
        self.times[row] = time
        for kind, data in self.filled:
            data[row] = arrays[kind]
        self.rows = row + 1

    def grow(self) -> None:
        if self.sink is not None:
            self.flush()
            if not self.keep:
                self.dropped += self.rows
                self.rows = self.flushed = 0
                return
        capacity = 2 * len(self.times)
        times = np.empty(capacity)
        times[:self.rows] = self.times[:self.rows]
        self.times = times
        for kind, data in self.data.items():
            bigger = np.empty((capacity, data.shape[1]), dtype=data.dtype)
            bigger[:self.rows] = data[:self.rows]
            self.data[kind] = bigger
        self.filled = [(t, d) for t, d in self.data.items() if d.shape[1]]

    @property
    def last_time(self) -> float | None:
        """The time of the last row appended (None before the first)."""
        return float(self.times[self.rows - 1]) if self.rows else None

    def flush(self) -> None:
        """Write the rows not yet written to the sink."""
        if self.sink is not None and self.rows > self.flushed:
            self.sink.write(self.table(self.sink.columns, self.sink.inputs, self.flushed))
            self.flushed = self.rows

    def frame(self, columns: list[str] | None = None, inputs: dict | None = None,
              first: int = 0):
        """DataFrame of the rows (from the buffer's row `first`); inputs: {input:
        (source, factor, offset)}."""
        # pandas here, not at the top: it is slow to import (0.5 s), and the master's
        # import (`from orchestrator import simulate`) loads none until a frame is made
        import pandas as pd

        return pd.DataFrame(self.table(columns, inputs, first), copy=False)

    def table(self, columns: list[str] | None = None, inputs: dict | None = None,
              first: int = 0) -> dict[str, np.ndarray]:
        """frame()'s columns, {name: array} in its order, without pandas (what the
        results stream writes)."""
        n = self.rows
        table = {"time": self.times[first:n].copy()}
        for kind, data in self.data.items():
            by_column = np.ascontiguousarray(data[first:n].T)  # one copy; rows are the columns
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
        return table


class ResultStream:
    """results.csv and results.parquet of a run, written chunk by chunk as it runs.

    results.csv is written in place (its rows up to the last chunk are on disk
    whatever ends the process; run.json says "running" until the run's own
    replaces it); results.parquet goes to a temporary name and is renamed into
    place by finish() (a Parquet file is readable only once closed). The bytes of
    results.csv are those write_csv writes for the whole table; results.parquet
    holds the same table, one row group per chunk."""

    def __init__(self, out: Path, columns: list[str], inputs: dict):
        self.out = Path(out)
        self.columns = columns
        self.inputs = inputs
        self.csv_path = self.out / RESULT_FILES["csv"]
        self.parquet_tmp = temporary_name(self.out / RESULT_FILES["parquet"])
        self.csv = self.csv_writer = self.parquet = self.parquet_file = None
        self.rows = 0
        self.writing = self.csv_path  # the file being written, named in an error
        self.broken = None  # the OutputError of a write that failed
        self.parquet_error = None  # the OutputError of the Parquet file alone

    def write(self, frame) -> None:
        """Append the rows of `frame` (a DataFrame, or ResultBuffer.table's columns) to
        both files. An OSError of results.csv becomes an
        OutputError naming the file, and every later write and finish() raise it
        again; one of the Parquet file drops that file alone (results.csv goes on)
        and finish() raises it."""
        if self.broken is not None:
            raise self.broken
        try:
            self._write(frame)
        except OSError as e:
            self.broken = OutputError(f"cannot write {self.writing}: {reason(e)}")
            raise self.broken from None

    def _write(self, frame) -> None:
        try:  # pyarrow's import is the probe (CSV without it), and out of the master's import
            import pyarrow as pa
        except ImportError:
            pa = None
        self.writing = self.csv_path
        if pa is None:
            import pandas as pd

            frame = pd.DataFrame(frame, copy=False) if isinstance(frame, dict) else frame
            with open(self.csv_path, "a" if self.rows else "w", newline="") as f:
                frame.to_csv(f, index=False, header=not self.rows)
            self.rows += len(frame)
            return
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq

        table = arrow_table(pa, frame) if isinstance(frame, dict) else \
            pa.Table.from_pandas(frame, preserve_index=False)
        if self.csv_writer is None:
            # Python's files, not paths: pyarrow cannot encode a path that is not UTF-8
            self.csv = open(self.csv_path, "wb")
            self.csv_writer = pacsv.CSVWriter(self.csv, table.schema)
        self.csv_writer.write_table(table)
        self.csv.flush()  # on disk (the kernel's) at each chunk
        self.rows += table.num_rows
        if self.parquet_error is not None:
            return
        self.writing = self.out / RESULT_FILES["parquet"]
        try:  # a Parquet file that cannot be written leaves the CSV going on
            if self.parquet is None:
                self.parquet_file = open(self.parquet_tmp, "wb")
                floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
                self.parquet = pq.ParquetWriter(self.parquet_file, table.schema,
                                                compression="zstd",
                                                compression_level=ZSTD_LEVEL,
                                                use_dictionary=False,
                                                use_byte_stream_split=floats or False)
            self.parquet.write_table(table)
        except OSError as e:
            self.parquet_error = OutputError(f"cannot write {self.writing}: {reason(e)}")
            self.close_parquet()
        self.writing = self.csv_path

    def close_parquet(self) -> None:
        """Close and remove the temporary Parquet file."""
        close_quietly(self.parquet, self.parquet_file)
        self.parquet = self.parquet_file = None
        try:
            self.parquet_tmp.unlink(missing_ok=True)
        except OSError:  # a name the file system refuses was never created
            pass

    def finish(self) -> dict[str, Path]:
        """Close the files; {kind: final path} of those written, the Parquet file renamed
        into place."""
        if self.broken is not None:
            raise self.broken
        written = {}
        try:
            if self.csv_writer is not None:
                self.writing = self.csv_path
                self.csv_writer.close()
                self.csv.close()
                self.csv_writer = self.csv = None
            if self.rows:
                written["csv"] = self.csv_path
            if self.parquet_error is not None:
                raise self.parquet_error
            if self.parquet is not None:
                self.writing = self.out / RESULT_FILES["parquet"]
                self.parquet.close()
                self.parquet_file.close()
                self.parquet = self.parquet_file = None
                os.replace(self.parquet_tmp, self.out / RESULT_FILES["parquet"])
                written["parquet"] = self.out / RESULT_FILES["parquet"]
        except OSError as e:
            self.broken = OutputError(f"cannot write {self.writing}: {reason(e)}")
            raise self.broken from None
        return written

    def abort(self) -> None:
        """Close what is open and remove the temporary Parquet file (results.csv keeps
        the rows written)."""
        close_quietly(self.csv_writer, self.csv)
        self.csv_writer = self.csv = None
        self.close_parquet()


def arrow_table(pa, columns: dict[str, np.ndarray]):
    """ResultBuffer.table's columns as the Arrow table pa.Table.from_pandas makes of
    their DataFrame (the same types, NaN as null: the same CSV and Parquet
    values), built from the arrays' memory: pa.array() and pa.table() of numpy
    arrays import pandas to look for its types (0.5 s of a short run)."""
    arrays = []
    for values in columns.values():
        n = len(values)
        if values.dtype == np.bool_:
            bits = pa.py_buffer(np.packbits(values, bitorder="little"))
            arrays.append(pa.Array.from_buffers(pa.bool_(), n, [None, bits]))
            continue
        kind = pa.float64() if values.dtype == np.float64 else pa.int64()
        data = pa.py_buffer(np.ascontiguousarray(values, dtype=kind.to_pandas_dtype()))
        missing = np.isnan(values) if values.dtype == np.float64 else None
        if missing is not None and missing.any():
            valid = pa.py_buffer(np.packbits(~missing, bitorder="little"))
            arrays.append(pa.Array.from_buffers(kind, n, [valid, data],
                                                null_count=int(missing.sum())))
        else:
            arrays.append(pa.Array.from_buffers(kind, n, [None, data]))
    return pa.Table.from_arrays(arrays, names=list(columns))


def close_quietly(*files) -> None:
    """Close each of files that is open (None: not opened), whatever closing raises:
    they are being given up after a write failed or the run ended."""
    for f in files:
        if f is not None:
            try:
                f.close()
            except Exception:  # noqa: BLE001 - closing a file that failed to write
                pass


def reason(error: OSError) -> str:
    """An OSError's reason, lower case ("no space left on device")."""
    text = error.strerror or str(error)
    return text[:1].lower() + text[1:]


# What write_results writes by default (simulate's `formats`). The command line's
# `run` writes Parquet only unless --csv: at full precision a long run's CSV is
# several times the size of its Parquet file (README, "The orchestrator").
FORMATS = ("csv", "parquet")


def check_formats(formats) -> tuple[str, ...]:
    """formats as a tuple of known result formats (OptionError naming an unknown one)."""
    chosen = (formats,) if isinstance(formats, str) else tuple(formats)
    unknown = [f for f in chosen if f not in RESULT_FILES]
    if unknown or not chosen:
        raise OptionError(f"result formats {list(chosen)!r}: expected one or more of "
                          f"{', '.join(RESULT_FILES)}")
    return chosen


def mark_running(out: Path, run_info: dict) -> Path:
    """Start a run in `out`: the results of an earlier run are removed, with the
    temporary files a killed process left (the folder is claimed: every other
    temporary file in it is stale), and run.json says "running" until this run's
    own replaces it. Whatever ends this process, no earlier run's files are left
    looking current."""
    out = prepare(Path(out))
    mine = temporary_name(out / "x").name.rsplit("-", 1)[1]
    try:
        for name in RESULT_FILES.values():
            (out / name).unlink(missing_ok=True)
        for stale in out.glob(".*.tmp-*"):
            if stale.name.rsplit("-", 1)[1] != mine and stale.is_file():
                stale.unlink(missing_ok=True)
        write_json(out / "run.json", dict(run_info, status="running", pid=os.getpid(),
                                          files={}))
    except OSError as e:
        raise OutputError(f"cannot write {e.filename or out}: {e.strerror or e}") from None
    return out / "run.json"


def write_json(path: Path, value) -> Path:
    """value as JSON at path, written to a temporary name and renamed (atomic)."""
    tmp = temporary_name(path)
    try:
        with open(tmp, "w", encoding="utf-8", errors="backslashreplace") as f:
            f.write(json.dumps(clean(value), indent=2) + "\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return Path(path)


def write_results(out: Path, frame, run_info: dict, buffer: ResultBuffer | None = None,
                  formats: tuple[str, ...] = FORMATS) -> dict[str, Path]:
    """Write the results in `formats` ("csv", "parquet") and run.json into `out`.

    Without pyarrow the Parquet file cannot be written: the CSV is written in its
    place when it was the only format asked for, so that no results are lost.

    With a buffer that streams (the run's ResultBuffer with a ResultStream as its
    sink), the results files are those its stream wrote as the run went; its last
    rows are written and the stream finished here (if that fails, run.json still
    records the failure when it can be written). Without, each file is written to a
    temporary name in `out`, then renamed into place (atomic): a reader never sees
    half a file. The old run.json goes first and the new one comes last, and a
    results file this run does not write (no frame, no pyarrow) is removed: the
    folder never holds another run's results beside this run's run.json. An
    OSError (disk full, a name the file system refuses) becomes an OutputError
    naming the path; the files written until then stay."""
    out = prepare(Path(out))
    staged: dict[str, Path] = {}
    written: dict[str, Path] = {}
    temporary = [temporary_name(out / n) for n in RESULT_FILES.values()]
    stream = None if buffer is None else buffer.sink
    try:
        try:
            if stream is not None:
                try:
                    buffer.flush()
                    written = stream.finish()
                except OutputError as e:  # the results so far stay; run.json says why
                    if not run_info.get("error"):
                        run_info = dict(run_info, status="failed", error={
                            "message": str(e), "type": type(e).__name__, "phase": "writing"})
                    stream.abort()
                    written = {"csv": stream.csv_path} if stream.csv_path.is_file() else {}
                    try:
                        write_json(out / "run.json", dict(run_info, files={
                            k: RESULT_FILES[k] for k in written}))
                    except OSError:
                        pass
                    raise
                if "csv" not in formats and "parquet" in written and not run_info.get("error"):
                    # the streamed CSV kept the rows safe while the run went; asked
                    # for Parquet only, a run that finished keeps that alone (one that
                    # failed or was interrupted keeps both)
                    written.pop("csv").unlink(missing_ok=True)
            elif frame is not None:
                if "parquet" in formats and write_parquet(temporary[1], frame):
                    staged["parquet"] = temporary[1]
                if "csv" in formats or "parquet" not in staged:
                    staged["csv"] = write_csv(temporary[0], frame)
            (out / "run.json").unlink(missing_ok=True)
            for kind, name in RESULT_FILES.items():
                if kind in staged:
                    written[kind] = out / name
                    os.replace(staged[kind], written[kind])
                elif kind not in written:
                    (out / name).unlink(missing_ok=True)
            run_info = dict(run_info, files={k: RESULT_FILES[k] for k in written})
            written["json"] = write_json(out / "run.json", run_info)
        except OSError as e:
            raise OutputError(f"cannot write {e.filename or out}: {reason(e)}") from None
    except BaseException:
        for tmp in temporary:
            try:
                tmp.unlink(missing_ok=True)
            except OSError:  # a name the file system refuses was never created
                pass
        if stream is not None:
            stream.abort()
        raise
    return written


def write_csv(path: Path, frame) -> Path:
    """frame as CSV, every float to full precision (round-trips exactly).

    pyarrow's C++ writer when pyarrow is installed (a 400 s climb's 20,000 rows
    of ~150 columns: ~0.3 s instead of pandas' ~3 s), else pandas."""
    try:  # the import is the probe, as in ResultStream._write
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
    try:  # the import is the probe, as in ResultStream._write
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
