"""Complete a vehicle description for replay (identify what the vehicle file lacks) and
replay the airborne stretches of a flight."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, Sequence

import numpy as np

from hexaid.errors import notice
from hexaid.io.flight import Flight
from hexaid.io.vehicle import Vehicle

__all__ = ["REPLAY_CHANNELS", "require_replay_channels",
           "missing_for_replay", "complete_vehicle", "Completion", "substitution_warnings",
           "identified_scale_source", "airborne_intervals", "replay_airborne", "MIN_AIRBORNE_S"]

#: shortest airborne stretch replayed [s]
MIN_AIRBORNE_S = 2.0
#: height above the ground level [m] from which a replay counts the vehicle airborne (lower
#: than identification's 0.3 m: the ground effect is a disturbance the DOB should show)
REPLAY_MIN_HEIGHT_M = 0.1


#: the channels the DOB replay (and so the report) needs
REPLAY_CHANNELS = ("accel", "attitude", "attitude_sp", "thrust_sp")


def require_replay_channels(flight: Flight) -> None:
    """:class:`~hexaid.errors.MissingSignalError` (naming the file) when ``flight`` lacks a
    channel of :data:`REPLAY_CHANNELS`: checked before anything is identified for a replay."""
    for name in REPLAY_CHANNELS:
        flight.channel(name)


def missing_for_replay(flight: Flight, vehicle: Vehicle, mode: str = "dob") -> list[str]:
    """Vehicle-file values a replay in ``mode`` needs and the file does not give."""
    from hexaid.core.models import vehicle_attitude_coeffs

    missing = [k for k, v in (("attitude.roll", vehicle_attitude_coeffs(vehicle, "roll")),
                              ("attitude.pitch", vehicle_attitude_coeffs(vehicle, "pitch")),
                              ("thrust.T_th", vehicle.T_th_s), ("thrust.zeta", vehicle.zeta))
               if v is None]
    if flight.has("thrust_sp") and flight.channel("thrust_sp").units != "N":
        if vehicle.mass_kg is not None and vehicle.thrust_scale_n is None \
                and vehicle.thrust_scale_mps2 is None:
            missing.append("thrust.scale_N")
        elif vehicle.mass_kg is None and vehicle.thrust_scale_mps2 is None:
            missing.append("thrust.scale_mps2")
    if mode == "force" and "thrust" not in vehicle.delays_s:
        missing.append("delays.thrust")
    return missing


class Completion(NamedTuple):
    """What :func:`complete_vehicle` returns.

    Attributes
    ----------
    vehicle : Vehicle
        The vehicle file's values, with the gaps filled by identification.
    notes : list of str
        What was identified (one line).
    identification : Identification or None
        None when nothing was missing.
    warnings : list of str
        One per value identified from this log because the vehicle file lacks it: what,
        the value used and how reliable it is (:func:`substitution_warnings`).
    """

    vehicle: Vehicle
    notes: list[str]
    identification: object | None
    warnings: list[str]


def complete_vehicle(flight: Flight, vehicle: Vehicle | None, mode: str = "dob",
                     identification=None, traces: bool = True) -> Completion:
    """Fill the values :func:`missing_for_replay` lists by identification on ``flight``.

    Values the vehicle file gives are kept (its thrust model, scale and ``[delays]``; its
    attitude gains or models); only the gaps are filled.  ``vehicle`` None: a blank one (no
    mass: everything per unit mass).  ``identification``: this flight's
    :class:`~hexaid.ident.Identification` when the caller has one (not recomputed).  An
    identified thrust scale carries its source in
    ``model_sources["thrust_scale"]`` (what :func:`hexaid.dob.replay.thrust_scale` reports
    instead of "vehicle file").  ``traces`` False: an identification made here has no
    fit traces (:func:`hexaid.ident.identify`'s ``traces``), for a caller that does not draw
    them.

    Returns
    -------
    Completion
        ``(vehicle, notes, identification, warnings)``; ``identification`` None and no notes
        or warnings when nothing was missing.
    """
    vehicle = vehicle if vehicle is not None else Vehicle()
    require_replay_channels(flight)          # before an identification the replay cannot use
    missing = missing_for_replay(flight, vehicle, mode)
    if not missing:
        return Completion(vehicle, [], None, [])
    ident = identification
    if ident is None:
        from hexaid.ident import identify

        ident = identify(flight, vehicle, traces=traces)
    full = ident.to_vehicle(vehicle)
    keep = {k: getattr(vehicle, k) for k in ("T_th_s", "zeta", "thrust_scale_n", "thrust_scale_mps2")
            if getattr(vehicle, k) is not None}
    sources = dict(full.model_sources)
    if "T_th_s" in keep:
        sources["thrust"] = vehicle.model_sources.get("thrust", "vehicle file")
        keep["thrust_pid"] = vehicle.thrust_pid      # the file's thrust model whole, its loop too
    if "thrust.scale_N" in missing or "thrust.scale_mps2" in missing:
        sources["thrust_scale"] = identified_scale_source(ident)
    full = full.replace(delays_s={**full.delays_s, **vehicle.delays_s}, model_sources=sources,
                        **keep)
    notes = [f"identified from this log (not in the vehicle file): {', '.join(missing)}"]
    return Completion(full, notes, ident, substitution_warnings(ident, missing, full))


def identified_scale_source(ident) -> str:
    """Where an identified thrust scale came from: the hover estimate or the fitted K."""
    from hexaid.ident.result import vehicle_thrust_scale_n

    th = ident.thrust
    K = vehicle_thrust_scale_n(th)
    if th.K_hover_n is not None and K == th.K_hover_n:
        k_fit = (f"{th.K:.3g} N" if ident.mass_kg is not None
                 else f"{th.K_mps2:.3g} m/s² per unit")
        return (f"identified from this log: m g / hover thrust ({th.hover_source}, "
                f"{th.hover_thrust:.3f}), not the fitted K = {k_fit}")
    return f"identified from this log: fitted K (fit {th.fit_percent:.0f} %)"


def _trust(ok: bool, why: str) -> str:
    return f"{'reliable' if ok else 'NOT reliable'}: {why}"


def substitution_warnings(ident, missing: Sequence[str], full: Vehicle) -> list[str]:
    """One warning per value identified from this log because the vehicle file lacks it.

    Parameters
    ----------
    ident : Identification
    missing : sequence of str
        The vehicle-file keys that were missing (:func:`missing_for_replay`).
    full : Vehicle
        The completed vehicle (the values used).

    Returns
    -------
    list of str
        ``the vehicle file lacks thrust.T_th, thrust.zeta: identified from this log (T_th =
        0.202 s, ζ = 1.53); NOT reliable: ...``, one per thrust model, scale, delay and
        attitude model, with the identification's own reliability and reason.
    """
    th = ident.thrust
    out = []
    keys = [k for k in missing if k in ("thrust.T_th", "thrust.zeta")]
    if keys:
        out.append(notice("identified-from-log",
                          f"the vehicle file lacks {', '.join(keys)}: identified from this log "
                          f"(T_th = {full.T_th_s:.3g} s, ζ = {full.zeta:.3g}); "
                          + _trust(th.reliable, th.why)))
    for key in ("thrust.scale_N", "thrust.scale_mps2"):
        if key in missing:
            value = (f"{full.thrust_scale_n:.4g} N/unit" if key == "thrust.scale_N"
                     else f"{full.thrust_scale_mps2:.4g} m/s² per unit")
            src = full.model_sources.get("thrust_scale", "identified from this log")
            hover = th.K_hover_n is not None and src.startswith(
                "identified from this log: m g / hover")
            trust = ("reliable: the autopilot's hover-thrust estimate" if hover
                     else _trust(th.reliable, th.why))
            out.append(notice("identified-from-log",
                              f"the vehicle file lacks {key}: {value} {src}; {trust}"))
    for key in missing:
        kind, _, ch = key.partition(".")
        if kind not in ("delays", "attitude"):
            continue
        c = ident.channels.get(ch)
        if c is None:
            out.append(notice("identified-from-log", f"the vehicle file lacks {key}: not identified"))
        elif kind == "delays":
            td = full.delays_s.get(ch)
            value = "not identified" if td is None else f"T_d = {1e3 * td:.1f} ms"
            out.append(notice("identified-from-log",
                              f"the vehicle file lacks {key}: identified from this log ({value}); "
                              + _trust(c.reliable, c.why)))
        else:
            src = full.model_sources.get(ch) or "not identified"
            out.append(notice("identified-from-log",
                              f"the vehicle file lacks {key}: nominal model {src}, from this log; "
                              f"its {ch} fit {c.fit_percent:.0f} %, " + _trust(c.reliable, c.why)))
    return out


def airborne_intervals(flight: Flight, vehicle: Vehicle | None = None,
                       min_s: float = MIN_AIRBORNE_S) -> tuple[list[tuple[float, float]], float]:
    """The flight's airborne stretches [s] and the log span they are taken from [s].

    The in-air test of the identification (:func:`hexaid.ident.segments.in_air_mask`:
    thrust setpoint above half the hover thrust, :data:`REPLAY_MIN_HEIGHT_M` above the
    ground where the log has a height; impacts are kept: the DOB shows them), without its
    trimming; stretches shorter than ``min_s`` are dropped.

    Returns
    -------
    intervals : list of (t0, t1) [s]
    span_s : float [s]
        Length of the span where the signals the test needs overlap.
    """
    from hexaid.ident.segments import SegmentOptions, _runs_of, in_air_mask
    from hexaid.ident.signals import hover_level, prepare_signals

    vehicle = vehicle if vehicle is not None else Vehicle()
    sig = prepare_signals(flight, vehicle.mass_kg, attitude=False)    # the test needs no angles
    scale = vehicle.thrust_scale_n if sig.mass_known else vehicle.thrust_scale_mps2
    hover, _ = hover_level(sig, scale)
    mask, _ = in_air_mask(sig, hover, SegmentOptions(min_height_m=REPLAY_MIN_HEIGHT_M),
                          impacts=False)
    t, fs = sig.t_s, sig.fs_hz
    out = [(float(t[a]), float(t[b - 1] + 1.0 / fs)) for a, b in _runs_of(mask)
           if (b - a) / fs >= min_s]
    return out, float(t[-1] - t[0] + 1.0 / fs)


def replay_airborne(flight: Flight, vehicle: Vehicle, tau_s: float | Sequence[float] | None = None,
                    mode: str = "dob", discretisation: str = "exact"):
    """:func:`hexaid.dob.replay` over the airborne stretches of ``flight``.

    A flight airborne over all its span is replayed whole (as :func:`replay` does);
    otherwise each airborne stretch (:func:`airborne_intervals`) is replayed on its own and
    the results joined in time order (the time series then has gaps where the vehicle was
    on the ground).  The notes say which stretches were used.

    Raises
    ------
    MissingSignalError
        The flight has no airborne stretch of :data:`MIN_AIRBORNE_S`.
    """
    from hexaid.dob.replay import prepare_inputs, replay
    from hexaid.errors import MissingSignalError

    intervals, span = airborne_intervals(flight, vehicle)
    if not intervals:
        raise MissingSignalError(f"never airborne for {MIN_AIRBORNE_S:g} s (thrust setpoint "
                                 "never above half the hover thrust away from the ground): "
                                 "nothing to replay", path=flight.path)
    air = sum(b - a for a, b in intervals)
    if len(intervals) == 1 and air >= span - 1.0:
        rep = replay(flight, vehicle, tau_s, mode, discretisation)
        return dataclasses.replace(rep, notes=rep.notes + [
            f"airborne over the whole log ({intervals[0][0]:.1f}-{intervals[0][1]:.1f} s): "
            "replayed whole"])
    reps = []
    for t0, t1 in intervals:
        inp = prepare_inputs(flight, vehicle, t0_s=t0, t1_s=t1)
        reps.append(replay(flight, vehicle, tau_s, mode, discretisation, inputs=inp))
    rep = _join(reps)
    where = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in intervals)
    return dataclasses.replace(rep, notes=rep.notes + [
        f"replayed the {len(intervals)} airborne stretch{'es' if len(intervals) > 1 else ''} "
        f"{where} ({air:.1f} s of {span:.1f} s; {100 * air / span:.0f} % of the log)"])


def _join(reps: list):
    """Replays of consecutive stretches as one (arrays joined along time)."""
    if len(reps) == 1:
        return reps[0]
    first = reps[0]

    def cat(get, axis=0):
        parts = [get(r) for r in reps]
        return None if any(p is None for p in parts) else np.concatenate(parts, axis=axis)

    inp_fields = {f.name: cat(lambda r, n=f.name: getattr(r.inputs, n))
                  for f in dataclasses.fields(first.inputs)
                  if isinstance(getattr(first.inputs, f.name), np.ndarray)}
    inputs = dataclasses.replace(first.inputs, **inp_fields)
    warnings = list(dict.fromkeys(w for r in reps for w in r.warnings))
    notes = list(dict.fromkeys(n for r in reps for n in r.notes))
    return dataclasses.replace(
        first, t_s=cat(lambda r: r.t_s), d_hat_mps2=cat(lambda r: r.d_hat_mps2, 1),
        accel_cmd_mps2=cat(lambda r: r.accel_cmd_mps2),
        accel_cmd_dob_mps2=cat(lambda r: r.accel_cmd_dob_mps2, 1), inputs=inputs,
        notes=notes, warnings=warnings)
