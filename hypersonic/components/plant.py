"""The plant: the flexible hypersonic vehicle of the seed's eq. (1), specified once.

Over hypersonic.vehicle.plant.VehicleSystem. The plant starts trimmed (gamma = 0) at
V_init, qbar_init, alpha_init; its input start values are the trim of the
nominal vehicle at the default parameters (the trim inputs depend on qbar and
alpha only, not on V). It integrates inside a step in substeps of at most
`substep` seconds, whatever the communication step: RK4 for the rigid body,
RK4 with an integrating factor for the bending modes
(hypersonic.vehicle.plant.held_input_step).

Off-trim starts: the parameters dV_init, dh_init, dgamma_init, dtheta_init,
dQ_init (INITIAL_OFFSETS) are added to the trimmed initial state's V, h, gamma,
theta, Q. alpha = theta - gamma follows (a theta or gamma offset changes it);
the bending modes stay at the trim's static deflection and the trim outputs
(Phi_trim, ...) stay the trim's. The initial state must be inside Table I
(offset_problem says what leaves it).

Options beyond the seed (issue 15; docs/actuators.md), both off by default, and
then every result is the seed's plant's, bit for bit:

* `actuators`: each surface follows its command through a first-order lag with
  position and rate saturation (hypersonic.vehicle.actuator; actuator_bandwidth,
  delta_rate_max, delta_max). The actuator positions are plant state (the
  attribute `actuator`, in the FMU state), starting at the trim deflections.
* `fuel_limiter`: the engine applies Phi clamped to [Phi_0, Phi_ch - margin],
  Phi_ch at the state at the start of the step (fuel_limiter_margin).

The outputs Phi_applied, delta_c_applied, delta_e_applied say what the vehicle
receives (the inputs when the options are off).
"""
from hypersonic.vehicle.actuator import fuel_limit, position_limit
from hypersonic.params import (ACTUATOR_BANDWIDTH, COEFFICIENTS, DEFAULT_MULTIPLIERS,
                               DELTA_MAX, DELTA_RATE_MAX, ENGINE_NAMES, ENVELOPE, GROUPS)
from hypersonic.vehicle.envelope import violations
from hypersonic.vehicle.plant import (H_MAX, MEASURED, STATE, VehicleSystem, domain_problem,
                              in_domain)
from hypersonic.scenario import SEED

from .base import Component, ComponentError
from .experiment import SEED_CLIMB
from .ports import Port
from .units import DESCRIPTIONS, UNITS

V0, QBAR0, ALPHA0 = SEED.V0, SEED.qbar, SEED.alpha  # the initial trim of the seed's climb
_DEFAULT_TRIM = VehicleSystem.trimmed(V0, QBAR0, ALPHA0)[1]


# The fuel limiter's margin below Phi_ch, chosen (docs/actuators.md has the
# measurements): below the seed's guided climb's smallest margin, so that the
# limiter does not act on that climb; about twice the largest fall of Phi_ch over
# one communication step while the vehicle is inside Table I (on the unguided
# climb with the limiter on, which departs in pitch), so that Phi clamped at the
# step's start stays below Phi_ch at its end.
FUEL_LIMITER_MARGIN = 0.02


# The rigid states an off-trim start may offset: {state: (parameter, unit, description)}
INITIAL_OFFSETS = {
    "V": ("dV_init", "ft/s", "airspeed"),
    "h": ("dh_init", "ft", "altitude"),
    "gamma": ("dgamma_init", "rad", "flight-path angle (alpha = theta - gamma follows)"),
    "theta": ("dtheta_init", "rad", "pitch attitude (alpha = theta - gamma follows)"),
    "Q": ("dQ_init", "rad/s", "pitch rate"),
}


def offset_state(x, offsets: dict[str, float]) -> tuple[float, ...]:
    """The state x (hypersonic.vehicle.plant.STATE order) with {rigid state: offset} added;
    the bending modes as in x."""
    x = list(x)
    for name, value in offsets.items():
        x[STATE.index(name)] += value
    return tuple(x)


def offset_problem(system: VehicleSystem, u) -> str | None:
    """What of the state of `system` (with the inputs u held) is outside Table I,
    or None (every state and derived quantity, not the inputs)."""
    values = initial_values(system, u)
    bad = violations({k: v for k, v in values.items() if k in CHECKED})
    return "; ".join(bad) if bad else None


CHECKED = ("V", "h", "gamma", "theta", "Q", "alpha", "qbar", "Mach")  # offset_problem's


def initial_values(system: VehicleSystem, u) -> dict[str, float]:
    """The measured values of system's state (u held); only the rigid state and
    alpha when the state is outside Table I's altitudes (the atmosphere model
    has no values there)."""
    x = system.x
    lo, hi, _ = ENVELOPE["h"]
    if not lo <= x[1] <= hi:
        return {"V": x[0], "h": x[1], "gamma": x[2], "theta": x[3], "Q": x[4],
                "alpha": x[3] - x[2]}
    return system.measure(u)


def _range(name):
    lo, hi, _ = ENVELOPE[name]
    return lo, hi


def _ports():
    ports = [
        Port("Phi", "input", unit=UNITS["Phi"], start=_DEFAULT_TRIM.Phi,
             description="fuel-to-air equivalence ratio"),
        Port("delta_c", "input", unit=UNITS["delta_c"], start=_DEFAULT_TRIM.delta_c,
             description="canard deflection"),
        Port("delta_e", "input", unit=UNITS["delta_e"], start=_DEFAULT_TRIM.delta_e,
             description="elevator deflection"),
    ]
    for name in MEASURED:
        ports.append(Port(name, "output", unit=UNITS[name], depends_on=(),
                          description=DESCRIPTIONS[name]))
    ports += [
        Port("Phi_trim", "output", unit="1", depends_on=(), description="Phi at the initial trim"),
        Port("delta_c_trim", "output", unit="rad", depends_on=(), description="canard at the initial trim"),
        Port("delta_e_trim", "output", unit="rad", depends_on=(), description="elevator at the initial trim"),
        Port("Phi_applied", "output", unit=UNITS["Phi"], depends_on=(),
             description="Phi the engine applied over the last step (the input Phi "
                         "unless fuel_limiter clamps it; before the first step: the "
                         "input clamped at the initial state)"),
        Port("delta_c_applied", "output", unit=UNITS["delta_c"], depends_on=(),
             description="canard deflection the vehicle has at t_x (the input delta_c "
                         "unless actuators: the canard actuator's position)"),
        Port("delta_e_applied", "output", unit=UNITS["delta_e"], depends_on=(),
             description="elevator deflection the vehicle has at t_x (the input delta_e "
                         "unless actuators: the elevator actuator's position)"),
        Port("t_x", "output", unit=UNITS["t_x"], depends_on=(),
             description="time at which V, h, gamma, theta, Q were sampled (the end of "
                         "the last step; the start time before the first): tells a "
                         "consumer stepped before the plant that they are a step old"),
        Port("choked", "output", type="Boolean", depends_on=(),
             description="Phi applied over the last step >= Phi_ch at its end (thermal choking)"),
        Port("in_envelope", "output", type="Boolean", depends_on=(),
             description="every range of the seed's Table I holds"),
        Port("V_init", "parameter", unit="ft/s", start=V0, min=_range("V")[0], max=_range("V")[1],
             description="initial airspeed (the plant starts trimmed, gamma = 0)"),
        Port("qbar_init", "parameter", unit="lbf/ft2", start=QBAR0,
             min=_range("qbar")[0], max=_range("qbar")[1],
             description="initial dynamic pressure (sets the initial altitude)"),
        Port("alpha_init", "parameter", unit="rad", start=ALPHA0,
             min=_range("alpha")[0], max=_range("alpha")[1],
             description="initial angle of attack (the trim's)"),
    ]
    ports += [Port(parameter, "parameter", unit=unit, start=0.0,
                   description=f"initial offset of {name} from the trim: {what}")
              for name, (parameter, unit, what) in INITIAL_OFFSETS.items()]
    ports += [
        Port("flexible", "parameter", type="Boolean", start=True,
             description="false removes the bending modes and their coupling"),
        Port("engine", "parameter", type="Integer", start=0, min=0, max=len(ENGINE_NAMES) - 1,
             description="engine variant of the choking limit Phi_ch (hypersonic.params."
                         "ENGINES): " + ", ".join(f"{i} {n}" for i, n in enumerate(ENGINE_NAMES))),
        Port("substep", "parameter", unit="s", start=H_MAX, min=1e-5, max=0.02,
             description="largest integration substep inside doStep (rigid RK4, modes "
                         "exact between forcing samples)"),
    ]
    ports += [
        Port("actuators", "parameter", type="Boolean", start=False,
             description="true puts each surface behind an actuator: a first-order lag "
                         "with position and rate saturation (docs/actuators.md)"),
        Port("actuator_bandwidth", "parameter", unit="rad/s", start=ACTUATOR_BANDWIDTH,
             min=1e-3, max=1e4, description="bandwidth omega_a of the actuators' lag"),
        Port("delta_rate_max", "parameter", unit="rad/s", start=DELTA_RATE_MAX,
             min=1e-6, max=100.0, description="rate limit of both surface actuators"),
        Port("delta_max", "parameter", unit="rad", start=DELTA_MAX, min=0.0, max=1.5,
             description="position limit of both surface actuators (|delta| <= delta_max)"),
        Port("fuel_limiter", "parameter", type="Boolean", start=False,
             description="true clamps the applied Phi to [Phi_0, Phi_ch - "
                         "fuel_limiter_margin], Phi_ch at the state at the step's start"),
        Port("fuel_limiter_margin", "parameter", unit="1", start=FUEL_LIMITER_MARGIN,
             min=0.0, max=1.0, description="the fuel limiter's margin below Phi_ch"),
    ]
    for group in GROUPS:
        lo, hi = (0.0, 2.0) if group == "surface_drag" else (0.5, 1.5)
        ports.append(Port(f"k_{group}", "parameter", unit="1",
                          start=DEFAULT_MULTIPLIERS.get(group, 1.0), min=lo, max=hi,
                          description=f"multiplier on the {group} coefficients (true vehicle)"))
    for name in COEFFICIENTS:  # one by one, on top of the group's (hypersonic.params)
        ports.append(Port(f"k_{name}", "parameter", unit="1", start=1.0, min=0.5, max=1.5,
                          description=f"multiplier on {name} alone (true vehicle)"))
    return tuple(ports)


class Plant(Component):
    """The vehicle: inputs Phi, delta_c, delta_e; outputs its measurements
    (hypersonic.vehicle.plant.MEASURED), the applied inputs, the trim, t_x, choked and
    in_envelope."""

    default_experiment = SEED_CLIMB  # the FMU's <DefaultExperiment>
    description = ("Flexible air-breathing hypersonic vehicle, longitudinal (Serrani et al., "
                   "eq. 1). Alone, with its inputs held at their start values (the initial "
                   "trim), it is the open-loop airframe, which is unstable: it departs from "
                   "the trim and its state leaves the model's domain within its default "
                   "experiment, where it refuses the step with the reason as an error "
                   "message. The closed loop (system.ssp: with the controller and the "
                   "guidance) flies the climb.")
    PORTS = _ports()
    # the vehicle itself is rebuilt from the parameters; actuator: the surfaces'
    # actuator positions (delta_c, delta_e), the trim's when the actuators are off
    state_names = ("system.x", "actuator")
    # outputs compute_outputs() writes, in the order VehicleSystem.measure returns them
    MEASURED_PORTS = MEASURED + ("choked", "in_envelope")

    def setup(self):
        multipliers = {g: getattr(self, f"k_{g}") for g in (*GROUPS, *COEFFICIENTS)}
        if not 0 <= int(self.engine) < len(ENGINE_NAMES):
            raise ComponentError(f"engine = {self.engine} must be one of " + ", ".join(
                f"{i} ({n})" for i, n in enumerate(ENGINE_NAMES)))
        try:
            self.system, self.trim = VehicleSystem.trimmed(
                self.V_init, self.qbar_init, self.alpha_init, multipliers, self.flexible,
                self.substep, ENGINE_NAMES[int(self.engine)])
        except Exception as e:  # a trim failure names the parameters
            raise ComponentError(f"cannot trim at V_init = {self.V_init}, qbar_init = "
                                 f"{self.qbar_init}, alpha_init = {self.alpha_init}: {e}") from e
        self.Phi_trim, self.delta_c_trim, self.delta_e_trim = self.trim.u
        offsets = {name: getattr(self, p) for name, (p, _, _) in INITIAL_OFFSETS.items()}
        if any(offsets.values()):   # an off-trim start (none: the trim's state, as before)
            self.system.x = offset_state(self.system.x, offsets)
            problem = offset_problem(self.system, self.trim.u)
            if problem:
                given = ", ".join(f"{INITIAL_OFFSETS[n][0]} = {v:g}"
                                  for n, v in offsets.items() if v)
                raise ComponentError(f"the initial offsets {given} leave Table I: {problem}")
        self.actuator = tuple(self.trim.u[1:])
        if self.actuators and max(abs(d) for d in self.actuator) > self.delta_max:
            raise ComponentError(
                f"the trim deflections delta_c = {self.actuator[0]:.6g} rad, delta_e = "
                f"{self.actuator[1]:.6g} rad are outside delta_max = {self.delta_max} rad: "
                "the actuators cannot start there")
        self._plain = not (self.actuators or self.fuel_limiter)
        self.t_x = self.start_time
        self._outputs = self.MEASURED_PORTS

    def compute_outputs(self):
        if self._plain:   # the seed's plant
            self.Phi_applied, self.delta_c_applied, self.delta_e_applied = \
                self.Phi, self.delta_c, self.delta_e
            self.__dict__.update(zip(self._outputs, self.system.measured(
                (self.Phi, self.delta_c, self.delta_e))))
            return
        self.Phi_applied = self._applied_phi()
        self._measure_applied()

    def _applied_phi(self) -> float:
        """The Phi the engine applies from the current state on."""
        if not self.fuel_limiter:
            return self.Phi
        return fuel_limit(self.Phi, self.system.choking_limit(), self.fuel_limiter_margin)

    def _measure_applied(self):
        """The outputs from the state, with Phi_applied held and the deflections
        the vehicle has (the actuators' positions, or the inputs)."""
        if self.actuators:
            self.delta_c_applied, self.delta_e_applied = self.actuator
        else:
            self.delta_c_applied, self.delta_e_applied = self.delta_c, self.delta_e
        self.__dict__.update(zip(self._outputs, self.system.measured(
            (self.Phi_applied, self.delta_c_applied, self.delta_e_applied))))

    def step(self, t, dt):
        try:
            if self._plain:   # the seed's plant
                self.system.step((self.Phi, self.delta_c, self.delta_e), dt)
                self.t_x = t + dt
                self.compute_outputs()
            else:
                self._step_options(dt)
                self.t_x = t + dt
        except (ArithmeticError, ValueError) as e:  # overflow, a domain error of a function
            raise ComponentError(f"the state left the model's domain during the step from t = "
                                 f"{t:.17g} ({type(e).__name__}: {e}); V = {self.V:.6g} ft/s, "
                                 f"h = {self.h:.6g} ft at its start") from e
        if not in_domain(self.system.x, self.qbar, self.Phi_ch):  # one test per step
            problem = domain_problem(self.system.x, self.qbar, self.Phi_ch)
            if problem:
                raise ComponentError(f"{problem} at t = {t + dt:.17g}: the state left the "
                                     "model's domain")

    def _step_options(self, dt):
        """step() with the actuators and/or the fuel limiter on: Phi_applied from
        the state at the step's start, held over it; the surfaces through their
        actuators or as commanded."""
        phi = self.Phi_applied = self._applied_phi()
        if self.actuators:
            limit = self.delta_max
            targets = (position_limit(self.delta_c, limit), position_limit(self.delta_e, limit))
            self.actuator = self.system.actuated_step(
                phi, targets, self.actuator, dt, self.actuator_bandwidth, self.delta_rate_max)
        else:
            self.system.step((phi, self.delta_c, self.delta_e), dt)
        self._measure_applied()
