"""Pulls of the tether, found in the load-cell record: onset, end and peak of each.

A pull is a stretch where the (lightly smoothed) force rises clearly above the slack
baseline.  The baseline is a low percentile of the record, the noise its robust spread
around it; a pull must exceed ``baseline + max(k·noise, fraction·(peak - baseline))``, last
at least ``min_duration_s``, and gaps shorter than ``merge_gap_s`` are merged.  Its onset is
the last time before that crossing at which the force was still within ``onset_fraction``
of the pull's height above the baseline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexaid.errors import InputError

__all__ = ["Pull", "detect_pulls"]


@dataclass(frozen=True)
class Pull:
    """One pull of the tether.

    Attributes
    ----------
    onset_s : float [s]   where the force leaves the baseline
    end_s : float [s]     where it falls back below the detection level
    peak_n : float [N]    largest force above the baseline during the pull
    peak_s : float [s]    when it is reached
    """

    onset_s: float
    end_s: float
    peak_n: float
    peak_s: float

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"onset_s": self.onset_s, "end_s": self.end_s, "peak_n": self.peak_n,
                "peak_s": self.peak_s}


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    k = np.ones(n) / n
    pad = np.concatenate([np.repeat(x[:1], n), x, np.repeat(x[-1:], n)])
    return np.convolve(pad, k, mode="same")[n:-n]


def detect_pulls(t_s: np.ndarray, force_n: np.ndarray, min_height_n: float = 0.5,
                 noise_factor: float = 8.0, level_fraction: float = 0.2,
                 onset_fraction: float = 0.05, min_duration_s: float = 0.5,
                 merge_gap_s: float = 1.0, smooth_s: float = 0.1,
                 min_relative_height: float = 0.3) -> list[Pull]:
    """Find the pulls in a load-cell record.

    Parameters
    ----------
    t_s : ndarray (N,) [s]
        Sample times (any clock), increasing.
    force_n : ndarray (N,) [N]
        Tension, or the magnitude of a 3-axis force.
    min_height_n : float [N]
        Smallest pull (peak above the baseline) that counts.
    noise_factor : float [-]
        The detection level is at least this many noise spreads above the baseline.
    level_fraction : float [-]
        ... and at least this fraction of the record's largest rise.
    onset_fraction : float [-]
        The onset is where the force was last within this fraction of the pull's height.
    min_duration_s, merge_gap_s, smooth_s : float [s]
    min_relative_height : float [-]
        A pull lower than this fraction of the largest one is not counted (a rebound of the
        elastic tether after a release is not a pull).

    Returns
    -------
    list of Pull
        In time order; empty when the record shows no pull.
    """
    t = np.asarray(t_s, float)
    f = np.asarray(force_n, float)
    if t.ndim != 1 or f.shape != t.shape or t.size < 8:
        raise InputError(f"load-cell record of shape {f.shape} with {t.size} times: need a 1-D "
                         "force with at least 8 samples")
    dt = float(np.median(np.diff(t)))
    fs = _smooth(f, max(int(round(smooth_s / dt)), 1))
    base = float(np.percentile(fs, 10))
    low = f[fs <= np.percentile(fs, 30)]
    noise = 1.4826 * float(np.median(np.abs(low - np.median(low)))) if low.size else 0.0
    rise = float(fs.max() - base)
    if rise < min_height_n:
        return []
    level = base + max(noise_factor * noise, level_fraction * rise, 0.5 * min_height_n)
    above = fs > level
    # runs of "above"
    edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(int), [0]])))
    runs = [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2])]
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and (t[a] - t[merged[-1][1] - 1]) < merge_gap_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    pulls: list[Pull] = []
    for a, b in merged:
        if t[b - 1] - t[a] < min_duration_s:
            continue
        seg = fs[a:b]
        k = int(np.argmax(seg))
        height = float(seg[k] - base)
        if height < min_height_n:
            continue
        thr = base + onset_fraction * height
        j = a
        while j > 0 and fs[j - 1] > thr:
            j -= 1
        pulls.append(Pull(onset_s=float(t[j]), end_s=float(t[b - 1]), peak_n=height,
                          peak_s=float(t[a + k])))
    if pulls:
        top = max(p.peak_n for p in pulls)
        pulls = [p for p in pulls if p.peak_n >= min_relative_height * top]
    return pulls
