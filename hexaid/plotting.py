"""Helpers for figures of long records."""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["envelope", "pair_envelopes", "decade_label", "decade_labels", "fixed_margins",
           "ticks_in_view"]

_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def envelope(t_s: np.ndarray, y: np.ndarray, max_points: int = 4000
             ) -> tuple[np.ndarray, np.ndarray]:
    """Thin a long series for plotting while keeping every peak.

    The record is cut into ``max_points // 2`` buckets and each keeps its minimum and its
    maximum, in time order: at figure resolution the line looks the same as the full
    record (a figure is about a thousand pixels wide), and it draws in milliseconds.

    Parameters
    ----------
    t_s : ndarray (N,) [s]
    y : ndarray (N,)
    max_points : int
        Length of the result at most.

    Returns
    -------
    t_s, y : ndarray
        The kept samples (the input itself when it is short enough).
    """
    t_s = np.asarray(t_s)
    y = np.asarray(y, dtype=float)
    n = y.shape[0]
    buckets = max(max_points // 2, 1)
    if n <= max_points:
        return t_s, y
    per = int(np.ceil(n / buckets))
    m = per * buckets
    # the buckets as rows of a reshaped copy, the last one padded with the last sample
    # (its repeats never win over the sample itself: argmin/argmax take the first)
    vals = np.empty(m)
    vals[:n] = y
    vals[n:] = y[-1]
    vals = vals.reshape(buckets, per)
    nan = np.isnan(vals)
    if nan.any():       # NaN never wins, unless a bucket holds nothing else (its first)
        lo = np.argmin(np.where(nan, np.inf, vals), axis=1)
        hi = np.argmax(np.where(nan, -np.inf, vals), axis=1)
    else:
        lo, hi = np.argmin(vals, axis=1), np.argmax(vals, axis=1)
    start = np.arange(buckets) * per
    keep = np.unique(np.minimum(np.concatenate([start + lo, start + hi]), n - 1))
    return t_s[keep], y[keep]


def pair_envelopes(t_s: np.ndarray, before: np.ndarray | None, after: np.ndarray | None
                   ) -> tuple | None:
    """Per column ``k`` of two (N, m) records on ``t_s`` [s] (a command before and after a
    compensation), ``(envelope(t_s, before[:, k]), envelope(t_s, after[:, k]))``; None when
    either is None (:func:`hexaid.dob.plots.draw_command_pair` draws them)."""
    if before is None or after is None:
        return None
    return tuple((envelope(t_s, before[:, k]), envelope(t_s, after[:, k]))
                 for k in range(before.shape[1]))


def decade_label(x: float) -> str:
    """A log axis' tick label: ``10ⁿ`` in Unicode superscripts at a power of ten, else the
    number (``%g``)."""
    if x > 0:
        k = round(np.log10(x))
        if x == 10.0 ** k:
            return "10" + str(int(k)).translate(_SUPERSCRIPT)
    return f"{x:g}"


def decade_labels(axis) -> None:
    """Label the major ticks of a log ``axis`` (an ``Axes.xaxis``/``yaxis``) ``10ⁿ`` as
    text instead of matplotlib's mathtext ``$10^{n}$``: the same labels, without running
    the mathtext parser (about a quarter of a Bode figure's drawing time)."""
    from matplotlib.ticker import FuncFormatter

    axis.set_major_formatter(FuncFormatter(lambda x, _pos: decade_label(x)))


def ticks_in_view(fig) -> None:
    """Give every axis of ``fig`` (a matplotlib Figure, fully drawn on: scales set) only
    the ticks inside its view limits: the same ticks, labels and offset text drawn, without
    making the ones matplotlib's locators give beyond the limits, which it creates, places
    and labels and then does not draw.

    On the report's four figures of the 60-minute benchmark flight 269 ticks were made and
    189 drawn (a log axis' locators extend a decade past each end: Fig. 7's gave 55 ticks
    of which 40 are drawn, on each of its two axes); a tick costs 1-2 ms of CPU to make
    and update (issue 18).  The labels are made of all the locations and those in view kept
    (a linear axis' ``ScalarFormatter`` chooses its number of digits from all the
    locations it is given).  Axes that share an axis share its locator: it is wrapped once.
    """
    locator_cls, formatter_cls = _in_view_classes()
    from matplotlib.ticker import NullLocator

    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for ticker in (axis.major, axis.minor):
                if isinstance(ticker.locator, (locator_cls, NullLocator)):
                    continue
                locator = locator_cls(ticker.locator)
                formatter = formatter_cls(ticker.formatter, locator)
                # as Axis.set_major_locator/formatter do (set_axis; not the
                # isDefault flags, which would let a later set_scale reset them)
                locator.set_axis(axis)
                formatter.set_axis(axis)
                ticker.locator, ticker.formatter = locator, formatter
    fig.stale = True


@functools.cache
def _in_view_classes():
    """The locator and formatter :func:`ticks_in_view` installs (matplotlib subclasses, made
    on first use: matplotlib is imported then)."""
    from matplotlib.ticker import Formatter, Locator

    class InView(Locator):
        """The locations of ``inner`` inside the view limits, as ``Axis`` draws them (with
        a tolerance of 1e-10 of the interval, in the axis' scale); ``last``: ``inner``'s
        locations at the last call, ``kept`` which of them were given."""

        def __init__(self, inner):
            self.inner = inner
            self.last = self.kept = None

        def set_axis(self, axis):
            super().set_axis(axis)
            self.inner.set_axis(axis)

        def __call__(self):
            locs = np.asarray(self.inner(), dtype=float)
            transform = self.axis.get_transform()
            lo, hi = sorted(transform.transform(np.asarray(self.axis.get_view_interval(),
                                                           dtype=float)))
            tol = 1e-10 * (hi - lo)
            with np.errstate(invalid="ignore", divide="ignore"):
                at = transform.transform(locs) if locs.size else locs
            self.last, self.kept = locs, (at >= lo - tol) & (at <= hi + tol)
            return locs[self.kept]

        def tick_values(self, vmin, vmax):
            return self.inner.tick_values(vmin, vmax)

        def nonsingular(self, v0, v1):
            return self.inner.nonsingular(v0, v1)

        def view_limits(self, vmin, vmax):
            return self.inner.view_limits(vmin, vmax)

    class LabelsOfAll(Formatter):
        """``inner``'s labels of all the locations the locator's ``inner`` gave (its state,
        such as ``ScalarFormatter``'s digits and offset, made from them), of those kept."""

        def __init__(self, inner, locator):
            self.inner, self.locator = inner, locator

        def set_axis(self, axis):
            super().set_axis(axis)
            self.inner.set_axis(axis)

        def format_ticks(self, values):
            loc = self.locator
            if loc.last is not None and np.array_equal(np.asarray(values, dtype=float),
                                                       loc.last[loc.kept]):
                labels = self.inner.format_ticks(loc.last)
                return [lab for lab, k in zip(labels, loc.kept) if k]
            return self.inner.format_ticks(values)

        def __call__(self, x, pos=None):
            return self.inner(x, pos)

        def get_offset(self):
            return self.inner.get_offset()

        def format_data(self, value):
            return self.inner.format_data(value)

        def format_data_short(self, value):
            return self.inner.format_data_short(value)

        def set_locs(self, locs):
            self.inner.set_locs(locs)

    return InView, LabelsOfAll


_FIXED_MARGINS_ENGINE = None        # the layout-engine class, made on first use (matplotlib)


def fixed_margins(left_in: float = 0.85, right_in: float = 0.15, top_in: float = 0.4,
                  bottom_in: float = 0.5, gap_in: float = 0.15):
    """A matplotlib layout engine that places a figure's grid of axes by margins given in
    inches (``Figure(..., layout=fixed_margins(...))``), instead of constrained layout.

    Constrained layout measures every tick label, title and legend of the figure before it
    is drawn (and drawing measures them again): about a quarter of the CPU of drawing the
    report's figures of an hour's flight (0.39 of 1.64 CPU-s, issue 18).  Margins wide
    enough for the figure's text cost nothing to apply.  The one thing measured is each
    legend placed to the right of its axes (``bbox_to_anchor`` at x >= 1 of the axes),
    whose width is added to the right margin (its text varies with the flight).

    Parameters
    ----------
    left_in, right_in, top_in, bottom_in : float [in]
        The space between the figure's edges and the grid of axes (tick labels, axis
        labels, titles, a legend above the axes).
    gap_in : float [in]
        The space between rows (and columns) of axes.
    """
    global _FIXED_MARGINS_ENGINE
    if _FIXED_MARGINS_ENGINE is None:
        from matplotlib.layout_engine import LayoutEngine

        class FixedMargins(LayoutEngine):
            _adjust_compatible = True       # subplots_adjust is what it does
            _colorbar_gridspec = True

            def __init__(self, **kw):
                super().__init__()
                self._margins = kw

            def get(self):
                return dict(self._margins)

            def execute(self, fig):
                m = self._margins
                w, h = fig.get_size_inches()
                right = _right_margin_in(fig, m["right_in"], m["left_in"])
                axes = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
                grid = axes[0].get_subplotspec().get_gridspec() if axes else None
                rows, cols = (grid.nrows, grid.ncols) if grid is not None else (1, 1)
                height = max(h - m["top_in"] - m["bottom_in"] - (rows - 1) * m["gap_in"], 0.1)
                width = max(w - m["left_in"] - right - (cols - 1) * m["gap_in"], 0.1)
                fig.subplots_adjust(left=m["left_in"] / w, right=1.0 - right / w,
                                    bottom=m["bottom_in"] / h, top=1.0 - m["top_in"] / h,
                                    hspace=m["gap_in"] / (height / rows),
                                    wspace=m["gap_in"] / (width / cols))

        _FIXED_MARGINS_ENGINE = FixedMargins
    return _FIXED_MARGINS_ENGINE(left_in=left_in, right_in=right_in, top_in=top_in,
                                 bottom_in=bottom_in, gap_in=gap_in)


def _right_margin_in(fig, right_in: float, left_in: float) -> float:
    """The right margin [in] that fits ``right_in`` beside the widest legend placed right of
    its axes (its gap to them a fraction of the axes' width, as ``bbox_to_anchor`` gives it),
    or ``right_in`` when there is none."""
    w = fig.get_size_inches()[0]
    need = right_in
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None or not leg.get_visible():
            continue
        anchor = leg.get_bbox_to_anchor()
        if anchor.x0 < ax.bbox.x1 or ax.bbox.width <= 0:   # inside the axes, above or below
            continue
        gap = (anchor.x0 - ax.bbox.x1) / ax.bbox.width      # of the axes' width
        width = leg.get_window_extent().width / fig.dpi
        # right = right_in + width + gap * (w - left_in - right), solved for right
        need = max(need, (right_in + width + gap * (w - left_in)) / (1.0 + gap))
    return need
