"""Command line: `python -m orchestrator run|doctor ...`.

Other subcommands plug in as entry points of the group "orchestrator.commands"
(a distribution's pyproject.toml: `[project.entry-points."orchestrator.commands"]
climb = "studies.climb:register"`). Each names a `register(subparsers)` that
adds its parser (it may reuse `add_run_options` and `simulate_options`) and
sets `func=handler`, where `handler(args) -> int` returns the exit code. The
master itself knows no subcommand of any study; an entry point whose module is
gone (a stale install) is skipped.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from importlib import metadata
from importlib.metadata import entry_points
from pathlib import Path

from . import algorithms, interrupt
from .errors import OptionError, OrchestratorError, format_time
from .outdir import OutputError
from .simulation import Options, simulate

COMMANDS_GROUP = "orchestrator.commands"


def key_value(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return key.strip(), value.strip()


def finite(text: str) -> float:
    """argparse type: a finite number (not inf, not nan)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = finite(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def integer_at_least(low: int):
    """argparse type: an integer >= low."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}")
        return value
    return parse


at_least_one = integer_at_least(1)


def add_algorithm_options(parser: argparse.ArgumentParser,
                          jacobi_help: str = "the same as --algorithm jacobi") -> None:
    """--algorithm NAME (a name of algorithms.REGISTRY) and its alias --jacobi,
    into args.algorithm (default: gauss-seidel)."""
    group = parser.add_mutually_exclusive_group()
    names = algorithms.names()
    group.add_argument("--algorithm", choices=names, default="gauss-seidel", metavar="NAME",
                       help=f"master algorithm: {', '.join(names)} (default: gauss-seidel)")
    group.add_argument("--jacobi", dest="algorithm", action="store_const", const="jacobi",
                       help=jacobi_help)


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by every command that runs a system."""
    parser.add_argument("--stop", type=finite, help="stop time (default: the SSP's)")
    parser.add_argument("--step", type=positive, help="communication step (default: the SSP's)")
    parser.add_argument("--start", type=finite, help="start time (default: the SSP's, else 0)")
    add_algorithm_options(parser)
    parser.add_argument("--set", type=key_value, action="append", default=[],
                        metavar="INSTANCE.VARIABLE=VALUE", help="set a parameter or start value")
    parser.add_argument("--fmu", type=key_value, action="append", default=[],
                        metavar="INSTANCE=PATH.fmu", help="replace a component's FMU")
    parser.add_argument("--parameter-set", help="SSP parameter set (default: the only one)")
    parser.add_argument("--rate", type=key_value, action="append", default=[],
                        metavar="INSTANCE=M", help="step INSTANCE every M communication steps")
    parser.add_argument("--out", type=Path, default=Path("results"),
                        help="folder for results.parquet and run.json (default: ./results)")
    parser.add_argument("--csv", action="store_true",
                        help="also write results.csv, the same table as text, every float "
                             "to full precision (several times the Parquet file's size)")
    parser.add_argument("--record-every", type=at_least_one, default=1, metavar="N",
                        help="keep every N-th communication point")
    parser.add_argument("--record", nargs="+", metavar="INSTANCE.VARIABLE",
                        help="record only these outputs or connected inputs (default: all)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def simulate_options(args) -> Options:
    """simulate()'s Options from the options of add_run_options."""
    try:
        rates = {k: int(v) for k, v in args.rate}
    except ValueError:
        raise OptionError("--rate takes INSTANCE=M with an integer M") from None
    if any(m < 1 for m in rates.values()):
        raise OptionError("--rate takes INSTANCE=M with an integer M >= 1")
    return Options(stop=args.stop, step=args.step, start=args.start, algorithm=args.algorithm,
                   set=dict(args.set), fmus=dict(args.fmu), parameter_set=args.parameter_set,
                   step_multiples=rates, out=args.out, quiet=args.quiet,
                   record_every=args.record_every, record=args.record,
                   formats=("parquet", "csv") if args.csv else ("parquet",))


def command_run(args) -> int:
    options = simulate_options(args)
    try:
        # frame=False: the results are the files (no DataFrame, no pandas import)
        run = simulate(args.ssp, options=options, checkpoint_at=args.checkpoint_at or None,
                       resume_from=args.resume, stop_when=args.stop_when or None,
                       keep_going=args.keep_going, keep_results=False, frame=False)
    except OrchestratorError as e:
        return report_error(e, args.out)
    except KeyboardInterrupt as e:  # Ctrl-C, SIGTERM, SIGHUP: rc 128 + the signal
        rows = row_count(getattr(e, "run", None))
        rows = "" if rows is None else f" ({rows} rows)"
        print(f"{interrupt.describe(e)}: the results so far{rows} are in {args.out}/",
              file=sys.stderr)
        return interrupt.exit_code(e)
    report_run(run, args.out)
    return 0


def report_error(error: OrchestratorError, out: Path | None) -> int:
    saved = ""  # an output that failed: results.csv holds what could be written
    rows = row_count(getattr(error, "run", None))
    if out is not None and rows is not None and not isinstance(error, OutputError):
        saved = f" (results up to the failure, {rows} rows, in {out}/)"
    print(f"error: {error}{saved}", file=sys.stderr)
    return 1


def row_count(run: dict | None) -> int | None:
    """The rows of a run that started (run.json's "rows"), or None."""
    return None if not run or "rows" not in run else run["rows"]


def report_run(run: dict, out: Path | None) -> None:
    for event in run.get("events", []):
        verb = "stopped the run" if event["stopped"] else "noted"
        print(f"event: {event['variable']} {event['kind']} at t={format_time(event['time'])} ({verb})")
    where = f" in {out}/" if out is not None else ""
    print(f"{run['rows']} rows to t={format_time(run['last_row_time'])}, "
          f"{run.get('algorithm')}, step {run.get('step')}, "
          f"{run.get('wall_time_s', 0.0):.3f} s{where}")


def command_doctor(args) -> int:
    from .doctor import doctor   # here: it imports the hosts (pandas), which run does not need

    return doctor(fmu=args.fmu_path, run_ecos=args.ecos)


def version_text() -> str:
    """`python -m orchestrator --version`: the version of the distribution that
    installed this package, and fmpy's."""
    def installed(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"
    ours = metadata.packages_distributions().get(__package__, [])
    own = f"{installed(ours[0])} ({ours[0]})" if ours else "not installed"
    return f"orchestrator {own}, fmpy {installed('fmpy')}"


class VersionAction(argparse.Action):
    """--version, looked up only when asked for (reading every distribution's
    metadata is not free)."""

    def __init__(self, option_strings, dest, help=None):
        super().__init__(option_strings, dest, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


BUILT_IN = ("run", "doctor")  # the master's own subcommands (the others: add_extensions)


def build_parser(extensions: bool = True) -> argparse.ArgumentParser:
    """The command line; extensions=False leaves out the registered subcommands (a
    command line that names a built-in one needs them not: registering imports
    every study, 0.1 s of the paper's modules for a run of any system)."""
    parser = argparse.ArgumentParser(prog="python -m orchestrator",
                                     description="FMI 2.0 and 3.0 co-simulation master")
    parser.add_argument("--version", action=VersionAction,
                        help="print the versions of this package and of fmpy, and exit")
    subparsers = parser.add_subparsers(dest="command", required=True)

    run = subparsers.add_parser(
        "run", help="run an SSP system",
        description="Run an SSP 1.0 system of FMI 2.0 or 3.0 co-simulation FMUs and write "
                    "results.parquet (every recorded variable at every recorded point, "
                    "exact; pandas.read_parquet reads it) and run.json into --out; "
                    "--csv adds results.csv. Without pyarrow, results.csv is written "
                    "instead of the Parquet file.")
    run.add_argument("ssp", type=Path, help="SSP 1.0 archive (e.g. build/system.ssp)")
    add_run_options(run)
    run.add_argument("--checkpoint-at", type=finite, action="append", default=[],
                     metavar="T", help="save a whole-system checkpoint at time T (in --out)")
    run.add_argument("--resume", type=Path, metavar="CHECKPOINT",
                     help="continue from a checkpoint")
    run.add_argument("--stop-when", action="append", default=[], metavar="INSTANCE.VARIABLE",
                     help="stop at the first time this Boolean output becomes true")
    run.add_argument("--keep-going", action="store_true",
                     help="with --stop-when: report the event and continue")
    run.set_defaults(func=command_run)

    doctor = subparsers.add_parser(
        "doctor", help="check what a non-Python FMI tool needs to load our FMUs",
        description="Print and check what a non-Python FMI host needs to load pythonfmu "
                    "FMUs (libpython, PYTHONHOME, PYTHONPATH); with --ecos, run one in ecos.")
    doctor.add_argument("--fmu", dest="fmu_path", type=Path,
                        help="also load this FMU in ecos (with --ecos) and in fmpy")
    doctor.add_argument("--ecos", action="store_true", help="run the FMU in ecos")
    doctor.set_defaults(func=command_doctor)

    if extensions:
        add_extensions(subparsers)
    return parser


def add_extensions(subparsers) -> None:
    """Add the subcommands registered under COMMANDS_GROUP, in name order."""
    for entry in sorted(entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        try:
            register = entry.load()
        except ModuleNotFoundError as e:
            if e.name and entry.module.startswith(e.name):  # its own module is gone
                continue
            raise
        register(subparsers)


def main(argv: list[str] | None = None) -> int:
    """Run the command; every failure ends as one line on stderr and rc 1..127.

    A KeyboardInterrupt outside a run gives rc 130. An exception that no
    command handles is a bug: it is printed as one line starting with "internal
    error" (ORCHESTRATOR_TRACEBACK=1 shows the traceback)."""
    try:
        given = sys.argv[1:] if argv is None else list(argv)
        args = build_parser(extensions=not given or given[0] not in BUILT_IN).parse_args(given)
        return args.func(args)
    except KeyboardInterrupt as e:
        print(interrupt.describe(e), file=sys.stderr)
        return interrupt.exit_code(e)
    except OrchestratorError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001 - the safety net of the command line
        if os.environ.get("ORCHESTRATOR_TRACEBACK"):
            raise
        text = " ".join(f"{type(e).__name__}: {e}".split())
        print(f"error: internal error: {text} (ORCHESTRATOR_TRACEBACK=1 shows where)",
              file=sys.stderr)
        return 1
