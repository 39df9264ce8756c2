"""Index ranges of the identification grid: a holdout split, windows a fit cannot explain,
and range arithmetic (plain lists of ``(start, end)`` grid indices, ``end`` exclusive)."""

from __future__ import annotations

import numpy as np

__all__ = ["split_holdout", "outlier_windows", "subtract_ranges", "merge_ranges", "padded_ranges",
           "range_indices",
           "OUTLIER_WINDOW_S", "OUTLIER_FACTOR", "OUTLIER_ROUNDS"]


def range_indices(ranges) -> np.ndarray:
    """The grid indices of ``ranges`` (``(start, end)`` pairs, ``end`` exclusive), one
    range after the other, as one int64 array (empty for no ranges)."""
    if not ranges:
        return np.zeros(0, np.int64)
    return np.concatenate([np.arange(a, b) for a, b in ranges])


def split_holdout(ranges: list[tuple[int, int]], fraction: float, min_samples: int
                  ) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """``(estimation, holdout)`` ranges: the last ``fraction`` of the samples held out
    (empty holdout when it would be shorter than ``min_samples``)."""
    total = sum(b - a for a, b in ranges)
    want = int(round(fraction * total))
    if want < min_samples or total - want < min_samples:
        return list(ranges), []
    est, hold = [], []
    left = want
    for a, b in reversed(ranges):
        n = b - a
        if left <= 0:
            est.insert(0, (a, b))
        elif n <= left:
            hold.insert(0, (a, b))
            left -= n
        else:
            est.insert(0, (a, b - left))
            hold.insert(0, (b - left, b))
            left = 0
    return est, hold


#: [s] windows of the outlier check, the factor over the median window RMS, rounds at most
OUTLIER_WINDOW_S = 5.0
OUTLIER_FACTOR = 3.0
OUTLIER_ROUNDS = 3


def outlier_windows(residuals: np.ndarray, ranges: list[tuple[int, int]], window: int,
                    factor: float = OUTLIER_FACTOR) -> list[tuple[int, int]]:
    """Windows of ``ranges`` whose residual RMS exceeds ``factor`` × the median window's.

    Parameters
    ----------
    residuals : ndarray
        The fit's residuals, the ranges' samples concatenated in order.
    ranges : list of (int, int)
        Grid index ranges ``[a, b)``.
    window : int [samples]
        Window length (a range's last window takes a remainder shorter than half of it).
    factor : float

    Returns
    -------
    list of (int, int)
        Grid index ranges of the outlying windows (none when there are under 4 windows).
    """
    wins, rms = [], []
    pos = 0
    for a, b in ranges:
        edges = list(range(a, b, window))
        if len(edges) > 1 and b - edges[-1] < window // 2:
            edges.pop()
        for w0, w1 in zip(edges, edges[1:] + [b]):
            r = residuals[pos + w0 - a:pos + w1 - a]
            wins.append((w0, w1))
            rms.append(float(np.sqrt(np.mean(r * r))))
        pos += b - a
    if len(wins) < 4:
        return []
    lim = factor * float(np.median(rms))
    return [w for w, v in zip(wins, rms) if v > lim]


def subtract_ranges(ranges: list[tuple[int, int]], cut: list[tuple[int, int]]
                    ) -> list[tuple[int, int]]:
    """``ranges`` less the sub-ranges ``cut`` (each inside one of them), in order."""
    out = []
    for a, b in ranges:
        pieces = [(a, b)]
        for c0, c1 in cut:
            nxt = []
            for p0, p1 in pieces:
                if c1 <= p0 or c0 >= p1:
                    nxt.append((p0, p1))
                    continue
                if c0 > p0:
                    nxt.append((p0, c0))
                if c1 < p1:
                    nxt.append((c1, p1))
            pieces = nxt
        out += pieces
    return out


def merge_ranges(ranges: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Sorted ranges with touching or overlapping ones joined."""
    out: list[tuple[int, int]] = []
    for a, b in sorted(ranges):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def padded_ranges(ranges: list[tuple[int, int]], n: int, before: int, after: int
                  ) -> list[tuple[int, int]]:
    """``ranges`` each widened by ``before`` / ``after`` samples, clipped to ``[0, n)`` and
    merged (:func:`merge_ranges`): the stretches of a record of ``n`` samples that work on
    the ranges with those margins reads."""
    return merge_ranges([(max(0, a - before), min(n, b + after)) for a, b in ranges])
