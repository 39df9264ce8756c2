"""The plotting envelope keeps every peak of a long record."""

from __future__ import annotations

import numpy as np

from hexaid.plotting import envelope


def test_envelope_keeps_extremes_and_order():
    rng = np.random.default_rng(0)
    t = np.arange(900_000) / 250.0
    y = np.sin(0.3 * t) + 0.05 * rng.standard_normal(t.size)
    y[123_457] = 9.0          # a one-sample spike
    y[700_001] = -7.0
    tt, yy = envelope(t, y, max_points=4000)
    assert tt.size <= 4000
    assert np.all(np.diff(tt) > 0)
    assert yy.max() == 9.0 and yy.min() == -7.0
    # every bucket's range is kept: the thinned series spans the same band locally
    k = np.searchsorted(tt, 1000.0)
    assert abs(yy[k] - np.sin(0.3 * tt[k])) < 0.5
    # short records come back as they are
    t2, y2 = envelope(t[:100], y[:100])
    assert t2 is t[:100] or np.array_equal(t2, t[:100])
    assert np.array_equal(y2, y[:100])


def _envelope_by_index(t_s, y, max_points=4000):
    """The envelope as first written (a gather through a clamped index array): the
    reference the reshaped version must equal index for index."""
    y = np.asarray(y, dtype=float)
    n = y.shape[0]
    buckets = max(max_points // 2, 1)
    if n <= max_points:
        return t_s, y
    per = int(np.ceil(n / buckets))
    idx = np.minimum(np.arange(per * buckets), n - 1).reshape(buckets, per)
    vals = y[idx]
    lo = np.take_along_axis(idx, np.argmin(np.where(np.isnan(vals), np.inf, vals), axis=1)[:, None], 1)
    hi = np.take_along_axis(idx, np.argmax(np.where(np.isnan(vals), -np.inf, vals), axis=1)[:, None], 1)
    keep = np.unique(np.concatenate([lo[:, 0], hi[:, 0]]))
    return t_s[keep], y[keep]


def test_envelope_equals_the_index_gather_it_replaced():
    """Ties, NaN (single, runs, whole buckets, at the end), constant tails and lengths that
    do not divide into the buckets: the same kept samples as the reference."""
    rng = np.random.default_rng(1)
    for n, mp in ((900_001, 4000), (10_007, 1000), (4_001, 4000), (12_345, 7), (5_000, 2)):
        t = np.arange(n) / 250.0
        for kind in range(5):
            y = np.round(rng.standard_normal(n), 1)          # many ties
            if kind == 1:
                y[rng.integers(0, n, n // 50)] = np.nan
            elif kind == 2:
                y[n // 3:n // 2] = np.nan                     # whole buckets of NaN
            elif kind == 3:
                y[-(n // 7):] = np.nan                        # the padded last bucket NaN
            elif kind == 4:
                y[-(n // 5):] = 2.5                           # a constant tail
            a, b = envelope(t, y, mp), _envelope_by_index(t, y, mp)
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1], equal_nan=True), (n, kind)


def test_decade_labels_are_the_powers_of_ten_as_text():
    """The Bode figure's log axis says 10⁻¹ … 10³ without mathtext; other ticks say the number."""
    from hexaid.analysis import plot_fig7
    from hexaid.plotting import decade_label

    assert [decade_label(x) for x in (0.1, 1.0, 10.0, 1000.0, 1e-5)] == [
        "10⁻¹", "10⁰", "10¹", "10³", "10⁻⁵"]
    assert decade_label(2.0) == "2" and decade_label(0.3) == "0.3" and decade_label(0.0) == "0"
    fig = plot_fig7(0.1)
    fig.canvas.draw()
    shown = [t.get_text() for t in fig.axes[1].get_xticklabels() if t.get_visible()]
    assert {"10⁻¹", "10⁰", "10¹", "10²", "10³"} <= set(shown)
    assert not any("$" in s for s in shown)


def test_fixed_margins_place_the_axes_and_make_room_for_an_outside_legend():
    """The grid of axes sits at the margins given in inches; a legend right of its axes
    (its width measured) ends inside the figure, and one inside needs no room."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from hexaid.plotting import fixed_margins

    for outside in (False, True):
        fig = Figure(figsize=(8.0, 5.0), dpi=100, layout=fixed_margins(
            left_in=0.8, right_in=0.2, top_in=0.5, bottom_in=0.6, gap_in=0.3))
        axs = fig.subplots(2, 1, sharex=True)
        axs[0].plot([0, 1], [0, 1], label="a rather long legend entry, 40 chars")
        if outside:
            leg = axs[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        else:
            leg = axs[0].legend(loc="lower right")
        FigureCanvasAgg(fig).draw()
        top, bottom = (ax.get_position() for ax in axs)
        assert np.isclose(top.x0 * 8.0, 0.8) and np.isclose(bottom.y0 * 5.0, 0.6)
        assert np.isclose((1.0 - top.y1) * 5.0, 0.5)
        assert np.isclose((top.y0 - bottom.y1) * 5.0, 0.3)       # the gap between rows
        box = leg.get_window_extent()
        if outside:
            assert box.x0 > top.x1 * 800 and abs(box.x1 - (800 - 20)) < 0.5  # 0.2 in from the edge
            assert (1.0 - top.x1) * 8.0 > 0.2 + box.width / 100
        else:
            assert np.isclose((1.0 - top.x1) * 8.0, 0.2)


def test_ticks_in_view_draw_the_same_ticks_labels_and_pixels_making_fewer():
    """Two figures drawn alike, one with :func:`hexaid.plotting.ticks_in_view`: the same
    tick locations, labels and offset text drawn on every axis (linear with an offset, log
    with minor ticks, shared x), the same pixels, and no tick made out of view."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from hexaid.plotting import decade_labels, ticks_in_view

    def fig(in_view):
        f = Figure(figsize=(5.0, 6.0), dpi=60)
        lin, shared, log = f.subplots(3, 1)
        shared.sharex(lin)
        t = np.linspace(0.0, 37.3, 300)
        lin.plot(t, 1.0e5 + 0.37 * np.sin(t))            # y labels with an offset (+1e5)
        shared.plot(t, np.cos(t) * 2.6)
        w = np.geomspace(0.1, 1000.0, 200)
        log.semilogx(w, -20 * np.log10(1 + w))
        log.grid(True, which="both")
        decade_labels(log.xaxis)
        if in_view:
            ticks_in_view(f)
        canvas = FigureCanvasAgg(f)
        canvas.draw()
        return f, np.asarray(canvas.buffer_rgba())

    (old, old_px), (new, new_px) = fig(False), fig(True)
    made_old = made_new = 0
    for a_old, a_new in zip(old.axes, new.axes):
        for name in ("xaxis", "yaxis"):
            x_old, x_new = getattr(a_old, name), getattr(a_new, name)
            drawn_old, drawn_new = x_old._update_ticks(), x_new._update_ticks()
            assert [t.get_loc() for t in drawn_new] == [t.get_loc() for t in drawn_old]
            assert [t.label1.get_text() for t in drawn_new] == [
                t.label1.get_text() for t in drawn_old]
            assert x_new.offsetText.get_text() == x_old.offsetText.get_text()
            assert len(x_new.majorTicks) == sum(t in x_new.majorTicks for t in drawn_new)
            made_old += len(x_old.majorTicks) + len(x_old.minorTicks)
            made_new += len(x_new.majorTicks) + len(x_new.minorTicks)
    assert old.axes[0].yaxis.offsetText.get_text() == "+1e5"
    assert {"10⁻¹", "10³"} <= {t.label1.get_text() for t in old.axes[2].xaxis._update_ticks()}
    np.testing.assert_array_equal(new_px, old_px)
    assert made_new < made_old - 20


def test_ticks_in_view_label_with_every_location_the_locator_gave():
    """A formatter whose labels depend on all the locations (as ``ScalarFormatter``'s digits
    may) labels the ticks in view as it would have without :func:`ticks_in_view`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedLocator, Formatter

    from hexaid.plotting import ticks_in_view

    class OfAll(Formatter):
        def set_locs(self, locs):
            self.n = len(locs)

        def __call__(self, x, pos=None):
            return f"{x:g} of {self.n}"

    f = Figure(figsize=(3.0, 2.0), dpi=50)
    ax = f.subplots()
    ax.plot([0.5, 3.5], [0.0, 1.0])
    ax.set_xlim(0.5, 3.5)
    ax.xaxis.set_major_locator(FixedLocator([0.0, 1.0, 2.0, 3.0, 4.0]))
    ax.xaxis.set_major_formatter(OfAll())
    ticks_in_view(f)
    FigureCanvasAgg(f).draw()
    drawn = ax.xaxis._update_ticks()
    assert [t.label1.get_text() for t in drawn] == ["1 of 5", "2 of 5", "3 of 5"]
    assert len(ax.xaxis.majorTicks) == 3
