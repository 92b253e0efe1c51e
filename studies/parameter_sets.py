"""The SSP parameter sets of a climb (hypersonic.scenario; the seed's Sec. V by
default): the values the three FMUs get, by "instance.variable", for the
unguided and the guided run.

Shared by the climb, the campaigns, the accuracy study and the build step's
system file, so that each reads one definition.
"""
from __future__ import annotations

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
    instance name (`guidance`), as hedging_compare does."""
    return {n: p for n, p in fmus.items() if n not in ALTERNATIVES}
STEP = SEED.step                  # the seed's climb (hypersonic.scenario)
GUIDED_STOP = SEED.stop_guided


class ClimbError(OrchestratorError):
    """A climb that cannot run (infeasible set-point, missing FMU, bad option)."""

    def __str__(self) -> str:  # the message names what is wrong; no simulation time yet
        return self.message


def parameters(kappa: float, v_initial: float, v_final: float, qbar: float, alpha: float,
               saturate: bool, multipliers: dict[str, float] | None,
               extra: dict[str, object] | None = None) -> dict[str, object]:
    """The SSP parameter set of the unguided climb (kappa fixed); extra: any
    "instance.variable" value (the controller's shared ones reach the guidance
    too, hypersonic.components.controller.shared_values)."""
    values = {"plant.V_init": v_initial, "plant.qbar_init": qbar, "plant.alpha_init": alpha,
              "guidance.V0_star": v_initial, "guidance.Vinf_star": v_final,
              "guidance.qbar_star": qbar, "guidance.alpha0_star": alpha,
              "guidance.alpha_star": alpha, "guidance.kappa_star": kappa,
              "guidance.fixed_kappa": True, "controller.saturate": saturate}
    for group, factor in (multipliers or {}).items():
        values[f"plant.k_{group}"] = factor
    values.update(extra or {})
    return share(values)


def guided_parameters(v_initial: float, v_final: float, qbar: float, alpha: float,
                      saturate: bool, multipliers: dict[str, float] | None,
                      kappa_star: float = SEED.kappa_star,
                      guidance: dict[str, float] | None = None,
                      extra: dict[str, object] | None = None,
                      scenario: Scenario = SEED) -> dict[str, object]:
    """The SSP parameter set of the guided climb (adaptive guidance on).

    guidance: guidance FMU parameters (eps1, eps2, kappa0, rho0, b0, sigma1, ...)
    over the scenario's constants of the laws (10); extra: any "instance.variable"
    value. A controller parameter the guidance shares (controller.SHARED) is set
    as "controller.NAME" and reaches the guidance too."""
    values = parameters(kappa_star, v_initial, v_final, qbar, alpha, saturate, multipliers)
    values["guidance.fixed_kappa"] = False
    for name, value in {**scenario.guidance_constants(), **(guidance or {})}.items():
        values[f"guidance.{name}"] = value
    values.update(extra or {})
    return share(values)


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
    unguided run's fixed gain, default the scenario's kappa_star), with its
    vehicle variant and plant options (Scenario.plant_multipliers,
    vehicle_parameters) under the multipliers and extra given (the seed: none)."""
    s = scenario
    if s.multipliers:
        multipliers = {**s.plant_multipliers(), **(multipliers or {})}
    variant = s.vehicle_parameters()
    if variant:
        extra = {**variant, **(extra or {})}
    if guided:
        return guided_parameters(s.V0, s.V_inf, s.qbar, s.alpha, s.saturate, multipliers,
                                 s.kappa_star, extra=extra, scenario=s)
    return parameters(s.kappa_star if kappa is None else kappa, s.V0, s.V_inf, s.qbar, s.alpha,
                      s.saturate, multipliers, extra)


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
    (hypersonic.components.hedging: the fixed-kappa reference, hedged): the
    unguided run's set at the prefilter gain kappa (HEDGING_KAPPA) with the plant's fuel limiter on, the
    controller's adaptive element and delta law at the plant's applied inputs
    (controller.applied_inputs: Johnson and Calise's construction, docs/hedging.md),
    the controller's saturation as the scenario's, and the scenario's vehicle
    variant and actuators (Scenario.vehicle_parameters)."""
    values = {**scenario.vehicle_parameters(), "plant.fuel_limiter": True,
              "controller.applied_inputs": True, **(extra or {})}
    return scenario_parameters(scenario, guided=False, multipliers=multipliers, extra=values,
                               kappa=kappa)
