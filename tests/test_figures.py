"""The climb's figures: every panel labelled, no legend over a curve's panel, the
two Phi_ch curves apart, kappa* drawn in Fig. 4."""
from __future__ import annotations

import math

import matplotlib
import pandas as pd
import pytest

from studies import figures

matplotlib.use("Agg")


def frame(stop: float, choked_at: float | None = None, kappa_star: float | None = 75.0):
    t = [i * 0.02 for i in range(int(stop / 0.02) + 1)]
    f = pd.DataFrame({"time": t, "plant.Phi": [0.3 + 0.001 * x for x in t],
                      "plant.Phi_ch": [0.6 + 0.001 * x for x in t],
                      "plant.delta_c": [-0.01] * len(t), "plant.delta_e": [0.2] * len(t),
                      "plant.V": [9000.0 + x for x in t], "guidance.V_ref": [9000.0 + x for x in t],
                      "guidance.kappa": [75.0 * (1 - math.exp(-x)) for x in t],
                      "guidance.rho": [1.0 / (1 + x) for x in t],
                      "plant.choked": [choked_at is not None and x >= choked_at for x in t]})
    if kappa_star is not None:
        f.attrs["run"] = {"parameters": {"guidance.kappa_star": kappa_star}}
    return f


@pytest.fixture
def drawn(monkeypatch):
    """The matplotlib figures the module draws, kept open."""
    kept = []
    plt = figures._plt()
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    for fig in kept:
        close(fig)


def test_fig2_labels_every_panel_and_keeps_legends_outside(drawn, tmp_path):
    figures.fig2_inputs(tmp_path / "f2.png", frame(300.0), frame(5.3, choked_at=0.02))
    (fig,) = drawn
    axes = fig.axes
    assert len(axes) == 4
    for ax in axes:
        assert ax.get_xlabel() == "time [s]" and ax.get_ylabel()
        legend = ax.get_legend()
        assert legend is not None
        box, panel = legend.get_window_extent(), ax.get_window_extent()
        assert box.y1 <= panel.y0  # under the panel: it hides no curve
    # the unguided run's window shows its seconds, not a spike on the 300 s axis
    assert axes[1].get_xlim() == (0.0, 6.0)
    styles = {line.get_label(): (line.get_color(), line.get_linestyle())
              for line in axes[1].get_lines()}
    assert (styles["Phi_ch, with adaptive guidance"]
            != styles["Phi_ch, without guidance (kappa fixed)"])


def test_fig4_draws_kappa_star(drawn, tmp_path):
    figures.fig4_kappa_rho(tmp_path / "f4.png", frame(10.0))
    (fig,) = drawn
    labels = [line.get_label() for ax in fig.axes[:2] for line in ax.get_lines()]
    assert labels.count("kappa* = 75 1/s") == 2
    assert all(ax.get_xlabel() == "time [s]" for ax in fig.axes)


def test_fig4_without_a_known_kappa_star_draws_none(drawn, tmp_path):
    figures.fig4_kappa_rho(tmp_path / "f4.png", frame(10.0, kappa_star=None))
    (fig,) = drawn
    assert not any("kappa*" in line.get_label() for ax in fig.axes for line in ax.get_lines())


def test_dimensionless_units_are_written_one_way():
    import inspect

    from hypersonic.vehicle import spline_fit
    for module in (figures, spline_fit):
        assert " [1]" not in inspect.getsource(module)  # a label, not an index
