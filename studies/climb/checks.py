"""The climb's checks before anything runs: set-points inside Table I and with a
feasible trim, the guided run's set-points over Theta1 and for the perturbed
vehicle, the stop time, step, gain and recording of a run, and the off-trim
starts (--initial-offset)."""
from __future__ import annotations

import math
import sys

from hypersonic.laws import controller as law
from hypersonic.components.plant import INITIAL_OFFSETS, initial_values, offset_state
from hypersonic.vehicle.envelope import violations
from hypersonic.laws.guidance import (Deceleration, GuidanceParams, InfeasibleSetpoint,
                                 check_setpoints as feasible)
from hypersonic.vehicle.model import Vehicle
from hypersonic.params import DEG, ENGINE_NAMES, ENVELOPE, PHI_0, perturbed
from hypersonic.vehicle.plant import VehicleSystem
from hypersonic.scenario import SEED, Scenario
from hypersonic.vehicle.spline import functions
from hypersonic.vehicle.trim import trim

from orchestrator.simulation import MAX_STEPS

from ..parameter_sets import ClimbError
from ..records import RECORDS


# The set-points' ranges: Table I (hypersonic.params.ENVELOPE), checked before any
# trim is attempted (a trim at qbar = 0 or alpha = 90 deg divides by zero).
SETPOINT_RANGES = {"v_initial": ("V", "initial velocity", "ft/s", 1.0),
                   "v_final": ("V", "final velocity", "ft/s", 1.0),
                   "qbar": ("qbar", "dynamic pressure", "psf", 1.0),
                   "alpha": ("alpha", "angle of attack", "deg", DEG)}


def check_ranges(**values: float) -> None:
    """Refuse a set-point that is not a finite number inside its Table I range."""
    for name, value in values.items():
        key, label, unit, scale = SETPOINT_RANGES[name]
        lo, hi, _ = ENVELOPE[key]
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ClimbError(f"{label} {value!r} is not a number") from None
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ClimbError(f"{label} {v / scale:g} {unit} is outside Table I "
                             f"[{lo / scale:g}, {hi / scale:g}] {unit}")


# The largest kappa * step the climb accepts: 53 ln 2, where exp(-kappa step) drops
# below 2^-53, the relative precision of a double. The prefilter (6) gives
# V_ref - V_inf = (V0 - V_inf) exp(-kappa t) exactly, so past this V_ref reaches
# V_inf to the last bit within the first communication step: the reference is
# then a step in V whatever the gain, and a larger kappa changes nothing in it but
# multiplies the h_ref filter's substeps (their number grows with kappa step,
# hypersonic.laws.reference.advance) and the reference's derivatives (kappa, kappa^2).
# The time constant 1/kappa must be at least step / KAPPA_STEP_MAX.
KAPPA_STEP_MAX = -math.log(sys.float_info.epsilon / 2.0)


def check_run(stop: float, step: float, kappa: float | None = None,
              record_every: int = 1, record: str = "figures") -> None:
    """Refuse a stop time, step, prefilter gain, record_every or record out of range,
    and a run of more communication steps, or of a larger kappa * step, than it can
    do in bounded time (MAX_STEPS, KAPPA_STEP_MAX)."""
    for label, value in (("stop time", stop), ("communication step", step)) + (
            (("prefilter gain kappa", kappa),) if kappa is not None else ()):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ClimbError(f"{label} {value!r} must be a finite number > 0")
    if step > stop:
        raise ClimbError(f"communication step {step:g} must be at most the stop time {stop:g}")
    if stop / step > MAX_STEPS:
        raise ClimbError(f"{stop / step:.3g} communication steps to {stop:g} s by {step:g} s: "
                         f"more than the {MAX_STEPS:.0e} a run may take (a typo in --step?)")
    if kappa is not None and kappa * step > KAPPA_STEP_MAX:
        raise ClimbError(
            f"prefilter gain kappa {kappa:g} 1/s is too large for the step {step:g} s: its "
            f"time constant 1/kappa = {1.0 / kappa:.3g} s is under step/{KAPPA_STEP_MAX:.3g}, "
            "so V_ref reaches V_inf to the last bit within one step (exp(-kappa step) < "
            "2^-53) and a larger gain only multiplies the reference filter's work; at most "
            f"{KAPPA_STEP_MAX / step:.4g} 1/s at this step")
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise ClimbError(f"record_every {record_every!r} must be an integer >= 1")
    if record not in RECORDS:
        raise ClimbError(f"record {record!r} must be one of {', '.join(RECORDS)}")


def check_setpoints(v_initial: float, v_final: float, qbar: float, alpha: float,
                    scenario: Scenario = SEED) -> None:
    """Refuse set-points whose trim (of the scenario's vehicle variant: the nominal
    vehicle for the seed) is outside Table I or not feasible."""
    check_ranges(v_initial=v_initial, v_final=v_final, qbar=qbar, alpha=alpha)
    vehicle = Vehicle(perturbed(scenario.plant_multipliers()) if scenario.multipliers else None)
    phi_ch = functions(scenario.engine, compiled=False)[0]
    for label, V in (("initial", v_initial), ("final", v_final)):
        t = trim(vehicle, V, qbar, alpha)
        values = dict(V=V, h=t.h, gamma=0.0, theta=alpha, Q=0.0, alpha=alpha, qbar=qbar,
                      Phi=t.Phi, delta_c=t.delta_c, delta_e=t.delta_e)
        limit = phi_ch(alpha, qbar, V)
        if not PHI_0 < t.Phi < limit:
            raise ClimbError(f"{label} set-point V = {V} ft/s, qbar = {qbar} psf, alpha = "
                             f"{alpha / DEG:g} deg is not feasible: trim Phi = {t.Phi:.4f} "
                             f"not inside (Phi_0 = {PHI_0}, Phi_ch = {limit:.4f})")
        bad = violations(values)
        if bad:
            raise ClimbError(f"{label} set-point V = {V} ft/s, qbar = {qbar} psf, alpha = "
                             f"{alpha / DEG:g} deg: its trim is outside Table I ({'; '.join(bad)})")


# --- off-trim starts (--initial-offset) ----------------------------------------------
# The rigid states an off-trim start may offset, in the command line's units:
# {state: (unit, scale to the plant's unit)}; inside, radians (params.DEG)
OFFSET_UNITS = {"V": ("ft/s", 1.0), "h": ("ft", 1.0), "gamma": ("deg", DEG),
                "theta": ("deg", DEG), "Q": ("deg/s", DEG)}
# the quantities of the initial state checked against Table I, with the units shown
_STATE_UNITS = {**OFFSET_UNITS, "alpha": ("deg", DEG), "qbar": ("psf", 1.0),
                "Mach": ("", 1.0)}


def parse_offsets(items) -> dict[str, float]:
    """{state: offset in the plant's units (ft/s, ft, rad, rad/s)} from
    --initial-offset NAME=VALUE texts in the command line's units (V ft/s, h ft,
    gamma and theta deg, Q deg/s). ClimbError naming a bad item."""
    offsets = {}
    for text in items:
        name, sep, value = (part.strip() for part in text.partition("="))
        if not sep or not name:
            raise ClimbError(f"--initial-offset takes STATE=VALUE, got {text!r}")
        if name not in OFFSET_UNITS:
            raise ClimbError(f"--initial-offset {text!r}: unknown state {name!r} "
                             f"(known: {', '.join(OFFSET_UNITS)})")
        if name in offsets:
            raise ClimbError(f"--initial-offset {name} is given twice")
        try:
            number = float(value)
        except ValueError:
            raise ClimbError(f"--initial-offset {text!r}: {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ClimbError(f"--initial-offset {text!r}: {value!r} is not finite")
        offsets[name] = number * OFFSET_UNITS[name][1]
    return offsets


def offset_parameters(offsets: dict[str, float]) -> dict[str, float]:
    """The plant's parameters of an off-trim start ({state: offset}, plant units)."""
    return {f"plant.{INITIAL_OFFSETS[name][0]}": float(v) for name, v in offsets.items()}


def check_offsets(offsets: dict[str, float], v_initial: float, qbar: float, alpha: float,
                  multipliers: dict[str, float] | None = None) -> None:
    """Refuse offsets that put the initial state (the trim of the true vehicle at
    the set-point, offset) outside Table I, naming the quantity in the command
    line's units."""
    if not any(offsets.values()):
        return
    system, t = VehicleSystem.trimmed(v_initial, qbar, alpha, multipliers)
    system.x = offset_state(system.x, offsets)
    values = initial_values(system, t.u)
    bad = []
    for name, (unit, scale) in _STATE_UNITS.items():
        lo, hi, _ = ENVELOPE[name]
        if name in values and not lo <= values[name] <= hi:
            bad.append(f"{name} = {values[name] / scale:.6g} {unit} outside "
                       f"[{lo / scale:g}, {hi / scale:g}]".replace("  ", " "))
    if bad:
        given = ", ".join(f"{n}={v / OFFSET_UNITS[n][1]:g}" for n, v in offsets.items())
        raise ClimbError(f"--initial-offset {given}: the initial state leaves Table I "
                         f"({'; '.join(bad)})")


# --- the guided run's set-points (the seed's second simulation) ---------------------
def check_guided_setpoints(values: dict[str, object]) -> None:
    """Refuse the guided climb when a set-point is not feasible (reading-the-paper.md 6).

    Over Theta_1 (the seed's definition: for every theta1_hat in it) and for the
    true vehicle (its trim at both ends, when the plant is perturbed)."""
    d = GuidanceParams()   # the FMU's defaults: those of the seed's climb
    get = lambda k, default: float(values.get(k, default))  # noqa: E731
    p = GuidanceParams(V0_star=get("guidance.V0_star", d.V0_star),
                       Vinf_star=get("guidance.Vinf_star", d.Vinf_star),
                       qbar_star=get("guidance.qbar_star", d.qbar_star),
                       alpha_star=get("guidance.alpha_star", d.alpha_star),
                       engine=ENGINE_NAMES[int(values.get("guidance.engine", 0))])
    phi_ch = functions(p.engine, compiled=False)[0]
    width = get("controller.Theta1_width", law.DEFAULT_WIDTH)
    box = law.box_around(law.NOMINAL[0], width, get("controller.Theta_eps", law.DEFAULT_EPS))
    try:
        feasible(p, law.NOMINAL[0], law.box_bounds(box))
    except Deceleration as e:
        raise ClimbError(str(e)) from None
    except InfeasibleSetpoint as e:
        raise ClimbError(f"{e} (over Theta1 = nominal (1 +- {width:g}))") from None
    multipliers = {k[len("plant.k_"):]: float(v) for k, v in values.items()
                   if k.startswith("plant.k_")}
    if multipliers:
        vehicle = Vehicle(perturbed(multipliers))
        for label, V in (("initial", p.V0_star), ("final", p.Vinf_star)):
            t = trim(vehicle, V, p.qbar_star, p.alpha_star)
            limit = phi_ch(p.alpha_star, p.qbar_star, V)
            if not PHI_0 < t.Phi < limit:
                raise ClimbError(f"infeasible: {label} set-point V = {V:.1f} ft/s, qbar = "
                                 f"{p.qbar_star:.1f} psf, alpha = {p.alpha_star / DEG:.3f} deg: "
                                 f"the perturbed vehicle's trim Phi = {t.Phi:.4f} is not inside "
                                 f"(Phi_0 = {PHI_0:.4f}, Phi_ch = {limit:.4f})")
