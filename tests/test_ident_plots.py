"""The identification plot (issue 17): it says and shades the window the fit used, and its
nominal curve carries the fitted offset, so it sits on the data.  The numbers drawn are
read back from the matplotlib figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hexaid.ident import identify
from hexaid.ident.plots import plot_channel
from hexaid.io import Vehicle, read_flight

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident"
#: the fit is asked to use these two stretches [s] (--interval)
INTERVALS = [(1.0, 14.0), (18.0, 38.0)]


@pytest.fixture(scope="module")
def ident():
    return identify(read_flight(SAMPLE / "flight.ulg"), Vehicle.load(SAMPLE / "vehicle.toml"),
                    INTERVALS)


def _line(ax, prefix: str):
    (line,) = [ln for ln in ax.get_lines() if str(ln.get_label()).startswith(prefix)]
    return np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)


def _xspan(patch) -> tuple[float, float]:
    """An axvspan's [x0, x1] (a Rectangle since matplotlib 3.9, a Polygon before)."""
    if hasattr(patch, "get_width"):
        return patch.get_x(), patch.get_x() + patch.get_width()
    xy = np.asarray(patch.get_xy())
    return float(xy[:, 0].min()), float(xy[:, 0].max())


def test_nominal_curve_carries_the_fitted_offset(ident):
    tr = ident.traces["thrust"]
    ax = plot_channel(ident, "thrust").axes[0]
    t, nominal = _line(ax, "nominal")
    _, measured = _line(ax, "measured")
    _, predicted = _line(ax, "e^(-s T_d)")
    ok = np.isfinite(nominal) & np.isfinite(measured) & np.isfinite(predicted)
    off = ident.thrust.offset_n
    assert tr.offset == off and abs(off) > 0.05               # a real offset [N]
    (label,) = [ln.get_label() for ln in ax.get_lines() if ln.get_label().startswith("nominal")]
    assert f"offset {off:+.3g} N" in label
    # on the data: the mean gap to the measured thrust is a small part of the offset, as it
    # is for the delayed prediction (without the offset the gap would be the offset itself)
    gap = float(np.mean(nominal[ok] - measured[ok]))
    assert abs(gap) < 0.2 * abs(off)
    assert abs(float(np.mean(predicted[ok] - measured[ok]))) < 0.2 * abs(off)
    assert abs(float(np.mean(nominal[ok] - off - measured[ok]))) > 0.8 * abs(off)
    # the drawn curve is the trace, in newtons, on the drawn window
    i0 = int(np.searchsorted(tr.t_s, t[0]))
    np.testing.assert_array_equal(nominal, tr.nominal[i0:i0 + t.size])


def test_plot_says_and_shades_the_fitted_window(ident):
    for ch, scale in (("roll", 180.0 / np.pi), ("thrust", 1.0)):
        tr = ident.traces[ch]
        ax1 = plot_channel(ident, ch, max_s=20.0).axes[0]
        t, measured = _line(ax1, "measured")
        i0 = int(np.searchsorted(tr.t_s, t[0]))
        np.testing.assert_allclose(measured, tr.measured[i0:i0 + t.size] * scale, rtol=1e-12)
        assert t[-1] - t[0] <= 20.0 + 1e-9
        # the fitted segments are the --interval stretches (to a sample)
        spans = [(tr.t_s[a], tr.t_s[b - 1]) for a, b in tr.ranges]
        assert len(spans) == 2
        for (a, b), (want_a, want_b) in zip(spans, INTERVALS):
            assert want_a - 0.01 <= a < want_a + 1.0 and want_b - 1.0 < b <= want_b + 0.01
        # said in the title: the window drawn and the segments fitted
        title = ax1.get_title()
        fitted = ", ".join(f"{a:.1f}-{b:.1f}" for a, b in spans)
        assert f"shown {t[0]:.1f}-{t[-1]:.1f} s of the fitted segments {fitted} s" in title
        # shaded: each span inside the window, clipped to it; the drawn data lies in them
        shaded = sorted(_xspan(p) for p in ax1.patches)
        want = sorted((max(a, t[0]), min(b, t[-1])) for a, b in spans
                      if b >= t[0] and a <= t[-1])
        assert len(shaded) == len(want) >= 1
        np.testing.assert_allclose(shaded, want, atol=1e-9)
        assert ax1.get_xlim() == pytest.approx((t[0], t[-1]))
