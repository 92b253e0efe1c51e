"""The controller: the robust adaptive inner loop of the seed, eqs. (3)-(4), specified once.

Over hypersonic.laws.controller.InnerLoop. Sampled data (docs/guidance.md, section
4b): a step advances the estimates over [t, t + dt] with the rates of law (3)
evaluated at the inputs held (forward Euler, clipped into Theta_i), then
evaluates the law for t + dt with the new estimates, at the inputs as held
when they are of t + dt (inputs t_x, t_ref: their sample times) and at the
inputs predicted to t + dt otherwise (Jacobi: hypersonic.laws.sampling). Outputs
read after inputs are set without a step are recomputed from them (direct
feedthrough); that evaluation is then the one the next step adapts from.
Until a valid input has reached a step, a zero V or V_ref (hosts that start
every input at 0) is replaced by the inputs' start values, with a warning;
after that it is an error.

Port names: the measured inputs are the plant's outputs (V, h, gamma, theta, Q),
the references are the guidance's outputs (reference.SIGNALS), the tuning
inputs v1_<name>, v2_<name> and the estimates theta<i>_<name> use the names of
hypersonic.laws.design_model.THETA1..3. Phi, delta_c, delta_e and the tracking
errors depend directly on the inputs; the estimates are states.
"""
from functools import cache
from itertools import chain
from operator import itemgetter

from hypersonic.laws import controller as law
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.laws.design_model import RIGID_STATE, THETA1, THETA2, THETA3
from hypersonic.params import PHI_0, V1_BOUNDARY_FRACTION, V1_SCALE_HALVINGS
from hypersonic.vehicle.plant import VehicleSystem
from hypersonic.laws.reference import SIGNALS
from hypersonic.laws.sampling import (AGE_TOL, UNKNOWN_TIME, StaleInput, input_age,
                                 predict_measured, predict_reference)
from hypersonic.scenario import SEED

from .base import Component, ComponentError
from .experiment import SEED_CLIMB
from .ports import Port
from .units import DESCRIPTIONS, UNITS, theta_unit, v_unit

THETAS = (THETA1, THETA2, THETA3)
# The controller's parameters the guidance needs too (it evaluates law (3)'s Phi,
# its delta with the deflection guidance, and the box Theta1 itself). Declared once, here: the guidance's spec declares
# these same Port objects (shared_ports), and a system gives each one value, the
# controller's, which shared_values() copies to every component of SHARED_WITH.
SHARED = ("k_V", "Gamma1", "Gamma2", "Theta1_width", "Theta_eps", "deflection_drag",
          # law (3)'s delta, which the deflection guidance recomputes (docs/surfaces.md)
          "k_h", "k_gamma", "k_theta", "k_Q")
SHARED_WITH = ("guidance",)
SCALAR_OUTPUTS = law.Evaluation._fields[:13]  # Phi .. Q_cmd, in Evaluation's order
MEASURED = RIGID_STATE
# Direct feedthrough, by output (see hypersonic.laws.controller.commands).
_H_LOOP = ("h", "h_ref", "h_ref_dot", "V_ref")
_THETA_LOOP = ("theta", "alpha_ref", "h_ref_dot", "V_ref")
_Q_LOOP = ("Q", "alpha_ref_dot", "h_ref_ddot", "V_ref_dot") + _THETA_LOOP
_V_LOOP = ("V", "h", "gamma", "theta", "V_ref", "V_ref_dot")
# (with applied_inputs, the delta law's thrust terms read Phi_applied)
_DELTA = MEASURED + SIGNALS + ("Phi_applied",)
DEPENDS = {
    "Phi": _V_LOOP, "Phi_cmd": _V_LOOP,
    "delta_c": _DELTA, "delta_e": _DELTA, "delta_c_cmd": _DELTA, "delta_e_cmd": _DELTA,
    "V_tilde": ("V", "V_ref"), "h_tilde": ("h", "h_ref"),
    "gamma_tilde": ("gamma",) + _H_LOOP, "gamma_cmd": _H_LOOP,
    "theta_tilde": _THETA_LOOP, "Q_tilde": _Q_LOOP, "Q_cmd": _Q_LOOP[1:],
}


def theta_names(i: int) -> tuple[str, ...]:
    return tuple(f"theta{i + 1}_{n}" for n in THETAS[i])


def _input_starts() -> dict[str, float]:
    """Start values: at rest on the initial trim of the seed's climb (SEED)."""
    V, alpha = SEED.V0, SEED.alpha
    h = altitude(SEED.qbar, V)
    return {"V": V, "h": h, "theta": alpha, "V_ref": V, "h_ref": h, "alpha_ref": alpha}


def _inputs():
    starts = _input_starts()
    ports = [Port(n, "input", unit=UNITS[n], start=starts.get(n, 0.0),
                  description=f"{DESCRIPTIONS[n]} ({source})")
             for names, source in ((MEASURED, "measured: plant output"),
                                   (SIGNALS, "guidance output"))
             for n in names]
    trim = law_trim()
    ports += [Port(f"{n}_applied", "input", unit=UNITS[n], start=v,
                   description=f"{n} the plant applied (its output; used only with "
                               f"applied_inputs)")
              for n, v in zip(("Phi", "delta_c", "delta_e"), trim)]
    ports += [Port(n, "input", unit="s", start=UNKNOWN_TIME,
                   description=f"time at which the {what} inputs were sampled (the {src}'s "
                               f"{n}); before the start time (unconnected): taken as the "
                               f"step's start, as FMI's doStep defines")
              for n, what, src in (("t_x", "measured", "plant"), ("t_ref", "reference", "guidance"))]
    for i in (0, 1):
        ports += [Port(f"v{i + 1}_{n}", "input", unit=v_unit(i, n), start=0.0,
                       description=f"guidance tuning input v{i + 1} (eq. 11)")
                  for n in THETAS[i]]
    ports.append(Port("Phi_ch", "input", unit=UNITS["Phi_ch"], start=law_phi_ch(),
                      description=f"{DESCRIPTIONS['Phi_ch']} (measured: plant output; the "
                                  f"upper bound of v1's step rule, v1_fraction)"))
    return ports


@cache
def initial_trim():
    """(VehicleSystem, trim) at the initial trim of the seed's climb, computed once
    (the start values of law_trim and law_phi_ch)."""
    return VehicleSystem.trimmed(SEED.V0, SEED.qbar, SEED.alpha)


def law_phi_ch() -> float:
    """Phi_ch at the initial trim of the seed's climb (the start value of the input)."""
    system, trim = initial_trim()
    return float(system.measure(trim.u)["Phi_ch"])


def law_trim():
    """(Phi, delta_c, delta_e) of the initial trim of the seed's climb (start values)."""
    return tuple(initial_trim()[1].u)


def _outputs():
    units = {"Phi": "1", "Phi_cmd": "1", "delta_c": "rad", "delta_e": "rad",
             "delta_c_cmd": "rad", "delta_e_cmd": "rad", "V_tilde": "ft/s", "h_tilde": "ft",
             "gamma_tilde": "rad", "theta_tilde": "rad", "Q_tilde": "rad/s",
             "gamma_cmd": "rad", "Q_cmd": "rad/s"}
    text = {"Phi": "fuel-to-air ratio applied (law 3, saturated if saturate)",
            "Phi_cmd": "law (3) before saturation",
            "delta_c": "canard deflection applied (law 3, saturated if saturate)",
            "delta_e": "elevator deflection applied (law 3, saturated if saturate)",
            "delta_c_cmd": "canard deflection of law (3) before saturation",
            "delta_e_cmd": "elevator deflection of law (3) before saturation",
            "V_tilde": "velocity tracking error V - V_ref",
            "h_tilde": "altitude tracking error h - h_ref",
            "gamma_tilde": "flight-path tracking error gamma - gamma_cmd",
            "theta_tilde": "pitch tracking error theta - theta_ref "
                           "(theta_ref = alpha_ref + h_ref_dot / V_ref)",
            "Q_tilde": "pitch-rate tracking error Q - Q_cmd",
            "gamma_cmd": "commanded flight-path angle: h_ref_dot / V_ref - k_h h_tilde / V_ref",
            "Q_cmd": "commanded pitch rate: -k_theta theta_tilde + theta_ref_dot"}
    ports = [Port(n, "output", unit=u, depends_on=DEPENDS[n], description=text[n])
             for n, u in units.items()]
    for i in range(3):
        ports += [Port(f, "output", unit=theta_unit(i, n), depends_on=(),
                       description=f"estimate of theta{i + 1} component {n}")
                  for f, n in zip(theta_names(i), THETAS[i])]
    ports.append(Port("saturated", "output", type="Boolean", depends_on=_DELTA,
                      description="a static saturation is active at this instant"))
    ports.append(Port("v1_scale", "output", unit="1", depends_on=(),
                      description="fraction of the guidance's v1 the last step applied "
                                  "(v1's step rule at the controller, v1_fraction; 1: all)"))
    return ports


def _parameters():
    g, s = law.DEFAULT_GAINS, law.DEFAULT_GAMMA_SCALES
    ports = [Port(k, "parameter", unit="1/s", start=getattr(g, k), min=0.0,
                  description="gain of law (3)") for k in law.Gains._fields]
    ports += [Port(f"Gamma{i + 1}", "parameter", unit=u, start=s[i], min=0.0,
                   description=f"Gamma{i + 1} = Gamma{i + 1} * diag(nominal^2)")
              for i, u in enumerate(("s2/ft2", "1/rad2", "s2/rad2"))]
    ports += [Port(f"Theta{i + 1}_width", "parameter", unit="1", start=law.DEFAULT_WIDTH,
                   min=1e-3, max=0.9, description=f"Theta{i + 1}: box nominal (1 +- width)")
              for i in range(3)]
    ports.append(Port("Theta_eps", "parameter", unit="1", start=law.DEFAULT_EPS, min=1e-3,
                      max=1.0, description="projection boundary layer (relative)"))
    ports.append(Port("deflection_drag", "parameter", type="Boolean", start=False,
                      description="the design model's V_dot with Parker's deflection drag "
                                  "-qbar S/m C_D^delta(delta), nominal coefficients (off: the "
                                  "seed's D = qbar S C_D(alpha))"))
    ports.append(Port("saturate", "parameter", type="Boolean", start=SEED.saturate,
                      description="static saturation at the Table I limits of Phi, delta "
                                  "(on: the seed's climbs)"))
    ports.append(Port("applied_inputs", "parameter", type="Boolean", start=False,
                      description="the delta law's thrust terms and the update laws' "
                                  "regressors at the plant's applied inputs (Phi_applied, "
                                  "delta_c_applied, delta_e_applied, as held) instead of "
                                  "the law's own: pseudo-control hedging's adaptive element "
                                  "(docs/hedging.md); off: the seed's law"))
    ports.append(Port("v1_fraction", "parameter", unit="1", start=V1_BOUNDARY_FRACTION,
                      min=0.0, max=0.99,
                      description="v1's step rule at the controller: the largest share of "
                                  "the guidance's v1 whose step keeps law (3)'s next Phi "
                                  "at least (1 - v1_fraction) of the present distance from "
                                  "Phi_0 and Phi_ch (0: v1 as received; docs/guidance.md, "
                                  "section 6b)"))
    for i in range(3):
        ports += [Port(f"{f}_init", "parameter", unit=theta_unit(i, n), start=v,
                       description="initial estimate (default: nominal)")
                  for f, n, v in zip(theta_names(i), THETAS[i], law.NOMINAL[i])]
    return ports


def shared_ports() -> tuple[Port, ...]:
    """The controller's own Port objects of the SHARED parameters, in that order."""
    by_name = {p.name: p for p in Controller.PORTS}
    return tuple(by_name[n] for n in SHARED)


def shared_values(values: dict[str, object]) -> dict[str, object]:
    """values ("instance.parameter": value) with each SHARED parameter set on the
    controller given to every component of SHARED_WITH too: one value, the
    controller's. A copy set on its own is refused (ComponentError) unless it is
    the controller's value, as in values this function returned."""
    out = dict(values)
    for name in SHARED:
        own = f"controller.{name}"
        for other in SHARED_WITH:
            key = f"{other}.{name}"
            if key in values and (own not in values or float(values[key]) != float(values[own])):
                raise ComponentError(f"{key} is the controller's parameter: set {own} (the "
                                     f"{other} takes the controller's value)")
            if own in values:
                out[key] = values[own]
    return out


class Controller(Component):
    """The inner loop: law (3) and the update (4) of the estimates."""

    default_experiment = SEED_CLIMB  # the FMU's <DefaultExperiment>
    description = ("Robust adaptive inner-loop controller (Serrani et al., eqs. 3-4), with "
                   "the static saturations of Table I. Alone, with its inputs at their start "
                   "values (the plant and the references at the initial trim), it commands "
                   "the trim inputs and holds them.")
    PORTS = tuple(_inputs() + _outputs() + _parameters())
    state_names = ("estimates", "evaluation", "held", "last_read", "_inputs_arrived")
    state_records = (law.Evaluation,)   # declared: see Guidance.state_records
    # the commands the plant holds over a step (Component.held_by_consumers)
    held_by_consumers = ("Phi", "delta_c", "delta_e")

    def setup(self):
        d = self.__dict__
        gains = law.Gains(*(d[k] for k in law.Gains._fields))
        self.loop = law.make_inner_loop(gains, (self.Gamma1, self.Gamma2, self.Gamma3),
                                        (self.Theta1_width, self.Theta2_width, self.Theta3_width),
                                        self.Theta_eps, self.saturate,
                                        bool(self.deflection_drag))
        initial = tuple(tuple(d[f + "_init"] for f in theta_names(i)) for i in range(3))
        self.estimates = tuple(law.clip_to(t, b) for t, b in zip(initial, self.loop.boxes))
        # C-level readers of the input groups (hot path: every communication step)
        self._read_x = itemgetter(*MEASURED)
        self._read_ref = itemgetter(*SIGNALS)
        self._read_applied = itemgetter("Phi_applied", "delta_c_applied", "delta_e_applied")
        self._read_v1 = itemgetter(*(f"v1_{n}" for n in THETA1))
        self._read_v2 = itemgetter(*(f"v2_{n}" for n in THETA2))
        self._theta_names = tuple(n for i in range(3) for n in theta_names(i))
        self._inputs_arrived = False   # a valid input reached a doStep (see _evaluate)
        self._in_step = False
        starts = self.input_starts()
        self._start_x, self._start_ref = self._read_x(starts), self._read_ref(starts)
        self._write_estimates()
        self.__dict__["v1_scale"] = 1.0   # no step yet: nothing of v1 held back

    def _write_estimates(self):
        self.__dict__.update(zip(self._theta_names, chain.from_iterable(self.estimates)))

    # Direct feedthrough: the FMU adapter (fmus.framework.slave) recomputes the
    # outputs from newly set inputs before they are read and before a doStep, so
    # step() starts from an evaluation consistent with the inputs of this step.

    def _inputs(self):
        """(x, ref) as held, or the start values while no valid input has arrived."""
        d = self.__dict__
        x = self._read_x(d)
        ref = self._read_ref(d)
        if x[0] > 0.0 and ref[0] > 0.0:
            if self._in_step:
                self._inputs_arrived = True
            return x, ref
        return self._placeholder_inputs(x[0], ref[0])

    def _applied(self):
        """The plant's applied inputs as held (applied_inputs), or None (the seed's law)."""
        return self._read_applied(self.__dict__) if self.applied_inputs else None

    def _evaluate(self, regressors: bool):
        x, ref = self._inputs()
        return self.loop.evaluate(x, ref, self.estimates, regressors, self._applied())

    def _evaluate_at_end(self, t: float, dt: float, estimates):
        """Law (3) for t + dt with the new estimates. Inputs sampled before t + dt
        (Jacobi, or t_x/t_ref unconnected) are first predicted to t + dt
        (hypersonic.laws.sampling), with the estimates of the step and the commands
        the plant held over it, as the guidance predicts them."""
        x, ref = self._inputs()
        d, end, tol = self.__dict__, t + dt, AGE_TOL * dt
        if -tol <= end - d["t_x"] <= tol and -tol <= end - d["t_ref"] <= tol:  # fast path
            return self.loop.evaluate(x, ref, self.estimates, False, self._applied())
        age_x, age_r = self._age(t, dt, "t_x"), self._age(t, dt, "t_ref")
        if age_x > 0.0:
            x = predict_measured(x, estimates[0], estimates[1], self.held, age_x)
        if age_r > 0.0:
            ref = predict_reference(ref, age_r)
        return self.loop.evaluate(x, ref, self.estimates, False, self._applied())

    def _age(self, t: float, dt: float, name: str) -> float:
        try:
            return input_age(t, dt, self.__dict__[name], self.start_time)
        except StaleInput as e:
            raise ComponentError(f"input {name}: {e}") from None

    def _placeholder_inputs(self, V: float, V_ref: float):
        """Law (3) divides by V (Psi2) and needs V_ref > 0. Hosts that start every
        connected input at 0 (fmpy.ssp, container FMUs) reach initialisation or
        the first doStep with V = V_ref = 0 before any real value has arrived.
        Until a valid input has reached a doStep, the law is evaluated at the
        inputs' start values (the initial trim: the outputs hold the trim
        commands) and a warning is logged; after that it is an error naming the
        input."""
        name, value = ("V", V) if not V > 0.0 else ("V_ref", V_ref)
        when = "doStep" if self._in_step else "initialisation"
        if self._inputs_arrived:
            raise ComponentError(f"input {name} = {value} must be positive")
        self.warn(f"input {name} = {value} at {when}, before any valid input: law (3) is "
                  f"evaluated at the inputs' start values (the initial trim)")
        return self._start_x, self._start_ref

    def _write_outputs(self, ev):
        d = self.__dict__
        self.evaluation = ev
        d.update(zip(SCALAR_OUTPUTS, ev))
        d["saturated"] = (ev.Phi != ev.Phi_cmd or ev.delta_c != ev.delta_c_cmd
                          or ev.delta_e != ev.delta_e_cmd)

    def compute_outputs(self):
        self._write_outputs(self._evaluate(True))

    # _in_step: inside a step (prepare_step() and step() evaluate for it): a valid
    # input that reaches it counts as arrived (see _placeholder_inputs)
    def prepare_step(self):
        # the evaluation the update adapts from; step() writes the outputs
        self._in_step = True
        try:
            self.evaluation = self._evaluate(True)
        except BaseException:
            self._in_step = False
            raise

    def step(self, t, dt):
        self._in_step = True
        try:
            d = self.__dict__
            ev = self.evaluation
            if ev.reg1 is None:  # no input set since the last step: adapt from its evaluation
                ev = self._evaluate(True)
            held = self.estimates
            v1, v2 = self._read_v1(d), self._read_v2(d)
            self.estimates = self.loop.advance(held, ev, dt, v1, v2)
            # for the outputs only: the next step adapts from an evaluation at its inputs
            end = self._evaluate_at_end(t, dt, held)
            d["v1_scale"] = 1.0
            if self.v1_fraction > 0.0 and not self._keeps_distance(ev.Phi_cmd, end.Phi_cmd):
                end = self._scale_v1(t, dt, held, ev, v1, v2)
            self._write_estimates()
            self._write_outputs(end)
        finally:
            self._in_step = False

    # v1's step rule at the controller (docs/guidance.md, section 6b). The guidance
    # scales v1 for the step it expects the controller to take; under Jacobi the
    # controller applies it one step later, from other estimates and at another
    # state, so only the controller knows the law (3) its step produces. It keeps
    # the guidance's v1 where that step keeps (1 - v1_fraction) of the distance of
    # law (3) at the held inputs (before the step) to each bound, and otherwise the
    # largest share of it that does. dt |Phi_theta1^T v1| -> 0 as dt -> 0 at any
    # interior point: the rule stops acting, and the continuous laws are the seed's.
    def _keeps_distance(self, phi: float, phi_next: float) -> bool:
        lower, upper = PHI_0, self.__dict__["Phi_ch"]
        if not lower < phi < upper:
            return True   # outside already (fixed-kappa runs, start-up): no distance to keep
        lo, hi = law.fraction_bounds(phi, lower, upper, self.v1_fraction)
        return lo <= phi_next <= hi

    def _scale_v1(self, t: float, dt: float, held, ev, v1, v2):
        """The end evaluation with the largest share of v1 that keeps the distance
        (law.largest_share; 0 if even none does); v1_scale records the share."""
        def at(lam):
            self.estimates = self.loop.advance(held, ev, dt, tuple([lam * v for v in v1]), v2)
            return self._evaluate_at_end(t, dt, held)

        share = law.largest_share(lambda lam: self._keeps_distance(ev.Phi_cmd, at(lam).Phi_cmd),
                                  V1_SCALE_HALVINGS)
        self.__dict__["v1_scale"] = share
        return at(share)
