"""Which parts of a flight identification uses: in the air, and excited.

1. **In the air**: thrust setpoint above half the hover thrust (the log's
   ``hover_thrust_estimate``, the hover parameter, the vehicle's ``scale_N``, or the
   95th percentile of the setpoint), above 0.3 m over the ground level where the log has
   a position and ground samples, away from impacts (0.25 s mean of the specific force
   beyond 2.5 g or below 0.3 g, ±0.5 s) and from external forces (0.25 s mean of the
   body-horizontal specific force departing from its median vector by over 0.5 m/s² or
   4× the median departure, ±0.5 s: a tether
   pull or contact, which also enters the measured thrust ``u4 = -m f_z``).  Each in-air
   interval loses ``trim_s`` (2 s; 0.5 s when the height gated it) at its ends (the
   ground effect, contact forces and the release of a pull are not in Λ_p).
2. **Excited**: the in-air intervals are cut into windows of ``window_s``; a window is
   kept when the command of at least one channel varies enough there (standard deviation
   of the mean-removed command above ``min_std``), and kept windows are merged.

The in-air intervals also tell the models where they may be simulated from
(:attr:`Segments.runs`): a model runs from ``settle_s`` (5 s) before a segment, or from
the start of its in-air interval when that is nearer, so the segments start with the
model's state settled and a long log's unused in-air time is not simulated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.errors import InputError, notice
from hexaid.ident.signals import IdentSignals, hover_level

__all__ = ["SegmentOptions", "Segments", "select_segments", "external_force_mask", "CHANNELS"]

CHANNELS = ("roll", "pitch", "thrust")


@dataclass(frozen=True)
class SegmentOptions:
    """Settings of the segment selection.

    Attributes
    ----------
    trim_s : float [s]
        Dropped after a take-off and before a landing.
    trim_height_s : float [s]
        The same when the log's height above the ground gates the in-air time already
        (the ground effect and contact are then excluded by ``min_height_m``).
    edge_s : float [s]
        Dropped at the ends of the log when it starts or ends in the air.
    min_air_s : float [s]
        Shortest in-air interval used.
    window_s : float [s]
        Excitation windows.
    min_std : dict[str, float]
        Smallest command standard deviation of an excited window: roll/pitch [rad],
        thrust [fraction of the hover thrust].
    min_height_m : float [m]
    max_total_s : float [s]
        At most this much excited time is used: on a long log the most excited windows,
        in time order (identification time grows with the data; 5 minutes of 250 Hz data
        pin the parameters far below their required accuracy).
    max_external_mps2 : float [m/s²]
        Samples where the 0.25 s mean body-horizontal specific force departs from its
        median vector by more than this (or 4× the median departure, in the air) are left
        out, ±0.5 s: an external force such as a tether pull (:func:`external_force_mask`).
        0 keeps them.
    settle_s : float [s]
        A model is simulated from at most this long before a segment (from the start of
        its in-air interval when that is nearer): segments further apart than this are
        simulated as separate runs, so a long log's unused in-air time is not simulated.
        The models start in the steady state of the command there; their slow PID
        pole (about -I/P) nearly cancels with a zero, so 5 s settles them far below
        the noise.
    """

    trim_s: float = 2.0
    trim_height_s: float = 0.5
    edge_s: float = 0.5
    min_air_s: float = 3.0
    window_s: float = 5.0
    min_std: dict[str, float] = field(default_factory=lambda: {
        "roll": 0.005, "pitch": 0.005, "thrust": 0.01})
    min_height_m: float = 0.3
    max_total_s: float = 300.0
    settle_s: float = 5.0
    max_external_mps2: float = 0.5


@dataclass(frozen=True)
class Segments:
    """The chosen data.

    Attributes
    ----------
    intervals_s : list of (float, float) [s]
        Chosen segments ``[t0, t1)``.
    air_s : list of (float, float) [s]
        In-air intervals (before trimming), or the user intervals' simulation spans.
    runs : list of (int, int, list of (int, int))
        Grid index spans ``[i0, i1)`` a model is simulated over, each with the index
        ranges ``[a, b)`` of the segments it holds.
    user : bool
        True when the intervals were given by the user.
    excitation : dict[str, float]
        Standard deviation of each channel's command over the segments [rad, or
        fraction of hover thrust].
    hover_thrust : float or None
        Hover level used [setpoint units], and ``hover_source`` where it came from.
    """

    intervals_s: list[tuple[float, float]]
    air_s: list[tuple[float, float]]
    runs: list[tuple[int, int, list[tuple[int, int]]]]
    user: bool
    excitation: dict[str, float]
    hover_thrust: float | None
    hover_source: str
    notes: list[str] = field(default_factory=list)

    @property
    def ranges(self) -> list[tuple[int, int]]:
        """All segment index ranges ``[a, b)``, in time order."""
        return [r for _, _, rr in self.runs for r in rr]

    @property
    def n_samples(self) -> int:
        return int(sum(b - a for a, b in self.ranges))

    @property
    def duration_s(self) -> float:
        return float(sum(b - a for a, b in self.intervals_s))

    def to_dict(self) -> dict:
        return {"intervals_s": [list(x) for x in self.intervals_s],
                "air_s": [list(x) for x in self.air_s], "user": self.user,
                "duration_s": self.duration_s, "excitation": dict(self.excitation),
                "hover_thrust": self.hover_thrust, "hover_source": self.hover_source}

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(self.intervals_s, columns=["t0_s", "t1_s"])


def _runs_of(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _dilate(bad: np.ndarray, n: int) -> np.ndarray:
    """``bad`` widened by ``n`` samples on each side: the samples with a ``bad`` one within
    ``±n`` (the window counts from a cumulative sum, the same as a convolution with
    ``2n + 1`` ones, in O(N) instead of O(N n))."""
    if n <= 0 or not bad.any():
        return bad
    if bad.size < 2 * n + 1:
        return np.convolve(bad.astype(float), np.ones(2 * n + 1), mode="same") > 0
    c = np.concatenate(([0], np.cumsum(bad, dtype=np.int64)))
    # c[min(i + n + 1, N)] - c[max(i - n, 0)] > 0 for each i, by slices: the first n + 1
    # samples' windows start at 0, the last n's end at N (no index arrays over the record)
    N, w = bad.size, 2 * n + 1
    out = np.empty(N, dtype=bool)
    np.greater(c[n + 1:w], 0, out=out[:n])
    np.greater(c[w:], c[:N + 1 - w], out=out[n:N - n])
    np.greater(c[N], c[N - 2 * n:N - n], out=out[N - n:])
    return out


def in_air_mask(sig: IdentSignals, hover: float | None, opts: SegmentOptions,
                impacts: bool = True) -> tuple[np.ndarray, bool]:
    """Samples where the vehicle flies (see the module docstring), and whether the height
    above the ground gated them; ``impacts=False`` keeps the impacts (a replay shows them)."""
    thr = sig.thrust_sp
    ref = hover if hover else float(np.percentile(thr, 95))
    floor = 0.0 if sig.thrust_units == "N" else 0.1
    air = thr > max(0.5 * ref, floor)
    gated = False
    if sig.position_z_m is not None and (~air).sum() > sig.fs_hz:   # some ground samples
        ground = float(np.median(sig.position_z_m[~air], overwrite_input=True))
        air &= sig.position_z_m < ground - opts.min_height_m
        gated = True
    if not impacts:
        return air, gated
    g = G_MPS2
    # impacts and free fall on the 0.25 s mean of |f| (single vibration spikes do not count)
    from scipy.ndimage import uniform_filter1d

    f_mean = uniform_filter1d(sig.accel_norm_mps2, size=max(int(round(0.25 * sig.fs_hz)), 1) | 1)
    bad = (f_mean > 2.5 * g) | (f_mean < 0.3 * g)
    air &= ~_dilate(bad, int(round(0.5 * sig.fs_hz)))
    return air, gated


def external_force_mask(sig: IdentSignals, opts: SegmentOptions,
                        air: np.ndarray | None = None) -> np.ndarray:
    """Samples with an external force on the vehicle, ±0.5 s: where the 0.25 s mean of the
    body-horizontal specific force departs from its median vector by more than
    ``max(opts.max_external_mps2, 4 × the median departure)``.

    A multirotor's thrust is along body z, so the body-horizontal specific force ``(f_x,
    f_y)`` is the external force's body-horizontal part per unit mass plus drag: a tether
    pull or contact shows there, while it also enters ``u4 = -m f_z`` (eq. 9), which the
    thrust model does not hold.  The departure from the flight's median vector (over the
    in-air samples ``air`` when given) is measured rather than the magnitude, so a steady
    wind's drag, which shifts the median, does not lift the limit above the pulls; the
    median departure is the robust spread the gusts and manoeuvres set.
    """
    if sig.accel_xy_mps2 is None or not opts.max_external_mps2 > 0:
        return np.zeros(sig.t_s.size, dtype=bool)
    from scipy.ndimage import uniform_filter1d

    size = max(int(round(0.25 * sig.fs_hz)), 1) | 1
    m = uniform_filter1d(sig.accel_xy_mps2, size=size, axis=0)
    ref = air if air is not None and np.count_nonzero(air) >= size else np.ones(m.shape[0], bool)
    # the medians of fresh copies, partitioned in place, a column at a time (the values of
    # np.median(m[ref], axis=0), at half its cost on an hour's flight)
    centre = np.array([np.median(m[:, k][ref], overwrite_input=True) for k in range(m.shape[1])])
    departure = np.hypot(*(m - centre).T)
    lim = max(opts.max_external_mps2, 4.0 * float(np.median(departure[ref], overwrite_input=True)))
    return _dilate(departure > lim, int(round(0.5 * sig.fs_hz)))


def _excitation_std(sig: IdentSignals, ranges, hover: float | None) -> dict[str, float]:
    out = {}
    for ch in CHANNELS:
        u = sig.command(ch)
        if u is None:
            out[ch] = float("nan")
            continue
        if not ranges:
            out[ch] = 0.0
            continue
        ss = sum(float(np.sum((u[a:b] - u[a:b].mean()) ** 2)) for a, b in ranges)
        n = sum(b - a for a, b in ranges)
        s = float(np.sqrt(ss / max(n, 1)))
        if ch == "thrust":
            s = s / hover if hover else float("nan")
        out[ch] = s
    return out


def select_segments(sig: IdentSignals, intervals: Sequence[tuple[float, float]] | None = None,
                    opts: SegmentOptions | None = None, scale_n: float | None = None,
                    path: str | None = None) -> Segments:
    """Choose the identification segments.

    Parameters
    ----------
    sig : IdentSignals
    intervals : sequence of (t0, t1) [s], optional
        User intervals (used as given, after a check that they lie in the log).
    opts : SegmentOptions, optional
    scale_n : float, optional [N]
        The vehicle's thrust scale (a hover level when the log has none).
    path : str, optional
        Log file named in errors.

    Raises
    ------
    InputError
        When a user interval is empty or outside the log, or the flight has no in-air
        interval long enough.
    """
    opts = opts or SegmentOptions()
    fs, t, n = sig.fs_hz, sig.t_s, sig.t_s.size
    hover, hover_src = hover_level(sig, scale_n)
    notes: list[str] = []
    if intervals:
        return _user_segments(sig, intervals, hover, hover_src, path)

    mask, gated = in_air_mask(sig, hover, opts)
    trim = int(round((opts.trim_height_s if gated else opts.trim_s) * fs))
    edge = int(round(opts.edge_s * fs))
    ext = external_force_mask(sig, opts, mask) & mask
    air, all_windows = _air_windows(mask & ~ext, n, fs, trim, edge, opts)
    if ext.any() and air:
        notes.append(notice("external-force-left-out",
                            f"{ext.sum() / fs:.1f} s of in-air time left out: an external force "
                            "(0.25 s mean body-horizontal specific force departing from its median "
                            f"vector by over {opts.max_external_mps2:g} m/s² or 4x the median "
                            "departure; a tether pull or contact also enters u4 = -m f_z)"))
    elif ext.any():
        air, all_windows = _air_windows(mask, n, fs, trim, edge, opts)
        if air:
            notes.append(notice("external-force-used",
                                f"an external force acts for {ext.sum() / fs:.1f} s of the in-air "
                                "time and no interval free of it is long enough: it is used anyway, "
                                "so the thrust model (u4 = -m f_z holds the force too) and the "
                                "delays are unreliable; identify on a flight without it"))
    runs, chosen = [], []
    if not air:
        raise InputError("cannot identify: no in-air interval of at least "
                         f"{opts.min_air_s:g} s (thrust setpoint never above half the hover "
                         "thrust, or always near the ground)", path=path)

    keep = _excited_windows(sig, all_windows, hover, opts, notes)
    by_air: dict[int, list[tuple[int, int]]] = {}
    for k, a, b in keep:
        rr = by_air.setdefault(k, [])
        if rr and rr[-1][1] == a:
            rr[-1] = (rr[-1][0], b)
        else:
            rr.append((a, b))
    settle = int(round(opts.settle_s * fs))
    for k in sorted(by_air):
        i0, _i1 = air[k]
        runs += _split_runs(by_air[k], i0, settle)
        for a, b in by_air[k]:
            chosen.append((float(t[a]), float(t[b - 1] + 1.0 / fs)))
    air_s = [(float(t[i0]), float(t[i1 - 1] + 1.0 / fs)) for i0, i1 in air]
    exc = _excitation_std(sig, [r for _, _, rr in runs for r in rr], hover)
    return Segments(chosen, air_s, runs, False, exc, hover, hover_src, notes)


def _user_segments(sig: IdentSignals, intervals: Sequence[tuple[float, float]], hover: float | None,
                   hover_src: str, path: str | None) -> Segments:
    """:class:`Segments` of the user's ``intervals`` [s] (each checked to lie in the log and
    to span at least 2 s; simulated from 5 s before it where the log has them)."""
    fs, t = sig.fs_hz, sig.t_s
    runs, chosen, air = [], [], []
    for t0, t1 in sorted((float(a), float(b)) for a, b in intervals):
        if not t1 > t0:
            raise InputError(f"interval {t0:g}..{t1:g} s is empty", path=path)
        if t0 < t[0] - 1e-9 or t1 > t[-1] + 1.0 / fs + 1e-9:
            raise InputError(f"interval {t0:g}..{t1:g} s is outside the log's common span "
                             f"{t[0]:.3f}..{t[-1]:.3f} s", path=path)
        a = int(np.searchsorted(t, t0 - 1e-9))
        b = int(np.searchsorted(t, t1 - 1e-9))
        if b - a < max(int(2 * fs), 20):
            raise InputError(f"interval {t0:g}..{t1:g} s is too short (under 2 s)", path=path)
        i0 = int(np.searchsorted(t, t0 - 5.0))          # 5 s to settle the models if there
        runs.append((i0, b, [(a, b)]))
        chosen.append((float(t[a]), float(t[b - 1] + 1.0 / fs)))
        air.append((float(t[i0]), float(t[b - 1] + 1.0 / fs)))
    exc = _excitation_std(sig, [r for _, _, rr in runs for r in rr], hover)
    return Segments(chosen, air, runs, True, exc, hover, hover_src, [])


def _excited_windows(sig: IdentSignals, windows: list[tuple[int, int, int]], hover: float | None,
                     opts: SegmentOptions, notes: list[str]) -> list[tuple[int, int, int]]:
    """The windows ``(air index, start, end)`` in which some command varies enough
    (``opts.min_std``), at most ``opts.max_total_s`` of them, the most excited first chosen;
    all windows (with a note) when none is excited."""
    fs = sig.fs_hz
    stds = _window_stds(sig, windows)

    def excited(j: int, a: int, b: int) -> bool:
        for ch in CHANNELS:
            if ch not in stds:
                continue
            s = float(stds[ch][j])
            lim = opts.min_std[ch] * (hover if ch == "thrust" and hover else 1.0)
            if ch == "thrust" and not hover:
                lim = opts.min_std[ch] * float(np.median(sig.thrust_sp[a:b]))
            if s >= lim:
                return True
        return False

    picked_j = [j for j, (_k, a, b) in enumerate(windows) if excited(j, a, b)]
    keep = [windows[j] for j in picked_j]
    if not keep:
        notes.append(notice("low-excitation",
                            "no window of the in-air time has a command varying enough "
                            "(low excitation): all in-air time is used"))
        keep, picked_j = windows, list(range(len(windows)))
    total = sum(b - a for _k, a, b in keep) / fs
    if total > opts.max_total_s:
        score = [_window_score(sig, a, b, hover, {ch: float(v[j]) for ch, v in stds.items()})
                 for j, (_k, a, b) in zip(picked_j, keep)]
        order = np.argsort(score)[::-1]
        budget, picked = int(opts.max_total_s * fs), []
        for i in order:
            k, a, b = keep[i]
            if budget <= 0:
                break
            picked.append(i)
            budget -= b - a
        keep = [keep[i] for i in sorted(picked)]
        notes.append(notice("data-subset-used",
                            f"{total:.0f} s of excited flight: the {len(keep)} most excited "
                            f"{opts.window_s:g} s windows ({opts.max_total_s:g} s) are used"))
    return keep


def _split_runs(ranges: list[tuple[int, int]], i0: int, settle: int
                ) -> list[tuple[int, int, list[tuple[int, int]]]]:
    """Simulation runs ``(start, end, ranges)`` of one in-air interval starting at ``i0``:
    ranges closer than ``settle`` samples share a run, each run starts ``settle`` samples
    before its first range (not before ``i0``) and ends with its last range."""
    runs: list[tuple[int, int, list[tuple[int, int]]]] = []
    for a, b in ranges:
        if runs and a - runs[-1][1] <= settle:
            runs[-1] = (runs[-1][0], b, runs[-1][2] + [(a, b)])
        else:
            runs.append((max(i0, a - settle), b, [(a, b)]))
    return runs


def _air_windows(mask: np.ndarray, n: int, fs: float, trim: int, edge: int,
                 opts: SegmentOptions) -> tuple[list[tuple[int, int]], list[tuple[int, int, int]]]:
    """In-air intervals of ``mask`` long enough after trimming, and their excitation
    windows ``(interval number, a, b)``."""
    air: list[tuple[int, int]] = []
    windows: list[tuple[int, int, int]] = []
    w = max(int(round(opts.window_s * fs)), 1)
    for i0, i1 in _runs_of(mask):
        a = i0 + (edge if i0 == 0 else trim)
        b = i1 - (edge if i1 == n else trim)
        if (b - a) < opts.min_air_s * fs:
            continue
        edges = list(range(a, b, w))
        if len(edges) > 1 and b - edges[-1] < w // 2:
            edges.pop()
        bounds = edges + [b]
        for j in range(len(bounds) - 1):
            windows.append((len(air), bounds[j], bounds[j + 1]))
        air.append((i0, i1))
    return air, windows


def _window_stds(sig: IdentSignals, windows: list[tuple[int, int, int]]) -> dict[str, np.ndarray]:
    """``np.std`` of each command (:data:`CHANNELS` the log has) over each window ``(k, a,
    b)``: the windows of one length as the rows of one array, whose ``std(axis=1)`` reduces
    each row as ``np.std`` does the row alone (the same values bit for bit), in one call
    instead of one per window (an hour's flight has some 600 windows)."""
    out: dict[str, np.ndarray] = {}
    by_length: dict[int, list[int]] = {}
    for j, (_k, a, b) in enumerate(windows):
        by_length.setdefault(b - a, []).append(j)
    for ch in CHANNELS:
        u = sig.command(ch)
        if u is None:
            continue
        s = np.empty(len(windows))
        for n, js in by_length.items():
            starts = np.array([windows[j][1] for j in js])
            s[js] = np.std(u[starts[:, None] + np.arange(n)], axis=1)
        out[ch] = s
    return out


def _window_score(sig: IdentSignals, a: int, b: int, hover: float | None,
                  stds: dict[str, float] | None = None) -> float:
    """Excitation of a window: the commands' standard deviations, each relative to its
    channel's threshold scale (roll, pitch [rad]; thrust as a fraction of the hover).
    ``stds``: those deviations already known (:func:`_window_stds`), by channel."""
    score = 0.0
    for ch in CHANNELS:
        u = sig.command(ch)
        if u is None:
            continue
        scale = 0.005 if ch != "thrust" else 0.01 * (hover or float(np.median(u[a:b])) or 1.0)
        sd = float(np.std(u[a:b])) if stds is None else stds[ch]
        score += sd / scale
    return score
