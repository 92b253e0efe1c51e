"""The closed loop without FMI: the monolithic references of the co-simulation.

The same core objects the three FMUs wrap (plant: VehicleSystem; controller:
InnerLoop; guidance: Reference), built by the same component specs
(hypersonic.components: Component.create runs the setup() the FMUs run) from
the same parameters, in one process:

(a) SampledLoop: the specs' instances in a hypersonic.components.loop.Diagram,
    wired by port name as the SSP is and stepped as the master steps the FMUs
    (Gauss-Seidel in the order plant, guidance, controller, or Jacobi), with the
    same communication step and zero-order holds, and what the FMU adapter does
    around each call (initialisation, prepare_step after a set, the held
    commands). It has no step of its own, so it runs every loop the specs make
    (the hedging guidance too: specs={"guidance": Hedging}) and equals the
    co-simulation bit for bit (tests/test_loop.py, tests/test_monolithic.py):
    the same Python methods on the same doubles in the same order; the FMI
    layer only copies doubles.

(b) ContinuousLoop: the same equations as one continuous system, with law (3)
    evaluated at every instant (no hold) and the update laws (4) as ODEs,

        z = (x [11 plant states], s [reference state], theta1, theta2, theta3)
            (guided: kappa, rho after s, see below),
        dz/dt = (f(x, u(z)), ref.rates(s, kappa), rates of (4) at u(z)),
        u(z) = law (3) at (x, ref.signals(s, kappa), theta),

    integrated by scipy's solve_ivp at tight tolerances (DOP853 by default).
    The projection keeps the estimates in Theta_i in continuous time, so (b)
    needs no clipping. (a) converges to (b) as the step goes to zero: that is
    what the accuracy study (studies/accuracy.py) measures.

Parameters are given as the co-simulation's "instance.variable" names (those
studies.climb.parameters() writes into the SSP); every parameter not given
takes the default the component spec declares (the PORTS the FMUs declare, so
the defaults cannot drift apart). Units: ft, slug, lbf, s, rad.

Configurations covered: the fixed-kappa reference (the guidance FMU's mode
fixed_kappa = true, the seed's first simulation) and the guided climb (the
adaptive guidance, fixed_kappa = false, the seed's second simulation: the
parameter set of studies.climb.guided_parameters):

(a) guided: the guidance spec's step (Guidance.step: one AdaptiveGuidance.advance,
    with the plant's state of t_k+1, as the plant steps first, and the
    controller's estimates and applied deflections of t_k, as it steps after
    the guidance); its signals carry V_ref_ddot with the step's kappa_dot and
    its v1, v2 feed the controller's update of the same step. Initialisation as
    the master's: the guidance evaluates its laws with the deflections of the
    controller's first evaluation at its inputs' start values, then the
    controller evaluates law (3) at the guidance's initial signals.

(b) guided: z also holds kappa and rho, z = (x, s, kappa, rho, theta), with
    kappa_dot, rho_dot the laws (10) and v1, v2 the tuning inputs (11) at each
    instant (ContinuousLoop.evaluate: kappa_dot first, as it does not depend on
    the deflections, then law (3), then rho_dot, v1, v2 at its deflections).
    The kappa law is stiff (its time constant is far below the communication
    step: docs/guidance.md, section 4), so the default integrator is LSODA
    (BDF once stiff), not DOP853. No kappa_max clip in (b): it does not bind on
    the climbs studied (docs/guidance.md, section 4).
"""
from __future__ import annotations

import math
import time as clock
from operator import attrgetter, itemgetter

import numpy as np

from .components.controller import Controller, shared_values
from .components.guidance import Guidance
from .components.loop import Diagram
from .components.plant import Plant
from .components.ports import inputs, names, outputs
from .laws.design_model import THETA1, THETA2
from .laws.guidance import kappa_rate
from .laws.reference import SIGNALS

SPECS = {"plant": Plant, "controller": Controller, "guidance": Guidance}
COMPONENTS = tuple(SPECS)


def plant_columns(spec=Plant) -> tuple[str, ...]:
    """The plant's recorded columns, from its spec's ports: every output, then
    every input (the value of its connection, as the master records it)."""
    return tuple(f"plant.{n}" for n in names(outputs(spec.PORTS)) + names(inputs(spec.PORTS)))


def boolean_columns(spec=Plant) -> tuple[str, ...]:
    """The recorded columns that hold Booleans (stored as 0.0 / 1.0 while running)."""
    return tuple(f"plant.{p.name}" for p in spec.PORTS
                 if p.type == "Boolean" and p.causality != "parameter") + (
        "guidance.barrier_inside", "guidance.deflection_inside")


# Columns recorded by both loops, named as in the co-simulation's results: the
# plant's ports (plant_columns: a new output of the plant's spec is recorded with
# no edit here), then the controller's and the reference's signals.
LOOP_COLUMNS = ("controller.Phi", "controller.Phi_cmd", "controller.V_tilde",
                "controller.h_tilde", "guidance.V_ref", "guidance.V_ref_dot",
                "guidance.h_ref", "guidance.alpha_ref", "guidance.kappa")
COLUMNS = plant_columns(Plant) + LOOP_COLUMNS
# ... and, with the adaptive guidance, its states and laws (the guidance FMU's outputs)
GUIDED_COLUMNS = ("guidance.rho", "guidance.kappa_dot", "guidance.rho_dot", "guidance.b",
                  "guidance.Phi_guidance", "guidance.l_kappa", "guidance.barrier_inside")
# ... and, with the deflection guidance (guidance.deflection_guidance), its states, its
# recomputed law (3)
DEFLECTION_COLUMNS = ("guidance.kappa_h", "guidance.rho_h", "guidance.b_h",
                      "guidance.delta_c_guidance", "guidance.delta_e_guidance",
                      "guidance.deflection_inside")
# ... and, with the hedging guidance in the guidance's place (specs={"guidance":
# Hedging}), its hedges
HEDGING_OUTPUTS = ("nu_V", "nu_gamma", "nu_Q", "hedging")
HEDGING_COLUMNS = tuple(f"guidance.{n}" for n in HEDGING_OUTPUTS)
# the controller's commands before saturation (SampledLoop.run(commands=True))
COMMAND_COLUMNS = ("controller.delta_c_cmd", "controller.delta_e_cmd")


# --- parameters -------------------------------------------------------------------
def fmu_defaults(component: str) -> dict[str, object]:
    """{parameter: start value} as the spec of `component` (and so its FMU) declares them."""
    return SPECS[component].parameter_defaults()


def fmu_input_starts(component: str) -> dict[str, object]:
    """{input: start value} as the spec of `component` (and so its FMU) declares them."""
    return SPECS[component].input_starts()


def component_parameters(values: dict[str, object] | None = None,
                         specs: dict[str, type] | None = None) -> dict[str, dict[str, object]]:
    """{component: {parameter: value}}: the defaults the specs declare (SPECS, or
    `specs` by component) overridden by "component.name" values (the controller's
    shared parameters reach the guidance too, as in the SSP)."""
    specs = {**SPECS, **(specs or {})}
    out = {c: specs[c].parameter_defaults() for c in COMPONENTS}
    for key, value in shared_values(values or {}).items():
        component, _, name = key.partition(".")
        if component not in out or name not in out[component]:
            raise KeyError(f"{key} is not a parameter of the closed loop "
                           f"(components {COMPONENTS})")
        default = out[component][name]
        out[component][name] = _convert(value, type(default))
    return out


def _convert(value, kind):
    if kind is bool and isinstance(value, str):
        if value.lower() in ("true", "1"):
            return True
        if value.lower() in ("false", "0"):
            return False
        raise ValueError(f"not a Boolean: {value!r}")
    return kind(value)


class Parts:
    """The core objects of the three FMUs, built by their specs' setup().

    specs: {component: spec} replacing those of SPECS (a subclass of a spec, e.g.
    a plant with one more output); the plant's columns follow its ports."""

    def __init__(self, values: dict[str, object] | None = None,
                 specs: dict[str, type] | None = None):
        self.specs = {**SPECS, **(specs or {})}
        p = component_parameters(values, self.specs)
        self.parameters = p
        self.components = {name: self.specs[name].create(p[name]) for name in COMPONENTS}
        plant, controller, guidance = (self.components[c] for c in COMPONENTS)
        self.plant_spec = plant                     # the spec instance: its outputs are recorded
        self.plant, self.trim = plant.system, plant.trim
        self.x0 = self.plant.x
        self.actuator0 = getattr(plant, "actuator", None)  # the actuators' initial positions
        self.loop, self.theta0 = controller.loop, controller.estimates
        # the guidance's objects (a spec in its place, e.g. the hedging guidance,
        # may have no adaptive guidance, deflection guidance or rho)
        self.ref, self.guide = guidance.ref, getattr(guidance, "guide", None)
        self.deflection = getattr(guidance, "deflection", None)  # the deflection guidance
        self.ref_substep = float(guidance.substep)
        # tuning inputs of (11): zero with fixed kappa (the guidance FMU's outputs)
        self.v1 = (0.0,) * len(THETA1)
        self.v2 = (0.0,) * len(THETA2)
        self.guided = self.guide is not None
        self.s0, self.kappa = guidance.state, guidance.kappa
        self.rho0 = getattr(guidance, "rho", 0.0)
        # the controller's law (3) at its inputs' start values, as the master's first
        # read in initialisation mode computes it: the plant's inputs when it computes
        # its outputs at initialisation, and (guided) its applied delta_c, delta_e are
        # the guidance's inputs when the guidance initialises (the guidance
        # initialises before the controller in Gauss-Seidel order)
        self.ev_start = self.loop.evaluate(controller._start_x, controller._start_ref,
                                           self.theta0)

    def columns(self, commands: bool = False) -> tuple[str, ...]:
        """The recorded columns (but time): the plant's ports, the loop's signals and,
        guided, the guidance's (and the deflection guidance's); commands: the
        controller's delta commands after them."""
        spec = self.specs["plant"]
        hedged = all(n in self.components["guidance"].__dict__ for n in HEDGING_OUTPUTS)
        return (plant_columns(spec) + LOOP_COLUMNS + (GUIDED_COLUMNS if self.guided else ())
                + (DEFLECTION_COLUMNS if self.deflection is not None else ())
                + (HEDGING_COLUMNS if hedged else ())
                + (COMMAND_COLUMNS if commands else ()))


class PlantRecord:
    """The plant's spec instance as both loops drive and record it: inputs set from
    the controller's evaluation, outputs read from its ports (plant_columns)."""

    def __init__(self, plant):
        ports = plant.PORTS
        self.plant = plant
        self.input_names = names(inputs(ports))
        self.from_evaluation = attrgetter(*self.input_names)  # the controller's outputs
        self.read = itemgetter(*names(outputs(ports)))

    def inputs(self, ev) -> tuple:
        """The plant's inputs: the controller's outputs of the same names."""
        return self.from_evaluation(ev)

    def outputs_at(self, u, t_x: float) -> tuple:
        """The plant's outputs at its current state with inputs u held, sampled at t_x."""
        plant = self.plant
        plant.__dict__.update(zip(self.input_names, u))
        plant.t_x = t_x
        plant.compute_outputs()
        return self.read(plant.__dict__)

    def step(self, u, t: float, dt: float) -> tuple:
        """The plant's step over [t, t + dt] with u held (its spec's step); its outputs."""
        plant = self.plant
        plant.__dict__.update(zip(self.input_names, u))
        plant.step(t, dt)
        return self.read(plant.__dict__)


# --- (a) sampled data, the co-simulation's schedule --------------------------------
class SampledLoop:
    """Monolithic reference (a): the specs' components in a Diagram (see the module
    docstring), recording Parts.columns()."""

    def __init__(self, values: dict[str, object] | None = None,
                 specs: dict[str, type] | None = None):
        self.parts = Parts(values, specs)

    def diagram(self, jacobi: bool = False) -> Diagram:
        """New instances of the specs with the parameters, wired and scheduled."""
        P = self.parts
        return Diagram.create(P.specs, P.parameters, jacobi)

    def run(self, stop: float, step: float, record_every: int = 1,
            stop_when_choked: bool = False, commands: bool = False, jacobi: bool = False):
        """Step from t = 0 to stop; return a DataFrame of Parts.columns() (attrs: wall
        time, events, the controller's last estimates).

        Times t_k = k * step, as the master computes them; stop_when_choked stops
        at the first communication point where plant.choked is true (the
        climb's stop_when="plant.choked"); commands: record the controller's
        delta_c_cmd, delta_e_cmd too (COMMAND_COLUMNS); jacobi: the Jacobi
        schedule instead of Gauss-Seidel."""
        if not step > 0.0:
            raise ValueError(f"step {step} must be positive")
        wall = clock.perf_counter()
        diagram = self.diagram(jacobi)
        frame = diagram.frame(stop, step, self.parts.columns(commands), record_every,
                              ("plant.choked",) if stop_when_choked else ())
        k, dt = frame.attrs["run"]["steps"], float(step)
        frame.attrs["run"] = {"engine": "monolithic-sampled", "step": dt,
                              "algorithm": frame.attrs["run"]["algorithm"],
                              "wall_time_s": clock.perf_counter() - wall, "steps": k,
                              "end_time": k * dt}
        # the estimates at the last step (the frame records none): (theta1, theta2, theta3)
        frame.attrs["estimates"] = diagram.components["controller"].estimates
        return frame


def plant_inputs(ev) -> tuple[float, float, float]:
    return (ev.Phi, ev.delta_c, ev.delta_e)


def _guided_row(rho, gev):
    return (rho, gev.kappa_dot, gev.rho_dot, gev.b, gev.phi, gev.l_kappa, float(gev.inside))


def _booleans(frame, plant_spec=Plant):
    for column in boolean_columns(plant_spec):
        if column in frame:
            frame[column] = frame[column] != 0.0


def _loop_row(ev, sig, kappa):
    """The values of LOOP_COLUMNS."""
    return (ev.Phi, ev.Phi_cmd, ev.V_tilde, ev.h_tilde, sig[0], sig[1], sig[3], sig[7], kappa)


# --- (b) one continuous system ------------------------------------------------------
class ContinuousLoop:
    """Monolithic reference (b): see the module docstring."""

    def __init__(self, values: dict[str, object] | None = None,
                 specs: dict[str, type] | None = None):
        P = self.parts = Parts(values, specs)
        if getattr(P.plant_spec, "actuators", False) or getattr(P.plant_spec, "fuel_limiter", False):
            raise ValueError("the continuous reference (b) models neither the plant's "
                             "actuators nor its fuel limiter: use SampledLoop")
        self.n_x, self.n_s = len(P.x0), len(P.s0)
        self.n_g = 2 if P.guided else 0          # kappa, rho (adaptive guidance)
        self.sizes = tuple(len(t) for t in P.theta0)
        self.evaluations = 0

    def initial_state(self) -> list[float]:
        P = self.parts
        z = list(P.x0) + list(P.s0)
        if P.guided:
            # kappa(0) as the guidance FMU starts it (AdaptiveGuidance.start: on its slow
            # manifold unless settle_kappa0 is off; the manifold does not depend on delta)
            kappa0 = P.guide.start(P.s0, P.kappa, P.rho0, P.x0[:5], P.theta0[0], P.theta0[1],
                                   (0.0, 0.0))[0]
            z += [kappa0, P.rho0]
        for t in P.theta0:
            z += list(t)
        return z

    def split(self, z):
        """(x, s, kappa, rho, theta) from a state vector z (a list or an array);
        with fixed kappa, kappa = kappa_star and rho = 0 (not states)."""
        z = z.tolist() if hasattr(z, "tolist") else list(z)
        i, j = self.n_x, self.n_x + self.n_s
        x, s = tuple(z[:i]), tuple(z[i:j])
        if self.n_g:
            kappa, rho = z[j], z[j + 1]
            j += 2
        else:
            kappa, rho = self.parts.kappa, 0.0
        theta = []
        for n in self.sizes:
            theta.append(tuple(z[j:j + n]))
            j += n
        return x, s, kappa, rho, tuple(theta)

    def evaluate(self, z):
        """(x, s, kappa, rho, theta, signals, law (3) evaluation, guidance evaluation
        or None) at state z.

        Guided: kappa_dot does not depend on the deflections (l_kappa involves
        Phi, Phi_ch and V_ref only), so it is computed first, from a sensitivity
        at the deflections (0, 0); the signals (V_ref_ddot needs kappa_dot), law (3)
        and the applied deflections follow, then the guidance's laws at them
        (rho_dot, v1, v2): no algebraic loop."""
        P = self.parts
        x, s, kappa, rho, theta = self.split(z)
        if P.guide is None:
            sig = P.ref.signals(s, kappa)
            return x, s, kappa, rho, theta, sig, P.loop.evaluate(x[:5], sig, theta), None
        guide, gp, x5 = P.guide, P.guide.p, x[:5]
        first = guide.sensitivity(s, kappa, x5, theta[0], (0.0, 0.0))
        l_kappa = first.l_kappa if first.inside else 0.0
        kappa_dot = kappa_rate(kappa, rho, l_kappa, gp.eps1, gp.kappa_star)
        sig = guide.signals(s, kappa, kappa_dot)
        ev = P.loop.evaluate(x5, sig, theta)
        delta = (ev.delta_c, ev.delta_e)
        gev = guide.evaluate(s, kappa, rho, x5, theta[0], theta[1], delta,
                             guide.sensitivity(s, kappa, x5, theta[0], delta))
        return x, s, kappa, rho, theta, sig, ev, gev

    def rhs(self, t, z):
        self.evaluations += 1
        P = self.parts
        x, s, kappa, rho, theta, sig, ev, gev = self.evaluate(z)
        out = list(P.plant.vehicle.derivatives(x, plant_inputs(ev)))
        out += P.ref.rates(s, kappa)
        if gev is None:
            v1, v2 = P.v1, P.v2
        else:
            out += (gev.kappa_dot, gev.rho_dot)
            v1, v2 = gev.v1, gev.v2
        for r in P.loop.rates(ev, theta, v1, v2):
            out += r
        return out

    def tolerances(self, rtol: float):
        """atol per state: rtol times a scale of each state (chosen: its initial
        magnitude, floored at 1e-3 of its unit so that zero states, e.g. gamma,
        Q, kappa(0) = 0, get an absolute tolerance of rtol * 1e-3)."""
        return [rtol * max(abs(v), 1e-3) for v in self.initial_state()]

    def run(self, stop: float, t_eval, method: str | None = None, rtol: float = 1e-10,
            max_step: float = math.inf):
        """Integrate from 0 to stop; return a DataFrame of Parts.columns() at t_eval.

        method: solve_ivp's; default DOP853 with fixed kappa, LSODA (stiff) with
        the adaptive guidance (the kappa law's time constant is microseconds)."""
        # here, not at the top: SampledLoop, the FMUs' twin, needs neither pandas
        # nor scipy, and importing the core loads neither
        import pandas as pd
        from scipy.integrate import solve_ivp

        P = self.parts
        method = method or ("LSODA" if P.guided else "DOP853")
        wall = clock.perf_counter()
        t_eval = np.asarray(t_eval, dtype=float)
        self.evaluations = 0
        sol = solve_ivp(self.rhs, (0.0, float(stop)), self.initial_state(), method=method,
                        t_eval=t_eval, rtol=rtol, atol=self.tolerances(rtol),
                        max_step=max_step)
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp ({method}) failed: {sol.message}")
        plant = PlantRecord(P.plant_spec)
        columns = P.columns()
        data = np.empty((len(sol.t), len(columns) + 1))
        for k, t in enumerate(sol.t):
            x, s, kappa, rho, theta, sig, ev, gev = self.evaluate(sol.y[:, k])
            u = plant.inputs(ev)
            P.plant.x = x
            # the state is the solution's at t: its sample time is t
            r = (float(t),) + plant.outputs_at(u, float(t)) + u + _loop_row(ev, sig, kappa)
            data[k] = r if gev is None else r + _guided_row(rho, gev)
        P.plant.x = P.x0
        frame = pd.DataFrame(data, columns=("time",) + columns)
        _booleans(frame, P.specs["plant"])
        frame.attrs["run"] = {"engine": f"monolithic-continuous-{method}", "rtol": rtol,
                              "wall_time_s": clock.perf_counter() - wall,
                              "rhs_evaluations": self.evaluations,
                              "jacobian_evaluations": getattr(sol, "njev", None),
                              "steps_accepted": None,
                              "end_time": float(sol.t[-1]) if len(sol.t) else 0.0}
        frame.attrs["events"] = []
        return frame


__all__ = ["SampledLoop", "ContinuousLoop", "Parts", "PlantRecord", "component_parameters",
           "fmu_defaults", "fmu_input_starts", "plant_columns", "COLUMNS", "LOOP_COLUMNS",
           "GUIDED_COLUMNS", "SIGNALS"]
