"""Whether to trust each estimate: ``reliable`` (bool) and ``why`` (one line), from evidence.

Each rule looks at one kind of evidence and, when it fails, gives the reason in words; an
estimate is reliable when no rule fails, and ``why`` then says what supports it.

Thrust model (:func:`judge_thrust`)
    fit % on all chosen data (>= 50 %) and held out (>= 30 %); T_th 5-300 ms and ζ 0.2-2
    (physically plausible) and neither at a bound of its search; 95 % half-widths of T_th
    and ζ within half their value; the thrust setpoint logged faster than the rotor lag
    (one sample period below T_th); command excitation; ``K_mps2`` within 25 % of
    ``g / hover thrust`` where the log has a hover estimate; the residual not a response to
    the setpoint (under :data:`MAX_RESIDUAL_SETPOINT_R2` of it explained by a causal linear
    filter of the setpoint, :mod:`hexaid.ident.residual_test`: above, the structure misses
    part of the thrust path and no parameter of it is a property of the vehicle).
Delays (:func:`judge_channel`)
    T_d of eq. 25 within 0-300 ms (a negative delay means the nominal model lags the
    measured response: it is never reliable); the direct fit not at a bound of its
    search; 95 % half-width of T_d within ``max(20 ms, T_d / 2)``; the direct fit (eq. 17)
    and eq. 25 agreeing within their intervals; fit % of the direct fit >= 50 %; command
    excitation; the timing term of a slow log named when it dominates the interval.  The
    model errors the interval holds beyond its statistics (the filed torque gain's, an
    unsettled rotor lag's: :func:`model_error_note`) are named in ``why`` either way.
"""

from __future__ import annotations

import math

from hexaid.ident.delays import ChannelDelays
from hexaid.ident.residual_test import MAX_RESIDUAL_SETPOINT_R2

__all__ = ["judge_thrust", "judge_channel", "model_error_note", "PLAUSIBLE", "MIN_FIT_PERCENT",
           "MIN_HOLDOUT_PERCENT", "MAX_K_HOVER_RATIO", "WIDE_DELAY_S",
           "MAX_RESIDUAL_SETPOINT_R2", "structure_misses"]

#: physically plausible ranges of reliable estimates (issue 15)
PLAUSIBLE = {"T_th": (0.005, 0.300), "zeta": (0.2, 2.0), "T_d": (0.0, 0.300)}
#: search bounds of the fits (:mod:`hexaid.ident.thrust`, :mod:`hexaid.ident.delays`)
SEARCH_BOUNDS = {"T_th": (1e-3, 1.0), "zeta": (0.05, 5.0), "T_d_direct": (0.0, 0.5)}
MIN_FIT_PERCENT = 50.0
MIN_HOLDOUT_PERCENT = 30.0
#: largest relative difference of K_mps2 from g / hover thrust
MAX_K_HOVER_RATIO = 0.25
#: a delay's 95 % half-width above max(this, T_d / 2) is poorly determined [s]
WIDE_DELAY_S = 0.02


def _finite(*xs) -> bool:
    return all(x is not None and math.isfinite(float(x)) for x in xs)


def _at_bound(value: float, bounds: tuple[float, float]) -> bool:
    lo, hi = bounds
    return value <= lo + 1e-3 * max(abs(lo), 1e-3) or value >= hi * (1 - 1e-3)


def _ms(x: float) -> str:
    return f"{x * 1e3:.1f} ms"


def judge_thrust(th, rate_hz: float, excitation: float, min_excitation: float
                 ) -> tuple[bool, str]:
    """``(reliable, why)`` of a thrust model.

    Parameters
    ----------
    th : hexaid.ident.ThrustModel
    rate_hz : float [Hz]
        Log rate of the thrust setpoint.
    excitation : float [fraction of hover thrust]
        Standard deviation of the setpoint over the segments.
    min_excitation : float
        The segment selection's threshold for it.
    """
    bad: list[str] = []
    T, z = float(th.T_th_s), float(th.zeta)
    if not th.converged:
        bad.append("the fit stopped at its work budget before converging (the values are the "
                   "best point found)")
    if not _finite(th.fit_percent) or th.fit_percent < MIN_FIT_PERCENT:
        bad.append(f"the model fits the measured thrust poorly ({th.fit_percent:.0f} %)")
    if _finite(th.fit_percent_holdout) and th.fit_percent_holdout < MIN_HOLDOUT_PERCENT:
        bad.append(f"it predicts held-out data poorly ({th.fit_percent_holdout:.0f} %)")
    for name, v, txt in (("T_th", T, _ms(T)), ("zeta", z, f"{z:.2f}")):
        if _at_bound(v, SEARCH_BOUNDS[name]):
            bad.append(f"{name} = {txt} is at a bound of its search")
        elif not PLAUSIBLE[name][0] <= v <= PLAUSIBLE[name][1]:
            lo, hi = PLAUSIBLE[name]
            rng = f"{lo * 1e3:g}-{hi * 1e3:g} ms" if name == "T_th" else f"{lo:g}-{hi:g}"
            bad.append(f"{name} = {txt} is outside the plausible {rng}")
        ci = th.ci95.get(name)
        if ci and _finite(*ci) and 0.5 * (ci[1] - ci[0]) > 0.5 * abs(v):
            bad.append(f"{name} is poorly determined (95 % {ci[0]:.3g}..{ci[1]:.3g})")
        elif ci and not _finite(*ci):
            bad.append(f"{name} has no 95 % interval")
    if rate_hz > 0 and 1.0 / rate_hz > T:
        bad.append(f"the thrust setpoint is logged at {rate_hz:.0f} Hz ({1e3 / rate_hz:.0f} ms), "
                   f"slower than the rotor lag T_th = {_ms(T)}")
    if _finite(excitation) and excitation < min_excitation:
        bad.append(f"the thrust setpoint varies little (std {100 * excitation:.2g} % of hover)")
    k, kh = th.K_mps2, th.K_hover_mps2
    if _finite(k, kh) and kh > 0 and abs(k / kh - 1.0) > MAX_K_HOVER_RATIO:
        bad.append(f"K_mps2 = {k:.2f} differs by {100 * (k / kh - 1):+.0f} % from g / hover "
                   f"thrust = {kh:.2f} m/s²")
    miss = structure_misses(th)
    if miss:
        bad.append(miss)
    if bad:
        return False, "; ".join(bad)
    parts = [f"fit {th.fit_percent:.0f} %"]
    if _finite(th.fit_percent_holdout):
        parts.append(f"held out {th.fit_percent_holdout:.0f} %")
    parts.append(f"T_th and zeta inside plausible ranges with narrow intervals, setpoint at "
                 f"{rate_hz:.0f} Hz")
    if _finite(k, kh):
        parts.append(f"K_mps2 within {100 * abs(k / kh - 1):.0f} % of g / hover thrust")
    if getattr(th, "pid_fitted", False):
        parts.append(f"thrust PID fitted from the data (P {th.pid.P:.3g}, I {th.pid.I:.3g}: the "
                     f"open-loop model's residual was {100 * th.open_loop_r2:.0f} % a response "
                     f"to the setpoint, this one's {100 * th.residual_setpoint_r2:.0f} %)")
    return True, ", ".join(parts)


def structure_misses(th) -> str:
    """The reason the thrust model's structure misses part of the thrust path (its residual
    is largely a response to the setpoint), or "" when it does not."""
    r2 = getattr(th, "residual_setpoint_r2", float("nan"))
    if not (_finite(r2) and r2 > MAX_RESIDUAL_SETPOINT_R2):
        return ""
    what = ("the open-loop rotor lag (no thrust PID in the vehicle file)" if th.pid is None
            else "eq. 15 with the vehicle file's thrust PID")
    hint = ("; a thrust controller closing the loop around the rotors (the paper's eq. 15) "
            "leaves this: give its PID in the vehicle file" if th.pid is None else "")
    if not (_finite(th.fit_percent) and th.fit_percent >= MIN_FIT_PERCENT):
        # a poor fit: the residual is mostly what the model does not hold, most often an
        # external force the position loop answers (the command then follows the force)
        hint = ("; with a fit this poor, most likely an external force the position loop "
                "answers (a tether's pull, contact), else a thrust path the model does not hold")
    tried = getattr(th, "pi_tried", None)
    if tried:
        hint += (f" (eq. 15 with the PID fitted did not explain it: fit {tried[0]:.0f} %, "
                 f"{100 * tried[1]:.0f} % of its residual explained)")
    return (f"the residual is a response to the setpoint ({100 * r2:.0f} % of it explained by a "
            f"causal filter of the setpoint): {what} misses part of the thrust path{hint}")


def judge_channel(c: ChannelDelays, min_excitation: float, unit: str = "rad") -> tuple[bool, str]:
    """``(reliable, why)`` of one channel's delays.

    Parameters
    ----------
    c : ChannelDelays
    min_excitation : float
        The segment selection's threshold of the command's standard deviation.
    unit : str
        Unit of the excitation in the text.
    """
    if not c.available:
        return False, "not identified (the log lacks this channel's command or response)"
    bad: list[str] = []
    td, tdd = c.T_d_s, c.T_d_direct_s
    lo_p, hi_p = PLAUSIBLE["T_d"]
    if _finite(td) and td < lo_p:
        bad.append(f"negative T_d = {_ms(td)}: the nominal model lags the measured response "
                   "(the model is slower than the vehicle's loop)")
    elif _finite(td) and td > hi_p:
        bad.append(f"T_d = {_ms(td)} is beyond the plausible {hi_p * 1e3:.0f} ms")
    elif not _finite(td):
        bad.append("no T_d by eq. 25 (too few data blocks)")
    if _finite(tdd) and _at_bound(tdd, SEARCH_BOUNDS["T_d_direct"]) and not (
            _finite(td) and abs(td - tdd) <= max(c.timing_s, 0.002)):
        bad.append(f"the direct fit's T_d = {_ms(tdd)} is at a bound of its search")
    ci = c.ci95.get("T_d", (math.nan, math.nan))
    if _finite(*ci) and _finite(td):
        half = 0.5 * (ci[1] - ci[0])
        if half > max(WIDE_DELAY_S, 0.5 * abs(td)):
            why = f"T_d is poorly determined (95 % {ci[0] * 1e3:.0f}..{ci[1] * 1e3:.0f} ms"
            if _finite(c.timing_s) and c.timing_s > 0.5 * half:
                why += (f"; logged at {c.rate_hz:.0f} Hz, the timing alone is "
                        f"+-{c.timing_s * 1e3:.0f} ms")
            bad.append(why + ")")
    elif _finite(td):
        bad.append("T_d has no 95 % interval (too few data blocks)")
    ci2 = c.ci95.get("T_d_direct", (math.nan, math.nan))
    if _finite(td, tdd, *ci, *ci2) and (ci[1] < ci2[0] or ci2[1] < ci[0]):
        bad.append(f"T_d (eq. 25) = {_ms(td)} and the direct fit (eq. 17) = {_ms(tdd)} "
                   "disagree beyond their intervals")
    if _finite(c.fit_percent) and c.fit_percent < MIN_FIT_PERCENT:
        bad.append(f"the delayed nominal model fits the response poorly ({c.fit_percent:.0f} %)")
    if _finite(c.excitation) and c.excitation < min_excitation:
        bad.append(f"low excitation (command std {c.excitation:.3g} {unit})")
    held = model_error_note(c)
    if bad:
        return False, "; ".join(bad + held)
    return True, "; ".join([f"T_d = {_ms(td)} [{ci[0] * 1e3:.1f} .. {ci[1] * 1e3:.1f}] agrees with the "
                            f"direct fit ({_ms(tdd)}), fit {c.fit_percent:.0f} %, logged at "
                            f"{c.rate_hz:.0f} Hz", *held])


def model_error_note(c: ChannelDelays) -> list[str]:
    """What a channel's T_d interval holds beyond its statistics, in words: the model errors
    the data cannot settle (``c.components``: the filed torque gain's,
    :func:`hexaid.ident.model_error.torque_gain_term`; an unsettled rotor lag's,
    :func:`~hexaid.ident.model_error.rotor_lag_term`), each named where it moves T_d by more
    than the log's timing term (below that the log could not resolve it anyway)."""
    comp = c.components or {}
    t_d = comp.get("T_d") or {}
    floor = c.timing_s if _finite(c.timing_s) else 0.0
    out = []
    me = t_d.get("model_error_s") or (0.0, 0.0)
    gain = comp.get("torque_gain") or {}
    if gain.get("range") and _finite(*me) and max(me) > floor:
        lo, hi = gain["range"]
        out.append(f"T_d depends on the torque per unit demand, which the response fixes only to "
                   f"{lo:.3f}..{hi:.3f} of the filed: over that range T_d moves by "
                   f"-{me[0] * 1e3:.1f} / +{me[1] * 1e3:.1f} ms, which the interval holds")
    rl = t_d.get("rotor_lag_s") or (0.0, 0.0)
    if _finite(*rl) and max(rl) > floor:
        out.append(f"the rotor lag in the torque path is not settled by the data: the interval holds "
                   f"the delay with it (-{rl[0] * 1e3:.1f} / +{rl[1] * 1e3:.1f} ms)")
    return out
