"""Trim: level flight (gamma = 0).

trim(vehicle, V, qbar, alpha): the unknowns are Phi, delta_c, delta_e and the
static bending deflections eta_1..3 (with eta_i_dot = 0); the equations are
V_dot = gamma_dot = Q_dot = 0 and eta_i_ddot = 0 (h_dot, theta_dot and eta_i_dot
vanish by construction). Newton's method with a central-difference Jacobian;
with the seed's drag model the equations are linear in the unknowns, so it
converges in one or two steps.

trim_at(vehicle, V, h, delta_c): the same equations at a given altitude, with
the canard held and alpha, Phi, delta_e (and eta) the unknowns, as Parker et al.
(2007) trim their elevator-only vehicle. Nonlinear in alpha (and in delta_e
with the deflection drag); Newton from alpha = 2 deg.

Command line (issue 13): the trim at any (V, h), e.g. at Parker's point

    python -m hypersonic.vehicle.trim --V 7702.0808 --h 85000 --surface-drag --json

--surface-drag adds Parker's deflection drag (the plant's k_surface_drag = 1;
off by default, as in the seed's D = qbar S C_D(alpha)); --rigid removes the
bending modes (default: flexible, as the plant); --delta-c holds the canard
[deg, default 0]. Bad input: one line on stderr, rc 2; no trim: rc 1.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass

import numpy as np

from .atmosphere import altitude, mach, qbar as dynamic_pressure
from .model import Vehicle
from ..params import ENVELOPE, perturbed

_EQUATIONS = (0, 2, 4, 6, 8, 10)  # V_dot, gamma_dot, Q_dot, eta_i_ddot


class TrimError(RuntimeError):
    pass


@dataclass(frozen=True)
class Trim:
    V: float
    h: float
    qbar: float
    alpha: float
    Phi: float
    delta_c: float
    delta_e: float
    eta: tuple[float, float, float]
    x: tuple[float, ...]
    u: tuple[float, float, float]
    residual: float  # largest relative residual of a state derivative


def _state(V, h, alpha, eta):
    return (V, h, 0.0, alpha, 0.0, eta[0], 0.0, eta[1], 0.0, eta[2], 0.0)


def _split(z, flexible):
    eta = (z[3], z[4], z[5]) if flexible else (0.0, 0.0, 0.0)
    return (z[0], z[1], z[2]), eta


def relative_residual(vehicle: Vehicle, x, u) -> float:
    """Largest |dx_i/dt| / (sum of magnitudes of its terms) over all states."""
    f = vehicle.derivatives(x, u)
    s = vehicle.derivative_scales(x, u)
    return max(abs(fi) / si for fi, si in zip(f, s))


def trim(vehicle: Vehicle, V: float, qbar: float, alpha: float,
         tol: float = 1e-13, max_iter: int = 30) -> Trim:
    """Trim `vehicle` at speed V [ft/s], dynamic pressure qbar [psf], alpha [rad]."""
    h = altitude(qbar, V)
    n = 6 if vehicle.flexible else 3
    rows = _EQUATIONS[:n]

    z = np.array([0.2, 0.0, 0.2, 0.0, 0.0, 0.0][:n])
    u0, eta0 = _split(z, vehicle.flexible)
    scale = vehicle.derivative_scales(_state(V, h, alpha, eta0), u0)

    def residual(z):
        u, eta = _split(z, vehicle.flexible)
        f = vehicle.derivatives(_state(V, h, alpha, eta), u)
        return np.array([f[i] / scale[i] for i in rows])

    for _ in range(max_iter):
        r = residual(z)
        jac = np.empty((n, n))
        for j in range(n):
            dz = np.zeros(n)
            dz[j] = 1e-6 * max(1.0, abs(z[j]))
            jac[:, j] = (residual(z + dz) - residual(z - dz)) / (2 * dz[j])
        step = np.linalg.solve(jac, -r)
        z = z + step
        if np.max(np.abs(step)) < tol * max(1.0, np.max(np.abs(z))):
            break
    else:
        raise TrimError(f"trim did not converge at V = {V} ft/s, qbar = {qbar} psf, "
                        f"alpha = {alpha} rad")
    u, eta = _split([float(v) for v in z] + [0.0] * (6 - n), vehicle.flexible)
    x = _state(V, h, alpha, eta)
    return Trim(V=V, h=h, qbar=qbar, alpha=alpha, Phi=u[0], delta_c=u[1], delta_e=u[2],
                eta=eta, x=x, u=u, residual=relative_residual(vehicle, x, u))


def trim_at(vehicle: Vehicle, V: float, h: float, delta_c: float = 0.0,
            tol: float = 1e-13, max_iter: int = 40) -> Trim:
    """Trim `vehicle` in level flight at speed V [ft/s] and altitude h [ft] with
    the canard held at delta_c [rad]: alpha, Phi, delta_e (and eta) solved for."""
    qbar = dynamic_pressure(h, V)
    if not (math.isfinite(qbar) and qbar > 0.0):
        raise TrimError(f"trim at V = {V} ft/s, h = {h} ft: dynamic pressure {qbar:g} psf")
    n = 6 if vehicle.flexible else 3
    rows = _EQUATIONS[:n]

    def unpack(z):
        eta = (z[3], z[4], z[5]) if vehicle.flexible else (0.0, 0.0, 0.0)
        return z[0], (z[1], delta_c, z[2]), eta

    z = np.array([2.0 * math.pi / 180.0, 0.2, 0.2, 0.0, 0.0, 0.0][:n])
    a0, u0, eta0 = unpack(z)
    scale = vehicle.derivative_scales(_state(V, h, a0, eta0), u0)

    def residual(z):
        a, u, eta = unpack(z)
        f = vehicle.derivatives(_state(V, h, a, eta), u)
        return np.array([f[i] / scale[i] for i in rows])

    with np.errstate(all="ignore"):   # overflow ends as a TrimError, not a warning
        for _ in range(max_iter):
            r = residual(z)
            jac = np.empty((n, n))
            for j in range(n):
                dz = np.zeros(n)
                dz[j] = 1e-7 * max(1.0, abs(z[j]))
                jac[:, j] = (residual(z + dz) - residual(z - dz)) / (2 * dz[j])
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jac))):
                break
            try:
                step = np.linalg.solve(jac, -r)
            except np.linalg.LinAlgError:
                raise TrimError(f"trim at V = {V} ft/s, h = {h} ft: singular Jacobian") from None
            z = z + step
            if not np.all(np.isfinite(z)):
                break
            if np.max(np.abs(step)) < tol * max(1.0, np.max(np.abs(z))):
                a, u, eta = unpack([float(v) for v in z])
                x = _state(V, h, a, eta)
                return Trim(V=V, h=h, qbar=qbar, alpha=a, Phi=u[0], delta_c=u[1],
                            delta_e=u[2], eta=eta, x=x, u=u,
                            residual=relative_residual(vehicle, x, u))
    raise TrimError(f"trim did not converge at V = {V} ft/s, h = {h} ft, "
                    f"delta_c = {delta_c} rad")


# --- command line --------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """Bad input ends as one line on stderr (no usage block) and rc 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _speed(text: str) -> float:
    value = _number(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"expected a speed > 0 ft/s, got {text!r}")
    return value


def _altitude(text: str) -> float:
    value = _number(text)
    try:
        mach(1.0, value)   # the USSA 1976 temperature this module knows: 0..86 km
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"{value:g} ft is outside the atmosphere model "
                                         f"({e})") from None
    return value


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m hypersonic.vehicle.trim",
                description="Level-flight trim (gamma = 0) at speed V and altitude h, "
                            "canard held: alpha, delta_e, Phi (and eta when flexible).")
    p.add_argument("--V", type=_speed, required=True, help="speed [ft/s]")
    p.add_argument("--h", type=_altitude, required=True,
                   help="altitude [ft], within the atmosphere model (0 to 86 km)")
    p.add_argument("--delta-c", type=_number, default=0.0, metavar="DEG",
                   help="canard deflection held [deg] (default 0)")
    p.add_argument("--surface-drag", action="store_true",
                   help="include Parker's deflection drag (the plant's k_surface_drag = 1; "
                        "default off, the seed's D = qbar S C_D(alpha))")
    model = p.add_mutually_exclusive_group()
    model.add_argument("--flexible", dest="flexible", action="store_true", default=True,
                       help="with the bending modes at their static deflection (default)")
    model.add_argument("--rigid", dest="flexible", action="store_false",
                       help="without the bending modes")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def _outside_table_i(values: dict) -> list[str]:
    """The Table I ranges `values` leaves, angles in degrees."""
    out = []
    for name, (lo, hi, unit) in ENVELOPE.items():
        v = values[name]
        if not lo <= v <= hi:
            if unit.startswith("rad"):
                v, lo, hi, unit = (*(w * 180.0 / math.pi for w in (v, lo, hi)),
                                   unit.replace("rad", "deg"))
            unit = "" if unit == "1" else f" {unit}"
            out.append(f"{name} = {v:.6g}{unit} outside [{lo:.6g}, {hi:.6g}]")
    return out


def report(t: Trim, flexible: bool, surface_drag: bool) -> dict:
    """What the command prints: angles in degrees, Phi, and the flight condition."""
    deg = 180.0 / math.pi
    out = {"alpha_deg": t.alpha * deg, "delta_c_deg": t.delta_c * deg,
           "delta_e_deg": t.delta_e * deg, "Phi": t.Phi,
           "V_ft_s": t.V, "h_ft": t.h, "gamma_deg": 0.0, "qbar_psf": t.qbar,
           "Mach": mach(t.V, t.h), "eta": list(t.eta),
           "model": "flexible" if flexible else "rigid", "surface_drag": surface_drag,
           "residual": t.residual}
    out["table_I_violations"] = _outside_table_i(
        {"V": t.V, "h": t.h, "gamma": 0.0, "theta": t.alpha, "Q": 0.0, "alpha": t.alpha,
         "qbar": t.qbar, "Phi": t.Phi, "delta_c": t.delta_c, "delta_e": t.delta_e,
         "Mach": out["Mach"]})
    return out


def _table(r: dict) -> str:
    rows = [("alpha", r["alpha_deg"], "deg"), ("delta_c (held)", r["delta_c_deg"], "deg"),
            ("delta_e", r["delta_e_deg"], "deg"), ("Phi", r["Phi"], "1"),
            ("V", r["V_ft_s"], "ft/s"), ("h", r["h_ft"], "ft"), ("gamma", 0.0, "deg"),
            ("qbar", r["qbar_psf"], "psf"), ("Mach", r["Mach"], "1")]
    if r["model"] == "flexible":
        rows += [(f"eta{i + 1}", e, "ft sqrt(slug/ft)") for i, e in enumerate(r["eta"])]
    drag = "on" if r["surface_drag"] else "off"
    lines = [f"trim, level flight: {r['model']} model, deflection drag {drag}"]
    lines += [f"  {name:<15} {value:>12.6g}  {unit}" for name, value, unit in rows]
    lines.append(f"  {'residual':<15} {r['residual']:>12.3g}  (largest relative)")
    for v in r["table_I_violations"]:
        lines.append(f"  outside Table I: {v}")
    return "\n".join(lines)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    values = perturbed({"surface_drag": 1.0} if args.surface_drag else None)
    vehicle = Vehicle(values, flexible=args.flexible)
    try:
        t = trim_at(vehicle, args.V, args.h, args.delta_c * math.pi / 180.0)
    except TrimError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if not t.residual < 1e-8:
        print(f"error: no trim at V = {args.V} ft/s, h = {args.h} ft (residual "
              f"{t.residual:.3g})", file=sys.stderr)
        return 1
    # a root of the fitted polynomials with the vehicle upside down or burning
    # negative fuel is no trim (outside Table I is reported, not refused)
    if not (abs(t.alpha) < math.pi / 2 and abs(t.delta_e) < math.pi / 2 and t.Phi >= 0.0):
        print(f"error: no physical trim at V = {args.V} ft/s, h = {args.h} ft (the "
              f"equations' root has alpha = {math.degrees(t.alpha):.4g} deg, delta_e = "
              f"{math.degrees(t.delta_e):.4g} deg, Phi = {t.Phi:.4g})", file=sys.stderr)
        return 1
    r = report(t, args.flexible, args.surface_drag)
    print(json.dumps(r, indent=2, allow_nan=False) if args.json else _table(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
