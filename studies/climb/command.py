"""`python -m orchestrator climb` (studies.climb's docstring): its options
(register), the Scenario they make (scenario_from_args), and the command's
runs, summary.json, table and figures."""
from __future__ import annotations

import dataclasses
import json
import math
import random
import sys
import tempfile
from pathlib import Path

from hypersonic.params import DEG, GROUPS
from hypersonic.scenario import SCENARIOS, SEED, Scenario

from orchestrator import interrupt
from orchestrator.cli import at_least_one, finite, positive
from orchestrator.errors import OrchestratorError
from orchestrator.outdir import atomic, claim, write_text
from orchestrator.results import write_csv

from ..build import BUILD_DIR
from ..figures import climb_figures
from ..hedging_run import hedged_climb, hedged_table
from ..parameter_sets import ClimbError
from ..records import RECORDS, RunOptions

from .checks import check_offsets, check_run, check_setpoints, offset_parameters, parse_offsets
from .runs import CSV_COLUMNS, run
from .summaries import run_summary
from .surfaces import surfaces_command
from .tables import report, summary_table


def register(subparsers) -> None:
    s = SEED   # the help texts give the seed's values; options not given are the scenario's
    p = subparsers.add_parser(
        "climb", help="the paper's climb at constant qbar (Sec. V)",
        description="The paper's two simulations of Sec. V (or another named scenario): the "
                    "climb without and with the adaptive guidance, their summary, table and "
                    "figures.")
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default=s.name,
                   help=f"the named climb (hypersonic.scenario) whose fields the options "
                        f"below override ({s.name})")
    p.add_argument("--no-guidance", action="store_true",
                   help="only the fixed-gain run (eq. 6 with kappa constant), no adaptive guidance")
    p.add_argument("--kappa", type=positive, default=None,
                   help=f"prefilter gain [1/s] of the unguided run, and kappa_star of the guided "
                        f"one ({s.kappa_star:g})")
    p.add_argument("--v-initial", type=finite, default=None,
                   help=f"initial trim V [ft/s] ({s.V0:g})")
    p.add_argument("--v-final", type=finite, default=None, help=f"final V [ft/s] ({s.V_inf:g})")
    p.add_argument("--qbar", type=finite, default=None,
                   help=f"dynamic pressure [psf] ({s.qbar:g})")
    p.add_argument("--alpha-deg", "--alpha", dest="alpha_deg", type=finite, default=None,
                   help=f"angle of attack [deg] ({s.alpha_deg:g})")
    p.add_argument("--stop", type=positive, default=None,
                   help=f"stop time [s] ({s.stop_guided:g}; {s.stop_unguided:g} with "
                        f"--no-guidance)")
    p.add_argument("--step", type=positive, default=None,
                   help=f"communication step [s] ({s.step:g})")
    p.add_argument("--no-saturation", action="store_true",
                   help="no static saturation of Phi, delta at the Table I limits")
    p.add_argument("--actuators", action="store_true",
                   help="the surfaces behind their actuators (rate and position limits, "
                        "first-order lag: docs/actuators.md), both runs")
    p.add_argument("--hedging", action="store_true",
                   help="one run with the hedging FMU in the guidance's place (pseudo-control "
                        "hedging, the baseline of docs/hedging.md) and the plant's fuel "
                        "limiter: DIR/hedged.csv, .parquet, .ssp, summary.json")
    p.add_argument("--perturb", action="append", default=[], metavar="GROUP=M",
                   help="multiply the plant's coefficient group GROUP by M (repeatable)")
    p.add_argument("--uncertainty", type=finite, default=0.0, metavar="LEVEL",
                   help="true vehicle: every coefficient group times U(1 - LEVEL, 1 + LEVEL)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the --uncertainty draw")
    p.add_argument("--initial-offset", action="append", default=[], metavar="STATE=VALUE",
                   help="start off the trim: add VALUE to the trimmed initial STATE (V ft/s, "
                        "h ft, gamma deg, theta deg, Q deg/s; repeatable, both runs)")
    p.add_argument("--keep-going", action="store_true",
                   help="report the first choke and continue instead of stopping")
    p.add_argument("--assess-from", type=finite, default=None,
                   help=f"summary: largest tracking errors from this time on [s] "
                        f"({s.assess_from:g})")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.VARIABLE=VALUE",
                   help="any other parameter (both runs)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--build", type=Path, default=BUILD_DIR,
                   help="folder of the FMUs and their system.ssp (default: ./build)")
    p.add_argument("--record-every", type=at_least_one, default=1, metavar="N",
                   help="keep every N-th communication point in the results (1)")
    p.add_argument("--record", choices=RECORDS, default="figures",
                   help="the variables of each run's CSV: those the figures and the summary "
                        "use (figures), or every one (all); RUN.parquet always holds every one")
    p.add_argument("--out", type=Path, default=Path("results") / "climb",
                   help="folder of the results, summary, table, SSP files and figures "
                        "(default: ./results/climb)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (there is none anyway when stderr is not a terminal)")
    p.set_defaults(func=command_climb)


def uncertainty_draw(level: float, seed: int) -> dict[str, float]:
    """Multipliers of the true vehicle: each coefficient group times U(1 - level,
    1 + level), drawn in params.GROUPS order by random.Random(seed). surface_drag
    keeps its default (0: the seed's drag model has no deflection drag)."""
    if not 0.0 <= level < 1.0:
        raise ClimbError(f"--uncertainty {level} must be in [0, 1)")
    if level == 0.0:
        return {}
    rng = random.Random(seed)
    return {g: rng.uniform(1.0 - level, 1.0 + level) for g in GROUPS if g != "surface_drag"}


def _pairs(items, convert):
    pairs = {}
    for text in items:
        key, sep, value = text.partition("=")
        if not sep:
            raise SystemExit(f"error: expected NAME=VALUE, got {text!r}")
        pairs[key.strip()] = convert(value.strip())
    return pairs


def scenario_from_args(args) -> Scenario:
    """The climb's scenario: the named one (--scenario) with the options given
    over its fields, dataclasses.replace(SCENARIOS[name], **given); the options
    not given (None) keep the scenario's. The climb's runs share one stop time:
    --stop, else the scenario's for the runs asked for (stop_unguided with
    --no-guidance, stop_guided otherwise)."""
    s = SCENARIOS[args.scenario]
    alpha = None if args.alpha_deg is None else args.alpha_deg * DEG
    given = {field: value for field, value in (
        ("kappa_star", args.kappa), ("V0", args.v_initial), ("V_inf", args.v_final),
        ("qbar", args.qbar), ("alpha", alpha), ("step", args.step),
        ("assess_from", args.assess_from)) if value is not None}
    if args.actuators:
        given["actuators"] = True
    if args.no_saturation:
        given["saturate"] = False
    stop = args.stop
    if stop is None:
        stop = s.stop_unguided if args.no_guidance else s.stop_guided
    return dataclasses.replace(s, **given, stop_guided=stop, stop_unguided=stop)


def command_climb(args) -> int:
    try:
        scenario = scenario_from_args(args)
        multipliers = {**uncertainty_draw(args.uncertainty, args.seed),
                       **_pairs(args.perturb, _multiplier)}
        offsets = parse_offsets(args.initial_offset)
        options = RunOptions(multipliers=multipliers,
                             extra={**offset_parameters(offsets), **_pairs(args.set, str)},
                             keep_going=args.keep_going, build_dir=args.build,
                             record_every=args.record_every, quiet=args.quiet,
                             record=args.record)
        s = scenario
        check_run(s.stop_guided, s.step, s.kappa_star, args.record_every)
        check_setpoints(s.V0, s.V_inf, s.qbar, s.alpha, s)
        check_offsets(offsets, s.V0, s.qbar, s.alpha, multipliers)
        with claim(args.out):  # checked writable and locked before anything runs
            for name in STALE:  # an earlier climb's results: never beside this one's
                (args.out / name).unlink(missing_ok=True)
            for figure in args.out.glob("fig*.png"):
                figure.unlink(missing_ok=True)
            if args.hedging:   # the baseline of docs/hedging.md: one run
                if args.no_guidance:
                    raise ClimbError("--hedging and --no-guidance exclude each other "
                                     "(--hedging runs one climb, with the hedging FMU)")
                # kappa: --kappa, else the hedging baseline's own gain (HEDGING_KAPPA)
                frame, summary = hedged_climb(s, args.out, options, args.kappa)
                summary.update(run_summary(frame, s.V_inf, s.qbar))
                write_text(args.out / "summary.json",
                           json.dumps({"hedged": summary}, indent=2, default=float) + "\n")
                print(hedged_table(summary) + f"\nwrote {args.out}/: hedged.csv, .parquet, "
                      f".ssp, summary.json")
                if summary["error"]:
                    print(f"error: {summary['error']}", file=sys.stderr)
                return 1 if summary["error"] else 0
            return climb_command(args, scenario, options)
    except OrchestratorError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:  # Ctrl-C, SIGTERM, SIGHUP (orchestrator.interrupt)
        print(f"{interrupt.describe(e)}: the results so far are in {args.out}/",
              file=sys.stderr)
        return interrupt.exit_code(e)


STALE = ("guided.csv", "unguided.csv", "guided.parquet", "unguided.parquet", "summary.json",
         "summary.txt", "unguided_continued.csv", "with_deflection_guidance.csv",
         "without_deflection_guidance.csv", "with_deflection_guidance.parquet",
         "without_deflection_guidance.parquet")


def _multiplier(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ClimbError(f"--perturb takes GROUP=M with a number M, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ClimbError(f"--perturb multiplier {text!r} must be a finite number > 0")
    return value


def climb_command(args, scenario: Scenario, options: RunOptions) -> int:
    """The climb's runs of the scenario (its stop times the one of the command),
    their summary.json, summary.txt, table and figures."""
    if scenario.compare_deflection_guidance and not args.no_guidance:
        return surfaces_command(args, scenario, options)
    unguided = unguided_options(options)
    runs, frames = {}, {}
    try:
        if not args.no_guidance:
            frames["guided"], runs["guided"] = run(scenario, "guided", args.out, options)
        frame, summary = run(scenario, "unguided", args.out, unguided)
    except KeyboardInterrupt as e:
        keep_finished(args.out, runs, "unguided" if runs or args.no_guidance else "guided", e)
        raise
    summary.update(run_summary(frame, scenario.V_inf, scenario.qbar))
    frames["unguided"], runs["unguided"] = frame, summary
    # summary.json: the unguided run's dict alone with --no-guidance (as before),
    # otherwise {"guided": ..., "unguided": ...}
    document = runs["unguided"] if args.no_guidance else runs
    write_text(args.out / "summary.json", json.dumps(document, indent=2, default=float) + "\n")
    if args.no_guidance:
        report(runs["unguided"], args.out)
    else:
        table = summary_table(runs)
        write_text(args.out / "summary.txt", table + "\n")
        print(table)
        print(f"wrote {args.out}/: guided and unguided .csv and .parquet, summary.json, "
              f"summary.txt (this table), guided.ssp, unguided.ssp")
    if not args.no_figures:
        shown = frames["unguided"]
        if runs["unguided"]["choked"] and not args.keep_going:
            # for the figures only: the fixed-kappa run continued past its choke
            continued = continued_unguided(args.out, scenario, unguided)
            shown = shown if continued is None else continued
        paths = climb_figures(args.out, frames.get("guided"), shown, scenario.qbar,
                              scenario.engine)
        print("figures: " + ", ".join(str(p) for p in paths))
    errors = [f"{name}: {r['error']}" for name, r in runs.items() if r.get("error")]
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    return 1 if errors else 0


def unguided_options(options: RunOptions) -> RunOptions:
    """The options of the command's unguided run: its --set values but those of
    the guidance FMU, which the guided run alone takes."""
    extra = {k: v for k, v in (options.extra or {}).items() if not k.startswith("guidance.")}
    return dataclasses.replace(options, extra=extra)


def keep_finished(out: Path, runs: dict, running: str, error: BaseException) -> None:
    """summary.json of an interrupted climb: the runs that finished, and which run was
    interrupted by what (its record so far is out/<running>.csv and .parquet)."""
    document = {**runs, "interrupted": {"run": running, "reason": interrupt.describe(error),
                                        "signal": interrupt.signal_name(
                                            interrupt.exit_code(error) - 128)}}
    write_text(out / "summary.json", json.dumps(document, indent=2, default=float) + "\n")


FIGURE_CONTINUED = 10.0   # s: how long the figures show the unguided run past its choke (chosen)


def continued_unguided(out: Path, scenario: Scenario, options: RunOptions):
    """The unguided run continued past its first choke, up to FIGURE_CONTINUED s
    or until the vehicle leaves Table I (for the figures; None if it cannot
    run). Run in a temporary folder; out/unguided_continued.csv keeps what the
    figures draw."""
    stop = min(scenario.stop_unguided, FIGURE_CONTINUED)
    scenario = dataclasses.replace(scenario, stop_unguided=stop, assess_from=stop)
    options = dataclasses.replace(options, keep_going=True, quiet=True, record="figures")
    with tempfile.TemporaryDirectory(prefix=".continued-", dir=out) as tmp:
        try:
            frame, _ = run(scenario, "unguided", Path(tmp), options)
        except OrchestratorError:
            return None
    if "plant.in_envelope" in frame:  # draw it while the vehicle is inside Table I
        outside = frame.index[~frame["plant.in_envelope"].astype(bool)]
        if len(outside):
            frame = frame.loc[:outside[0]]
    with atomic(out / "unguided_continued.csv") as tmp:
        write_csv(tmp, frame[[c for c in CSV_COLUMNS if c in frame]])
    return frame
