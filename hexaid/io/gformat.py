"""printf ``%.Pg`` of float arrays, vectorised: the same characters as Python's ``%``.

Python formats a float by its exact binary value, correctly rounded to ``P`` significant
digits (ties to even), in fixed notation when the rounded value's decimal exponent ``X``
satisfies ``-4 <= X < P``, else in exponent notation; trailing zeros (and a bare decimal
point) are removed.  :func:`g_chars` computes the same per element with whole-array
operations: the ``P`` digits are ``rint(|x| 10^(P-1-X))`` with an exactly representable
power of ten, so the scaled value carries one rounding (at most half a unit in its last
place).  That rounding can only move the result where the scaled value lies within a
few units in its last place of a half-integer; such elements, exponent notation, non-finite
values and ``P`` beyond :data:`MAX_PRECISION` are left to Python's ``%`` (``fallback``),
so the text is Python's in every case.  ``tests/test_gformat.py`` checks it against ``%``
on millions of values over the whole double range, ties and decade boundaries included.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_PRECISION", "g_chars", "g_width"]

#: the largest ``P`` formatted here (the scaled value < 10^12 keeps an ulp of 1.2e-4 at
#: most, far from the 0.5 that decides a rounding)
MAX_PRECISION = 12
_POW10 = 10.0 ** np.arange(MAX_PRECISION + 6)     # exact: 10^k is a double for k <= 22
_DOT, _ZERO, _MINUS, _PAD = ord("."), ord("0"), ord("-"), ord(" ")


def g_width(precision: int) -> int:
    """Characters enough for any ``'%.{precision}g' % x``: ``-d.ddde+308`` (and for the
    sign and ``0.000ddd`` of :func:`g_chars`' fixed notation)."""
    return int(precision) + 7


def _digits(m: np.ndarray, p: int) -> np.ndarray:
    """ASCII digit planes (p, N) of the integers ``0 <= m < 10^p`` held as float64 (plane
    0 the leading digit), by int32 division in pieces of at most 6 digits."""
    out = np.empty((p, m.size), dtype=np.uint8)
    rest, last = m, p
    while last > 0:
        take = min(6, last)
        if last > take:                    # split off the low ``take`` digits, exactly
            d = _POW10[take]
            high = np.floor(rest / d)
            low = rest - high * d          # exact: integers below 2^53
            high += np.floor(low / d)      # the float quotient one off either way
            low = rest - high * d
        else:
            high, low = None, rest
        q = low.astype(np.int32)
        for j in range(last - 1, last - take - 1, -1):
            q10 = q // 10
            out[j] = q - 10 * q10 + _ZERO
            q = q10
        rest, last = high, last - take
    return out


def g_chars(x: np.ndarray, precision: int, out: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The characters of ``'%.{precision}g' % v`` for every element ``v`` of ``x``.

    Parameters
    ----------
    x : (N,) float64 array
        Best in blocks of some 10 000 elements (the temporaries then stay in the cache).
    precision : int
        ``P`` of ``%.Pg``, 1 to :data:`MAX_PRECISION`.
    out : (N, g_width(P)) uint8 array, optional
        Where to write ``chars`` (e.g. a block of columns of a whole CSV row).

    Returns
    -------
    chars : (N, g_width(P)) uint8
        ASCII: element ``i`` is ``chars[i, lo[i]:hi[i]]`` (column 0 holds its sign).
    lo, hi : (N,) intp
        Where each element's text starts and ends; NaN has none (``lo == hi``: an empty
        CSV field, as pandas writes it).
    fallback : (N,) bool
        Elements not formatted here (exponent notation, ±inf, the rare rounding too close
        to call): their ``chars``, ``lo``, ``hi`` are undefined; format them with ``%``.
    """
    p = int(precision)
    if not 1 <= p <= MAX_PRECISION:
        raise ValueError(f"precision {p} outside 1..{MAX_PRECISION}")
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = x.size
    with np.errstate(all="ignore"):
        ax = np.abs(x)
        lo_m, hi_m = _POW10[p - 1], _POW10[p]
        e = np.floor(np.log10(ax))
        ok = (e >= -5) & (e < p)               # finite, non-zero, near fixed notation
        e = np.where(ok, e, 0.0).astype(np.intp)
        s = ax * _POW10[p - 1 - e]             # p - 1 - e in 0 .. p + 4
        # log10 may be one off next to a power of ten: put s in [10^(p-1), 10^p)
        off = np.flatnonzero(ok & ((s < lo_m) | (s >= hi_m)))
        if off.size:
            ee = e[off] + np.where(s[off] >= hi_m, 1, -1)
            kk = p - 1 - ee                    # -1 .. p + 5
            e[off] = ee
            s[off] = np.where(kk >= 0, ax[off] * _POW10[np.abs(kk)], ax[off] / _POW10[np.abs(kk)])
        m = np.rint(s)
        # the rounding is not certain within an ulp of s (< 10^p) of a half-integer
        # (|s - rint(s)| is exact, and 0.5 at a half-integer)
        close = np.abs(s - m) >= 0.5 - 2.0 * np.spacing(hi_m)
    up = m >= hi_m                             # 9.99..95 -> 10.0..0
    m[up] = lo_m
    e[up] += 1
    zero = ax == 0
    fallback = ~(zero | np.isnan(x)) & ~(ok & ~close & (e >= -4) & (e < p))
    use = ok & ~fallback
    e = np.where(use, e, 0)
    digits = _digits(np.where(use, m, 0.0), p)     # zero, NaN and fallback: digits 0
    nz = np.ones(n, dtype=np.int8)                 # significant digits up to the last non-0
    for j in range(1, p):
        nz[digits[j] != _ZERO] = j + 1
    # fixed notation, unsigned, in columns 1..: X >= 0: d_0..d_X '.' d_X+1..d_p-1;
    # X < 0: '0' '.' (-X-1 zeros) d_0..d_p-1 (columns past the text are left as they fall)
    # (selections by uint8 arithmetic, b + (a - b) * mask, wrapping modulo 256: 4x faster
    # than np.where here)
    e8 = e.astype(np.int8)
    is_x = {v: (e8 == v).view(np.uint8) for v in range(-4, p)}
    small = (e8 < 0).view(np.uint8)
    any_small = bool(small.any())
    chars = np.empty((n, g_width(p)), dtype=np.uint8) if out is None else out
    chars[:, 0] = _MINUS
    for j in range(p + 5):
        if j == 0:
            col = digits[0]
        elif j < p:
            a, b = digits[j], digits[j - 1]
            col = b + (a - b) * (e8 >= j).view(np.uint8) + (_DOT - b) * is_x[j - 1]
        elif j == p:
            b = digits[p - 1]
            col = b + (_DOT - b) * is_x[p - 1]
        else:
            col = None
        if any_small:
            fill = np.full(n, _DOT if j == 1 else _ZERO, np.uint8)
            for v in range(-4, 0):
                d = j - 1 + v
                if j >= 2 and 0 <= d < p:
                    fill += (digits[d] - fill) * is_x[v]
            col = fill if col is None else col + (fill - col) * small
        if col is not None:
            chars[:, j + 1] = col
    e1 = e8 + np.int8(1)
    length = np.where(e8 >= 0, np.where(nz <= e1, e1, nz + np.int8(1)), np.int8(1) - e8 + nz)
    neg = np.signbit(x)
    lo = (~neg).astype(np.intp)
    hi = length.astype(np.intp) + 1
    nan = np.isnan(x)
    if nan.any():
        lo[nan] = hi[nan] = 0
    return chars, lo, hi, fallback
