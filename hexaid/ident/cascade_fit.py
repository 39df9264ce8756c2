"""One axis through the autopilot's own cascade: the control effectiveness, the delays.

With the loop read from the log's parameters (:mod:`hexaid.ident.autopilot`), the
nominal model of an axis is the cascade of :mod:`hexaid.core.cascade` with one unknown,
the control effectiveness ``b`` [rad/s² per unit normalised torque].  It is fitted by
output error with the delay and an offset,

    ``y(t) = M(b) e^{-s T_d} u(t) + c``,

on the attitude loop (``u = φ_d``, ``y = φ``, ``M`` the angle loop) or the rate loop
(``u = ω_sp``, ``y = ω`` the gyro, ``M`` the rate loop); then T_n, T_p and T_d
(eq. 25) follow as for any channel (:func:`hexaid.ident.delays.channel_delays`), with b's
uncertainty propagated onto T_n.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hexaid.core.cascade import cascade_coeffs, rate_loop_coeffs
from hexaid.ident.delays import ChannelDelays, channel_delays
from hexaid.ident.fit import COARSE_S, Z95, coarse_starts, fit_percent, output_error_fit
from hexaid.ident.lti import packed_residuals
from hexaid.ident.ranges import range_indices
from hexaid.ident.rotor_joint import JointLag, first_order_lag, joint_rotor_lag
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals
from hexaid.io.vehicle import ModelTF

__all__ = ["CascadeAxis", "fit_cascade_axis", "fit_cascade_joint_lag", "B_BOUNDS"]

#: search bounds of the control effectiveness [rad/s² per unit torque]
B_BOUNDS = (1.0, 1e4)


@dataclass(frozen=True)
class CascadeAxis:
    """The result for one axis and loop.

    Attributes
    ----------
    delays : ChannelDelays
        With ``loop`` set (``"attitude"`` or ``"rate"``).
    effectiveness_radps2 : float [rad/s² per unit torque]
    effectiveness_ci95 : (float, float)
    model : ModelTF
        The angle loop (angle setpoint -> angle) with this effectiveness.
    at_bound : bool
        The effectiveness sits at a bound of its search.
    nominal : (ndarray, ndarray)
        ``(num, den)`` of the loop the delays were found with (the ``kind`` loop, through
        the rotor lag when one was given).
    rotor_lag : bool
        The torque path holds the rotor lag (``model`` never does: it is the replay's
        Λ_n, whose relative degree the Q-filter must cover).
    """

    delays: ChannelDelays
    effectiveness_radps2: float
    effectiveness_ci95: tuple[float, float]
    model: ModelTF
    at_bound: bool
    nominal: tuple = ()
    rotor_lag: bool = False

    def to_dict(self) -> dict:
        return {"effectiveness_radps2": self.effectiveness_radps2,
                "effectiveness_ci95": list(self.effectiveness_ci95),
                "effectiveness_at_bound": self.at_bound, "loop": self.delays.loop,
                "rotor_lag": self.rotor_lag}


def fit_cascade_axis(sig: IdentSignals, segs: Segments, axis: str, loop, kind: str,
                     rate_hz: float, max_lag_s: float = 1.0, tn_sigma_factory=None,
                     rotor: tuple | None = None) -> CascadeAxis:
    """Fit the effectiveness and the delays of ``axis`` on the ``kind`` loop.

    Parameters
    ----------
    sig : IdentSignals
    segs : Segments
    axis : {"roll", "pitch"}
    loop : hexaid.ident.autopilot.RateLoop
    kind : {"attitude", "rate"}
    rate_hz : float [Hz]
        Slower log rate of the command and the response.
    max_lag_s : float [s]
    tn_sigma_factory : callable, optional
        ``(names, values, cov, tf_of) -> sigma(tn)`` (see :mod:`hexaid.ident.identification`).
    rotor : (ndarray, ndarray), optional
        A rotor lag in the torque path (:func:`hexaid.core.models.rotor_lag_coeffs`).
    """
    channel = axis if kind == "attitude" else f"{axis}_rate"
    loop_of = cascade_coeffs if kind == "attitude" else rate_loop_coeffs

    def build(loop_, b_):
        return loop_of(loop_, b_, rotor)
    u, y = sig.command(channel), sig.response(channel)
    fs = sig.fs_hz

    def model(x):
        num, den = build(loop, x[0])
        return num, den, x[1], 1.0, x[2]

    def make_fun(ranges=None):
        fun, _, lengths = packed_residuals(u, y, fs, segs.runs, ranges, model)
        return fun, lengths

    idx = range_indices(segs.ranges)
    yscale = float(np.std(y[idx])) or 1.0
    lo = [B_BOUNDS[0], 0.0, -np.inf]
    hi = [B_BOUNDS[1], 0.5, np.inf]
    scale = [50.0, 0.02, 0.1 * yscale]
    fun, yr, lengths = packed_residuals(u, y, fs, segs.runs, None, model)
    # the start: the best of a grid of effectiveness and delay (one simulation each), then
    # one least-squares run from it (polished on all the data)
    grid = [[b0, d0, float(np.median(y[idx] - u[idx]))]
            for b0 in np.geomspace(10.0, 5000.0, 10) for d0 in (0.01, 0.04, 0.1)]
    costs = []
    for x in grid:
        try:
            with np.errstate(all="ignore"):
                r = fun(np.asarray(x))
                c = float(r @ r)
            costs.append(c if np.isfinite(c) else np.inf)
        except (ValueError, np.linalg.LinAlgError):
            costs.append(np.inf)
    starts = [grid[int(np.argmin(costs))]]
    starts = coarse_starts(make_fun, starts, lo, hi, scale, segs.ranges, int(COARSE_S * fs))
    with np.errstate(over="ignore", invalid="ignore"):
        fr = output_error_fit(fun, starts, lo, hi, scale, lengths, max_nfev=100)
    b, Td, off = (float(v) for v in fr.x)
    sd_b = float(fr.std[0])
    num, den = build(loop, b)
    sigma = None
    if tn_sigma_factory is not None:
        sigma = tn_sigma_factory(("b",), [b], fr.cov[:1, :1], lambda v: build(loop, v[0]))
    direct = (Td, float(fr.std[1]), fit_percent(yr, yr - fr.residuals), off)
    return _cascade_axis(sig, segs, axis, kind, loop, b, sd_b, (num, den), direct, sigma,
                         rate_hz, max_lag_s, "", rotor is not None)


def _cascade_axis(sig: IdentSignals, segs: Segments, axis: str, kind: str, loop, b: float,
                  sd_b: float, coeffs, direct: tuple, sigma, rate_hz: float, max_lag_s: float,
                  lag_note: str, through_rotor: bool) -> CascadeAxis:
    """The :class:`CascadeAxis` of a fitted effectiveness ``b`` [rad/s² per unit torque]
    (σ ``sd_b``): the delays of the identified loop ``coeffs`` = (num, den) with the direct
    fit's ``direct`` = (T_d, σ, fit %, offset), and the replay's model, the cascade at
    ``b`` without the rotor lag; ``lag_note`` is added to its source."""
    num, den = coeffs
    channel = axis if kind == "attitude" else f"{axis}_rate"
    cd = channel_delays(channel, sig, segs, num, den, direct=direct, T_n_sigma=sigma,
                        rate_hz=rate_hz, max_lag_s=max_lag_s)
    cd = dataclasses.replace(cd, channel=axis, loop=kind)
    an, ad = cascade_coeffs(loop, b)
    at_bound = bool(b <= B_BOUNDS[0] * 1.001 or b >= B_BOUNDS[1] * 0.999)
    src = (f"log parameters ({loop.autopilot.upper() if loop.autopilot == 'px4' else 'ArduCopter'} "
           f"{', '.join(sorted(loop.params))}); effectiveness {b:.4g} rad/s^2 per unit torque "
           f"fitted on the {kind} loop{lag_note}")
    mt = ModelTF(tuple(float(v) for v in an), tuple(float(v) for v in ad), src, loop.structure)
    return CascadeAxis(cd, b, (b - Z95 * sd_b, b + Z95 * sd_b), mt, at_bound,
                       (np.asarray(num), np.asarray(den)), through_rotor)


def fit_cascade_joint_lag(sig: IdentSignals, segs: Segments, axis: str, loop, kind: str,
                          rate_hz: float, plain: CascadeAxis, max_lag_s: float = 1.0,
                          tn_sigma_factory=None) -> tuple[CascadeAxis | None, JointLag]:
    """The ``kind`` loop of ``axis`` through a first-order rotor lag located by its own
    response (:func:`hexaid.ident.rotor_joint.joint_rotor_lag`, the effectiveness fitted
    with the lag and the delay), for when the thrust fit does not determine the lag.

    Parameters
    ----------
    plain : CascadeAxis
        The loop's fit without a rotor lag (its effectiveness and delay start the profile).
    Others as :func:`fit_cascade_axis`.

    Returns
    -------
    fit : CascadeAxis or None
        The loop through the lag when the joint fit is accepted, else None; T_n's interval
        holds the effectiveness's and the lag's uncertainty.
    joint : JointLag
    """
    channel = axis if kind == "attitude" else f"{axis}_rate"
    loop_of = cascade_coeffs if kind == "attitude" else rate_loop_coeffs
    jl = joint_rotor_lag(sig, segs, channel, lambda r, b: loop_of(loop, b, r),
                         plain.delays.T_d_direct_s,
                         extra=([plain.effectiveness_radps2], [B_BOUNDS[0]], [B_BOUNDS[1]], [50.0]))
    if not jl.accepted:
        return None, jl
    b = float(jl.extra[0])
    rotor = jl.rotor
    num, den = loop_of(loop, b, rotor)
    sigma = None
    if tn_sigma_factory is not None:
        # (T_m, b) from the joint fit's covariance of (T_d, T_m, b)
        sigma = tn_sigma_factory(("T_m", "b"), [jl.T_m_s, b], jl.cov[1:, 1:],
                                 lambda v: loop_of(loop, v[1], first_order_lag(v[0])))
    sd_b = float(np.sqrt(jl.cov[2, 2])) if np.isfinite(jl.cov[2, 2]) else float("nan")
    return _cascade_axis(sig, segs, axis, kind, loop, b, sd_b, (num, den),
                         (jl.T_d_s, jl.T_d_sigma_s, jl.fit_percent, jl.offset), sigma, rate_hz,
                         max_lag_s, f" with a rotor lag of {1e3 * jl.T_m_s:.0f} ms", True), jl
