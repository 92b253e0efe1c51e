"""The vehicle as a time-stepped system: state, held inputs, measured outputs.

Shared by the plant's spec (hypersonic/components/plant.py: the plant FMU) and
the monolithic reference runs.
Outputs are computed from the state at the end of a step and the inputs held
over it, so none of them depends directly on the inputs of the same instant.

Hot path (docs/performance.md): `step` integrates eq. (1) through
`held_input_step`, which evaluates the equations of Vehicle.derivatives with
the held inputs' terms (deflection lift, drag and moment, the thrust
polynomial's Phi terms, the modal forcing) summed once per communication step,
without tuples between the stages:

* the rigid body (V, h, gamma, theta, Q) by classical RK4;
* each bending mode, e'' + 2 zeta omega e' + omega^2 e = N(x, e), by RK4 with an
  integrating factor (Lawson's RK4) about the static deflection of the
  substep's first stage: with N1 the forcing there and e_s = N1 / omega^2, the
  free dynamics of (e - e_s, e') are propagated exactly by exp(L tau)
  (modal_propagator), and RK4 integrates only the change of the forcing over
  the substep. Exact for a free or constantly forced mode, so the substep is
  not tied to omega_3 h (plain RK4 shrinks an oscillation's amplitude
  numerically by (omega h)^6 / 144 per step: at 10 ms, 0.012 for the third
  mode, more than half its physical decay zeta omega h = 0.022 per step).

The generic path (VehicleSystem.generic_step: integrate.advance of
Vehicle.derivatives, plain RK4) stays as the reference; tests/test_monolithic.py
holds the two to each other (rigid: rounding; flexible: against the generic
path at 0.1 ms substeps).
"""
from __future__ import annotations

import math

from .actuator import advance as actuator_advance
from .atmosphere import mach
from .atmosphere import qbar as dynamic_pressure
from .envelope import inside, inside_ordered
from ..integrate import advance, substeps
from .. import compiled
from . import atmosphere, plant_kernel
from .model import Vehicle
from ..params import perturbed
from .spline import functions as spline_functions
from .trim import Trim, trim

H_MAX = 0.01  # s, largest substep (chosen): see the note below
# With the modes propagated exactly, the substep is set by the rigid body and the
# modal forcing, which vary on the closed loop's time scales (1/k_Q = 0.2 s), not
# by the third mode's frequency: 10 ms takes half the derivative evaluations of
# plain RK4 at 5 ms and a fifth of those at 2 ms. tests/test_monolithic.py holds
# the modes to the generic RK4 at 0.1 ms on random disturbed draws, and the
# accuracy study's errors are the same at 2 ms and 10 ms to the digits it shows
# (docs/accuracy.md, "The plant's substep": `python -m orchestrator accuracy`).

# The real-valued outputs measure() gives besides the held inputs (the plant FMU's
# output ports, in this order).
MEASURED = ("V", "h", "gamma", "theta", "alpha", "Q", "qbar", "Mach",
            "eta1", "eta2", "eta3", "eta1_dot", "eta2_dot", "eta3_dot", "Phi_ch")


# The state x, in order (eq. 1: rigid body, then each bending mode and its rate).
STATE = ("V", "h", "gamma", "theta", "Q", "eta1", "eta1_dot", "eta2", "eta2_dot",
         "eta3", "eta3_dot")


def in_domain(x, qbar: float, limit: float) -> bool:
    """The model's domain, cheaply (once per step): V > 0, qbar > 0, every state,
    qbar and Phi_ch finite (a sum with a NaN or an infinity in it is not finite;
    an overflow of the sum only sends the caller to domain_problem)."""
    return x[0] > 0.0 and qbar > 0.0 and math.isfinite(sum(x) + qbar + limit)


def domain_problem(x, qbar: float, limit: float) -> str | None:
    """What puts (x, qbar, Phi_ch) outside the model's domain, or None: a state
    that is not finite, V <= 0 (the equations divide by V), qbar <= 0 or not
    finite, Phi_ch not finite."""
    for name, value in zip(STATE, x):
        if not math.isfinite(value):
            return f"state {name} = {value} is not finite"
    if not x[0] > 0.0:
        return f"velocity V = {x[0]:.6g} ft/s is not positive"
    if not (math.isfinite(qbar) and qbar > 0.0):
        return f"dynamic pressure qbar = {qbar:.6g} psf is not positive and finite"
    if not math.isfinite(limit):
        return f"Phi_ch = {limit} is not finite"
    return None


class VehicleSystem:
    """Vehicle state x, integrated over communication steps with held inputs."""

    def __init__(self, vehicle: Vehicle, x0, h_max: float = H_MAX, engine: str = "seed"):
        self.vehicle = vehicle
        self.x = tuple(float(v) for v in x0)
        self.h_max = h_max
        self.engine = engine
        # the step's kernel and Phi_ch: the Python ones until the process has run
        # long enough (hypersonic.compiled.due), then the compiled ones (the same
        # numbers to the last bit): a short run imports no numba
        self.phi_ch = spline_functions(engine, compiled=False)[0]
        self.kernel = _current(vehicle)   # (plant_kernel.held_step, coefficients for it)
        self._warmup = True
        if compiled.loaded(plant_kernel) or compiled.ready(plant_kernel):
            self.load_kernels()

    @classmethod
    def trimmed(cls, V: float, qbar: float, alpha: float, multipliers=None,
                flexible: bool = True, h_max: float = H_MAX,
                engine: str = "seed") -> tuple["VehicleSystem", Trim]:
        vehicle = Vehicle(perturbed(multipliers), flexible=flexible)
        t = trim(vehicle, V, qbar, alpha)
        return cls(vehicle, t.x, h_max, engine), t

    def step(self, u, dt: float) -> None:
        """Integrate over dt with the inputs u held (substeps <= h_max, held_input_step)."""
        if self._warmup and compiled.due():
            self.load_kernels()
        self.x = held_input_step(self.vehicle, self.x, u, dt, self.h_max, self.kernel)

    def actuated_step(self, phi: float, targets, positions, dt: float, omega: float,
                      rate: float) -> tuple[float, float]:
        """step() with the surfaces behind their actuators (hypersonic.vehicle.actuator):
        targets = the position-limited (delta_c, delta_e) commands held over dt,
        positions = the actuators' state at the start; returns it at the end.
        See actuated_step (the function)."""
        if self._warmup and compiled.due():
            self.load_kernels()
        self.x, positions = actuated_step(self.vehicle, self.x, phi, targets, positions, dt,
                                          self.h_max, omega, rate, self.kernel)
        return positions

    def load_kernels(self) -> None:
        """Step with the compiled kernels from now on (if they compile: else the
        Python ones, after one warning line; hypersonic.compiled)."""
        self._warmup = False
        compiled.load(plant_kernel)
        self.kernel = _current(self.vehicle)
        self.phi_ch = spline_functions(self.engine)[0]

    def choking_limit(self) -> float:
        """Phi_ch(alpha, qbar, V) at the current state (as measure() computes it)."""
        x = self.x
        return self.phi_ch(x[3] - x[2], dynamic_pressure(x[1], x[0]), x[0])

    def generic_step(self, u, dt: float) -> None:
        """step() through integrate.advance and Vehicle.derivatives (the reference)."""
        f = self.vehicle.derivatives
        self.x = advance(lambda x: f(x, u), self.x, dt, self.h_max)

    def measure(self, u) -> dict[str, float | bool]:
        """Outputs at the current state with inputs u held (see module doc): MEASURED,
        the held inputs, choked and in_envelope by name."""
        values = dict(zip(MEASURED, self.measured(u)))
        values.update(Phi=u[0], delta_c=u[1], delta_e=u[2])
        values["choked"] = u[0] >= values["Phi_ch"]
        values["in_envelope"] = inside(values)
        return values

    def measured(self, u) -> tuple:
        """MEASURED at the current state, then (choked, in_envelope), with inputs u held:
        measure()'s values as a tuple (the plant's hot path builds no dict)."""
        x = self.x
        V, h, gamma, theta = x[0], x[1], x[2], x[3]
        qbar, alpha = dynamic_pressure(h, V), theta - gamma  # as Vehicle.forces computes them
        m = mach(V, h)
        limit = self.phi_ch(alpha, qbar, V)
        return (V, h, gamma, theta, alpha, x[4], qbar, m, x[5], x[7], x[9], x[6], x[8], x[10],
                limit, u[0] >= limit,
                inside_ordered((V, h, gamma, theta, x[4], u[0], u[1], u[2], alpha, qbar, m)))


def held_input_step(v: Vehicle, x, u, dt: float, h_max: float,
                    kernel=None) -> tuple[float, ...]:
    """x after dt of eq. (1) with u held, substeps(dt, h_max) equal substeps: RK4
    for the rigid body; for the bending modes RK4 with an integrating factor about
    their static deflection (module docstring).

    The equations of Vehicle.forces/derivatives (model.py), regrouped: with
    u = (Phi, dc, de) fixed, CT_Phi(a) Phi + CT(a) is one cubic in a, and the
    deflection terms of C_L, C_M, C_D and N_i are constants. The integrator is
    the kernel plant_kernel.held_step (compiled or not: hypersonic.compiled);
    kernel: (that function, coefficients(v) for it) when the caller keeps them."""
    n = substeps(dt, h_max)
    step, c = kernel or _current(v)
    x = tuple(x)
    end = step(c, x, u[0], u[1], u[2], dt / n, n, v.flexible)
    if not math.isfinite(end[0] + end[1] + end[2] + end[3] + end[4]):
        return explained_step(c, x, u, dt / n, n, v.flexible)
    return end


def explained_step(c, x, u, h: float, n: int, flexible: bool) -> tuple[float, ...]:
    """The step again by the Python kernel, when the compiled one ended it with a
    rigid-body state that is not finite: Python's math raises where the compiled
    code only carries an inf or NaN on (OverflowError in exp, ValueError, ...),
    so the caller reports the same error whichever ran (or, if Python's run
    ends the same, gets its not-finite state)."""
    step = compiled.python(plant_kernel.held_step)
    return step(tuple(map(float, c)), x, u[0], u[1], u[2], h, n, flexible)


def coefficients(v: Vehicle, step=None):
    """v's coefficients as `step` (plant_kernel.held_step, compiled or not; default:
    the module's now) takes them: its COEFFICIENTS, then the atmosphere's constants.
    Checks each mode's damping (modal_propagator)."""
    if v.flexible:
        for omega, zeta in ((v.omega1, v.zeta1), (v.omega2, v.zeta2), (v.omega3, v.zeta3)):
            modal_propagator(omega, zeta, 0.0)
    return compiled.pack(step or plant_kernel.held_step,
                         [getattr(v, name) for name in plant_kernel.COEFFICIENTS]
                         + [getattr(atmosphere, name) for name in plant_kernel.ATMOSPHERE])


def _current(v: Vehicle):
    """(the module's kernel now, v's coefficients for it)."""
    step = plant_kernel.held_step
    return step, coefficients(v, step)


def actuated_step(v: Vehicle, x, phi: float, targets, positions, dt: float, h_max: float,
                  omega: float, rate: float, kernel=None):
    """(x, actuator positions) after dt of eq. (1) with Phi and the surface commands
    `targets` held: over each of substeps(dt, h_max) equal sub-intervals the
    actuators are integrated exactly (hypersonic.vehicle.actuator.advance) and the vehicle
    takes one held_input_step with each deflection held at its exact mean over the
    sub-interval (docs/actuators.md measures the error of this)."""
    n = substeps(dt, h_max)
    h = dt / n
    (tc, te), (dc, de) = targets, positions
    kernel = kernel or _current(v)
    for _ in range(n):
        dc, mc = actuator_advance(dc, tc, h, omega, rate)
        de, me = actuator_advance(de, te, h, omega, rate)
        x = held_input_step(v, x, (phi, mc, me), h, h, kernel)
    return x, (dc, de)


def modal_propagator(omega: float, zeta: float, tau: float) -> tuple[float, float, float, float]:
    """exp(L tau) of a bending mode's free dynamics e' = d, d' = -omega^2 e - 2 zeta omega d
    (underdamped: 0 <= zeta < 1), row-major."""
    if not 0.0 <= zeta < 1.0:
        raise ValueError(f"modal damping zeta = {zeta} must be in [0, 1)")
    sigma, wd = zeta * omega, omega * math.sqrt(1.0 - zeta * zeta)
    ex, c, s = math.exp(-sigma * tau), math.cos(wd * tau), math.sin(wd * tau)
    return (ex * (c + sigma / wd * s), ex * s / wd, -ex * omega * omega / wd * s,
            ex * (c - sigma / wd * s))
