"""Pulls of the tether, found in the load-cell record: onset, end and peak of each.

A pull is a stretch where the smoothed force (0.5 s moving average) rises clearly above the
slack baseline.  The baseline is a low percentile of the record, the noise its robust spread
around it; a pull starts when the force exceeds ``baseline + max(k·noise, level_fraction ·
(peak - baseline))`` and ends when it falls below ``release_fraction`` of that rise
(hysteresis), must last at least ``min_duration_s``, and releases shorter than
``merge_gap_s`` are merged.  Its onset is
found by walking back from that crossing along the rising edge of the smoothed record to
the trough before it (the tether need not go slack between two pulls), then taking the
last time the lightly smoothed force was within ``onset_fraction`` of the pull's height
above that trough.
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
                 noise_factor: float = 8.0, level_fraction: float = 0.5,
                 release_fraction: float = 0.2,
                 onset_fraction: float = 0.05, min_duration_s: float = 1.5,
                 merge_gap_s: float = 0.3, smooth_s: float = 0.1,
                 segment_smooth_s: float = 0.5,
                 min_relative_height: float = 0.3, max_onset_search_s: float = 3.0
                 ) -> list[Pull]:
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
    release_fraction : float [-]
        A pull ends when the smoothed force falls below this fraction of the largest rise
        (hysteresis: an elastic tether oscillates during a hold).
    onset_fraction : float [-]
        The onset is where the force was last within this fraction of the pull's height.
    min_duration_s, merge_gap_s : float [s]
    smooth_s, segment_smooth_s : float [s]
        Moving-average windows for the onsets (light) and for finding the pulls (heavy:
        an elastic tether oscillates by a few newtons at a few hertz).
    max_onset_search_s : float [s]
        The onset is searched at most this long before the detection level is crossed.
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
    fl = _smooth(f, max(int(round(smooth_s / dt)), 1))          # light: onsets
    fs = _smooth(f, max(int(round(segment_smooth_s / dt)), 1))  # heavy: segmentation
    base = float(np.percentile(fs, 10))
    low = f[fl <= np.percentile(fl, 30)]
    noise = 1.4826 * float(np.median(np.abs(low - np.median(low)))) if low.size else 0.0
    rise = float(fs.max() - base)
    if rise < min_height_n:
        return []
    level = base + max(noise_factor * noise, level_fraction * rise, 0.5 * min_height_n)
    release = base + max(0.5 * noise_factor * noise, release_fraction * rise,
                         0.25 * min_height_n)
    pulls: list[Pull] = []
    ordered = bool(np.all(t[1:] >= t[:-1]))
    for a, b in _segments(t, fs, level, release, merge_gap_s):
        if t[b - 1] - t[a] < min_duration_s:
            continue
        p = _pull(t, fl, a, b, pulls[-1].end_s if pulls else -np.inf, onset_fraction,
                  max_onset_search_s, min_height_n, ordered)
        if p is not None:
            pulls.append(p)
    if pulls:
        top = max(p.peak_n for p in pulls)
        pulls = [p for p in pulls if p.peak_n >= min_relative_height * top]
    return pulls


def _segments(t: np.ndarray, fs: np.ndarray, level: float, release: float, merge_gap_s: float
              ) -> list[list[int]]:
    """Index ranges ``[a, b)`` of the pulls in the smoothed force ``fs`` [N].

    Hysteresis: a pull starts above ``level`` [N] and ends when the force falls below
    ``release`` [N]; a release shorter than ``merge_gap_s`` [s] is an oscillation of the
    tether, not a new pull, and joins its neighbours.
    """
    merged = _hysteresis_runs(fs, level, release)
    joined: list[list[int]] = []
    for a, b in merged:
        if joined and (t[a] - t[joined[-1][1] - 1]) < merge_gap_s:
            joined[-1][1] = b
        else:
            joined.append([a, b])
    return joined


def _hysteresis_runs(fs: np.ndarray, level: float, release: float) -> list[list[int]]:
    """The runs ``[a, b)`` of the samples of ``fs`` inside a pull: from a sample above
    ``level`` until the first after it below ``release`` (not included).

    With ``release <= level`` (a sample is never both), a sample is inside when the last
    sample up to it that was above ``level`` or below ``release`` was above, so the runs
    follow from a running index of those samples (arrays, not a loop over the samples:
    0.04 s for an hour at 100 Hz); otherwise the samples are taken one by one."""
    fs = np.asarray(fs)
    if not release <= level:
        return _runs_one_by_one(fs, level, release)
    on = fs > level
    decided = on | (fs < release)
    last = np.maximum.accumulate(np.where(decided, np.arange(fs.size), -1))
    inside = np.zeros(fs.size + 2, dtype=np.int8)
    inside[1:-1] = (last >= 0) & on[np.maximum(last, 0)]
    edges = np.flatnonzero(np.diff(inside))       # starts and ends of the runs, in turn
    return [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2])]


def _runs_one_by_one(fs: np.ndarray, level: float, release: float) -> list[list[int]]:
    """:func:`_hysteresis_runs` taking the samples one by one (any ``level`` and
    ``release``: a sample both above and below is a start outside a pull, an end inside)."""
    runs: list[list[int]] = []
    inside = False
    for i, v in enumerate(fs):
        if not inside and v > level:
            runs.append([i, i + 1])
            inside = True
        elif inside:
            if v < release:
                inside = False
            else:
                runs[-1][1] = i + 1
    return runs


def _pull(t: np.ndarray, fl: np.ndarray, a: int, b: int, prev_end: float, onset_fraction: float,
          max_onset_search_s: float, min_height_n: float, ordered: bool = False) -> Pull | None:
    """The pull of the range ``[a, b)`` of the lightly smoothed force ``fl`` [N], or None
    when it is lower than ``min_height_n`` [N].

    The onset is the last time before the rise that the force was still within
    ``onset_fraction`` of the pull's height above the lowest point before it, searched at
    most ``max_onset_search_s`` [s] back and not before ``prev_end`` [s], the previous
    pull's end (the tether need not go slack between pulls).  ``ordered``: ``t`` does not
    decrease, so the searched samples are found by bisection (the same ones).
    """
    seg = fl[a:b]
    k = int(np.argmax(seg))
    lo = max(t[a] - max_onset_search_s, prev_end)
    if ordered:
        idx = np.arange(np.searchsorted(t, lo, side="left"), np.searchsorted(t, t[a], side="right"))
    else:
        idx = np.flatnonzero((t >= lo) & (t <= t[a]))
    if idx.size == 0:
        idx = np.array([a])
    trough = float(fl[idx].min())
    height = float(seg[k] - trough)
    if height < min_height_n:
        return None
    thr = trough + onset_fraction * height
    low_idx = idx[fl[idx] <= thr]
    onset = int(low_idx[-1]) if low_idx.size else int(idx[0])
    return Pull(onset_s=float(t[onset]), end_s=float(t[b - 1]), peak_n=height,
                peak_s=float(t[a + k]))
