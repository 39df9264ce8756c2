"""Helpers for figures of long records."""

from __future__ import annotations

import numpy as np

__all__ = ["envelope", "pair_envelopes", "decade_label", "decade_labels", "fixed_margins"]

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
