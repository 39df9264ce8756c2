"""The coarse search of :func:`hexaid.report.align.align_clocks`: the masked normalised
cross-correlation of two records on a common grid, its main lobe and peaks.

Lags are in samples of the common grid; offsets in seconds (load-cell clock minus log
clock); the records are forces [N] (one column, or three in NED).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import fft as sfft

from hexaid.core.memo import kept
from hexaid.errors import InputError

__all__ = ["masked_ncc", "ncc_near_lags"]

#: side lobes tested at most by :func:`_competing_peak` (periodic pulls: one per period)
MAX_SIDE_LOBES = 8


def _xcorr_full(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``c[p] = Σ_i a[i] b[i + p - (len(a) - 1)]`` for every overlap (FFT).

    The arithmetic of ``scipy.signal.fftconvolve(b, a[::-1], mode="full")`` for 1-D real
    records (the same values bit for bit), without importing scipy.signal (about 1 s at
    start-up, most of it scipy.stats, which a report without identification needs nowhere
    else).
    """
    a = np.asarray(a, dtype=np.float64)[::-1]
    b = np.asarray(b, dtype=np.float64)
    if a.size == 0 or b.size == 0:
        return np.zeros(0)
    if a.size == 1 or b.size == 1:      # fftconvolve multiplies directly then
        return b * a
    n = b.size + a.size - 1
    L = [sfft.next_fast_len(n, True)]
    return sfft.irfftn(sfft.rfftn(b, L, axes=[0]) * sfft.rfftn(a, L, axes=[0]), L,
                       axes=[0])[:n].copy()


class _Correlator:
    """:func:`_xcorr_full` of records of lengths ``n_a`` and ``n_b`` with each record's
    transform computed once: ``xc(xc.b(b), xc.a(a))`` is ``_xcorr_full(b, a)``, bit for bit
    (the same transforms of the same length, multiplied in the same order)."""

    def __init__(self, n_a: int, n_b: int):
        self.n = n_a + n_b - 1
        self.direct = n_a <= 1 or n_b <= 1      # _xcorr_full multiplies directly then
        self.L = [sfft.next_fast_len(self.n, True)]

    def a(self, a: np.ndarray) -> np.ndarray:
        """The transform of the record ``a`` (reversed), or ``a`` itself when direct."""
        a = np.asarray(a, dtype=np.float64)
        return a if self.direct else sfft.rfftn(a[::-1], self.L, axes=[0])

    def b(self, b: np.ndarray) -> np.ndarray:
        """The transform of the record ``b``, or ``b`` itself when direct."""
        b = np.asarray(b, dtype=np.float64)
        return b if self.direct else sfft.rfftn(b, self.L, axes=[0])

    def __call__(self, B: np.ndarray, A: np.ndarray) -> np.ndarray:
        if self.direct:
            return _xcorr_full(B, A)
        return sfft.irfftn(B * A, self.L, axes=[0])[:self.n].copy()


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of the finite 1-D ``x``, a plateau by its middle
    (``scipy.signal.find_peaks(x)[0]`` without further conditions: the same indices)."""
    x = np.asarray(x, dtype=np.float64)
    if x.size < 3:
        return np.zeros(0, dtype=np.intp)
    up, down = x[1:] > x[:-1], x[1:] < x[:-1]
    j = np.flatnonzero(up | down)           # x[j] != x[j + 1]: the ends of the flat runs
    rise = up[j]
    k = np.flatnonzero(rise[:-1] & ~rise[1:])   # a rise into the run, a fall out of it
    left, right = j[k] + 1, j[k + 1]
    return ((left + right) // 2).astype(np.intp)


def _as_columns(a: np.ndarray) -> np.ndarray:
    """A record as float columns: (n,) -> (n, 1)."""
    a = np.asarray(a, float)
    return a[:, None] if a.ndim == 1 else a


def masked_ncc(x: np.ndarray, y: np.ndarray, min_overlap: int = 2
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pearson correlation of ``x[i]`` with ``y[i + k]`` over their overlap, for every lag k.

    Parameters
    ----------
    x : ndarray (n,) or (n, c)
        First record (the log side); NaN marks missing samples.  Columns are pooled (the
        correlation of the stacked vectors).
    y : ndarray (m,) or (m, c)
        Second record on the same grid step (the load-cell side), NaN = missing.
    min_overlap : int
        Lags with fewer valid overlapping samples get NaN.

    Returns
    -------
    lags : ndarray (n + m - 1,) of int
        ``k`` from ``-(n - 1)`` to ``m - 1``: ``y`` index minus ``x`` index.
    r : ndarray [-]
        The correlation at each lag (NaN where undefined).
    coverage : ndarray [-]
        ``sqrt`` of the share of ``x``'s variance (about its mean over the whole record)
        that lies in the overlap: 1 when ``y`` covers all of ``x``'s variation.  ``r ·
        coverage`` is the correlation with the part of ``x`` outside the overlap counted as
        unexplained, so a lag that leaves pulls of the log out scores lower.
    """
    x, y = _as_columns(x), _as_columns(y)
    if x.shape[1] != y.shape[1]:
        raise InputError(f"records have {x.shape[1]} and {y.shape[1]} columns")
    mx = np.all(np.isfinite(x), axis=1).astype(float)
    my = np.all(np.isfinite(y), axis=1).astype(float)
    # centre for numerical stability (the statistic does not depend on it)
    x = np.where(mx[:, None] > 0, x - np.nanmean(x[mx > 0], axis=0), 0.0)
    y = np.where(my[:, None] > 0, y - np.nanmean(y[my > 0], axis=0), 0.0)
    span_x, span_y = _valid_span(mx), _valid_span(my)
    if span_x is not None and span_y is not None:
        return _ncc_of_spans(x, y, span_x, span_y, min_overlap)
    xc = _Correlator(x.shape[0], y.shape[0])
    Mx, My = xc.a(mx), xc.b(my)           # each record's transform once (used twice or more)
    cols = range(x.shape[1])
    X, Y = [xc.a(x[:, c]) for c in cols], [xc.b(y[:, c]) for c in cols]
    cnt = np.rint(xc(My, Mx))
    sxy = sum(xc(Y[c], X[c]) for c in cols)
    sx = [xc(My, X[c]) for c in cols]
    sy = [xc(Y[c], Mx) for c in cols]
    sxx = sum(xc(My, xc.a(x[:, c] ** 2)) for c in cols)
    syy = sum(xc(xc.b(y[:, c] ** 2), Mx) for c in cols)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.maximum(cnt, 1.0)
        cov = sxy - sum(a * b for a, b in zip(sx, sy)) / n
        vx = sxx - sum(a * a for a in sx) / n
        vy = syy - sum(b * b for b in sy) / n
        r = cov / np.sqrt(vx * vy)
    tol = 1e-9 * max(float(np.max(sxx, initial=0.0)), float(np.max(syy, initial=0.0)), 1e-300)
    bad = (cnt < min_overlap) | (vx <= tol) | (vy <= tol)
    r[bad] = np.nan
    vx_total = float(np.sum((x[mx > 0] - x[mx > 0].mean(axis=0)) ** 2))
    cover = np.sqrt(np.clip(vx / vx_total, 0.0, 1.0)) if vx_total > 0 else np.zeros_like(vx)
    cover[bad] = np.nan
    lags = np.arange(-(x.shape[0] - 1), y.shape[0])
    return lags, np.clip(r, -1.0, 1.0), cover


def _valid_span(mask: np.ndarray) -> tuple[int, int] | None:
    """``(start, stop)`` when the valid samples (``mask > 0``) are one unbroken run of at
    least 2, else None."""
    idx = np.flatnonzero(mask > 0)
    if idx.size < 2 or idx[-1] - idx[0] + 1 != idx.size:
        return None
    return int(idx[0]), int(idx[-1]) + 1


def _cumsum0(a: np.ndarray) -> np.ndarray:
    """``Σ_{i<j} a[i]`` for ``j = 0 .. len(a)``."""
    out = np.empty(a.size + 1)
    out[0] = 0.0
    np.cumsum(a, out=out[1:])
    return out


def _ncc_of_spans(x: np.ndarray, y: np.ndarray, span_x: tuple[int, int],
                  span_y: tuple[int, int], min_overlap: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`masked_ncc` of the centred records ``x`` (n, c) and ``y`` (m, c) (zero where
    missing) whose valid samples are the unbroken runs ``span_x`` and ``span_y``, such as
    a record resampled or whitened on a grid wider than itself.

    Every overlap is then an unbroken run of both records, so its count and its sums of
    ``x``, ``x²``, ``y``, ``y²`` are differences of prefix sums, and only ``Σ x[i] y[i+k]``
    needs a transform: 3 transforms per column instead of the 12 of the masked sums, and
    only of the lags that overlap by ``min_overlap`` samples or more (the same values to
    rounding).
    """
    (ax, bx), (ay, by) = span_x, span_y
    n, m = x.shape[0], y.shape[0]
    lags = np.arange(-(n - 1), m)
    r, cover = np.full(lags.size, np.nan), np.full(lags.size, np.nan)
    xs, ys = x[ax:bx], y[ay:by]
    n1, m1 = xs.shape[0], ys.shape[0]
    # the lags of the valid runs that overlap by min_overlap samples or more (NaN elsewhere)
    kl, kh = max(-(n1 - 1), min_overlap - n1), min(m1 - 1, m1 - min_overlap)
    if kl > kh:
        return lags, r, cover
    k1 = np.arange(kl, kh + 1)
    lo, hi = np.maximum(0, -k1), np.minimum(n1, m1 - k1)  # x indices of each overlap
    ylo, yhi = lo + k1, hi + k1                        # y indices of each overlap
    cnt = (hi - lo).astype(float)
    nn = np.maximum(cnt, 1.0)
    # a circular correlation of this length holds those lags without wrapping
    L = sfft.next_fast_len(max(m1 - kl, kh + n1), real=True)
    spec = 0.0
    vx = vy = sxx = syy = 0.0
    sxsy = 0.0
    for c in range(x.shape[1]):        # one column at a time: every array is one per lag
        a, b = xs[:, c], ys[:, c]
        spec = spec + np.conj(sfft.rfft(a, L)) * sfft.rfft(b, L)
        pa, pb = _cumsum0(a), _cumsum0(b)
        sx, sy = pa[hi] - pa[lo], pb[yhi] - pb[ylo]
        pa, pb = _cumsum0(a * a), _cumsum0(b * b)
        sxx_c, syy_c = pa[hi] - pa[lo], pb[yhi] - pb[ylo]
        sxx, syy = sxx + sxx_c, syy + syy_c
        sxsy = sxsy + sx * sy / nn
        vx = vx + (sxx_c - sx * sx / nn)
        vy = vy + (syy_c - sy * sy / nn)
    cov = sfft.irfft(spec, L)[k1 % L] - sxsy           # Σ x[i] y[i+k] - Σx Σy / n
    with np.errstate(invalid="ignore", divide="ignore"):
        r1 = cov / np.sqrt(vx * vy)
    tol = 1e-9 * max(float(np.max(sxx, initial=0.0)), float(np.max(syy, initial=0.0)), 1e-300)
    bad = (cnt < min_overlap) | (vx <= tol) | (vy <= tol)
    r1[bad] = np.nan
    vx_total = float(np.sum((xs - xs.mean(axis=0)) ** 2))
    cover1 = np.sqrt(np.clip(vx / vx_total, 0.0, 1.0)) if vx_total > 0 else np.zeros_like(vx)
    cover1[bad] = np.nan
    at = kl + (ay - ax) + (n - 1)                      # the same lags of the whole records
    r[at:at + k1.size], cover[at:at + k1.size] = r1, cover1
    return lags, np.clip(r, -1.0, 1.0), cover


def ncc_near_lags(x: np.ndarray, y: np.ndarray, max_lag: int, sides: dict | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`masked_ncc` of two complete records of equal length at lags ``|k| <= max_lag``.

    With no missing sample the overlap of lag ``k`` is ``n - |k|`` samples, so its sums of
    ``x``, ``x²``, ``y``, ``y²`` are differences of prefix sums and only ``Σ x[i] y[i+k]``
    needs a transform (one correlation per column, of length ``n + max_lag`` instead of
    the ``2 n`` of every lag).

    Parameters
    ----------
    x, y : ndarray (n,) or (n, c)
        The records, finite, same grid; columns are pooled.
    max_lag : int [samples]
    sides : dict, optional
        Each record's own part of the search (its sums over every lag's overlap and its
        transform: about half the cost), kept here for later calls with the same record
        as ``x`` or as ``y`` (the same memory: a record must not change while it is
        kept; the dict keeps it alive).

    Returns
    -------
    lags : ndarray (2 max_lag + 1,) of int
        ``-max_lag .. max_lag`` (``y`` index minus ``x`` index).
    r : ndarray
        The correlation at each lag (NaN where a record does not vary over the overlap).
    """
    x, y = _as_columns(x), _as_columns(y)
    if x.shape != y.shape:
        raise InputError(f"records of shapes {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InputError("ncc_near_lags needs complete records (use masked_ncc)")
    n = x.shape[0]
    K = int(min(max_lag, n - 1))
    k = np.arange(-K, K + 1)
    sx, sxx, Pxx_total, X = _kept_side(x, K, False, sides)
    sy, syy, Pyy_total, Y = _kept_side(y, K, True, sides)
    sxy = _near_sum(X, Y, K)                          # Σ x[i] y[i+k]
    cnt = (n - np.abs(k)).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sxy - np.sum(sx * sy, axis=0) / cnt
        vx = sxx - np.sum(sx * sx, axis=0) / cnt
        vy = syy - np.sum(sy * sy, axis=0) / cnt
        r = cov / np.sqrt(vx * vy)
    tol = 1e-9 * max(Pxx_total, Pyy_total, 1e-300)
    r[(vx <= tol) | (vy <= tol)] = np.nan
    return k, np.clip(r, -1.0, 1.0)


def _kept_side(a: np.ndarray, K: int, later: bool, sides: dict | None) -> tuple:
    """:func:`_near_side` of the record ``a`` (n, c), from ``sides`` when it holds it, else
    made (and kept there: :func:`kept_of`)."""
    return kept_of(sides, a, ("near", K, later), lambda: _near_side(a, K, later))


def kept_of(memo: dict | None, a: np.ndarray, what: tuple, make):
    """``make()`` (no arguments: something of the array ``a`` named by ``what``), kept in
    ``memo`` (when given) for ``a``'s memory, shape, strides and type: a later call for an
    array over the same memory takes it from there.  ``a`` is kept alive with it, so that
    its memory is not reused while it is there; it must not change meanwhile."""
    key = (a.__array_interface__["data"][0], a.shape, a.strides, a.dtype.str, *what)
    return kept(memo, key, lambda: (a, make()))[1]


def _near_side(a: np.ndarray, K: int, later: bool) -> tuple:
    """One record's part of :func:`ncc_near_lags`: ``(Σ over each lag's overlap (c, 2K+1),
    Σ of the squares there (2K+1,) over the columns, Σ of every square, transform)`` of the
    record (n, c) about its mean, as the first record (``later`` False: samples
    ``[max(0,-k), min(n, n-k))`` of lag ``k``) or the second (``[max(0,k), min(n, n+k))``)."""
    n = a.shape[0]
    # columns as contiguous rows (sums and transforms along a strided axis are slower),
    # centred into new arrays (one column's a.T is a's own memory: never changed here)
    ar = np.ascontiguousarray(a.T)
    ar = ar - ar.mean(axis=1, keepdims=True)
    aa = ar * ar
    k = np.arange(-K, K + 1)
    # every bound is within K of an end, so the prefix sums are needed there only
    lo, hi = (np.maximum(0, k), np.minimum(n, n + k)) if later else \
        (np.maximum(0, -k), np.minimum(n, n - k))
    s = _prefix(ar, K, hi) - _prefix(ar, K, lo)                 # (c, 2K+1)
    ss = (_prefix(aa, K, hi) - _prefix(aa, K, lo)).sum(axis=0)
    return s, ss, float(np.sum(aa)), _near_spectra(ar, K, later)


#: block length of :func:`_near_products` (samples of ``x`` per block)
_BLOCK = 8192


def _near_products(xr: np.ndarray, yr: np.ndarray, K: int) -> np.ndarray:
    """``Σ_c Σ_i x[c, i] y[c, i + k]`` for ``k = -K .. K`` (rows of equal length ``n``).

    A long record (``64 _BLOCK`` samples or more: an hour at 250 Hz) is cut into blocks of
    ``x`` (each with ``y`` ``K`` samples further on both sides): one batch of short
    transforms, their products summed before one inverse transform, which gives the same
    sums (to rounding) as one transform of the whole record at about half its cost (0.04
    against 0.08 s at 900 000 samples); a shorter one takes that transform
    (:func:`_near_spectra`, :func:`_near_sum`).
    """
    X = _near_spectra(xr, K, False)
    # a short record with itself: one transform (both sides' are the same then)
    Y = X if yr is xr and not X[1] else _near_spectra(yr, K, True)
    return _near_sum(X, Y, K)


def _near_spectra(ar: np.ndarray, K: int, later: bool) -> tuple[int, bool, Any]:
    """The transform of the rows ``ar`` (c, n) for :func:`_near_sum`, as its first record
    (``later`` False) or its second: ``(length, blocked, transform)``, the transform one
    (c, length/2 + 1) array for a short record, for a long one the list of each row's
    blocks' transforms (:func:`_near_products`)."""
    c, n = ar.shape
    B = max(_BLOCK, 8 * K)
    if n < 64 * B:
        L = sfft.next_fast_len(n + K, real=True)
        return L, False, sfft.rfft(ar, L, axis=-1)
    nb = -(-n // B)
    L = sfft.next_fast_len(B + 2 * K, real=True)
    if not later:
        xp = np.zeros((c, nb * B))
        xp[:, :n] = ar
        return L, True, [sfft.rfft(xp[r].reshape(nb, B), L, axis=1) for r in range(c)]
    yp = np.zeros((c, nb * B + 2 * K))
    yp[:, K:K + n] = ar
    # block j: x[jB, (j+1)B) against y[jB - K, (j+1)B + K)
    idx = np.arange(nb)[:, None] * B + np.arange(B + 2 * K)[None, :]
    return L, True, [sfft.rfft(yp[r][idx], L, axis=1) for r in range(c)]


def _near_sum(X: tuple, Y: tuple, K: int) -> np.ndarray:
    """``Σ_c Σ_i x[c, i] y[c, i + k]`` for ``k = -K .. K`` from the transforms
    (:func:`_near_spectra`) of ``x`` and ``y``."""
    L, blocked, Xs = X
    Ys = Y[2]
    if not blocked:
        out = sfft.irfft((np.conj(Xs) * Ys).sum(axis=0), L)
        return out[np.arange(-K, K + 1) % L]
    spec = 0.0
    for Xr, Yr in zip(Xs, Ys):
        spec = spec + (np.conj(Xr) * Yr).sum(axis=0)
    return sfft.irfft(spec, L)[:2 * K + 1]           # index j is the lag j - K


def _prefix(a: np.ndarray, K: int, j: np.ndarray) -> np.ndarray:
    """``Σ_{i<j} a[:, i]`` (each row) at indices ``j`` within ``K`` of either end, (rows, len(j))."""
    n = a.shape[1]
    zero = np.zeros((a.shape[0], 1))
    head = np.hstack([zero, np.cumsum(a[:, :K], axis=1)])              # j = 0 .. K
    tail = np.hstack([zero, np.cumsum(a[:, ::-1][:, :K], axis=1)])     # sums of the last m
    total = a.sum(axis=1, keepdims=True)
    return np.where(j <= K, head[:, np.minimum(j, K)], total - tail[:, np.clip(n - j, 0, K)])


def _main_lobe(r: np.ndarray, i: int) -> tuple[int, int]:
    """Indices [lo, hi] of the main lobe around the peak ``i``: until r rises again."""
    rr = np.where(np.isfinite(r), r, -np.inf)
    lo = i
    while lo > 0 and rr[lo - 1] <= rr[lo] + 1e-9:
        lo -= 1
    hi = i
    while hi < rr.size - 1 and rr[hi + 1] <= rr[hi] + 1e-9:
        hi += 1
    return lo, hi


def _resample(t: np.ndarray, x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    x2 = x if x.ndim == 2 else x[:, None]
    out = np.column_stack([np.interp(grid, t, x2[:, c], left=np.nan, right=np.nan)
                           for c in range(x2.shape[1])])
    return out


def _on_grids(t_log: np.ndarray, x: np.ndarray, t_cell: np.ndarray, y: np.ndarray, fs: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both records on grids of rate ``fs`` [Hz] from their first times: ``(log grid [s],
    log record, cell grid [s], cell record)``, each record (k, c) with NaN beyond its ends."""
    gl = np.arange(t_log[0], t_log[-1], 1.0 / fs)
    gc = np.arange(t_cell[0], t_cell[-1], 1.0 / fs)
    return gl, _resample(t_log, x, gl), gc, _resample(t_cell, y, gc)


def _coarse_ncc(t_log: np.ndarray, x: np.ndarray, t_cell: np.ndarray, y: np.ndarray,
                rate_hz: float, min_overlap_fraction: float
                ) -> tuple[float, tuple, np.ndarray, np.ndarray]:
    """Both records on grids of rate ``fs`` [Hz] (``rate_hz``, at most the cell's rate) and
    their masked NCC weighted by the overlap: ``(fs, grids, lags [samples], r)`` with
    ``grids`` :func:`_on_grids`' ``(log grid [s], log record, cell grid [s], cell record)``."""
    fs = float(min(rate_hz, 1.0 / np.median(np.diff(t_cell))))
    grids = _on_grids(t_log, x, t_cell, y, fs)
    gl, xs, gc, ys = grids
    min_ov = int(min_overlap_fraction * min(gl.size, gc.size))
    lags, r_ov, cover = masked_ncc(xs, ys, min_overlap=max(min_ov, 16))
    return fs, grids, lags, r_ov * cover


def _peaks(r: np.ndarray, i: int, offsets_s: np.ndarray) -> tuple[float, list[tuple[float, float]]]:
    """The best correlation outside the main lobe of the peak ``i`` of ``r`` (NaN when none)
    and the five best peaks as ``(offset [s], r)``; ``offsets_s`` is the offset of each lag."""
    lo, hi = _main_lobe(r, i)
    outside = np.concatenate([r[:lo], r[hi + 1:]])
    second = float(np.nanmax(outside)) if np.any(np.isfinite(outside)) else float("nan")
    peaks = local_maxima(np.nan_to_num(r, nan=-1.0))
    best = sorted(peaks, key=lambda p: -r[p])[:5]
    return second, [(float(offsets_s[p]), float(r[p])) for p in best]


def _parabola_frac(r: np.ndarray, i: int) -> float:
    """The sub-sample position of the peak ``i`` of ``r`` by a parabola through its
    neighbours, in samples within ±0.5 (0 at an edge or without a maximum)."""
    frac = 0.0
    if 0 < i < r.size - 1 and np.isfinite(r[i - 1]) and np.isfinite(r[i + 1]):
        den = r[i - 1] - 2 * r[i] + r[i + 1]
        if den < 0:
            frac = float(np.clip(0.5 * (r[i - 1] - r[i + 1]) / den, -0.5, 0.5))
    return frac


def _lobe_s(r: np.ndarray, offsets_s: np.ndarray, o_s: float) -> tuple[float, float]:
    """The offsets [s] spanned by the lobe of the curve ``r`` (at ``offsets_s``) that holds
    the offset ``o_s`` [s]: from the nearest lag up to the lobe's peak, then its
    :func:`_main_lobe`."""
    rr = np.where(np.isfinite(r), r, -np.inf)
    j = int(np.clip(np.searchsorted(offsets_s, o_s), 0, r.size - 1))
    while True:
        up = [k for k in (j - 1, j + 1) if 0 <= k < r.size and rr[k] > rr[j]]
        if not up:
            break
        j = max(up, key=lambda k: rr[k])
    lo, hi = _main_lobe(r, j)
    return float(offsets_s[lo]), float(offsets_s[hi])


def _competing_peak(r: np.ndarray, i: int, offsets_s: np.ndarray, side_lobe,
                    main_s: tuple[float, float] | None = None
                    ) -> tuple[float, list[tuple[float, float, float]]]:
    """The best correlation outside the main lobe of the peak ``i`` of the curve ``r``
    that competes with it, and the side lobes passed over on the way.

    The highest value outside the main lobe (and outside ``main_s``, the offsets [s] of the
    plain correlation's lobe when ``r`` is the whitened one: its ripples within that lobe
    are the precision of one offset, not other offsets; and outside the lobes passed over)
    is the candidate; ``side_lobe(offset [s], r)`` returns the fit test's z when the fit
    rules it out (then its lobe is passed over, as ``(offset [s], r, z)``, and the next is
    tried), else None (it is the second peak).  NaN when nothing outside the lobes remains.
    """
    keep = np.isfinite(r)
    lo, hi = _main_lobe(r, i)
    keep[lo:hi + 1] = False
    if main_s is not None:
        keep &= (offsets_s < main_s[0]) | (offsets_s > main_s[1])
    side: list[tuple[float, float, float]] = []
    while np.any(keep):
        j = int(np.argmax(np.where(keep, r, -np.inf)))
        o2 = float(offsets_s[j] + _parabola_frac(r, j) * (offsets_s[1] - offsets_s[0]))
        z = side_lobe(o2, float(r[j])) if len(side) < MAX_SIDE_LOBES else None
        if z is None:
            return float(r[j]), side
        side.append((o2, float(r[j]), float(z)))
        lo, hi = _main_lobe(r, j)
        keep[lo:hi + 1] = False
    return float("nan"), side
