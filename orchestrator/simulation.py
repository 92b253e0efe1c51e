"""`simulate()`: the one entry point of the Python API (the CLI's `run` calls it)."""
from __future__ import annotations

import math
import signal
import tempfile
import time as clock
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterable

from . import algorithms, interrupt, provenance
from .checkpoint import check_can_checkpoint, restore_checkpoint
from .errors import CheckpointError, OptionError, OrchestratorError
from .master import Event, Master
from .outdir import claim
from .progress import Progress
from .results import FORMATS, ResultStream, check_formats, mark_running, write_results
from .ssp import read_ssp
from .system import resolve


@dataclass(frozen=True)
class Options:
    """Everything a run takes besides its SSP file, as one frozen value (the
    fields are simulate()'s keywords, described there). simulate() checks it and
    hands the checked copy down whole."""
    stop: float | None = None
    step: float | None = None
    start: float | None = None
    algorithm: object = "gauss-seidel"
    set: dict[str, object] | None = None
    fmus: dict[str, str | Path] | None = None
    parameter_set: str | None = None
    step_multiples: dict[str, int] | None = None
    out: str | Path | None = None
    quiet: bool = True
    record_every: int = 1
    record: Iterable[str] | None = None
    checkpoint_at: float | Iterable[float] | None = None
    checkpoint_dir: str | Path | None = None
    resume_from: str | Path | None = None
    stop_when: str | Iterable[str] | None = None
    keep_going: bool = False
    on_event: Callable[[Event, Master], object] | None = None
    keep_results: bool = True
    formats: Iterable[str] = FORMATS
    frame: bool = True


def simulate(ssp_path, stop: float | None = None, step: float | None = None, *,
             options: Options | None = None, **given):
    """Run the system described by an SSP file; return the results as a DataFrame.

    options: an Options value; stop, step and the keywords below replace its
    fields (an unknown keyword is a TypeError, as for any function).

    stop, step: stop time and communication step (default: the SSP's default
        experiment). start: start time (default: the SSP's, else 0).
    algorithm: the master algorithm, a name of orchestrator.algorithms.REGISTRY
        ("gauss-seidel", the default; "jacobi") or an algorithm object.
    set: {"instance.variable": value} on top of the parameter set (strings are
        converted to the variable's type). fmus: {"instance": "other.fmu"}
        replaces components. parameter_set: which SSP parameter set (default:
        the only one; "" for none). step_multiples: {"instance": m}, on top of
        the SSP's.
    out: folder for results.csv, results.parquet (with pyarrow) and run.json,
        written also when the run fails; the rows stream into them as the run
        goes, and run.json says "running" until the run ends (results.mark_running).
        keep_results=False (with out): the rows written are dropped from memory,
        which stays bounded whatever the stop time; the DataFrame returned then
        holds only the run's last rows (run.json's "rows" counts them all).
        formats: which results files a finished run keeps ("csv": results.csv,
        "parquet": results.parquet; default both; the CSV also when pyarrow is
        missing, and the streamed CSV of a run that did not finish).
        quiet: no progress bar.
        frame=False (with out): return run.json's content (a dict) instead of a
        DataFrame, for a caller that wants only the files (the command line's
        run): no DataFrame is made, so pandas is not imported (0.5 s of a short
        run's start-up); an error's `.results` is then None.
    record_every: keep every n-th communication point.
    record: the variables to record ("instance.variable": outputs, or connected
        inputs); default every output and connected input. The master then reads
        only these, the watched outputs and the connections' sources.
    checkpoint_at: times at which to save whole-system checkpoints (into
        checkpoint_dir, default `out`); resume_from: a checkpoint to continue.
    stop_when: Boolean (or Integer) outputs; the run stops at the first time
        one becomes true (keep_going: note the event and go on). on_event(event,
        master) is called for each event; a true return value stops the run.

    The DataFrame's attrs hold "run" (what run.json holds) and "events".
    Errors raise OrchestratorError (one line: component, variable, time) with
    `.results` set to the DataFrame up to the failure, and `.run` to what
    run.json holds.
    """
    wall = clock.perf_counter()
    if stop is not None:
        given["stop"] = stop
    if step is not None:
        given["step"] = step
    o = replace(options or Options(), **given)
    # inputs first: a run refused here writes nothing (not even `out`)
    try:
        system = read_ssp(ssp_path)
        times = run_times(system.default_experiment, o.start, o.stop, o.step)
        o = checked(replace(o, **dict(zip(("start", "stop", "step"), times))))
    except OrchestratorError as error:
        describe_error(error, None, o.start if isinstance(o.start, float) else None)
        raise
    if o.out is None:
        return _simulate(system, ssp_path, o, wall)
    with claim(o.out):  # checked writable and locked before anything runs
        return _simulate(system, ssp_path, o, wall)


def checked(o: Options) -> Options:
    """o (its times already checked, run_times) with its algorithm, record_every,
    formats and checkpoint times checked and normalised (OrchestratorError naming
    what is wrong)."""
    o = replace(o, record_every=check_record_every(o.record_every),
                algorithm=algorithms.get(o.algorithm), formats=check_formats(o.formats),
                checkpoint_at=check_checkpoint_times(o.checkpoint_at, o.start, o.stop))
    if o.resume_from is not None and not Path(o.resume_from).is_file():
        raise CheckpointError(f"checkpoint {o.resume_from} is not a regular file"
                              if Path(o.resume_from).exists() else
                              f"checkpoint file not found: {o.resume_from}")
    if o.resume_from is not None and o.out is not None:
        check_resume_out(Path(o.out))
    if not o.frame and o.out is None:
        raise OptionError("frame=False needs out: without a DataFrame the results are "
                          "only in the files")
    return o


def _simulate(system, ssp_path, o: Options, wall: float):
    start, stop, step, out = o.start, o.stop, o.step, o.out
    info: dict = {"ssp": str(ssp_path), "ssp_sha256": provenance.sha256(Path(ssp_path)),
                  "versions": provenance.versions(), "error": None}
    if out is not None:
        mark_running(Path(out), info)
    master = None
    frame = None
    progress = None
    with tempfile.TemporaryDirectory(prefix="orchestrator-") as workdir, \
            interrupt.guard() as interrupted:
        try:
            plan = resolve(system, Path(workdir), o.fmus, o.parameter_set, o.set,
                           o.step_multiples)
            info.update(describe_plan(plan, start, stop, step, o.algorithm, o.set))
            if o.record is not None:
                info["record"] = as_list(o.record)
            wanted = None if o.record is None else list(dict.fromkeys(
                [*as_list(o.record), *as_list(o.stop_when)]))
            master = Master(plan, step, Path(workdir), start, stop, o.algorithm, o.record_every,
                            wanted)
            master.interrupted = interrupted
            master.load()
            if out is not None:
                master.sink = ResultStream(Path(out), master.columns(), master.input_columns)
                master.keep_results = o.keep_results
            for variable in as_list(o.stop_when):
                master.watch(variable, stop=not o.keep_going)
            master.on_event = o.on_event
            plan_checkpoints(master, o.checkpoint_at, o.checkpoint_dir or out)
            interrupted.check(start)
            master.initialize()
            if o.resume_from is not None:
                try:
                    restore_checkpoint(master, Path(o.resume_from))
                except CheckpointError as e:
                    e.phase = "resuming"
                    raise
                early = sorted(k for k in master.checkpoint_steps if k <= master.k)
                if early:
                    raise CheckpointError(
                        f"checkpoint time {master.start + early[0] * master.h!r} is not "
                        f"after the resumed checkpoint's time {master.time!r}")
                info["resumed_from"] = str(o.resume_from)
                info["resumed_at"] = master.time
            if Progress.wanted(o.quiet):
                progress = Progress(stop)
            steps_before = master.k
            interrupted.check(master.time)
            master.run_until(stop, progress)
            interrupted.check(master.time)
            info["steps"] = master.k - steps_before
        except BaseException as caught:
            error = caught
            if interrupted and not isinstance(caught, interrupt.Interrupted):
                # an FMU that saw the interrupt failed on it: the run was interrupted
                error = interrupted.error(None, f" ({caught})")
            frame = master.results() if master is not None and o.frame else None
            info["error"] = describe_error(error, master, start)
            info["status"] = "interrupted" if isinstance(error, KeyboardInterrupt) else "failed"
            if isinstance(error, (OrchestratorError, interrupt.Interrupted)):
                error.results = frame
                error.run = info   # completed by finish() below
            if error is caught:
                raise
            raise error from caught
        else:
            frame = master.results() if o.frame else None
            info["status"] = "finished"
        finally:
            if progress is not None:
                progress.close()
            finish(info, master, wall)
            if frame is not None:
                frame.attrs["run"] = info
                frame.attrs["events"] = info.get("events", [])
            try:  # the results first: they are safe whatever ending an FMU does
                if out is not None:
                    interrupted.held = True  # a second signal does not cut the writing
                    write_results(Path(out), frame, info,
                                  master.buffer if master is not None and master.initialized
                                  else None, o.formats)
            finally:
                interrupted.held = False
                if master is not None:
                    master.close()
    if interrupted:  # a signal while the finished run was written: delivered now
        signal.raise_signal(interrupted.signum)
    return frame if o.frame else info


# Most communication steps of one run (chosen): more is almost always a typo in
# the step or the stop time (a step of 1e-9 s over 1 s), and would run for long at
# the master's own cost per step (docs/architecture.md "Bounded time" has the cost).
MAX_STEPS = 1e7


def run_times(experiment, start, stop, step) -> tuple[float, float, float]:
    """(start, stop, step): given, else the SSP's; finite, stop > start and
    0 < step <= stop - start."""
    start = experiment.start if start is None else start
    stop = experiment.stop if stop is None else stop
    step = experiment.step if step is None else step
    if stop is None or step is None:
        raise OptionError("no stop time or step: give them (--stop, --step) or "
                          "put them in the SSP's DefaultExperiment")
    values = {}
    for name, label, value in (("start", "start time", start), ("stop", "stop time", stop),
                               ("step", "communication step", step)):
        try:
            values[name] = float(value)
        except (TypeError, ValueError):
            raise OptionError(f"{label} {value!r} is not a number") from None
        if not math.isfinite(values[name]):
            raise OptionError(f"{label} {value!r} must be a finite number")
    start, stop, step = values["start"], values["stop"], values["step"]
    if not stop > start:
        raise OptionError(f"stop time {stop:g} must be after the start time {start:g}")
    if not 0.0 < step <= stop - start:
        raise OptionError(f"communication step {step:g} must be > 0 and at most "
                          f"stop - start = {stop - start:g}")
    if (stop - start) / step > MAX_STEPS:
        raise OptionError(f"{(stop - start) / step:.3g} communication steps from {start:g} to "
                          f"{stop:g} by {step:g}: more than {MAX_STEPS:.0e} (a typo in --step?)")
    return start, stop, step


def check_record_every(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, float)) or n != int(n) or n < 1:
        raise OptionError(f"record_every {n!r} must be an integer >= 1 "
                                "(keep every n-th communication point)")
    return int(n)


def check_checkpoint_times(times, start: float, stop: float) -> list[float]:
    """The checkpoint times as floats, each inside the run: start < t <= stop (a
    checkpoint at the stop time is the run's end state, that a longer run resumes)."""
    if times is None:
        return []
    times = [times] if isinstance(times, (int, float)) else list(times)
    result = []
    for t in times:
        try:
            value = float(t)
        except (TypeError, ValueError):
            raise OptionError(f"checkpoint time {t!r} is not a number") from None
        if not (math.isfinite(value) and start < value <= stop):
            raise OptionError(f"checkpoint time {t!r} is outside the run "
                                  f"(after {start:g}, up to {stop:g})")
        result.append(value)
    return result


def check_resume_out(out: Path) -> None:
    """Refuse to resume into a folder holding a run's results: the resumed segment
    would replace the results.csv of the run up to the checkpoint."""
    held = [name for name in ("results.csv", "results.parquet") if (out / name).exists()]
    if held:
        raise OptionError(f"--out {out} holds the results of a run ({', '.join(held)}): "
                          "resuming there would replace them with the resumed segment; "
                          "resume into another --out")


def as_list(value) -> list:
    if value is None:
        return []
    return [value] if isinstance(value, str) else list(value)


def plan_checkpoints(master: Master, times, folder) -> None:
    times = check_checkpoint_times(times, master.start, master.stop)
    if not times:
        return
    if folder is None:
        raise CheckpointError("checkpoint_at needs a folder (checkpoint_dir or out)")
    check_can_checkpoint(master)
    for t in times:
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise CheckpointError(f"checkpoint time {t!r} is not a number") from None
        if not (master.start < t and (master.stop is None or t <= master.stop)):
            raise CheckpointError(f"checkpoint time {t!r} is outside the run "
                                  f"({master.start!r}, {master.stop!r})")
        k = master.steps_to(float(t))
        master.checkpoint_steps[k] = Path(folder) / f"checkpoint_{k:09d}.ckpt"


def describe_plan(plan, start, stop, step, algorithm, overrides) -> dict:
    components = {}
    for name, c in plan.components.items():
        i = c.interface
        components[name] = {
            "fmu": str(c.fmu_path) if c.replaced else plan.system.components[name].source,
            "sha256": provenance.sha256(c.fmu_path), "model_name": i.model_name,
            "guid": i.guid, "generation_tool": i.generation_tool,
            "fmi_version": i.fmi_version, "replaced": c.replaced,
            "step_multiple": c.step_multiple,
        }
    return {
        "system": plan.system.name, "start": start, "stop": stop, "step": step,
        "algorithm": algorithm.name,
        "order": algorithms.check_order(algorithm, plan),
        "parameter_set": plan.parameter_set,
        "parameters": {f"{n}.{k}": v for n, values in plan.parameters.items()
                       for k, v in values.items()},
        "overrides": dict(overrides or {}),
        "ignored_parameters": plan.ignored_parameters,
        "unconnected_inputs": plan.unconnected_inputs,
        "connections": [str(c) for c in plan.connections],
        "components": components,
    }


def describe_error(error: BaseException, master: Master | None, start) -> dict:
    if isinstance(error, OrchestratorError):
        if error.phase is None:
            error.phase = phase_of(master)
        if error.time is None:
            error.time = master.time if master is not None and master.initialized else start
        return {"message": str(error), "type": type(error).__name__,
                "component": error.component, "variable": error.variable,
                "time": error.time, "phase": error.phase}
    described = {"message": f"{type(error).__name__}: {error}", "type": type(error).__name__,
                 "time": master.time if master is not None and master.initialized else None,
                 "phase": phase_of(master)}
    if isinstance(error, KeyboardInterrupt):  # Ctrl-C, SIGTERM, SIGHUP
        described["signal"] = interrupt.signal_name(getattr(error, "signum", signal.SIGINT))
    return described


def phase_of(master: Master | None) -> str:
    if master is None or not master.slaves:
        return "loading"
    return "stepping" if master.initialized else "initialization"


def finish(info: dict, master: Master | None, wall: float) -> None:
    info["wall_time_s"] = clock.perf_counter() - wall
    if master is None:
        return
    info["end_time"] = master.time if master.initialized else None
    info["rows"] = master.buffer.total if master.initialized else 0
    info["last_row_time"] = master.buffer.last_time if master.initialized else None
    info["events"] = [e.as_dict() for e in master.events]
    info["stopped_by"] = master.stopped_by.as_dict() if master.stopped_by else None
    info["checkpoints"] = [str(p) for p in master.checkpoints_written]
