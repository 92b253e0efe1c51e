"""Generation and checks of the thermal-choking spline (offline; scipy, matplotlib).

    python -m hypersonic.vehicle.spline_fit fit             regenerate hypersonic/data/phi_ch_spline.json
    python -m hypersonic.vehicle.spline_fit fit --engine parker   the same for another engine
                                                    variant (params.ENGINES):
                                                    hypersonic/data/phi_ch_spline_parker.json
    python -m hypersonic.vehicle.spline_fit plot --out F    Phi_ch against Mach (the seed's Fig. 1)

fit() interpolates hypersonic.vehicle.choking's first-principles Phi_ch on the grid of
hypersonic.vehicle.spline (N_ALPHA x N_QBAR x N_V nodes over Table I) and stores each
cell in the power form that spline.phi_ch evaluates. The evaluator needs none
of this module: it depends on the choking model only through the JSON.
"""
from __future__ import annotations

import argparse
import json
import math
import random
from pathlib import Path

import numpy as np

from hypersonic.vehicle import atmosphere as atm
from hypersonic.vehicle import choking, spline
from hypersonic.params import DEG, ENGINE_NAMES, ENVELOPE, TABLE, engine as engine_values
from hypersonic.vehicle.spline import N_ALPHA, N_QBAR, N_V


def _axis_transforms(t, n):
    """Per cell of a cubic B-spline basis with knots t (n functions): the 4x4
    matrix T[r][s] taking the cell's 4 active coefficients to power-form
    coefficients of the scaled local coordinate (x - b_m) / h_m."""
    # scipy here, not at the top: the fit is offline, and importing the core loads no scipy
    from scipy.interpolate import BSpline

    basis = BSpline(t, np.eye(n), 3)
    breaks = t[3:n + 1]
    mats = []
    for m in range(len(breaks) - 1):
        h = breaks[m + 1] - breaks[m]
        cols = [basis.derivative(s)(breaks[m])[m:m + 4] * h ** s / math.factorial(s)
                if s else basis(breaks[m])[m:m + 4] for s in range(4)]
        mats.append(np.array(cols).T)  # [r][s]
    return breaks, mats


def fit(n_alpha: int = N_ALPHA, n_qbar: int = N_QBAR, n_v: int = N_V,
        engine: str = "seed") -> dict:
    """Fit the spline to first principles over Table I; return the JSON dict."""
    # scipy here, not at the top: the fit is offline, and importing the core loads no scipy
    from scipy.interpolate import make_interp_spline

    axes = [np.linspace(*ENVELOPE["alpha"][:2], n_alpha),
            np.linspace(*np.log(ENVELOPE["qbar"][:2]), n_qbar),
            np.linspace(*ENVELOPE["V"][:2], n_v)]
    exact_engine = None if engine == "seed" else engine
    values = np.array([[[choking.phi_ch_exact(a, math.exp(lq), v, exact_engine) for v in axes[2]]
                        for lq in axes[1]] for a in axes[0]])
    coef, transforms = values, []
    for ax, x in enumerate(axes):
        s = make_interp_spline(x, coef, k=3, axis=ax)
        coef = np.moveaxis(s.c, 0, ax)
        transforms.append(_axis_transforms(s.t, len(x)))
    (ba, ta), (bq, tq), (bv, tv) = transforms
    cells = []
    for m1 in range(len(ta)):
        for m2 in range(len(tq)):
            for m3 in range(len(tv)):
                block = coef[m1:m1 + 4, m2:m2 + 4, m3:m3 + 4]
                a = np.einsum("ri,sj,tk,rst->ijk", ta[m1], tq[m2], tv[m3], block)
                cells.append(a.ravel().tolist())
    constants = ("tau1", "A2_A1", "eta_c", "f_st", "H_f", "gamma_air", "R_air",
                 "rho0", "h0", "hs")
    used = {**{k: TABLE[k].value for k in constants}, **engine_values(engine)}
    return {
        "description": "Thermal-choking limit Phi_ch(alpha, qbar, V): C2 tensor-product "
                       "cubic spline (not-a-knot interpolant) in (alpha [rad], ln qbar "
                       "[ln psf], V [ft/s]) of hypersonic.vehicle.choking.phi_ch_exact. "
                       "cells[(i*NQ + j)*NV + k][16*s1 + 4*s2 + s3] multiplies "
                       "u^s1 v^s2 w^s3, local coordinates scaled to [0, 1]; cells "
                       "is the base64 text of all cells' 64 coefficients as "
                       "little-endian float64 (hypersonic.vehicle.spline.decode_cells).",
        "generated_by": "python -m hypersonic.vehicle.spline_fit fit"
                        + ("" if engine == "seed" else f" --engine {engine}"),
        "nodes": {"alpha": axes[0].tolist(), "lnqbar": axes[1].tolist(), "V": axes[2].tolist()},
        "breaks": {"alpha": ba.tolist(), "lnqbar": bq.tolist(), "V": bv.tolist()},
        "engine": used,
        **({} if engine == "seed" else {"engine_variant": engine}),
        "cells": cells,
    }


def max_relative_error(n: int = 2000, seed: int = 0, engine: str = "seed") -> float:
    """Largest |spline - exact| / exact at n random points of Table I's box."""
    rng, worst = random.Random(seed), 0.0
    value = spline.functions(engine)[0]
    exact_engine = None if engine == "seed" else engine
    for _ in range(n):
        a = rng.uniform(*ENVELOPE["alpha"][:2])
        q = rng.uniform(*ENVELOPE["qbar"][:2])
        v = rng.uniform(*ENVELOPE["V"][:2])
        ex = choking.phi_ch_exact(a, q, v, exact_engine)
        worst = max(worst, abs(value(a, q, v) - ex) / ex)
    return worst


def _reload(engine: str, path: Path) -> None:
    if engine == "seed":
        spline._reload(path)
    else:
        for compiled in (True, False):
            spline._ENGINES.pop((engine, compiled), None)


def write_json(path: Path | None = None, engine: str = "seed") -> Path:
    """Fit, write the JSON (the cells encoded: spline.encode_cells), reload it here,
    and record the fit's accuracy."""
    path = spline.data_path(engine) if path is None else path
    d = fit(engine=engine)
    d["cells"] = spline.encode_cells(d["cells"])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(d, separators=(",", ":")))
    _reload(engine, path)
    d["max_rel_error_2000_random"] = max_relative_error(engine=engine)
    path.write_text(json.dumps(d, separators=(",", ":")))
    _reload(engine, path)
    return path


def plot_fig1(out: str, qbar: float = 1800.0,
              alphas_deg=(-4.0, -2.0, 0.0, 2.0, 4.0), engine: str = "seed") -> None:
    """Phi_ch (spline and first principles) against Mach for several alpha
    (engine: the variant of params.ENGINES)."""
    # matplotlib here, not at the top: only the figure needs it
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v_lo, v_hi = 7500.0, 11000.0  # Table I velocity range [ft/s]
    vs = [v_lo + (v_hi - v_lo) * i / 140 for i in range(141)]
    value = spline.functions(engine)[0]
    exact = None if engine == "seed" else engine
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for a_deg in alphas_deg:
        a = a_deg * DEG
        machs = [atm.mach(v, atm.altitude(qbar, v)) for v in vs]
        line, = ax.plot(machs, [value(a, qbar, v) for v in vs],
                        label=f"alpha = {a_deg:g} deg")
        ax.plot(machs[::10], [choking.phi_ch_exact(a, qbar, v, exact) for v in vs[::10]], "o",
                ms=3, color=line.get_color())
    ax.set_xlabel("Mach number M0 [-]")
    ax.set_ylabel("Phi_ch, choking fuel-to-air equivalence ratio [-]")
    ax.set_title(f"Thermal-choking limit at qbar = {qbar:g} psf "
                 + ("" if engine == "seed" else f", {engine} engine ")
                 + "(lines: spline, dots: first principles)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m hypersonic.vehicle.spline_fit")
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_fit = sub.add_parser("fit", help="regenerate hypersonic/data/phi_ch_spline.json")
    p_fit.add_argument("--engine", default="seed",
                       help="engine variant of hypersonic.params.ENGINES (seed)")
    p_plot = sub.add_parser("plot", help="Phi_ch vs Mach at qbar = 1800 psf (seed Fig. 1)")
    p_plot.add_argument("--out", required=True, help="output image file (.png)")
    p_plot.add_argument("--qbar", type=float, default=1800.0, help="dynamic pressure [psf]")
    args = parser.parse_args(argv)
    if args.cmd == "fit":
        if args.engine not in ENGINE_NAMES:
            parser.error(f"unknown engine {args.engine!r}; known: {', '.join(ENGINE_NAMES)}")
        path = write_json(engine=args.engine)
        print(f"wrote {path}")
    else:
        plot_fig1(args.out, args.qbar)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
