"""The τ part of the report (step 6 of :func:`hexaid.report.build.build_report`): the τ
range of the delay T_d [s] that :func:`hexaid.analysis.delay_for_tau` chooses, with the band
of the load-cell disturbance [Hz]."""

from __future__ import annotations

from typing import Any

from hexaid.errors import InputError
from hexaid.report.verdict import model_doubts


def _tau(vehicle_file, ident, veh, band_hz: float | None, epsilon: float,
         vehicle_path=None, log_name: str = "") -> tuple[dict | None, str, Any]:
    """The τ range of the T_d :func:`hexaid.analysis.delay_for_tau` chooses (the rule of
    ``hexaid tau LOG`` and ``hexaid batch``), with ``tau_margin`` and ``T_d_channel``.

    Parameters
    ----------
    vehicle_file : Vehicle
        The vehicle as given (its ``[delays]`` win over the identification).
    ident : Identification or None
        This log's identification (None when nothing was identified).
    veh : Vehicle
        The completed vehicle (its τ and Q-filter).
    band_hz : float or None [Hz]
    epsilon : float

    Returns
    -------
    tau_range : dict or None
        :meth:`~hexaid.analysis.TauRange.to_dict` plus ``T_d_source``, ``T_d_channel``,
        ``T_d_identified``, ``T_d_reliable``, ``tau_min_small_gain_upper95`` [s] and
        ``tau_margin``: the vehicle's τ over ``tau_min_small_gain`` at the upper 95 % bound
        of T_d (at T_d itself when it has no interval, e.g. from the vehicle file).  None
        when no delay is known.
    why : str
        Why there is no τ range ("" when there is).
    chosen : TauDelay or None
        The delay used, with its notes and warnings.
    """
    from hexaid.analysis import DEFAULT_BAND_HZ, delay_for_tau, tau_range

    try:
        chosen = delay_for_tau(vehicle_file, ident, vehicle_path=vehicle_path, log_name=log_name)
    except InputError as exc:
        return None, f"no delay T_d known: {exc.one_line()}", None
    res = tau_range(chosen.T_d_s, a=veh.q_a, epsilon=epsilon,
                    band_hz=band_hz if band_hz and band_hz > 0 else DEFAULT_BAND_HZ,
                    T_d_ci95=chosen.ci95, tau_s=veh.tau_s)
    out = res.to_dict()
    out["T_d_source"] = chosen.source
    out["T_d_channel"] = chosen.channel
    out["T_d_identified"] = not vehicle_file.delays_s
    out["T_d_reliable"] = chosen.reliable
    out["band_source"] = ("disturbance_band_hz of the load-cell disturbance" if band_hz
                          else "default band (load-cell band unavailable)")
    sg_ci = (out.get("ci95") or {}).get("tau_min_small_gain")
    tau_min_hi = float(sg_ci[1]) if sg_ci else float(out["tau_min_small_gain"])
    out["tau_min_small_gain_upper95"] = tau_min_hi
    out["tau_margin"] = veh.tau_s / tau_min_hi if tau_min_hi > 0 else None
    return out, "", chosen


def _tau_doubts(tau_d: dict, chosen, ident_d: dict | None, doubts: list[str]) -> list[str]:
    """The doubts the τ check adds to ``doubts``: those of an identified T_d's channel, or
    that the chosen T_d is not usable."""
    if tau_d.get("T_d_identified"):
        found = [d for d in model_doubts(ident_d, [f"delays.{tau_d['T_d_channel']}"])
                 if d not in doubts]
        # a rate loop's delay is only a lower bound of the channel's: so is the τ bound
        found += [f"the τ check's T_d is a lower bound: {w}" for w in chosen.warnings
                  if getattr(w, "code", None) == "tau-delay-lower-bound"]
        return found
    if not chosen.reliable:
        return [f"the τ check's T_d is not usable: {'; '.join(chosen.warnings)}"]
    return []


def _tau_step(vehicle_file, ident, veh, band_hz: float | None, epsilon: float,
              ident_d: dict | None, doubts: list[str], vehicle_path=None, log_name: str = ""
              ) -> tuple[dict | None, str, dict | None, list[str], list[str], list[str]]:
    """Step 6 of :func:`hexaid.report.build.build_report`: :func:`_tau` and what it adds.

    Returns
    -------
    tau_range : dict or None
        As :func:`_tau`.
    why : str
        Why there is no τ range ("" when there is).
    values : dict or None
        The ``tau`` section's criterion values (``small_gain_ok``, ``stable_exact``,
        ``rejection_ok``, ``tau_margin``); None without a τ range.
    notes, warnings : list of str
        The chosen delay's, prefixed ``τ range:``.
    doubts : list of str
        The doubts it adds to ``doubts`` (:func:`_tau_doubts`).
    """
    tau_d, why, chosen = _tau(vehicle_file, ident, veh, band_hz, epsilon,
                              vehicle_path=vehicle_path, log_name=log_name)
    if tau_d is None:
        return None, why, None, [], [], []
    c = tau_d.get("check") or {}
    values = {k: c.get(k) for k in ("small_gain_ok", "stable_exact", "rejection_ok")}
    values["tau_margin"] = tau_d.get("tau_margin")
    return (tau_d, why, values, [f"τ range: {n}" for n in chosen.notes],
            [f"τ range: {w}" for w in chosen.warnings], _tau_doubts(tau_d, chosen, ident_d, doubts))
