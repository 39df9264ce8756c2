"""The attitude estimate's lag behind the gyro, measured from the log (issue 16).

The logged attitude is an estimate (PX4's EKF2 output, ArduPilot's EKF3). An estimator
that lags the vehicle puts its lag into every delay measured against the logged attitude:
``T_p``, and so ``T_d = T_p - T_n`` and the direct fit. The gyro is not lagged by the
estimator, so the log itself shows the lag. The body rate that the logged attitude implies,
``ω_q = 2 vec(q_k* ⊗ q_{k+1}) / Δt`` at mid-interval (exact kinematics, no small-angle
step), is the gyro's rate delayed by the estimator's lag:

    ``ω_q(t) = c · ω_gyro(t - τ)``,  ``τ = L_est - L_gyro``,

with ``c`` near 1 and ``L_gyro`` the logged gyro's own lag behind the vehicle's rate. PX4's
``sensor_combined.gyro_rad`` is the IMU integrator's mean over each interval of
``gyro_integral_dt`` (logged beside it; ``Flight.info["gyro_integral_dt_s"]``), stamped at its
end, so ``L_gyro = gyro_integral_dt / 2`` (0 for a point sample, ``gyro_integral_dt`` 0); other
gyro records (a filtered ``vehicle_angular_velocity``, an ArduPilot IMU after
``INS_GYRO_FILTER``) have a lag the log does not state, and no estimator lag is measured from
them.

``τ`` is fitted by least squares on ``ω_q ≈ c ω_gyro - (c τ) ω̇_gyro`` (iterated with the gyro
shifted by the running ``τ``, an exact fractional shift) over the identification's segments,
both records band-passed alike (zero phase) in 0.5 Hz to ``min(10 Hz, f_att / 5)``; roll and
pitch are pooled (one quaternion, one estimator).  The interval is a block bootstrap over the
segments (the blocks of eq. 25's, :func:`hexaid.ident.delays.bootstrap_blocks`), widened for
few blocks (:func:`hexaid.ident.delays.few_blocks_factor`).  The lag is *measured* (used) when
the fit explains at least :data:`MIN_R2` of ``ω_q``, the gyro is logged at least
:data:`MIN_GYRO_HZ`, its interval's half-width is at most :data:`MAX_HALFWIDTH_S` and the
interval lies above 0: an estimate cannot lead the vehicle, so a lag consistent with 0 (or
below it: the gyro lagging more than the log states, e.g. a point-sampled rate that jumps
between samples) is not one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexaid.core.rotations import quat_conjugate, quat_multiply
from hexaid.ident.delays import bootstrap_blocks, few_blocks_factor
from hexaid.ident.ranges import padded_ranges
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals
from hexaid.io.flight import Flight

__all__ = ["EstimatorLag", "estimator_lag", "less_estimator_lag", "body_rate_of_quat", "MIN_R2",
           "MIN_GYRO_HZ", "MAX_HALFWIDTH_S", "INTEGRATED_GYRO", "RULE"]

#: the pooled fit must explain this share of the attitude-implied body rate
MIN_R2 = 0.8
#: [Hz] slowest gyro log that resolves a lag of a few ms
MIN_GYRO_HZ = 50.0
#: [s] widest 95 % half-width of a lag that is used
MAX_HALFWIDTH_S = 0.002
#: the longest integration interval taken as stated, in the logged gyro's sample intervals
#: (the logger may keep every n-th of the integrator's outputs: n <= this)
MAX_INTERVALS = 4.0
#: the gyro records whose own lag the log states: the IMU integrator's mean of each interval
INTEGRATED_GYRO = ("sensor_combined.gyro_rad",)
RULE = ("the attitude estimate's lag behind the gyro: the body rate the logged quaternion "
        "implies against the logged gyro (lag fitted by least squares in 0.5 Hz .. min(10 Hz, "
        "f_att/5), roll and pitch pooled, block bootstrap over the segments) plus the integrated "
        "gyro's own lag gyro_integral_dt/2; subtracted from T_p, T_d and T_d_direct of the attitude "
        "loop, its interval in quadrature, when measured (fit explains >= 80 %, gyro >= 50 Hz from "
        "sensor_combined with its integral dt, 95 % half-width <= 2 ms, interval above 0)")
_N_BOOT = 400
_ITER = 4
#: [s] each window's margin around its blocks on a long log (the band-pass's settling)
_PAD_S = 4.0


@dataclass(frozen=True)
class EstimatorLag:
    """The attitude estimate's lag behind the vehicle.

    Attributes
    ----------
    lag_s : float [s]
        ``τ + L_gyro``: the lag of the logged attitude behind the vehicle's.
    ci95 : (float, float) [s]
    tau_s : float [s]
        Lag of the attitude-implied rate behind the logged gyro.
    gyro_lag_s : float [s]
        The logged gyro's own lag (``h / 2``), or NaN when the log does not state it.
    gain : float
        ``c``: the attitude-implied rate per unit gyro rate.
    r2 : float
        Share of the attitude-implied rate's variance the fit explains.
    n_blocks : int
    measured : bool
        The lag is used (see the module docstring); ``why`` says why not otherwise.
    why : str
    """

    lag_s: float
    ci95: tuple[float, float]
    tau_s: float
    gyro_lag_s: float
    gain: float
    r2: float
    n_blocks: int
    measured: bool
    why: str

    @property
    def sigma_halfwidths(self) -> tuple[float, float]:
        """Distances [s] of the interval's ends below and above :attr:`lag_s`."""
        return (float(self.lag_s - self.ci95[0]), float(self.ci95[1] - self.lag_s))

    def to_dict(self) -> dict:
        return {"lag_s": float(self.lag_s), "ci95": [float(v) for v in self.ci95],
                "tau_s": float(self.tau_s), "gyro_lag_s": float(self.gyro_lag_s),
                "gain": float(self.gain), "r2": float(self.r2), "n_blocks": int(self.n_blocks),
                "measured": bool(self.measured), "why": self.why, "rule": RULE}


def body_rate_of_quat(t_s: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body rate [rad/s, body FRD] implied by consecutive attitudes ``q`` (N, 4) [w, x, y, z,
    body to earth] at the mid-times of their intervals [s]: ``2 vec(q_k* ⊗ q_{k+1}) / Δt``
    through the rotation angle (exact for a constant rate over the interval)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    d = quat_multiply(quat_conjugate(q[:-1]), q[1:])
    d = d * np.where(d[:, :1] < 0, -1.0, 1.0)
    s = np.linalg.norm(d[:, 1:], axis=1)
    ang = 2.0 * np.arctan2(s, d[:, 0])
    dt = np.diff(np.asarray(t_s, dtype=np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        w = d[:, 1:] * np.where(s > 0, ang / s, 2.0)[:, None] / dt[:, None]
    return 0.5 * (t_s[1:] + t_s[:-1]), w


def _windows(blocks, n: int, pad: int) -> list[tuple[int, int]]:
    """``[(0, n)]``, or on a long record (the blocks, each padded by ``pad`` samples, cover
    less than half of it) the merged padded blocks, each lengthened to the next 5-smooth
    number of samples (``2^a 3^b 5^c``: :func:`scipy.fft.next_fast_len`) into the record
    beside it where that has room (its end first, then its start; never into the next
    window, so that no block is in two): the windows' transforms at a length with a large
    prime factor took 15-20 times as long (8042 = 2 x 4021 samples: about 1 ms against
    0.06 for 8100; 9 of the 16 windows of the 60-minute benchmark flight, issue 18)."""
    from scipy.fft import next_fast_len

    out = padded_ranges(blocks, n, pad, pad)
    if sum(w1 - w0 for w0, w1 in out) >= 0.5 * n:
        return [(0, n)]
    grown: list[tuple[int, int]] = []
    for j, (w0, w1) in enumerate(out):
        m = next_fast_len(w1 - w0, real=True)
        end = min(w0 + m, out[j + 1][0] if j + 1 < len(out) else n)
        start = max(end - m, grown[-1][1] if grown else 0)
        grown.append((start, end) if end - start == m else (w0, w1))
    return grown


def _none(why: str, gyro_lag: float = float("nan")) -> EstimatorLag:
    nan = float("nan")
    return EstimatorLag(nan, (nan, nan), nan, gyro_lag, nan, nan, 0, False, why)


def _block_sums(a: np.ndarray, g: np.ndarray, gd: np.ndarray, blocks) -> np.ndarray:
    """Per block the sums ``[Σgg, Σg·ġ, Σġġ, Σg·a, Σġ·a, Σaa]`` (one row per block)."""
    out = np.empty((len(blocks), 6))
    for j, (i0, i1) in enumerate(blocks):
        aa, gg, dd = a[i0:i1], g[i0:i1], gd[i0:i1]
        out[j] = (gg @ gg, gg @ dd, dd @ dd, gg @ aa, dd @ aa, aa @ aa)
    return out


def _solve(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(c, c τ)`` of the normal equations of the summed rows ``S`` (..., 6), and the
    explained share."""
    det = S[..., 0] * S[..., 2] - S[..., 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (S[..., 2] * S[..., 3] - S[..., 1] * S[..., 4]) / det
        m = (S[..., 0] * S[..., 4] - S[..., 1] * S[..., 3]) / det      # coefficient of ω̇: -c τ
        r2 = (c * S[..., 3] + m * S[..., 4]) / S[..., 5]
    return c, -m, r2


def estimator_lag(flight: Flight, sig: IdentSignals, segs: Segments, seed: int = 0) -> EstimatorLag:
    """The logged attitude estimate's lag behind the vehicle (module docstring).

    Parameters
    ----------
    flight : Flight
        Its ``attitude`` (quaternion) and ``gyro`` channels.
    sig : IdentSignals
        The identification's grid.
    segs : Segments
        The identification's segments.
    seed : int
        Seed of the bootstrap (results are reproducible).
    """
    if not (flight.has("attitude") and flight.has("gyro")):
        return _none("the log has no attitude or no gyro")
    att, gy = flight.channel("attitude"), flight.channel("gyro")
    src = str(gy.source).split("[")[0]
    dt_int = flight.info.get("gyro_integral_dt_s")
    if src not in INTEGRATED_GYRO or dt_int is None or not np.isfinite(dt_int):
        return _none(f"the gyro record ({gy.source}) does not state its own lag")
    if not gy.rate_hz >= MIN_GYRO_HZ or len(att) < 20 or len(gy) < 20:
        return _none(f"the gyro is logged at {gy.rate_hz:.3g} Hz (want >= {MIN_GYRO_HZ:g})")
    if not 0.0 <= dt_int <= MAX_INTERVALS / gy.rate_hz:
        # an interval the record cannot have (negative, or longer than the samples are
        # apart, once the logger's own subsampling is allowed for): a damaged or misread
        # field, not a lag to subtract
        return _none(f"the gyro's stated integration interval ({1e3 * dt_int:.4g} ms) does not "
                     f"fit its {gy.rate_hz:.3g} Hz record")
    gyro_lag = 0.5 * float(dt_int)
    fs = sig.fs_hz
    hi = min(10.0, 0.2 * float(att.rate_hz), 0.3 * fs)
    lo = 0.5
    if not hi > 2 * lo:
        return _none(f"the attitude is logged at {att.rate_hz:.3g} Hz: too slow", gyro_lag)
    from hexaid.ident.thrust import lowpass_packed

    t = sig.t_s
    n = t.size
    margin = int(round(0.5 * fs))
    blocks, _ = bootstrap_blocks(segs.ranges, n, fs, margin)
    if len(blocks) < 2:
        return _none("too few segment blocks", gyro_lag)
    # the records on windows around the blocks (the whole record unless the blocks cover
    # less than half of it: a long log), each band-passed and shifted on its own
    wins = _windows(blocks, n, int(round(_PAD_S * fs)))
    parts = []
    for w0, w1 in wins:
        tw = t[w0:w1]
        k0 = max(int(np.searchsorted(att.t_s, tw[0])) - 2, 0)
        k1 = min(int(np.searchsorted(att.t_s, tw[-1])) + 2, len(att))
        tm, wq = body_rate_of_quat(att.t_s[k0:k1], att.values[k0:k1])
        f = np.fft.rfftfreq(tw.size, 1.0 / fs)
        A = [lowpass_packed(np.interp(tw, tm, wq[:, i]), [tw.size], fs, hi, lo, batched=False)
             for i in range(2)]
        # the gyro around the window only (np.interp reads the two samples around each
        # point: the same values as on the whole record, without copying its columns)
        g0 = max(int(np.searchsorted(gy.t_s, tw[0])) - 2, 0)
        g1 = min(int(np.searchsorted(gy.t_s, tw[-1])) + 2, len(gy))
        G = [np.fft.rfft(lowpass_packed(np.interp(tw, gy.t_s[g0:g1], gy.values[g0:g1, i]), [tw.size],
                                        fs, hi, lo, batched=False)) for i in range(2)]
        parts.append((f, A, G, [(a - w0, b - w0) for a, b in blocks if w0 <= a and b <= w1]))
    tau = 0.0
    for _ in range(_ITER):
        rows = []
        for f, A, G, bw in parts:
            Sw = 0.0
            for a, Gf in zip(A, G):
                sh = Gf * np.exp(-2j * np.pi * f * tau)
                g = np.fft.irfft(sh, a.size)
                gd = np.fft.irfft(sh * (2j * np.pi * f), a.size)
                Sw = Sw + _block_sums(a, g, gd, bw)
            rows.append(Sw)
        S = np.concatenate(rows, axis=0)
        c, ct, r2 = _solve(S.sum(axis=0))
        step = float(ct / c) if c else float("nan")
        if not np.isfinite(step):
            return _none("the attitude-implied rate does not follow the gyro", gyro_lag)
        tau += step
        if abs(step) < 1e-6:
            break
    nb = len(blocks)
    rng = np.random.default_rng(seed)
    W = rng.multinomial(nb, np.full(nb, 1.0 / nb), size=_N_BOOT).astype(np.float64)
    cb, ctb, _ = _solve(W @ S)
    with np.errstate(divide="ignore", invalid="ignore"):
        boot = tau - step + ctb / cb          # the last iteration's linearisation
    boot = boot[np.isfinite(boot)]
    est = tau
    if boot.size < 10:
        return _none("the bootstrap of the lag failed", gyro_lag)
    fac = few_blocks_factor(nb)
    lo_d = fac * max(est - float(np.percentile(boot, 2.5)), 0.0)
    hi_d = fac * max(float(np.percentile(boot, 97.5)) - est, 0.0)
    lag = est + gyro_lag
    ci = (lag - lo_d, lag + hi_d)
    r2 = float(r2)
    if not r2 >= MIN_R2:
        why = f"the fit explains {100 * r2:.0f} % of the attitude-implied rate (want >= {100 * MIN_R2:.0f} %)"
        ok = False
    elif 0.5 * (lo_d + hi_d) > MAX_HALFWIDTH_S:
        why = (f"the lag's 95 % interval is +-{0.5e3 * (lo_d + hi_d):.1f} ms "
               f"(want <= {1e3 * MAX_HALFWIDTH_S:g})")
        ok = False
    elif not ci[0] > 0:
        why = (f"no lag: {1e3 * lag:+.2f} ms, its 95 % interval {1e3 * ci[0]:+.2f} .. {1e3 * ci[1]:+.2f} ms "
               "does not lie above 0 (an estimate cannot lead the vehicle: a negative value is the "
               "gyro's own lag, longer than the log states)")
        ok = False
    else:
        why = (f"the attitude-implied rate lags the gyro by {1e3 * est:+.2f} ms (fit {100 * r2:.0f} %, "
               f"{nb} blocks) and the gyro, the mean over the IMU integrator's {1e3 * dt_int:.1f} ms, "
               f"lags the vehicle by {1e3 * gyro_lag:.2f} ms")
        ok = True
    return EstimatorLag(float(lag), (float(ci[0]), float(ci[1])), float(est), gyro_lag, float(c),
                        r2, nb, ok, why)


def _less_lag(est: float, ci: tuple[float, float], lag: EstimatorLag) -> tuple[float, tuple[float, float]]:
    """``est - L`` and its interval: each distance of ``ci`` from ``est`` widened in quadrature
    by the lag's opposite distance (a longer lag, a shorter delay)."""
    lo_l, hi_l = lag.sigma_halfwidths
    lo, hi = ci
    new = float(est - lag.lag_s)
    return new, (float(new - np.hypot(est - lo, hi_l)), float(new + np.hypot(hi - est, lo_l)))


def less_estimator_lag(cd, lag: EstimatorLag):
    """The attitude-loop delays ``cd`` (:class:`hexaid.ident.delays.ChannelDelays`) measured
    against the vehicle's attitude instead of the logged estimate: ``T_p``, ``T_d`` and
    ``T_d_direct`` less the estimator's lag, their intervals widened by its interval; ``T_n``
    is the model's and stays.  What was subtracted, and the delays to the logged attitude, go
    into ``components["estimator_lag"]``.  ``cd`` unchanged when the lag is not measured or
    the channel reports the rate loop (the gyro, which the estimator does not lag)."""
    import dataclasses

    if cd.loop != "attitude" or cd.channel not in ("roll", "pitch"):
        return cd
    info = {**lag.to_dict(), "subtracted": False}
    if not lag.measured or not np.isfinite(cd.T_d_s):
        return dataclasses.replace(cd, components={**cd.components, "estimator_lag": info})
    ci = dict(cd.ci95)
    T_p, ci["T_p"] = _less_lag(cd.T_p_s, cd.ci95["T_p"], lag)
    T_d, ci["T_d"] = _less_lag(cd.T_d_s, cd.ci95["T_d"], lag)
    T_dd, ci["T_d_direct"] = _less_lag(cd.T_d_direct_s, cd.ci95["T_d_direct"], lag)
    info.update(subtracted=True, T_d_logged=float(cd.T_d_s), T_d_direct_logged=float(cd.T_d_direct_s),
                T_p_logged=float(cd.T_p_s),
                ci95_logged={k: [float(v) for v in cd.ci95[k]] for k in ("T_d", "T_d_direct", "T_p")})
    comp = {**cd.components, "estimator_lag": info}
    for k in ("T_d", "T_d_direct"):     # the statistical part follows the estimate
        if "statistical" in comp.get(k, {}):
            part = comp[k]
            comp[k] = {**part, "statistical": [float(v - lag.lag_s) for v in part["statistical"]],
                       "estimator_lag_s": [float(lag.sigma_halfwidths[1]), float(lag.sigma_halfwidths[0])]}
    return dataclasses.replace(cd, T_p_s=T_p, T_d_s=T_d, T_d_direct_s=T_dd, ci95=ci, components=comp)
