"""The one parameter table of the project: every number with its source.

Units: feet, slugs, pounds-force, seconds, radians, degrees Rankine. Values are
per unit span where the source gives them so (the model is two-dimensional).

Sources (keys used in the table):

- ``seed``: Serrani, Zinnecker, Fiorentini, Bolender, Doman, "Integrated Adaptive
  Guidance and Control of Constrained Nonlinear Air-breathing Hypersonic Vehicle
  Models" (the seed paper), Table I and Section V.
- ``parker2007``: Parker, Serrani, Yurkovich, Bolender, Doman, "Control-Oriented
  Modeling of an Air-Breathing Hypersonic Vehicle", JGCD 30(3), 2007, as typed
  into public code (ModelParams.m of adam-yarrow/ECEN5738-Project and
  Hypersonics_linearization.m of unm-hscl/vigsiv-CSS-L-STOC-ECF; two of three
  sources agree on every value), see shared/reference/vehicle-data.md.
- ``derived``: computed here from published numbers (the derivation is given).
- ``quoted``: widely quoted for this vehicle, but no readable primary source could
  be checked.
- ``chosen``: not published anywhere we could read; chosen by us, with the reason.
- ``ussa1976``: U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562).
- ``textbook``: standard constants (e.g. Anderson, Modern Compressible Flow).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Param:
    value: float
    unit: str
    source: str
    note: str = ""

    @property
    def chosen(self) -> bool:
        return self.source == "chosen"


P = Param

# Parker 2007 thrust fit T = sum_k (b_{2k+1} Phi + b_{2k+2}) alpha^(3-k) in lbf/ft,
# fitted at h = 85000 ft, V = 7702.08 ft/s, i.e. qbar = 2000 psf.
_B = {
    "b1": -3.7693e5, "b2": -3.7225e4, "b3": 2.6814e4, "b4": -1.7277e4,
    "b5": 3.5542e4, "b6": -2.4216e3, "b7": 6.3785e3, "b8": -1.0090e2,
}
_QS_PARKER = 2000.0 * 17.0  # qbar * S at Parker's fit point [lbf/ft]

TABLE: dict[str, Param] = {
    # --- vehicle -----------------------------------------------------------
    "m": P(300.0, "slug/ft", "parker2007", "mass per unit span"),
    "Iyy": P(5.0e5, "slug*ft^2/ft", "parker2007",
             "one public source has 5e4, another 5; 5e5 is Parker's"),
    "S": P(17.0, "ft^2/ft", "parker2007", "reference area per unit span"),
    "cbar": P(17.0, "ft", "parker2007", "mean aerodynamic chord"),
    "zT": P(8.36, "ft", "parker2007", "thrust moment arm"),
    "g": P(32.17, "ft/s^2", "parker2007"),
    # --- exponential dynamic-pressure law (seed Sec. II) --------------------
    "rho0": P(6.7429e-5, "slug/ft^3", "parker2007"),
    "h0": P(85000.0, "ft", "parker2007"),
    "hs": P(21358.8, "ft", "parker2007"),
    # --- aerodynamics (angles in rad) ---------------------------------------
    "CL_a": P(4.6773, "1/rad", "parker2007"),
    "CL_0": P(-1.8714e-2, "1", "parker2007"),
    "CL_de": P(0.76224, "1/rad", "parker2007"),
    "CD_a2": P(5.8224, "1/rad^2", "parker2007"),
    "CD_a": P(-4.5315e-2, "1/rad", "parker2007"),
    "CD_0": P(1.0131e-2, "1", "parker2007"),
    "CD_de2": P(0.81993, "1/rad^2", "parker2007"),
    "CD_de": P(2.7699e-4, "1/rad", "parker2007"),
    "CM_a2": P(6.2926, "1/rad^2", "parker2007"),
    "CM_a": P(2.1335, "1/rad", "parker2007"),
    "CM_0": P(0.18979, "1", "parker2007",
              "one public source has -0.18979; + lets the elevator alone trim "
              "Parker's rigid vehicle at alpha = 2 deg (lift and moment balance "
              "within 2%), - does not"),
    "CM_de": P(-1.2897, "1/rad", "parker2007"),
    # Canard of the canard-equipped vehicle (Fiorentini et al., JGCD 32(2),
    # 2009): numbers not readable anywhere, so chosen. A canard ahead of the
    # centre of gravity: positive lift and nose-up moment, smaller than the
    # elevator's lift; the arm CM/CL*cbar = 24 ft forward (the elevator's is
    # 28.8 ft aft). The canard/elevator matrix [[CL_de, CL_dc], [CM_de, CM_dc]]
    # then has determinant 0.86 and condition number about 3.
    "CL_dc": P(0.35, "1/rad", "chosen", "canard lift, see the comment above"),
    "CM_dc": P(0.50, "1/rad", "chosen", "canard moment, see the comment above"),
    "CD_dc2": P(0.35, "1/rad^2", "chosen",
                "canard drag, in proportion to the elevator's by area"),
    "CD_dc": P(0.0, "1/rad", "chosen", "symmetric canard section"),
}

# Thrust coefficients in the seed's form T = qbar S [CT_Phi(alpha) Phi + CT(alpha)]:
# each Parker b_i divided by qbar S at Parker's fit point (derived, not published).
for _k, _name in enumerate(("CT_Phi_a3", "CT_a3", "CT_Phi_a2", "CT_a2",
                            "CT_Phi_a", "CT_a", "CT_Phi_0", "CT_0")):
    _b = _B[f"b{_k + 1}"]
    TABLE[_name] = P(_b / _QS_PARKER, "1/rad^n", "derived",
                     f"Parker's b{_k + 1} = {_b:g} lbf/ft divided by qbar S = "
                     f"{_QS_PARKER:g} lbf/ft at his fit point (qbar = 2000 psf)")

# --- flexible modes ----------------------------------------------------------
# Frequencies and damping: quoted widely for this vehicle (Bolender & Doman's
# model), not confirmed from a primary source. Coupling coefficients: not found
# anywhere, chosen so that (i) the static deflections at the trim points of the
# paper's climb are small (|eta_i| well below 1 ft*sqrt(slug)), (ii) the bending
# modes change the trim lift and moment by a few percent, as in Parker 2007,
# where they are a perturbation, and (iii) higher modes are excited less.
# Generalised coordinates eta_i in ft*sqrt(slug/ft) (mass-normalised modes,
# written "eta" in the units below);
# N_i = qbar S [N_i^a2 a^2 + N_i^a a + N_i^0 + N_i^dc dc + N_i^de de + N_i^eta eta_i].
TABLE.update({
    "omega1": P(21.17, "rad/s", "quoted"),
    "omega2": P(53.92, "rad/s", "quoted"),
    "omega3": P(109.1, "rad/s", "quoted"),
    "zeta1": P(0.02, "1", "quoted"),
    "zeta2": P(0.02, "1", "quoted"),
    "zeta3": P(0.02, "1", "quoted"),
})
for _i, (_a2, _a, _0, _dc, _de, _cl, _cm) in enumerate(
        # N^a2,  N^a,   N^0,    N^dc,   N^de,   CL^eta,  CM^eta   (all chosen)
        [(0.50, 0.20, 0.0060, 0.010, 0.030, 0.0060, 0.0040),
         (0.40, 0.15, 0.0040, 0.008, 0.020, 0.0040, -0.0030),
         (0.30, 0.10, 0.0030, 0.006, 0.015, 0.0020, 0.0015)], start=1):
    TABLE.update({
        f"N{_i}_a2": P(_a2, "eta/slug/rad^2", "chosen", "see flexible modes"),
        f"N{_i}_a": P(_a, "eta/slug/rad", "chosen", "see flexible modes"),
        f"N{_i}_0": P(_0, "eta/slug", "chosen", "see flexible modes"),
        f"N{_i}_dc": P(_dc, "eta/slug/rad", "chosen", "see flexible modes"),
        f"N{_i}_de": P(_de, "eta/slug/rad", "chosen", "see flexible modes"),
        f"N{_i}_eta": P(-1.0e-4, "ft/slug", "chosen",
                        "aerodynamic stiffness: qbar S N^eta is under 1% of omega^2"),
        f"CL_eta{_i}": P(_cl, "1/eta", "chosen", "see flexible modes"),
        f"CM_eta{_i}": P(_cm, "1/eta", "chosen", "see flexible modes"),
    })

# --- admissible ranges, seed Table I -----------------------------------------
ENVELOPE: dict[str, tuple[float, float, str]] = {
    "V": (7500.0, 11000.0, "ft/s"),
    "h": (85000.0, 135000.0, "ft"),
    "gamma": (-3.0 * DEG, 3.0 * DEG, "rad"),
    "theta": (-5.0 * DEG, 5.0 * DEG, "rad"),
    "Q": (-10.0 * DEG, 10.0 * DEG, "rad/s"),
    "Phi": (0.05, 1.5, "1"),
    "delta_c": (-20.0 * DEG, 20.0 * DEG, "rad"),
    "delta_e": (-20.0 * DEG, 20.0 * DEG, "rad"),
    "alpha": (-5.0 * DEG, 5.0 * DEG, "rad"),
    "qbar": (182.5, 2200.0, "lbf/ft^2"),
    "Mach": (6.0, 12.0, "1"),
}
PHI_0, PHI_1 = ENVELOPE["Phi"][0], ENVELOPE["Phi"][1]

# v1's step rule (chosen, not in the seed; docs/guidance.md, section 6b): a step of
# the tuning input v1 may cover at most this fraction of the distance of law (3)'s
# Phi to Phi_0 and to Phi_ch, the fraction-to-the-boundary rule of interior-point
# methods (Waechter & Biegler, Math. Program. 106, 2006, eq. 15). Applied by the
# guidance (hypersonic.laws.guidance) and by the controller (components.controller);
# the largest admissible share of v1 is found by V1_SCALE_HALVINGS bisection halvings
# (chosen: 2^-40 of v1, below any effect on Phi).
V1_BOUNDARY_FRACTION = 0.5
V1_SCALE_HALVINGS = 40

# --- surface actuators (beyond the seed: its conclusion names rate limits as
# future work, and no source we have gives numbers for this vehicle) -----------
# Position limit: Table I (ENVELOPE above), the same +-20 deg for both surfaces.
# Rate limit, chosen: 20 deg/s. It is about twice the largest commanded rate of
# the seed's guided climb (the canard, 9.6 deg/s at 142.5 s), so the seed's climb
# does not meet it, and a manoeuvre that asks for faster surfaces does.
# Bandwidth, chosen: 30 rad/s, a first-order lag above the first bending mode
# (21.17 rad/s) and well above the inner loop's fastest pole (k_Q = 5 1/s), so
# the lag's phase at the loop's crossover stays a few degrees.
DELTA_MAX = ENVELOPE["delta_c"][1]      # rad, both surfaces (Table I)
DELTA_RATE_MAX = 20.0 * DEG             # rad/s, chosen (see above)
ACTUATOR_BANDWIDTH = 30.0               # rad/s, chosen (see above)

# Coefficient groups: the robustness studies scale each group by a multiplier so
# that a run's "true" vehicle differs from the nominal one.
GROUPS: dict[str, tuple[str, ...]] = {
    "mass": ("m",),
    "inertia": ("Iyy",),
    "thrust": tuple(k for k in TABLE if k.startswith("CT_")),
    "lift": ("CL_a", "CL_0", "CL_de", "CL_dc"),
    "drag": ("CD_a2", "CD_a", "CD_0"),
    "surface_drag": ("CD_de2", "CD_de", "CD_dc2", "CD_dc"),
    "moment": ("CM_a2", "CM_a", "CM_0", "CM_de", "CM_dc"),
    "flex": tuple(k for k in TABLE if k.startswith(("N1_", "N2_", "N3_", "CL_eta", "CM_eta"))),
}


# Coefficients that are uncertain one by one (the seed, Sec. II: "all the
# coefficients of the control design model and all vehicle parameters"): the
# vehicle's mass, inertia and geometry, and every lift, drag, moment and thrust
# coefficient. The plant declares a multiplier k_<name> for each (on top of its
# group's k_<group>); the bending couplings are scaled by the flex group only.
COEFFICIENTS: tuple[str, ...] = (
    ("m", "Iyy", "S", "cbar", "zT")
    + tuple(k for k in TABLE if k.startswith(("CL_", "CD_", "CM_", "CT_"))
            and not k.startswith(("CL_eta", "CM_eta"))))


# The seed's control-oriented drag is D = qbar S C_D^alpha(alpha) (the force
# approximations after its eq. 1): its design model (2) has no deflection in
# Psi_1. Parker's deflection drag is kept in the table; the plant adds it only
# when its surface_drag multiplier is raised from this default of 0.
DEFAULT_MULTIPLIERS: dict[str, float] = {"surface_drag": 0.0}


def value(name: str) -> float:
    return TABLE[name].value


def nominal() -> dict[str, float]:
    """Every coefficient's nominal value, by name."""
    return {k: p.value for k, p in TABLE.items()}


def perturbed(multipliers: dict[str, float] | None = None) -> dict[str, float]:
    """Table values with each group, and each coefficient, scaled by its multiplier.

    A key is a group of GROUPS (it scales every coefficient of the group) or a
    name of COEFFICIENTS (it scales that coefficient alone); a coefficient
    named with its group is scaled by both. Groups not named take their
    DEFAULT_MULTIPLIERS value (1 for most), coefficients 1."""
    multipliers = {**DEFAULT_MULTIPLIERS, **(multipliers or {})}
    unknown = set(multipliers) - set(GROUPS) - set(COEFFICIENTS)
    if unknown:
        raise KeyError(f"unknown coefficient group(s) or coefficient(s) {sorted(unknown)}; "
                       f"known groups: {sorted(GROUPS)}, coefficients: {list(COEFFICIENTS)}")
    values = nominal()
    for key, factor in multipliers.items():
        for name in GROUPS.get(key, (key,)):
            values[name] *= factor
    return values


# --- engine (thermal choking) ---
# Scramjet of hypersonic.vehicle.choking (after Bolender & Doman as the seed describes it):
# forebody oblique shock, isentropic diffuser, constant-area Rayleigh combustor.
# Calibration of the two chosen numbers (A2_A1, eta_c): the trimmed vehicle needs
# Phi ~ 0.1 on the seed's climb (qbar = 1800 psf, alpha = 2 deg); a Phi margin
# of ~0.4 gives (dT/dPhi) 0.4 / m ~ 9 ft/s^2, so the 9000 -> 10500 ft/s climb
# takes ~200 s as the seed's Fig. 4 suggests. Hence the target Phi_ch(2 deg,
# 1800 psf, 9000 ft/s) in 0.45..0.6, rising with Mach, falling with alpha, and
# a started inlet (supersonic combustor entry, Phi_ch > 0) over all of Table I.
# (This is the "seed" engine; ENGINES below adds one re-derived without the climb.)
# The binding corner is V = 7500 ft/s, qbar = 182.5 psf (h ~ 135,000 ft, warm
# air, M0 ~ 7.2), alpha = 5 deg: A2_A1 = 0.040 leaves combustor-entry Mach 1.36
# and Phi_ch ~ 0.05 there; a stronger contraction unstarts the inlet at that
# corner, a weaker one (or eta_c < 1) puts Phi_ch(9000 ft/s) above 0.6.
TABLE.update({
    "tau1": P(6.2 * DEG, "rad", "quoted",
              "lower forebody ramp angle, the value usually quoted for this vehicle"),
    "A2_A1": P(0.040, "1", "chosen",
               "isentropic diffuser area ratio (combustor entry / inlet); "
               "calibrated, see the engine block comment"),
    "eta_c": P(1.0, "1", "chosen",
               "combustion efficiency: complete heat release, its upper bound; "
               "calibrated, see the engine block comment"),
    "f_st": P(0.0291, "1", "quoted",
              "stoichiometric hydrogen-air fuel-to-air mass ratio (textbook "
              "stoichiometry 2 H2 + O2 + 3.76 N2 gives 0.0292)"),
    "H_f": P(51500.0 * 778.169 * 32.174, "ft*lbf/slug", "quoted",
             "hydrogen heating value 51,500 BTU/lb; derived conversion with "
             "1 BTU = 778.169 ft*lbf and 32.174 lbm/slug"),
    "gamma_air": P(1.4, "1", "textbook", "ratio of specific heats of air"),
    "R_air": P(1716.49, "ft*lbf/(slug*R)", "textbook",
               "gas constant of air (USSA 1976: 287.053 J/(kg K))"),
})


# --- engine variants (hypersonic.vehicle.choking, one spline JSON each: hypersonic.vehicle.spline) ---
# "seed": the numbers above (A2_A1 = 0.040, eta_c = 1.0), calibrated on the seed's
# climb with the seed's drag (see the engine block comment); the seed's climb and
# every default use it.
# "parker": re-derived from engine-design reasoning that does not use the climb
# (docs/vehicle.md, section 2), for Parker's vehicle with deflection drag:
# - eta_c = 0.90: a combustion efficiency below 1 (mixing-limited supersonic
#   hydrogen combustion never releases all the heat in a short combustor); 0.9 is
#   the value textbook scramjet cycle analyses use for the burner (Heiser & Pratt,
#   Hypersonic Airbreathing Propulsion, AIAA 1994, their reference cycle; Smart,
#   "Scramjet Inlets", RTO-EN-AVT-185, 2010, keeps eta_c as a cycle parameter).
#   Chosen: the value is typical, not this vehicle's (none is published).
# - A2_A1 = 0.0397: the strongest diffuser contraction (more compression, more
#   cycle efficiency: Heiser & Pratt's argument for high burner-entry temperature)
#   with which the engine still works everywhere in the seed's Table I: Phi_ch >=
#   Phi_0 = 0.05 at the worst point of Table I (V = 7500 ft/s, qbar = 182.5 psf,
#   alpha = 5 deg, where the flow has the least energy), with eta_c = 0.9. Checked
#   against the burner-entry temperature rule (T2 at most ~1440 K = 2592 R to
#   limit dissociation, Heiser & Pratt): at Parker's design point (h = 85,000 ft,
#   M 7.85, alpha 1.5153 deg) T2 = 2492 R, T2/T0 = 6.22. The 1440 K rule alone
#   would allow A2_A1 = 0.0366, which unstarts the inlet at that Table I corner.
ENGINES: dict[str, dict[str, Param]] = {
    "seed": {"A2_A1": TABLE["A2_A1"], "eta_c": TABLE["eta_c"]},
    "parker": {
        "A2_A1": P(0.0397, "1", "chosen",
                   "smallest diffuser area ratio with Phi_ch >= Phi_0 over Table I at "
                   "eta_c = 0.9 (docs/vehicle.md, section 2)"),
        "eta_c": P(0.90, "1", "chosen",
                   "typical scramjet combustion efficiency of textbook cycle analyses "
                   "(Heiser & Pratt 1994)"),
    },
}
ENGINE_NAMES = tuple(ENGINES)   # the plant's and guidance's Integer parameter `engine` indexes it


def engine(name: str = "seed") -> dict[str, float]:
    """{A2_A1, eta_c} of the named engine variant; KeyError naming the known ones."""
    try:
        return {k: p.value for k, p in ENGINES[name].items()}
    except KeyError:
        raise KeyError(f"unknown engine {name!r}; known: {', '.join(ENGINE_NAMES)}") from None
