"""The disturbance band from a signal's spectrum (for the rejection side of the τ range)."""

from __future__ import annotations

import numpy as np

from hexaid.errors import InputError

__all__ = ["disturbance_band_hz"]


def disturbance_band_hz(t_s: np.ndarray, signal: np.ndarray, fraction: float = 0.9) -> float:
    """The frequency [Hz] below which ``fraction`` of the signal's non-DC power lies.

    Parameters
    ----------
    t_s : array (N,) [s]
        Sample times, increasing; resampled linearly onto a uniform grid at the median
        sample interval when not uniform.
    signal : array (N,) or (N, k) [any unit, e.g. m/s²]
        The disturbance (``d̂`` or the load cell); time is the first axis, the power of
        the k columns is summed.
    fraction : float [-]
        Share of the power, ``0 < fraction < 1`` (default 0.9).

    Returns
    -------
    float [Hz]
        The lowest periodogram frequency at which the cumulative power (mean removed, DC
        bin excluded) reaches ``fraction`` of the total.

    Examples
    --------
    >>> t = np.arange(0, 20, 0.01)
    >>> round(disturbance_band_hz(t, np.sin(2 * np.pi * 0.5 * t)), 3)
    0.5
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(signal, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if t.ndim != 1 or x.ndim != 2 or x.shape[0] != t.size:
        raise InputError(f"t_s (shape {t.shape}) and signal (shape {np.shape(signal)}) "
                         "must share their first axis")
    if not 0.0 < fraction < 1.0:
        raise InputError(f"fraction={fraction} must be between 0 and 1")
    keep = np.isfinite(t) & np.all(np.isfinite(x), axis=1)
    t, x = t[keep], x[keep]
    if t.size < 8:
        raise InputError(f"signal has {t.size} finite samples; need at least 8 for a spectrum")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("t_s must be strictly increasing")
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) > 1e-6 * step:
        tu = np.arange(t[0], t[-1] + 0.5 * step, step)
        tu = tu[tu <= t[-1]]
        x = np.column_stack([np.interp(tu, t, col) for col in x.T])
    x = x - x.mean(axis=0)
    power = np.sum(np.abs(np.fft.rfft(x, axis=0)) ** 2, axis=1)[1:]   # no DC bin
    freq = np.fft.rfftfreq(x.shape[0], d=step)[1:]
    total = float(power.sum())
    if not total > 0:
        raise InputError("signal is constant: no non-DC power to define a band")
    k = int(np.searchsorted(np.cumsum(power), fraction * total))
    return float(freq[min(k, freq.size - 1)])
