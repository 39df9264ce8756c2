"""The thrust model's fit (eq. 15 by output error, :func:`fit_thrust`): the starts, the fit
below 20 Hz then in the 1-20 Hz band, the held-out fit, the windows an external force
spoils left out, and the intervals of the filtered fit (:mod:`hexaid.ident.thrust` holds
the model, :class:`~hexaid.ident.thrust.ThrustModel`, and the method's description)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.core.pid import PID
from hexaid.errors import InputError
from hexaid.ident.decimate import coarse_grid
from hexaid.ident.fit import (
    COARSE_S,
    Z95,
    EvalBudget,
    FitResult,
    coarse_ranges,
    coarse_starts,
    filtered_parts,
    fit_percent,
    output_error_fit,
)
from hexaid.ident.lag import xcorr_lag_ranges_s
from hexaid.ident.lti import packed_residuals, simulate_runs
from hexaid.ident.ranges import (
    OUTLIER_ROUNDS,
    OUTLIER_WINDOW_S,
    merge_ranges,
    outlier_windows,
    range_indices,
    split_holdout,
    subtract_ranges,
)
from hexaid.ident.reliability import MIN_FIT_PERCENT
from hexaid.ident.residual_test import MAX_RESIDUAL_SETPOINT_R2, setpoint_explained
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals
from hexaid.ident.thrust import (
    CI_METHOD,
    FIT_BUDGET,
    HIGHPASS_HZ,
    LOWPASS_HZ,
    ThrustModel,
    band_power_share,
    lowpass_packed,
    lowpass_packed_adjoint,
    thrust_tf,
)

__all__ = ["fit_thrust", "THRUST_LAG_BOUNDS"]

#: the bounds of the rotor lag's T_th [s] and ζ in the thrust fit, ``((lo, hi), (lo, hi))``
THRUST_LAG_BOUNDS = ((1e-3, 1.0), (0.05, 5.0))


def _initial_K_per_kg(sig: IdentSignals, segs: Segments) -> float:
    """The start of K per unit mass [m/s² per unit]: g / hover thrust, else the median
    ratio of the measured thrust to the setpoint."""
    rr = segs.ranges
    if segs.hover_thrust:
        return G_MPS2 / segs.hover_thrust
    u = np.concatenate([sig.thrust_sp[a:b] for a, b in rr])
    y = np.concatenate([sig.u4_per_kg_mps2[a:b] for a, b in rr])
    return float(np.median(y) / max(np.median(u), 1e-6))


def _filtered_result(fr: FitResult, raw, filt, lengths, x_scale, lower, upper,
                     banded: bool, adjoint=None, band: dict | None = None
                     ) -> tuple[FitResult, np.ndarray]:
    """``fr`` of a fit of the filtered residual ``filt(raw(x))`` with the covariance of
    :func:`hexaid.ident.fit.filtered_covariance` (``adjoint``: the filter's transpose;
    ``band``: its ``band_edge_hz``, ``fs_hz`` and ``white_share``), and ``(JᵀHᵀHJ)⁻¹`` of the
    parameters it determines (all but a band's offset): the curvature of the fit's cost
    ``½‖H r‖²``, which :func:`_lag_profile` sets against the covariance.
    ``banded`` (a band without the mean):
    the offset (last parameter) is set to the mean unfiltered residual of the fitted
    model; its variance is that of a mean of samples correlated over the covariance's
    Bartlett window plus the band parameters' errors through it (the offset then carries
    K's error times the mean command: the band does not separate them)."""
    x = np.array(fr.x, dtype=np.float64)
    p = x.size
    free = list(range(p - 1)) if banded else list(range(p))
    if banded:
        x[-1] = 0.0
        x[-1] = float(np.mean(raw(x)))
    cov_f, lag, J, HJ = filtered_parts(raw, x, filt, lengths, x_scale, lower, upper, free, adjoint,
                                       **(band or {}))
    naive = np.linalg.pinv(HJ.T @ HJ)
    cov = np.zeros((p, p))
    cov[np.ix_(free, free)] = cov_f
    if banded:
        # the offset is the mean residual of the fitted model: the mean of correlated noise,
        # and the errors of the band's parameters through it (a K error times the mean
        # command, mostly), d offset / d x = mean(J)
        r0 = raw(x)
        g = J.mean(axis=0)
        cov[-1, free] = cov[free, -1] = cov_f @ g
        cov[-1, -1] = float(np.var(r0)) * max(lag, 1) / r0.size + float(g @ cov_f @ g)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return dataclasses.replace(fr, x=x, cov=cov, std=std, lag=int(lag)), naive


#: ζ's upper bound is profiled (:func:`_lag_profile`) when it lies within this many of ζ's σ:
#: farther, the linearised cost there is over 2600 times the threshold (in class, with ζ's σ
#: 0.003 on a 20 s flight, the bound is 1400 σ away and its profile costs 4000 thresholds)
LAG_PROFILE_SIGMAS = 100.0
#: how the lag profile is judged (``ThrustModel.lag_profile["rule"]``)
LAG_PROFILE_RULE = (
    "the fit in the band refitted with zeta held at its upper bound (the second-order lag's "
    "first-order limit); when its cost rises by no more than the 95 % profile threshold "
    "(1/2 x 1.96^2 x the covariance's variance of zeta over the cost's curvature in it, so that "
    "a quadratic cost gives the covariance's interval) the data cannot reject that lag shape: "
    "K, T_th, zeta and T_d there are as plausible as the estimates, and each interval is the union "
    "of the estimate's and that fit's own (+-1.96 sigma sqrt(1 - r) of its covariance with zeta held, "
    "r its cost's rise over the threshold: what is left of the threshold there)")


#: :data:`LAG_PROFILE_RULE`'s addition when the fit at the bound has the lower cost (:func:`_least_on_ridge`)
LAG_PROFILE_AT_BOUND = (
    "; here the fit at the bound had the lower cost, so it is the estimate (zeta at its bound, "
    "the covariance with zeta held) and this record is the free fit where it stopped on the ridge, "
    "with its own covariance and r its cost's rise over the estimate's")


def _lag_profile(f: "_ThrustFit", fr: FitResult, naive: np.ndarray, ranges,
                 held_covariance=None) -> dict | None:
    """The thrust fit in the band with ζ held at its upper bound, judged by the profile
    likelihood (:data:`LAG_PROFILE_RULE`): ``{"x", "cost_over_threshold", "used", "cov"}``
    (``x`` the parameters there, in the fit's units; ``cov`` their covariance with ζ held,
    ζ's row and column 0, from ``held_covariance(fit, iz, z_hi)`` (:func:`_held_covariance`)
    when the profile is used and that is given, else None), or None when not computed (no
    band, ζ's σ not finite, ζ at the bound already, or the bound over
    :data:`LAG_PROFILE_SIGMAS` σ away).

    Out of the model's class (first-order motors) the fit's cost is flat along the ridge
    ``2 ζ T_th ≈ T_m`` from ζ ≈ 1 to the bound, where the linearised σ of ζ (0.2-0.3) says
    the bound is 15-20 σ away: the ridge is not the covariance's ellipse, and the delay,
    which trades for the lag's shape, moves by 10-20 ms along it (docs/method.md,
    "Interval coverage", session 10)."""
    names = list(f.names)
    iz = names.index("zeta")
    z_hi = float(f.hi[iz])
    x = np.asarray(fr.x, dtype=np.float64)
    sd = float(fr.std[iz])
    gap = z_hi - float(x[iz])
    # nothing to profile when the fit is at the bound already (within its step's scale)
    if not (np.isfinite(sd) and sd > 0 and 1e-3 * float(f.scale[iz]) < gap <= LAG_PROFILE_SIGMAS * sd):
        return None
    fun, lens = f.make_fun(ranges)
    r0 = fun(x)
    cost0 = 0.5 * float(r0 @ r0)
    lo, hi, sc = (np.delete(np.asarray(v, dtype=np.float64), iz) for v in (f.lo, f.hi, f.scale))

    def held(y):
        return fun(np.insert(y, iz, z_hi))
    start = np.clip(np.delete(x, iz), lo + 1e-12 * sc, hi - 1e-12 * sc)
    try:
        res = output_error_fit(held, [start], lo, hi, sc, lens, covariance=False, max_nfev=60)
    except ValueError:
        return None
    curv = float(naive[iz, iz]) if naive.shape[0] > iz else float("nan")
    if not (curv > 0):
        return None
    threshold = 0.5 * Z95 ** 2 * float(fr.cov[iz, iz]) / curv
    ratio = (float(res.cost) - cost0) / threshold
    used = bool(np.isfinite(ratio) and ratio <= 1.0)
    cov = held_covariance(res, iz, z_hi) if used and held_covariance is not None else None
    return {"x": np.insert(res.x, iz, z_hi), "cost_over_threshold": ratio, "used": used, "cov": cov,
            "cost": float(res.cost), "cost_free": cost0, "threshold": threshold, "held": res}


def _least_on_ridge(f: "_ThrustFit", fr: FitResult, naive: np.ndarray, profile: dict, ranges,
                    held_parts: tuple) -> tuple[FitResult, np.ndarray, dict | None]:
    """The least-squares estimate when :func:`_lag_profile`'s fit at ζ's bound has a lower
    cost than the free fit ``fr`` (which then stopped on the ridge toward the bound: at a
    shallow local minimum of the profile, or crawling along a curved valley): ``(fit,
    naive, profile)`` as :func:`_run_fit` reports them.

    The free fit is restarted from the bound's fit with ζ free.  When it finds an interior
    minimum below the bound's cost, that is the free fit (its covariance and profile
    recomputed there).  Otherwise the estimate is the fit at the bound: ζ at its bound (an
    active constraint), the covariance that of the other parameters with ζ held
    (:func:`_held_result`; the free covariance there is degenerate, ζ's σ in the hundreds),
    and the profile's record is the other lag shape the data do not reject, the free fit
    where it stopped, with its own covariance and the share ``r`` of the threshold its cost
    rises above the estimate's (``"interior": True``), so that the intervals are the same
    two-point union, each fit's interval times the root of what is left of the threshold at
    it (docs/method.md, "Interval coverage", session 14)."""
    _, raw, filt, adjoint, lens, band = held_parts
    names = list(f.names)
    iz = names.index("zeta")
    z_hi = float(f.hi[iz])
    fun, lens_f = f.make_fun(ranges)
    held = profile["held"]
    re = output_error_fit(fun, [list(profile["x"])], f.lo, f.hi, f.scale, lens_f, covariance=False,
                          budget=f.budget)
    interior = z_hi - float(re.x[iz]) > 1e-3 * float(f.scale[iz])
    if re.cost < profile["cost"] and interior:
        fr_i, naive_i = _filtered_result(re, raw, filt, lens, f.scale, f.lo, f.hi, banded=True,
                                         adjoint=adjoint, band=band)
        prof_i = _lag_profile(f, fr_i, naive_i, ranges, functools.partial(_held_covariance, *held_parts))
        if prof_i is None or prof_i["cost_over_threshold"] >= 0:
            return fr_i, naive_i, prof_i
        if prof_i["cost_free"] < profile["cost_free"]:
            fr, naive, profile = fr_i, naive_i, prof_i
        held = profile["held"]
    elif not interior:
        # the restart stays at the bound (its stop there says the held fit has converged);
        # where it improved the held parameters, its point, ζ exactly at the bound
        if re.cost < profile["cost"]:
            x_b = np.array(re.x, dtype=np.float64)
            x_b[iz] = z_hi
            r_b = fun(x_b)
            held = dataclasses.replace(re, x=np.delete(x_b, iz), residuals=r_b, cost=0.5 * float(r_b @ r_b))
        held = dataclasses.replace(held, success=bool(re.success))
    est = _held_result(*held_parts, held, iz, z_hi)
    if est is None:
        return fr, naive, profile
    cost_b = 0.5 * float(est.residuals @ est.residuals)
    ratio = (profile["cost_free"] - cost_b) / profile["threshold"]
    other = {"x": np.asarray(fr.x, dtype=np.float64), "cost_over_threshold": float(ratio),
             "used": bool(np.isfinite(ratio) and ratio <= 1.0), "cov": fr.cov, "interior": True}
    return est, naive, other


def _held_result(f: "_ThrustFit", raw, filt, adjoint, lengths, band: dict, held: FitResult,
                 iz: int, z_held: float) -> FitResult | None:
    """The band fit ``held`` (the parameters of ``f`` but ζ, ζ held at ``z_held``; ``iz``
    its index) with :func:`_filtered_result`'s covariance and offset, as of the free fit, on
    the unfiltered residual ``raw`` (of the whole parameter vector) with ζ inserted.
    Returned over the whole vector (fit units; ``x`` with ζ, the covariance and σ with ζ's
    row and column 0); None when the covariance is not finite."""
    p = len(f.names)
    keep = [i for i in range(p) if i != iz]

    def raw_held(y):
        return raw(np.insert(np.asarray(y, dtype=np.float64), iz, z_held))
    sel = [[float(v[i]) for i in keep] for v in (f.scale, f.lo, f.hi)]
    fr_h, _ = _filtered_result(held, raw_held, filt, lengths, *sel, banded=True, adjoint=adjoint,
                               band=band)
    if not np.all(np.isfinite(fr_h.cov)):
        return None
    cov = np.zeros((p, p))
    cov[np.ix_(keep, keep)] = fr_h.cov
    return dataclasses.replace(fr_h, x=np.insert(fr_h.x, iz, z_held), cov=cov,
                               std=np.sqrt(np.clip(np.diag(cov), 0.0, None)))


def _held_covariance(f: "_ThrustFit", raw, filt, adjoint, lengths, band: dict, held: FitResult,
                     iz: int, z_held: float) -> np.ndarray | None:
    """The covariance of the band fit ``held`` (:func:`_held_result`'s): over the whole
    vector (fit units) with ζ's row and column 0; None when it is not finite.

    This is the interval of the fit *at* the bound, conditional on the lag's shape there:
    the free fit's covariance also holds ζ's uncertainty (along the ridge toward the
    bound), which the profile has already answered (docs/method.md, "Interval coverage",
    session 12)."""
    fr_h = _held_result(f, raw, filt, adjoint, lengths, band, held, iz, z_held)
    return None if fr_h is None else fr_h.cov


def _per_unit_mass_undone(fr: FitResult, m: float, fixed_K: bool) -> FitResult:
    """``fr`` of a fit on ``u4 / m`` in the units of ``u4``: the gain and the offset (first
    and last parameters of a fitted K), their covariance and the residuals times ``m``."""
    if m == 1.0 or fixed_K:
        return fr
    d = np.ones(fr.x.size)
    d[0] = d[-1] = m
    return dataclasses.replace(fr, x=fr.x * d, cov=fr.cov * np.outer(d, d), std=fr.std * d,
                               residuals=fr.residuals * m, cost=fr.cost * m * m)


def _thrust_starts(sig: IdentSignals, segs: Segments, pid: PID | None, f_acc: float,
                   fixed_K: bool, start: dict | None) -> tuple[list, list, list, list]:
    """The thrust fit's starting points, bounds and parameter scales ``(starts, lo, hi,
    scale)`` over ``[K,] T_th, ζ, T_d, offset`` (K left out when ``fixed_K``): the given
    ``start``, else three (T_th, ζ) pairs with eq. 25's delay of a 50 ms, ζ 0.8 model."""
    fs, y, ranges = sig.fs_hz, (sig.u4_n if fixed_K else sig.u4_per_kg_mps2), segs.ranges
    K0 = 1.0 if fixed_K else _initial_K_per_kg(sig, segs)
    # delay start: eq. 25 with a 50 ms, ζ = 0.8 model
    num0, den0 = thrust_tf(0.05, 0.8, pid, f_acc)
    nom0 = simulate_runs(num0, den0, sig.thrust_sp, fs, [(0, y.size, [])])
    Td0 = xcorr_lag_ranges_s(sig.thrust_sp, y, fs, ranges) - \
        xcorr_lag_ranges_s(sig.thrust_sp, nom0, fs, ranges)
    Td0 = float(np.clip(Td0 if np.isfinite(Td0) else 0.05, 0.0, 0.4))
    starts = []
    pairs = ((0.05, 0.8), (0.02, 0.6), (0.1, 1.2))
    if start:
        pairs = ((start.get("T_th", 0.05), start.get("zeta", 0.8)),)
        Td0 = float(start.get("T_d", Td0))
    for T0, z0 in pairs:
        x = [T0, z0, Td0, 0.0]
        starts.append(x if fixed_K else [K0] + x)
    (T_lo, T_hi), (z_lo, z_hi) = THRUST_LAG_BOUNDS
    lo = [T_lo, z_lo, 0.0, -np.inf]
    hi = [T_hi, z_hi, 0.5, np.inf]
    offset_scale = max(0.01 * (sig.mass_kg if fixed_K else 1.0) * G_MPS2, 1e-3)
    scale = [0.05, 0.5, 0.05, offset_scale]
    if not fixed_K:
        lo, hi, scale = [1e-6] + lo, [np.inf] + hi, [max(K0, 1e-3) * 0.1] + scale
    return starts, lo, hi, scale


def _thrust_result(sig: IdentSignals, segs: Segments, fr: FitResult, values: tuple, fixed_K: bool,
                   names: tuple[str, ...], pid: PID | None, K_vehicle_n: float | None,
                   fit_pct: float, fit_pct_hold: float, n_samples: int, excluded: list,
                   ranges: list, f_acc: float, band_hz: tuple[float, float]) -> ThrustModel:
    """The :class:`ThrustModel` of the final fit ``fr`` (``values``: K, T_th, ζ, T_d,
    offset in the units of the measured thrust; ``names``: the parameters of ``fr.x``), with
    its 95 % intervals and the hover thrust's gain."""
    K, T, z, Td, b = values
    fs = sig.fs_hz
    ci = {n: (float(v - Z95 * s), float(v + Z95 * s)) for n, v, s in zip(names, fr.x, fr.std)}
    if fixed_K:
        ci["K"] = (1.0, 1.0)
    K_hover = None
    hover = segs.hover_thrust if sig.thrust_units != "N" and segs.hover_source != "m g" else None
    if hover:
        K_hover = sig.mass_kg * G_MPS2 / hover
    model = ThrustModel(
        K=float(K), T_th_s=float(T), zeta=float(z), T_d_s=float(Td), offset_n=float(b),
        fit_percent=fit_pct,
        fit_percent_holdout=fit_pct_hold, ci95=ci, ci_method=CI_METHOD,
        structure="p2du" if pid is None else "eq15", pid=pid, K_fitted=not fixed_K,
        K_hover_n=K_hover, hover_thrust=hover, hover_source=segs.hover_source if hover else "",
        K_vehicle_n=K_vehicle_n, residual_rms_n=float(np.sqrt(np.mean(fr.residuals ** 2))),
        n_samples=int(n_samples), lag_samples=fr.lag, param_names=names, cov=fr.cov,
        excluded_s=[(float(sig.t_s[a]), float(sig.t_s[b - 1] + 1.0 / fs))
                    for a, b in merge_ranges(excluded)],
        ranges=tuple(ranges), mass_kg=sig.mass_kg if sig.mass_known else None,
        converged=bool(fr.success), accel_filter_hz=f_acc,
        band_hz=band_hz,
    )
    return model


def _coarse_factor(fs_hz: float, top_hz: float, n_samples: int) -> int:
    """Grid samples per sample of the coarse grid the searches of a long log run on
    (:class:`_ThrustFit`): the most that leave the coarse rate at least
    :data:`COARSE_RATE_FACTOR` times the band's top; 1 (no coarse grid) on logs of up to
    :data:`~hexaid.ident.fit.COARSE_S` of chosen data, whose fits are cheap."""
    if n_samples <= COARSE_S * fs_hz or not top_hz > 0:
        return 1
    return max(1, int(fs_hz // (COARSE_RATE_FACTOR * top_hz)))


#: the coarse grid's rate over the band's top (the band filter's own least ratio,
#: :func:`~hexaid.ident.thrust.lowpass_packed`)
COARSE_RATE_FACTOR = 3.0


class _ThrustFit:
    """The thrust fit's problem: the measured thrust (N, or per unit mass), the model's
    prediction, the band the residual is compared in, and the fits on sets of ranges, all
    sharing one :class:`~hexaid.ident.fit.EvalBudget`.

    ``hp`` is the band's lower edge [Hz] (None: none yet, the fit below ``top``);
    ``starts``, ``lo``, ``hi`` and ``scale`` are :func:`_thrust_starts`'s.

    On a long log (over :data:`~hexaid.ident.fit.COARSE_S` of chosen data) the fits below
    20 Hz (the search of the starts, the holdout fit and the fit before the outlier check)
    run on a coarse grid of every ``q``-th sample (:mod:`hexaid.ident.decimate`, about 62 Hz
    from 250 Hz: three times the band's top), where an evaluation costs ``1/q`` of one on
    the grid, and their last fit is polished on the grid: the fits in the band start from
    the grid's optimum below 20 Hz, as without the coarse grid, and run on the grid (the
    band's answer can lie in a long flat valley of T_th and ζ, where a start off by the
    coarse grid's error would stop elsewhere).  The delay stays a continuous parameter on
    both grids.
    """

    def __init__(self, sig: IdentSignals, segs: Segments, pid: PID | None, holdout_fraction: float,
                 start: dict | None):
        self.sig, self.segs, self.pid, self.holdout_fraction = sig, segs, pid, holdout_fraction
        self.fs = fs = sig.fs_hz
        self.fixed_K = sig.thrust_units == "N" and sig.mass_known
        # a fitted K runs per unit mass whatever the mass, then is scaled back: the
        # optimiser's steps are not scale-free, and the same flight gave T_th 11 ms without
        # a mass and 4 ms with one (sample_px4_events); now both give the same T_th, ζ, T_d
        self.m_fit = 1.0 if self.fixed_K else float(sig.mass_kg)
        self.y = sig.u4_n if self.fixed_K else sig.u4_per_kg_mps2
        self.u_sp = sig.thrust_sp
        self.f_acc = float(getattr(sig, "accel_filter_hz", 0.0) or 0.0)
        # the compared band's lower edge [Hz]: the slow band holds what the rotor model does
        # not (module docstring); none on logs too slow to filter
        self.hp: float | None = None          # first below 20 Hz, then in the band
        # the upper edge: 20 Hz, or the setpoint's Nyquist frequency when it is logged
        # slower (above it the held setpoint carries only its own sampling images)
        self.top = min(LOWPASS_HZ, 0.5 * float(sig.rates_hz.get("thrust_sp", fs)))
        # a grid under 3x 20 Hz (slow IMU logs) is fitted unfiltered
        self.filtered = fs >= 3.0 * LOWPASS_HZ
        self.budget = EvalBudget(FIT_BUDGET)
        self.starts, self.lo, self.hi, self.scale = _thrust_starts(sig, segs, pid, self.f_acc,
                                                                   self.fixed_K, start)
        self.names = ("T_th", "zeta", "T_d", "offset") if self.fixed_K else \
            ("K", "T_th", "zeta", "T_d", "offset")
        q = _coarse_factor(fs, self.top, segs.n_samples) if self.filtered else 1
        self.coarse = coarse_grid(self.u_sp, self.y, fs, q) if q > 1 else None

    #: whether the thrust PID is a parameter of the fit (:class:`_PIThrustFit`)
    pid_free = False

    def unpack(self, x):
        """``(K, T_th, ζ, T_d, offset)`` of the parameter vector ``x``."""
        if self.fixed_K:
            return 1.0, x[0], x[1], x[2], x[3]
        return x[0], x[1], x[2], x[3], x[4]

    def pid_of(self, x) -> PID | None:
        """The thrust PID of the parameter vector ``x``: the vehicle file's (None for P2DU)."""
        return self.pid

    def prediction(self, x):
        K, T, z, Td, b = self.unpack(x)
        num, den = thrust_tf(T, z, self.pid_of(x), self.f_acc)
        return num, den, Td, K, b

    def band(self, x, lengths, edge, fs=None):
        """``x`` (packed ``lengths``, on a grid at ``fs``, default the grid's) filtered as
        the residual is compared."""
        if not self.filtered:
            return x
        return lowpass_packed(x, lengths, fs or self.fs, self.top, highpass_hz=edge)

    def make_fun(self, rr):
        """The filtered residual on the grid ranges ``rr``, and its lengths."""
        edge = self.hp
        if self.coarse is None:     # a short log: the arithmetic of before (packed_residuals)
            fun, _, lengths = packed_residuals(self.u_sp, self.y, self.fs, self.segs.runs, rr,
                                               self.prediction)
            return (lambda x: self.band(fun(x), lengths, edge)), lengths
        fun, _, lengths = packed_residuals(self.u_sp, self.y, self.fs, self.segs.runs, rr,
                                           self.prediction, lambda v, lens: self.band(v, lens, edge),
                                           shift=True)
        return fun, lengths

    def make_search_fun(self, rr):
        """:meth:`make_fun` on the coarse grid for the fits below 20 Hz when there is one
        (class docstring)."""
        c = self.coarse
        if c is None or self.hp is not None:
            return self.make_fun(rr)
        edge = self.hp
        fun, _, lengths = packed_residuals(c.u, c.y, c.fs_hz, c.runs(self.segs.runs), c.ranges(rr),
                                           self.prediction,
                                           lambda v, lens: self.band(v, lens, edge, c.fs_hz),
                                           shift=True)
        return fun, lengths

    def band_adjoint(self, u, lengths, edge):
        """The transpose of :meth:`band` on the grid (:func:`~hexaid.ident.thrust.lowpass_packed_adjoint`)."""
        if not self.filtered:
            return u
        return lowpass_packed_adjoint(u, lengths, self.fs, self.top, highpass_hz=edge)

    def measured(self, rr):
        """The measured thrust on ``rr``, filtered as the residual is."""
        return self.band(np.concatenate([self.y[a:b] for a, b in rr]), [b - a for a, b in rr],
                         self.hp)

    def run(self, rr, starts, search: bool):
        """The holdout fit and the fit on all of ``rr``: (fit, holdout fit %).  A filtered
        fit's covariance is not computed (the reported one is :func:`_filtered_result`'s).
        Below 20 Hz on a coarse grid (class docstring) the fit on all of ``rr`` is then
        polished on the grid."""
        fs, lo, hi, scale, budget = self.fs, self.lo, self.hi, self.scale, self.budget
        est, hold = split_holdout(rr, self.holdout_fraction, int(1.0 * fs))
        searched = search and coarse_ranges(est or rr, int(COARSE_S * fs)) is not None
        if searched:
            # a long log: the starts are searched on a spread subset, the fits below polish
            starts = coarse_starts(self.make_search_fun, starts, lo, hi, scale, est or rr,
                                   int(COARSE_S * fs), budget)
        pct_hold = float("nan")
        if hold:
            fun_e, len_e = self.make_search_fun(est)
            fe = output_error_fit(fun_e, starts, lo, hi, scale, len_e, covariance=False,
                                  budget=budget)
            fun_h, _ = self.make_fun(hold)
            y_h = self.measured(hold)
            pct_hold = fit_percent(y_h, y_h - fun_h(fe.x))
            starts = [list(fe.x)] + (starts[:1] if search and not searched else [])
        fun, lens = self.make_search_fun(rr)
        # an unfiltered fit (slow logs, never on a coarse grid) reports its own covariance
        fr = output_error_fit(fun, starts, lo, hi, scale, lens, covariance=not self.filtered,
                              budget=budget)
        if self.coarse is not None and self.hp is None:
            fun, lens = self.make_fun(rr)
            fr = output_error_fit(fun, [list(fr.x)], lo, hi, scale, lens, covariance=False,
                                  budget=budget)
        return fr, pct_hold

    def without_outliers(self, ranges, fr, fit_pct_hold):
        """Windows the model cannot explain (an external force on the vehicle: u4 = -m f_z
        then holds it too) left out and the model refitted, a few rounds at most:
        ``(ranges, excluded, fit, holdout fit %)``."""
        window = max(int(round(OUTLIER_WINDOW_S * self.fs)), 8)
        excluded: list[tuple[int, int]] = []
        for _round in range(OUTLIER_ROUNDS):
            if self.budget.spent:
                break
            bad = outlier_windows(fr.residuals, ranges, window)
            kept = subtract_ranges(ranges, bad)
            if not bad or sum(b - a for a, b in kept) < 3 * self.fs:
                break
            excluded += bad
            ranges = kept
            fr, fit_pct_hold = self.run(ranges, [list(fr.x)], False)
        return ranges, excluded, fr, fit_pct_hold


#: starting thrust PID (P, I) of the fit with the PID free (:class:`_PIThrustFit`)
PI_START = (1.0, 10.0)
#: search bounds of that fit's P [1] and I [1/s]
PI_BOUNDS = ((0.0, 50.0), (0.0, 500.0))


class _PIThrustFit(_ThrustFit):
    """The thrust fit of eq. 15 with the thrust PID's P and I free (no D): for a log whose
    open-loop model leaves a residual that is a response to the setpoint
    (:func:`fit_thrust`).  The parameters are ``[K,] T_th, ζ, T_d, P, I, offset``; T_th and ζ
    are then the rotor's, inside the loop."""

    pid_free = True

    def __init__(self, sig: IdentSignals, segs: Segments, holdout_fraction: float):
        super().__init__(sig, segs, PID(*PI_START, 0.0), holdout_fraction, None)
        self.starts = [x[:-1] + list(PI_START) + x[-1:] for x in self.starts]
        (p_lo, p_hi), (i_lo, i_hi) = PI_BOUNDS
        self.lo = self.lo[:-1] + [p_lo, i_lo] + self.lo[-1:]
        self.hi = self.hi[:-1] + [p_hi, i_hi] + self.hi[-1:]
        self.scale = self.scale[:-1] + [0.5, 5.0] + self.scale[-1:]
        self.names = self.names[:-1] + ("P", "I") + self.names[-1:]

    def unpack(self, x):
        """``(K, T_th, ζ, T_d, offset)`` of the parameter vector ``x``."""
        return super().unpack(list(x[:-3]) + [x[-1]])

    def pid_of(self, x) -> PID:
        """The thrust PID of the parameter vector ``x``: its fitted P and I."""
        return PID(float(x[-3]), float(x[-2]), 0.0)


def fit_thrust(sig: IdentSignals, segs: Segments, pid: PID | None,
               K_vehicle_n: float | None = None, holdout_fraction: float = 0.2,
               path: str | None = None, start: dict | None = None
               ) -> tuple[ThrustModel, FitResult]:
    """Fit the thrust model on the chosen segments.

    Parameters
    ----------
    sig : IdentSignals
    segs : Segments
    pid : PID or None
        The vehicle's thrust PID (eq. 15), or None for the open-loop P2DU model.
    K_vehicle_n : float, optional [N]
        The vehicle file's scale, reported beside the fitted K.
    holdout_fraction : float
        Share of the chosen samples held out for ``fit_percent_holdout``.
    path : str, optional
        Log named in errors.
    start : dict, optional
        The only starting values: ``T_th`` [s], ``zeta``, ``T_d`` [s] (any may be
        missing); default several starts (50 ms / 0.8, 20 ms / 0.6, 100 ms / 1.2) and the
        cross-correlation delay.

    Returns
    -------
    ThrustModel, FitResult
    """
    fs = sig.fs_hz
    if segs.n_samples < 3 * fs:
        raise InputError("cannot identify the thrust model: under 3 s of chosen data", path=path)
    f = _ThrustFit(sig, segs, pid, holdout_fraction, start)
    model, fr = _run_fit(f, sig, segs, K_vehicle_n)
    if pid is None and not start and model.residual_setpoint_r2 > MAX_RESIDUAL_SETPOINT_R2 \
            and model.fit_percent >= MIN_FIT_PERCENT:
        # the open-loop rotor lag fits, yet leaves a response to the setpoint in the residual:
        # eq. 15 with the thrust PID free (docs/method.md, "No vehicle file"); taken when it
        # explains what the open-loop model left and fits better.  Not tried on a poor fit
        # (an external force, as a tether's pull, also makes the residual follow the
        # command: the position loop answers it), which is not reliable anyway
        # (hexaid.ident.reliability.MIN_FIT_PERCENT)
        pi_model, pi_fr = _run_fit(_PIThrustFit(sig, segs, holdout_fraction), sig, segs, K_vehicle_n)
        if pi_model.residual_setpoint_r2 <= MAX_RESIDUAL_SETPOINT_R2 and \
                pi_model.fit_percent > model.fit_percent:
            return dataclasses.replace(pi_model, open_loop_r2=model.residual_setpoint_r2), pi_fr
        model = dataclasses.replace(model, pi_tried=(pi_model.fit_percent,
                                                     pi_model.residual_setpoint_r2))
    return model, fr


def _run_fit(f: _ThrustFit, sig: IdentSignals, segs: Segments, K_vehicle_n: float | None
             ) -> tuple[ThrustModel, FitResult]:
    """:func:`fit_thrust`'s sequence on the problem ``f``: the fit below 20 Hz, the outlier
    windows left out, the fit in the band, its intervals, the residual's test."""
    fs = sig.fs_hz
    fr, fit_pct_hold = f.run(segs.ranges, f.starts, True)
    ranges, excluded, fr, fit_pct_hold = f.without_outliers(segs.ranges, fr, fit_pct_hold)
    if f.filtered and f.top >= 3.0 * HIGHPASS_HZ and not f.budget.spent:
        # the fit below 20 Hz anchors K and the lag (the band alone has local minima far
        # from the answer, e.g. a large delay with a small K); from it, the fit in the band
        f.hp = HIGHPASS_HZ
        fr, fit_pct_hold = f.run(ranges, [list(fr.x)], False)
    idx = range_indices(ranges)
    profile = None
    if f.filtered:
        # the intervals of the filtered fit (module docstring): its estimating equations
        # on the unfiltered residual, not Newey-West on the filtered one
        raw, _, lens = packed_residuals(f.u_sp, f.y, fs, segs.runs, ranges, f.prediction)
        edge = f.hp

        def filt(v):
            return f.band(v, lens, edge)

        def adjoint(v):
            return f.band_adjoint(v, lens, edge)
        # only the residual in the band enters the fit: the covariance's window reaches no
        # lower than the band's edge, and its white-noise floor is the band's level
        band = {"band_edge_hz": edge, "fs_hz": fs,
                "white_share": band_power_share(float(fs), float(f.top), edge)}
        fr, naive = _filtered_result(fr, raw, filt, lens, f.scale, f.lo, f.hi, banded=f.hp is not None,
                                     adjoint=adjoint, band=band)
        if f.hp is not None:
            held_parts = (f, raw, filt, adjoint, lens, band)
            profile = _lag_profile(f, fr, naive, ranges, functools.partial(_held_covariance, *held_parts))
            if profile is not None and profile["cost_over_threshold"] < 0:
                # the fit at ζ's bound is below the free fit: the least-squares estimate is
                # not where the free fit stopped (docs/method.md, "Interval coverage", session 14)
                fr, naive, profile = _least_on_ridge(f, fr, naive, profile, ranges, held_parts)
    # the fit's own residual (the least-squares estimate's, after _least_on_ridge)
    y_f = f.measured(ranges)
    fit_pct = fit_percent(y_f, y_f - fr.residuals)
    lens_f = [b - a for a, b in ranges]
    r2 = setpoint_explained(fr.residuals, f.band(np.concatenate([f.u_sp[a:b] for a, b in ranges]),
                                                 lens_f, f.hp), lens_f, fs)
    fr = _per_unit_mass_undone(fr, f.m_fit, f.fixed_K)
    band_hz = ((f.hp, f.top) if f.hp is not None
               else ((0.0, f.top) if f.filtered else (0.0, fs / 2.0)))
    model = _thrust_result(sig, segs, fr, f.unpack(fr.x), f.fixed_K, f.names, f.pid_of(fr.x), K_vehicle_n,
                           fit_pct, fit_pct_hold, idx.size, excluded, ranges, f.f_acc, band_hz)
    if profile is not None:
        model = _with_lag_profile(model, f, profile)
    return dataclasses.replace(model, residual_setpoint_r2=r2,
                               pid_fitted=f.pid_free), fr


def _with_lag_profile(model: ThrustModel, f: "_ThrustFit", profile: dict) -> ThrustModel:
    """``model`` with :func:`_lag_profile`'s result recorded (``lag_profile``) and, when the
    data do not reject it, the intervals of K, T_th, ζ and T_d the union of the estimate's
    and the held fit's own 95 % intervals (``±1.96 σ sqrt(1 - r)``, σ of its covariance with
    ζ held, ``r`` its cost's rise over the threshold, ``lag_profile["budget"]`` the root:
    ``lag_profile["ci95"]``; its values alone when that covariance is not available).

    The union, not the estimate's interval moved to the held fit's values: the estimate's
    covariance holds ζ's uncertainty along the ridge toward the bound, the very one the
    profile answers, and at the bound ζ is fixed (docs/method.md, "Interval coverage",
    session 12)."""
    K, T, z, Td, _ = f.unpack(profile["x"])
    m = 1.0 if f.fixed_K else f.m_fit
    K = float(K) * m
    at = {"K": K, "T_th": float(T), "zeta": float(z), "T_d": float(Td)}
    sd = {k: 0.0 for k in at}
    cov = profile.get("cov")
    if cov is not None:
        names = list(f.names)
        for k in at:
            if k in names:
                i = names.index(k)
                sd[k] = float(np.sqrt(max(cov[i, i], 0.0))) * (m if k == "K" else 1.0)
    # the held fit's cost has used the share r of the threshold: its own interval is what
    # is left of it, sqrt(1 - r) of its 1.96 σ (exact for a quadratic cost: the union is
    # then the covariance's interval; docs/method.md, "Interval coverage", session 12)
    budget = float(np.sqrt(np.clip(1.0 - float(profile["cost_over_threshold"]), 0.0, 1.0)))
    there = {k: (v - Z95 * budget * sd[k], v + Z95 * budget * sd[k]) for k, v in at.items()}
    ci = dict(model.ci95)
    if profile["used"]:
        for k, (t_lo, t_hi) in there.items():
            if k in ci and not (k == "K" and f.fixed_K):
                lo, hi = ci[k]
                ci[k] = (float(min(lo, t_lo)), float(max(hi, t_hi)))
    interior = bool(profile.get("interior", False))
    record = {**at, "cost_over_threshold": float(profile["cost_over_threshold"]),
              "used": bool(profile["used"]), "estimate_at_bound": interior,
              "rule": LAG_PROFILE_RULE + (LAG_PROFILE_AT_BOUND if interior else "")}
    if cov is not None:
        record["sigma"] = {k: sd[k] for k in ("T_th", "T_d")}
        record["budget"] = budget
        record["ci95"] = {k: [float(a), float(b)] for k, (a, b) in there.items() if k != "K"}
        if interior:
            # the free fit's lag has both T_th and ζ uncertain: its (T_th, ζ) covariance, for
            # that shape's delays (hexaid.ident.identification._thrust_delays)
            names = list(f.names)
            j = [names.index("T_th"), names.index("zeta")]
            record["cov_lag"] = np.asarray(cov, dtype=np.float64)[np.ix_(j, j)].tolist()
    return dataclasses.replace(model, ci95=ci, lag_profile=record)
