"""``identify(flight, vehicle)``: thrust model (K, T_th, ζ) and delays T_n, T_p, T_d per channel.

Steps: the three channels on one grid (:mod:`~hexaid.ident.signals`), in-air excited
segments (:mod:`~hexaid.ident.segments`), the thrust model by output error
(:mod:`~hexaid.ident.thrust`), the attitude model from the vehicle file or fitted
(:mod:`~hexaid.ident.attitude`), then the delays of each channel
(:mod:`~hexaid.ident.delays`).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, Sequence

import numpy as np

from hexaid.core.models import rotor_lag_coeffs
from hexaid.core.pid import PID
from hexaid.core.rotations import wrap_angle
from hexaid.errors import HexaidError, InputError, notice, prefixed
from hexaid.ident.attitude import ATTITUDE_AXES, AttitudeModel, attitude_tf, fit_attitude_gains, gains_ci
from hexaid.ident.autopilot import read_autopilot
from hexaid.ident.cascade_fit import fit_cascade_axis, fit_cascade_joint_lag
from hexaid.ident.coupling import (
    BODY_FRAME_RULE,
    COUPLING_RULE,
    body_frame_response,
    body_frame_terms,
    coupling_response,
    coupling_terms,
    decoupled,
)
from hexaid.ident.delays import ChannelDelays, channel_delays, unavailable
from hexaid.ident.drift import gain_trend, torque_scale
from hexaid.ident.estimator_lag import estimator_lag, less_estimator_lag
from hexaid.ident.lti import simulate_runs
from hexaid.ident.model_error import (
    body_frame_term,
    lag_shape_term,
    rotor_lag_term,
    torque_gain_term,
    with_components,
)
from hexaid.ident.ranges import range_indices
from hexaid.ident.reliability import MIN_FIT_PERCENT, judge_channel, judge_thrust, structure_misses
from hexaid.ident.result import Identification, Trace, vehicle_thrust_scale_n
from hexaid.ident.rotor_joint import JOINT_RULE, JointLag, first_order_lag, joint_rotor_lag
from hexaid.ident.segments import SegmentOptions, Segments, in_air_mask, select_segments
from hexaid.ident.signals import IdentSignals, prepare_signals
from hexaid.ident.thrust import thrust_tf
from hexaid.ident.thrust_fit import THRUST_LAG_BOUNDS, fit_thrust
from hexaid.io.flight import Flight
from hexaid.io.rates import MIN_RATE_HZ, rate_warnings
from hexaid.io.vehicle import Vehicle
from hexaid.parallel import deferred, run_tasks

__all__ = ["identify"]

#: a delay interval wider than this (half-width) [s] is reported as poorly determined
WIDE_CI_S = 0.02


def _tn_sigma_factory(names: Sequence[str], values: Sequence[float], cov: np.ndarray,
                      tf_of, rel_step: float = 0.05, bounds: Sequence[tuple[float, float]] | None = None):
    """``tn -> σ(T_n)`` [s] from the parameters' covariance ``cov``.

    Without ``bounds``: ``gᵀ cov g``, ``g`` T_n's gradient by central differences of
    ``rel_step`` of each value.  With ``bounds`` (each parameter's ``(lo, hi)``, those of
    its fit): T_n is evaluated at the ends of the covariance's principal axes,
    ``x ± √λᵢ vᵢ`` (clipped to the bounds), and ``σ² = Σᵢ ((T_n(x + √λᵢ vᵢ) - T_n(x -
    √λᵢ vᵢ)) / 2)²``: the same as the gradient when T_n is linear over the parameters'
    uncertainty, and T_n's actual change over it when that uncertainty is of the order of
    the values (the thrust model's T_th and ζ out of its class, where one trades for the
    other along a ridge of the fit, or a fit at a bound, where the local gradient says
    little about T_n one σ away).  An axis whose end gives no T_n falls back to the
    gradient."""
    def gradient(tn, i) -> float:
        v = values[i]
        h = rel_step * abs(v) if v else rel_step
        vp, vm = list(values), list(values)
        vp[i], vm[i] = v + h, max(v - h, 1e-9)
        return (tn(*tf_of(vp)) - tn(*tf_of(vm))) / (vp[i] - vm[i])

    def sigma(tn) -> float:
        c = np.asarray(cov, dtype=np.float64)
        if bounds is not None and np.all(np.isfinite(c)):
            lam, vec = np.linalg.eigh(0.5 * (c + c.T))
            x = np.asarray(values, dtype=np.float64)
            lo = np.array([b[0] for b in bounds])
            hi = np.array([b[1] for b in bounds])
            var = 0.0
            for k in range(lam.size):
                if not lam[k] > 0:
                    continue
                step = np.sqrt(lam[k]) * vec[:, k]
                ends = [tn(*tf_of(list(np.clip(x + sgn * step, lo, hi)))) for sgn in (1.0, -1.0)]
                d = 0.5 * (ends[0] - ends[1])
                if not np.isfinite(d):
                    d = float(np.asarray([gradient(tn, i) for i in range(x.size)]) @ step)
                var += d * d
        else:
            g = np.asarray([gradient(tn, i) for i in range(len(values))])
            var = float(g @ c @ g)
        return float(np.sqrt(var)) if np.isfinite(var) and var > 0 else 0.0
    return sigma


def _trace(channel: str, sig: IdentSignals, segs: Segments, num, den, K: float, delay: float,
           offset: float, units: str) -> Trace:
    u = sig.command(channel, K)
    nominal = simulate_runs(num, den, u, sig.fs_hz, [(0, u.size, [])]) + offset
    pred = simulate_runs(num, den, u, sig.fs_hz, segs.runs, max(delay, 0.0)) + offset
    return Trace(channel, sig.t_s, u, nominal, pred, sig.response(channel), segs.ranges, units,
                 offset=float(offset))


def identify(flight: Flight, vehicle: Vehicle | None,
             intervals: Sequence[tuple[float, float]] | None = None, *,
             holdout_fraction: float = 0.2, max_lag_s: float = 1.0,
             segment_options: SegmentOptions | None = None,
             start: dict | None = None, traces: bool = True) -> Identification:
    """Identify the thrust model and the delays of a flight (pure function).

    Parameters
    ----------
    flight : Flight
        Needs ``thrust_sp`` and ``accel``; ``attitude`` and ``attitude_sp`` for the roll
        and pitch delays (without them those channels are NaN, with a warning).
    vehicle : Vehicle or None
        Mass [kg] (for ``u4 = -m f_z``, eq. 9; without it everything is per unit mass:
        ``K_mps2``, the delays, ``u4 / m``), inertia [kg m²], attitude PID gains
        (eq. 14; fitted from the data when absent), thrust PID (eq. 15; open-loop P2DU
        model when absent).  None: a blank vehicle (no mass, no gains).
    intervals : sequence of (t0, t1) [s], optional
        Segments to use instead of the automatic in-air/excitation selection.
    holdout_fraction : float
        Share of the chosen samples held out for the thrust model's validation fit %.
    max_lag_s : float [s]
        Largest lag searched by the cross-correlations.
    segment_options : SegmentOptions, optional
    start : dict, optional
        Starting values of the fits instead of the defaults: ``T_th`` [s] and ``zeta`` of
        the thrust model, ``T_d`` = ``{"roll": s, "pitch": s, "thrust": s}`` of the delay
        fits (any may be missing).
    traces : bool
        False: no :attr:`Identification.traces` (the fits' time series on the whole grid,
        for :mod:`hexaid.ident.plots`; about 100 MB on an hour's flight), for a caller that
        only reads the values.

    Returns
    -------
    Identification

    Raises
    ------
    MissingSignalError
        The log lacks the thrust setpoint or the IMU.
    InputError
        Bad intervals, or no usable in-air data; a fit that fails numerically (a singular
        matrix, a non-finite value) names what the data lack.  A ``ValueError`` inside a fit
        on a flight whose commands and response do vary is a bug and propagates.

    Examples
    --------
    >>> from hexaid.io import read_flight, Vehicle          # doctest: +SKIP
    >>> ident = identify(read_flight("flight.ulg"), Vehicle.load("vehicle.toml"))  # doctest: +SKIP
    >>> ident.channels["roll"].T_d_s, ident.thrust.K           # doctest: +SKIP
    """
    path = str(flight.path) if flight.path else None
    try:
        return _identify(flight, vehicle, intervals, holdout_fraction, max_lag_s,
                         segment_options, path, start or {}, traces)
    except HexaidError:
        raise
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
        from hexaid.ident.excitation import degenerate_fit_message, excitation_problems

        # A singular matrix or a non-finite value on data that vary is degenerate data (too
        # few independent samples); another ValueError (LinAlgError is one) on data that
        # vary is a bug, not bad input.
        numerical = isinstance(exc, (np.linalg.LinAlgError, FloatingPointError))
        if not numerical and not excitation_problems(flight):
            raise
        raise InputError(degenerate_fit_message(flight), path=path) from exc  # never "Singular matrix"


def _identify(flight: Flight, vehicle: Vehicle | None, intervals, holdout_fraction: float,
              max_lag_s: float, segment_options: SegmentOptions | None,
              path: str | None, start: dict, with_traces: bool = True) -> Identification:
    vehicle = vehicle if vehicle is not None else Vehicle()
    warnings: list[str] = list(rate_warnings(flight))
    loops = read_autopilot(flight.params)
    # the yaw only where an axis goes through the autopilot's cascade (no gains or model filed)
    cascade = any(vehicle.attitude_pid.get(ax) is None and ax not in vehicle.attitude_models
                  for ax in loops)
    sig = prepare_signals(flight, vehicle.mass_kg, yaw=cascade)
    # the vehicle's thrust scale in the units of the measured thrust (N, or m/s² per unit mass)
    scale = vehicle.thrust_scale_n if sig.mass_known else vehicle.thrust_scale_mps2
    segs = select_segments(sig, intervals, segment_options, scale, path)
    warnings += segs.notes
    opts = segment_options or SegmentOptions()

    # ---- thrust model ------------------------------------------------------------------
    td0 = start.get("T_d", {})
    thrust, thrust_warnings = _thrust_model(sig, segs, vehicle, scale, holdout_fraction, path,
                                            start, opts)
    warnings += thrust_warnings
    rate_sp = sig.rates_hz.get("thrust_sp", sig.fs_hz)

    # ---- attitude model and delays: given the thrust model, each axis and the thrust delays
    # are independent: the first axis here, the rest beside it (hexaid.parallel: the same
    # values and warnings, in the same order, as one after the other)
    inertia = {"roll": vehicle.inertia_kg_m2[0], "pitch": vehicle.inertia_kg_m2[1]}
    if not sig.has_attitude:
        warnings.append(notice("no-attitude", "no attitude or attitude setpoint in the log: roll "
                               "and pitch attitude delays are not identified"
                               + (" (the rate loop is)" if sig.has_rates and loops else "")))
    rate_att = min(sig.rates_hz.get("attitude_sp", sig.fs_hz), sig.rates_hz.get("attitude", sig.fs_hz))
    rate_rate = min(sig.rates_hz.get("rates_sp", sig.fs_hz), sig.rates_hz.get("gyro", sig.fs_hz))
    # the torques come from the same motors as the thrust: the identified rotor lag is in
    # the torque path too (docs/method.md, "The rotor lag in the attitude model")
    span = (_flight_span(sig, segs, opts) if sig.hover_thrust is not None and sig.has_attitude
            and any(vehicle.attitude_pid.get(ax) is not None for ax in ATTITUDE_AXES) else None)
    ctx = _AxisContext(sig, segs, vehicle, loops, inertia, _attitude_rotor_lag(thrust, rate_sp),
                       rate_att, rate_rate, max_lag_s, opts, td0, thrust, with_traces, span)
    axes = list(ATTITUDE_AXES)
    # the attitude estimate's lag (it needs no model) with the first axis, which is the
    # shorter share (on the 60-minute benchmark flight 1.5 + 0.3 CPU-s against 1.7 + 0.2 for
    # the second axis and the thrust delays); its warnings (and an exception) come after
    # the others', where the serial order has them (hexaid.parallel.deferred)
    (first, lag), (others, thrust_cd) = run_tasks([
        lambda: (_attitude_axis(axes[0], ctx), deferred(lambda: _estimator_lag(flight, sig, segs))),
        lambda: ([_attitude_axis(ax, ctx) for ax in axes[1:]],
                 _thrust_delays(sig, segs, thrust, max_lag_s, with_traces))])
    pids: dict = {}
    fitted: dict[str, bool] = {}
    gci: dict = {}
    sources: dict[str, str] = {}
    channels: dict[str, ChannelDelays] = {}
    traces: dict[str, Trace] = {}
    models: dict = {}
    details: dict = {}
    other_loops: dict[str, ChannelDelays] = {}
    for ax, res in zip(axes, [first, *others]):
        pids[ax], fitted[ax] = res.pid, res.fitted
        for store, value in ((gci, res.gci), (sources, res.source), (models, res.model),
                             (details, res.details), (other_loops, res.other_loop)):
            if value is not None:
                store[ax] = value
        channels[ax] = body_frame_term(rotor_lag_term(res.delays, res.details or {}), res.details or {})
        if res.trace is not None:
            traces[ax] = res.trace
        warnings += res.warnings
    att_model = AttitudeModel(pids, inertia, fitted, gci,
                              source=" / ".join(dict.fromkeys(
                                  v.split(" (")[0].split(";")[0] for v in sources.values())) or "none",
                              sources=sources, models=models, details=details)
    channels["thrust"], thrust_trace = thrust_cd
    if thrust_trace is not None:
        traces["thrust"] = thrust_trace
    channels, other_loops = _less_estimator_lag(lag(), channels, other_loops)
    warnings += _delay_warnings(channels, segs, opts)
    channels = {name: _judged(c, opts, details.get(name, {})) for name, c in channels.items()}
    other_loops = {k: _judged(c, opts, {}) for k, c in other_loops.items()}
    channels["thrust"] = _with_thrust_structure(channels["thrust"], thrust)
    return Identification(
        thrust=thrust, channels={k: channels[k] for k in ("roll", "pitch", "thrust")},
        segments=list(segs.intervals_s), selection=segs, attitude_model=att_model,
        warnings=warnings, grid_rate_hz=sig.fs_hz,
        mass_kg=sig.mass_kg if sig.mass_known else None,
        log=flight.path, traces=traces, other_loops=other_loops)


def _estimator_lag(flight: Flight, sig: IdentSignals, segs: Segments):
    """The logged attitude estimate's lag behind the vehicle
    (:func:`hexaid.ident.estimator_lag.estimator_lag`), or None without an attitude."""
    return estimator_lag(flight, sig, segs) if sig.has_attitude else None


def _less_estimator_lag(lag, channels: dict, other_loops: dict) -> tuple[dict, dict]:
    """The attitude loops' delays against the vehicle's attitude rather than the logged
    estimate, where the log measures the estimate's lag behind the gyro (``lag``, from
    :func:`_estimator_lag`; :mod:`hexaid.ident.estimator_lag`; docs/method.md, "The
    attitude estimate's lag")."""
    channels = {k: with_components(c) for k, c in channels.items()}
    other_loops = {k: with_components(c) for k, c in other_loops.items()}
    if lag is None:
        return channels, other_loops
    return ({k: less_estimator_lag(c, lag) for k, c in channels.items()},
            {k: less_estimator_lag(c, lag) for k, c in other_loops.items()})


def _thrust_model(sig: IdentSignals, segs: Segments, vehicle: Vehicle, scale: float | None,
                  holdout_fraction: float, path: str | None, start: dict,
                  opts: SegmentOptions) -> tuple:
    """The thrust model fitted (eq. 15), judged, with its K trend, and the warnings about
    it: gain against g / hover thrust, a poor fit, segments left out, a drifting gain."""
    td0 = start.get("T_d", {})
    warnings: list[str] = []
    thrust_start = {k: v for k, v in (("T_th", start.get("T_th")), ("zeta", start.get("zeta")),
                                      ("T_d", td0.get("thrust"))) if v is not None}
    thrust, _ = fit_thrust(sig, segs, vehicle.thrust_pid, scale, holdout_fraction, path,
                           start=thrust_start or None)
    rate_sp = sig.rates_hz.get("thrust_sp", sig.fs_hz)
    ok, why = judge_thrust(thrust, rate_sp, segs.excitation.get("thrust", float("nan")),
                           opts.min_std["thrust"])
    thrust = dataclasses.replace(thrust, reliable=ok, why=why)
    if thrust.K_hover_mps2 is not None and abs(thrust.K_mps2 / thrust.K_hover_mps2 - 1) > 0.05:
        warnings.append(notice("thrust-gain-mismatch",
                               f"thrust gain K_mps2 = {thrust.K_mps2:.2f} m/s² differs by "
                               f"{100 * (thrust.K_mps2 / thrust.K_hover_mps2 - 1):+.0f} % from g / hover "
                               f"thrust = {thrust.K_hover_mps2:.2f} m/s² ({thrust.hover_source} "
                               f"{thrust.hover_thrust:.3f})", channel="thrust"))
    if np.isfinite(thrust.fit_percent) and thrust.fit_percent < 50:
        warnings.append(notice("thrust-fit-poor", f"thrust model fits the measured thrust poorly "
                               f"({thrust.fit_percent:.0f} %)", channel="thrust"))
    if thrust.pid_fitted or structure_misses(thrust):
        text = (f"thrust: no thrust PID in the vehicle file, and the open-loop rotor lag left "
                f"{100 * thrust.open_loop_r2:.0f} % of its residual a response to the setpoint: "
                f"eq. 15 fitted with the PID free (P {thrust.pid.P:.3g}, I {thrust.pid.I:.3g} 1/s)"
                if thrust.pid_fitted else "thrust: " + structure_misses(thrust))
        warnings.append(notice("thrust-structure", text, channel="thrust"))
    if thrust.excluded_s:
        span = sum(b - a for a, b in thrust.excluded_s)
        where = ", ".join(f"{a:.0f}-{b:.0f} s" for a, b in thrust.excluded_s[:4])
        more = f" and {len(thrust.excluded_s) - 4} more" if len(thrust.excluded_s) > 4 else ""
        warnings.append(notice("external-force-left-out",
                               f"thrust: {span:.0f} s of the segments left out of the thrust fit "
                               f"({where}{more}): the measured thrust there departs from the model "
                               "by over 3x the typical residual (an external force such as a tether "
                               "pull or contact enters u4 = -m f_z)", channel="thrust",
                               seconds=thrust.excluded_s[0][0]))
    trend = gain_trend(sig.t_s, sig.thrust_sp, sig.u4_n, sig.fs_hz, segs.runs,
                       list(thrust.ranges), *thrust.tf(), thrust.T_d_s, thrust.offset_n)
    if trend is not None:
        thrust = dataclasses.replace(thrust, K_trend=trend.to_dict())
        if not trend.stationary:
            warnings.append(notice(
                "thrust-gain-drift", f"thrust: the thrust per unit command is not stationary: K drifts by "
                f"{trend.change_percent:+.1f} % over the flight ({trend.K_start:.4g} -> "
                f"{trend.K_end:.4g}; slope 95 % interval {trend.slope_ci95[0]:.3g} to "
                f"{trend.slope_ci95[1]:.3g} per s), e.g. battery sag: the single K and its interval "
                f"assume a constant gain and do not hold", channel="thrust"))
    if vehicle_thrust_scale_n(thrust) != float(thrust.K):
        warnings.append(notice("thrust-scale-from-hover",
                               f"the vehicle file's thrust scale is taken from g / hover thrust "
                               f"({thrust.K_hover_mps2:.2f} m/s²), not from the poorly supported fit"))

    return thrust, warnings


def _judged(c: ChannelDelays, opts: SegmentOptions, details: dict) -> ChannelDelays:
    """``c`` with ``reliable`` and ``why`` (:func:`_judge`; never reliable when the control
    effectiveness of its cascade is at a bound of its search, or when its axis's loops
    disagree, :func:`_choose_loop`)."""
    ok, why = _judge(c, opts)
    choice = details.get("loop_choice", {})
    if choice.get("consistent") is False:
        ok, why = False, choice["disagreement"] + ("" if ok else "; " + why)
    if ok and c.loop == "rate" and "attitude" in choice:
        why += ("; the rate loop (the attitude loop is not reliable): the delay after the rate "
                "setpoint only, a lower bound of the attitude channel's")
    if details.get("effectiveness_at_bound"):
        b = details["effectiveness_radps2"]
        reason = (f"the control effectiveness {b:.3g} rad/s^2 per unit torque is at a bound "
                  "of its search (the cascade read from the parameters does not explain "
                  "the response)")
        ok, why = False, reason + ("" if ok else "; " + why)
    return dataclasses.replace(c, reliable=ok, why=why)


def _with_thrust_structure(c: ChannelDelays, thrust) -> ChannelDelays:
    """The thrust channel ``c``, never reliable when the thrust model, its nominal model,
    misses part of the thrust path (:func:`~hexaid.ident.reliability.structure_misses`: the
    delay of eq. 25 and of the direct fit then stand in for the missing dynamics)."""
    miss = structure_misses(thrust)
    if not miss:
        return c
    why = "its nominal model, the thrust model: " + miss + ("" if c.reliable else "; " + c.why)
    return dataclasses.replace(c, reliable=False, why=why)


class _AxisContext(NamedTuple):
    """What every attitude axis's identification reads (:func:`_attitude_axis`)."""

    sig: IdentSignals
    segs: Segments
    vehicle: Vehicle
    loops: dict
    inertia: dict
    rotor: tuple | None
    rate_att: float
    rate_rate: float
    max_lag_s: float
    opts: SegmentOptions
    td0: dict
    thrust: object
    traces: bool = True
    #: :func:`_flight_span` when an axis needs it (a hover estimate and an angle PID), made
    #: once for both axes; None: made by the axis if needed
    flight_span: list | None = None


@dataclasses.dataclass
class _AxisResult:
    """One attitude axis's share of the identification (None: the axis sets no entry)."""

    pid: PID | None
    fitted: bool
    delays: ChannelDelays
    warnings: list = dataclasses.field(default_factory=list)
    gci: dict | None = None
    source: str | None = None
    model: object = None
    details: dict | None = None
    other_loop: ChannelDelays | None = None
    trace: Trace | None = None


def _cascade_axis(ax: str, c: _AxisContext, loop, pid: PID | None) -> _AxisResult:
    """The axis ``ax`` through the autopilot's cascade ``loop`` read from the log: its
    effectiveness fitted on the attitude loop and on the rate loop (where the log has
    them), with and without the rotor lag (the thrust model's, or when the thrust fit does
    not determine it, on the attitude loop, one fitted from the attitude response:
    :func:`hexaid.ident.cascade_fit.fit_cascade_joint_lag`); the loop is chosen by
    :func:`_choose_loop`."""
    sig, segs, thrust, rotor = c.sig, c.segs, c.thrust, c.rotor
    cands, plain, fits, joints = {}, {}, {}, {}
    frame = None
    for kind, ok, rate in (("attitude", sig.has_attitude, c.rate_att),
                           ("rate", sig.has_rates, c.rate_rate)):
        if ok:
            sig_k = sig
            if kind == "attitude":
                sig_k, frame = _in_body_frame(sig, segs, ax, loop, rate, c.max_lag_s)
            fits[kind] = [fit_cascade_axis(sig_k, segs, ax, loop, kind, rate, c.max_lag_s,
                                           _tn_sigma_factory, rotor=r)
                          for r in ((None, rotor) if rotor is not None else (None,))]
            plain[kind] = fits[kind][0]
            if rotor is None and kind == "attitude":
                # the thrust fit does not determine the lag: the attitude response may
                fit_j, joints[kind] = fit_cascade_joint_lag(sig_k, segs, ax, loop, kind, rate, plain[kind],
                                                            c.max_lag_s, _tn_sigma_factory)
                if fit_j is not None:
                    fits[kind].append(fit_j)
            cands[kind] = max(fits[kind], key=lambda f: _fit_or_nan(f.delays))
    if frame is not None and frame["taken_out"]:
        frame["T_d_shift_s"] = float(plain["attitude"].delays.T_d_direct_s - frame["first_fit"]["T_d"])
    best, choice = _choose_loop(cands, fits, c.opts)
    other = next((f.delays for f in cands.values() if f is not best), None)
    cd = best.delays
    # the replay's Λ_n: the cascade without the rotor lag (its relative degree
    # stays within the Q-filter's), with the effectiveness fitted without it
    model = plain[cd.loop].model
    warns = [prefixed(f"{ax}: ", n) for n in loop.notes]
    if best.at_bound:
        warns.append(notice("fit-at-bound", f"{ax}: the control effectiveness "
                            f"{best.effectiveness_radps2:.3g} rad/s^2 is at a bound of its "
                            "search", channel=ax))
    if choice.get("consistent") is False:
        warns.append(notice("loops-disagree", f"{ax}: {choice['disagreement']}", channel=ax))
    if frame is not None and not frame["taken_out"] and cd.loop == "attitude":
        warns.append(notice("other-axes-motion", (
            f"{ax}: the yaw tracks its setpoint to {frame['yaw_error_rms_rad']:.2f} rad rms, beyond the "
            f"{MAX_YAW_ERROR_RAD:g} rad within which the autopilot's body-frame attitude error is taken "
            "out of the Euler angle to first order: not taken out, and T_d may be biased by the other "
            "axes' motion"), channel=ax))
    elif frame is not None and cd.loop == "attitude":
        lo, hi = cd.ci95["T_d"]
        shift = frame["T_d_shift_s"]
        if abs(shift) > 0.5 * (hi - lo):
            warns.append(notice("other-axes-motion", (
                f"{ax}: the other axes' motion moved T_d by {1e3 * shift:+.1f} ms through the "
                f"autopilot's body-frame loop (more than its interval's half-width, "
                f"{0.5e3 * (hi - lo):.1f} ms): what is not modelled of it may bias T_d as much; "
                "the interval is widened by it"), channel=ax))
    ch = ax if cd.loop == "attitude" else f"{ax}_rate"
    num, den = best.nominal
    return _AxisResult(
        pid, False, cd, warns, source=model.source + (
            "" if not best.rotor_lag else ROTOR_NOTE if cd.loop not in joints
            else JOINT_NOTE.format(1e3 * joints[cd.loop].T_m_s, JOINT_WHY[False]))
        + (BODY_FRAME_NOTE if cd.loop == "attitude" and frame is not None and frame["taken_out"] else ""),
        model=model, other_loop=other,
        details={**loop.to_dict(), **best.to_dict(), "loops_tried": list(cands),
                 "loop_choice": choice,
                 **({"body_frame": frame} if frame is not None else {}),
                 **_rotor_details(best.rotor_lag, plain[cd.loop].delays, cd, thrust,
                                  joints.get(cd.loop), rotor is not None)},
        trace=_trace(ch, sig, segs, np.asarray(num), np.asarray(den), 1.0, cd.T_d_direct_s,
                     cd.offset, cd.offset_unit) if c.traces else None)


#: [rad] rms yaw tracking error over the segments above which the body-frame terms (first
#: order in the attitude error) are not taken out
MAX_YAW_ERROR_RAD = 0.1


def _in_body_frame(sig: IdentSignals, segs: Segments, ax: str, loop, rate_hz: float,
                   max_lag_s: float) -> tuple[IdentSignals, dict | None]:
    """``sig`` with the measured angle of ``ax`` less what the cascade's body-frame attitude
    loop adds to its Euler model (:func:`hexaid.ident.coupling.body_frame_response`, made
    with the effectiveness and delay of a first fit of the attitude loop without it), and
    what was taken out (None, and ``sig`` itself, when the log has no yaw).  Nothing is taken
    out (``taken_out`` False) when the yaw tracking error over the segments exceeds
    :data:`MAX_YAW_ERROR_RAD` rms."""
    if sig.psi is None or sig.psi_d is None:
        return sig, None
    idx = range_indices(segs.ranges)
    yaw_error = float(np.sqrt(np.mean(wrap_angle(sig.psi_d[idx] - sig.psi[idx]) ** 2)))
    if not yaw_error <= MAX_YAW_ERROR_RAD:
        # the terms are first order in the error, and a real autopilot's tilt-first error
        # (PX4's reduced attitude and yaw weight, ArduCopter's thrust-vector correction)
        # departs from 2 q_e,xyz at second order: with a large yaw error neither holds
        return sig, {"rule": BODY_FRAME_RULE, "taken_out": False, "yaw_error_rms_rad": yaw_error}
    first = fit_cascade_axis(sig, segs, ax, loop, "attitude", rate_hz, max_lag_s)
    delay = float(first.delays.T_d_direct_s)
    terms = body_frame_terms(sig, ax, max(delay, 0.0), segs.runs) if np.isfinite(delay) else None
    resp = None if terms is None else body_frame_response(sig, first.nominal, terms, segs.runs)
    if resp is None or not np.all(np.isfinite(resp[idx])):
        return sig, None
    rms = float(np.sqrt(np.mean(resp[idx] ** 2)))
    return decoupled(sig, ax, resp), {
        "rule": BODY_FRAME_RULE, "taken_out": True, "yaw_error_rms_rad": yaw_error, "rms_rad": rms,
        "fraction_of_response": float(rms / (np.std(sig.response(ax)[idx]) or 1.0)),
        "first_fit": {"T_d": delay, "effectiveness_radps2": float(first.effectiveness_radps2)}}


LOOP_RULE = ("the attitude loop (attitude setpoint -> attitude, the channel's Λ_p, which the DOB "
             "uses) unless it is not reliable and the rate loop is; the rate loop (rate setpoint -> "
             "gyro) holds only the delay after the rate setpoint, so its T_d is a lower bound of the "
             "attitude channel's. The loops disagree when the rate loop's T_d exceeds the attitude "
             "loop's beyond their 95 % intervals (same torque path, both reliable): the rate loop is "
             "inside the attitude loop, so its delay cannot be longer; the attitude loop is then "
             "not reliable")


def _choose_loop(cands: dict, fits: dict, opts: SegmentOptions) -> tuple:
    """The loop an axis reports, and what the choice rests on (:data:`LOOP_RULE`).

    Parameters
    ----------
    cands : dict[str, CascadeAxis]
        The better-fitting torque path of each loop the log has (``"attitude"``, ``"rate"``).
    fits : dict[str, list of CascadeAxis]
        Every fit of each loop: ``[without rotor lag, with it]`` (or only the first).
    opts : SegmentOptions

    Returns
    -------
    best : CascadeAxis
    choice : dict
        ``chosen``, ``rule``, each loop's ``T_d`` [s], ``ci95`` [s] and ``reliable``; with
        both loops ``upstream_delay`` [s] (attitude minus rate T_d on the attitude loop's
        torque path: the delay before the rate setpoint) with its interval, ``consistent``
        (None unless both loops are reliable) and, when False, ``disagreement`` (one line).
    """
    judged = {k: _judge(f.delays, opts)[0] and not f.at_bound for k, f in cands.items()}
    att, rate = cands.get("attitude"), cands.get("rate")
    best = att if att is not None and (judged["attitude"] or not judged.get("rate")) else rate
    choice: dict = {"chosen": best.delays.loop, "rule": LOOP_RULE}
    for k, f in cands.items():
        choice[k] = {"T_d": float(f.delays.T_d_s), "ci95": list(f.delays.ci95["T_d"]),
                     "reliable": bool(judged[k]), "rotor_lag": bool(f.rotor_lag)}
    if att is None or rate is None:
        return best, choice
    # the rate loop on the same torque path as the attitude loop's
    same = next((f for f in fits["rate"] if f.rotor_lag == att.rotor_lag), rate)
    a, r = att.delays, same.delays
    (alo, ahi), (rlo, rhi) = a.ci95["T_d"], r.ci95["T_d"]
    up = float(a.T_d_s - r.T_d_s)
    half = float(np.hypot(0.5 * (ahi - alo), 0.5 * (rhi - rlo)))
    choice["upstream_delay"] = up
    choice["upstream_delay_ci95"] = [up - half, up + half]
    if not (judged["attitude"] and judged["rate"]):
        choice["consistent"] = None     # an unreliable loop says nothing about the other
        return best, choice
    ok = not (np.isfinite(rlo) and np.isfinite(ahi) and rlo > ahi)
    choice["consistent"] = bool(ok)
    if not ok:
        choice["disagreement"] = (
            f"the rate loop's T_d {r.T_d_s * 1e3:.1f} ms [{rlo * 1e3:.1f} .. {rhi * 1e3:.1f}] exceeds "
            f"the attitude loop's {a.T_d_s * 1e3:.1f} ms [{alo * 1e3:.1f} .. {ahi * 1e3:.1f}] beyond "
            "their intervals, though the rate loop is inside the attitude loop: one of the two "
            "models does not hold")
    return best, choice


def _attitude_axis(ax: str, c: _AxisContext) -> _AxisResult:
    """The attitude model and delays of the axis ``ax``: the cascade read from the
    autopilot's parameters, the vehicle file's model, or gains fitted from the data."""
    sig, segs, vehicle, thrust, rotor = c.sig, c.segs, c.vehicle, c.thrust, c.rotor
    pid = vehicle.attitude_pid[ax]
    vmodel = vehicle.attitude_models.get(ax)
    J = c.inertia[ax]
    loop = c.loops.get(ax) if pid is None and vmodel is None else None
    if loop is not None and (sig.has_attitude or sig.has_rates):
        return _cascade_axis(ax, c, loop, pid)
    if not sig.has_attitude:
        return _AxisResult(pid, False, unavailable(ax))
    if pid is not None or vmodel is not None:
        res = _AxisResult(pid, False, None)    # type: ignore[arg-type] - set below
        if pid is not None:
            res.source = "vehicle file (eq. 14 angle PID)"
            # the torques come from the same battery as the thrust: the hover thrust
            # estimate's drift scales eq. 14's torque (hexaid.ident.drift.torque_scale)
            # weighted by the delay's sensitivity: the rate of the model's response
            # (without a hover estimate torque_scale answers None at once: the response and
            # the flight's span are not made for it; the span is the context's, made once)
            tscale = None if sig.hover_thrust is None else torque_scale(
                sig.hover_thrust, segs.ranges,
                simulate_runs(*attitude_tf(pid, J), sig.command(ax), sig.fs_hz, segs.runs),
                reference_ranges=(c.flight_span if c.flight_span is not None
                                  else _flight_span(sig, segs, c.opts)))
            if tscale is not None:
                J = J / tscale["scale"]
                res.source += TORQUE_NOTE
                res.details = {"torque_scale": {**tscale, "rule": TORQUE_RULE}}
                res.warnings.append(notice(
                    "torque-scaled", f"{ax}: the hover thrust estimate rises over the flight "
                    f"(thrust per unit command {100 * (tscale['min'] - 1):+.1f} % by the end): eq. 14's "
                    f"torque is scaled by {tscale['scale']:.3f}, its mean over the segments, for the "
                    "delays", channel=ax))
            num, den = attitude_tf(pid, J)
            used_rotor = None
            sigma = tscale["scale"] if tscale is not None else 1.0

            terms = coupling_terms(sig, ax, vehicle.inertia_kg_m2, segs.runs)

            def sig_of(rotor_lag, J=J, sigma=sigma, terms=terms):
                """The signals with the axes' coupling taken out of the angle for the model
                with this torque path (hexaid.ident.coupling)."""
                return decoupled(sig, ax, None if terms is None else coupling_response(
                    sig, ax, pid, J, vehicle.inertia_kg_m2, rotor_lag, segs.runs, sigma, terms))
            sig0 = sig_of(None)
            if sig0 is not sig:
                res.source += COUPLING_NOTE
                res.details = {**(res.details or {}), "coupling": {"rule": COUPLING_RULE}}
        else:
            res.source = "vehicle file" + (f" ({vehicle.model_sources[ax]})"
                                           if vehicle.model_sources.get(ax) else "")
            num, den = np.asarray(vmodel.num), np.asarray(vmodel.den)
            sig0 = sig
        cd = channel_delays(ax, sig0, segs, num, den, rate_hz=c.rate_att, max_lag_s=c.max_lag_s,
                            delay0_s=c.td0.get(ax))
        lagged = False
        sig_r = sig0
        if pid is not None and rotor is not None:
            num_r, den_r = attitude_tf(pid, J, rotor)
            sig_r = sig_of(rotor)
            cd_r = channel_delays(ax, sig_r, segs, num_r, den_r, rate_hz=c.rate_att,
                                  max_lag_s=c.max_lag_s, delay0_s=c.td0.get(ax))
            lagged = _fit_or_nan(cd_r) > _fit_or_nan(cd)
            if not lagged:
                res.details = {**(res.details or {}), **_rotor_details(False, cd, cd_r, thrust)}
        if pid is not None and (rotor is None or lagged):
            # the thrust fit does not determine the lag, or the response holds the thrust
            # model's: the attitude data may locate it themselves (rotor_joint), and the lag
            # the response fits better is the torque path's (docs/method.md, "Where the lag is used", point 7)
            jl = joint_rotor_lag(sig_r, segs, ax, lambda r, J=J: attitude_tf(pid, J, r),
                                 cd.T_d_direct_s)
            cd_j, sig_j = cd, sig0
            if jl.accepted:
                num_j, den_j = attitude_tf(pid, J, jl.rotor)
                sig_j = sig_of(jl.rotor)
                sig_fn = _tn_sigma_factory(("T_m",), [jl.T_m_s], jl.cov[1:, 1:],
                                           lambda v, J=J: attitude_tf(pid, J, first_order_lag(v[0])))
                cd_j = channel_delays(ax, sig_j, segs, num_j, den_j,
                                      direct=(jl.T_d_s, jl.T_d_sigma_s, jl.fit_percent, jl.offset),
                                      T_n_sigma=sig_fn, rate_hz=c.rate_att, max_lag_s=c.max_lag_s)
            if lagged and not (jl.accepted and jl.fit_percent > _fit_or_nan(cd_r)):
                # the thrust model's lag: the joint fit's evidence beside it
                det = _rotor_details(True, cd, cd_r, thrust)
                det["rotor_lag_choice"]["attitude_response"] = jl.to_dict()
                res.details = {**(res.details or {}), **det}
                cd, num, den, used_rotor, sig0 = cd_r, num_r, den_r, rotor, sig_r
                res.source += ROTOR_NOTE
            else:
                det = _rotor_details(jl.accepted, cd, cd_j, thrust, jl)
                if lagged:      # the attitude response's lag fits better than the thrust model's
                    det["rotor_lag_choice"]["thrust_model"] = {
                        "fit_percent": float(cd_r.fit_percent), "T_d": float(cd_r.T_d_s),
                        "why": "not used: the lag fitted from the attitude response fits the "
                               "response better"}
                res.details = {**(res.details or {}), **det}
                if jl.accepted:
                    cd, num, den, used_rotor, sig0 = cd_j, num_j, den_j, jl.rotor, sig_j
                    res.source += JOINT_NOTE.format(1e3 * jl.T_m_s, JOINT_WHY[lagged])
        if pid is not None:
            # the filed torque gain's error (hexaid.ident.model_error)
            cd = torque_gain_term(sig0, segs, cd, lambda g, J=J, r=used_rotor: attitude_tf(pid, J / g, r),
                                  c.max_lag_s)
    else:
        pid_f, Td, off, fr = fit_attitude_gains(sig, segs, ax, J)
        res = _AxisResult(pid_f, True, None, source="fitted (effective eq. 14 gains)",  # type: ignore[arg-type]
                          gci=gains_ci(fr, J))
        num, den = attitude_tf(pid_f, J)
        res.warnings.append(notice("gains-fitted", f"{ax}: no attitude PID gains in the vehicle "
                                   f"file; effective gains fitted from the data (P={pid_f.P:.3g}, "
                                   f"I={pid_f.I:.3g}, D={pid_f.D:.3g} with J={J:g} kg m^2); T_n "
                                   "depends on them", channel=ax))

        def tf_of(v, J=J):
            return attitude_tf(PID(v[0] * J, v[1] * J, v[2] * J), J)

        sig_fn = _tn_sigma_factory(("P", "I", "D"), list(fr.x[:3]), fr.cov[:3, :3], tf_of)
        cd = channel_delays(ax, sig, segs, num, den, direct=(Td, float(fr.std[3]),
                            _fit_pct(sig, segs, ax, num, den, 1.0, Td, off), off),
                            T_n_sigma=sig_fn, rate_hz=c.rate_att, max_lag_s=c.max_lag_s)
    res.delays = cd
    if c.traces:
        res.trace = _trace(ax, sig, segs, num, den, 1.0, cd.T_d_direct_s, cd.offset, cd.offset_unit)
    return res


def _thrust_delays(sig: IdentSignals, segs: Segments, thrust, max_lag_s: float, trace: bool = True
                   ) -> tuple[ChannelDelays, Trace | None]:
    """The thrust channel's delays and trace (None unless ``trace``), on the segments the
    thrust fit kept."""
    num_t, den_t = thrust.tf()
    names = thrust.param_names
    iT, iz = names.index("T_th"), names.index("zeta")
    cov2 = thrust.cov[np.ix_([iT, iz], [iT, iz])]
    sig_fn = _tn_sigma_factory(("T_th", "zeta"), [thrust.T_th_s, thrust.zeta], cov2,
                               lambda v: thrust_tf(v[0], v[1], thrust.pid, thrust.accel_filter_hz),
                               bounds=THRUST_LAG_BOUNDS)
    sd_td = float(np.sqrt(thrust.cov[names.index("T_d"), names.index("T_d")]))
    rate_t = min(sig.rates_hz.get("thrust_sp", sig.fs_hz), sig.rates_hz.get("accel", sig.fs_hz))
    segs_t = _restricted(segs, thrust.ranges) if thrust.excluded_s else segs
    cd = channel_delays("thrust", sig, segs_t, num_t, den_t, K=thrust.K,
                        direct=(thrust.T_d_s, sd_td, thrust.fit_percent, thrust.offset_n),
                        T_n_sigma=sig_fn, rate_hz=rate_t, max_lag_s=max_lag_s,
                        band_hz=thrust.band_hz)
    lp = thrust.lag_profile
    if lp and lp.get("used"):
        # the lag shape the data do not settle: the delays of the fit at ζ's bound, with
        # their own intervals (ζ held; hexaid.ident.model_error.lag_shape_term)
        # its own σ, times the threshold's share its cost has not used (thrust_fit._with_lag_profile)
        sd = {k: float(v) * float(lp.get("budget", 1.0)) for k, v in (lp.get("sigma") or {}).items()}
        z_b = float(lp["zeta"])
        if "cov_lag" in lp:
            # the other shape is the free fit on the ridge (the estimate is at ζ's bound,
            # thrust_fit._least_on_ridge): its T_th and ζ both uncertain
            def tf_b(v):
                return thrust_tf(v[0], v[1], thrust.pid, thrust.accel_filter_hz)
            vals_b = [float(lp["T_th"]), z_b]
            sig_b = _tn_sigma_factory(("T_th", "zeta"), vals_b,
                                      np.asarray(lp["cov_lag"]) * float(lp.get("budget", 1.0)) ** 2,
                                      tf_b, bounds=THRUST_LAG_BOUNDS)
        else:
            def tf_b(v):
                return thrust_tf(v[0], z_b, thrust.pid, thrust.accel_filter_hz)
            vals_b = [float(lp["T_th"])]
            sig_b = _tn_sigma_factory(("T_th",), vals_b, np.array([[sd.get("T_th", 0.0) ** 2]]),
                                      tf_b, bounds=THRUST_LAG_BOUNDS[:1])
        num_b, den_b = tf_b(vals_b)
        at_bound = channel_delays("thrust", sig, segs_t, num_b, den_b, K=float(lp["K"]),
                                  direct=(float(lp["T_d"]), float(sd.get("T_d", 0.0)),
                                          thrust.fit_percent, thrust.offset_n),
                                  T_n_sigma=sig_b, rate_hz=rate_t, max_lag_s=max_lag_s,
                                  band_hz=thrust.band_hz)
        cd = lag_shape_term(cd, lp, at_bound)
    if not trace:
        return cd, None
    return cd, _trace("thrust", sig, segs_t, num_t, den_t, thrust.K, thrust.T_d_s,
                      thrust.offset_n, "N" if sig.mass_known else "m/s^2")


def _attitude_rotor_lag(thrust, rate_sp_hz: float):
    """The thrust model's rotor lag ``(num, den)`` for the attitude models, or None when the
    thrust fit does not determine it: a fit below :data:`MIN_FIT_PERCENT`, or a thrust
    setpoint logged slower than the lag's mean ``2 ζ T_th`` (one sample period longer
    than the lag: the log cannot resolve it).  T_th and ζ need not be separately
    determined (a first-order rotor gives ζ at its bound and a well-determined ``2 ζ T``),
    so the thrust model's ``reliable`` is not the rule."""
    T, z = float(thrust.T_th_s), float(thrust.zeta)
    if not (np.isfinite(T) and np.isfinite(z) and T > 0 and z > 0):
        return None
    if not (np.isfinite(thrust.fit_percent) and thrust.fit_percent >= MIN_FIT_PERCENT):
        return None
    if not (rate_sp_hz > 0 and 1.0 / rate_sp_hz < 2.0 * z * T):
        return None
    return rotor_lag_coeffs(T, z)


ROTOR_NOTE = "; torque through the thrust model's rotor lag (T_th, zeta) for the delays"
JOINT_NOTE = ("; torque through a first-order rotor lag of {:.0f} ms fitted with the delay from the "
              "attitude response ({})")
JOINT_WHY = {False: "the thrust fit does not determine it",
             True: "it fits the response better than the thrust model's lag"}
TORQUE_NOTE = "; torque scaled by the hover thrust estimate's drift for the delays"
BODY_FRAME_NOTE = ("; the body-frame attitude error's departure from the Euler angles (yaw included) "
                   "taken out of the angle")
COUPLING_NOTE = "; the rigid body's coupling of the axes (gyro, attitude, inertia) taken out of the angle"
TORQUE_RULE = ("eq. 14's torque times the mean over the segments of h_ref / h(t), h the log's hover "
               "thrust estimate and h_ref its value at the start of the flight (the first 5 % of the "
               "time from take-off), when that mean departs from 1 by more than the thrust-gain drift "
               "limit (2 %)")


def _flight_span(sig: IdentSignals, segs: Segments, opts: SegmentOptions) -> list[tuple[int, int]]:
    """The grid index range from take-off to landing (the first to the last in-air sample,
    :func:`~hexaid.ident.segments.in_air_mask`, external forces and all), empty when the
    vehicle never flies."""
    air = np.flatnonzero(in_air_mask(sig, segs.hover_thrust, opts)[0])
    return [(int(air[0]), int(air[-1]) + 1)] if air.size else []


def _fit_or_nan(c: ChannelDelays) -> float:
    """The direct fit % of a channel, -inf when it has none (for choosing between models)."""
    return float(c.fit_percent) if np.isfinite(c.fit_percent) else -np.inf


def _rotor_details(lagged: bool, plain: ChannelDelays, with_lag: ChannelDelays, thrust,
                   joint: JointLag | None = None, thrust_lag: bool = True) -> dict:
    """What the choice of the attitude model's torque path rests on (identification JSON,
    ``attitude_model.axes.<axis>.model.rotor_lag_choice``): the thrust model's rotor lag
    (``source`` ``"thrust model"``), or, when the thrust fit does not determine it, the lag
    fitted jointly with the delay from the attitude response (``source`` ``"attitude
    response"``, with the fit's evidence under ``joint``: :class:`JointLag`); ``"none"`` when
    neither was tried (``thrust_lag`` False: the thrust fit gives no lag, and the loop
    reported is not one the joint fit runs on)."""
    source = "attitude response" if joint is not None else "thrust model" if thrust_lag else "none"
    out = {"used": bool(lagged), "T_th": float(thrust.T_th_s), "zeta": float(thrust.zeta),
           "source": source,
           "rule": "the torque path holds the thrust model's rotor lag when the direct fit "
                   "of e^{-s T_d} Λ_n to the response is better with it than without"
                   if joint is None else JOINT_RULE,
           "fit_percent": {"without": float(plain.fit_percent), "with": float(with_lag.fit_percent)},
           "T_d": {"without": float(plain.T_d_s), "with": float(with_lag.T_d_s)}}
    if joint is not None:
        out["joint"] = joint.to_dict()
        if not lagged:      # the lag was not used: "with" is the joint direct fit's
            out["fit_percent"]["with"] = float(joint.fit_percent)
            out["T_d"]["with"] = float(joint.T_d_s)
    return {"rotor_lag_choice": out}


def _judge(c: ChannelDelays, opts: SegmentOptions) -> tuple[bool, str]:
    """:func:`judge_channel` with the segment selection's excitation threshold."""
    if c.loop == "rate":
        return judge_channel(c, 0.0, "rad/s")
    unit = "rad" if c.channel != "thrust" else "of hover thrust"
    return judge_channel(c, opts.min_std.get(c.channel, 0.0), unit)


def _restricted(segs: Segments, ranges) -> Segments:
    """``segs`` with only the index ``ranges`` (parts of its own) in its runs."""
    runs = []
    for i0, i1, _ in segs.runs:
        mine = [(a, b) for a, b in ranges if i0 <= a < i1]
        if mine:
            runs.append((i0, i1, mine))
    return dataclasses.replace(segs, runs=runs)


def _fit_pct(sig, segs, ch, num, den, K, delay, offset) -> float:
    from hexaid.ident.fit import fit_percent

    u = sig.command(ch, K)
    pred = simulate_runs(num, den, u, sig.fs_hz, segs.runs, delay) + offset
    idx = range_indices(segs.ranges)
    y = sig.response(ch)
    return fit_percent(y[idx], pred[idx])


def _delay_warnings(channels: dict[str, ChannelDelays], segs: Segments,
                    opts: SegmentOptions) -> list[str]:
    out = []
    for name, c in channels.items():
        if not c.available:
            continue
        if c.rate_hz < MIN_RATE_HZ * (1 - 1e-3):
            out.append(notice("rate-too-low", f"{name}: command/response logged at {c.rate_hz:.0f} Hz "
                              f"({1e3 / c.rate_hz:.0f} ms period) cannot resolve a delay finer than "
                              f"about +-{1e3 * 0.5 / c.rate_hz:.0f} ms; the 95 % intervals include "
                              f"+-{1e3 * c.timing_s:.1f} ms for it", channel=name))
        exc = c.excitation
        lim = opts.min_std[name]
        if np.isfinite(exc) and exc < lim:
            unit = "rad" if name != "thrust" else "of hover thrust"
            out.append(notice("low-excitation", f"{name}: the command varies little over the segments "
                              f"(std {exc:.3g} {unit}, want >= {lim:g}): low excitation, the "
                              "delay is poorly determined", channel=name))
        for key in ("T_d", "T_d_direct"):
            lo, hi = c.ci95[key]
            if not (np.isfinite(lo) and np.isfinite(hi)):
                out.append(notice("interval-missing", f"{name}: no 95 % interval for {key} (too "
                                  "few data blocks)", channel=name))
            elif 0.5 * (hi - lo) > WIDE_CI_S:
                out.append(notice("poorly-determined", f"{name}: {key} is poorly determined "
                                  f"(95 % {lo * 1e3:.0f}..{hi * 1e3:.0f} ms)", channel=name))
        if np.isfinite(c.T_d_s) and c.T_d_s < -c.timing_s:
            out.append(notice("negative-delay", f"{name}: negative T_d = {c.T_d_s * 1e3:.1f} ms: the "
                              "nominal model lags the measured response (check the vehicle's "
                              "gains)", channel=name))
        if np.isfinite(c.T_d_s) and np.isfinite(c.T_d_direct_s):
            lo1, hi1 = c.ci95["T_d"]
            lo2, hi2 = c.ci95["T_d_direct"]
            if hi1 < lo2 or hi2 < lo1:
                out.append(notice("delays-disagree", f"{name}: T_d (eq. 25) = {c.T_d_s * 1e3:.1f} ms "
                                  f"and the direct fit (eq. 17) = {c.T_d_direct_s * 1e3:.1f} ms "
                                  "disagree beyond their intervals: Λ_p is not a pure delay of "
                                  "Λ_n here", channel=name))
    return out
