"""The hedging guidance: the seed's reference model with pseudo-control hedging,
specified once (a baseline from the literature, docs/hedging.md).

Over hypersonic.laws.reference.Reference (kappa = kappa_star fixed) and
hypersonic.laws.hedging (Johnson and Calise's PCH). It replaces the guidance: its
outputs carry the names the controller reads from the guidance (the reference
SIGNALS, t_ref, the tuning inputs v1_*, v2_*, which are zero here), so that it
is swapped in by SSP or `--fmu guidance=build/hedging.fmu` with the instance
still named "guidance", and its reference parameters carry the guidance's names
(V0_star, Vinf_star, qbar_star, alpha0_star, alpha_star, kappa_star, the
filter constants).

Inputs, connected by port name: the plant's V, h, gamma, theta, Q (the design
model's state, for B1, B2, B3) and the inputs it applied, Phi_applied,
delta_c_applied, delta_e_applied (after its fuel limiter and actuators); the
controller's commands Phi_cmd, delta_c_cmd, delta_e_cmd (law (3) before any
saturation), its Phi (at which its delta law was evaluated) and its estimates
theta1_*, theta2_*, theta3_*.

A step hedges the reference over [t, t + dt] by the deficits of the inputs
held at t (hypersonic.laws.hedging.deficits), held over the step; the outputs at
t + dt are the reference model's own rates at the hedged state. No output
depends directly on an input. Until a valid input (V > 0) has reached a
doStep, an invalid one (hosts that start every input at 0) gives no hedge,
with a warning; after that it is an error.
"""
from operator import itemgetter

from hypersonic.laws import controller as law
from hypersonic.vehicle.atmosphere import altitude
from hypersonic.laws.design_model import RIGID_STATE, THETA1, THETA2, THETA3
from hypersonic.laws.hedging import HEDGES, ZERO, Hedge, advance, deficits, hedged_v_rate
from hypersonic.params import ENGINE_NAMES
from hypersonic.laws.reference import SIGNALS, Reference
from hypersonic.laws.sampling import AGE_TOL, UNKNOWN_TIME

from .base import Component, ComponentError
from .controller import shared_ports
from .experiment import SEED_CLIMB
from .guidance import (_TRIM, ALPHA, GUIDED, OMEGA_A, OMEGA_H, QBAR, SUBSTEP, V0, V_INF, ZETA_A,
                       _range, measured_inputs)
from .ports import Port
from .units import DESCRIPTIONS, UNITS, theta_unit, v_unit

MEASURED = RIGID_STATE
THETAS = (THETA1, THETA2, THETA3)
COMMANDED = ("Phi_cmd", "delta_c_cmd", "delta_e_cmd")
APPLIED = ("Phi_applied", "delta_c_applied", "delta_e_applied")
def _inputs():
    ports = measured_inputs("B1, B2, B3 of the design model")
    for i, names in enumerate(THETAS):
        ports += [Port(f"theta{i + 1}_{n}", "input", unit=theta_unit(i, n),
                       start=law.NOMINAL[i][j],
                       description=f"controller estimate of theta{i + 1}")
                  for j, n in enumerate(names)]
    trim = {"Phi": _TRIM.Phi, "delta_c": _TRIM.delta_c, "delta_e": _TRIM.delta_e}
    for base, cmd, applied in zip(("Phi", "delta_c", "delta_e"), COMMANDED, APPLIED):
        ports.append(Port(cmd, "input", unit=UNITS[base], start=trim[base],
                          description=f"{base} of the controller's law (3) before saturation"))
        ports.append(Port(applied, "input", unit=UNITS[base], start=trim[base],
                          description=f"{base} the plant applied over its last step (after "
                                      f"its limiter or actuator)"))
    ports.append(Port("t_x", "input", unit="s", start=UNKNOWN_TIME,
                      description="time at which the plant's outputs were sampled (its t_x): "
                                  "the end of this step when the plant stepped first (the "
                                  "applied inputs then answer the commands held), else the "
                                  "applied inputs answer the commands of the step before"))
    ports += [Port(n, "input", unit=UNITS[n], start=getattr(_TRIM, n),
                   description=f"the controller's {n} (saturated if it saturates): not used "
                               f"(the hedge reads {n}_cmd and {n}_applied); declared so that "
                               f"the guidance's connections apply (--fmu)")
              for n in ("delta_c", "delta_e")]
    ports.append(Port("Phi", "input", unit=UNITS["Phi"], start=_TRIM.Phi,
                      description="the controller's Phi (the fuel ratio at which its delta "
                                  "law was evaluated): read by hedging.deficits only with the "
                                  "thrust terms of Psi2, Psi3 hedged, which this FMU does not "
                                  "(docs/hedging.md, section 2)"))
    return ports


def _outputs():
    ports = [Port(n, "output", unit=UNITS[n], depends_on=(),
                  description=f"{DESCRIPTIONS[n]} (the reference model's own rate at the "
                              f"hedged state)" if n.endswith("dot") else DESCRIPTIONS[n])
             for n in SIGNALS]
    ports.append(Port("h_ref_law", "output", unit="ft", depends_on=(),
                      description="the seed's constant-qbar altitude at V_ref (filter input)"))
    ports.append(Port("t_ref", "output", unit="s", depends_on=(),
                      description="time for which the reference outputs hold (the end of "
                                  "the last step; the start time before the first)"))
    ports.append(Port("kappa", "output", unit="1/s", depends_on=(),
                      description="prefilter gain of eq. (6): kappa_star, fixed"))
    for i, names in enumerate((THETA1, THETA2)):
        ports += [Port(f"v{i + 1}_{n}", "output", depends_on=(), unit=v_unit(i, n),
                       description=f"tuning input v{i + 1} of eq. (11): zero (no adaptive "
                                   f"guidance)")
                  for n in names]
    text = {"nu_V": ("ft/s2", "hedge of V_ref: th1^T B1 (Phi_cmd - Phi_applied), held over "
                              "the last step"),
            "nu_gamma": ("rad/s", "hedge of gamma_ref (through h_ref_dot's rate): the "
                                  "design model's gamma_dot not delivered, held over the "
                                  "last step"),
            "nu_Q": ("rad/s2", "hedge of the attitude reference (through alpha_ref_dot's "
                               "rate): the design model's Q_dot not delivered, held over "
                               "the last step"),
            "V_ref_rate": ("ft/s2", "the rate of V_ref under the hedge: "
                                    "-kappa (V_ref - V_inf) - nu_V")}
    ports += [Port(n, "output", unit=u, depends_on=(), description=d)
              for n, (u, d) in text.items()]
    ports.append(Port("hedging", "output", type="Boolean", depends_on=(),
                      description="a hedge was nonzero over the last step"))
    return ports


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
        Port("qbar0_star", "parameter", unit="lbf/ft2", start=0.0, min=0.0,
             max=_range("qbar")[1],
             description="dynamic pressure of the initial altitude: h_ref(0) = h(qbar0_star, "
                         "V0_star) (0: qbar_star, the constant-qbar climb), as the guidance's"),
        Port("alpha0_star", "parameter", unit="rad", start=ALPHA, min=a_lo, max=a_hi,
             description="initial angle-of-attack set-point (alpha_ref at the start)"),
        Port("alpha_star", "parameter", unit="rad", start=ALPHA, min=a_lo, max=a_hi,
             description="final angle-of-attack set-point (alpha_ref's limit)"),
        Port("kappa_star", "parameter", unit="1/s", start=GUIDED.kappa_star, min=0.0,
             description="prefilter gain of eq. (6), held fixed"),
        Port("omega_alpha", "parameter", unit="rad/s", start=OMEGA_A, min=1e-3,
             description="alpha_ref filter natural frequency"),
        Port("zeta_alpha", "parameter", unit="1", start=ZETA_A, min=1e-3,
             description="alpha_ref filter damping"),
        Port("omega_h", "parameter", unit="rad/s", start=OMEGA_H, min=1e-3,
             description="h_ref command filter: triple pole at -omega_h"),
        Port("substep", "parameter", unit="s", start=SUBSTEP, min=1e-5, max=1.0,
             description="largest RK4 substep of the reference filters"),
        # the guidance's parameters that do not apply here, accepted so that the
        # guidance's fixed-kappa parameter sets (SSP "unguided") apply as they are
        Port("fixed_kappa", "parameter", type="Boolean", start=True,
             description="must be true: the hedging guidance holds kappa at kappa_star "
                         "(the guidance's parameter; false is refused)"),
        Port("engine", "parameter", type="Integer", start=0, min=0, max=len(ENGINE_NAMES) - 1,
             description="the guidance's engine variant (not used: the hedge needs no "
                         "Phi_ch)"),
        # the controller's shared parameters (its Port objects): deflection_drag puts the
        # design model's deflection drag into nu_V; the others are not used here
        *shared_ports(),
        Port("hedge_fuel", "parameter", type="Boolean", start=True,
             description="hedge the reference by the fuel ratio's deficit (V_ref; the "
                         "thrust terms of gamma_ref and the attitude reference)"),
        Port("hedge_surfaces", "parameter", type="Boolean", start=True,
             description="hedge the reference by the deflections' deficits (h_ref, "
                         "alpha_ref)"),
    ]


class Hedging(Component):
    """The seed's reference model (kappa fixed) with pseudo-control hedging."""

    default_experiment = SEED_CLIMB  # the FMU's <DefaultExperiment>
    description = ("Reference generator with pseudo-control hedging (Johnson and Calise), "
                   "a baseline for the adaptive guidance of Serrani et al. (kappa fixed). "
                   "Alone, with its inputs at their start values (nothing to hedge), V_ref "
                   "climbs from V0_star to Vinf_star over its default experiment.")
    PORTS = tuple(_inputs() + _outputs() + _parameters())
    state_names = ("state", "hedge", "_previous", "_inputs_arrived", "_warned")
    state_records = (Hedge,)

    def setup(self):
        if not self.fixed_kappa:
            raise ComponentError("fixed_kappa = false: the hedging guidance holds kappa at "
                                 "kappa_star (use the guidance FMU for the adaptive guidance)")
        self._drag = law.NOMINAL_DEFLECTION_DRAG if self.deflection_drag else None
        self.t_ref = self.start_time
        self.ref = Reference(self.Vinf_star, self.qbar_star, self.alpha_star,
                             self.omega_h, self.omega_alpha, self.zeta_alpha)
        h0 = altitude(self.qbar0_star, self.V0_star) if self.qbar0_star else None
        self.state = self.ref.initial_state(self.V0_star, self.alpha0_star, h0)
        self.kappa = self.kappa_star
        self.hedge = Hedge(*ZERO)
        self._inputs_arrived = False
        self._warned = False
        self._read_x = itemgetter(*MEASURED)
        self._read_theta = tuple(itemgetter(*(f"theta{i + 1}_{n}" for n in names))
                                 for i, names in enumerate(THETAS))
        self._read_cmd = itemgetter(*COMMANDED)
        self._read_applied = itemgetter(*APPLIED)
        self._previous = self._read_cmd(self.__dict__)   # the commands of the step before

    def _deficits(self, t: float, dt: float) -> Hedge:
        """The deficits of the inputs as held (see the module docstring). The applied
        inputs are paired with the commands they answer: those held now when the
        plant stepped first (t_x = t + dt), else those of the step before (the
        plant's outputs are of t: Jacobi, or this FMU stepped before the plant)."""
        d = self.__dict__
        current = self._read_cmd(d)
        tol = AGE_TOL * dt
        commanded = current if -tol <= t + dt - d["t_x"] <= tol else self._previous
        self._previous = current
        x = self._read_x(d)
        if not x[0] > 0.0:
            if self._inputs_arrived:
                raise ComponentError(f"input V = {x[0]} must be positive (t = {t:.6g} s)")
            if not self._warned:
                self._warned = True
                self.warn(f"input V = {x[0]} at t = {t:.6g} s, before any valid input: "
                          f"no hedge until one arrives")
            return Hedge(*ZERO)
        self._inputs_arrived = True
        theta = tuple(read(d) for read in self._read_theta)
        self._fuel_limited = bool(self.hedge_fuel) and commanded[0] != d["Phi_applied"]
        return deficits(theta, x, d["Phi"], commanded, self._read_applied(d),
                        bool(self.hedge_fuel), bool(self.hedge_surfaces), self._drag)

    def compute_outputs(self):
        d = self.__dict__
        d.update(zip(SIGNALS, self.ref.signals(self.state, self.kappa, 0.0)))
        d.update(zip(HEDGES, self.hedge))
        self.h_ref_law = self.ref.h_command(self.state[0])
        self.V_ref_rate = hedged_v_rate(self.ref, self.state, self.kappa, self.hedge)
        self.hedging = any(v != 0.0 for v in self.hedge)

    def step(self, t, dt):
        self.check_inputs()
        self.t_ref = t + dt
        # the fuel ratio at its limit: the deficit follows V_ref through law (3)'s
        # Phi_cmd within the step (hypersonic.laws.hedging.advance, k_V)
        self._fuel_limited = False
        self.hedge = self._deficits(t, dt)
        limited = self._fuel_limited and self.hedge.nu_V != 0.0
        self.state = advance(self.ref, self.state, self.kappa, dt, self.substep, self.hedge,
                             self.k_V if limited else None)
        self.compute_outputs()

