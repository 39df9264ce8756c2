"""Helpers for figures of long records."""

from __future__ import annotations

import numpy as np

__all__ = ["envelope", "decade_label", "decade_labels"]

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
