"""tlog messages -> canonical channels: one small reader per message group, in a table.

Each reader of :data:`CHANNEL_READERS` takes the chosen source's rows of its message types
(:func:`pick`) from the scan of :mod:`hexaid.io.tlog`, puts them on the system's boot clock
(:meth:`ChannelContext.times`) and keeps the channel's raw samples
(:meth:`ChannelContext.put`); :mod:`hexaid.io.tlog` documents the mapping and builds the
channels.  Each message type's rows and temporaries are freed when its reader returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hexaid.core.frames import G_MPS2
from hexaid.core.rotations import euler_to_quat
from hexaid.errors import notice
from hexaid.io.pages import trim_heap
from hexaid.io.tlog_clock import BootClock, valid_rx

__all__ = ["ChannelContext", "CHANNEL_READERS", "pick", "WANTED", "MAV_AUTOPILOT_INVALID",
           "MAV_AUTOPILOT_ARDUPILOTMEGA", "MAV_AUTOPILOT_PX4", "MAV_TYPE_GCS",
           "MAV_FRAME_LOCAL_NED"]

MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_GCS = 6
MAV_FRAME_LOCAL_NED = 1

#: ATTITUDE_TARGET type_mask bits
_AT_THRUST_IGNORE = 64
_AT_ATTITUDE_IGNORE = 128
#: POSITION_TARGET_LOCAL_NED type_mask bits (x, y, z ignore for position, velocity, accel)
_PT_POS_IGNORE = 1 | 2 | 4
_PT_VEL_IGNORE = 8 | 16 | 32
_PT_ACC_IGNORE = 64 | 128 | 256
_PT_FORCE_SET = 512

_MG_TO_MPS2 = G_MPS2 * 1e-3
_UNIX_EPOCH_US = 1e15          # time_usec above this is Unix time, not time since boot
#: message type -> fields kept for the channel mapping (time field first)
WANTED: dict[str, tuple[str, ...]] = {
    "HIGHRES_IMU": ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
                    "fields_updated", "id"),
    "SCALED_IMU": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"),
    "SCALED_IMU2": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"),
    "SCALED_IMU3": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"),
    "RAW_IMU": ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "id"),
    "ATTITUDE_QUATERNION": ("time_boot_ms", "q1", "q2", "q3", "q4"),
    "ATTITUDE": ("time_boot_ms", "roll", "pitch", "yaw"),
    "ATTITUDE_TARGET": ("time_boot_ms", "type_mask", "q", "thrust"),
    "LOCAL_POSITION_NED": ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz"),
    "POSITION_TARGET_LOCAL_NED": ("time_boot_ms", "coordinate_frame", "type_mask",
                                  "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz"),
    "DEBUG_VECT": ("time_usec", "name", "x", "y", "z"),
    "PARAM_VALUE": ("param_id", "param_value", "param_type"),
}
_DEBUG_VECT_CHANNELS = {"DOB_DHAT": "dob_d_hat", "DOB_ACMD": "accel_sp_dob"}


def pick(sc: Any, src: tuple[int, int], mtype: str, strict: bool) -> tuple[Any, str]:
    """Rows of ``mtype`` from ``src`` (or the system's other busiest component), taken out
    of ``sc.data`` for every source (each type is read once: its decoded messages are
    freed as soon as its channels are built)."""
    from hexaid.io.tlog_rows import Rows

    rows = sc.data.get(src, {}).get(mtype, Rows.empty(len(WANTED[mtype])))
    best: tuple[Any, str] = (rows, f"{src[0]}:{src[1]}")
    if not (rows or strict):
        best = (Rows.empty(len(WANTED[mtype])), "")
        for (s, c), per in sc.data.items():
            if s == src[0] and mtype in per and len(per[mtype]) > len(best[0]):
                best = (per[mtype], f"{s}:{c}")
    for per in sc.data.values():
        per.pop(mtype, None)
    return best


@dataclass
class ChannelContext:
    """What the channel readers of one tlog share: the scan, the chosen source, its clock."""

    sc: Any                      # hexaid.io.tlog._Scan
    src: tuple[int, int]
    strict: bool
    clock: BootClock
    boot_epoch_s: float | None
    autopilot: int | None
    warnings: list[str]
    raw: dict[str, tuple[np.ndarray, np.ndarray, str, str]] = field(default_factory=dict)

    def pick(self, mtype: str):
        """The rows of ``mtype`` from the chosen source (:func:`_pick`)."""
        return pick(self.sc, self.src, mtype, self.strict)[0]

    def times(self, rows, mtype: str, field_name: str) -> np.ndarray:
        """The rows' times on the system's continuous boot clock [s]."""
        clock, warnings, boot_epoch_s = self.clock, self.warnings, self.boot_epoch_s
        rx, v = rows.rx, rows.col(0, np.float64)
        if field_name == "time_boot_ms":
            return clock.align(rx, v * 1e-3)
        t = v * 1e-6
        if np.nanmedian(v) > _UNIX_EPOCH_US:
            if boot_epoch_s is not None:
                warnings.append(notice("clock-converted",
                                       f"{mtype}.time_usec is Unix time: converted to boot time "
                                       "with SYSTEM_TIME"))
                t = t - boot_epoch_s
            else:
                warnings.append(notice("clock-converted",
                                       f"{mtype}.time_usec is Unix time and there is no SYSTEM_TIME: "
                                       "its samples are placed on the boot clock by the receive "
                                       "offset"))
                ok = valid_rx(rx)
                t = t - float(np.median(t[ok] - rx[ok])) - float(np.median(clock.rx - clock.boot)
                                                                 if clock.boot.size else 0.0)
        return clock.align(rx, t)

    def put(self, name: str, t: np.ndarray, v: np.ndarray, source: str, units: str) -> None:
        """Keep a channel's raw samples (made a :class:`Channel` at the end)."""
        self.raw[name] = (t, v, source, units)
        trim_heap()


# each message type's channels in a function of its own: its decoded rows and
# temporaries are freed on return, before the next type's are made

def _imu(ctx: ChannelContext) -> None:
    # --- IMU
    imu_done = False
    rows = ctx.pick("HIGHRES_IMU")
    if rows:
        ids = rows.col(8, np.int64)
        rows = rows.take(ids == ids.min())
        fu = rows.col(7, np.int64)
        f = rows.block(1, 7)
        t = ctx.times(rows, "HIGHRES_IMU", "time_usec")
        if np.all(fu == 0):
            acc_ok = gyr_ok = np.ones(len(rows), dtype=bool)
        else:
            acc_ok, gyr_ok = (fu & 0b111) == 0b111, (fu & 0b111000) == 0b111000
        ctx.put("accel", t[acc_ok], f[acc_ok, :3], f"HIGHRES_IMU[{ids.min()}].xacc..zacc", "m/s^2")
        ctx.put("gyro", t[gyr_ok], f[gyr_ok, 3:], f"HIGHRES_IMU[{ids.min()}].xgyro..zgyro", "rad/s")
        imu_done = True
    for mtype in ("SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3"):
        if imu_done:
            break
        rows = ctx.pick(mtype)
        if rows:
            f = rows.block(1, 7)
            t = ctx.times(rows, mtype, "time_boot_ms")
            ctx.put("accel", t, f[:, :3] * _MG_TO_MPS2, f"{mtype}.xacc..zacc (mG)", "m/s^2")
            ctx.put("gyro", t, f[:, 3:] * 1e-3, f"{mtype}.xgyro..zgyro (mrad/s)", "rad/s")
            imu_done = True
    if not imu_done:
        rows = ctx.pick("RAW_IMU")
        if rows and ctx.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
            ids = rows.col(7, np.int64)
            rows = rows.take(ids == ids.min())
            f = rows.block(1, 7)
            t = ctx.times(rows, "RAW_IMU", "time_usec")
            ctx.put("accel", t, f[:, :3] * _MG_TO_MPS2, "RAW_IMU.xacc..zacc (ArduPilot mG)", "m/s^2")
            ctx.put("gyro", t, f[:, 3:] * 1e-3, "RAW_IMU.xgyro..zgyro (ArduPilot mrad/s)", "rad/s")
            ctx.warnings.append(notice("unit-assumed", "accel/gyro from RAW_IMU, assuming ArduPilot's "
                                       "scaling (mG, mrad/s); no HIGHRES_IMU or SCALED_IMU in the log"))
        elif rows:
            ctx.warnings.append(notice("channel-omitted", "RAW_IMU skipped: raw sensor counts of a "
                                       "non-ArduPilot autopilot have no known scale; no accel/gyro channel"))

def _attitude(ctx: ChannelContext) -> None:
    # --- attitude
    rows = ctx.pick("ATTITUDE_QUATERNION")
    if rows:
        q = rows.block(1, 5)
        ctx.put("attitude", ctx.times(rows, "ATTITUDE_QUATERNION", "time_boot_ms"), q,
            "ATTITUDE_QUATERNION.q1..q4", "1")
    else:
        rows = ctx.pick("ATTITUDE")
        if rows:
            e = rows.block(1, 4)
            ctx.put("attitude", ctx.times(rows, "ATTITUDE", "time_boot_ms"), euler_to_quat(e),
                "ATTITUDE.roll,pitch,yaw (ZYX Euler -> quaternion)", "1")

def _attitude_target(ctx: ChannelContext) -> None:
    rows = ctx.pick("ATTITUDE_TARGET")
    if rows:
        t = ctx.times(rows, "ATTITUDE_TARGET", "time_boot_ms")
        mask = rows.col(1, np.int64)
        q = rows.col(2, np.float64).reshape(len(rows), -1)
        thr = rows.col(3, np.float64)
        a_ok = (mask & _AT_ATTITUDE_IGNORE) == 0
        t_ok = (mask & _AT_THRUST_IGNORE) == 0
        if a_ok.any():
            ctx.put("attitude_sp", t[a_ok], q[a_ok], "ATTITUDE_TARGET.q", "1")
        if t_ok.any():
            ctx.put("thrust_sp", t[t_ok], thr[t_ok], "ATTITUDE_TARGET.thrust", "normalized")

def _position(ctx: ChannelContext) -> None:
    rows = ctx.pick("LOCAL_POSITION_NED")
    if rows:
        t = ctx.times(rows, "LOCAL_POSITION_NED", "time_boot_ms")
        f = rows.block(1, 7)
        ctx.put("position", t, f[:, :3], "LOCAL_POSITION_NED.x,y,z", "m")
        ctx.put("velocity", t, f[:, 3:], "LOCAL_POSITION_NED.vx,vy,vz", "m/s")

def _position_target(ctx: ChannelContext) -> None:
    rows = ctx.pick("POSITION_TARGET_LOCAL_NED")
    if rows:
        t = ctx.times(rows, "POSITION_TARGET_LOCAL_NED", "time_boot_ms")
        frame = rows.col(1, np.int64)
        mask = rows.col(2, np.int64)
        f = rows.block(3, 12)
        ned = frame == MAV_FRAME_LOCAL_NED
        if (~ned).any():
            ctx.warnings.append(notice("samples-dropped",
                                       f"POSITION_TARGET_LOCAL_NED: {int((~ned).sum())} messages in "
                                       f"frames {sorted(set(frame[~ned].tolist()))} (not LOCAL_NED) skipped"))
        for name, bits, cols, unit, extra in (
                ("position_sp", _PT_POS_IGNORE, slice(0, 3), "m", 0),
                ("velocity_sp", _PT_VEL_IGNORE, slice(3, 6), "m/s", 0),
                ("accel_sp", _PT_ACC_IGNORE, slice(6, 9), "m/s^2", _PT_FORCE_SET)):
            ok = ned & ((mask & (bits | extra)) == 0)
            partial = ned & ((mask & bits) != 0) & ((mask & bits) != bits)
            if partial.any():
                ctx.warnings.append(notice("samples-dropped",
                                           f"POSITION_TARGET_LOCAL_NED: {int(partial.sum())} {name} "
                                           "samples with only some axes set were skipped"))
            if ok.any():
                lab = {"position_sp": "x,y,z", "velocity_sp": "vx,vy,vz",
                       "accel_sp": "afx,afy,afz"}[name]
                ctx.put(name, t[ok], f[ok, cols], f"POSITION_TARGET_LOCAL_NED.{lab}", unit)

def _debug_vect(ctx: ChannelContext) -> None:
    rows = ctx.pick("DEBUG_VECT")
    vec_names = np.asarray(rows.col(1)) if rows else None     # str or object (few distinct)
    labels = set(vec_names.tolist()) if rows else set()
    for vec_name, ch in _DEBUG_VECT_CHANNELS.items():
        hit = np.zeros(len(rows), dtype=bool)
        for lab in labels:
            if str(lab).rstrip("\x00") == vec_name:
                hit |= vec_names == lab
        sel = rows.take(hit) if rows else rows
        if sel:
            ctx.put(ch, ctx.times(sel, "DEBUG_VECT", "time_usec"), sel.block(2, 5),
                f"DEBUG_VECT[{vec_name}].x,y,z", "m/s^2")

#: the channel readers, in the order they run (their warnings come in this order)
CHANNEL_READERS = (_imu, _attitude, _attitude_target, _position, _position_target, _debug_vect)
