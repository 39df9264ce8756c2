"""Delays per channel (section V.B): T_n, T_p, T_d = T_p - T_n (eq. 25) and the direct fit
of Λ_p = e^{-s T_d} Λ_n (eq. 17), each with a 95 % interval.

* ``T_n``: lag of the nominal model's response (simulated on the logged command with a
  zero-order hold) behind the command; ``T_p``: lag of the measured response.  Both are
  the lag of maximum cross-correlation (:mod:`hexaid.ident.lag`) summed over the chosen
  segments with the command window fixed, so that ``T_p - T_n`` is exactly the delay of
  an exact model.
* ``T_d_direct``: output-error fit of the delay (a continuous parameter: exact
  fractional-delay ZOH) and an offset, with Λ_n fixed (with the thrust model or fitted
  gains it comes from that joint fit).

Intervals
---------
* eq. 25: block bootstrap over the segments (blocks of 2-10 s, 400 resamples, percentile
  interval of T_p - T_n, its distances widened for the few blocks a flight has:
  :func:`few_blocks_factor`), plus the nominal model's parameter uncertainty propagated
  onto T_n (thrust: T_th and ζ; fitted attitude gains; the cascade's effectiveness), on
  the blocks eq. 25 uses.
* direct: ``±1.96 σ`` of the Newey-West covariance of the fit.
* both: a **timing term** in quadrature, ``0.95 h / 2`` with ``h`` the slower sample period
  of the command and the response: a log cannot say where within one sample period the
  vehicle took up a new setpoint (or sampled its response), so a delay is known only to
  about ``±h/2`` (±10 ms at 50 Hz) whatever the noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hexaid.ident.fit import (
    COARSE_S,
    Z95,
    FitResult,
    coarse_ranges,
    coarse_starts,
    fit_percent,
    output_error_fit,
)
from hexaid.ident.lag import command_spectra, correlation_blocks, peak_lag_s
from hexaid.ident.lti import packed_residuals, simulate_runs
from hexaid.ident.ranges import padded_ranges, range_indices
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals

__all__ = ["ChannelDelays", "XcorrDelays", "xcorr_delays", "fit_delay", "channel_delays",
           "timing_halfwidth_s", "CI_METHODS", "unavailable", "bootstrap_blocks", "few_blocks_factor",
           "nominal_lag", "statistical_parts"]

CI_METHODS = {
    "T_d": "block bootstrap over segments of T_p - T_n (percentile, widened by "
           "t_{0.975,n-1}/z_{0.975} sqrt(n/(n-1)) for n blocks), nominal-model parameter "
           "uncertainty on T_n, timing term 0.95 h/2, in quadrature",
    "T_d_direct": "Newey-West sandwich covariance of the output-error fit (+-1.96 sigma), "
                  "timing term 0.95 h/2, in quadrature",
}


def timing_halfwidth_s(rate_hz: float) -> float:
    """95 % half-width [s] of a uniform timing uncertainty of ``±h/2``, ``h = 1/rate_hz``."""
    return 0.95 * 0.5 / rate_hz if rate_hz > 0 else float("inf")


@dataclass(frozen=True)
class XcorrDelays:
    """T_n, T_p, T_d by eq. 25 with bootstrap replicates.

    Attributes
    ----------
    T_n_s, T_p_s, T_d_s : float [s]
    boot_T_n, boot_T_p, boot_T_d : ndarray [s]
        Bootstrap replicates (NaN-free).
    n_blocks : int
    block_s : float [s]
    """

    T_n_s: float
    T_p_s: float
    T_d_s: float
    boot_T_n: np.ndarray
    boot_T_p: np.ndarray
    boot_T_d: np.ndarray
    n_blocks: int
    block_s: float


def _blocks(ranges: list[tuple[int, int]], n: int, kmax: int, block: int) -> list[tuple[int, int]]:
    out = []
    for a, b in ranges:
        a, b = max(a, kmax), min(b, n - kmax)
        if b - a < max(block // 4, 8):
            continue
        k = max(1, int(round((b - a) / block)))
        edges = np.linspace(a, b, k + 1).round().astype(int)
        out += [(int(edges[j]), int(edges[j + 1])) for j in range(k)]
    return out


def bootstrap_blocks(ranges: list[tuple[int, int]], n: int, fs_hz: float, kmax: int
                     ) -> tuple[list[tuple[int, int]], int]:
    """The blocks eq. 25's cross-correlations are summed and resampled over: the segments
    (clipped by ``kmax`` samples at the ends of the record) cut into blocks of about a
    tenth of their total length, 2-10 s.  Returns the blocks and the block length [samples]."""
    total = sum(b - a for a, b in ranges)
    block = int(np.clip(total / 10.0, 2.0 * fs_hz, 10.0 * fs_hz))
    return _blocks(ranges, n, kmax, block), block


def xcorr_delays(u: np.ndarray, y: np.ndarray, y_nom: np.ndarray, fs_hz: float,
                 ranges: list[tuple[int, int]], max_lag_s: float = 1.0, n_boot: int = 400,
                 seed: int = 0) -> XcorrDelays:
    """T_n (``y_nom`` behind ``u``), T_p (``y`` behind ``u``) and their difference.

    Parameters
    ----------
    u, y, y_nom : ndarray (N,)
        Command, measured and nominal responses on one grid.
    fs_hz : float [Hz]
    ranges : list of (int, int)
        Segment index ranges.
    max_lag_s : float [s]
    n_boot : int
        Bootstrap resamples of the blocks.
    seed : int
        Seed of the resampling (results are reproducible).
    """
    kmax = int(round(max_lag_s * fs_hz))
    blocks, block = bootstrap_blocks(ranges, u.size, fs_hz, kmax)
    nan = float("nan")
    if not blocks:
        e = np.array([])
        return XcorrDelays(nan, nan, nan, e, e, e, 0, block / fs_hz)
    spectra = command_spectra(u, blocks, kmax)
    Cp = correlation_blocks(u, y, blocks, kmax, spectra)
    Cn = correlation_blocks(u, y_nom, blocks, kmax, spectra)
    T_p = float(peak_lag_s(Cp.sum(axis=0), kmax, fs_hz)[0])
    T_n = float(peak_lag_s(Cn.sum(axis=0), kmax, fs_hz)[0])
    nb = len(blocks)
    if nb >= 2:
        rng = np.random.default_rng(seed)
        W = rng.multinomial(nb, np.full(nb, 1.0 / nb), size=n_boot).astype(np.float64)
        bp = peak_lag_s(W @ Cp, kmax, fs_hz)
        bn = peak_lag_s(W @ Cn, kmax, fs_hz)
        ok = np.isfinite(bp) & np.isfinite(bn)
        bp, bn = bp[ok], bn[ok]
    else:
        bp = bn = np.array([])
    return XcorrDelays(T_n, T_p, T_p - T_n, bn, bp, bp - bn, nb, block / fs_hz)


def fit_delay(sig: IdentSignals, segs: Segments, u: np.ndarray, y: np.ndarray,
              num: np.ndarray, den: np.ndarray, delay0_s: float, offset_scale: float,
              only_start: bool = False) -> tuple[float, float, float, FitResult]:
    """Output-error fit of ``y = e^{-s T_d} num/den u + c`` over the segments, started at
    ``delay0_s`` (and at 50 ms too, unless ``only_start``).

    Returns
    -------
    T_d : float [s]
    offset : float [units of y]
    fit_percent : float [%]
    fit : FitResult
        Parameters ``[T_d, c]``.
    """
    fs = sig.fs_hz

    def model(x):
        return num, den, x[0], 1.0, x[1]

    # a long log: the delay's whole samples as a shift (lti.simulate_packed; the same values
    # to rounding); a short log keeps its exact arithmetic
    long_log = coarse_ranges(segs.ranges, int(COARSE_S * fs)) is not None

    def make_fun(ranges=None):
        fun, _, lengths = packed_residuals(u, y, fs, segs.runs, ranges, model, shift=long_log)
        return fun, lengths

    d0 = float(np.clip(delay0_s if np.isfinite(delay0_s) else 0.05, 0.0, 0.45))
    starts = [[d0, 0.0]] + ([[0.05, 0.0]] if abs(d0 - 0.05) > 0.02 and not only_start else [])
    bounds = ([0.0, -np.inf], [0.5, np.inf], [0.02, offset_scale])
    if len(starts) > 1:         # a long log: the starts on a spread subset, then polish
        starts = coarse_starts(make_fun, starts, *bounds, segs.ranges, int(COARSE_S * fs))
    fun, yr, lengths = packed_residuals(u, y, fs, segs.runs, None, model, shift=long_log)
    fr = output_error_fit(fun, starts, *bounds, lengths)
    return float(fr.x[0]), float(fr.x[1]), fit_percent(yr, yr - fr.residuals), fr


@dataclass(frozen=True)
class ChannelDelays:
    """Delays of one channel of Λ_p (roll, pitch or thrust).

    Attributes
    ----------
    channel : str
    T_n_s : float [s]
        Lag of the nominal model's response behind the command.
    T_p_s : float [s]
        Lag of the measured response behind the command.
    T_d_s : float [s]
        ``T_p - T_n`` (eq. 25).
    T_d_direct_s : float [s]
        Delay of the direct fit of ``Λ_p = e^{-s T_d} Λ_n`` (eq. 17).
    T_n, T_p, T_d, T_d_direct : float [s]
        The same, by their earlier names (read-only aliases, kept for existing code; the
        JSON keys keep these names, as DESIGN.md fixes them).
    ci95 : dict[str, tuple[float, float]]
        95 % intervals [s] of ``T_d``, ``T_d_direct``, ``T_n``, ``T_p``.
    fit_percent : float [%]
        Fit of ``e^{-s T_d_direct} Λ_n`` to the measured response.
    offset : float [offset_unit]
        Offset of the direct fit, in the unit of the channel's response (so its name
        cannot carry one; :attr:`offset_unit` says which).
    rate_hz : float [Hz]
        Slower of the command's and the response's log rates.
    timing_s : float [s]
        Timing term of the intervals (see the module docstring).
    excitation : float
        Command standard deviation over the segments [rad, or fraction of hover thrust].
    n_blocks : int
        Blocks of the bootstrap.
    ci_method : dict[str, str]
    loop : str
        ``"attitude"`` (angle setpoint -> angle) or ``"rate"`` (rate setpoint -> rate).
    reliable : bool
        Whether the delays can be trusted (:mod:`hexaid.ident.reliability`).
    why : str
        The evidence, one line.
    offset_unit : str
        Unit of :attr:`offset`: ``"rad"`` (attitude loop), ``"rad/s"`` (rate loop), ``"N"``
        (thrust, mass known) or ``"m/s^2"`` (thrust per unit mass).
    T_n_sigma_s : float [s]
        Standard deviation of T_n from the nominal model's parameter uncertainty (0 when
        the model has none: a vehicle file's PIDs), in the T_n and T_d intervals.
    components : dict
        What the intervals are made of, and corrections made to the delays (JSON
        ``ci95_components``; empty when none): ``"T_d"`` -> ``{"parts": {...}, "statistical":
        [lo, hi], ...}``, ``parts`` the statistical interval's terms
        (:func:`statistical_parts`), the rest beyond it (:mod:`hexaid.ident.model_error`,
        :mod:`hexaid.ident.estimator_lag`).
    """

    channel: str
    T_n_s: float
    T_p_s: float
    T_d_s: float
    T_d_direct_s: float
    ci95: dict[str, tuple[float, float]]
    fit_percent: float
    offset: float
    rate_hz: float
    timing_s: float
    excitation: float
    n_blocks: int
    ci_method: dict[str, str] = field(default_factory=lambda: dict(CI_METHODS))
    loop: str = "attitude"
    reliable: bool = False
    why: str = ""
    offset_unit: str = ""
    T_n_sigma_s: float = 0.0
    components: dict = field(default_factory=dict)

    @property
    def T_n(self) -> float:
        """:attr:`T_n_s` [s] (earlier name)."""
        return self.T_n_s

    @property
    def T_p(self) -> float:
        """:attr:`T_p_s` [s] (earlier name)."""
        return self.T_p_s

    @property
    def T_d(self) -> float:
        """:attr:`T_d_s` [s] (earlier name)."""
        return self.T_d_s

    @property
    def T_d_direct(self) -> float:
        """:attr:`T_d_direct_s` [s] (earlier name)."""
        return self.T_d_direct_s

    @property
    def available(self) -> bool:
        return bool(np.isfinite(self.T_d_s) or np.isfinite(self.T_d_direct_s))

    def to_dict(self) -> dict:
        return {"T_n": self.T_n_s, "T_p": self.T_p_s, "T_d": self.T_d_s,
                "T_d_direct": self.T_d_direct_s,
                "ci95": {k: list(v) for k, v in self.ci95.items()},
                "fit_percent": self.fit_percent, "offset": self.offset, "offset_unit": self.offset_unit,
                "rate_hz": self.rate_hz, "timing_s": self.timing_s,
                "excitation": self.excitation, "n_blocks": self.n_blocks,
                "ci_method": dict(self.ci_method), "loop": self.loop,
                "reliable": bool(self.reliable), "why": self.why, "T_n_sigma": self.T_n_sigma_s,
                **({"ci95_components": self.components} if self.components else {})}


def unavailable(channel: str) -> ChannelDelays:
    """A channel the log cannot identify (all NaN)."""
    nan = float("nan")
    return ChannelDelays(channel, nan, nan, nan, nan,
                         {k: (nan, nan) for k in ("T_d", "T_d_direct", "T_n", "T_p")},
                         nan, nan, nan, nan, nan, 0)


def few_blocks_factor(n_blocks: int) -> float:
    """Widening of a block bootstrap's percentile distances for ``n_blocks`` blocks.

    The bootstrap's spread of a statistic that sums ``n`` independent blocks is the
    plug-in one, ``(n - 1) / n`` of the variance, and a 95 % interval from ``n`` blocks
    should use Student's t with ``n - 1`` degrees of freedom, not the normal quantile:
    ``t_{0.975, n-1} / z_{0.975} · sqrt(n / (n - 1))`` (1.25 for 9 blocks, 1.02 for 400).
    """
    from scipy.stats import t as student_t  # loaded with scipy.signal already

    n = int(n_blocks)
    if n < 2:
        return float("inf")
    df = n - 1
    return float(student_t.ppf(0.975, df) / Z95 * np.sqrt(n / df))


def _bootstrap_distances(est: float, boot: np.ndarray, n_blocks: int = 0) -> tuple[float, float]:
    """[s] Percentile distances of ``boot`` below and above ``est`` (times
    :func:`few_blocks_factor` of ``n_blocks`` when given); infinite with under 10 replicates,
    NaN without an estimate."""
    if boot.size >= 10:
        f = few_blocks_factor(n_blocks) if n_blocks else 1.0
        return (f * max(est - float(np.percentile(boot, 2.5)), 0.0),
                f * max(float(np.percentile(boot, 97.5)) - est, 0.0))
    if np.isfinite(est):
        return (float("inf"), float("inf"))
    return (float("nan"), float("nan"))


def _interval(est: float, boot: np.ndarray, extra: list[float], n_blocks: int = 0
              ) -> tuple[float, float]:
    """Percentile distances of ``boot`` around ``est`` (:func:`_bootstrap_distances`),
    widened in quadrature by ``extra``."""
    lo_d, hi_d = _bootstrap_distances(est, boot, n_blocks)
    if not np.isfinite(est):
        return (float("nan"), float("nan"))
    ex2 = sum(e * e for e in extra if np.isfinite(e))
    return (float(est - np.sqrt(lo_d ** 2 + ex2)), float(est + np.sqrt(hi_d ** 2 + ex2)))


def statistical_parts(xd: XcorrDelays, T_n_sigma_s: float, timing_s: float,
                      direct_sigma_s: float) -> dict:
    """What the statistical T_d and T_d_direct intervals are made of, each a 95 % distance [s]
    combined in quadrature (JSON ``ci95_components.<T_d|T_d_direct>.parts``): eq. 25's block
    bootstrap below / above the estimate (with the few-blocks factor, stated), the nominal
    model's parameter uncertainty on T_n (``1.96 σ``), the direct fit's ``1.96 σ``, and the
    timing term."""
    boot = [float(v) for v in _bootstrap_distances(xd.T_d_s, xd.boot_T_d, xd.n_blocks)]
    return {"T_d": {"bootstrap_s": boot,
                    "few_blocks_factor": few_blocks_factor(xd.n_blocks) if xd.n_blocks else float("nan"),
                    "T_n_s": float(Z95 * T_n_sigma_s), "timing_s": float(timing_s),
                    "combined": "in quadrature"},
            "T_d_direct": {"fit_s": float(Z95 * direct_sigma_s), "timing_s": float(timing_s),
                           "combined": "in quadrature"}}


def channel_delays(channel: str, sig: IdentSignals, segs: Segments, num: np.ndarray,
                   den: np.ndarray, K: float = 1.0, direct: tuple[float, float, float, float] | None = None,
                   T_n_sigma: Callable[[Callable[[np.ndarray, np.ndarray], float]], float] | None = None,
                   rate_hz: float | None = None, max_lag_s: float = 1.0,
                   delay0_s: float | None = None, band_hz: tuple[float, float] | None = None
                   ) -> ChannelDelays:
    """Delays of one channel.

    Parameters
    ----------
    channel : {"roll", "pitch", "thrust"}
    sig : IdentSignals
    segs : Segments
    num, den : ndarray
        Nominal model Λ_n of the channel (continuous, without delay).
    K : float
        Command gain (thrust: N per unit setpoint).
    direct : (T_d, sigma, fit_percent, offset), optional
        A direct delay already fitted jointly with the model; default: fitted here with
        Λ_n fixed.
    T_n_sigma : callable, optional
        Given ``tn(num, den) -> T_n``, returns the standard deviation [s] of T_n due to the
        nominal model's parameter uncertainty.
    rate_hz : float, optional [Hz]
        Slower log rate of command and response (default the grid rate).
    max_lag_s : float [s]
    delay0_s : float, optional [s]
        Starting value of the direct delay fit (default eq. 25's cross-correlation delay).
    band_hz : (float, float), optional [Hz]
        The band the model was fitted in (the thrust model's ``band_hz``): the command,
        the response and the nominal response are band-passed alike (zero phase) before
        the cross-correlations, so T_p and T_n weigh the same frequencies and
        ``T_p - T_n`` stays the delay of an exact model.
    """
    fs = sig.fs_hz
    u = sig.command(channel, K)
    y = sig.response(channel)
    ranges = segs.ranges
    # the signals only where eq. 25's correlations read them (_read_spans)
    kmax = int(round(max_lag_s * fs))
    blocks, _ = bootstrap_blocks(ranges, u.size, fs, kmax)
    read = _read_spans(blocks, kmax, u.size, fs, band_hz, None)
    xd = xcorr_delays(_banded(u, fs, band_hz, read), _banded(y, fs, band_hz, read),
                      _nominal(num, den, u, fs, band_hz, blocks, kmax), fs, ranges, max_lag_s)
    rate = float(rate_hz or fs)
    timing = timing_halfwidth_s(rate)

    sig_tn = 0.0
    if T_n_sigma is not None:
        sig_tn = float(T_n_sigma(nominal_lag(sig, segs, channel, K, max_lag_s, band_hz)))
    if direct is None:
        scale = float(np.std(y[range_indices(ranges)])) or 1.0
        d0 = xd.T_d_s if delay0_s is None else delay0_s
        Td_dir, off, fpct, fr = fit_delay(sig, segs, u, y, num, den, d0, 0.1 * scale,
                                          only_start=delay0_s is not None)
        sd_dir = float(fr.std[0])
    else:
        Td_dir, sd_dir, fpct, off = direct
    ci = {
        "T_d": _interval(xd.T_d_s, xd.boot_T_d, [timing, Z95 * sig_tn], xd.n_blocks),
        "T_n": _interval(xd.T_n_s, xd.boot_T_n, [Z95 * sig_tn], xd.n_blocks),
        "T_p": _interval(xd.T_p_s, xd.boot_T_p, [timing], xd.n_blocks),
        "T_d_direct": (float(Td_dir - np.hypot(Z95 * sd_dir, timing)),
                       float(Td_dir + np.hypot(Z95 * sd_dir, timing))),
    }
    return ChannelDelays(
        channel=channel, T_n_s=xd.T_n_s, T_p_s=xd.T_p_s, T_d_s=xd.T_d_s, T_d_direct_s=float(Td_dir),
        ci95=ci,
        fit_percent=float(fpct), offset=float(off), rate_hz=rate, timing_s=timing,
        excitation=float(segs.excitation.get(channel, float("nan"))), n_blocks=xd.n_blocks,
        offset_unit=response_unit(sig, channel), T_n_sigma_s=sig_tn,
        components=({k: {"parts": v} for k, v in statistical_parts(xd, sig_tn, timing, sd_dir).items()}
                    if np.isfinite(xd.T_d_s) or np.isfinite(Td_dir) else {}),
    )


def _banded(x: np.ndarray, fs: float, band_hz: tuple[float, float] | None,
            where: list[tuple[int, int]] | None = None) -> np.ndarray:
    """``x`` band-passed (zero phase) in ``band_hz``, or as it is when there is no band;
    with ``where`` (spans ``[s, e)``, :func:`_read_spans`) each span on its own and NaN
    elsewhere."""
    if band_hz is None or not band_hz[0] > 0:
        return x
    from hexaid.ident.thrust import lowpass_packed

    if where is None or where == [(0, x.size)]:
        return lowpass_packed(x, [x.size], fs, band_hz[1], band_hz[0], batched=False)
    # spans filtered once or twice: a range at a time (lowpass_packed's batched plan would
    # cost more than it saves)
    part = lowpass_packed(np.concatenate([x[a:b] for a, b in where]), [b - a for a, b in where],
                          fs, band_hz[1], band_hz[0], batched=False)
    out = np.full(x.size, np.nan)
    pos = 0
    for a, b in where:
        out[a:b] = part[pos:pos + b - a]
        pos += b - a
    return out


def _nominal(num, den, u: np.ndarray, fs: float, band_hz, blocks, kmax: int) -> np.ndarray:
    """The nominal response ``num/den`` to ``u``, band-passed like the measured one, where
    the correlations over ``blocks`` read it (:func:`_read_spans`; NaN elsewhere)."""
    where = _read_spans(blocks, kmax, u.size, fs, band_hz, den)
    return _banded(simulate_runs(num, den, u, fs, [(a, b, []) for a, b in where]), fs, band_hz, where)


def _memory_s(den) -> float | None:
    """[s] How long a model with denominator ``den`` takes to forget its starting state,
    e^-40 of its slowest pole; None when a pole is not stable."""
    poles = np.roots(np.trim_zeros(np.asarray(den, dtype=np.float64), "f"))
    if poles.size == 0:
        return 0.0
    rate = -poles.real
    if not np.all(rate > 0):
        return None
    return float(40.0 / rate.min())


def _read_spans(blocks, kmax: int, n: int, fs: float, band_hz, den) -> list[tuple[int, int]]:
    """The spans ``[s, e)`` of the record that eq. 25's correlations over ``blocks`` need
    (the response ``kmax`` samples around each block: :func:`correlation_blocks`),
    widened on both sides by the time the band filter takes to forget a span's ends (its
    high-pass's slowest mode to e^-40: 9 s at 1 Hz), and before by the time a model
    ``den`` takes to forget its start (:func:`_memory_s`; None: measured signals), merged.
    A simulation and filter on them give the values of those over the whole record to
    about e^-40 (1e-13 s in the delays, checked on the 60-minute benchmark flight) at a
    fraction of the cost on a long log.  The whole record when a pole is not stable or the
    spans would cover most of it (the values then are those of before, bit for bit)."""
    band = 0.0 if band_hz is None or not band_hz[0] > 0 else 40.0 / (2 * np.pi * band_hz[0] / np.sqrt(2))
    memory = 0.0 if den is None else _memory_s(den)
    if memory is None or not blocks:
        return [(0, n)]
    before = int(np.ceil((band + memory) * fs)) + kmax
    after = int(np.ceil(band * fs)) + kmax
    out = padded_ranges(blocks, n, before, after)
    if sum(hi - lo for lo, hi in out) > 0.8 * n:
        return [(0, n)]
    return out


def nominal_lag(sig: IdentSignals, segs: Segments, channel: str, K: float = 1.0,
                max_lag_s: float = 1.0, band_hz: tuple[float, float] | None = None
                ) -> Callable[[np.ndarray, np.ndarray], float]:
    """``tn(num, den) -> T_n`` [s]: eq. 25's T_n of a nominal model ``num/den`` of ``channel``,
    on the blocks (and in the band) :func:`channel_delays` finds T_n on, for the effect of a
    change of the model on T_n (and so on ``T_d = T_p - T_n``)."""
    fs = sig.fs_hz
    u = sig.command(channel, K)
    kmax = int(round(max_lag_s * fs))
    blocks_all, _ = bootstrap_blocks(segs.ranges, u.size, fs, kmax)
    u_b = _banded(u, fs, band_hz, _read_spans(blocks_all, kmax, u.size, fs, band_hz, None))
    spectra = command_spectra(u_b, blocks_all, kmax)     # the command's, for every variant

    def tn(n_, d_):
        yn = _nominal(n_, d_, u, fs, band_hz, blocks_all, kmax)
        c = correlation_blocks(u_b, yn, blocks_all, kmax, spectra).sum(axis=0)
        return float(peak_lag_s(c, kmax, fs)[0])
    return tn


def response_unit(sig: IdentSignals, channel: str) -> str:
    """Unit of ``sig.response(channel)``: rad (angles), rad/s (rates), N or m/s² (thrust)."""
    if channel == "thrust":
        return "N" if sig.mass_known else "m/s^2"
    return "rad" if channel in ("roll", "pitch") else "rad/s"
