"""Complete a vehicle description for replay (identify what the vehicle file lacks) and
replay the airborne stretches of a flight."""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from hexaid.io.flight import Flight
from hexaid.io.vehicle import Vehicle

__all__ = ["missing_for_replay", "complete_vehicle", "airborne_intervals", "replay_airborne",
           "MIN_AIRBORNE_S"]

#: shortest airborne stretch replayed [s]
MIN_AIRBORNE_S = 2.0
#: height above the ground level [m] from which a replay counts the vehicle airborne (lower
#: than identification's 0.3 m: the ground effect is a disturbance the DOB should show)
REPLAY_MIN_HEIGHT_M = 0.1


def missing_for_replay(flight: Flight, vehicle: Vehicle, mode: str = "dob") -> list[str]:
    """Vehicle-file values a replay in ``mode`` needs and the file does not give."""
    from hexaid.dob.models import vehicle_attitude_coeffs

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


def complete_vehicle(flight: Flight, vehicle: Vehicle | None, mode: str = "dob"
                     ) -> tuple[Vehicle, list[str], object | None]:
    """Fill the values :func:`missing_for_replay` lists by identification on ``flight``.

    Returns ``(vehicle, notes, identification)``; ``identification`` is None when nothing
    was missing.  Values the vehicle file gives are kept.  ``vehicle`` None: a blank one
    (no mass: everything per unit mass).
    """
    vehicle = vehicle if vehicle is not None else Vehicle()
    missing = missing_for_replay(flight, vehicle, mode)
    if not missing:
        return vehicle, [], None
    from hexaid.ident import identify

    ident = identify(flight, vehicle)
    full = ident.to_vehicle(vehicle)
    notes = [f"identified from this log (not in the vehicle file): {', '.join(missing)}"]
    for ax in ("roll", "pitch"):
        if f"attitude.{ax}" in missing and full.model_sources.get(ax):
            notes.append(f"{ax} nominal model: {full.model_sources[ax]}")
    bad = [f"{k} ({c.why})" for k, c in ident.channels.items() if not c.reliable]
    if not ident.thrust.reliable:
        bad.insert(0, f"thrust model ({ident.thrust.why})")
    if bad:
        notes.append("identified and NOT reliable, the replay uses it anyway: " + "; ".join(bad))
    return full, notes, ident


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
    sig = prepare_signals(flight, vehicle.mass_kg)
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
