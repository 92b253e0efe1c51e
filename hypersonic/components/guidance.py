"""The guidance: the reference generator, with or without the adaptive guidance,
specified once.

Over hypersonic.laws.reference.Reference (the prefilter (6), the alpha_ref
second-order filter of the step alpha0_star -> alpha_star, h_ref from the
constant-qbar law through a third-order command filter; why:
hypersonic/laws/reference.py) and, in the adaptive mode, hypersonic.laws.guidance.
AdaptiveGuidance (the seed's Section IV, eqs. 6-11).

fixed_kappa = true (the seed's first simulation): kappa = kappa_star held
constant, the tuning inputs v1, v2 are zero, rho = 0; the barrier outputs (b, J,
Phi_guidance, l0, l_kappa) are not evaluated (NaN) and the inputs are not used.

fixed_kappa = false (the adaptive guidance, the default: the FMU's start values
are the seed's guided climb): kappa and rho are states, updated
by (10); v1, v2 by (11) with the weights sigma1, sigma2 (hypersonic/laws/guidance.py,
SIGMA2). The guidance reads the plant's V, h, gamma, theta, Q, the controller's
estimates theta1_<name>, theta2_<name> and its applied delta_c, delta_e; it
recomputes the controller's Phi (law 3) at its own reference (output
Phi_guidance) and the barrier there. The controller's k_V, Gamma1, Gamma2,
Theta1_width and Theta_eps are parameters here too: the controller's own Port
objects (hypersonic.components.controller.SHARED), given the controller's value
by the system (controller.shared_values). Infeasible
set-points (steady-state Phi not inside (Phi_0, Phi_ch) for every theta1_hat in
Theta1, at V0_star or Vinf_star) are refused at initialisation with the numbers.

Outputs at t_k+1 are for t_k+1 (docs/guidance.md, section 4b): the laws are
evaluated at the plant's state of t_k+1, given when the plant stepped first
(input t_x = t_k+1) and predicted by the design model (2) from the state of
t_k and the applied Phi, delta_c, delta_e otherwise (Jacobi, or the guidance
stepped before the plant; hypersonic.laws.sampling). No output depends directly on
the inputs of the same instant. Until a valid input has reached a doStep,
invalid inputs (hosts that start every input at 0) are replaced by the
inputs' start values with a warning; after that they are an error.
"""
import dataclasses
import math
import operator
from itertools import chain
from operator import itemgetter

from hypersonic.laws import controller as law
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.laws.deflection_guidance import (DeflectionGuidance, DeflectionParams,
                                            Evaluation as DeflectionEvaluation, SurfaceGains)
from hypersonic.laws.design_model import RIGID_STATE, THETA1, THETA2, THETA3
from hypersonic.params import ENGINE_NAMES
from hypersonic.laws.guidance import (B0, KAPPA_MAX_FACTOR, SIGMA2, AdaptiveGuidance, GuidanceParams,
                                 InfeasibleSetpoint, check_setpoints)
from hypersonic.laws.guidance import Evaluation as GuidanceEvaluation
from hypersonic.params import DELTA_MAX, DELTA_RATE_MAX, ENVELOPE
from hypersonic.vehicle.plant import VehicleSystem
from hypersonic.laws.reference import SIGNALS, Reference
from hypersonic.laws.sampling import (AGE_TOL, UNKNOWN_TIME, StaleInput, input_age,
                                 predict_measured)
from hypersonic.scenario import SEED

from .base import Component, ComponentError
from .experiment import SEED_CLIMB
from .controller import shared_ports
from .ports import Port
from .units import DESCRIPTIONS, UNITS, theta_unit, v_unit

MEASURED = RIGID_STATE
# Defaults: the seed's Sec. V climb (hypersonic.scenario.SEED). Filter constants
# chosen, see docs/controller.md, section 3: omega_h = 0.5 rad/s keeps the
# direct-lift demand of gamma_ref_dot small (gamma is steered by lift at constant
# alpha, so the canard must move little); alpha filter 1 rad/s, damping 0.9 (no
# alpha step on the seed's climb, so these only shape other scenarios).
V0, V_INF, QBAR, ALPHA = SEED.V0, SEED.V_inf, SEED.qbar, SEED.alpha
OMEGA_H, OMEGA_A, ZETA_A, SUBSTEP = 0.5, 1.0, 0.9, 0.05
GUIDED = GuidanceParams()   # the seed's guidance parameters (Sec. V) and the chosen ones
_TRIM = VehicleSystem.trimmed(V0, QBAR, ALPHA)[1]   # input start values: the initial trim


def _range(name):
    return ENVELOPE[name][0], ENVELOPE[name][1]


def measured_inputs(note: str) -> list[Port]:
    """The plant's V, h, gamma, theta, Q as inputs, starting at the initial trim
    (note: what this component reads them for). The hedging spec has the same."""
    starts = {"V": V0, "h": altitude(QBAR, V0), "gamma": 0.0, "theta": ALPHA, "Q": 0.0}
    return [Port(n, "input", unit=UNITS[n], start=starts[n],
                 description=f"{DESCRIPTIONS[n]} (plant output; {note})")
            for n in MEASURED]


def _inputs():
    ports = measured_inputs("adaptive mode")
    for i, names in enumerate((THETA1, THETA2, THETA3)):
        mode = "deflection guidance" if i == 2 else "adaptive mode"
        ports += [Port(f"theta{i + 1}_{n}", "input", unit=theta_unit(i, n),
                       start=law.NOMINAL[i][j],
                       description=f"controller estimate of theta{i + 1} ({mode})")
                  for j, n in enumerate(names)]
    ports += [Port("delta_c", "input", unit="rad", start=_TRIM.delta_c,
                   description="applied canard deflection (adaptive mode)"),
              Port("delta_e", "input", unit="rad", start=_TRIM.delta_e,
                   description="applied elevator deflection (adaptive mode)"),
              Port("Phi", "input", unit="1", start=_TRIM.Phi,
                   description="applied fuel ratio, held by the plant over the step "
                               "(adaptive mode: predicts a stale state)"),
              Port("t_x", "input", unit="s", start=UNKNOWN_TIME,
                   description="time at which V, h, gamma, theta, Q were sampled (the "
                               "plant's t_x); before the start time (unconnected): "
                               "taken as the step's start, as FMI's doStep defines")]
    return ports


def _outputs():
    ports = [Port(n, "output", unit=UNITS[n], depends_on=(), description=DESCRIPTIONS[n])
             for n in SIGNALS]
    ports.append(Port("h_ref_law", "output", unit="ft", depends_on=(),
                      description="the seed's constant-qbar altitude at V_ref (filter input)"))
    ports.append(Port("t_ref", "output", unit="s", depends_on=(),
                      description="time for which the reference outputs hold (the end of "
                                  "the last step; the start time before the first)"))
    ports.append(Port("kappa", "output", unit="1/s", depends_on=(),
                      description="prefilter gain of eq. (6)"))
    for i, names in enumerate((THETA1, THETA2)):
        ports += [Port(f"v{i + 1}_{n}", "output", depends_on=(), unit=v_unit(i, n),
                       description=f"tuning input v{i + 1} of eq. (11); zero with fixed kappa")
                  for n in names]
    text = {
        "rho": ("1", "Kuhn-Tucker multiplier (eq. 10); 0 with fixed kappa"),
        "kappa_dot": ("1/s2", "rate of kappa over the last step (eq. 10); 0 with fixed kappa"),
        "rho_dot": ("1/s", "rate of rho by (10) at this instant; 0 with fixed kappa"),
        "b": ("1", "barrier b(Phi_guidance, Phi_ch); +inf outside the domain, NaN with fixed kappa"),
        "J": ("1", "cost J(kappa, rho, Phi, Phi_ch) (mixed units); NaN with fixed kappa"),
        "Phi_guidance": ("1", "the controller's law (3) at this reference and the held inputs"),
        "l0": ("1/s", "l_0 of the split (8) of b_dot; NaN with fixed kappa"),
        "l_kappa": ("s", "l_kappa of the split (8) of b_dot; NaN with fixed kappa"),
        "v1_scale": ("1", "share of (11)'s v1 that v1's step rule lets through (1: all; "
                          "1 with fixed kappa)"),
    }
    ports += [Port(n, "output", unit=u, depends_on=(), description=d) for n, (u, d) in text.items()]
    ports.append(Port("barrier_inside", "output", type="Boolean", depends_on=(),
                      description="Phi_0 < Phi_guidance < Phi_ch (false with fixed kappa)"))
    off = "; without deflection_guidance"
    deflection = {
        "kappa_h": ("rad/s", "h_ref filter bandwidth (the fixed omega_h" + off + ")"),
        "rho_h": ("1", "multiplier of the deflection barrier (0" + off + ")"),
        "kappa_h_dot": ("rad/s2", "rate of kappa_h over the last step (0" + off + ")"),
        "rho_h_dot": ("1/s", "rate of rho_h the last step used (0" + off + ")"),
        "b_h": ("1", "deflection barrier b_h (NaN" + off + ", +inf outside)"),
        "l0_h": ("1/s", "l_0h of the split of b_h_dot (NaN" + off + " or at the start)"),
        "l_kappa_h": ("s/rad", "l_kh = d b_h / d kappa_h (NaN" + off + ")"),
        "delta_c_guidance": ("rad", "law (3)'s delta_c at this reference (NaN" + off + ")"),
        "delta_e_guidance": ("rad", "law (3)'s delta_e at this reference (NaN" + off + ")"),
        "delta_c_rate_guidance": ("rad/s", "backward difference of delta_c_guidance over "
                                           "the step (NaN" + off + " or at the start)"),
        "delta_e_rate_guidance": ("rad/s", "backward difference of delta_e_guidance over "
                                           "the step (NaN" + off + " or at the start)"),
    }
    ports += [Port(n, "output", unit=u, depends_on=(), description=d)
              for n, (u, d) in deflection.items()]
    ports.append(Port("deflection_inside", "output", type="Boolean", depends_on=(),
                      description="the recomputed deflections and rates inside their limits "
                                  "(false" + off + ")"))
    return ports


DEFLECTION_OUTPUTS = ("kappa_h", "rho_h", "kappa_h_dot", "rho_h_dot", "b_h", "l0_h",
                      "l_kappa_h")


def _parameters():
    v_lo, v_hi = _range("V")
    a_lo, a_hi = _range("alpha")
    return [
        Port("V0_star", "parameter", unit="ft/s", start=V0, min=v_lo, max=v_hi,
             description="initial velocity set-point (V_ref at the start)"),
        Port("Vinf_star", "parameter", unit="ft/s", start=V_INF, min=v_lo, max=v_hi,
             description="final velocity set-point (V_ref's limit)"),
        Port("qbar_star", "parameter", unit="lbf/ft2", start=QBAR, min=_range("qbar")[0],
             max=_range("qbar")[1],
             description="dynamic pressure held by the altitude reference (constant-qbar climb)"),
        Port("alpha0_star", "parameter", unit="rad", start=ALPHA, min=a_lo, max=a_hi,
             description="initial angle-of-attack set-point (alpha_ref at the start)"),
        Port("alpha_star", "parameter", unit="rad", start=ALPHA, min=a_lo, max=a_hi,
             description="final angle-of-attack set-point (alpha_ref's limit)"),
        Port("kappa_star", "parameter", unit="1/s", start=GUIDED.kappa_star, min=0.0,
             description="prefilter gain (held fixed when fixed_kappa; the desired gain otherwise)"),
        Port("fixed_kappa", "parameter", type="Boolean", start=False,
             description="true: kappa = kappa_star, no adaptive guidance (the seed's first, "
                         "unguided simulation); false: the adaptive guidance (its second)"),
        Port("omega_alpha", "parameter", unit="rad/s", start=OMEGA_A, min=1e-3,
             description="alpha_ref filter natural frequency"),
        Port("zeta_alpha", "parameter", unit="1", start=ZETA_A, min=1e-3,
             description="alpha_ref filter damping"),
        Port("omega_h", "parameter", unit="rad/s", start=OMEGA_H, min=1e-3,
             description="h_ref command filter: triple pole at -omega_h"),
        Port("substep", "parameter", unit="s", start=SUBSTEP, min=1e-5, max=1.0,
             description="largest RK4 substep of the reference filters"),
        # adaptive guidance (seed Sec. V values; b0, sigma, kappa_max chosen)
        Port("eps1", "parameter", unit="1", start=GUIDED.eps1, min=1e-9, description="epsilon_1 of (10)"),
        Port("eps2", "parameter", unit="1", start=GUIDED.eps2, min=1e-9, description="epsilon_2 of (10)"),
        Port("kappa0", "parameter", unit="1/s", start=GUIDED.kappa0, min=0.0,
             description="kappa(0) (adaptive mode)"),
        Port("settle_kappa0", "parameter", type="Boolean", start=GUIDED.settle_kappa0,
             description="start kappa on its slow manifold instead of at kappa0 "
                         "(AdaptiveGuidance.start)"),
        Port("rho0", "parameter", unit="1", start=GUIDED.rho0, min=1e-9, description="rho(0) > 0"),
        Port("b0", "parameter", unit="1", start=B0, min=1e-9, description="b_0 of the barrier"),
        Port("sigma1", "parameter", unit="1", start=GUIDED.sigma1, min=1e-9,
             description="weight of the velocity loop in W: v1 = Gamma1 l1 rho / sigma1 (1: eq. 11)"),
        Port("sigma2", "parameter", unit="1", start=SIGMA2, min=1e-9,
             description="weight of the flight-path loop in W: v2 = Gamma2 l2 rho / sigma2 (1: eq. 11)"),
        Port("v1_fraction", "parameter", unit="1", start=GUIDED.v1_fraction, min=0.0, max=1.0,
             description="v1 scaled so that a step moves law (3) at most this fraction of "
                         "the way to either bound (0: v1 as eq. 11)"),
        Port("kappa_max", "parameter", unit="1/s", start=0.0, min=0.0,
             description=f"safeguard |kappa| <= kappa_max (>= kappa_star); 0: "
                         f"{KAPPA_MAX_FACTOR:g} kappa_star"),
        Port("engine", "parameter", type="Integer", start=0, min=0, max=len(ENGINE_NAMES) - 1,
             description="engine variant of the choking limit Phi_ch (the plant's): "
                         + ", ".join(f"{i} {n}" for i, n in enumerate(ENGINE_NAMES))),
        Port("qbar0_star", "parameter", unit="lbf/ft2", start=0.0, min=0.0,
             max=_range("qbar")[1],
             description="dynamic pressure of the initial altitude: h_ref(0) = h(qbar0_star, "
                         "V0_star), the plant's initial altitude (0: qbar_star)"),
        # the deflection guidance (docs/surfaces.md; constants: the seed's eps1, eps2, rho0)
        Port("deflection_guidance", "parameter", type="Boolean", start=False,
             description="adapt the h_ref filter's bandwidth kappa_h to keep law (3)'s "
                         "deflections and their rates inside the limits (needs fixed_kappa "
                         "false)"),
        Port("eps1_h", "parameter", unit="1", start=GUIDED.eps1, min=1e-9,
             description="epsilon_1 of the kappa_h law"),
        Port("eps2_h", "parameter", unit="1", start=GUIDED.eps2, min=1e-9,
             description="epsilon_2 of the rho_h law"),
        Port("rho0_h", "parameter", unit="1", start=GUIDED.rho0, min=1e-9,
             description="rho_h(0) > 0"),
        Port("delta_max", "parameter", unit="rad", start=DELTA_MAX, min=1e-6,
             description="deflection limit of the barrier, both surfaces (Table I)"),
        Port("delta_rate_max", "parameter", unit="rad/s", start=DELTA_RATE_MAX, min=1e-6,
             description="deflection-rate limit of the barrier, both surfaces (chosen)"),
        # the controller's own ports: its k_V, Gamma1, Gamma2, Theta1_width, Theta_eps,
        # deflection_drag, k_h, k_gamma, k_theta, k_Q
        *shared_ports(),
    ]


def engine_name(index: int) -> str:
    """The engine variant an Integer parameter `engine` names (ValueError outside)."""
    if not 0 <= int(index) < len(ENGINE_NAMES):
        raise ValueError(f"engine = {index} must be one of "
                         + ", ".join(f"{i} ({n})" for i, n in enumerate(ENGINE_NAMES)))
    return ENGINE_NAMES[int(index)]


class Guidance(Component):
    """The reference (6) and, unless fixed_kappa, the adaptive guidance (10)-(11)."""

    default_experiment = SEED_CLIMB  # the FMU's <DefaultExperiment>
    description = ("Reference generator and adaptive guidance (Serrani et al., eqs. 6-11; "
                   "fixed_kappa = true: the fixed-kappa reference of the first simulation). "
                   "Alone, with the plant's measurements held at the initial trim, V_ref "
                   "climbs from V0_star to Vinf_star over its default experiment and kappa "
                   "rises to kappa_star; the barrier, evaluated at those held inputs, leaves "
                   "its domain.")
    PORTS = tuple(_inputs() + _outputs() + _parameters())
    # kappa_h, rho_h are outputs (ports are in the state already)
    state_names = ("state", "evaluation", "_inputs_arrived", "_warned_t_x",
                   "deflection_evaluation")
    # every record type the state holds, declared: one found only in the live state
    # is refused once a restored state held something else there (a fuzzed state)
    state_records = (GuidanceEvaluation, DeflectionEvaluation)
    # the last evaluations of (10) and of the kappa_h law: b is +inf outside the
    # barrier's domain, and the values not evaluated are NaN, as on the outputs
    nonfinite_state = ("evaluation", "deflection_evaluation")

    def setup(self):
        self.t_ref = self.start_time
        self.ref = Reference(self.Vinf_star, self.qbar_star, self.alpha_star,
                             self.omega_h, self.omega_alpha, self.zeta_alpha)
        self._h0 = (None if not self.qbar0_star
                    else altitude(self.qbar0_star, self.V0_star))   # h_ref(0)
        self.state = self.ref.initial_state(self.V0_star, self.alpha0_star, self._h0)
        self.evaluation = None
        self.deflection = self.deflection_evaluation = None
        self.kappa_h, self.rho_h = self.omega_h, 0.0
        nan = math.nan
        for name in DEFLECTION_OUTPUTS[2:] + ("delta_c_guidance", "delta_e_guidance",
                                              "delta_c_rate_guidance", "delta_e_rate_guidance"):
            setattr(self, name, 0.0 if name.endswith("_dot") else nan)
        self.deflection_inside = False
        # C-level readers of the input groups (hot path: every communication step)
        self._read_x = itemgetter(*MEASURED)
        self._read_th1 = itemgetter(*(f"theta1_{n}" for n in THETA1))
        self._read_th2 = itemgetter(*(f"theta2_{n}" for n in THETA2))
        self._read_delta = itemgetter("delta_c", "delta_e")
        self._read_th3 = itemgetter(*(f"theta3_{n}" for n in THETA3))
        self._read_u = itemgetter("Phi", "delta_c", "delta_e")
        self._inputs_arrived = False   # a valid input reached a doStep (see _inputs)
        self._warned_t_x = False
        self._v_outputs = tuple(f"v1_{n}" for n in THETA1) + tuple(f"v2_{n}" for n in THETA2)
        if self.fixed_kappa:
            if self.deflection_guidance:
                raise ComponentError("deflection_guidance needs the adaptive guidance "
                                     "(fixed_kappa = false)")
            self.guide = None
            self.kappa = self.kappa_star
            self.rho = self.kappa_dot = self.rho_dot = 0.0
            for name in ("b", "J", "Phi_guidance", "l0", "l_kappa"):
                setattr(self, name, math.nan)
            self.barrier_inside = False
            # v1, v2 are identically zero in this mode: their start values (0) stay.
            return
        try:
            p = GuidanceParams(eps1=self.eps1, eps2=self.eps2, kappa0=self.kappa0, rho0=self.rho0,
                               kappa_star=self.kappa_star, V0_star=self.V0_star,
                               Vinf_star=self.Vinf_star, qbar_star=self.qbar_star,
                               alpha_star=self.alpha_star, b0=self.b0, sigma1=self.sigma1,
                               sigma2=self.sigma2, kappa_max=self.kappa_max or None,
                               settle_kappa0=self.settle_kappa0,
                               engine=engine_name(self.engine),
                               v1_fraction=self.v1_fraction)
            box1 = law.box_around(law.NOMINAL[0], self.Theta1_width, self.Theta_eps)
            self._theta1_bounds = law.box_bounds(box1)
            check_setpoints(p, law.NOMINAL[0], self._theta1_bounds)
        except (ValueError, InfeasibleSetpoint) as e:
            raise ComponentError(str(e)) from e
        self.guide = AdaptiveGuidance(p, self.ref, self.k_V,
                                      law.normalized_gamma(self.Gamma1, law.NOMINAL[0]),
                                      law.normalized_gamma(self.Gamma2, law.NOMINAL[1]),
                                      box1, self.substep,
                                      law.NOMINAL_DEFLECTION_DRAG if self.deflection_drag
                                      else None)
        self.state, self.kappa, self.rho = self.guide.initial_state(self.alpha0_star)
        if self._h0 is not None:
            self.state = self.ref.initial_state(self.V0_star, self.alpha0_star, self._h0)
        self._start_values = self.input_starts()
        if self.deflection_guidance:
            try:
                dp = DeflectionParams(kappa_h_star=self.omega_h, eps1=self.eps1_h,
                                      eps2=self.eps2_h, rho0=self.rho0_h,
                                      b0=self.b0, delta_max=self.delta_max,
                                      rate_max=self.delta_rate_max)
            except ValueError as e:
                raise ComponentError(str(e)) from e
            self.deflection = DeflectionGuidance(
                dp, self.ref, SurfaceGains(self.k_h, self.k_gamma, self.k_theta, self.k_Q))

    def _held_inputs(self):
        d = self.__dict__
        return self._read_x(d), self._read_th1(d), self._read_th2(d), self._read_delta(d)

    def _invalid_input(self, x, th1) -> str | None:
        """What is outside the laws' domain among the inputs, or None: V must be
        positive and theta1_hat inside the controller's Theta1 (law 3 divides by
        theta1_hat^T B1, which Theta1 keeps positive)."""
        if not x[0] > 0.0:
            return f"input V = {x[0]} must be positive"
        lo, hi = self._theta1_bounds
        if all(map(operator.le, lo, th1)) and all(map(operator.le, th1, hi)):
            return None
        i = next(i for i, v in enumerate(th1) if not lo[i] <= v <= hi[i])
        return (f"input theta1_{THETA1[i]} = {th1[i]} is outside the controller's Theta1 "
                f"[{lo[i]:.6g}, {hi[i]:.6g}]")

    def _inputs(self, t: float, when: str):
        """The held inputs (x, theta1_hat, theta2_hat, delta), checked.

        Hosts that start every connected input at 0 (fmpy.ssp, container FMUs)
        reach the first doStep, or initialisation, with zeros where no real value
        has arrived yet. Until a valid input has reached a doStep, invalid inputs
        are replaced by the inputs' start values (the initial trim and the
        nominal estimates) and a warning is logged; after that an invalid input
        is an error that names it."""
        x, th1, th2, delta = self._held_inputs()
        # once inputs have arrived, V alone is checked here (theta1_hat^T B1 > 0, what
        # Theta1 guarantees, is checked where law 3 divides by it: guidance.held_point)
        problem = (self._invalid_input(x, th1) if not self._inputs_arrived
                   else None if x[0] > 0.0 else f"input V = {x[0]} must be positive")
        if problem is None:
            if when == "doStep":
                self._inputs_arrived = True
            return x, th1, th2, delta
        if self._inputs_arrived:
            raise ComponentError(f"{problem} (t = {t:.6g} s)")
        self.warn(f"{problem} at {when} (t = {t:.6g} s), before any valid input: "
                  f"the inputs' start values are used instead")
        self.__dict__.update((k, v) for k, v in self._start_values.items() if k != "t_x")
        return self._held_inputs()

    def _input_age(self, t: float, dt: float) -> float:
        """How long before the end of this step the measured inputs were sampled
        (hypersonic.laws.sampling.input_age: 0 when the plant stepped first, dt under
        Jacobi or with t_x unconnected; then warned once)."""
        age = t + dt - self.t_x
        if -AGE_TOL * dt <= age <= AGE_TOL * dt:   # the plant stepped first (fast path)
            return 0.0
        try:
            age = input_age(t, dt, self.t_x, self.start_time)
        except StaleInput as e:
            raise ComponentError(f"input t_x: {e}") from None
        if self.t_x < self.start_time and not self._warned_t_x:
            self._warned_t_x = True
            self.warn(f"input t_x = {self.t_x} is before the start time (not connected?): "
                      f"the measured inputs are taken as sampled at each step's start")
        return age

    def compute_outputs(self):
        d = self.__dict__
        if self.guide is None:
            kappa_dot = 0.0
        else:
            if self.evaluation is None:   # initialisation: the laws at the initial state
                x, th1, th2, delta = self._inputs(self.start_time, "initialisation")
                self.kappa, self.evaluation = self.guide.start(self.state, self.kappa, self.rho,
                                                               x, th1, th2, delta)
                if self.deflection is not None:
                    self.kappa_h, self.rho_h, self.deflection_evaluation = \
                        self.deflection.start(self.state, self.kappa, self.evaluation.kappa_dot,
                                              x, th2, self._read_th3(d), self.evaluation.phi)
            ev = self.evaluation
            kappa_dot = ev.kappa_dot
            d["kappa_dot"], d["rho_dot"], d["b"], d["J"] = kappa_dot, ev.rho_dot, ev.b, ev.J
            d["Phi_guidance"], d["l0"], d["l_kappa"] = ev.phi, ev.l0, ev.l_kappa
            d["barrier_inside"], d["v1_scale"] = ev.inside, ev.v1_scale
            d.update(zip(self._v_outputs, chain(ev.v1, ev.v2)))
        dev = self.deflection_evaluation
        if dev is None:
            kh = None
        else:
            kh = dev.kappa_h
            d.update(zip(DEFLECTION_OUTPUTS, dev[:7]))
            d["delta_c_guidance"], d["delta_e_guidance"] = dev.delta
            d["delta_c_rate_guidance"], d["delta_e_rate_guidance"] = dev.rate
            d["deflection_inside"] = dev.inside
        d.update(zip(SIGNALS, self.ref.signals(self.state, self.kappa, kappa_dot, kh)))
        self.h_ref_law = self.ref.h_command(self.state[0])

    def step(self, t, dt):
        self.t_ref = t + dt
        if self.guide is None:
            self.state = self.ref.advance(self.state, self.kappa, dt, self.substep)
        else:
            x, th1, th2, delta = self._inputs(t, "doStep")
            age = self._input_age(t, dt)
            if age > 0.0:
                # x sampled before the step's end (Jacobi, guidance before plant):
                # predicted to it with the plant's held inputs, once, for both
                # barriers, so that each evaluates its law where the controller
                # will (docs/guidance.md 4b; AdaptiveGuidance.advance with this
                # age predicts the same x by the same call)
                x = predict_measured(x, th1, th2, self._read_u(self.__dict__), age)
            kh = None if self.deflection is None else self.kappa_h
            self.state, self.kappa, self.rho, self.evaluation = self.guide.advance(
                self.state, self.kappa, self.rho, x, th1, th2, delta, dt, 0.0, None, kh)
            if self.deflection is not None:
                # at the same (predicted) x as the Phi barrier
                ev = self.evaluation
                self.kappa_h, self.rho_h, self.deflection_evaluation = self.deflection.advance(
                    self.state, self.kappa, ev.kappa_dot, self.kappa_h, self.rho_h,
                    self.deflection_evaluation, x, th2, self._read_th3(self.__dict__), ev.phi,
                    dt)
        self.compute_outputs()


def with_horizon(horizon: float) -> type:
    """The Guidance spec with its deflection guidance's T_p (DeflectionParams.horizon,
    not a parameter of the FMU) at `horizon`: a variant for the monolithic runs
    (closed_loop.SampledLoop(values, specs={"guidance": with_horizon(T)}))."""
    class Variant(Guidance):
        def setup(self):
            super().setup()
            d = self.deflection
            if d is not None and d.p.horizon != horizon:
                self.deflection = DeflectionGuidance(dataclasses.replace(d.p, horizon=horizon),
                                                     d.ref, d.gains, d.phi_limits)

    Variant.__name__ = Variant.__qualname__ = f"Guidance_horizon_{horizon:g}"
    return Variant
