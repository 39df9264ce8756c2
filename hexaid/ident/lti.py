"""Exact zero-order-hold responses of continuous models, with fractional input delays.

The inner loops of the vehicle see the logged setpoint as a zero-order hold (ZOH) of its
samples, delayed by ``T_d`` (Fig. 4, eq. 17).  :func:`zoh_delay_filter` gives the exact
discrete equivalent of ``e^{-s T} B(s)/A(s)`` for a ZOH input at the sample period ``h``
for *any* ``T >= 0``, not only multiples of ``h``: with ``T = d h + ε`` (``0 <= ε < h``)
the input sample ``u[k-d]`` acts over the last ``h - ε`` of each period and ``u[k-d-1]``
over the first ``ε`` (Åström & Wittenmark, *Computer-Controlled Systems*, sec. 2.3)::

    x[k+1] = Φ x[k] + Γ0 u[k-d] + Γ1 u[k-d-1]
    Γ0 = ∫_0^{h-ε} e^{As} ds B,   Γ1 = e^{A(h-ε)} ∫_0^{ε} e^{As} ds B

so a delay can be fitted as a continuous parameter (sub-sample resolution).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import linalg, signal

__all__ = ["zoh_delay_filter", "steady_state", "zoh_response", "tf_coefficients", "simulate_runs",
           "PackedRuns", "simulate_packed", "DelayBasis", "packed_residuals"]


def tf_coefficients(sys) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of a SISO :class:`control.TransferFunction` (descending powers)."""
    num = np.atleast_1d(np.squeeze(sys.num[0][0])).astype(np.float64)
    den = np.atleast_1d(np.squeeze(sys.den[0][0])).astype(np.float64)
    return num, den


def _expm_small(M: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: scaling and squaring of a degree-14 Taylor
    polynomial (relative error below 1e-15 after scaling to norm <= 1/2; for the 3x3-5x5
    matrices here this is much faster than :func:`scipy.linalg.expm` at large norms)."""
    norm = float(np.max(np.sum(np.abs(M), axis=1)))
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = M / (2.0 ** s)
    n = M.shape[0]
    E = np.eye(n)
    term = np.eye(n)
    for k in range(1, 15):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def _int_expm(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A t}, ∫_0^t e^{As} ds B)`` from one augmented matrix exponential."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * t
    M[:n, n:] = B * t
    E = _expm_small(M) if n < 8 else linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def _state_space(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of :func:`scipy.signal.tf2ss` ``(num, den)`` for a strictly proper model
    with leading zeros trimmed (as :func:`zoh_delay_filter` passes it): its steps
    (normalisation by ``den[0]``, the controllable canonical form) without its checks, the
    same arrays bit for bit (tests/test_ident_fast_paths.py); tf2ss itself for anything
    else, such as a leading numerator coefficient it would trim (``|b0 / a0| <= 1e-14``)."""
    if not (0 < num.size < den.size) or num.ndim != 1 or den.ndim != 1 or den[0] == 0:
        return signal.tf2ss(num, den)[:3]
    b, a = num / den[0], den / den[0]
    if not abs(b[0]) > 1e-14:
        return signal.tf2ss(num, den)[:3]
    n = a.size - 1
    b = np.concatenate((np.zeros(a.size - b.size), b))
    A = np.concatenate((-a[None, 1:], np.eye(n - 1, n)))
    C = b[None, 1:] - b[0] * a[None, 1:]
    return A, np.eye(n, 1), C


@functools.lru_cache(maxsize=64)
def _zoh_parts(num: tuple, den: tuple, h: float) -> tuple:
    """The delay-independent part of :func:`zoh_delay_filter`: ``(A, B, C, Φ, Γ, a, R)``
    (a fit that steps only the delay, and its finite differences, reuse it; read-only).

    ``R`` (n × n) maps an input vector ``Γ`` to the numerator of ``C (zI - Φ)⁻¹ Γ``
    (descending powers ``z^{n-1} .. z^0``): with ``adj(zI - Φ) = Σ_k M_k z^{n-1-k}``,
    ``M_0 = I``, ``M_k = Φ M_{k-1} + a_k I`` (Faddeev-LeVerrier, ``a`` the coefficients of
    ``det(zI - Φ)``), row ``k`` of ``R`` is ``C M_k``.  The matrix determinant lemma,
    ``det(zI - Φ + Γ C) = det(zI - Φ) + C adj(zI - Φ) Γ``, makes ``R Γ`` the ss2tf
    numerator ``poly(Φ - Γ C) - poly(Φ)`` without its eigenvalues, and without the
    cancellation of that difference."""
    A, B, C = _state_space(np.asarray(num, dtype=np.float64), np.asarray(den, dtype=np.float64))
    Phi, G_full = _int_expm(A, B, h)
    a = np.real(np.poly(Phi))
    n = Phi.shape[0]
    R = np.empty((n, n))
    M = np.eye(n)
    for k in range(n):
        R[k] = C[0] @ M
        M = Phi @ M + a[k + 1] * np.eye(n)
    for x in (A, B, C, Phi, G_full, a, R):
        x.flags.writeable = False
    return A, B, C, Phi, G_full, a, R


def _split_delay(delay_s: float, h: float) -> tuple[int, float]:
    """``(d, ε)`` with ``delay_s = d h + ε``, ``0 <= ε < h`` (module docstring)."""
    d = int(np.floor(delay_s / h + 1e-9))
    eps = max(delay_s - d * h, 0.0)
    if eps > h * (1 - 1e-9):
        d, eps = d + 1, 0.0
    return d, eps


def _delay_gammas(A: np.ndarray, B: np.ndarray, G_full: np.ndarray, h: float, eps: float,
                  fast: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(Γ0, Γ1)`` of the module docstring for the fractional part ``ε`` of a delay.
    ``fast``: ``Γ1 = Γ - Γ0`` (the two integrals split ``∫_0^h e^{As} ds B`` at ``h - ε``),
    one matrix exponential instead of two: the same values to rounding."""
    if eps <= 0.0:
        return G_full, np.zeros_like(G_full)
    E_rest, G0 = _int_expm(A, B, h - eps)
    if fast:
        return G0, G_full - G0
    _, G_eps = _int_expm(A, B, eps)
    return G0, E_rest @ G_eps


def steady_state(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """:func:`scipy.signal.lfilter_zi` of a filter with ``a[0] = 1`` (as
    :func:`zoh_delay_filter` gives): the same linear system solved the same way, so the
    same values bit for bit, without its per-call checks (a fit asks for one per
    evaluation).

    Parameters
    ----------
    b, a : ndarray
        Filter coefficients, ``a[0] == 1``.

    Returns
    -------
    ndarray (max(len(a), len(b)) - 1,)
        The state of :func:`scipy.signal.lfilter` in the steady state of a unit input.
    """
    b = np.asarray(b, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    if a.size == 0 or a[0] != 1.0:
        return signal.lfilter_zi(b, a)
    n = max(a.size, b.size)
    if a.size < n:
        a = np.concatenate((a, np.zeros(n - a.size)))
    elif b.size < n:
        b = np.concatenate((b, np.zeros(n - b.size)))
    if n < 2:
        return np.zeros(0)
    # I - companion(a).T: eye, a[1:] added to the first column, -1 above the diagonal
    IminusA = np.eye(n - 1)
    IminusA[:, 0] += a[1:]
    idx = np.arange(n - 2)
    IminusA[idx, idx + 1] = -1.0
    return np.linalg.solve(IminusA, b[1:] - a[1:] * b[0])


def _linear_filter_kernel():
    """scipy's direct-form filter (what :func:`scipy.signal.lfilter` calls for an IIR
    filter after its checks), or None when this scipy has none by that name."""
    try:
        from scipy.signal._sigtools import _linear_filter
    except ImportError:         # pragma: no cover - a scipy without the private kernel
        return None
    return _linear_filter


_LINEAR_FILTER = _linear_filter_kernel()


def _lfilter_iir(b: np.ndarray, a: np.ndarray, x: np.ndarray,
                 zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scipy.signal.lfilter` ``(b, a, x, zi=zi)`` of float64 1-D arrays (``zi`` of
    ``max(len(a), len(b)) - 1``): for ``len(a) > 1`` the call lfilter itself makes after its
    checks, without them (the same values bit for bit, tests/test_ident_fast_paths.py; a
    fit's simulation makes one per run, about 3300 on an hour's flight)."""
    if _LINEAR_FILTER is None or a.size < 2:
        return signal.lfilter(b, a, x, zi=zi)
    return _LINEAR_FILTER(b, a, x, -1, zi)


def _trimmed(x, side: str = "f") -> np.ndarray:
    """``np.trim_zeros`` of the 1-D float64 ``x`` (leading zeros ``"f"``, trailing ``"b"``):
    the same array, without its per-call overhead (a fit asks for three per evaluation)."""
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    nz = np.flatnonzero(x)
    if nz.size == 0:
        return x[:0]
    return x[nz[0]:] if side == "f" else x[:nz[-1] + 1]


def zoh_delay_filter(num: Sequence[float], den: Sequence[float], fs_hz: float,
                     delay_s: float = 0.0, fast: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of ``e^{-s delay} num(s)/den(s)`` at ``fs_hz``.

    Parameters
    ----------
    num, den : sequence of float
        Strictly proper continuous transfer function, descending powers of ``s``.
    fs_hz : float [Hz]
        Sample rate of the held input and of the output.
    delay_s : float [s]
        Input delay ``>= 0`` (any value, not only multiples of ``1/fs_hz``).
    fast : bool
        One matrix exponential instead of two (:func:`_delay_gammas`) and the numerator
        by the adjugate instead of two characteristic polynomials (:func:`_zoh_parts`):
        about 2.5x faster, the same values to rounding (not bit for bit; the DC gain's
        rounding error is 3-5 times smaller, without the difference of polynomials).

    Returns
    -------
    b, a : ndarray
        Discrete filter for :func:`scipy.signal.lfilter` (``a[0] = 1``).

    Examples
    --------
    >>> b, a = zoh_delay_filter([1.0], [1.0, 1.0], 10.0, delay_s=0.25)
    >>> float(np.sum(b) / np.sum(a))   # unit DC gain
    1.0
    """
    if not fs_hz > 0:
        raise ValueError(f"fs_hz={fs_hz} must be positive")
    if not delay_s >= 0:
        raise ValueError(f"delay_s={delay_s} must be non-negative")
    num, den = _trimmed(num), _trimmed(den)
    if num.size >= den.size:
        raise ValueError("zoh_delay_filter needs a strictly proper transfer function")
    h = 1.0 / fs_hz
    d, eps = _split_delay(delay_s, h)
    A, B, C, Phi, G_full, a, R = _zoh_parts(tuple(num.tolist()), tuple(den.tolist()), h)
    G0, G1 = _delay_gammas(A, B, G_full, h, eps, fast)
    if fast:    # numerator of C (zI - Φ)^-1 Γ by the adjugate (_zoh_parts; no feed-through)
        b0 = np.concatenate([[0.0], R @ G0[:, 0]])
        b1 = np.concatenate([[0.0], R @ G1[:, 0]]) if eps > 0 else np.zeros_like(a)
    else:       # the same as det(zI-Φ+ΓC) - det(zI-Φ) with D = 0 (ss2tf identity)
        b0 = np.real(np.poly(Phi - G0 @ C)) - a
        b1 = np.real(np.poly(Phi - G1 @ C)) - a if eps > 0 else np.zeros_like(a)
    # y = z^{-d} (b0(z) + z^{-1} b1(z)) / a(z) u  in powers of z^{-1}
    b = np.concatenate([b0, [0.0]]) + np.concatenate([[0.0], b1])
    b = np.concatenate([np.zeros(d), b])
    a = np.concatenate([a, np.zeros(b.size - a.size)]) if b.size > a.size else a
    return b, a


def zoh_response(num: Sequence[float], den: Sequence[float], u: np.ndarray, fs_hz: float,
                 delay_s: float = 0.0, u0: float | None = None) -> np.ndarray:
    """Response at the sample instants to the ZOH of ``u``, delayed by ``delay_s``.

    The system starts in the steady state of the constant input ``u0`` (default
    ``u[0]``), held also over the delay before the first sample.

    Parameters
    ----------
    num, den : sequence of float
        Strictly proper continuous model (descending powers of ``s``).
    u : ndarray (N,)
        Input samples (uniform at ``fs_hz``, time first).
    fs_hz : float [Hz]
    delay_s : float [s]
    u0 : float, optional
        Input before the first sample.

    Returns
    -------
    ndarray (N,)
        ``y[k]`` at ``t_k``: depends on inputs up to ``u[k-1]`` (no feed-through).
    """
    u = np.asarray(u, dtype=np.float64)
    b, a = zoh_delay_filter(num, den, fs_hz, delay_s)
    start = float(u[0] if u0 is None else u0)
    zi = steady_state(b, a) * start
    y, _ = signal.lfilter(b, a, u, zi=zi)
    return y


def simulate_runs(num: Sequence[float], den: Sequence[float], u: np.ndarray, fs_hz: float,
                  runs, delay_s: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
    """:func:`zoh_response` over each run ``(i0, i1, ranges)`` of the grid.

    Each run is simulated from ``i0`` (steady state at ``u[i0]``) to ``i1``; samples outside
    every run are NaN.

    Returns
    -------
    ndarray (N,)
    """
    u = np.asarray(u, dtype=np.float64)
    y = np.full(u.size, np.nan) if out is None else out
    _simulate_spans(num, den, fs_hz, delay_s, u, [(i0, i1) for i0, i1, _ in runs], y, False)
    return y


def _simulate_spans(num, den, fs_hz: float, delay_s: float, u: np.ndarray, spans, out: np.ndarray,
                    shift: bool) -> None:
    """:func:`zoh_delay_filter`'s response on each span ``[s, e)`` of ``u`` into ``out``,
    each from the steady state of its first sample (held before it, over the delay too).

    ``shift``: the delay's whole samples ``k`` (the filter's leading zeros) are a shift: the
    filter without them runs on the span's first ``e - s - k`` samples and its output lands
    ``k`` later, after ``k`` samples of the steady output.  The same values as the filter
    with its zeros to rounding (not bit for bit), whose ``k`` extra states lfilter would
    otherwise carry through every sample (a 60 ms delay at 250 Hz: 15 more than the
    model's 3-5).  The filter is then :func:`zoh_delay_filter`'s ``fast`` one (the same
    values to rounding too)."""
    b, a = zoh_delay_filter(num, den, fs_hz, delay_s, fast=shift)
    k = int(np.flatnonzero(b)[0]) if shift and np.any(b) else 0
    if k:
        b, a = b[k:], _trimmed(a, "b")
    zi0 = steady_state(b, a)
    for s, e in spans:
        seg = u[s:e]
        if seg.size == 0:
            continue
        y0, _ = _lfilter_iir(b, a, seg[:max(seg.size - k, 1)], zi0 * seg[0])
        m = min(k, seg.size)
        out[s:s + m] = y0[0]                # the steady output, before the delayed input
        out[s + m:e] = y0[:seg.size - m]


@dataclass(frozen=True)
class PackedRuns:
    """The simulation runs of a fit packed end to end, so that each model evaluation
    touches only the samples it needs (not the whole grid).

    Attributes
    ----------
    take : ndarray (M,) of int
        Grid index of each packed sample (the runs' spans, in order).
    bounds : tuple of (int, int)
        Packed ``[start, end)`` of each run.
    pick : ndarray (n,) of int
        Packed positions of the segment samples (the residual's samples, in range order).
    index : ndarray (n,) of int
        Their grid indices (``take[pick]``).
    lengths : tuple of int
        Lengths of the segment ranges making up ``pick``.
    """

    take: np.ndarray
    bounds: tuple[tuple[int, int], ...]
    pick: np.ndarray
    index: np.ndarray
    lengths: tuple[int, ...]

    @classmethod
    def from_runs(cls, runs, ranges: Sequence[tuple[int, int]] | None = None) -> "PackedRuns":
        """Pack ``runs`` (``(i0, i1, ranges)``, as :attr:`Segments.runs`).

        ``ranges`` (default: every run's own) are the residual's samples; a run is kept
        when it holds one of them and is simulated from its start ``i0`` up to the end
        of its last range in ``ranges`` (the models are causal, so the values in the
        ranges are those of the whole run).
        """
        if ranges is None:
            ranges = [r for _, _, rr in runs for r in rr]
        ranges = [(int(a), int(b)) for a, b in ranges]
        takes, bounds, picks, lengths = [], [], [], []
        pos = 0
        for i0, i1, _ in runs:
            mine = [(a, b) for a, b in ranges if i0 <= a < i1]
            if not mine:
                continue
            end = max(b for _, b in mine)
            takes.append(np.arange(i0, end))
            bounds.append((pos, pos + end - i0))
            for a, b in mine:
                picks.append(np.arange(a - i0, b - i0) + pos)
                lengths.append(b - a)
            pos += end - i0
        if not takes:
            raise ValueError("no segment samples in the runs")
        take = np.concatenate(takes)
        pick = np.concatenate(picks)
        return cls(take=take, bounds=tuple(bounds), pick=pick, index=take[pick],
                   lengths=tuple(lengths))

    @property
    def size(self) -> int:
        """Packed samples simulated per evaluation."""
        return int(self.take.size)

    def pack(self, x: np.ndarray) -> np.ndarray:
        """``x`` on the packed samples."""
        return np.asarray(x, dtype=np.float64)[self.take]


def simulate_packed(num: Sequence[float], den: Sequence[float], u_packed: np.ndarray,
                    fs_hz: float, packed: PackedRuns, delay_s: float = 0.0,
                    out: np.ndarray | None = None, shift: bool = False) -> np.ndarray:
    """:func:`simulate_runs` on packed runs: each run from the steady state of its first
    input sample, on ``u_packed = packed.pack(u)``.  ``shift``: the delay's whole samples
    as a shift of a shorter filter (faster; the same values to rounding, not bit for bit).

    Returns
    -------
    ndarray (M,)
        The response on the packed samples (``[packed.pick]`` gives the residual's).
    """
    y = np.empty(u_packed.size) if out is None else out
    _simulate_spans(num, den, fs_hz, delay_s, u_packed, packed.bounds, y, shift)
    return y


#: [s] the longest input delay a :class:`DelayBasis` holds (the fits search up to 0.5 s)
BASIS_MAX_DELAY_S = 0.6
#: largest difference of a :class:`DelayBasis` response from the simulation's, relative to
#: the response's peak, for :func:`packed_residuals` to use the basis (rounding: 1e-8 on
#: the order-7 cascade; the order-9 cascade through a rotor lag: 6e-3)
BASIS_RTOL = 1e-6
#: simulations :func:`packed_residuals` keeps (the most recently used), with their filtered
#: values: an optimiser's finite differences, a rejected step and a covariance's Jacobian come
#: back to a model and delay simulated two to six evaluations before (issue 18)
SIMULATIONS_KEPT = 8


class DelayBasis:
    """The response of one model ``num/den`` on packed runs for any input delay, by sums of
    responses simulated once instead of a simulation per delay.

    With ``T = d h + ε`` the state obeys ``x[k+1] = Φ x[k] + Γ0 u[k-d] + Γ1 u[k-d-1]``
    (module docstring), linear in ``Γ0`` and ``Γ1``.  With ``s_i`` the response of
    ``C (zI - Φ)⁻¹ e_i`` to ``u`` (from the steady state of the run's first sample, which
    the run also holds before its start, as :func:`simulate_packed`)::

        y[k] = Σ_i Γ0_i s_i[k - d] + Γ1_i s_i[k - d - 1]

    so the ``n`` responses ``s_i`` (``n`` the model's order) are simulated once and each
    delay costs two ``n``-row sums: a fit of the delay alone (the model fixed) needs one
    simulation per state instead of one per evaluation.  The same values as
    :func:`simulate_packed` up to rounding (tests/test_ident_units.py).

    Parameters
    ----------
    num, den : sequence of float
        Strictly proper continuous model (descending powers of ``s``).
    u_packed : ndarray (M,)
        ``packed.pack(u)``.
    fs_hz : float [Hz]
    packed : PackedRuns
    max_delay_s : float [s]
        Longest delay held (:meth:`holds`).
    """

    def __init__(self, num: Sequence[float], den: Sequence[float], u_packed: np.ndarray,
                 fs_hz: float, packed: PackedRuns, max_delay_s: float = BASIS_MAX_DELAY_S):
        num, den = _trimmed(num), _trimmed(den)
        if num.size >= den.size:
            raise ValueError("DelayBasis needs a strictly proper transfer function")
        self.h = h = 1.0 / fs_hz
        self._A, self._B, C, Phi, self._G, a, _ = _zoh_parts(tuple(num.tolist()), tuple(den.tolist()), h)
        n = Phi.shape[0]
        # each run preceded by `pad` samples of its steady state: every delay held reads
        # within its own run's span
        self.pad = pad = int(np.ceil(max_delay_s * fs_hz)) + 2
        S = np.empty((n, u_packed.size + pad * len(packed.bounds)))
        starts = [s + pad * (r + 1) for r, (s, _) in enumerate(packed.bounds)]
        for i in range(n):
            e = np.zeros((n, 1))
            e[i, 0] = 1.0
            b = np.real(np.poly(Phi - e @ C)) - a       # as zoh_delay_filter's numerator
            zi = steady_state(b, a)
            for p0, (s, e_) in zip(starts, packed.bounds):
                seg = u_packed[s:e_]
                S[i, p0:p0 + seg.size], _ = _lfilter_iir(b, a, seg, zi * seg[0])
                S[i, p0 - pad:p0] = S[i, p0]            # the steady output before the run
        self._real = np.concatenate([np.arange(p0, p0 + e_ - s)
                                     for p0, (s, e_) in zip(starts, packed.bounds)])
        # [s_i[k]; s_i[k - 1]]: Γ0 and Γ1 in one product
        self._S2 = np.empty((2 * n, S.shape[1]))
        self._S2[:n] = S
        self._S2[n:, 1:] = S[:, :-1]
        self._S2[n:, 0] = S[:, 0]
        # the last positions asked for, in the layout, and those less a delay's samples
        self._at: tuple = (None, None, {})

    def holds(self, delay_s: float) -> bool:
        """Whether ``delay_s`` [s] is within the basis's reach (``0 <= delay <= max_delay_s``)."""
        return bool(delay_s >= 0) and _split_delay(float(delay_s), self.h)[0] + 2 <= self.pad

    def response(self, delay_s: float, at: np.ndarray | None = None) -> np.ndarray:
        """The response with the input delayed by ``delay_s`` [s] (:meth:`holds`) on the
        packed samples, or at the packed positions ``at``."""
        d, eps = _split_delay(float(delay_s), self.h)
        G0, G1 = _delay_gammas(self._A, self._B, self._G, self.h, eps)
        z = np.concatenate([G0[:, 0], G1[:, 0]]) @ self._S2
        if at is None:
            return z[self._real - d]
        if self._at[0] is not at:
            self._at = (at, self._real[at], {})
        # the positions less the delay's whole samples, kept for the last few of them (a fit
        # of the delay steps within a sample or two)
        shifted = self._at[2]
        where = shifted.get(d)
        if where is None:
            if len(shifted) >= 4:
                del shifted[next(iter(shifted))]
            where = shifted[d] = self._at[1] - d
        return z[where]


def packed_residuals(u: np.ndarray, y: np.ndarray, fs_hz: float, runs,
                     ranges: Sequence[tuple[int, int]] | None, model, filt=None,
                     shift: bool = False):
    """The output-error residual of a model simulated on packed runs.

    Parameters
    ----------
    u, y : ndarray (N,)
        Command and measured response on the grid.
    fs_hz : float [Hz]
    runs : list of (int, int, list)
        :attr:`hexaid.ident.segments.Segments.runs`.
    ranges : sequence of (int, int), optional
        The residual's samples (default every run's own; :meth:`PackedRuns.from_runs`).
    model : callable
        ``x -> (num, den, delay_s, gain, offset)``: the prediction is
        ``gain · e^{-s delay} num/den u + offset``.
    filt : callable, optional
        ``(x, lengths) -> filtered x``, a linear filter of a packed residual (each range on
        its own, such as :func:`hexaid.ident.thrust.lowpass_packed`): ``fun`` then returns
        the filtered residual, as ``filt(y) - gain filt(response) - offset filt(1)`` with
        the first and last filtered once, so that a step in gain or offset only costs no
        filtering (the same values as ``filt(y - prediction)`` to rounding).
    shift : bool
        :func:`simulate_packed`'s ``shift``.  Both it and ``filt`` change the residual at
        the rounding level only, but an ill-determined fit (a thrust fit of a few %) can
        stop elsewhere on it: the fits of short logs keep the exact arithmetic they had.

    Returns
    -------
    fun : callable
        ``x -> y - prediction`` (filtered by ``filt``) on the residual's samples.
    measured : ndarray
        ``y`` on those samples.
    lengths : list of int
        Lengths of the ranges making up the residual.
    """
    pk = PackedRuns.from_runs(runs, ranges)
    u_p, yr = pk.pack(u), np.asarray(y, dtype=np.float64)[pk.index]
    work = np.empty(pk.size)
    lengths = list(pk.lengths)
    # the last two responses by (num, den, delay), filtered by filt: a step in gain or
    # offset only (a finite-difference column) reuses a simulation, also after another
    # column's
    recent: dict = {}
    y_f, one_f = (yr, 1.0) if filt is None else (filt(yr, lengths), filt(np.ones(yr.size), lengths))
    # the delays seen with the current (num, den): from the third a DelayBasis answers
    # (a fit of the delay alone, the model fixed)
    same: dict = {"model": None, "delays": set(), "basis": None, "checked": False}
    # the last SIMULATIONS_KEPT simulations by (num, den, delay): [response, filtered or None]
    simulated: dict = {}

    def simulation(num, den, key, delay):
        """simulate_packed's response at the residual's samples, simulated again only when
        not among the kept ones (the same arguments give the same values bit for bit)."""
        entry = simulated.pop(key, None)
        if entry is None:
            entry = [simulate_packed(num, den, u_p, fs_hz, pk, delay, out=work, shift=shift)[pk.pick], None]
        simulated[key] = entry          # the most recent last
        while len(simulated) > SIMULATIONS_KEPT:
            del simulated[next(iter(simulated))]
        return entry[0]

    def filtered(key, pred):
        """``filt`` of ``pred``, kept with its simulation when ``pred`` is one."""
        entry = simulated.get(key)
        if entry is None or entry[0] is not pred:
            return filt(pred, lengths)
        if entry[1] is None:
            entry[1] = filt(pred, lengths)
        return entry[1]

    def response(num, den, model_key, delay):
        if same["model"] != model_key:
            same.update(model=model_key, delays=set(), basis=None, checked=False)
        same["delays"].add(delay)
        if same["basis"] is None and len(same["delays"]) >= 3:
            same["basis"] = DelayBasis(num, den, u_p, fs_hz, pk)
        basis = same["basis"]
        if isinstance(basis, DelayBasis) and basis.holds(delay):
            fast = basis.response(delay, at=pk.pick)
            if same["checked"]:
                return fast
            # the basis's per-state responses lose precision on high-order models (the
            # cascade through a second-order rotor lag, order 9: 0.5 % of the response):
            # its first answer is checked against the simulation, and the model simulated
            # from then on when they differ beyond rounding
            exact = simulation(num, den, (model_key, delay), delay)
            if np.abs(fast - exact).max() <= BASIS_RTOL * max(float(np.abs(exact).max()), 1e-300):
                same["checked"] = True
                return fast
            same["basis"] = False
            return exact
        return simulation(num, den, (model_key, delay), delay)

    def fun(x):
        num, den, delay, gain, offset = model(x)
        model_key = (tuple(np.ravel(num).tolist()), tuple(np.ravel(den).tolist()))
        key = (model_key, float(delay))
        pred = recent.get(key)
        if pred is None:
            pred = response(num, den, model_key, float(delay))
            if filt is not None:
                pred = filtered(key, pred)
            if len(recent) >= 2:
                del recent[next(iter(recent))]
            recent[key] = pred
        if filt is None:
            return yr - (gain * pred + offset)
        return y_f - (gain * pred + offset * one_f)
    return fun, yr, lengths
