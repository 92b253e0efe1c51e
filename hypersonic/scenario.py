"""The climbs the studies run, each one frozen Scenario (pure Python, no FMI).

A Scenario holds everything a climb needs beyond the vehicle and the laws:
the set-points, the guidance constants, the communication step and the stop
times. Every number of a scenario is written once, here; the FMU defaults
(hypersonic.components), GuidanceParams, the SSP parameter sets
(studies.parameter_sets), `climb`, `sweep`, `accuracy`, the build step and
the benchmarks read it. Angles are in radians (degrees only at the edges:
command-line options and printed figures, through hypersonic.params.DEG).

SEED is the seed paper's Section V climb; SCENARIOS names every scenario
(`python -m orchestrator climb --scenario NAME`). A new scenario is one more
Scenario(...) added to SCENARIOS.
"""
from __future__ import annotations

from dataclasses import dataclass

from .params import DEG, ENGINE_NAMES


@dataclass(frozen=True)
class Scenario:
    """One climb at constant dynamic pressure from a trim to a trim.

    Units: ft/s, lbf/ft^2, rad, s. The guided run uses every field; the
    unguided run (kappa held fixed, no adaptive guidance) holds kappa at
    kappa_star and does not use eps1, eps2, kappa0, rho0.
    """

    name: str
    V0: float            # initial trim speed and V_ref(0) = V0_star [ft/s]
    V_inf: float         # final trim speed V_inf_star [ft/s]
    qbar: float          # dynamic pressure held over the climb [lbf/ft^2]
    alpha: float         # angle of attack, initial and final [rad]
    kappa_star: float    # desired prefilter gain (6); the unguided run's fixed kappa [1/s]
    eps1: float          # epsilon_1 of the kappa law (10)
    eps2: float          # epsilon_2 of the rho law (10)
    kappa0: float        # kappa(0) [1/s]
    rho0: float          # rho(0)
    step: float          # communication step [s]
    stop_guided: float   # stop time of the guided run [s]
    stop_unguided: float  # stop time of the unguided run [s]
    saturate: bool       # static saturation of Phi, delta at the Table I limits
    assess_from: float   # the unguided summary's largest tracking errors from here on [s]
    # The vehicle variant (defaults: the seed's vehicle, eq. (1) with its printed D):
    multipliers: tuple[tuple[str, float], ...] = ()   # plant coefficient groups (k_<group>)
    engine: str = "seed"  # choking model's engine variant (params.ENGINES), plant and guidance
    design_deflection_drag: bool = False  # the controller's design model has the deflection drag
    # Plant options beyond the seed (docs/actuators.md): the surfaces behind their
    # actuators; the engine's fuel limiter below Phi_ch
    actuators: bool = False
    fuel_limiter: bool = False
    # A climb that also changes the dynamic pressure (None: held at qbar throughout):
    qbar0: float | None = None  # initial trim's dynamic pressure [lbf/ft^2]; qbar is the final
    # The climb runs the guided climb twice, without and with the deflection guidance
    # (guidance.deflection_guidance, docs/surfaces.md), instead of guided and unguided:
    compare_deflection_guidance: bool = False

    def plant_multipliers(self) -> dict[str, float]:
        """The scenario's plant multipliers {group: factor} (empty: the defaults)."""
        return dict(self.multipliers)

    def vehicle_parameters(self) -> dict[str, object]:
        """The FMU parameters of the vehicle variant other than the multipliers,
        and the plant options ({} for the seed's engine with the options off, so
        the seed's parameter sets are unchanged)."""
        out: dict[str, object] = {}
        if self.engine != "seed":
            index = ENGINE_NAMES.index(self.engine)
            out.update({"plant.engine": index, "guidance.engine": index})
        if self.design_deflection_drag:   # shared: reaches the guidance too
            out["controller.deflection_drag"] = True
        if self.actuators:
            out["plant.actuators"] = True
        if self.fuel_limiter:
            out["plant.fuel_limiter"] = True
        if self.qbar0 is not None:   # the plant's initial trim, and h_ref(0) at its altitude
            out.update({"plant.qbar_init": self.qbar0, "guidance.qbar0_star": self.qbar0})
        return out

    def guidance_constants(self) -> dict[str, float]:
        """The guidance FMU's constants of the laws (10): {parameter: value}."""
        return {"eps1": self.eps1, "eps2": self.eps2, "kappa0": self.kappa0, "rho0": self.rho0}

    @property
    def alpha_deg(self) -> float:
        return self.alpha / DEG


# The seed's Section V. Sources (seed = Serrani et al., the seed paper):
# - V0, V_inf, qbar, alpha: seed Sec. V, "a climbing at constant dynamic pressure
#   qbar = 1800 psf ... from an initial trim condition at V0* = 9000 ft/s to a final
#   trim at V_inf* = 10500 ft/s ... The angle-of-attack is kept constant at
#   alpha* = 2 deg".
# - eps1, eps2, kappa0, rho0, kappa_star: seed Sec. V, "the parameters of the
#   guidance law have been selected as follows: eps1 = 0.1, eps2 = 0.05, kappa0 = 0,
#   rho0 = 1, kappa* = 75"; the first (unguided) simulation "kept fixed at kappa = 75"
#   and has "only static saturations corresponding to the values on Table I"
#   (saturate).
# - step (chosen, docs/controller.md): the largest round step whose Nyquist
#   frequency (157 rad/s) is above the third bending mode (109.1 rad/s).
# - stop_guided (chosen): long enough for the climb to end and for kappa and rho to
#   settle after it (measured: docs/architecture.md, "The scenario"; rho's final
#   decay is like 1/t, docs/guidance.md). The seed's Fig. 4 shows rho settling
#   "very rapidly after t = 200 s".
# - stop_unguided, assess_from (chosen): the unguided run chokes at once with the
#   default options (the seed: "during the first few seconds"); with --keep-going or
#   --no-saturation it runs on, and 400 s leaves 200 s of settled tracking after
#   t = 200 s to assess.
SEED = Scenario(
    name="seed",
    V0=9000.0, V_inf=10500.0, qbar=1800.0, alpha=2.0 * DEG,
    kappa_star=75.0, eps1=0.1, eps2=0.05, kappa0=0.0, rho0=1.0,
    step=0.02, stop_guided=300.0, stop_unguided=400.0, saturate=True, assess_from=200.0,
)

# Parker's vehicle (Parker et al. 2007) with its deflection drag C_D^delta(delta)
# (k_surface_drag = 1), the engine re-derived for it (params.ENGINES["parker"],
# docs/vehicle.md, section 2) and a controller whose design model knows that drag
# (design_deflection_drag: without it the guided climb does not settle on V_inf,
# docs/vehicle.md, section 3). Everything else, set-points included, is the seed's
# climb: with the term the seed's set-points are feasible (the study's table).
PARKER = Scenario(
    name="parker",
    V0=SEED.V0, V_inf=SEED.V_inf, qbar=SEED.qbar, alpha=SEED.alpha,
    kappa_star=SEED.kappa_star, eps1=SEED.eps1, eps2=SEED.eps2, kappa0=SEED.kappa0,
    rho0=SEED.rho0, step=SEED.step, stop_guided=SEED.stop_guided,
    stop_unguided=SEED.stop_unguided, saturate=SEED.saturate, assess_from=SEED.assess_from,
    multipliers=(("surface_drag", 1.0),), engine="parker", design_deflection_drag=True,
)

# The surfaces scenario (issue 15): the seed's climb combined with a change of dynamic
# pressure, from the seed's initial trim at qbar = 1800 psf to a final trim at
# 1750 psf (inside Table I: 182.5..2200 psf), so that h_c jumps by ~640 ft at
# t = 0 on top of the climb. Chosen among the runs of docs/surfaces.md, section 5
# (final qbar 1500, 1700, 1750, 1850, 1900, 2000, 2200 psf, and the seed's climb
# with omega_h = 1, 2, 3 rad/s): with the present scheme (fixed omega_h) it drives
# the surface commands past +-20 deg and past the rate limit for several seconds
# without choking (1700 psf saturates longer; 1850 psf and above, and 1500 psf,
# choke within 2 s; omega_h = 2 rad/s destabilises the climb: a manoeuvre
# no guidance of h_ref's bandwidth is needed to show). Everything else is the seed's.
SURFACES = Scenario(
    name="surfaces",
    V0=SEED.V0, V_inf=SEED.V_inf, qbar=1750.0, alpha=SEED.alpha,
    kappa_star=SEED.kappa_star, eps1=SEED.eps1, eps2=SEED.eps2, kappa0=SEED.kappa0,
    rho0=SEED.rho0, step=SEED.step, stop_guided=SEED.stop_guided,
    stop_unguided=SEED.stop_unguided, saturate=SEED.saturate, assess_from=SEED.assess_from,
    qbar0=SEED.qbar, compare_deflection_guidance=True,
)

SCENARIOS: dict[str, Scenario] = {s.name: s for s in (SEED, PARKER, SURFACES)}


def scenario(name: str) -> Scenario:
    """The scenario of that name; KeyError naming the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(sorted(SCENARIOS))}") \
            from None
