"""The SSP parameter sets of a climb (hypersonic.scenario; the seed's Sec. V by
default): the values the three FMUs get, by "instance.variable", for the
unguided and the guided run.

Shared by the climb, the campaigns, the accuracy study and the build step's
system file, so that each reads one definition: case_parameters (a Scenario and
the run's case: unguided, guided or hedged); parameters, guided_parameters,
scenario_parameters and hedging_parameters are its views for the callers that
hold loose set-points or a guided flag.
"""
from __future__ import annotations

import dataclasses

from hypersonic.components.base import ComponentError
from hypersonic.components.controller import shared_values
from hypersonic.scenario import SEED, Scenario

from orchestrator.errors import OrchestratorError

COMPONENTS = ("plant", "controller", "guidance")
# FMUs built beside the components that replace one of them in a system (the
# instance keeps the component's name): {FMU: the component it replaces}. They
# are left out of system.ssp (two producers of the reference would be ambiguous).
ALTERNATIVES = {"hedging": "guidance"}


def one_system(fmus: dict) -> dict:
    """The FMUs of one closed loop from a map {instance: FMU} that may hold every
    FMU built (ensure_fmus, a test's build of fmus/): the alternatives given under
    their own name are left out; swapped in, they carry the replaced component's
    instance name (`guidance`), as hedging_compare does.

    The components come in COMPONENTS order whatever the map's order: the SSP
    declares them in it, and the Gauss-Seidel order's ties follow the declaration
    (orchestrator.graph), so a climb does not depend on how a caller built the map."""
    kept = {n: p for n, p in fmus.items() if n not in ALTERNATIVES}
    ordered = {n: kept.pop(n) for n in COMPONENTS if n in kept}
    return {**ordered, **kept}
STEP = SEED.step                  # the seed's climb (hypersonic.scenario)
GUIDED_STOP = SEED.stop_guided


class ClimbError(OrchestratorError):
    """A climb that cannot run (infeasible set-point, missing FMU, bad option)."""

    def __str__(self) -> str:  # the message names what is wrong; no simulation time yet
        return self.message


CASES = ("unguided", "guided", "hedged")


def case_parameters(scenario: Scenario, case: str,
                    multipliers: dict[str, float] | None = None,
                    extra: dict[str, object] | None = None, *, kappa: float | None = None,
                    guidance: dict[str, float] | None = None) -> dict[str, object]:
    """The SSP parameter set of one run of the scenario: the one definition the
    other parameter sets of this module are views of.

    case: "unguided" (kappa fixed, no adaptive guidance), "guided" (the adaptive
    guidance, with the scenario's constants of the laws (10) under guidance:
    eps1, eps2, kappa0, rho0, b0, sigma1, ... by name) or "hedged" (the hedging
    FMU as "guidance": the unguided set with the plant's fuel limiter on and the
    controller's adaptive element and delta law at the plant's applied inputs,
    controller.applied_inputs: Johnson and Calise's construction,
    docs/hedging.md). kappa: the prefilter gain of the fixed-kappa runs
    (default: the scenario's kappa_star, HEDGING_KAPPA for "hedged"); the guided
    run's kappa_star is the scenario's. The scenario's vehicle variant and plant
    options (Scenario.plant_multipliers, vehicle_parameters) go under the
    multipliers and extra given; extra: any "instance.variable" value (a
    controller parameter the guidance shares, controller.SHARED, set as
    "controller.NAME", reaches the guidance too)."""
    if case not in CASES:
        raise ClimbError(f"run case {case!r} must be one of {', '.join(CASES)}")
    s = scenario
    if case == "hedged":
        extra = {**s.vehicle_parameters(), "plant.fuel_limiter": True,
                 "controller.applied_inputs": True, **(extra or {})}
        kappa = HEDGING_KAPPA if kappa is None else kappa
    if s.multipliers:
        multipliers = {**s.plant_multipliers(), **(multipliers or {})}
    variant = s.vehicle_parameters()
    if variant:
        extra = {**variant, **(extra or {})}
    guided = case == "guided"
    gain = s.kappa_star if guided or kappa is None else kappa
    values = {"plant.V_init": s.V0, "plant.qbar_init": s.qbar, "plant.alpha_init": s.alpha,
              "guidance.V0_star": s.V0, "guidance.Vinf_star": s.V_inf,
              "guidance.qbar_star": s.qbar, "guidance.alpha0_star": s.alpha,
              "guidance.alpha_star": s.alpha, "guidance.kappa_star": gain,
              "guidance.fixed_kappa": not guided, "controller.saturate": s.saturate}
    for group, factor in (multipliers or {}).items():
        values[f"plant.k_{group}"] = factor
    if guided:
        for name, value in {**s.guidance_constants(), **(guidance or {})}.items():
            values[f"guidance.{name}"] = value
    values.update(extra or {})
    return share(values)


def _bare(scenario: Scenario, **fields) -> Scenario:
    """The scenario with the fields given and without its vehicle variant and
    plant options: the loose-value parameter sets below add none of them."""
    return dataclasses.replace(scenario, multipliers=(), engine="seed",
                               design_deflection_drag=False, actuators=False,
                               fuel_limiter=False, qbar0=None, **fields)


def parameters(kappa: float, v_initial: float, v_final: float, qbar: float, alpha: float,
               saturate: bool, multipliers: dict[str, float] | None,
               extra: dict[str, object] | None = None) -> dict[str, object]:
    """The SSP parameter set of the unguided climb (kappa fixed) at these
    set-points: case_parameters of the seed's climb with them."""
    s = _bare(SEED, V0=v_initial, V_inf=v_final, qbar=qbar, alpha=alpha, saturate=saturate)
    return case_parameters(s, "unguided", multipliers, extra, kappa=kappa)


def guided_parameters(v_initial: float, v_final: float, qbar: float, alpha: float,
                      saturate: bool, multipliers: dict[str, float] | None,
                      kappa_star: float = SEED.kappa_star,
                      guidance: dict[str, float] | None = None,
                      extra: dict[str, object] | None = None,
                      scenario: Scenario = SEED) -> dict[str, object]:
    """The SSP parameter set of the guided climb at these set-points with the
    scenario's constants of the laws (10) (not its vehicle variant): the
    case_parameters of "guided"."""
    s = _bare(scenario, V0=v_initial, V_inf=v_final, qbar=qbar, alpha=alpha,
              saturate=saturate, kappa_star=kappa_star)
    return case_parameters(s, "guided", multipliers, extra, guidance=guidance)


def share(values: dict[str, object]) -> dict[str, object]:
    """values with the controller's shared parameters given to the guidance too."""
    try:
        return shared_values(values)
    except (ComponentError, ValueError) as e:   # ValueError: a value that is not a number
        raise ClimbError(str(e)) from None


def scenario_parameters(scenario: Scenario, guided: bool,
                        multipliers: dict[str, float] | None = None,
                        extra: dict[str, object] | None = None,
                        kappa: float | None = None) -> dict[str, object]:
    """The parameter set of the scenario's guided or unguided run (kappa: the
    unguided run's fixed gain, default the scenario's kappa_star):
    case_parameters of that case."""
    return case_parameters(scenario, "guided" if guided else "unguided", multipliers, extra,
                           kappa=kappa)


# The hedging baseline's prefilter gain (chosen, docs/hedging.md, section 4): the
# seed's kappa_star = 75 1/s keeps the reference model's own rate -kappa (V_ref -
# V_inf), which the controller reads as V_ref_dot, near 1e5 ft/s^2 for as long as
# the hedge holds V_ref back, and the climb departs within 4 s (the controller
# uses V_ref_dot in gamma_ref's derivatives too). Of the gains tried on the seed's
# climb, 0.05, 0.2, 1 and 3 1/s complete it, 10 1/s departs at 8 s and 75 1/s at
# 3.3 s; 1 1/s is a factor 3 below the largest that completed.
HEDGING_KAPPA = 1.0


def hedging_parameters(scenario: Scenario, multipliers: dict[str, float] | None = None,
                       extra: dict[str, object] | None = None,
                       kappa: float = HEDGING_KAPPA) -> dict[str, object]:
    """The parameter set of the scenario's climb with the hedging FMU as "guidance"
    (hypersonic.components.hedging: the fixed-kappa reference, hedged) at the
    prefilter gain kappa: case_parameters of "hedged"."""
    return case_parameters(scenario, "hedged", multipliers, extra, kappa=kappa)
