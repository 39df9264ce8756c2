"""The flight controller's own attitude loop, read from the log's parameters.

:func:`read_autopilot` reads, per axis (roll, pitch), what PX4 or ArduCopter runs:

PX4 (``mc_att_control`` -> ``mc_rate_control``)
    rate setpoint ``ω_sp = MC_ROLL_P (φ_d - φ)``; normalised torque
    ``τ = K [P (ω_sp - ω_f) + I ∫(ω_sp - ω_f) - D dω_d/dt] + FF ω_sp`` with
    ``MC_ROLLRATE_P/I/D/K/FF`` (``K`` multiplies P, I and D, PX4's ideal/parallel form;
    1 where the log has no ``K``); ``ω_f`` the gyro through ``IMU_GYRO_CUTOFF`` and the
    D term on the measurement, through ``IMU_DGYRO_CUTOFF`` (PX4 >= 1.11: on the gyro) or
    ``MC_DTERM_CUTOFF`` (older: on ``ω_f``); all second-order Butterworth low-passes
    (PX4's ``LowPassFilter2p``); a cut-off of 0 (or absent) is no filter.
ArduCopter (``AC_AttitudeControl`` -> ``AC_PID``)
    rate target ``ω_t = ATC_ANG_RLL_P (φ_d - φ)`` plus the target's own rate when
    ``ATC_RATE_FF_ENAB`` is on (default); ``τ = P e + I ∫e + D de/dt + FF ω_t`` with
    ``e = LP_T(ω_t) - ω_f``, ``ATC_RAT_RLL_P/I/D/FF``, the error low-pass ``FLTE`` on
    the P and D terms, ``FLTD`` on D, ``FLTT`` on the target (first order, as AC_PID),
    ``ω_f`` the gyro through ``INS_GYRO_FILTER`` (second order).
    ``ATC_INPUT_TC`` shapes the pilot's input before the logged target: recorded, not
    modelled.

What the parameters do not hold, the control effectiveness (rad/s² per unit normalised
torque), is identified from the data (:mod:`hexaid.ident.cascade_fit`).  The hover
thrust (``MPC_THR_HOVER`` / ``MOT_THST_HOVER``) is read by :mod:`hexaid.ident.signals`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hexaid.errors import notice

__all__ = ["RateLoop", "read_autopilot", "AXES"]

AXES = ("roll", "pitch")


@dataclass(frozen=True)
class RateLoop:
    """One axis of an autopilot's angle P -> rate PID cascade (gains as the autopilot's).

    Attributes
    ----------
    autopilot : str
        ``"px4"`` or ``"ardupilot"``.
    axis : str
    angle_p : float [1/s]
        Angle error -> rate setpoint.
    P, I, D, FF : float
        Rate PID gains [unit torque per rad/s, per rad, per rad/s²; FF per rad/s].
    K : float
        Overall gain on P, I and D (PX4 ``MC_*RATE_K``; 1 for ArduCopter).
    d_on_measurement : bool
        PX4: D acts on the measured rate only; ArduCopter: on the error.
    gyro_cutoff_hz : float [Hz]
        Low-pass of the rate the P and I terms see (0: none), second order.
    d_cutoff_hz : float [Hz]
        The D term's own low-pass (0: none).
    d_cutoff_on_gyro : bool
        PX4 >= 1.11: the D low-pass acts on the raw gyro (not after the gyro low-pass).
    d_order : int
        Order of the D low-pass (2 PX4, 1 ArduCopter).
    error_cutoff_hz, target_cutoff_hz : float [Hz]
        ArduCopter ``FLTE`` / ``FLTT`` (first order; 0: none).
    rate_ff : float
        ArduCopter ``ATC_RATE_FF_ENAB``: 1 adds the target's rate ``s φ_d`` to the rate
        target.
    logged_gyro_filtered : bool
        The log's gyro is after the gyro low-pass (ArduCopter), so the rate loop's
        response is compared through it.
    params : dict[str, float]
        The log parameters read.
    notes : list of str
        Defaults assumed for parameters the log lacks.
    """

    autopilot: str
    axis: str
    angle_p: float
    P: float
    I: float
    D: float
    FF: float = 0.0
    K: float = 1.0
    d_on_measurement: bool = True
    gyro_cutoff_hz: float = 0.0
    d_cutoff_hz: float = 0.0
    d_cutoff_on_gyro: bool = False
    d_order: int = 2
    error_cutoff_hz: float = 0.0
    target_cutoff_hz: float = 0.0
    rate_ff: float = 0.0
    logged_gyro_filtered: bool = False
    params: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def structure(self) -> str:
        """One line describing the loop."""
        if self.autopilot == "px4":
            d = (f"D on the measurement through {self.d_cutoff_hz:g} Hz"
                 if self.d_cutoff_hz > 0 else "D on the measurement")
            return (f"PX4 cascade: angle P {self.angle_p:g} -> rate PID (K {self.K:g} x "
                    f"P {self.P:g}, I {self.I:g}, D {self.D:g}; FF {self.FF:g}; {d}; gyro "
                    f"low-pass {self.gyro_cutoff_hz:g} Hz) -> effectiveness -> rigid body")
        return (f"ArduCopter cascade: angle P {self.angle_p:g} (rate FF {self.rate_ff:g}) -> rate "
                f"PID (P {self.P:g}, I {self.I:g}, D {self.D:g}, FF {self.FF:g}; FLTD "
                f"{self.d_cutoff_hz:g} Hz, FLTE {self.error_cutoff_hz:g}, FLTT "
                f"{self.target_cutoff_hz:g}; gyro low-pass {self.gyro_cutoff_hz:g} Hz) -> "
                "effectiveness -> rigid body")

    def to_dict(self) -> dict:
        return {"autopilot": self.autopilot, "structure": self.structure,
                "params": dict(self.params), "notes": list(self.notes)}


def _num(params: dict, key: str) -> float | None:
    v = params.get(key)
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _required_gains(params: dict, names: dict[str, str]
                    ) -> tuple[dict[str, float], dict[str, float]] | None:
    """The angle P and rate P, I, D parameters ``names`` (role -> parameter name) from the
    log: ``(by role, by parameter name)``, or None when one is missing or the angle P is not
    positive."""
    got = {k: _num(params, n) for k, n in names.items()}
    if any(v is None for v in got.values()) or not got["angle_p"] > 0:
        return None
    return got, {n: got[k] for k, n in names.items()}


def _px4(params: dict, axis: str) -> RateLoop | None:
    ax = axis.upper()
    names = {"angle_p": f"MC_{ax}_P", "P": f"MC_{ax}RATE_P", "I": f"MC_{ax}RATE_I",
             "D": f"MC_{ax}RATE_D"}
    found = _required_gains(params, names)
    if found is None:
        return None
    got, used = found
    notes = []
    K = _num(params, f"MC_{ax}RATE_K")
    if K is None:
        K = 1.0
        notes.append(notice("parameter-missing", f"MC_{ax}RATE_K not in the log (PX4 before 1.10): K = 1"))
    else:
        used[f"MC_{ax}RATE_K"] = K
    FF = _num(params, f"MC_{ax}RATE_FF") or 0.0
    used[f"MC_{ax}RATE_FF"] = FF
    gyro = _num(params, "IMU_GYRO_CUTOFF")
    if gyro is None:
        gyro = 0.0
        notes.append(notice("parameter-missing",
                            "IMU_GYRO_CUTOFF not in the log: no gyro low-pass modelled"))
    else:
        used["IMU_GYRO_CUTOFF"] = gyro
    dg = _num(params, "IMU_DGYRO_CUTOFF")
    dterm = _num(params, "MC_DTERM_CUTOFF")
    on_gyro = dg is not None
    d_cut = dg if dg is not None else (dterm or 0.0)
    if dg is not None:
        used["IMU_DGYRO_CUTOFF"] = dg
    elif dterm is not None:
        used["MC_DTERM_CUTOFF"] = dterm
    return RateLoop("px4", axis, got["angle_p"], got["P"], got["I"], got["D"], FF, K, True,
                    max(gyro, 0.0), max(d_cut, 0.0), on_gyro, 2, params=used, notes=notes)


def _ardupilot(params: dict, axis: str) -> RateLoop | None:
    ax = {"roll": "RLL", "pitch": "PIT"}[axis]
    names = {"angle_p": f"ATC_ANG_{ax}_P", "P": f"ATC_RAT_{ax}_P", "I": f"ATC_RAT_{ax}_I",
             "D": f"ATC_RAT_{ax}_D"}
    found = _required_gains(params, names)
    if found is None:
        return None
    got, used = found
    notes = []
    extra = {}
    for k, n in (("FF", f"ATC_RAT_{ax}_FF"), ("d_cutoff_hz", f"ATC_RAT_{ax}_FLTD"),
                 ("error_cutoff_hz", f"ATC_RAT_{ax}_FLTE"), ("target_cutoff_hz", f"ATC_RAT_{ax}_FLTT"),
                 ("gyro_cutoff_hz", "INS_GYRO_FILTER"), ("rate_ff", "ATC_RATE_FF_ENAB")):
        v = _num(params, n)
        if v is None:
            v = 1.0 if k == "rate_ff" else 0.0
            if k in ("rate_ff", "gyro_cutoff_hz", "d_cutoff_hz"):
                notes.append(notice("parameter-missing", f"{n} not in the log: {v:g} assumed"))
        else:
            used[n] = v
        extra[k] = max(v, 0.0)
    tc = _num(params, "ATC_INPUT_TC")
    if tc is not None:
        used["ATC_INPUT_TC"] = tc
    return RateLoop("ardupilot", axis, got["angle_p"], got["P"], got["I"], got["D"],
                    extra["FF"], 1.0, False, extra["gyro_cutoff_hz"], extra["d_cutoff_hz"], False,
                    1, extra["error_cutoff_hz"], extra["target_cutoff_hz"],
                    1.0 if extra["rate_ff"] > 0 else 0.0, True, params=used, notes=notes)


def read_autopilot(params: dict) -> dict[str, RateLoop]:
    """The roll and pitch :class:`RateLoop` from a log's parameters (``Flight.params``).

    Returns an empty dict when the log holds neither PX4's nor ArduCopter's attitude and
    rate gains (an axis is left out when one of its gains is missing).
    """
    out = {}
    for axis in AXES:
        loop = _px4(params, axis) or _ardupilot(params, axis)
        if loop is not None:
            out[axis] = loop
    return out
