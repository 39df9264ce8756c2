"""Helpers for figures of long records."""

from __future__ import annotations

import numpy as np

__all__ = ["envelope"]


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
    idx = np.minimum(np.arange(m), n - 1).reshape(buckets, per)
    vals = y[idx]
    lo = np.take_along_axis(idx, np.argmin(np.where(np.isnan(vals), np.inf, vals), axis=1)[:, None], 1)
    hi = np.take_along_axis(idx, np.argmax(np.where(np.isnan(vals), -np.inf, vals), axis=1)[:, None], 1)
    keep = np.unique(np.concatenate([lo[:, 0], hi[:, 0]]))
    return t_s[keep], y[keep]
