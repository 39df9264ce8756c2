"""Implausible timestamps: dropped with a warning, never used to size anything.

A few corrupt records (flipped bytes, a torn write) give timestamps far outside the
flight -- 5e12 s in a 60 s log, or a DataFlash duration of 2 283 years.  Everything
downstream that grids time (identification, replay, report) would allocate from them.

* :func:`drop_time_outliers` keeps, over all channels of a flight, the time span that holds
  most samples (gaps longer than :data:`BREAK_MIN_S` and :data:`BREAK_FACTOR` times a
  channel's median interval split a channel's time axis) and drops the samples outside it,
  with a warning per channel (count and first time); the flight's duration is taken from
  the channels when the log's own span comes from such timestamps.
* :func:`utc_from_epoch` -- a wall-clock stamp as a UTC datetime, or None outside
  2001-2100 (never an ``OverflowError`` / ``year 584240 is out of range``).
* :func:`longest_run` -- the longest stretch of a single time axis without such a gap
  (used for a load cell's own clock).
"""

from __future__ import annotations

import dataclasses
import math
from datetime import datetime, timezone

import numpy as np

from hexaid.errors import notice

__all__ = ["BREAK_MIN_S", "BREAK_FACTOR", "breaks", "drop_time_outliers", "longest_run",
           "utc_from_epoch"]

#: a gap in a time axis is a break (the two sides are not one recording) when longer than
#: both this [s] ...
BREAK_MIN_S = 600.0
#: ... and this many times the axis' median sample interval
BREAK_FACTOR = 1000.0
#: wall-clock stamps accepted as real dates [s since 1970]: 2001-09-09 .. 2100-01-01
EPOCH_RANGE_S = (1e9, 4102444800.0)


def utc_from_epoch(epoch_s: float | None) -> datetime | None:
    """``epoch_s`` [s since 1970, UTC] as a datetime, or None when not a plausible date."""
    if epoch_s is None or not math.isfinite(epoch_s):
        return None
    if not EPOCH_RANGE_S[0] <= epoch_s <= EPOCH_RANGE_S[1]:
        return None
    return datetime.fromtimestamp(epoch_s, tz=timezone.utc)


def breaks(t_s: np.ndarray, min_gap_s: float = BREAK_MIN_S,
           factor: float = BREAK_FACTOR) -> np.ndarray:
    """Indices ``i`` where ``t_s[i + 1] - t_s[i]`` is a break (sorted ``t_s`` [s])."""
    t = np.asarray(t_s, dtype=np.float64)
    if t.size < 2:
        return np.zeros(0, dtype=np.int64)
    dt = np.diff(t)
    # no interval beyond min_gap_s / factor: the median cannot lift the limit over
    # min_gap_s, and no interval reaches it (a NaN takes the full test)
    if factor >= 1.0 and factor * np.max(dt) <= min_gap_s:
        return np.zeros(0, dtype=np.int64)
    med = float(np.median(dt)) if dt.size else 0.0
    limit = max(min_gap_s, factor * med) if math.isfinite(med) else min_gap_s
    return np.flatnonzero(~(dt <= limit))   # NaN gaps are breaks too


def longest_run(t_s: np.ndarray, min_gap_s: float = BREAK_MIN_S,
                factor: float = BREAK_FACTOR) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of sorted ``t_s`` without a :func:`breaks` gap."""
    b = breaks(t_s, min_gap_s, factor)
    edges = np.concatenate([[0], b + 1, [len(t_s)]])
    k = int(np.argmax(np.diff(edges)))
    return int(edges[k]), int(edges[k + 1])


def _clusters(t: np.ndarray) -> list[tuple[float, float, int]]:
    b = breaks(t)
    edges = np.concatenate([[0], b + 1, [t.size]])
    return [(float(t[a]), float(t[z - 1]), int(z - a)) for a, z in zip(edges[:-1], edges[1:])
            if z > a]


def _main_span(channels) -> tuple[float, float] | None:
    """The merged time span [s] holding the most samples over all channels."""
    spans = []
    for ch in channels.values():
        t = ch.t_s
        if t.size:
            spans += _clusters(t[np.isfinite(t)])
    if not spans:
        return None
    spans.sort()
    merged = [list(spans[0])]
    for lo, hi, n in spans[1:]:
        if lo <= merged[-1][1] + BREAK_MIN_S:
            merged[-1][1] = max(merged[-1][1], hi)
            merged[-1][2] += n
        else:
            merged.append([lo, hi, n])
    best = max(merged, key=lambda s: s[2])
    return best[0], best[1]


def drop_time_outliers(flight):
    """``flight`` without the channel samples whose times lie far outside the flight.

    Parameters
    ----------
    flight : Flight

    Returns
    -------
    Flight
        ``flight`` itself when nothing is implausible, else a copy with those samples
        dropped, the duration from the channels when needed, and a warning for each.
    """
    span = _main_span(flight.channels)
    if span is None:
        return flight
    lo, hi = span
    channels = dict(flight.channels)
    warnings = list(flight.warnings)
    for name, ch in flight.channels.items():
        keep = (ch.t_s >= lo) & (ch.t_s <= hi)
        n_bad = int(keep.size - np.count_nonzero(keep))
        if n_bad:
            first = float(ch.t_s[~keep][0])
            warnings.append(notice(
                "implausible-timestamps",
                f"{name}: dropped {n_bad} samples with implausible timestamps far outside the "
                f"flight (first at t={first:.6g} s; the flight's data lie in {lo:.1f}-{hi:.1f} s; "
                "corrupt records?)", channel=name, seconds=first))
            channels[name] = dataclasses.replace(ch, t_s=ch.t_s[keep],
                                                        values=ch.values[keep])
    data_span = hi - min(lo, 0.0)
    dur = flight.duration_s
    if not (math.isfinite(dur) and dur <= data_span + max(BREAK_MIN_S, data_span)):
        warnings.append(notice(
            "implausible-timestamps",
            f"the log's own time span ({dur:.6g} s) comes from implausible timestamps "
            f"(corrupt records?); duration taken from the channels: {data_span:.3f} s"))
        dur = float(data_span)
    if len(warnings) == len(flight.warnings):
        return flight
    return dataclasses.replace(flight, channels=channels, duration_s=dur, warnings=warnings)
