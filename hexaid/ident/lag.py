"""The response lag of a channel, as hexaid defines T_n and T_p (section V.B, eq. 25).

``T_n`` is the lag of the nominal model's response behind the command and ``T_p`` the lag
of the measured response behind the command.  hexaid measures a lag as the shift that
maximises the cross-correlation of the mean-removed command and response over the chosen
segments, refined below one sample by fitting a parabola through the three correlation
values around the peak.  Because ``Λ_p = e^{-s T_d} Λ_n`` (eq. 17), ``T_p - T_n = T_d``
exactly for a noise-free response, whatever the excitation; the values of T_n and T_p
themselves depend on the excitation (the paper's "approximately 0.3 s" is such a reading).
"""

from __future__ import annotations

import numpy as np

__all__ = ["xcorr_lag_s"]


def xcorr_lag_s(command: np.ndarray, response: np.ndarray, fs_hz: float,
                max_lag_s: float = 1.0) -> float:
    """Lag [s] of ``response`` behind ``command`` (both sampled uniformly at ``fs_hz``).

    Parameters
    ----------
    command, response : ndarray (N,)
        Same grid, time first.
    fs_hz : float [Hz]
    max_lag_s : float [s]
        Largest lag searched (both signs).

    Returns
    -------
    float [s]
        Positive when the response lags the command.
    """
    u = np.asarray(command, dtype=np.float64)
    y = np.asarray(response, dtype=np.float64)
    if u.shape != y.shape or u.ndim != 1:
        raise ValueError(f"command {u.shape} and response {y.shape} must be equal 1-D arrays")
    u = u - u.mean()
    y = y - y.mean()
    n = u.size
    kmax = int(min(max_lag_s * fs_hz, n // 2))
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    cc = np.fft.irfft(np.fft.rfft(y, nfft) * np.conj(np.fft.rfft(u, nfft)), nfft)
    lags = np.concatenate([np.arange(0, kmax + 1), np.arange(-kmax, 0)])
    vals = np.concatenate([cc[: kmax + 1], cc[-kmax:]]) if kmax > 0 else cc[:1]
    order = np.argsort(lags)
    lags, vals = lags[order], vals[order]
    i = int(np.argmax(vals))
    frac = 0.0
    if 0 < i < len(vals) - 1:
        a, b, c = vals[i - 1], vals[i], vals[i + 1]
        den = a - 2 * b + c
        if den != 0:
            frac = 0.5 * (a - c) / den
    return float((lags[i] + frac) / fs_hz)
