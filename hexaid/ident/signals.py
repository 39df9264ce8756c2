"""The three channels of the gray box Λ_p on one uniform grid (DESIGN.md, Fig. 4).

``r_d = [φ_d, θ_d, u4_d]`` is taken from the attitude and thrust setpoints and held
between its samples (the inner loops see a zero-order hold of the logged setpoint) --
except where the log samples a setpoint that the flight controller updates much faster
than it logs it (:func:`sampled_setpoint`: an ArduPilot DataFlash log writes ATT, RATE
and CTUN at 10 Hz from a 400 Hz loop by default; PX4's logger writes a topic at most once
per logging interval, 10-20 Hz for the attitude setpoint by default): holding such samples would lag the
setpoint the loops really saw by half a log period (50 ms at 10 Hz), and the model
driven by it would lead the vehicle by that much (a negative T_d); those setpoints are
interpolated linearly between their samples instead, which has no lag, at the middle of
each grid interval (``t + h/2``): the models take the grid samples as held over the
interval, and that hold lags them by ``h/2`` (20 ms on a 25 Hz grid) unless the samples
are taken half an interval ahead;
``r = [φ, θ, u4]`` is the measured response: ZYX Euler angles of the attitude estimate and
``u4 = -m f_z`` (eq. 9, ``f`` the IMU specific force, body FRD), linearly interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.core.rotations import norm_last, quat_to_euler, quat_to_roll_pitch
from hexaid.errors import InputError, MissingSignalError
from hexaid.io.flight import Channel, Flight
from hexaid.io.rates import HOLD_TOLERANCE, grid_rate_hz, held_index

__all__ = ["IdentSignals", "prepare_signals", "MAX_GRID_RATE_HZ", "hold", "hover_level",
           "sampled_setpoint", "SAMPLED_FRACTION", "SAMPLED_SPREAD_S", "SAMPLED_SPREAD_FRACTION",
           "SAMPLED_BELOW_HZ"]

#: a setpoint logged at less than this fraction of the loop rate is a sample of a faster
#: signal (interpolated, not held)
SAMPLED_FRACTION = 0.5
#: a setpoint of a log other than DataFlash recorded below this rate [Hz] is a sample
SAMPLED_BELOW_HZ = 50.0
#: the spread of a setpoint's sampling intervals (10th to 90th percentile) above which its
#: samples are points of a faster publisher: at least this [s] ...
SAMPLED_SPREAD_S = 0.002
#: ... and this fraction of the median interval
SAMPLED_SPREAD_FRACTION = 0.02

_RATE_COLS = {"roll_rate": 0, "pitch_rate": 1}

#: fastest grid [Hz] used for identification (faster logs are resampled down to it)
MAX_GRID_RATE_HZ = 500.0


def hold(channel_t_s: np.ndarray, values: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Zero-order hold of samples ``(channel_t_s, values)`` onto ``t_s`` (first value
    before the first sample)."""
    return values[_held_at(channel_t_s, t_s)]


def _held_at(channel_t_s: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """The sample :func:`hold` takes at each instant of ``t_s``."""
    # the median partitions the fresh differences in place (the same value, no copy)
    dt = np.median(np.diff(channel_t_s), overwrite_input=True) if channel_t_s.size > 1 else 1.0
    return held_index(channel_t_s, t_s, HOLD_TOLERANCE * dt)


def sampled_setpoint(flight: Flight, channel: Channel) -> bool:
    """True when ``channel`` (a setpoint) is logged well below the rate the flight
    controller updates it at, so that its samples are points of a faster signal rather than
    the values the loops held.

    Three kinds of evidence, any suffices:

    - an ArduPilot DataFlash log (the loop rate is ``SCHED_LOOP_RATE``, 400 Hz by default)
      logging it at less than :data:`SAMPLED_FRACTION` of the loop rate;
    - another log (PX4 ULog, MAVLink telemetry, MCAP) logging it below
      :data:`SAMPLED_BELOW_HZ`: PX4 computes its attitude and thrust setpoints at 50 Hz or
      more in every flight mode (the position controller, or the attitude controller from
      the sticks) and ArduPilot at its loop rate, and a ground station streams the
      autopilot's current target, so a slower record is a sample;
    - the sample times jitter by whole periods of a faster publisher: PX4's logger writes a
      topic at most once per logging interval, the latest message at that moment, so the
      logged stamps are spread over a publication period (the middle 80 % of the intervals
      spans at least :data:`SAMPLED_SPREAD_S` and :data:`SAMPLED_SPREAD_FRACTION` of the
      median interval: 40/48/56 ms at 21 Hz in pyulog's SITL sample, 99.5-104 ms at 10 Hz
      on a real octocopter).  A topic logged at every publication has evenly spaced stamps
      (the simulator's logs: 4.000 ms) and is held.
    """
    if not channel.rate_hz > 0:
        return False
    if flight.format == "bin":
        try:
            loop = float(flight.params.get("SCHED_LOOP_RATE", 400.0))
        except (TypeError, ValueError):
            loop = 400.0
        loop = loop if loop > 0 else 400.0
        if channel.rate_hz < SAMPLED_FRACTION * loop:
            return True
    elif channel.rate_hz < SAMPLED_BELOW_HZ:
        return True
    if channel.t_s.size < 20:
        return False
    p10, p50, p90 = np.percentile(np.diff(channel.t_s), [10.0, 50.0, 90.0])
    return bool(p90 - p10 >= max(SAMPLED_SPREAD_S, SAMPLED_SPREAD_FRACTION * p50))


def _on_grid(flight: Flight, channel: Channel, values: np.ndarray, t_s: np.ndarray,
             sources: dict) -> np.ndarray:
    """A setpoint's ``values`` on the grid ``t_s``: held, or interpolated linearly where
    :func:`sampled_setpoint` (noted in ``sources``)."""
    if not sampled_setpoint(flight, channel):
        return hold(channel.t_s, values, t_s)
    v, tm = _interpolated(channel, values, t_s, sources)
    if v.ndim == 1:
        return np.interp(tm, channel.t_s, v)
    return np.column_stack([np.interp(tm, channel.t_s, v[:, i]) for i in range(v.shape[1])])


def _interpolated(channel: Channel, values: np.ndarray, t_s: np.ndarray, sources: dict
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``(values as float64, the mid-interval instants)`` of a sampled setpoint, noted in
    ``sources`` (:func:`_on_grid`)."""
    sources[channel.name] = (f"{channel.source} (logged at {channel.rate_hz:.3g} Hz from a faster "
                             "loop: interpolated linearly at mid-interval, not held)")
    tm = t_s + 0.5 * (t_s[1] - t_s[0]) if t_s.size > 1 else t_s
    return np.asarray(values, dtype=np.float64), tm


def _columns_on_grid(flight: Flight, channel: Channel, values: np.ndarray, t_s: np.ndarray,
                     sources: dict) -> list[np.ndarray]:
    """The columns of :func:`_on_grid` of the 2-D ``values``, each made on its own (the same
    values, without the ``(N, k)`` array and its column copies)."""
    if not sampled_setpoint(flight, channel):
        idx = _held_at(channel.t_s, t_s)
        return [values[:, i][idx] for i in range(values.shape[1])]
    v, tm = _interpolated(channel, values, t_s, sources)
    return [np.interp(tm, channel.t_s, v[:, i]) for i in range(v.shape[1])]


@dataclass(frozen=True)
class IdentSignals:
    """Commands and responses on a uniform grid (time first).

    Attributes
    ----------
    t_s : ndarray (N,) [s]
    fs_hz : float [Hz]
    mass_kg : float [kg]
        1 when the mass is unknown (``mass_known`` False): thrust then per unit mass.
    phi_d, theta_d, phi, theta : ndarray (N,) or None [rad]
        Attitude setpoint (held) and measured attitude (ZYX Euler); None when the log
        lacks ``attitude_sp`` / ``attitude``.
    thrust_sp : ndarray (N,)
        Collective thrust setpoint, positive up (held) [normalised, or N when
        ``thrust_units == "N"``].
    thrust_units : str
    u4_n : ndarray (N,) [N]
        Measured thrust ``-m f_z`` (eq. 9).
    accel_norm_mps2 : ndarray (N,) [m/s²]
        Norm of the specific force (take-off / landing impacts).
    accel_xy_mps2 : ndarray (N, 2) or None [m/s², body FRD]
        Body-horizontal specific force ``[f_x, f_y]``: a multirotor's thrust has none, so
        it shows an external force (a tether pull, contact) besides drag.
    position_z_m : ndarray (N,) or None [m, NED down]
    hover_thrust : ndarray (N,) or None [normalised]
        The log's hover thrust estimate (held).
    param_hover_thrust : float or None
        PX4 ``MPC_THR_HOVER`` (ArduPilot ``MOT_THST_HOVER``) parameter [normalised].
    rates_hz : dict[str, float]
        Median rate of each source channel [Hz].
    sources : dict[str, str]
    mass_known : bool
        False when ``mass_kg`` is a stand-in 1 and ``u4_n`` is ``-f_z`` [m/s²].
    specific_thrust_mps2 : ndarray (N,) or None [m/s²]
        ``-f_z``, the measured thrust per unit mass, as measured (``u4_n / mass_kg`` is
        not bit for bit the same); None: :attr:`u4_per_kg_mps2` divides.
    rates_sp, rates : ndarray (N, 2) or None [rad/s, body FRD]
        Roll and pitch rate setpoint (held) and measured rate (gyro), where the log has
        a rate setpoint (channels ``roll_rate``, ``pitch_rate``).
    accel_filter_hz : float [Hz]
        Cut-off of the second-order low-pass the logged specific force went through
        (ArduCopter logs the accelerometer after ``INS_ACCEL_FILTER``); 0: unfiltered.
    gyro : ndarray (N, 3) or None [rad/s, body FRD]
        The measured body rates ``[p, q, r]`` (linearly interpolated), where the log has a
        gyro and the attitude: what couples the axes of the rigid body
        (:mod:`hexaid.ident.coupling`).
    psi_d, psi : ndarray (N,) or None [rad]
        The yaw (ZYX Euler) of the attitude setpoint (on the grid as ``phi_d``) and of the
        attitude estimate (interpolated), each unwrapped (continuous through ±π), where
        ``phi`` is, with :func:`prepare_signals`'s ``yaw``: with roll and pitch they give the
        attitudes whose body-frame rotation error an autopilot's angle P acts on
        (:func:`hexaid.ident.coupling.body_frame_terms`).
    """

    t_s: np.ndarray
    fs_hz: float
    mass_kg: float
    phi_d: np.ndarray | None
    theta_d: np.ndarray | None
    phi: np.ndarray | None
    theta: np.ndarray | None
    thrust_sp: np.ndarray
    thrust_units: str
    u4_n: np.ndarray
    accel_norm_mps2: np.ndarray
    position_z_m: np.ndarray | None
    hover_thrust: np.ndarray | None
    param_hover_thrust: float | None = None
    accel_xy_mps2: np.ndarray | None = None
    rates_hz: dict[str, float] = field(default_factory=dict)
    specific_thrust_mps2: np.ndarray | None = field(default=None, repr=False)
    sources: dict[str, str] = field(default_factory=dict)
    mass_known: bool = True
    rates_sp: np.ndarray | None = None
    rates: np.ndarray | None = None
    accel_filter_hz: float = 0.0
    gyro: np.ndarray | None = field(default=None, repr=False)
    psi_d: np.ndarray | None = field(default=None, repr=False)
    psi: np.ndarray | None = field(default=None, repr=False)

    @property
    def has_attitude(self) -> bool:
        return self.phi is not None

    @property
    def has_rates(self) -> bool:
        return self.rates_sp is not None

    def command(self, channel: str, K: float = 1.0) -> np.ndarray:
        """Command of ``channel`` [rad, or N for thrust with gain ``K``]."""
        if channel == "roll":
            return self.phi_d
        if channel == "pitch":
            return self.theta_d
        if channel in _RATE_COLS:
            return None if self.rates_sp is None else self.rates_sp[:, _RATE_COLS[channel]]
        return self.thrust_sp if K == 1.0 else K * self.thrust_sp

    @property
    def u4_per_kg_mps2(self) -> np.ndarray:
        """The measured thrust per unit mass ``-f_z`` [m/s²], whatever the mass."""
        if self.specific_thrust_mps2 is not None:
            return self.specific_thrust_mps2
        return self.u4_n / self.mass_kg

    def response(self, channel: str) -> np.ndarray:
        """Measured response of ``channel`` [rad, rad/s, or N]."""
        if channel in _RATE_COLS:
            return None if self.rates is None else self.rates[:, _RATE_COLS[channel]]
        return {"roll": self.phi, "pitch": self.theta, "thrust": self.u4_n}[channel]


#: what the one-line error adds when a format's log lacks a channel that its importer reads
#: from one message only (:mod:`hexaid.io.tlog`: ``thrust_sp`` is ``ATTITUDE_TARGET.thrust``)
_MISSING_HINTS = {
    ("tlog", "thrust_sp"): ("; a tlog has the thrust setpoint only in ATTITUDE_TARGET messages that use "
                            "their thrust, and this one has none (ground-station telemetry often lacks "
                            "them): use the vehicle's on-board log (ULog or DataFlash .bin)"),
}


def prepare_signals(flight: Flight, mass_kg: float | None, max_rate_hz: float = MAX_GRID_RATE_HZ,
                    attitude: bool = True, yaw: bool = False) -> IdentSignals:
    """Build :class:`IdentSignals` from a :class:`Flight`.

    ``mass_kg`` None (unknown): the thrust is per unit mass, ``u4 = -f_z`` [m/s²].
    ``attitude`` False leaves the attitude, its setpoint and the rates out (None; the
    attitude channels still set the grid): the same grid and thrust signals, for the in-air
    test alone (:func:`hexaid.dob.setup.airborne_intervals`), without the Euler angles.
    ``yaw`` True adds the yaw of the attitude and its setpoint (``psi``, ``psi_d``), which
    only the autopilot's cascade needs (0.2 CPU-s on a 60-minute 250 Hz log).

    Raises
    ------
    MissingSignalError
        When the log lacks the thrust setpoint or the IMU specific force (the thrust
        channel is needed for any identification).
    """
    for name in ("thrust_sp", "accel"):
        if not flight.has(name):
            have = ", ".join(sorted(n for n in flight.channels if flight.has(n))) or "none"
            hint = _MISSING_HINTS.get((flight.format, name), "")
            raise MissingSignalError(
                f"cannot identify: no '{name}' channel in this {flight.format} log "
                f"(needs thrust_sp and accel; channels found: {have}){hint}", path=flight.path)
    thr, acc = flight.channel("thrust_sp"), flight.channel("accel")
    att = flight.channels.get("attitude") if flight.has("attitude") else None
    asp = flight.channels.get("attitude_sp") if flight.has("attitude_sp") else None
    if att is None or asp is None:
        att = asp = None
    used: list[Channel] = [thr, acc] + ([att, asp] if att is not None else [])
    rates_hz = {c.name: c.rate_hz for c in used}
    for c in used:
        if len(c) < 10 or not c.rate_hz > 0:
            raise MissingSignalError(f"cannot identify: channel '{c.name}' has only {len(c)} "
                                     f"samples", path=flight.path)
    fs = grid_rate_hz(min(max(rates_hz.values()), max_rate_hz))
    t0 = max(c.t_s[0] for c in used)
    t1 = min(c.t_s[-1] for c in used)
    if not t1 - t0 > 1.0:
        raise MissingSignalError(
            f"cannot identify: {', '.join(c.name for c in used)} overlap for only "
            f"{max(t1 - t0, 0.0):.2f} s", path=flight.path)
    # grid aligned on the thrust setpoint's first sample at or after t0
    k0 = int(np.searchsorted(thr.t_s, t0 - 1e-9))
    start = float(thr.t_s[min(k0, len(thr) - 1)])
    n = int(np.floor((t1 - start) * fs + 1e-6)) + 1
    t = start + np.arange(n) / fs
    mass_known = mass_kg is not None
    mass_kg = float(mass_kg) if mass_known else 1.0
    f = acc.interp(t)
    u4 = -mass_kg * f[:, 2]
    sources = {c.name: c.source for c in used}
    thrust_sp = _on_grid(flight, thr, thr.values, t, sources)
    units = "N" if thr.units == "N" else "normalized"
    phi_d = theta_d = phi = theta = psi_d = psi = None
    if att is not None and asp is not None and attitude:
        # roll and pitch (quat_to_euler's values) ...
        phi_d, theta_d = _columns_on_grid(flight, asp, quat_to_roll_pitch(asp.values), t, sources)
        e = quat_to_roll_pitch(att.values)
        phi = np.interp(t, att.t_s, e[:, 0])
        theta = np.interp(t, att.t_s, e[:, 1])
        # ... and the yaw, not identified but part of the attitude error (unwrapped before
        # it is held or interpolated)
        if yaw:
            psi_d = _on_grid(flight, asp, np.unwrap(quat_to_euler(asp.values)[:, 2]), t, sources)
            psi = np.interp(t, att.t_s, np.unwrap(quat_to_euler(att.values)[:, 2]))
    pos_z = None
    if flight.has("position"):
        p = flight.channel("position")
        pos_z = np.interp(t, p.t_s, p.values[:, 2])
    hover = None
    if flight.has("hover_thrust"):
        h = flight.channel("hover_thrust")
        hover = hold(h.t_s, h.values, t)
    gy = flight.channel("gyro") if flight.has("gyro") else None
    gyro_on_grid = None          # the gyro on the grid, made once for the rates and the coupling
    rates_sp = rates = None
    if attitude and flight.has("rates_sp") and gy is not None:
        rs = flight.channel("rates_sp")
        if len(rs) >= 10 and rs.rate_hz > 0 and rs.t_s[0] < t[-1] and rs.t_s[-1] > t[0]:
            rates_sp = _on_grid(flight, rs, rs.values[:, :2], t, sources)
            gyro_on_grid = gy.interp(t)
            rates = gyro_on_grid[:, :2]
            rates_hz["rates_sp"], rates_hz["gyro"] = rs.rate_hz, gy.rate_hz
            if not (np.all(np.isfinite(rates_sp)) and np.all(np.isfinite(rates))):
                rates_sp = rates = None
    gyro = None
    if phi is not None and gy is not None and len(gy) >= 10:
        gyro = gy.interp(t) if gyro_on_grid is None else gyro_on_grid
        gyro = gyro if np.all(np.isfinite(gyro)) else None
    if not np.all(np.isfinite(u4)) or not np.all(np.isfinite(thrust_sp)):
        raise InputError("cannot identify: non-finite thrust setpoint or acceleration samples",
                         path=flight.path)
    return IdentSignals(
        t_s=t, fs_hz=float(fs), mass_kg=float(mass_kg), phi_d=phi_d, theta_d=theta_d,
        phi=phi, theta=theta, thrust_sp=thrust_sp, thrust_units=units, u4_n=u4,
        specific_thrust_mps2=-f[:, 2],
        accel_norm_mps2=norm_last(f), accel_xy_mps2=f[:, :2].copy(),
        position_z_m=pos_z, hover_thrust=hover,
        param_hover_thrust=_param_hover(flight.params),
        rates_hz=rates_hz, sources=sources, mass_known=mass_known,
        rates_sp=rates_sp, rates=rates, accel_filter_hz=_accel_filter_hz(flight), gyro=gyro,
        psi_d=psi_d, psi=psi,
    )


def _accel_filter_hz(flight: Flight) -> float:
    """The logged accelerometer's low-pass cut-off [Hz]: ArduPilot DataFlash logs write
    ``IMU.Acc*`` after ``INS_ACCEL_FILTER`` (second order, 20 Hz by default: its group
    delay, about 11 ms, would otherwise count as thrust delay); 0 for other logs."""
    if flight.format != "bin":
        return 0.0
    try:
        v = float(flight.params.get("INS_ACCEL_FILTER", 0.0))
    except (TypeError, ValueError):
        return 0.0
    return v if np.isfinite(v) and v > 0 else 0.0


def _param_hover(params: dict) -> float | None:
    for key in ("MPC_THR_HOVER", "MOT_THST_HOVER"):
        v = params.get(key)
        try:
            v = float(v)
        except (TypeError, ValueError):
            continue
        if 0.02 < v < 1.0:
            return v
    return None


def hover_level(sig: IdentSignals, scale_n: float | None = None) -> tuple[float | None, str]:
    """A hover thrust level in the setpoint's units and where it came from.

    Parameters
    ----------
    sig : IdentSignals
    scale_n : float, optional [N]
        The vehicle file's newtons per unit setpoint (m/s² per unit when the mass is
        unknown).

    Returns
    -------
    level : float or None
        ``m g`` [N] for a setpoint in newtons; else the median of the log's hover thrust
        estimate, the hover parameter, or ``m g / scale_n`` [normalised]; None when none
        is known.
    source : str
    """
    if sig.thrust_units == "N" and sig.mass_known:
        return sig.mass_kg * G_MPS2, "m g"
    if sig.hover_thrust is not None:
        h = sig.hover_thrust[np.isfinite(sig.hover_thrust) & (sig.hover_thrust > 0.02)]
        if h.size:
            return float(np.median(h)), "hover_thrust_estimate"
    if sig.param_hover_thrust is not None:
        return sig.param_hover_thrust, "hover thrust parameter"
    if scale_n:
        return sig.mass_kg * G_MPS2 / scale_n, "vehicle thrust.scale_N"
    return None, ""
