"""Proposition 4.1 of the seed, claim by claim, measured on one run's record.

measure(frame, parameters, multipliers) -> list[Row]: every claim (trajectories
bounded, the tracking errors -> 0 and how fast, V_ref -> V_inf, kappa -> kappa*,
rho > 0 and rho -> 0, Phi_0 < Phi < Phi_ch, the proof's Lyapunov function not
increasing) on a guided climb's frame, its thresholds from the paper's claims or
the stated arguments (docs/guidance.md, section 6c). lyapunov(...) gives the
proof's W + J along the run by term. No run happens here: studies.proposition
runs the climbs and tables them, studies.sweep measures each campaign sample
with measure() (`sweep --proposition`).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from hypersonic.laws import controller as law
from hypersonic.laws.design_model import THETA1, THETA2, THETA3, theta_true
from hypersonic.laws.guidance import GuidanceParams
from hypersonic.params import ENVELOPE, PHI_0, perturbed, value
from hypersonic.scenario import SEED

DEG = math.pi / 180.0
TAIL = 100.0          # s: "the last 100 s" (the measure)
RATIO = 0.1           # the threshold: max |e| over the tail <= 10% of its peak
DEFAULT_STOP = 300.0  # the climb's own default stop (studies.parameter_sets.GUIDED_STOP)
BINS = 10             # the decay fits use the largest |e| in each of 10 bins of the tail

RIGID = ("V", "h", "gamma", "theta", "Q", "alpha", "qbar", "Mach")
INPUTS = ("Phi", "delta_c", "delta_e")
ERRORS = {"V": "controller.V_tilde", "h": "controller.h_tilde",
          "gamma": "controller.gamma_tilde", "theta": "controller.theta_tilde",
          "Q": "controller.Q_tilde", "alpha": None}   # alpha~ = alpha - alpha_ref
# Units shown for the Table I ranges (value in the frame's unit times 1/scale).
SHOWN = {"V": ("ft/s", 1.0), "h": ("ft", 1.0), "gamma": ("deg", DEG), "theta": ("deg", DEG),
         "Q": ("deg/s", DEG), "alpha": ("deg", DEG), "qbar": ("psf", 1.0), "Mach": ("", 1.0),
         "Phi": ("", 1.0), "delta_c": ("deg", DEG), "delta_e": ("deg", DEG)}


# The claims' keys, in the table's order (measure() returns its rows so).
KEYS = (tuple(f"bounded_{n}" for n in RIGID + INPUTS)
        + ("bounded_theta1", "bounded_theta2", "bounded_theta3", "bounded_flex",
           "bounded_V_ref", "bounded_kappa", "bounded_rho", "phi_above_phi0", "phi_below_phi_ch")
        + tuple(k for n in ERRORS for k in (f"error_{n}", f"decay_{n}"))
        + ("error_flex", "V_ref_limit", "kappa_limit", "rho_positive", "rho_limit", "rho_rate",
           "lyapunov_rise", "lyapunov_dissipation", "lyapunov_sublevel"))


@dataclass
class Row:
    """One claim measured on one run: value (a number) against its threshold."""
    key: str
    claim: str
    how: str
    threshold: str
    value: float
    passed: bool
    shown: str          # the value as the table shows it

    def as_dict(self) -> dict:
        return asdict(self)


# --- the parameters the runs used ------------------------------------------------------
def _settings(parameters: dict):
    """(Gamma scales, gains, sigma1, sigma2, Theta widths, eps, kappa_star, kappa_max,
    V0, V_inf) of a run, from its SSP parameters with the FMUs' defaults."""
    get = lambda key, default: float(parameters.get(key, default))  # noqa: E731
    scales = tuple(get(f"controller.Gamma{i + 1}", law.DEFAULT_GAMMA_SCALES[i]) for i in range(3))
    gains = law.Gains(*(get(f"controller.{k}", getattr(law.DEFAULT_GAINS, k))
                        for k in law.Gains._fields))
    kappa_star = get("guidance.kappa_star", SEED.kappa_star)
    p = GuidanceParams(kappa_star=kappa_star)
    sigma1 = get("guidance.sigma1", p.sigma1)
    sigma2 = get("guidance.sigma2", p.sigma2)
    widths = tuple(get(f"controller.Theta{i + 1}_width", law.DEFAULT_WIDTH) for i in range(3))
    eps = get("controller.Theta_eps", law.DEFAULT_EPS)
    kappa_max = get("guidance.kappa_max", 0.0) or p.kappa_max
    return dict(scales=scales, gains=gains, sigma=(sigma1, sigma2), widths=widths, eps=eps,
                kappa_star=kappa_star, kappa_max=kappa_max,
                V0=get("guidance.V0_star", SEED.V0), Vinf=get("guidance.Vinf_star", SEED.V_inf))


# --- the proof's Lyapunov function ----------------------------------------------------
def weights(parameters: dict | None = None) -> dict[str, float]:
    """The weights of W (docs/guidance.md, section 6c: what each is and why).

    sigma1, sigma2: forced by the guidance's tuning inputs v_i = Gamma_i l_i rho /
    sigma_i, the only weights for which the cross terms rho l_i^T theta_i~ of
    J_dot cancel. sigma3 = g3 / g1: the principle behind sigma2 = g2 / g1 (equal
    relative parameter errors weigh equally; v3 = 0, so the proof leaves it free).
    s_h, s_theta: half the largest weight for which the cascades (h~, gamma~) and
    (theta~, Q~) of the error dynamics (5) have a negative definite derivative:
    s_h V_inf^2 < 4 k_h k_gamma sigma2 and s_theta < 4 k_theta k_Q sigma3.
    flex: 1 / m, the modal energy per unit mass, in the units of V~^2 / 2."""
    s = _settings(parameters or {})
    g1, _, g3 = s["scales"]
    k = s["gains"]
    sigma1, sigma2 = s["sigma"]
    sigma3 = sigma1 * g3 / g1
    return {"sigma1": sigma1, "sigma2": sigma2, "sigma3": sigma3,
            "s_h": 2.0 * k.k_h * k.k_gamma * sigma2 / s["Vinf"] ** 2,
            "s_theta": 2.0 * k.k_theta * k.k_Q * sigma3, "flex": 1.0 / value("m")}


def rigid_form_margin(parameters: dict | None = None, V: float | None = None,
                      gamma: float = 3.0 * DEG) -> float:
    """Smallest eigenvalue of the symmetric matrix M with
    d/dt (x~^T S x~ / 2) = -x~^T M x~ along (5) with theta~ = 0, eta = 0, at
    reference speed V (default V_inf) and flight-path angle gamma: > 0 means the
    rigid part of W decreases there (the weights' choice, tested)."""
    w, s = weights(parameters), _settings(parameters or {})
    k = s["gains"]
    V = s["Vinf"] if V is None else V
    # order (V~, h~, gamma~, theta~, Q~); h~' = -k_h h~ + V_ref gamma~ + V~ sin(gamma)
    M = np.diag([w["sigma1"] * k.k_V, w["s_h"] * k.k_h, w["sigma2"] * k.k_gamma,
                 w["s_theta"] * k.k_theta, w["sigma3"] * k.k_Q])
    M[0, 1] = M[1, 0] = -0.5 * w["s_h"] * math.sin(gamma)
    M[1, 2] = M[2, 1] = -0.5 * w["s_h"] * V
    M[3, 4] = M[4, 3] = -0.5 * w["s_theta"]
    return float(np.linalg.eigvalsh(M).min())


def lyapunov(frame, parameters: dict | None = None, multipliers: dict | None = None) -> dict:
    """The columns of the proof's W + J along a run (numpy arrays, by term):

    W = sigma1 (V~^2 + th1~' G1^-1 th1~) / 2 + sigma2 (gamma~^2 + th2~' G2^-1 th2~) / 2
      + sigma3 (Q~^2 + th3~' G3^-1 th3~) / 2 + s_h h~^2 / 2 + s_theta theta~^2 / 2
      + sum_i (eta_i'^2 + w_i^2 (eta_i - eta_i,qs)^2) / (2 m),
    J = guidance.J = (kappa - kappa*)^2 / 2 + rho b + rho^3 / 3,

    th~ = theta_true - theta_hat, theta_true of the plant's vehicle (multipliers),
    w_i^2 = omega_i^2 - qbar S N_i^eta (the modal stiffness), eta_i,qs the
    quasi-static deflection at the applied inputs: chi~ = (eta - eta_qs, eta')."""
    w, s = weights(parameters), _settings(parameters or {})
    col = lambda name: frame[name].to_numpy(dtype=float)  # noqa: E731
    true = theta_true(perturbed(multipliers))
    terms = {}
    for i, (names, error, sigma) in enumerate(zip(
            (THETA1, THETA2, THETA3), ("V_tilde", "gamma_tilde", "Q_tilde"),
            (w["sigma1"], w["sigma2"], w["sigma3"]))):
        gamma = law.normalized_gamma(s["scales"][i], law.NOMINAL[i])
        quad = sum((tj - col(f"controller.theta{i + 1}_{n}")) ** 2 / g
                   for n, tj, g in zip(names, true[i], gamma))
        terms[f"error{i + 1}"] = 0.5 * sigma * col(f"controller.{error}") ** 2
        terms[f"theta{i + 1}"] = 0.5 * sigma * quad
    terms["h"] = 0.5 * w["s_h"] * col("controller.h_tilde") ** 2
    terms["theta"] = 0.5 * w["s_theta"] * col("controller.theta_tilde") ** 2
    terms["flex"] = w["flex"] * flex_energy(frame, multipliers)
    terms["J"] = col("guidance.J")
    total = sum(terms.values())
    return {"time": col("time"), "W": total, **terms}


def flex_energy(frame, multipliers: dict | None = None):
    """sum_i (eta_i'^2 + w_i^2 (eta_i - eta_i,qs)^2) / 2 along the run (the
    modal energy about the quasi-static deflection; per unit span)."""
    v = perturbed(multipliers)
    col = lambda name: frame[name].to_numpy(dtype=float)  # noqa: E731
    a, qs = col("plant.alpha"), col("plant.qbar") * v["S"]
    dc, de = col("plant.delta_c"), col("plant.delta_e")
    energy = np.zeros(len(a))
    for i in (1, 2, 3):
        stiffness = v[f"omega{i}"] ** 2 - qs * v[f"N{i}_eta"]
        force = qs * (v[f"N{i}_a2"] * a * a + v[f"N{i}_a"] * a + v[f"N{i}_0"]
                      + v[f"N{i}_dc"] * dc + v[f"N{i}_de"] * de)
        offset = col(f"plant.eta{i}") - force / stiffness
        energy += 0.5 * (col(f"plant.eta{i}_dot") ** 2 + stiffness * offset ** 2)
    return energy


def largest_rise(t, W):
    """(largest W(t2) - W(t1) over t1 <= t2, t1, t2): how much W ever increased."""
    low = np.minimum.accumulate(W)
    rise = W - low
    k = int(np.argmax(rise))
    j = int(np.flatnonzero(W[:k + 1] == low[k])[0])
    return float(rise[k]), float(t[j]), float(t[k])


def dissipation_excess(frame, ly: dict, parameters: dict | None = None):
    """The proof's inequality W_dot <= -eps1 [kappa - kappa* + rho l_kappa]^2 - eps2 rho^2
    (- lambda terms >= 0), integrated: W(t) + D(t), D = the integral of
    kappa_dot^2 / eps1 + eps2 rho^2 (kappa_dot = -eps1 [...], law 10), must not
    increase. Returns (largest rise of W + D with the trapezoid rule, half the gap
    between the left and right Riemann sums of D over that interval: the
    quadrature's own uncertainty there, t1, t2)."""
    parameters = parameters or {}
    p = GuidanceParams()
    eps1 = float(parameters.get("guidance.eps1", p.eps1))
    eps2 = float(parameters.get("guidance.eps2", p.eps2))
    t = ly["time"]
    kd, rho = frame["guidance.kappa_dot"].to_numpy(float), frame["guidance.rho"].to_numpy(float)
    d = kd * kd / eps1 + eps2 * rho * rho
    dt = np.diff(t)
    D = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * dt)])
    rise, t1, t2 = largest_rise(t, ly["W"] + D)
    inside = (t[:-1] >= t1 - 1e-9) & (t[1:] <= t2 + 1e-9)
    quad = float(0.5 * np.sum(np.abs(np.diff(d))[inside] * dt[inside]))
    return rise, quad, t1, t2


# --- fits -----------------------------------------------------------------------------
def inverse_fit(t, rho):
    """Fit 1/rho = a (t - t0) (rho ~ 1/t): (a, t0, largest relative residual)."""
    a, c = np.polyfit(t, 1.0 / rho, 1)
    fit = a * t + c
    return float(a), float(-c / a), float(np.max(np.abs(fit * rho - 1.0)))


def decay_slope(t, e, t0: float, bins: int = BINS):
    """Log-log slope of |e| against t - t0 over (t[0], t[-1]), on the largest |e|
    of each of `bins` equal bins (robust to zero crossings): e ~ (t - t0)^slope."""
    edges = np.linspace(t[0], t[-1], bins + 1)
    xs, ys = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (t >= lo) & (t <= hi)
        k = np.flatnonzero(inside)
        if k.size == 0:
            continue
        j = k[int(np.argmax(np.abs(e[k])))]
        if abs(e[j]) > 0.0 and t[j] > t0:
            xs.append(math.log(t[j] - t0))
            ys.append(math.log(abs(e[j])))
    if len(xs) < 3:
        return math.nan
    return float(np.polyfit(xs, ys, 1)[0])


# --- the claims -----------------------------------------------------------------------
def _fmt(x: float, digits: int = 3) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.{digits}g}"


def measure(frame, parameters: dict | None = None, multipliers: dict | None = None,
            tail: float = TAIL) -> list[Row]:
    """Every claim of Proposition 4.1 measured on one run's frame."""
    parameters = parameters or {}
    s = _settings(parameters)
    col = lambda name: frame[name].to_numpy(dtype=float)  # noqa: E731
    t = col("time")
    T = float(t[-1])
    late = t >= T - tail - 1e-9
    rows: list[Row] = []
    add = lambda *a: rows.append(Row(*a))  # noqa: E731

    # bounded: Table I
    for name in RIGID + INPUTS:
        lo, hi, _ = ENVELOPE[name]
        x = col(f"plant.{name}")
        unit, scale = SHOWN[name]
        used = float(np.max(np.abs(x - 0.5 * (lo + hi)))) / (0.5 * (hi - lo))
        kind = "state" if name in RIGID else "applied input"
        add(f"bounded_{name}", f"bounded: {name} inside Table I",
            f"min, max of plant.{name} ({kind}); value: largest |x - mid| / half-range",
            f"[{lo / scale:g}, {hi / scale:g}] {unit}: <= 1", used, bool(used <= 1.0),
            f"{x.min() / scale:.6g} .. {x.max() / scale:.6g} ({used:.3f})")
    # bounded: the estimates inside Theta_i
    for i, names in enumerate((THETA1, THETA2, THETA3)):
        box = law.box_around(law.NOMINAL[i], s["widths"][i], s["eps"])
        used = max(float(np.max(np.abs(col(f"controller.theta{i + 1}_{n}") - c))) / r
                   for n, c, r in zip(names, box.center, box.half_width))
        inner = 1.0 / math.sqrt(1.0 + s["eps"])
        add(f"bounded_theta{i + 1}", f"bounded: theta{i + 1}_hat inside Theta{i + 1}",
            f"largest |theta_hat_j - centre_j| / half-width_j over the run and the "
            f"{len(names)} parameters",
            f"box nominal (1 +- {s['widths'][i]:g}): <= 1 (projection active above {inner:.3f})",
            used, bool(used <= 1.0 + 1e-12), f"{used:.4f}")
    # bounded: the proof's sublevel set {W <= W(0)} bounds what Table I does not
    ly = lyapunov(frame, parameters, multipliers)
    W0 = float(ly["W"][0])
    flex = ly["flex"]
    eta = max(float(np.max(np.abs(col(f"plant.eta{i}")))) for i in (1, 2, 3))
    add("bounded_flex", "bounded: flexible states",
        "largest modal energy about the quasi-static deflection, per unit mass "
        "(the chi~ term of W)", "<= W(0) (the proof's sublevel set)",
        float(flex.max()), bool(flex.max() <= W0),
        f"{flex.max():.3g} ft^2/s^2 (sup |eta_i| = {eta:.3g})")
    vref = col("guidance.V_ref")
    lo_v, hi_v = min(s["V0"], s["Vinf"]), max(s["V0"], s["Vinf"])
    add("bounded_V_ref", "bounded: V_ref", "min, max of guidance.V_ref (eq. 6 with kappa >= 0)",
        f"[{lo_v:g}, {hi_v:g}] ft/s", float(vref.max()),
        bool(vref.min() >= lo_v - 1e-9 and vref.max() <= hi_v + 1e-9),
        f"{vref.min():.6g} .. {vref.max():.6g}")
    kappa = col("guidance.kappa")
    k_bound = s["kappa_star"] + math.sqrt(2.0 * W0)
    add("bounded_kappa", "bounded: kappa", "min, max of guidance.kappa",
        f">= 0 and <= kappa* + sqrt(2 W(0)) (= {k_bound:.4g} here; the safeguard "
        f"kappa_max is {s['kappa_max']:g})", float(kappa.max()),
        bool(kappa.min() >= 0.0 and kappa.max() <= min(k_bound, s["kappa_max"])),
        f"{kappa.min():.3g} .. {kappa.max():.6g}")
    rho = col("guidance.rho")
    r_bound = (3.0 * W0) ** (1.0 / 3.0)
    add("bounded_rho", "bounded: rho", "max of guidance.rho",
        f"<= (3 W(0))^(1/3) (= {r_bound:.3g} here; rho^3 / 3 <= W)", float(rho.max()),
        bool(rho.max() <= r_bound), f"{rho.max():.4g} at {t[int(np.argmax(rho))]:.1f} s")

    # the input constraint
    phi, cmd, ch = col("plant.Phi"), col("controller.Phi_cmd"), col("plant.Phi_ch")
    m_lo, m_hi, m_app = float((cmd - PHI_0).min()), float((ch - cmd).min()), float((ch - phi).min())
    add("phi_above_phi0", "Phi_0 < Phi(t)", "min of controller.Phi_cmd - Phi_0 (law 3 before "
        "the static saturation)", "> 0", m_lo, bool(m_lo > 0.0),
        f"{m_lo:.4f} at {t[int(np.argmin(cmd - PHI_0))]:.1f} s")
    add("phi_below_phi_ch", "Phi(t) < Phi_ch(alpha, qbar, V)",
        "min of plant.Phi_ch - controller.Phi_cmd, and of Phi_ch - the applied Phi",
        "> 0", min(m_hi, m_app), bool(min(m_hi, m_app) > 0.0),
        f"{m_hi:.4f} (applied {m_app:.4f}) at {t[int(np.argmin(ch - cmd))]:.1f} s")

    # convergence of the tracking errors
    a_rho, t0, resid = inverse_fit(t[late], rho[late])
    before = t <= DEFAULT_STOP + 1e-9
    late300 = before & (t >= DEFAULT_STOP - tail - 1e-9)
    for name, column in ERRORS.items():
        e = (col("plant.alpha") - col("guidance.alpha_ref")) if column is None else col(column)
        peak = float(np.max(np.abs(e)))
        ratio = float(np.max(np.abs(e[late]))) / peak if peak > 0 else 0.0
        ratio300 = (float(np.max(np.abs(e[late300]))) / float(np.max(np.abs(e[before])))
                    if T >= DEFAULT_STOP - 1e-9 else math.nan)
        label = f"{name}~" if column else "alpha - alpha_ref"
        add(f"error_{name}", f"{label} -> 0",
            f"max |e| over the last {tail:g} s / max |e| over the run",
            f"<= {RATIO:g}", ratio, bool(ratio <= RATIO),
            f"{_fmt(ratio)} (peak {_fmt(peak)} at {t[int(np.argmax(np.abs(e)))]:.1f} s; "
            f"{_fmt(ratio300)} if the run ended at {DEFAULT_STOP:g} s)")
        slope = decay_slope(t[late], e[late], t0)
        law_ = DECAY_LAWS[name]
        add(f"decay_{name}", f"{label}: decay law",
            f"log-log slope of max |e| ({BINS} bins of the last {tail:g} s) against t - t0, "
            f"t0 of the rho fit (row 'rho -> 0: how fast')", law_[1], slope,
            bool(law_[0](slope)), f"{_fmt(slope)} (t0 = {t0:.1f} s)")
    # chi~ -> 0 (the flexible states settle on their quasi-static deflection)
    ratio = float(np.max(flex[late]) / np.max(flex)) if flex.max() > 0 else 0.0
    add("error_flex", "chi~ -> 0 (flexible states)",
        f"max modal energy over the last {tail:g} s / its max", f"<= {RATIO:g}",
        ratio, bool(ratio <= RATIO), f"{_fmt(ratio)}")

    # the guidance's limits
    gap = abs(float(vref[-1]) - s["Vinf"])
    add("V_ref_limit", "V_ref -> V_inf", "|V_ref(T) - V_inf|", "<= 1e-3 ft/s", gap,
        bool(gap <= 1e-3), f"{gap:.3g} ft/s")
    kgap = abs(float(kappa[-1]) - s["kappa_star"]) / s["kappa_star"]
    add("kappa_limit", "kappa -> kappa*", "|kappa(T) - kappa*| / kappa*", "<= 1e-3", kgap,
        bool(kgap <= 1e-3), f"{kgap:.3g}")
    add("rho_positive", "rho(t) > 0", "min of guidance.rho", "> 0", float(rho.min()),
        bool(rho.min() > 0.0), f"{rho.min():.4g}")
    fall = float(rho[-1] / rho.max())
    add("rho_limit", "rho -> 0", "rho(T) / max rho", f"<= {RATIO:g}", fall,
        bool(fall <= RATIO), f"{fall:.4f} (rho(T) = {rho[-1]:.4g})")
    add("rho_rate", "rho -> 0: how fast",
        f"fit 1/rho = a (t - t0) over the last {tail:g} s; value: largest relative residual",
        "<= 0.02 (rho ~ 1 / (a (t - t0)))", resid, bool(resid <= 0.02),
        f"a = {a_rho:.4f} 1/s, t0 = {t0:.1f} s, residual {resid:.2g}")

    # the proof's Lyapunov function
    rise, t1, t2 = largest_rise(t, ly["W"])
    Wmax = float(ly["W"].max())
    outside = int(np.count_nonzero(~np.isfinite(ly["W"])))
    note = ""
    if outside:
        ok = np.isfinite(ly["W"])
        note = (f"; J infinite at {outside} steps (Phi outside the barrier's domain); over "
                f"the other steps the rise is {largest_rise(t[ok], ly['W'][ok])[0] / W0:.3g} W(0)")
    add("lyapunov_rise", "W + J does not increase (proof)",
        "largest W(t2) - W(t1), t1 <= t2, relative to W(0) (W: section 6c)", "0 (proof)",
        rise / W0, bool(rise <= 0.0),
        f"{rise / W0:.3g}" + (f" ({rise:.3g}, {t1:.1f} -> {t2:.1f} s)" if rise > 0 else "")
        + f"; W(0) = {W0:.5g}" + note)
    excess, quad, t1, t2 = dissipation_excess(frame, ly, parameters)
    add("lyapunov_dissipation", "W + J falls at least by the proof's dissipation",
        "largest rise of W + integral of eps1 [kappa - kappa* + rho l_kappa]^2 + eps2 rho^2 "
        "(trapezoid), relative to W(0)",
        "0 (proof); held to the quadrature's own uncertainty there (half the left-right "
        "Riemann-sum gap)", excess / W0, bool(excess <= quad),
        f"{excess / W0:.2g} ({excess:.3g}, {t1:.1f} -> {t2:.1f} s; quadrature "
        f"uncertainty {quad:.3g})")
    add("lyapunov_sublevel", "trajectories stay in {W + J <= W(0)}",
        "max W / W(0)", "<= 1", Wmax / W0, bool(Wmax <= W0),
        f"{Wmax / W0:.6f}" + (f"; J infinite at {outside} steps" if outside else ""))
    return rows


# The decay laws, as measured and stated in docs/guidance.md section 6c: V~ and h~
# sit on the rho bias of v1 and decay as rho does (1/t); the others, stated here
# as "at least as fast".
def _between(lo, hi):
    return lambda s: math.isfinite(s) and lo <= s <= hi


DECAY_LAWS = {"V": (_between(-1.2, -0.8), "slope in [-1.2, -0.8]: like 1/t, as rho"),
              "h": (_between(-1.5, -0.8), "slope in [-1.5, -0.8]: about 1/t"),
              "gamma": (_between(-1.5, -0.8), "slope in [-1.5, -0.8]: about 1/t"),
              "theta": (lambda s: math.isfinite(s) and s <= -1.5, "slope <= -1.5: faster than 1/t"),
              "Q": (lambda s: math.isfinite(s) and s <= -1.5, "slope <= -1.5: faster than 1/t"),
              "alpha": (lambda s: math.isfinite(s) and s <= -1.5, "slope <= -1.5: faster than 1/t")}
