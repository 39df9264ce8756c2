"""Figures (issue 17): Fig. 7 marks the flown τ and τ_max, the replay figure overlays the
logged online d̂, and legends sit outside the data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hexaid.io import Vehicle, read_flight
from hexaid.io.loadcell import read_loadcell

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "tether"


@pytest.fixture(scope="module")
def figs():
    from hexaid.report import build_report
    from hexaid.report.figures import report_figures

    flight = read_flight(next(SAMPLE.glob("flight.*")))
    rep = build_report(flight, Vehicle.load(SAMPLE / "vehicle.toml"),
                       read_loadcell(SAMPLE / "loadcell.csv"))
    return rep, report_figures(rep), flight


def _outside(fig, legend, ax) -> bool:
    """The legend's box does not overlap the axes' data area (display coordinates)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    lb, ab = legend.get_window_extent(r), ax.get_window_extent(r)
    return lb.y0 >= ab.y1 - 1 or lb.x0 >= ab.x1 - 1 or lb.x1 <= ab.x0 + 1 or lb.y1 <= ab.y0 + 1


def test_fig7_marks_the_flown_tau_and_tau_max(figs):
    rep, f, _ = figs
    fig = f["tau"]
    labels = [line.get_label() for line in fig.axes[0].lines]
    flown = [x for x in labels if x.startswith("flown τ")]
    assert flown == [f"flown τ = {rep.tau_s:g} s"]
    assert any(x.startswith("τ_max (rejection) = ") for x in labels)
    thick = [line for line in fig.axes[0].lines if line.get_label() == flown[0]]
    assert thick[0].get_linewidth() == 3.0
    assert _outside(fig, fig.axes[0].get_legend(), fig.axes[0])


def test_report_figure_legends_do_not_cover_data(figs):
    _, f, _ = figs
    for key in ("disturbance", "alignment"):
        fig = f[key]
        ax = next(a for a in fig.axes if a.get_legend() is not None)
        assert _outside(fig, ax.get_legend(), ax), key


def test_replay_figure_overlays_the_logged_online_d_hat(figs):
    from hexaid.dob import replay
    from hexaid.dob.plots import plot_d_hat

    rep, _, flight = figs
    assert flight.has("dob_d_hat")
    r = replay(flight, Vehicle.load(SAMPLE / "vehicle.toml"), mode="dob")
    fig = plot_d_hat(r, flight=flight)
    lines = {line.get_label(): line for line in fig.axes[0].lines}
    online = lines["d̂ logged online"]
    ch = flight.channel("dob_d_hat")
    assert np.nanmax(online.get_ydata()) == pytest.approx(np.nanmax(ch.values[:, 0]))
    assert _outside(fig, fig.axes[0].get_legend(), fig.axes[0])
    assert "d̂ logged online" not in {ln.get_label() for ln in plot_d_hat(r).axes[0].lines}


@pytest.mark.parametrize("fig_dpi, face", [(100, "white"), (72, "white"), (100, "none")])
def test_figure_png_has_the_pixels_savefig_writes_without_their_alpha(fig_dpi, face):
    """The report's PNG (RGB, zlib level 3) against matplotlib's own ``savefig`` (RGBA, level
    6) of the same figure: the same pixels, every alpha 255, the size of 100 dpi; a
    transparent figure keeps its alpha."""
    import io

    from matplotlib.figure import Figure
    from PIL import Image

    from hexaid.plotting import fixed_margins
    from hexaid.report.html import figure_png

    def fig():
        f = Figure(figsize=(4.0, 2.5), dpi=fig_dpi, facecolor=face,
                   layout=fixed_margins(top_in=0.35))
        ax = f.subplots()
        t = np.linspace(0.0, 10.0, 500)
        ax.plot(t, np.sin(t), lw=1.1, label="sin")
        ax.plot(t, np.cos(t), ls="--", alpha=0.8, label="cos")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
        ax.set_title("d̂ [m/s²]", y=1.0)
        return f

    ref = io.BytesIO()
    fig().savefig(ref, format="png", dpi=100)
    ref_im, png = Image.open(io.BytesIO(ref.getvalue())), figure_png(fig())
    ours = Image.open(io.BytesIO(png))
    assert (ref_im.mode, ours.mode) == ("RGBA", "RGB" if face == "white" else "RGBA")
    assert ours.size == ref_im.size == (400, 250)
    rgba = np.asarray(ref_im)
    if face == "white":
        assert rgba[..., 3].min() == 255
        rgba = rgba[..., :3]
    else:
        assert rgba[..., 3].min() == 0
    np.testing.assert_array_equal(np.asarray(ours), rgba)
    assert round(ours.info["dpi"][0]) == 100


def test_figure_png_gives_the_figure_back_at_its_own_dpi_when_drawing_fails():
    """A figure whose drawing raises (a malformed mathtext label) keeps the caller's dpi:
    :func:`figure_png` draws at 100 dpi and must restore the figure's own 72 even then."""
    from matplotlib.figure import Figure

    from hexaid.report.html import figure_png

    f = Figure(figsize=(3.0, 2.0), dpi=72)
    f.subplots().set_title(r"$\frac{1}$")            # mathtext's parser refuses it at draw time
    with pytest.raises(ValueError):
        figure_png(f)
    assert f.dpi == 72
    assert figure_png(Figure(figsize=(3.0, 2.0), dpi=72)).startswith(b"\x89PNG")
