"""Figures of the climb, after the seed's Figs. 1-4 (Serrani et al., Sec. V).

    from studies.figures import climb_figures
    paths = climb_figures(out_dir, guided_frame, unguided_frame)

- fig1_phi_ch.png: Phi_ch vs Mach at the climb's qbar for several alpha (the
  seed's Fig. 1; drawn by hypersonic.vehicle.spline_fit.plot_fig1 from the shared spline
  and the first-principles model);
- fig2_inputs.png: top, Phi(t) with Phi_ch(t); bottom, delta_c(t), delta_e(t)
  (the seed's Fig. 2); left, the guided climb; right, the unguided run over
  its first seconds, its first choke marked, beside the guided run;
- fig3_velocity.png: V(t) under the guidance, V_ref(t) with and without it (the
  seed's Fig. 3), and a second panel with the first 10 s;
- fig4_kappa_rho.png: kappa(t) (linear and logarithmic axes, with kappa*) and
  rho(t) of the guided run (the seed's Fig. 4).

Units in brackets, [-] for a dimensionless quantity, as in Fig. 1.

Frames are those `orchestrator run` / the climb write (columns "instance.variable",
project units: ft, s, rad); angles are drawn in degrees (labelled).
Either frame may be None (that run was not made).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hypersonic.params import DEG, DELTA_MAX, DELTA_RATE_MAX, PHI_0
from hypersonic.scenario import SEED
from hypersonic.vehicle.spline_fit import plot_fig1
GUIDED_STYLE = dict(color="tab:blue", ls="--")
UNGUIDED_STYLE = dict(color="tab:red", ls="-.")
# the two runs' Phi_ch: different colours and dashes (they overlap at t = 0)
PHI_CH_GUIDED = dict(color="tab:green", ls="-", lw=1.2)
PHI_CH_UNGUIDED = dict(color="tab:brown", ls=(0, (1, 1)), lw=1.6)


def _choke_time(frame):
    if frame is None or "plant.choked" not in frame:
        return None
    hits = frame.loc[frame["plant.choked"].astype(bool), "time"]
    return None if hits.empty else float(hits.iloc[0])


def _save(fig, axes, path: Path) -> Path:
    """Every panel's time axis labelled and gridded; the figure written and closed."""
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _plt().close(fig)
    return path


def _plt():
    # matplotlib here, not at the top: `python -m orchestrator` loads this module
    # (through climb's subcommand), and only a figure needs matplotlib
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _deflections(ax, frame, label, unguided_run):
    ax.plot(frame["time"], frame["plant.delta_c"] / DEG, label=f"delta_c, {label}",
            color="tab:cyan" if unguided_run else "tab:blue", ls="-" if unguided_run else "--")
    ax.plot(frame["time"], frame["plant.delta_e"] / DEG, label=f"delta_e, {label}",
            color="tab:pink" if unguided_run else "tab:olive", ls="-" if unguided_run else "--")


def _below(ax, ncol=2):
    """The legend under the panel, where it hides no curve."""
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.28), ncol=ncol,
              frameon=False)


def fig2_inputs(path: Path, guided, unguided) -> Path:
    """Left: the whole guided climb; right: the unguided run over its few
    seconds before and after its choke, with the guided run over the same
    window. Top: Phi and Phi_ch; bottom: the deflections."""
    plt = _plt()
    fig, ((phi, phi_zoom), (dfl, dfl_zoom)) = plt.subplots(2, 2, figsize=(11.0, 8.0))
    window = 1.0
    if unguided is not None:
        window = max(1.0, math.ceil(float(unguided["time"].iloc[-1]) * 1.1))
    for frame, label, style, axes in (
            (guided, "with adaptive guidance", GUIDED_STYLE, (phi, phi_zoom)),
            (unguided, "without guidance (kappa fixed)", UNGUIDED_STYLE, (phi_zoom,))):
        if frame is None:
            continue
        for ax in axes:
            ax.plot(frame["time"], frame["plant.Phi"], label=f"Phi, {label}", **style)
            ax.plot(frame["time"], frame["plant.Phi_ch"], label=f"Phi_ch, {label}",
                    **(PHI_CH_GUIDED if frame is guided else PHI_CH_UNGUIDED))
    if guided is not None:
        _deflections(dfl, guided, "with adaptive guidance", False)
        _deflections(dfl_zoom, guided, "with adaptive guidance", False)
    if unguided is not None:
        _deflections(dfl_zoom, unguided, "without guidance (kappa fixed)", True)
    choke_time = _choke_time(unguided)
    for ax in (phi, phi_zoom):
        ax.axhline(PHI_0, color="0.5", lw=0.8, ls=":", label=f"Phi_0 = {PHI_0:g} (Table I)")
        ax.set_ylabel("fuel-to-air ratio Phi [-]")
        ax.set_ylim(0.0, 1.6)
    if choke_time is not None:
        for ax in (phi_zoom, dfl_zoom):
            ax.axvline(choke_time, color="tab:red", lw=0.6, ls=":",
                       label=f"unguided: first choke, t = {choke_time:.3g} s")
    for ax in (phi_zoom, dfl_zoom):
        ax.set_xlim(0.0, window)
    for ax in (dfl, dfl_zoom):
        ax.axhline(0.0, color="0.8", lw=0.6)
        ax.set_ylabel("deflection [deg]")
    for ax in (phi, phi_zoom, dfl, dfl_zoom):
        _below(ax)
    phi.set_title("the guided climb", fontsize=9)
    phi_zoom.set_title(f"first {window:g} s: the unguided run chokes", fontsize=9)
    fig.suptitle("Control inputs with and without adaptive guidance (the paper's Fig. 2)")
    return _save(fig, (phi, phi_zoom, dfl, dfl_zoom), path)


def fig3_velocity(path: Path, guided, unguided) -> Path:
    plt = _plt()
    fig, (full, start) = plt.subplots(2, 1, figsize=(7.0, 6.4))
    for ax in (full, start):
        if guided is not None:
            ax.plot(guided["time"], guided["plant.V"], color="k", lw=1.2, label="V, with guidance")
            ax.plot(guided["time"], guided["guidance.V_ref"], label="V_ref, with guidance",
                    **GUIDED_STYLE)
        if unguided is not None:
            ax.plot(unguided["time"], unguided["guidance.V_ref"],
                    label="V_ref, without guidance (kappa fixed)", **UNGUIDED_STYLE)
        ax.set_ylabel("velocity [ft/s]")
    if unguided is not None and guided is not None:
        # the unguided run stops at its choke: show V_ref of the fixed prefilter
        # (eq. 6 with kappa fixed) over the guided run's span, from its own law
        g = guided["time"]
        v0, vinf = float(unguided["guidance.V_ref"].iloc[0]), float(guided["guidance.V_ref"].iloc[-1])
        k = float(unguided["guidance.kappa"].iloc[0])
        full.plot(g, [vinf + (v0 - vinf) * math.exp(-k * t) for t in g], color="tab:red", lw=0.8,
                  ls=":", label=f"eq. (6) with kappa = {k:g} 1/s beyond the choke")
    full.set_title("Vehicle velocity and velocity reference (the paper's Fig. 3)")
    full.legend(fontsize=7, loc="lower right")
    start.set_xlim(0.0, 10.0)
    start.set_title("first 10 s", fontsize=9)
    return _save(fig, (full, start), path)


def kappa_star(frame) -> float | None:
    """The run's kappa* (the SSP parameter the run was given), if it is known."""
    parameters = frame.attrs.get("run", {}).get("parameters", {})
    value = parameters.get("guidance.kappa_star")
    return None if value is None else float(value)


def fig4_kappa_rho(path: Path, guided) -> Path:
    plt = _plt()
    fig, (ka, kl, ro) = plt.subplots(3, 1, figsize=(7.0, 7.6))
    t, kappa = guided["time"], guided["guidance.kappa"]
    ka.plot(t, kappa, color="tab:blue", label="kappa")
    ka.set_ylabel("kappa [1/s]")
    ka.set_title("Parameters of the adaptive guidance (the paper's Fig. 4)")
    kl.plot(t, kappa, color="tab:blue", label="kappa")
    kl.set_yscale("symlog", linthresh=1e-3)
    kl.set_ylabel("kappa [1/s], log")
    target = kappa_star(guided)
    if target is not None:
        for ax in (ka, kl):
            ax.axhline(target, color="0.3", lw=0.8, ls="--", label=f"kappa* = {target:g} 1/s")
            ax.legend(fontsize=7, loc="center right")
    ro.plot(t, guided["guidance.rho"], color="tab:purple")
    ro.set_ylabel("rho [-]")
    return _save(fig, (ka, kl, ro), path)


def climb_figures(out, guided=None, unguided=None, qbar: float = SEED.qbar,
                  engine: str = "seed") -> list[Path]:
    """Write the figures into out; return their paths.

    unguided: the fixed-kappa run to draw (the climb passes one continued past its
    choke, so that the seed's Fig. 2 has something to show after it; the choke
    time is marked)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "fig1_phi_ch.png"]
    plot_fig1(str(paths[0]), qbar, engine=engine)
    paths.append(fig2_inputs(out / "fig2_inputs.png", guided, unguided))
    paths.append(fig3_velocity(out / "fig3_velocity.png", guided, unguided))
    if guided is not None:
        paths.append(fig4_kappa_rho(out / "fig4_kappa_rho.png", guided))
    return paths


# --- the surfaces scenario: the guided climb without and with the deflection guidance ---
WITHOUT_STYLE = dict(color="tab:red", ls="-", lw=1.0)
WITH_STYLE = dict(color="tab:blue", ls="--", lw=1.2)
SURFACES_ZOOM = 20.0   # s: the right-hand panels' window (the saturation is in it)


def _zoom(ax, end: float = SURFACES_ZOOM):
    """x from 0 to end, y fitted to the curves drawn there (limit lines included)."""
    ax.set_xlim(0.0, end)
    lo, hi = math.inf, -math.inf
    for line in ax.get_lines():
        x, y = (np.asarray(v, float) for v in line.get_data())
        if x.size == 2 and x[0] == 0.0 and x[1] == 1.0:   # axhline (axes coordinates)
            continue
        y = y[(x >= 0.0) & (x <= end) & np.isfinite(y)]
        if y.size:
            lo, hi = min(lo, float(y.min())), max(hi, float(y.max()))
    if lo < hi:
        pad = 0.05 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)


def _surface_runs(without, with_):
    return [(f, label, style) for f, label, style in (
        (without, "without deflection guidance", WITHOUT_STYLE),
        (with_, "with deflection guidance", WITH_STYLE)) if f is not None]


def surfaces_fig2_inputs(path: Path, without, with_) -> Path:
    """Seed Fig. 2 for both runs: Phi with Phi_ch, the surface commands with the
    +-DELTA_MAX bounds, their rates (backward difference over the step) with
    +-DELTA_RATE_MAX; left the whole climb, right its first SURFACES_ZOOM s."""
    plt = _plt()
    fig, axes = plt.subplots(4, 2, figsize=(11.0, 12.0))
    for frame, label, style in _surface_runs(without, with_):
        t = frame["time"].to_numpy()
        for col in (0, 1):
            axes[0][col].plot(t, frame["plant.Phi"], label=f"Phi, {label}", **style)
            axes[0][col].plot(t, frame["plant.Phi_ch"], label=f"Phi_ch, {label}",
                              **{**style, "lw": 0.7, "ls": ":"})
            for row, name in ((1, "delta_c"), (2, "delta_e")):
                axes[row][col].plot(t, frame[f"controller.{name}_cmd"] / DEG,
                                    label=f"{name}_cmd, {label}", **style)
            for name, mark in (("delta_c", "-"), ("delta_e", ":")):
                d = frame[f"controller.{name}_cmd"].to_numpy()
                axes[3][col].plot(t[1:], np.diff(d) / np.diff(t) / DEG,
                                  label=f"d {name}_cmd/dt, {label}", **{**style, "ls": mark})
    for col in (0, 1):
        axes[0][col].axhline(PHI_0, color="0.5", lw=0.8, ls=":", label=f"Phi_0 = {PHI_0:g}")
        axes[0][col].set_ylabel("fuel-to-air ratio Phi [-]")
        for row, name in ((1, "canard delta_c"), (2, "elevator delta_e")):
            for s in (-1.0, 1.0):
                axes[row][col].axhline(s * DELTA_MAX / DEG, color="k", lw=0.8, ls="-.")
            axes[row][col].set_ylabel(f"{name} command [deg]")
        for s in (-1.0, 1.0):
            axes[3][col].axhline(s * DELTA_RATE_MAX / DEG, color="k", lw=0.8, ls="-.")
        axes[3][col].set_ylabel("command rate [deg/s]")
        axes[3][col].set_ylim(-3.0 * DELTA_RATE_MAX / DEG, 3.0 * DELTA_RATE_MAX / DEG)
        axes[0][col].set_title("whole climb" if col == 0 else f"first {SURFACES_ZOOM:g} s",
                               fontsize=9)
    for row in range(4):
        if row < 3:
            _zoom(axes[row][1])
        else:
            axes[row][1].set_xlim(0.0, SURFACES_ZOOM)
        _below(axes[row][0])
    fig.suptitle(f"Control inputs (commands of law 3) without and with the deflection "
                 f"guidance; limits +-{DELTA_MAX / DEG:g} deg, +-{DELTA_RATE_MAX / DEG:g} deg/s "
                 f"(after the paper's Fig. 2)", fontsize=10)
    return _save(fig, [ax for row in axes for ax in row], path)


def surfaces_fig3_velocity(path: Path, without, with_) -> Path:
    """Seed Fig. 3 for both runs: V and V_ref; h and h_ref (the climb changes qbar)."""
    plt = _plt()
    fig, ((v, v_zoom), (h, h_zoom)) = plt.subplots(2, 2, figsize=(11.0, 7.0))
    for frame, label, style in _surface_runs(without, with_):
        for ax in (v, v_zoom):
            ax.plot(frame["time"], frame["plant.V"], label=f"V, {label}", **style)
            ax.plot(frame["time"], frame["guidance.V_ref"], label=f"V_ref, {label}",
                    **{**style, "lw": 0.7, "ls": ":"})
        for ax in (h, h_zoom):
            ax.plot(frame["time"], frame["plant.h"], label=f"h, {label}", **style)
            ax.plot(frame["time"], frame["guidance.h_ref"], label=f"h_ref, {label}",
                    **{**style, "lw": 0.7, "ls": ":"})
    v.set_ylabel("velocity [ft/s]")
    v_zoom.set_ylabel("velocity [ft/s]")
    h.set_ylabel("altitude [ft]")
    h_zoom.set_ylabel("altitude [ft]")
    for ax in (v_zoom, h_zoom):
        _zoom(ax)
    v.legend(fontsize=7, loc="lower right")
    h.legend(fontsize=7, loc="lower right")
    fig.suptitle("Velocity and altitude with their references (after the paper's Fig. 3)",
                 fontsize=10)
    return _save(fig, (v, v_zoom, h, h_zoom), path)


def surfaces_fig4_kappa_rho(path: Path, without, with_) -> Path:
    """Seed Fig. 4 for both runs: kappa and rho of the prefilter's guidance; kappa_h
    and rho_h of the deflection guidance (without it kappa_h is the fixed omega_h)."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 10.0))
    for frame, label, style in _surface_runs(without, with_):
        t = frame["time"]
        for ax, column in zip(axes, ("guidance.kappa", "guidance.rho", "guidance.kappa_h",
                                     "guidance.rho_h")):
            if column in frame:
                ax.plot(t, frame[column], label=label, **style)
    for ax, text in zip(axes, ("kappa [1/s]", "rho [-]", "kappa_h [rad/s]", "rho_h [-]")):
        ax.set_ylabel(text)
        ax.legend(fontsize=7, loc="best")
    axes[0].set_title("Parameters of the guidance (after the paper's Fig. 4)")
    return _save(fig, axes, path)


def surfaces_figures(out, without=None, with_=None) -> list[Path]:
    """The surfaces scenario's figures into out (both runs in each); their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return [surfaces_fig2_inputs(out / "surfaces_fig2_inputs.png", without, with_),
            surfaces_fig3_velocity(out / "surfaces_fig3_velocity.png", without, with_),
            surfaces_fig4_kappa_rho(out / "surfaces_fig4_kappa_rho.png", without, with_)]
