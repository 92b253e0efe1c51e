"""The closed loop without FMI: the monolithic references of the co-simulation.

The same core objects the three FMUs wrap (plant: VehicleSystem; controller:
InnerLoop; guidance: Reference), built by the same component specs
(hypersonic.components: Component.create runs the setup() the FMUs run) from
the same parameters, in one process:

(a) SampledLoop: stepped exactly as the Gauss-Seidel master steps the FMUs
    (order plant, guidance, controller), with the same communication step and
    zero-order holds: the plant integrates over [t_k, t_k+1] with the inputs
    the controller output at t_k; the reference advances over the step; the
    controller, given the plant's and the reference's newest outputs (at
    t_k+1), evaluates law (3) from them with its estimates of t_k (PortSlave
    recomputes a feedthrough FMU's outputs from newly set inputs before its
    doStep), advances its estimates with that evaluation's rates (forward
    Euler, clipped into Theta_i), and evaluates law (3) again with the new
    estimates: its output at t_k+1. Its results equal the
    co-simulation's to rounding (tests/test_monolithic.py): what differs is
    only the FMI layer and the master.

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

(a) guided: the guidance is hypersonic.guidance.AdaptiveGuidance built by
    Guidance.setup (hypersonic.components.guidance) (its own copies of k_V, Gamma1, Gamma2, Theta1),
    stepped as the FMU steps it: one AdaptiveGuidance.advance per step (RK4 of
    the reference filters, exponential Euler of rho, backward Euler of kappa)
    with inputs held at the plant's state of t_k+1 (the plant steps first) and
    the controller's estimates and applied deflections of t_k (the controller
    steps after it); its signals carry V_ref_ddot with the step's kappa_dot and
    its v1, v2 feed the controller's update of the same step. Initialisation as
    the master's: the guidance evaluates its laws with the deflections of the
    controller's first evaluation at its inputs' start values (read in
    initialisation mode, before the controller has its real inputs), then the
    controller evaluates law (3) at the guidance's initial signals. Equal to
    the co-simulation bit for bit (tests/test_monolithic.py: every recorded
    column, differences exactly 0), because it runs the same Python functions
    on the same doubles in the same order; the FMI layer only copies doubles.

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

from .components.controller import Controller, shared_values
from .components.guidance import Guidance
from .components.plant import Plant
from .components.ports import inputs, names, outputs
from .design_model import THETA1, THETA2
from .guidance import kappa_rate
from .reference import SIGNALS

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
        self.ref, self.guide = guidance.ref, guidance.guide
        self.deflection = guidance.deflection   # the deflection guidance, or None
        self.ref_substep = float(guidance.substep)
        # tuning inputs of (11): zero with fixed kappa (the guidance FMU's outputs)
        self.v1 = (0.0,) * len(THETA1)
        self.v2 = (0.0,) * len(THETA2)
        self.guided = self.guide is not None
        self.s0, self.kappa, self.rho0 = guidance.state, guidance.kappa, guidance.rho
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
        return (plant_columns(spec) + LOOP_COLUMNS + (GUIDED_COLUMNS if self.guided else ())
                + (DEFLECTION_COLUMNS if self.deflection is not None else ())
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
    """Monolithic reference (a): see the module docstring."""

    def __init__(self, values: dict[str, object] | None = None,
                 specs: dict[str, type] | None = None):
        self.parts = Parts(values, specs)

    def run(self, stop: float, step: float, record_every: int = 1,
            stop_when_choked: bool = False, commands: bool = False):
        """Step from t = 0 to stop; return a DataFrame of Parts.columns() (attrs: wall
        time, events).

        Times t_k = k * step, as the master computes them; stop_when_choked stops
        at the first communication point where plant.choked is true (the
        climb's stop_when="plant.choked"); commands: record the controller's
        delta_c_cmd, delta_e_cmd too (COMMAND_COLUMNS)."""
        import numpy as np
        import pandas as pd

        if not step > 0.0:
            raise ValueError(f"step {step} must be positive")
        wall = clock.perf_counter()
        P = self.parts
        vehicle, loop, ref, guide = P.plant, P.loop, P.ref, P.guide
        defl, kh, rho_h, dev = P.deflection, None, 0.0, None
        plant = PlantRecord(P.plant_spec)
        vehicle.x = P.x0
        if P.actuator0 is not None:
            P.plant_spec.actuator = P.actuator0
        kappa, dt, sub = P.kappa, float(step), P.ref_substep
        v1, v2 = P.v1, P.v2
        s, theta, rho = P.s0, P.theta0, P.rho0
        if guide is None:
            gev = None
            sig = ref.signals(s, kappa)
            start_u = plant.inputs(P.ev_start)
        else:
            # initialisation in the master's order: the guidance evaluates its laws at
            # the plant's trim, the controller's initial estimates and the deflections
            # of the controller's first (start-input) evaluation; the controller then
            # evaluates law (3) at the guidance's signals (kappa_dot included)
            start_u = plant.inputs(P.ev_start)
            kappa, gev = guide.start(s, kappa, rho, vehicle.x[:5], theta[0], theta[1],
                                     start_u[1:])
            if defl is not None:
                kh, rho_h, dev = defl.start(s, kappa, gev.kappa_dot, vehicle.x[:5], theta[1],
                                            theta[2], gev.phi)
            sig = guide.signals(s, kappa, gev.kappa_dot, kh)
            v1, v2 = gev.v1, gev.v2
        columns = P.columns(commands)
        ev = loop.evaluate(vehicle.x[:5], sig, theta)
        u = plant.inputs(ev)
        end = max(0, math.ceil(stop / dt - 1e-9))
        rows = end // record_every + 2
        data = np.empty((rows, len(columns) + 1))
        # t = 0: the plant has held no input yet; its outputs at initialisation are
        # computed with the inputs set then (plant.choked and the applied inputs
        # depend on them): the controller's start-input evaluation, as the master
        # sets them (the applied inputs record them at t = 0)
        measured = plant.outputs_at(start_u, P.plant_spec.start_time)

        def row(t, measured, u, ev, sig, kappa, rho, gev):
            r = (t,) + measured + u + _loop_row(ev, sig, kappa)
            r = r if gev is None else r + _guided_row(rho, gev)
            r = r if dev is None else r + _deflection_row(dev)
            return (r + (ev.delta_c_cmd, ev.delta_e_cmd)) if commands else r

        n = 0
        data[n] = row(0.0, measured, u, ev, sig, kappa, rho, gev)
        n += 1
        events = []
        if stop_when_choked and P.plant_spec.choked:
            events.append({"time": 0.0, "variable": "plant.choked", "stopped": True})
            end = 0
        k = 0
        advance_ref, advance_theta, evaluate = ref.advance, loop.advance, loop.evaluate
        step_plant, inputs_of, spec = plant.step, plant.inputs, P.plant_spec
        while k < end:
            measured = step_plant(u, k * dt, dt)
            x5 = vehicle.x[:5]
            if guide is None:
                s = advance_ref(s, kappa, dt, sub)
                sig = ref.signals(s, kappa)
            else:
                # the guidance FMU: inputs held over the step = the plant's newest
                # state, the controller's estimates and applied deflections of t_k
                s, kappa, rho, gev = guide.advance(s, kappa, rho, x5, theta[0], theta[1],
                                                   u[1:], dt, 0.0, None, kh)
                if defl is not None:
                    kh, rho_h, dev = defl.advance(s, kappa, gev.kappa_dot, kh, rho_h, dev, x5,
                                                  theta[1], theta[2], gev.phi, dt)
                sig = guide.signals(s, kappa, gev.kappa_dot, kh)
                v1, v2 = gev.v1, gev.v2
            # the controller FMU: its outputs are recomputed from the inputs just set
            # (x, signals at t_k+1) before its doStep, which adapts from that evaluation
            ev = evaluate(x5, sig, theta)
            theta = advance_theta(theta, ev, dt, v1, v2)
            ev = evaluate(x5, sig, theta, False)   # outputs only (the FMU's step)
            k += 1
            # recorded at t_k: the plant's outputs (held inputs u over the step that
            # ended at t_k), the controller's new outputs; the plant's input columns
            # are their connection's value at t_k (as the master records them)
            u_new = inputs_of(ev)
            if k % record_every == 0:
                data[n] = row(k * dt, measured, u_new, ev, sig, kappa, rho, gev)
                n += 1
            if stop_when_choked and spec.choked:
                events.append({"time": k * dt, "variable": "plant.choked", "stopped": True})
                if k % record_every:
                    data[n] = row(k * dt, measured, u_new, ev, sig, kappa, rho, gev)
                    n += 1
                break
            u = u_new
        frame = pd.DataFrame(data[:n], columns=("time",) + columns)
        _booleans(frame, P.specs["plant"])
        frame.attrs["run"] = {"engine": "monolithic-sampled", "step": dt,
                              "wall_time_s": clock.perf_counter() - wall, "steps": k,
                              "end_time": k * dt}
        frame.attrs["events"] = events
        # the estimates at the last step (the frame records none): (theta1, theta2, theta3)
        frame.attrs["estimates"] = theta
        return frame


def plant_inputs(ev) -> tuple[float, float, float]:
    return (ev.Phi, ev.delta_c, ev.delta_e)


def _guided_row(rho, gev):
    return (rho, gev.kappa_dot, gev.rho_dot, gev.b, gev.phi, gev.l_kappa, float(gev.inside))


def _deflection_row(dev):
    return (dev.kappa_h, dev.rho_h, dev.b_h, dev.delta[0], dev.delta[1], float(dev.inside))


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
        import numpy as np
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
