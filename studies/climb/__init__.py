"""`python -m orchestrator climb`: the seed's climb (Sec. V) as a co-simulation.

    python -m orchestrator climb [--scenario seed] [--stop 300] [--uncertainty 0.1 --seed 3]
                                 [--actuators] [--out DIR]

runs a scenario's two simulations of plant + controller + guidance
(hypersonic.scenario; by default "seed", the seed's Sec. V; options such as
--v-final override its fields): guided (the adaptive guidance, eqs. 6-11, with
the seed's epsilon_1 = 0.1, epsilon_2 = 0.05, kappa_0 = 0, rho_0 = 1,
kappa_star = 75) and unguided (kappa fixed at 75, static saturations);
--actuators puts the plant's surfaces behind their actuators in both
(Scenario.actuators, docs/actuators.md). It writes into DIR:

    guided.parquet, unguided.parquet   every variable of each run (`orchestrator run`'s columns)
    guided.csv, unguided.csv           the variables the figures and the summary use
                                       (--record all: every variable)
    summary.json                       {"guided": ..., "unguided": ...}, see run_summary
    summary.txt                        the table of both runs it prints
    guided.ssp, unguided.ssp           the systems run, FMUs inside (not build/system.ssp,
                                       which holds both as its parameter sets)
    unguided_continued.csv             the unguided run continued past its choke (Fig. 2)
    fig1_phi_ch.png ... fig4_kappa_rho.png   the figures of studies.figures (Figs. 1-4)

    python -m orchestrator climb --no-guidance --kappa 75 --v-final 10500 --stop 400 --out DIR

runs the fixed-kappa climb only (the seed's reference without adaptive
guidance) and writes DIR/unguided.csv, DIR/summary.json (that run's summary
alone) and DIR/unguided.ssp. The orchestrator watches
plant.choked: by default the run stops at the first choke, as the seed says its
run should have (the scramjet no longer works), and the time is reported;
--keep-going notes the choke and continues. Set-points whose trim is not
feasible (Phi_0 < Phi_trim < Phi_ch, inside Table I) are refused before
anything runs (reading-the-paper.md, point 6); the guided run also refuses a
set-point whose steady-state Phi leaves (Phi_0, Phi_ch) for some theta1_hat in
Theta1 (the seed's definition) or for the perturbed true vehicle
(check_guided_setpoints), with the numbers.

Python API: run(scenario, case, out, options) -> (frame, summary), case
"guided" or "unguided", options a studies.records.RunOptions; run_guided(out,
stop=..., ...) and run_unguided(out, kappa=..., v_final=..., ...) take the
scenario's fields as keywords instead.
FMUs: taken from --build (default ./build), rebuilt there when missing or older
than their sources.
"""
from ..build import BUILD_DIR, ensure_fmus
from ..parameter_sets import (COMPONENTS, GUIDED_STOP, STEP, ClimbError, case_parameters,
                              guided_parameters, parameters)
from ..records import RunOptions
from .checks import (KAPPA_STEP_MAX, check_guided_setpoints, check_offsets, check_ranges,
                     check_run, check_setpoints, offset_parameters, parse_offsets)
from .command import register, scenario_from_args, uncertainty_draw
from .runs import CASES, CSV_COLUMNS, run, run_guided, run_unguided, vehicle_variant
from .summaries import run_summary, summarize
from .surfaces import DEFLECTION_RUNS, surfaces_summary
from .tables import summary_table

# The layout (docs/architecture.md): checks (before anything runs), runs (run and
# its keyword views), summaries (one run's numbers), tables (plain text), surfaces
# (the surfaces scenario's command and numbers), command (the CLI). The names
# below are those the other studies, the tests, the benchmarks and the
# entry point (pyproject.toml: studies.climb:register) take from studies.climb.
__all__ = ["BUILD_DIR", "CASES", "COMPONENTS", "CSV_COLUMNS", "ClimbError", "DEFLECTION_RUNS",
           "GUIDED_STOP", "KAPPA_STEP_MAX", "RunOptions", "STEP", "case_parameters",
           "check_guided_setpoints", "check_offsets", "check_ranges", "check_run",
           "check_setpoints", "ensure_fmus", "guided_parameters", "offset_parameters",
           "parameters", "parse_offsets", "register", "run", "run_guided", "run_summary",
           "run_unguided", "scenario_from_args", "summarize", "summary_table",
           "surfaces_summary", "uncertainty_draw", "vehicle_variant"]
