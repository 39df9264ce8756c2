"""A model-error term for the attitude delays of a model whose torque gain is fixed (issue 16).

Eq. 14 with the vehicle file's PIDs and inertia fixes the torque per unit demand.  A real
vehicle's differs: the motors' thrust constants spread (the mixer inverts the nominal
layout, so a 3 % spread leaves one axis 1-2 % short), the battery sags, the props wear.  The
closed-loop attitude response cannot tell a few % of torque gain from a few ms of delay
(docs/method.md, "The rotor lag in the attitude model"), so a delay found with the filed
gain carries the gain's error, and the statistical interval (the bootstrap, the timing term)
does not hold it.

The data bound the gain themselves: an output-error fit of ``g`` (eq. 14's torque times
``g``, i.e. ``J / g``; on a log with over :data:`MAX_FIT_S` of segments, on a spread subset of
that much, whose wider interval is conservative) with the delay and an offset,
``y = e^{-s T_d} Λ_n(g) u + c``, gives
``ĝ`` and its Newey-West interval ``ĝ ± 1.96 σ_g``.  That interval, with the filed gain 1, is
the plausible range ``[g_lo, g_hi]``; the delays are recomputed at its ends:

* eq. 25: ``T_d(g) = T_p - T_n(g)``, ``T_n`` of the model at ``g`` on eq. 25's blocks;
* direct: ``T_d,direct(g) = T̂_d + s (g - ĝ)``, with ``T̂_d`` the joint fit's delay and
  ``s = cov(T_d, g) / var(g)`` of the fit (the delay the fit trades for the gain).

The model-error distances are how far those fall below and above the estimate (at the
filed gain).  The interval is the union of the statistical interval moved over that range:
its lower end lowered by the distance below, its upper end raised by the distance above (the
gain's error is a bias anywhere in the range, not a noise independent of the fit's, so the
two add, not in quadrature).  The estimate itself stays the filed model's (DESIGN.md: eq. 14
with the vehicle file's PIDs).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from hexaid.ident.delays import ChannelDelays, nominal_lag
from hexaid.ident.fit import Z95, coarse_ranges, output_error_fit
from hexaid.ident.lti import packed_residuals
from hexaid.ident.ranges import range_indices
from hexaid.ident.segments import Segments
from hexaid.ident.signals import IdentSignals

__all__ = ["torque_gain_term", "with_components", "rotor_lag_term", "lag_shape_term", "body_frame_term",
           "GAIN_BOUNDS", "MAX_FIT_S", "RULE", "NO_TERM", "ROTOR_RULE", "LAG_SHAPE_RULE",
           "BODY_FRAME_TERM_RULE"]

#: search bounds of the torque gain (relative to the filed one)
GAIN_BOUNDS = (0.5, 2.0)
#: [s] most chosen data the gain is fitted on (a spread subset of whole segments beyond it)
MAX_FIT_S = 120.0
RULE = ("model error of the filed torque gain: g (eq. 14's torque times g) fitted with the delay "
        "and an offset by output error, its plausible range the fit's 95 % interval with g = 1; "
        "T_d (eq. 25: T_p - T_n(g)) and the direct delay (its covariance slope on g) at the ends "
        "of that range; the interval is the statistical one moved over that range (its ends "
        "lowered / raised by the distances below / above the estimate)")

#: why a channel's interval has no model-error term
NO_TERM = ("no model-error term: the model's gain is fitted (the cascade's effectiveness, fitted "
           "eq. 14 gains, the thrust model's K), and its uncertainty is in T_n's")


def with_components(cd: ChannelDelays) -> ChannelDelays:
    """``cd`` with ``components`` stating its T_d and T_d_direct intervals' statistical part
    (the whole interval, model error 0, :data:`NO_TERM`) unless a term is there already."""
    if not cd.available or "statistical" in cd.components.get("T_d", {}):
        return cd
    comp = {**cd.components, "model_error": NO_TERM}
    for k in ("T_d", "T_d_direct"):
        comp[k] = {**comp.get(k, {}), "statistical": [float(v) for v in cd.ci95[k]],
                   "model_error_s": [0.0, 0.0]}
    return dataclasses.replace(cd, components=comp)


def _fit_gain(sig: IdentSignals, segs: Segments, channel: str, build: Callable[[float], tuple],
              T_d0: float, offset0: float):
    """Output-error fit of ``[g, T_d, c]`` for ``y = e^{-s T_d} Λ_n(g) u + c``."""
    u, y = sig.command(channel), sig.response(channel)
    fs = sig.fs_hz

    def model(x):
        num, den = build(x[0])
        return num, den, x[1], 1.0, x[2]
    # a long log: the gain's range from a spread subset of MAX_FIT_S of whole segments (a wider,
    # so conservative, range; the cost stays that of a short flight)
    subset = coarse_ranges(segs.ranges, int(MAX_FIT_S * fs))
    # a long log's subset: the delay's whole samples as a shift (lti.simulate_packed; the
    # same values to rounding); a short log keeps its exact arithmetic
    fun, _, lengths = packed_residuals(u, y, fs, segs.runs, subset, model, shift=subset is not None)
    idx = range_indices(segs.ranges)
    yscale = float(np.std(y[idx])) or 1.0
    lo = [GAIN_BOUNDS[0], 0.0, -np.inf]
    hi = [GAIN_BOUNDS[1], 0.5, np.inf]
    d0 = float(np.clip(T_d0 if np.isfinite(T_d0) else 0.05, 0.0, 0.45))
    start = [[1.0, d0, float(offset0) if np.isfinite(offset0) else 0.0]]
    with np.errstate(over="ignore", invalid="ignore"):
        return output_error_fit(fun, start, lo, hi, [0.05, 0.02, 0.1 * yscale], lengths, max_nfev=60)


def _spread(base: float, values) -> tuple[float, float]:
    """How far ``values`` fall below and above ``base`` (0 when none do)."""
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if not np.isfinite(base) or v.size == 0:
        return 0.0, 0.0
    return float(max(0.0, base - v.min())), float(max(0.0, v.max() - base))


def _widen(ci: tuple[float, float], down: float, up: float) -> tuple[float, float]:
    """The union of the statistical interval ``ci`` moved over the model-error range: its
    lower end ``down`` lower, its upper end ``up`` higher."""
    lo, hi = ci
    return (float(lo - down), float(hi + up))


def torque_gain_term(sig: IdentSignals, segs: Segments, cd: ChannelDelays,
                     build: Callable[[float], tuple], max_lag_s: float = 1.0) -> ChannelDelays:
    """``cd`` (found with the filed torque gain, ``build(1.0)``) with its T_d and T_d_direct
    intervals widened by the torque gain's model error (module docstring), and the
    components in ``cd.components``.

    Parameters
    ----------
    sig, segs : the identification's signals and segments
    cd : ChannelDelays
        The axis's delays with the model ``build(1.0)``.
    build : callable
        ``g -> (num, den)``: the axis's nominal model with its torque times ``g``.
    max_lag_s : float [s]
    """
    ch = cd.channel
    if not (np.isfinite(cd.T_d_s) or np.isfinite(cd.T_d_direct_s)):
        return cd
    try:
        fr = _fit_gain(sig, segs, ch, build, cd.T_d_direct_s, cd.offset)
    except (ValueError, np.linalg.LinAlgError, FloatingPointError):
        return cd
    g, sd_g = float(fr.x[0]), float(fr.std[0])
    if not (np.isfinite(g) and np.isfinite(sd_g)):
        return cd
    g_lo = max(min(g - Z95 * sd_g, 1.0), GAIN_BOUNDS[0])
    g_hi = min(max(g + Z95 * sd_g, 1.0), GAIN_BOUNDS[1])
    tn = nominal_lag(sig, segs, ch, 1.0, max_lag_s)
    T_p = cd.T_p_s
    td_ends = [T_p - tn(*build(v)) for v in (g_lo, g_hi)]
    down, up = _spread(cd.T_d_s, td_ends)
    slope = float(fr.cov[0, 1] / fr.cov[0, 0]) if fr.cov[0, 0] > 0 else 0.0
    # the direct delay refitted at the range's ends: the joint fit's, moved along its slope
    dd_ends = [float(fr.x[1]) + slope * (v - g) for v in (g_lo, g_hi)]
    ddown, dup = _spread(cd.T_d_direct_s, dd_ends)
    ci = dict(cd.ci95)
    ci["T_d"] = _widen(cd.ci95["T_d"], down, up)
    ci["T_d_direct"] = _widen(cd.ci95["T_d_direct"], ddown, dup)
    term = {"gain": g, "gain_ci95": [g - Z95 * sd_g, g + Z95 * sd_g], "range": [g_lo, g_hi],
            "T_d_at_range": [float(v) for v in td_ends],
            "T_d_direct_at_range": [float(v) for v in dd_ends],
            "T_d_direct_fitted_gain": float(fr.x[1]), "rule": RULE}
    comp = {**cd.components,
            "T_d": {**cd.components.get("T_d", {}), "statistical": [float(v) for v in cd.ci95["T_d"]],
                    "model_error_s": [down, up]},
            "T_d_direct": {**cd.components.get("T_d_direct", {}),
                           "statistical": [float(v) for v in cd.ci95["T_d_direct"]],
                           "model_error_s": [ddown, dup]},
            "torque_gain": term}
    return dataclasses.replace(cd, ci95=ci, components=comp)


ROTOR_RULE = ("model error of the torque path's rotor lag: the thrust fit does not determine it and "
              "the lag fitted from the attitude response was not kept (hexaid.ident.rotor_joint), so "
              "the delay is the model's without a lag; the direct fit with that lag gave a delay "
              "shifted by the stated amount, and the T_d and T_d_direct intervals are extended by "
              "that shift on its side (the data cannot tell the two structures apart)")


def rotor_lag_term(cd: ChannelDelays, details: dict) -> ChannelDelays:
    """``cd`` with its T_d and T_d_direct intervals extended by the rotor lag the data could
    not settle (:data:`ROTOR_RULE`): where ``details["rotor_lag_choice"]`` says the lag came
    from the attitude response (:mod:`hexaid.ident.rotor_joint`) and was not used, by the
    joint fit's direct delay minus ``cd``'s, on its side.  ``cd`` unchanged otherwise.

    On the simulator's per-motor flights without thrust excitation (tether flights; quad and
    hexa, 40 ms motors) the model without a lag gave the pitch delay 6-9 ms short, reliable,
    while the joint fit (1.4 points better, under its 2-point rule) gave it 4-6 ms longer
    (benchmarks/no_vehicle.py)."""
    choice = (details or {}).get("rotor_lag_choice") or {}
    joint = choice.get("joint") or {}
    if choice.get("source") != "attitude response" or choice.get("used") or not cd.available:
        return cd
    shift = float(joint.get("T_d_direct", float("nan"))) - float(cd.T_d_direct_s)
    return _widened_by_shift(cd, shift, "rotor_lag", {"T_m": joint.get("T_m"), "rule": ROTOR_RULE})


def _widened_by_shift(cd: ChannelDelays, shift: float, name: str, info: dict) -> ChannelDelays:
    """``cd`` with its T_d and T_d_direct intervals' end on the side of ``shift`` [s] moved by
    it (components ``<k>.<name>_s`` = ``[down, up]`` and ``<name>`` = ``{"shift_s": shift,
    **info}``); ``cd`` unchanged for a shift of 0 or NaN."""
    if not np.isfinite(shift) or shift == 0.0:
        return cd
    down, up = (0.0, shift) if shift > 0 else (-shift, 0.0)
    cd = with_components(cd)
    ci = dict(cd.ci95)
    comp = dict(cd.components)
    for k in ("T_d", "T_d_direct"):
        ci[k] = _widen(cd.ci95[k], down, up)
        comp[k] = {**comp.get(k, {}), f"{name}_s": [down, up]}
    comp[name] = {"shift_s": shift, **info}
    return dataclasses.replace(cd, ci95=ci, components=comp)


BODY_FRAME_TERM_RULE = (
    "model error of the other axes' motion on an autopilot's cascade: the body-frame terms taken out "
    "of the angle (hexaid.ident.coupling.body_frame_response) moved the direct delay by a shift; what "
    "is not modelled of that motion (the gyroscopic acceleration, whose inertia ratios the log does "
    "not hold, and the second-order terms) is taken as large again and in the same direction: the "
    "T_d and T_d_direct intervals' end on that side moved by the shift")


def body_frame_term(cd: ChannelDelays, details: dict) -> ChannelDelays:
    """``cd`` with its T_d and T_d_direct intervals extended on one side by the shift the
    body-frame terms made (:data:`BODY_FRAME_TERM_RULE`; ``details["body_frame"]["T_d_shift_s"]``,
    the attitude loop's direct delay without the rotor lag after minus before they were taken
    out), where the axis reports the attitude loop; ``cd`` unchanged otherwise.

    On the simulator's ArduCopter flights with a 0.25 rad, 0.8 Hz pitch swing (8 seeds) taking
    the terms out moved roll's direct delay by +1.2 ms (sd 0.5) and left it 1.2 ms earlier than
    on the same flights without the swing; the gyroscopic acceleration, taken out with the true
    inertia, moved it by +0.6 ms more (docs/method.md, "Session 13")."""
    frame = (details or {}).get("body_frame") or {}
    shift = float(frame.get("T_d_shift_s", float("nan")))
    if not cd.available or cd.loop != "attitude":
        return cd
    return _widened_by_shift(cd, shift, "other_axes", {"rule": BODY_FRAME_TERM_RULE})


LAG_SHAPE_RULE = ("model error of the thrust lag's shape: the thrust fit with zeta at its upper bound "
                  "(the first-order limit) is not rejected by the data (thrust.lag_profile), so its "
                  "delays (eq. 25: T_p - T_n of that model; the direct delay, that fit's) are as "
                  "plausible as the estimates; the T_d and T_d_direct intervals are the union of the "
                  "estimate's and that model's own, found by the same rule with its covariance with "
                  "zeta held times sqrt(1 - r), r its cost's rise over the profile threshold (not the "
                  "estimate's interval moved there: its width holds zeta's uncertainty along the "
                  "ridge, which the profile has answered)")


def lag_shape_term(cd: ChannelDelays, profile: dict | None, at_bound: ChannelDelays | None
                   ) -> ChannelDelays:
    """The thrust channel ``cd`` with its T_d and T_d_direct intervals the union of its own
    and those of ``at_bound``, the channel's delays with the thrust model at ζ's upper bound
    (found by :func:`hexaid.ident.delays.channel_delays` with that fit's covariance, ζ
    held), when the data do not reject that model (:data:`LAG_SHAPE_RULE`; ``profile``:
    ``ThrustModel.lag_profile``).  ``cd`` unchanged otherwise.

    On the realistic profile's first-order motors the fit's cost is flat along its
    (T_th, ζ) ridge up to that bound, and the delay there is the injected one within a few
    ms where the estimate's is 10-20 ms short (docs/method.md, "Interval coverage",
    sessions 10 and 12).

    Why the union.  Under either lag shape the truth lies in that shape's own 95 % interval
    with probability 0.95, so the union covers it with at least 0.95 under both.  The
    estimate's interval is not conditional on the shape: its width (the T_n term, the direct
    fit's covariance) holds ζ's uncertainty along the ridge toward the bound.  Moving it to
    the bound's delay (sessions 10-11) counted that uncertainty twice, once as the
    covariance's 1.96 σ and once as the profile's step to the bound."""
    if not profile or not profile.get("used") or not cd.available or at_bound is None:
        return cd
    cd = with_components(cd)
    ci = dict(cd.ci95)
    comp = dict(cd.components)
    for k in ("T_d", "T_d_direct"):
        lo, hi = cd.ci95[k]
        b_lo, b_hi = at_bound.ci95[k]
        new_lo = float(np.fmin(lo, b_lo))
        new_hi = float(np.fmax(hi, b_hi))
        ci[k] = (new_lo, new_hi)
        comp[k] = {**comp.get(k, {}), "lag_shape_s": [float(np.nan_to_num(lo - new_lo)),
                                                      float(np.nan_to_num(new_hi - hi))],
                   "at_bound": [float(b_lo), float(b_hi)]}
    finite = np.isfinite(at_bound.T_d_s)
    comp["lag_shape"] = {"zeta": float(profile["zeta"]), "T_th": float(profile["T_th"]),
                         "T_d_at_bound": float(at_bound.T_d_s) if finite else None,
                         "T_d_direct_at_bound": float(at_bound.T_d_direct_s),
                         "T_n_sigma_at_bound": float(at_bound.T_n_sigma_s), "rule": LAG_SHAPE_RULE}
    return dataclasses.replace(cd, ci95=ci, components=comp)
