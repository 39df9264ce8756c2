"""Exact frequency-domain filtering of sampled signals by continuous transfer functions.

``filter_exact(x, fs_hz, H)`` multiplies the DFT of ``x`` by ``H(jω)`` evaluated exactly at
every DFT frequency and transforms back: the discrete filter's frequency response *is* the
continuous one, up to the Nyquist frequency, with no warping (Tustin) and no hold
(ZOH) error, and irrational factors such as a fractional delay ``e^{-sT}`` are exact.

Initial and final conditions: the record is extended by ``pad_s`` of its first value
before the start (the filter starts in the steady state of the first sample, so there is
no start-up transient from zero state) and of its last value after the end, then a smooth
ramp closes the period; ``pad_s`` must cover the filter's settling time, which
:func:`settling_time_s` gives from its slowest pole.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from hexaid.core.models import TFLike, coefficients

# numpy's FFT (pocketfft, as scipy.fft: the same values bit for bit), so that a replay
# does not pay scipy's import (about 0.4-0.9 s) at start-up

_BLOCK = 65_536      # frequencies per block of tf_response (a long record has some 500 000)

__all__ = ["tf_response", "settling_time_s", "filter_exact", "FrequencyGrid", "next_fast_len"]


def next_fast_len(target: int) -> int:
    """The smallest ``2^a 3^b 5^c >= target`` (``scipy.fft.next_fast_len(target, real=True)``)."""
    target = int(target)
    if target <= 6:
        return max(target, 1)
    best = 1 << (target - 1).bit_length()        # a power of two is always a candidate
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            # the smallest power of two taking p35 to at least target
            q = -(-target // p35)
            m = p35 << (q - 1).bit_length()
            if m < best:
                best = m
            p35 *= 3
            if p35 == target:
                return target
        p5 *= 5
        if p5 == target:
            return target
    return best


def tf_response(sys: TFLike, omega_rad_s: np.ndarray) -> np.ndarray:
    """``sys(jω)`` for a SISO transfer function or ``(num, den)``, vectorised (Horner)."""
    num, den = coefficients(sys)
    w = np.asarray(omega_rad_s, dtype=float)
    if w.ndim != 1 or w.size <= _BLOCK:
        s = 1j * w
        return np.polyval(num, s) / np.polyval(den, s)
    out = np.empty(w.shape, dtype=complex)
    for a in range(0, w.size, _BLOCK):     # in blocks that stay in the cache: the same values
        b = 1j * w[a:a + _BLOCK]
        np.divide(np.polyval(num, b), np.polyval(den, b), out=out[a:a + _BLOCK])
    return out


def settling_time_s(systems: Sequence[TFLike], decades: float = 7.0,
                    cap_s: float = 120.0) -> float:
    """Time [s] for the slowest pole of ``systems`` to decay by ``10**-decades``."""
    slowest = np.inf
    for sys in systems:
        p = np.roots(coefficients(sys)[1])
        if p.size:
            slowest = min(slowest, float(np.min(-p.real)))
    if not np.isfinite(slowest) or slowest <= 0:
        return cap_s
    return float(min(decades * np.log(10.0) / slowest, cap_s))


class FrequencyGrid:
    """The padded DFT layout for records of ``n`` samples at ``fs_hz`` [Hz].

    Build once per record length, then :meth:`forward` / :meth:`inverse` any number of
    signals and filters (several τ in one pass share the forward transforms).
    """

    def __init__(self, n: int, fs_hz: float, pad_s: float):
        if n < 2:
            raise ValueError(f"record of n={n} samples is too short to filter")
        if fs_hz <= 0:
            raise ValueError(f"sampling rate fs_hz={fs_hz} must be positive")
        self.n = int(n)
        self.fs_hz = float(fs_hz)
        self.pad = int(np.ceil(pad_s * fs_hz))
        self.ramp = max(self.pad // 4, 16)
        self.length = next_fast_len(self.n + 2 * self.pad + self.ramp)
        self.omega = 2 * np.pi * np.fft.rfftfreq(self.length, d=1.0 / self.fs_hz)

    def extend(self, x: np.ndarray) -> np.ndarray:
        """Pad (time first, any trailing shape) as the module docstring describes."""
        x = np.asarray(x, dtype=float)
        first, last = x[:1], x[-1:]
        tail = self.length - self.n - 2 * self.pad
        w = 0.5 - 0.5 * np.cos(np.pi * (np.arange(tail) + 0.5) / tail)   # 0 -> 1
        w = w.reshape((-1,) + (1,) * (x.ndim - 1))
        ramp = last + (first - last) * w
        return np.concatenate([np.repeat(first, self.pad, axis=0), x,
                               np.repeat(last, self.pad, axis=0), ramp], axis=0)

    def forward(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Spectrum of the extended record (time on the first axis; the columns of a 2-D
        record are transformed one after the other: the same values as one transform
        along the first axis, at about half its cost for a long record).

        ``out``, for a 1-D record: a complex array of ``length // 2 + 1`` to write the
        spectrum into, returned (one reused for several records is not fresh memory for
        each: the same values as a new one)."""
        ext = self.extend(x)
        if out is not None:
            if ext.ndim != 1:
                raise ValueError("FrequencyGrid.forward: out= is for a 1-D record")
            return np.fft.rfft(ext, out=out)
        if ext.ndim != 2 or ext.shape[1] < 2:
            return np.fft.rfft(ext, axis=0)
        out = np.empty((ext.shape[1], self.length // 2 + 1), dtype=complex).T
        for k in range(ext.shape[1]):
            out[:, k] = np.fft.rfft(ext[:, k])
        return out

    def inverse(self, spectrum: np.ndarray) -> np.ndarray:
        """Back to the time domain, cut to the original ``n`` samples (a 2-D spectrum
        column by column, as :meth:`forward`)."""
        if spectrum.ndim != 2 or spectrum.shape[1] < 2:
            y = np.fft.irfft(spectrum, n=self.length, axis=0)
            return y[self.pad:self.pad + self.n]
        out = np.empty((self.n, spectrum.shape[1]))
        for k in range(spectrum.shape[1]):
            out[:, k] = np.fft.irfft(spectrum[:, k], n=self.length)[self.pad:self.pad + self.n]
        return out

    def apply(self, spectrum: np.ndarray, H: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """``inverse(spectrum * H)`` with ``H`` on :attr:`omega` (broadcast over columns);
        with ``overwrite`` the product is made in ``spectrum`` itself (a spectrum not needed
        again: the same values without a second array of its size)."""
        H = np.asarray(H).reshape((-1,) + (1,) * (spectrum.ndim - 1))
        if overwrite:
            spectrum *= H
            return self.inverse(spectrum)
        return self.inverse(spectrum * H)


def filter_exact(x: np.ndarray, fs_hz: float,
                 H: TFLike | Callable[[np.ndarray], np.ndarray],
                 pad_s: float | None = None) -> np.ndarray:
    """Filter ``x`` (time first) by the continuous ``H`` exactly in the frequency domain.

    Parameters
    ----------
    x : ndarray (N,) or (N, k)
        Uniformly sampled signal(s).
    fs_hz : float [Hz]
    H : control.TransferFunction, ``(num, den)`` or callable
        The filter; a callable takes ω [rad/s] and returns ``H(jω)``.
    pad_s : float, optional [s]
        Steady-state padding; default :func:`settling_time_s` of ``H`` (transfer functions),
        or 30 s.
    """
    if isinstance(H, tuple) or hasattr(H, "num"):
        sys = H
        pad = settling_time_s([sys]) if pad_s is None else pad_s
        grid = FrequencyGrid(len(x), fs_hz, pad)
        return grid.apply(grid.forward(x), tf_response(sys, grid.omega), overwrite=True)
    grid = FrequencyGrid(len(x), fs_hz, 30.0 if pad_s is None else pad_s)
    return grid.apply(grid.forward(x), H(grid.omega), overwrite=True)
