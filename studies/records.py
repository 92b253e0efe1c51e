"""A climb run's record: simulate() it and write its CSV and Parquet files.

Shared by the climb (studies.climb) and the hedged climb (studies.hedging_run),
which differ only in the CSV's columns, with the options of a run (RunOptions).
Its own module so that hedging_run, which studies.climb imports, need not
import studies.climb back.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from orchestrator.errors import OrchestratorError
from orchestrator.interrupt import Interrupted
from orchestrator.outdir import atomic
from orchestrator.results import write_csv, write_parquet
from orchestrator.simulation import simulate

from .parameter_sets import ClimbError

RECORDS = ("figures", "all")   # the CSV: the figures' columns, or every column


@dataclass(frozen=True)
class RunOptions:
    """How one climb run is run and recorded, beyond its Scenario and case: what
    studies.climb.run and studies.hedging_run.hedged_climb take besides them.

    multipliers: plant coefficient groups {group: factor} over the scenario's;
    extra: any "instance.variable" value over the scenario's; guidance: guidance
    FMU parameters over the scenario's constants of the laws (10) (guided runs);
    fmus: {instance: FMU} (default: those of build_dir, built when missing);
    name: the run's files out/<name>.csv, .parquet, .ssp (default: the case)."""

    multipliers: dict[str, float] | None = None
    extra: dict[str, object] | None = None
    guidance: dict[str, float] | None = None
    keep_going: bool = False      # note the first choke and continue instead of stopping
    fmus: dict[str, Path] | None = None
    build_dir: Path | None = None
    record_every: int = 1
    quiet: bool = True
    record: str = "figures"       # the CSV's columns (RECORDS)
    name: str | None = None


def write_record(path: Path, frame, csv_columns, record: str = "figures") -> Path:
    """path (.csv): the columns csv_columns has (record "all": every column), and
    beside it path.parquet with every column (each written atomically)."""
    columns = list(frame.columns) if record == "all" else [c for c in csv_columns if c in frame]
    with atomic(path) as tmp:
        write_csv(tmp, frame[columns])
    with atomic(path.with_suffix(".parquet")) as tmp:
        if write_parquet(tmp, frame) is None:
            raise ClimbError("the climb's Parquet record needs pyarrow (a dependency)")
    return path


def simulate_record(ssp: Path, csv: Path, csv_columns, stop, step, keep_going: bool,
                    quiet: bool, record_every: int = 1, record: str = "figures"):
    """simulate() one run (stopped when plant.choked, unless keep_going) and write
    its record to csv (write_record): (frame, error text or None). A run that
    fails part-way, or is interrupted, writes its results so far (an interrupted
    one then raises on)."""
    error = None
    try:
        frame = simulate(ssp, stop=stop, step=step, stop_when="plant.choked",
                         keep_going=keep_going, quiet=quiet, record_every=record_every)
    except OrchestratorError as e:  # a run that fails part-way is still reported
        if e.results is None or e.results.empty:
            raise
        frame, error = e.results, str(e)
    except Interrupted as e:
        if e.results is not None and not e.results.empty:
            write_record(csv, e.results, csv_columns, record)
        raise
    write_record(csv, frame, csv_columns, record)
    return frame, error
