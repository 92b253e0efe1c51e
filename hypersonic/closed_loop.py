"""The closed loop without FMI: the monolithic references of the co-simulation.

The same core objects the three FMUs wrap (plant: VehicleSystem; controller:
InnerLoop; guidance: Reference), built from the same parameters, in one
process:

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

        z = (x [11 plant states], s [reference state], theta1, theta2, theta3),
        dz/dt = (f(x, u(z)), ref.rates(s, kappa), rates of (4) at u(z)),
        u(z) = law (3) at (x, ref.signals(s, kappa), theta),

    integrated by scipy's solve_ivp at tight tolerances (DOP853 by default).
    The projection keeps the estimates in Theta_i in continuous time, so (b)
    needs no clipping. (a) converges to (b) as the step goes to zero: that is
    what the accuracy study (orchestrator/accuracy.py) measures.

Parameters are given as the co-simulation's "instance.variable" names (those
orchestrator.climb.parameters() writes into the SSP); every parameter not given
takes the default the FMU declares (read from the FMU scripts' PORTS, so the
defaults cannot drift apart). Units: ft, slug, lbf, s, rad.

Configuration covered: the fixed-kappa reference (the guidance FMU's mode
fixed_kappa = true, the seed's first simulation).
"""
from __future__ import annotations

import importlib.util
import math
import sys
import time as clock
from pathlib import Path

from . import controller as law
from .design_model import THETA1, THETA2, THETA3
from .params import GROUPS
from .plant import VehicleSystem
from .reference import SIGNALS, Reference

ROOT = Path(__file__).resolve().parents[1]
FMU_SCRIPTS = ROOT / "fmus"
COMPONENTS = ("plant", "controller", "guidance")

# Columns recorded by both loops, named as in the co-simulation's results.
COLUMNS = ("plant.V", "plant.h", "plant.gamma", "plant.theta", "plant.alpha", "plant.Q",
           "plant.qbar", "plant.Phi_ch", "plant.choked", "plant.Phi", "plant.delta_c",
           "plant.delta_e", "controller.Phi", "controller.Phi_cmd", "controller.V_tilde",
           "controller.h_tilde", "guidance.V_ref", "guidance.V_ref_dot", "guidance.h_ref",
           "guidance.alpha_ref", "guidance.kappa")


# --- parameters -------------------------------------------------------------------
_DEFAULTS: dict[str, dict[str, object]] = {}


def fmu_defaults(component: str) -> dict[str, object]:
    """{parameter: start value} as the FMU script of `component` declares them."""
    if component not in _DEFAULTS:
        path = FMU_SCRIPTS / component / f"{component}.py"
        name = f"_closed_loop_fmu_{component}"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        finally:
            sys.modules.pop(name, None)
        slave = next(v for v in vars(module).values()
                     if isinstance(v, type) and getattr(v, "PORTS", None)
                     and v.__module__ == name)
        _DEFAULTS[component] = {p.name: p.initial_value for p in slave.PORTS
                                if p.causality == "parameter"}
    return dict(_DEFAULTS[component])


def component_parameters(values: dict[str, object] | None = None) -> dict[str, dict[str, object]]:
    """{component: {parameter: value}}: FMU defaults overridden by "component.name" values."""
    out = {c: fmu_defaults(c) for c in COMPONENTS}
    for key, value in (values or {}).items():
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
    """The core objects of the three FMUs, built as their setup() builds them."""

    def __init__(self, values: dict[str, object] | None = None):
        p = component_parameters(values)
        self.parameters = p
        pl, co, gu = p["plant"], p["controller"], p["guidance"]
        # plant (fmus/plant/plant.py, Plant.setup)
        multipliers = {g: pl[f"k_{g}"] for g in GROUPS}
        self.plant, self.trim = VehicleSystem.trimmed(pl["V_init"], pl["qbar_init"],
                                                      pl["alpha_init"], multipliers,
                                                      pl["flexible"], pl["substep"])
        self.x0 = self.plant.x
        # controller (fmus/controller/controller.py, Controller.setup)
        gains = law.Gains(*(co[k] for k in law.Gains._fields))
        self.loop = law.make_inner_loop(gains, (co["Gamma1"], co["Gamma2"], co["Gamma3"]),
                                        (co["Theta1_width"], co["Theta2_width"],
                                         co["Theta3_width"]), co["Theta_eps"], co["saturate"])
        initial = tuple(tuple(co[f"theta{i + 1}_{n}_init"] for n in names)
                        for i, names in enumerate((THETA1, THETA2, THETA3)))
        self.theta0 = tuple(law.clip_to(t, b) for t, b in zip(initial, self.loop.boxes))
        # guidance (fmus/guidance/guidance.py, Guidance.setup; fixed-kappa mode)
        if not gu["fixed_kappa"]:
            raise NotImplementedError(
                "the monolithic reference covers the fixed-kappa guidance only "
                "(guidance.fixed_kappa = true)")
        self.ref = Reference(gu["Vinf_star"], gu["qbar_star"], gu["alpha_star"],
                             gu["omega_h"], gu["omega_alpha"], gu["zeta_alpha"])
        self.s0 = self.ref.initial_state(gu["V0_star"], gu["alpha0_star"])
        self.kappa = float(gu["kappa_star"])
        self.ref_substep = float(gu["substep"])
        # tuning inputs of (11): zero with fixed kappa (the guidance FMU's outputs)
        self.v1 = (0.0,) * len(THETA1)
        self.v2 = (0.0,) * len(THETA2)


# --- (a) sampled data, the co-simulation's schedule --------------------------------
class SampledLoop:
    """Monolithic reference (a): see the module docstring."""

    def __init__(self, values: dict[str, object] | None = None):
        self.parts = Parts(values)

    def run(self, stop: float, step: float, record_every: int = 1,
            stop_when_choked: bool = False):
        """Step from t = 0 to stop; return a DataFrame of COLUMNS (attrs: wall time, events).

        Times t_k = k * step, as the master computes them; stop_when_choked stops
        at the first communication point where plant.choked is true (the
        climb's stop_when="plant.choked")."""
        import numpy as np
        import pandas as pd

        if not step > 0.0:
            raise ValueError(f"step {step} must be positive")
        wall = clock.perf_counter()
        P = self.parts
        plant, loop, ref = P.plant, P.loop, P.ref
        plant.x = P.x0
        kappa, dt, sub = P.kappa, float(step), P.ref_substep
        v1, v2 = P.v1, P.v2
        s, theta = P.s0, P.theta0
        sig = ref.signals(s, kappa)
        ev = loop.evaluate(plant.x[:5], sig, theta)
        u = plant_inputs(ev)
        end = max(0, math.ceil(stop / dt - 1e-9))
        rows = end // record_every + 2
        data = np.empty((rows, len(COLUMNS) + 1))
        # t = 0: the plant has held no input yet (its outputs at initialisation
        # are computed with its start inputs, the trim), so it is not choked
        measured = plant.measure(P.trim.u)
        n = 0
        data[n] = _row(0.0, measured, u, ev, sig, kappa)
        n += 1
        events = []
        if stop_when_choked and measured["choked"]:
            events.append({"time": 0.0, "variable": "plant.choked", "stopped": True})
            end = 0
        k = 0
        advance_ref, advance_theta, evaluate = ref.advance, loop.advance, loop.evaluate
        while k < end:
            plant.step(u, dt)
            measured = plant.measure(u)
            s = advance_ref(s, kappa, dt, sub)
            sig = ref.signals(s, kappa)
            x5 = plant.x[:5]
            # the controller FMU: its outputs are recomputed from the inputs just set
            # (x, signals at t_k+1) before its doStep, which adapts from that evaluation
            ev = evaluate(x5, sig, theta)
            theta = advance_theta(theta, ev, dt, v1, v2)
            ev = evaluate(x5, sig, theta)
            k += 1
            # recorded at t_k: the plant's outputs (held inputs u over the step that
            # ended at t_k), the controller's new outputs; the plant's input columns
            # are their connection's value at t_k (as the master records them)
            u_new = plant_inputs(ev)
            if k % record_every == 0:
                data[n] = _row(k * dt, measured, u_new, ev, sig, kappa)
                n += 1
            if stop_when_choked and measured["choked"]:
                events.append({"time": k * dt, "variable": "plant.choked", "stopped": True})
                if k % record_every:
                    data[n] = _row(k * dt, measured, u_new, ev, sig, kappa)
                    n += 1
                break
            u = u_new
        frame = pd.DataFrame(data[:n], columns=("time",) + COLUMNS)
        frame["plant.choked"] = frame["plant.choked"] != 0.0
        frame.attrs["run"] = {"engine": "monolithic-sampled", "step": dt,
                              "wall_time_s": clock.perf_counter() - wall, "steps": k,
                              "end_time": k * dt}
        frame.attrs["events"] = events
        return frame


def plant_inputs(ev) -> tuple[float, float, float]:
    return (ev.Phi, ev.delta_c, ev.delta_e)


def _row(t, m, u, ev, sig, kappa):
    return (t, m["V"], m["h"], m["gamma"], m["theta"], m["alpha"], m["Q"], m["qbar"],
            m["Phi_ch"], float(m["choked"]), u[0], u[1], u[2], ev.Phi, ev.Phi_cmd,
            ev.V_tilde, ev.h_tilde, sig[0], sig[1], sig[3], sig[7], kappa)


# --- (b) one continuous system ------------------------------------------------------
class ContinuousLoop:
    """Monolithic reference (b): see the module docstring."""

    def __init__(self, values: dict[str, object] | None = None):
        P = self.parts = Parts(values)
        self.n_x, self.n_s = len(P.x0), len(P.s0)
        self.sizes = tuple(len(t) for t in P.theta0)
        self.evaluations = 0

    def initial_state(self) -> list[float]:
        P = self.parts
        z = list(P.x0) + list(P.s0)
        for t in P.theta0:
            z += list(t)
        return z

    def split(self, z):
        """(x, s, theta) from a state vector z (a list or an array)."""
        z = z.tolist() if hasattr(z, "tolist") else list(z)
        i, j = self.n_x, self.n_x + self.n_s
        x, s = tuple(z[:i]), tuple(z[i:j])
        theta = []
        for n in self.sizes:
            theta.append(tuple(z[j:j + n]))
            j += n
        return x, s, tuple(theta)

    def evaluate(self, z):
        """(x, s, theta, signals, law (3) evaluation) at state z."""
        x, s, theta = self.split(z)
        sig = self.parts.ref.signals(s, self.parts.kappa)
        return x, s, theta, sig, self.parts.loop.evaluate(x[:5], sig, theta)

    def rhs(self, t, z):
        self.evaluations += 1
        P = self.parts
        x, s, theta, sig, ev = self.evaluate(z)
        out = list(P.plant.vehicle.derivatives(x, plant_inputs(ev)))
        out += P.ref.rates(s, P.kappa)
        for r in P.loop.rates(ev, theta, P.v1, P.v2):
            out += r
        return out

    def tolerances(self, rtol: float):
        """atol per state: rtol times a scale of each state (chosen: its initial
        magnitude, floored at 1e-3 of its unit so that zero states, e.g. gamma,
        Q, get an absolute tolerance of rtol * 1e-3 rad)."""
        return [rtol * max(abs(v), 1e-3) for v in self.initial_state()]

    def run(self, stop: float, t_eval, method: str = "DOP853", rtol: float = 1e-10,
            max_step: float = math.inf):
        """Integrate from 0 to stop; return a DataFrame of COLUMNS at t_eval."""
        import numpy as np
        import pandas as pd
        from scipy.integrate import solve_ivp

        wall = clock.perf_counter()
        t_eval = np.asarray(t_eval, dtype=float)
        self.evaluations = 0
        sol = solve_ivp(self.rhs, (0.0, float(stop)), self.initial_state(), method=method,
                        t_eval=t_eval, rtol=rtol, atol=self.tolerances(rtol),
                        max_step=max_step)
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp ({method}) failed: {sol.message}")
        plant = self.parts.plant
        data = np.empty((len(sol.t), len(COLUMNS) + 1))
        for k, t in enumerate(sol.t):
            x, s, theta, sig, ev = self.evaluate(sol.y[:, k])
            u = plant_inputs(ev)
            plant.x = x
            data[k] = _row(t, plant.measure(u), u, ev, sig, self.parts.kappa)
        plant.x = self.parts.x0
        frame = pd.DataFrame(data, columns=("time",) + COLUMNS)
        frame["plant.choked"] = frame["plant.choked"] != 0.0
        frame.attrs["run"] = {"engine": f"monolithic-continuous-{method}", "rtol": rtol,
                              "wall_time_s": clock.perf_counter() - wall,
                              "rhs_evaluations": self.evaluations, "steps_accepted": None,
                              "end_time": float(sol.t[-1]) if len(sol.t) else 0.0}
        frame.attrs["events"] = []
        return frame


__all__ = ["SampledLoop", "ContinuousLoop", "Parts", "component_parameters", "fmu_defaults",
           "COLUMNS", "SIGNALS"]
