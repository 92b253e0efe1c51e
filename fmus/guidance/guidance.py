"""Guidance FMU, fixed-kappa mode: the seed's reference without adaptive guidance.

A thin adapter over hypersonic.reference.Reference: the prefilter (6) with
kappa = kappa_star held constant, the alpha_ref second-order filter of the step
alpha0_star -> alpha_star, and h_ref from the constant-qbar law through a
third-order command filter (why: hypersonic/reference.py). The tuning inputs
v1, v2 of the controller (eq. 11) are zero in this mode. All outputs are
states (no inputs, no direct feedthrough). The adaptive mode (fixed_kappa =
false, eqs. 7-11) is not in this FMU yet: it refuses to initialise.
"""
import math

from hypersonic.design_model import THETA1, THETA2
from hypersonic.fmu.ports import Port
from hypersonic.fmu.slave import FmuError, PortSlave
from hypersonic.params import ENVELOPE
from hypersonic.reference import SIGNALS, Reference

DEG = math.pi / 180.0
UNITS = {"V_ref": "ft/s", "V_ref_dot": "ft/s2", "V_ref_ddot": "ft/s3",
         "h_ref": "ft", "h_ref_dot": "ft/s", "h_ref_ddot": "ft/s2", "h_ref_dddot": "ft/s3",
         "alpha_ref": "rad", "alpha_ref_dot": "rad/s", "alpha_ref_ddot": "rad/s2"}
V_UNITS = ("ft2/(slug.s)", "ft2/(slug.s)")
# Defaults: the seed's Sec. V climb (9000 -> 10500 ft/s at 1800 psf, alpha 2 deg,
# kappa_star = 75). Filter constants chosen, see docs/controller.md: omega_h = 0.5
# rad/s keeps the direct-lift demand of gamma_ref_dot small (the canard moves by
# under 2 deg on the kappa = 0.02 climb; gamma is steered by lift at constant
# alpha); alpha filter 1 rad/s, damping 0.9 (no alpha step on the seed's climb,
# so these only shape other scenarios).
V0, V_INF, QBAR, ALPHA = 9000.0, 10500.0, 1800.0, 2.0 * DEG
OMEGA_H, OMEGA_A, ZETA_A, SUBSTEP = 0.5, 1.0, 0.9, 0.05


def _range(name):
    return ENVELOPE[name][0], ENVELOPE[name][1]


def _ports():
    ports = [Port(n, "output", unit=UNITS[n], depends_on=()) for n in SIGNALS]
    ports.append(Port("h_ref_law", "output", unit="ft", depends_on=(),
                      description="the seed's constant-qbar altitude at V_ref (filter input)"))
    ports.append(Port("kappa", "output", unit="1/s", depends_on=(),
                      description="prefilter gain of eq. (6)"))
    for i, names in enumerate((THETA1, THETA2)):
        ports += [Port(f"v{i + 1}_{n}", "output", depends_on=(),
                       unit="ft/s3" if n == "g" else V_UNITS[i],
                       description=f"tuning input v{i + 1} of eq. (11); zero with fixed kappa")
                  for n in names]
    v_lo, v_hi = _range("V")
    a_lo, a_hi = _range("alpha")
    ports += [
        Port("V0_star", "parameter", unit="ft/s", start=V0, min=v_lo, max=v_hi),
        Port("Vinf_star", "parameter", unit="ft/s", start=V_INF, min=v_lo, max=v_hi),
        Port("qbar_star", "parameter", unit="lbf/ft2", start=QBAR, min=_range("qbar")[0],
             max=_range("qbar")[1]),
        Port("alpha0_star", "parameter", unit="rad", start=ALPHA, min=a_lo, max=a_hi),
        Port("alpha_star", "parameter", unit="rad", start=ALPHA, min=a_lo, max=a_hi),
        Port("kappa_star", "parameter", unit="1/s", start=75.0, min=0.0,
             description="prefilter gain (held fixed when fixed_kappa)"),
        Port("fixed_kappa", "parameter", type="Boolean", start=True,
             description="true: kappa = kappa_star, no adaptive guidance"),
        Port("omega_alpha", "parameter", unit="rad/s", start=OMEGA_A, min=1e-3,
             description="alpha_ref filter natural frequency"),
        Port("zeta_alpha", "parameter", unit="1", start=ZETA_A, min=1e-3,
             description="alpha_ref filter damping"),
        Port("omega_h", "parameter", unit="rad/s", start=OMEGA_H, min=1e-3,
             description="h_ref command filter: triple pole at -omega_h"),
        Port("substep", "parameter", unit="s", start=SUBSTEP, min=1e-5, max=1.0,
             description="largest RK4 substep of the reference filters"),
    ]
    return tuple(ports)


class Guidance(PortSlave):
    author = "hypersonic-guidance"
    description = "Reference generator and guidance (Serrani et al., eq. 6; fixed-kappa mode)"
    PORTS = _ports()
    state_names = ("state",)

    def setup(self):
        if not self.fixed_kappa:
            raise FmuError("fixed_kappa = false (adaptive guidance, eqs. 7-11) is not "
                           "implemented in this FMU yet; set fixed_kappa = true")
        self.ref = Reference(self.Vinf_star, self.qbar_star, self.alpha_star,
                             self.omega_h, self.omega_alpha, self.zeta_alpha)
        self.state = self.ref.initial_state(self.V0_star, self.alpha0_star)
        self.kappa = self.kappa_star
        # v1, v2 are identically zero in this mode: their start values (0) stay.

    def compute_outputs(self):
        d = self.__dict__
        for name, value in zip(SIGNALS, self.ref.signals(self.state, self.kappa)):
            d[name] = value
        self.h_ref_law = self.ref.h_command(self.state[0])

    def step(self, t, dt):
        self.state = self.ref.advance(self.state, self.kappa, dt, self.substep)
        self.compute_outputs()
