"""A rotor lag located by the attitude data alone, jointly with the attitude delay.

The torques come from the same motors as the thrust, so the attitude channel's torque path
holds the motors' lag (docs/method.md, "The rotor lag in the attitude model").  When the
thrust fit does not determine that lag (it explains under half the thrust,
:func:`hexaid.ident.identification._attitude_rotor_lag`), or when it does and the response
holds it (the thrust model's second-order lag fitted to first-order motors is off by
+20 % on the realism table's "all" flights, which moves T_d by -3 to -5 ms), the attitude
response itself can:
the direct fit of eq. 14 through a first-order lag ``L = 1 / (T_m s + 1)``,

    ``φ(t) = e^{-s T_d} Λ_n(T_m) φ_d(t) + c``,

is profiled over a grid of ``T_m`` (:data:`GRID_S`; ``T_d`` and ``c`` fitted at each, up to
two lags past the best), then
``T_d``, ``T_m`` and ``c`` are fitted together from the best grid point (output error,
Newey-West covariance).  The lag is kept only when the data support it
(:data:`JOINT_RULE`): the profile's optimum is interior (not at 0 nor at the grid's end),
the joint fit's ``T_m`` interval excludes 0, and the fit is better than without a lag by
at least :data:`MIN_GAIN_PERCENT` points.  On the simulator's lumped plant (no lag in the
torque path) the profile's optimum is at 0 and the lag is rejected.

First order is the motors' own small-signal form (speed ``ω̇ = (ω_c - ω) / T_m``, thrust
``k ω²``); the attitude data cannot tell it from a second-order lag of the same mean (the
fits differ by under 0.3 points on the realism flights).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from hexaid.ident.fit import Z95, fit_percent, output_error_fit
from hexaid.ident.lti import packed_residuals
from hexaid.ident.ranges import range_indices
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals

__all__ = ["JointLag", "joint_rotor_lag", "first_order_lag", "GRID_S", "MIN_GAIN_PERCENT",
           "JOINT_RULE"]

#: the grid of rotor lags T_m [s] the direct fit is profiled over
GRID_S = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10, 0.12)
#: the least gain of the direct fit's % over the fit without a lag for the lag to be kept
MIN_GAIN_PERCENT = 2.0
#: the smallest lag [s] of the joint fit (its model's order drops at 0)
_T_MIN_S = 1e-3

JOINT_RULE = ("when the thrust fit does not determine the rotor lag, or the response holds the thrust "
              "model's lag, a first-order lag 1/(T_m s + 1) "
              "in the torque path is fitted with T_d and the offset from the attitude response "
              "(the direct fit profiled over T_m = 0-120 ms, then the three fitted together); it is "
              f"kept when the profile's optimum is interior, the lag's 95 % interval excludes 0 "
              f"and the direct fit is better than without a lag by at least {MIN_GAIN_PERCENT:g} "
              "points (and, beside the thrust model's lag, when it fits the response better)")


def first_order_lag(T_m_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    """``(num, den)`` of ``1 / (T_m s + 1)``, None for ``T_m <= 0`` (no lag)."""
    if not T_m_s > 0:
        return None
    return np.array([1.0]), np.array([float(T_m_s), 1.0])


@dataclass(frozen=True)
class JointLag:
    """The joint fit of a rotor lag and the delay of one attitude channel.

    Attributes
    ----------
    accepted : bool
        The data support the lag (:data:`JOINT_RULE`).
    why : str
        The evidence, one line.
    T_m_s : float [s]
        The joint fit's lag (the grid's best when the joint fit failed).
    T_m_ci95 : (float, float) [s]
    T_d_s, T_d_sigma_s : float [s]
        The joint fit's delay and its standard deviation (Newey-West, with the lag's
        correlation in it).
    offset : float [rad]
    fit_percent : float [%]
        The joint fit's.
    fit_without : float [%]
        The direct fit without a lag (the grid's first point).
    grid_s, grid_fit_percent : tuple of float
        The profile: the direct fit % at each lag of the grid.
    cov : ndarray (2 + n, 2 + n)
        Covariance of ``(T_d, T_m, *extra)``.
    extra : tuple of float
        The further parameters fitted (``extra`` of :func:`joint_rotor_lag`).
    """

    accepted: bool
    why: str
    T_m_s: float
    T_m_ci95: tuple[float, float]
    T_d_s: float
    T_d_sigma_s: float
    offset: float
    fit_percent: float
    fit_without: float
    grid_s: tuple
    grid_fit_percent: tuple
    cov: np.ndarray
    extra: tuple = ()

    @property
    def rotor(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The lag's ``(num, den)``."""
        return first_order_lag(self.T_m_s)

    def to_dict(self) -> dict:
        return {"accepted": bool(self.accepted), "why": self.why, "form": "1/(T_m s + 1)",
                "T_m": float(self.T_m_s), "T_m_ci95": [float(v) for v in self.T_m_ci95],
                "T_d_direct": float(self.T_d_s), "fit_percent": float(self.fit_percent),
                "fit_percent_without": float(self.fit_without),
                "grid_T_m": [float(v) for v in self.grid_s],
                "grid_fit_percent": [float(v) for v in self.grid_fit_percent]}


def joint_rotor_lag(sig: IdentSignals, segs: Segments, channel: str,
                    tf_of: Callable[..., tuple[np.ndarray, np.ndarray]],
                    delay0_s: float = 0.05, grid_s=GRID_S, extra: tuple | None = None) -> JointLag:
    """Profile the direct fit over the rotor lag, fit lag and delay together, judge.

    Parameters
    ----------
    sig : IdentSignals
    segs : Segments
    channel : {"roll", "pitch"}
        The attitude channel (setpoint -> logged angle).
    tf_of : callable
        ``(rotor, *extra) -> (num, den)`` of the channel's nominal model with that rotor lag
        in its torque path (None: without), e.g. ``lambda r: attitude_tf(pid, J, r)``.
    delay0_s : float [s]
        Start of the delay at the grid's first point (then each point starts at the last).
    grid_s : sequence of float [s]
        Lags of the profile, ascending, the first 0.
    extra : (starts, lower, upper, scales), optional
        Further parameters of the model (the cascade's control effectiveness), each a
        sequence: their start, bounds and scale.  The profile holds them at their starts;
        the joint fit frees them.

    Returns
    -------
    JointLag
    """
    u, y = sig.command(channel), sig.response(channel)
    fs = sig.fs_hz
    idx = range_indices(segs.ranges)
    yscale = float(np.std(y[idx])) or 1.0
    c0 = float(np.median(y[idx] - u[idx]))
    e0, elo, ehi, esc = ([list(map(float, v)) for v in extra] if extra is not None
                         else ([], [], [], []))
    ne = len(e0)
    d0 = float(np.clip(delay0_s if np.isfinite(delay0_s) else 0.05, 0.0, 0.45))
    fits, x = [], np.array([d0, c0])
    for T in grid_s:      # the extra parameters held at their starts (one cheap fit each)
        rotor = first_order_lag(T)

        def model(p, rotor=rotor):
            return (*tf_of(rotor, *e0), p[0], 1.0, p[1])
        fun, yr, lengths = packed_residuals(u, y, fs, segs.runs, None, model)
        try:        # a lag the loop cannot hold (unstable at these gains) is no optimum
            with np.errstate(over="ignore", invalid="ignore"):
                fr = output_error_fit(fun, [x], [0.0, -np.inf], [0.5, np.inf],
                                      [0.02, 0.1 * yscale], lengths, covariance=False)
        except (ValueError, np.linalg.LinAlgError):
            fits.append((float("nan"), np.array([*x, *e0])))
            continue
        x = fr.x
        fits.append((fit_percent(yr, yr - fr.residuals), np.array([*fr.x, *e0])))
        done = np.array([f for f, _ in fits])
        if np.isfinite(done).any() and len(done) - 1 - int(np.nanargmax(done)) >= 2:
            break       # two lags past the best, both worse: the rest of the grid is not needed
    T_hi = 1.5 * float(grid_s[-1])      # the joint fit's bound: beyond the whole grid
    grid_s = tuple(grid_s)[:len(fits)]
    pct = np.array([f for f, _ in fits])
    i = int(np.nanargmax(pct)) if np.isfinite(pct).any() else 0
    without = float(pct[0])

    # interior: both neighbours evaluated and worse (a lag the loop cannot hold is no bound)
    interior = 0 < i < len(grid_s) - 1 and bool(np.isfinite(pct[i - 1]) and np.isfinite(pct[i + 1]))
    where = ("interior" if interior else "no lag" if i == 0 else "the end of the grid"
             if i == len(grid_s) - 1 else "next to a lag the loop cannot hold")
    nan = float("nan")
    if not interior:        # nothing to refine: the data do not locate a lag
        td_i, c_i = (float(v) for v in fits[i][1][:2])
        return JointLag(False, f"rejected: the profile's best lag is {1e3 * grid_s[i]:.0f} ms "
                        f"({where}; fit {pct[i]:.1f} % against {without:.1f} % without a lag)",
                        float(grid_s[i]), (nan, nan), td_i, nan, c_i, float(pct[i]), without,
                        tuple(float(g) for g in grid_s), tuple(float(p) for p in pct),
                        np.full((2 + ne, 2 + ne), np.nan), tuple(float(v) for v in fits[i][1][2:]))

    def joint_model(p):
        return (*tf_of(first_order_lag(p[1]), *p[3:]), p[0], 1.0, p[2])
    fun, yr, lengths = packed_residuals(u, y, fs, segs.runs, None, joint_model)
    td_i, c_i, *e_i = fits[i][1]
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            fr = output_error_fit(fun, [[td_i, float(grid_s[i]), c_i, *e_i]],
                                  [0.0, _T_MIN_S, -np.inf, *elo], [0.5, T_hi, np.inf, *ehi],
                                  [0.02, 0.02, 0.1 * yscale, *esc], lengths, max_nfev=60 + 30 * ne)
    except (ValueError, np.linalg.LinAlgError):
        return JointLag(False, f"rejected: the joint fit from the profile's best lag "
                        f"({1e3 * grid_s[i]:.0f} ms) failed", float(grid_s[i]), (nan, nan),
                        float(td_i), nan, float(c_i), float(pct[i]), without,
                        tuple(float(g) for g in grid_s), tuple(float(p) for p in pct),
                        np.full((2 + ne, 2 + ne), np.nan), tuple(float(v) for v in e_i))
    Td, Tm, off = (float(v) for v in fr.x[:3])
    sd_td, sd_tm = float(fr.std[0]), float(fr.std[1])
    joint_pct = fit_percent(yr, yr - fr.residuals)
    ci = (Tm - Z95 * sd_tm, Tm + Z95 * sd_tm)
    gain = joint_pct - without
    checks = [(True, f"the profile's best lag is {1e3 * grid_s[i]:.0f} ms (interior)"),
              (bool(np.isfinite(ci[0]) and ci[0] > 0 and Tm < 0.999 * T_hi),
               f"T_m {1e3 * Tm:.1f} ms [{1e3 * ci[0]:.1f} .. {1e3 * ci[1]:.1f}]"),
              (bool(np.isfinite(gain) and gain >= MIN_GAIN_PERCENT),
               f"fit {joint_pct:.1f} % against {without:.1f} % without a lag")]
    ok = all(c for c, _ in checks)
    failed = [w for c, w in checks if not c]
    why = "; ".join(w for _, w in checks) + (f" (rejected: {'; '.join(failed)})" if failed else "")
    return JointLag(ok, why, Tm, ci, Td, sd_td, off, joint_pct, without, tuple(float(g) for g in grid_s),
                    tuple(float(p) for p in pct), _reordered(np.asarray(fr.cov)),
                    tuple(float(v) for v in fr.x[3:]))


def _reordered(cov: np.ndarray) -> np.ndarray:
    """The joint fit's covariance of ``(T_d, T_m, c, *extra)`` as that of
    ``(T_d, T_m, *extra)`` (the offset left out)."""
    keep = [0, 1, *range(3, cov.shape[0])]
    return cov[np.ix_(keep, keep)]
