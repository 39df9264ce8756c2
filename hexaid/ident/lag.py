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

__all__ = ["xcorr_lag_s", "xcorr_lag_ranges_s", "correlation_blocks", "command_spectra", "peak_lag_s"]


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


# --------------------------------------------------------------------------------------
# The same lag over chosen segments, with the command window fixed.
#
# Over a finite record the plain cross-correlation of a delayed response is not exactly the
# shifted correlation of the undelayed one (the overlap changes with the shift), which moves
# a broad peak by a few ms.  With the *command* window W fixed and the response read beyond
# it, ``c(k) = Σ_{t∈W} (u(t) - ū_W) y(t + k)``, a response delayed by d samples gives
# exactly ``c(k - d)``: T_p - T_n is then exactly T_d for an integer-sample delay whatever
# the excitation, and the parabolic refinement keeps it to a small fraction of a sample
# otherwise.


def command_spectra(command: np.ndarray, ranges: list[tuple[int, int]], max_lag: int) -> list:
    """The conjugate spectra of the mean-removed command over each block that
    :func:`correlation_blocks` correlates with a response: computed once for several
    responses of the same command and blocks (the measured and the nominal one, a nominal
    model's variants), the same values."""
    u = np.asarray(command, dtype=np.float64)
    out = []
    for a, b in ranges:
        m = b - a
        nfft = 1 << int(np.ceil(np.log2(m + 2 * max_lag + m)))
        uc = u[a:b] - u[a:b].mean()
        out.append(np.conj(np.fft.rfft(uc, nfft)))
    return out


def correlation_blocks(command: np.ndarray, response: np.ndarray,
                       ranges: list[tuple[int, int]], max_lag: int,
                       spectra: list | None = None) -> np.ndarray:
    """Cross-correlations ``c_b(k) = Σ_{t∈block b} (u(t) - ū_b) y(t + k)``, ``|k| <= max_lag``.

    Parameters
    ----------
    command, response : ndarray (N,)
        Same uniform grid.
    ranges : list of (int, int)
        Blocks ``[a, b)`` of command samples; the response is read over
        ``[a - max_lag, b + max_lag)``, which must lie in ``[0, N)``.
    max_lag : int [samples]
    spectra : list, optional
        :func:`command_spectra` of ``command``, ``ranges`` and ``max_lag`` (default
        computed here).

    Returns
    -------
    ndarray (len(ranges), 2 max_lag + 1)
        Row b holds ``c_b(k)`` for ``k = -max_lag .. max_lag``.
    """
    y = np.asarray(response, dtype=np.float64)
    for a, b in ranges:
        if a - max_lag < 0 or b + max_lag > y.size:
            raise ValueError(f"block [{a}, {b}) with max_lag {max_lag} leaves the record")
    if spectra is None:
        spectra = command_spectra(command, ranges, max_lag)
    out = np.empty((len(ranges), 2 * max_lag + 1))
    for j, ((a, b), U) in enumerate(zip(ranges, spectra)):
        seg = y[a - max_lag:b + max_lag]
        nfft = 2 * (U.size - 1)
        cc = np.fft.irfft(np.fft.rfft(seg, nfft) * U, nfft)
        out[j] = cc[: 2 * max_lag + 1]
    return out


def peak_lag_s(c: np.ndarray, max_lag: int, fs_hz: float) -> np.ndarray:
    """Lag [s] of the maximum of each row of ``c`` (lags ``-max_lag..max_lag``), refined by a
    parabola through the three values around it (NaN when the peak is at the edge)."""
    c = np.atleast_2d(np.asarray(c, dtype=np.float64))
    i = np.argmax(c, axis=1)
    rows = np.arange(c.shape[0])
    inner = (i > 0) & (i < c.shape[1] - 1)
    ii = np.clip(i, 1, c.shape[1] - 2)
    a, b, d = c[rows, ii - 1], c[rows, ii], c[rows, ii + 1]
    den = a - 2 * b + d
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(den != 0, 0.5 * (a - d) / den, 0.0)
    lag = (i - max_lag + np.where(inner, frac, 0.0)) / fs_hz
    return np.where(inner, lag, np.nan)


def xcorr_lag_ranges_s(command: np.ndarray, response: np.ndarray, fs_hz: float,
                       ranges: list[tuple[int, int]], max_lag_s: float = 1.0) -> float:
    """Lag [s] of ``response`` behind ``command`` over the command windows ``ranges``.

    The definition of :func:`xcorr_lag_s` (maximum of the cross-correlation of the
    mean-removed command and the response, parabolic sub-sample refinement), summed over
    the windows, each with the command window fixed and the response read ``max_lag_s``
    beyond it (see above).  Ranges are clipped to leave that margin in the record.
    """
    kmax = int(round(max_lag_s * fs_hz))
    n = np.asarray(response).size
    rr = [(max(a, kmax), min(b, n - kmax)) for a, b in ranges]
    rr = [(a, b) for a, b in rr if b - a > 2]
    if not rr:
        return float("nan")
    c = correlation_blocks(command, response, rr, kmax).sum(axis=0)
    return float(peak_lag_s(c, kmax, fs_hz)[0])
