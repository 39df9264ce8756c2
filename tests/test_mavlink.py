"""MAVLink tlog / DataFlash importer against pymavlink's own parse, hand-made tlogs, damage."""

from __future__ import annotations

import contextlib
import functools
import io
import json
import struct
from collections import Counter, defaultdict
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest
from conftest import real_file, real_params
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as apm

from hexaid.cli import main
from hexaid.core.frames import G_MPS2
from hexaid.core.rotations import quat_to_euler
from hexaid.errors import HexaidError, InputError, LogFormatError
from hexaid.io.mavlink import read_mavlink
from hexaid.io.read import read_flight

TLOGS = real_params("*/*.tlog")
BINS = real_params("*/*.bin")


# ------------------------------------------------------------------ reference parse


@functools.lru_cache(maxsize=None)
def _ref(path: Path) -> dict:
    """pymavlink's robust parse: counts, bad chunks, message dicts per (src, type)."""
    m = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
    counts: Counter = Counter()
    inst: dict[str, Counter] = defaultdict(Counter)
    rows: dict[tuple, list[dict]] = defaultdict(list)
    hb: dict[tuple, tuple] = {}
    bad = 0
    while (msg := m.recv_msg()) is not None:
        t = msg.get_type()
        if t == "BAD_DATA":
            bad += 1
            continue
        counts[t] += 1
        if path.suffix == ".bin":
            rows[((0, 0), t)].append(msg.to_dict())
            continue
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        inst[t][f"{src[0]}:{src[1]}"] += 1
        if t == "HEARTBEAT":
            hb[src] = (msg.type, msg.autopilot)
        rows[(src, t)].append(msg.to_dict() | {"_rx": msg._timestamp})
    autopilot = next((s for s, (typ, ap) in hb.items() if ap != 8 and typ != 6), None)
    return {"counts": counts, "inst": inst, "rows": rows, "bad": bad, "ap": autopilot}


@functools.lru_cache(maxsize=None)
def _ours(path: Path):
    return read_flight(path)


def _expected(rows: list[dict], time_field: str, scale_t: float, cols, origin: float,
              scale: float = 1.0):
    """Reference samples like the importer keeps them: first of each stamp, time-sorted."""
    seen: dict[float, list[float]] = {}
    for r in rows:
        seen.setdefault(r[time_field] * scale_t - origin, [r[c] * scale for c in cols])
    t = np.array(sorted(seen))
    return t, np.array([seen[k] for k in sorted(seen)])


def _compare(flight, name: str, rows, time_field, scale_t, cols, scale=1.0, euler=False):
    ch = flight.channel(name)
    t_ref, v_ref = _expected(rows, time_field, scale_t, cols, flight.info["boot_time_origin_s"],
                             scale)
    v = quat_to_euler(ch.values) if euler else ch.values
    if flight.info.get("boot_segments", 1) == 1:
        np.testing.assert_allclose(ch.t_s, t_ref, rtol=0, atol=1e-9)
        if euler:
            d = np.angle(np.exp(1j * (v - v_ref)))
            assert np.max(np.abs(d)) < 1e-6
        else:
            np.testing.assert_allclose(v, v_ref, rtol=1e-12, atol=1e-12)
    else:  # boot segments joined on the receive clock: the same rows, times shifted
        assert np.all(np.diff(ch.t_s) > 0)
        assert len(ch) >= 0.99 * len(v_ref)
        ref32 = {tuple(r) for r in np.float32(v_ref).tolist()}
        ours32 = np.float32(v)
        if euler:  # yaw +-pi is the same angle
            ours32 = np.float32(np.angle(np.exp(1j * v)))
            ref32 |= {tuple(r) for r in np.float32(np.angle(np.exp(1j * v_ref))).tolist()}
        missing = [r for r in ours32.tolist() if tuple(r) not in ref32]
        assert not missing, missing[:3]


# ------------------------------------------------------------------ real tlogs


@pytest.mark.parametrize("path", TLOGS)
def test_tlog_counts_equal_pymavlink(path):
    ref, f = _ref(path), _ours(path)
    assert f.format == "tlog"
    assert {k: v.count for k, v in f.topics.items()} == dict(ref["counts"])
    for k, v in f.topics.items():
        assert v.instances == dict(ref["inst"][k])
        assert sum(v.instances.values()) == v.count
    bad_warn = [w for w in f.warnings if getattr(w, "code", None) == "bad-chunks"]
    if ref["bad"]:
        assert bad_warn and bad_warn[0].startswith(f"{ref['bad']} bad chunks skipped")
    else:
        assert not bad_warn
    assert f.info["bad_chunks"] == ref["bad"]


@pytest.mark.parametrize("path", TLOGS)
def test_tlog_values_equal_pymavlink(path):
    ref, f = _ref(path), _ours(path)
    src = ref["ap"]
    if src is None:
        pytest.skip("no autopilot in this log (checked in test_single_frame_capture)")
    assert (f.info["system"], f.info["component"]) == src
    rows = ref["rows"]
    checked = 0
    if rows.get((src, "ATTITUDE")):
        assert f.channels["attitude"].source.startswith("ATTITUDE.")
        _compare(f, "attitude", rows[(src, "ATTITUDE")], "time_boot_ms", 1e-3,
                 ("roll", "pitch", "yaw"), euler=True)
        checked += 1
    imu = next((m for m in ("SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3") if rows.get((src, m))),
               None)
    if imu:
        assert f.channels["accel"].source.startswith(imu + ".")
        _compare(f, "accel", rows[(src, imu)], "time_boot_ms", 1e-3, ("xacc", "yacc", "zacc"),
                 G_MPS2 * 1e-3)
        _compare(f, "gyro", rows[(src, imu)], "time_boot_ms", 1e-3, ("xgyro", "ygyro", "zgyro"),
                 1e-3)
        checked += 1
    elif rows.get((src, "RAW_IMU")):  # ArduPilot: RAW_IMU is in mG / mrad/s
        assert f.channels["accel"].source.startswith("RAW_IMU.")
        assert any("RAW_IMU" in w for w in f.warnings)
        _compare(f, "accel", rows[(src, "RAW_IMU")], "time_usec", 1e-6, ("xacc", "yacc", "zacc"),
                 G_MPS2 * 1e-3)
        checked += 1
    if rows.get((src, "LOCAL_POSITION_NED")):
        lp = rows[(src, "LOCAL_POSITION_NED")]
        _compare(f, "position", lp, "time_boot_ms", 1e-3, ("x", "y", "z"))
        _compare(f, "velocity", lp, "time_boot_ms", 1e-3, ("vx", "vy", "vz"))
        checked += 1
    else:
        assert "position" not in f.channels
    expected_params = {r["param_id"]: r["param_value"] for r in rows.get((src, "PARAM_VALUE"), [])}
    assert f.params == pytest.approx(expected_params)
    assert checked >= 2
    # the receive stamps are metadata only
    first_rx = datetime.fromtimestamp(f.info["receive_time_start_s"], tz=timezone.utc)
    assert f.start_time_utc == first_rx
    assert 0 <= f.info["link_latency_s"] < 2.0


def test_dronekit_reboot_is_joined_and_reported():
    path = real_file("dronekit-python/flight.tlog")
    f, ref = _ours(path), _ref(path)
    assert f.info["boot_segments"] == 2
    (jump,) = [w for w in f.warnings if getattr(w, "code", None) == "time-jump"]
    assert jump.seconds == pytest.approx(279.402, abs=5e-4) and "went backwards (reboot?)" in jump
    assert f.info["system"] == 1 and "51:68" in f.topics["RADIO_STATUS"].instances
    att = f.channel("attitude")
    assert np.all(np.diff(att.t_s) > 0)
    # across the reboot the joined clock advances like the receive clock
    rows = ref["rows"][((1, 1), "ATTITUDE")]
    k = next(i for i in range(1, len(rows))
             if rows[i]["time_boot_ms"] < rows[i - 1]["time_boot_ms"])
    rx_gap = rows[k]["_rx"] - rows[k - 1]["_rx"]
    j = int(np.argmax(np.diff(att.t_s)))
    assert att.t_s[j + 1] - att.t_s[j] == pytest.approx(rx_gap, abs=0.5)
    assert rx_gap > 10


def test_truncated_tlog_ends_in_partial_packet():
    path = real_file("mavlink-logs/20211202-133659.tlog")
    f = _ours(path)
    assert path.stat().st_size == 32768
    assert f.info["bad_chunks"] == 1
    assert f.topics["ATTITUDE"].count == 29


def test_single_frame_capture():
    path = real_file("pymavlink/capture.mav2.battery_status.tlog")
    f = read_flight(path)
    assert {k: v.count for k, v in f.topics.items()} == {"BATTERY_STATUS": 1}
    assert f.topics["BATTERY_STATUS"].instances == {"1:1": 1}
    assert f.channels == {} and f.duration_s == 0.0 and f.start_time_utc is None
    assert any("no autopilot HEARTBEAT" in w for w in f.warnings)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["info", str(path), "--json", "-"]) == 0
    js = json.loads(out.getvalue())
    assert js["format"] == "tlog" and js["topics"]["BATTERY_STATUS"]["count"] == 1


def test_system_selection_on_a_three_system_log():
    path = real_file("code-lever-mavlink-log/2013-10-13 18-50-10.tlog")
    f = _ours(path)
    ref = _ref(path)
    assert f.info["system"] == 1
    assert f.topics["HEARTBEAT"].instances == dict(ref["inst"]["HEARTBEAT"])
    assert set(f.topics["HEARTBEAT"].instances) == {"1:1", "255:190"}
    assert f.topics["RADIO"].instances == {"51:68": 629}
    with pytest.raises(InputError, match="no messages from MAVLink system 7"):
        read_mavlink(path, system=7)


# ------------------------------------------------------------------ DataFlash .bin


@pytest.mark.parametrize("path", BINS)
def test_bin_counts_and_values_equal_pymavlink(path):
    ref, f = _ref(path), _ours(path)
    assert f.format == "bin"
    assert {k: v.count for k, v in f.topics.items()} == dict(ref["counts"])
    rows = ref["rows"]
    origin = f.info["boot_time_origin_s"]
    imu0 = [r for r in rows[((0, 0), "IMU")] if r["I"] == 0]
    acc = f.channel("accel")
    np.testing.assert_allclose(acc.t_s, [r["TimeUS"] * 1e-6 - origin for r in imu0], atol=1e-9)
    np.testing.assert_array_equal(acc.values, [[r["AccX"], r["AccY"], r["AccZ"]] for r in imu0])
    np.testing.assert_array_equal(f.channel("gyro").values,
                                  [[r["GyrX"], r["GyrY"], r["GyrZ"]] for r in imu0])
    att = rows[((0, 0), "ATT")]
    e = np.degrees(quat_to_euler(f.channel("attitude").values))
    e_ref = np.array([[r["Roll"], r["Pitch"], r["Yaw"]] for r in att])
    assert np.max(np.abs((e - e_ref + 180) % 360 - 180)) < 1e-9
    e_sp = np.degrees(quat_to_euler(f.channel("attitude_sp").values))
    e_sp_ref = np.array([[r["DesRoll"], r["DesPitch"], r["DesYaw"]] for r in att])
    assert np.max(np.abs((e_sp - e_sp_ref + 180) % 360 - 180)) < 1e-9
    ctun = rows[((0, 0), "CTUN")]
    np.testing.assert_array_equal(f.channel("hover_thrust").values, [r["ThH"] for r in ctun])
    # the thrust command is the throttle out (RATE.AOut where RATE is logged faster, else ThO)
    rate = rows.get(((0, 0), "RATE"), [])
    if len(rate) > 1.5 * len(ctun) and all("AOut" in r for r in rate):
        np.testing.assert_array_equal(f.channel("thrust_sp").values, [r["AOut"] for r in rate])
    else:
        np.testing.assert_array_equal(f.channel("thrust_sp").values, [r["ThO"] for r in ctun])
    xkf = [r for r in rows[((0, 0), "XKF1")] if r["C"] == 0]
    np.testing.assert_array_equal(f.channel("position").values,
                                  [[r["PN"], r["PE"], r["PD"]] for r in xkf])
    assert f.params == {r["Name"]: r["Value"] for r in rows[((0, 0), "PARM")]}
    assert f.topics["IMU"].instances == {"0": 10, "1": 10}


# ------------------------------------------------------------------ hand-made tlogs

EPOCH_S = 1_767_225_600.0  # 2026-01-01T00:00:00Z


class _Tlog:
    """Records (receive time, frame) of several MAVLink senders, written in receive order."""

    def __init__(self) -> None:
        self.recs: list[tuple[float, int, bytes]] = []
        self.links: dict[tuple[int, int], apm.MAVLink] = {}

    def add(self, rx_s: float, src: tuple[int, int], msg) -> None:
        link = self.links.setdefault(src, apm.MAVLink(None, srcSystem=src[0],
                                                      srcComponent=src[1]))
        self.recs.append((rx_s, len(self.recs), msg.pack(link)))

    def write(self, path: Path) -> Path:
        with open(path, "wb") as fh:
            for rx, _, frame in sorted(self.recs):
                fh.write(struct.pack(">Q", int(round(rx * 1e6))) + frame)
        return path


def _made_tlog(path: Path):
    rng = np.random.default_rng(4)
    log = _Tlog()
    lat = {}

    def rx(boot_s: float) -> float:
        j = float(rng.exponential(0.01))
        lat.setdefault("all", []).append(j)
        lat.setdefault("rx", []).append(EPOCH_S + boot_s + 0.02 + j)
        return lat["rx"][-1]

    v = (1, 1)
    for k in range(3):
        b = 1.0 + k
        log.add(rx(b), v, apm.MAVLink_heartbeat_message(13, 12, 0, 0, 4, 3))
        log.add(rx(b), (255, 190), apm.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        log.add(rx(b), (2, 1), apm.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))
    log.add(rx(1.0), (2, 1), apm.MAVLink_attitude_message(1500, 0.1, 0.2, 0.3, 0, 0, 0))
    log.add(rx(1.0), v, apm.MAVLink_param_value_message(b"MPC_XY_P", 0.95, 9, 1, 0))
    n = 200
    t_imu = 1.0 + 0.01 * np.arange(n)
    acc = np.float32(np.stack([np.sin(t_imu), np.cos(t_imu), -G_MPS2 + 0.1 * t_imu], 1))
    for k in range(n):
        log.add(rx(t_imu[k]), v, apm.MAVLink_highres_imu_message(
            int(round(t_imu[k] * 1e6)), *acc[k], 0.01 * k, -0.02, 0.03, 0, 0, 0, 0, 0, 0, 0,
            0b111111, 0))
    m = 100
    t50 = 1.0 + 0.02 * np.arange(m)
    q = np.stack([np.cos(0.1 * t50), np.sin(0.1 * t50), 0 * t50, 0 * t50], 1).astype(np.float32)
    mask_att = np.where(np.arange(m) % 4 == 3, 128, 0) | np.where(np.arange(m) % 5 == 4, 64, 0)
    for k in range(m):
        ms = int(round(t50[k] * 1e3))
        log.add(rx(t50[k]), v, apm.MAVLink_attitude_quaternion_message(ms, *q[k], 0, 0, 0))
        q_sp = [0.0, 0.0, 0.0, 0.0] if mask_att[k] & 128 else list(q[k])
        thr = 9.9 if mask_att[k] & 64 else 0.5 + 0.001 * k
        log.add(rx(t50[k]), v, apm.MAVLink_attitude_target_message(
            ms, int(mask_att[k]) | 7, q_sp, 0, 0, 0, thr))
    p = 40
    t20 = 1.0 + 0.05 * np.arange(p)
    for k in range(p):
        ms = int(round(t20[k] * 1e3))
        frame = 8 if k == 7 else 1   # MAV_FRAME_BODY_NED: not a NED setpoint
        mask = 0 if k < p // 2 else 64 | 128 | 256
        a = 99.0 if mask else 0.1 * k
        log.add(rx(t20[k]), v, apm.MAVLink_position_target_local_ned_message(
            ms, frame, mask, k, 2 * k, -3.0, 0.5, 0, 0, a, -a, 0.2, 0, 0))
        log.add(rx(t20[k]), v, apm.MAVLink_local_position_ned_message(
            ms, 0.1 * k, 0.2 * k, -1.0, 1.0, 2.0, -0.1))
        log.add(rx(t20[k]), v, apm.MAVLink_debug_vect_message(
            b"DOB_DHAT", int(round(t20[k] * 1e6)), 0.5, -0.25, 0.125 * k))
        log.add(rx(t20[k]), v, apm.MAVLink_debug_vect_message(
            b"DOB_ACMD", int(round(t20[k] * 1e6)), 1.0, 2.0, 3.0))
    log.write(path)
    return {"acc": acc, "t_imu": t_imu, "q": q, "mask_att": mask_att, "t50": t50, "t20": t20,
            "jitter": np.array(lat["all"]), "rx_first": min(lat["rx"])}


def test_hand_made_tlog_channels_times_masks(tmp_path):
    path = tmp_path / "made.tlog"
    truth = _made_tlog(path)
    f = read_flight(path)
    assert f.info["system"] == 1 and f.info["component"] == 1
    assert any("several autopilot systems (1, 2)" in w for w in f.warnings)
    assert f.topics["HEARTBEAT"].instances == {"1:1": 3, "2:1": 3, "255:190": 3}
    assert f.topics["HEARTBEAT"].count == 9
    # times are the vehicle's boot clock, origin = its earliest boot time (1.0 s)
    acc = f.channel("accel")
    np.testing.assert_allclose(acc.t_s, truth["t_imu"] - 1.0, atol=1e-9)
    np.testing.assert_array_equal(acc.values, truth["acc"])
    q64 = truth["q"].astype(np.float64)
    np.testing.assert_allclose(f.channel("attitude").values,
                               q64 / np.linalg.norm(q64, axis=1, keepdims=True), atol=1e-15)
    mask = truth["mask_att"]
    asp, tsp = f.channel("attitude_sp"), f.channel("thrust_sp")
    assert len(asp) == int(np.sum(mask & 128 == 0))
    np.testing.assert_allclose(asp.t_s, truth["t50"][mask & 128 == 0] - 1.0, atol=1e-9)
    assert len(tsp) == int(np.sum(mask & 64 == 0)) and np.all(tsp.values < 1.0)
    # POSITION_TARGET_LOCAL_NED: acceleration ignored in the second half, frame 8 skipped
    acc_sp, pos_sp = f.channel("accel_sp"), f.channel("position_sp")
    assert len(acc_sp) == 19 and np.all(np.abs(acc_sp.values) < 50)
    assert len(pos_sp) == 39
    np.testing.assert_allclose(pos_sp.values[:7, 1], 2 * np.arange(7))
    assert any("frames [8]" in w for w in f.warnings)
    np.testing.assert_allclose(f.channel("dob_d_hat").values[:, 2], 0.125 * np.arange(40))
    np.testing.assert_allclose(f.channel("accel_sp_dob").values, [[1.0, 2.0, 3.0]] * 40)
    assert f.params == {"MPC_XY_P": pytest.approx(0.95)}
    # receive stamps: metadata only; latency above the fastest message
    assert f.start_time_utc.timestamp() == pytest.approx(truth["rx_first"], abs=1e-6)
    assert f.info["link_latency_s"] == pytest.approx(np.median(truth["jitter"]), abs=0.003)
    # another system on request
    f2 = read_mavlink(path, system=2)
    assert f2.info["system"] == 2 and len(f2.channels["attitude"]) == 1
    assert "accel" not in f2.channels
    with pytest.raises(InputError, match="component 1:5"):
        read_mavlink(path, system=1, component=5)


@pytest.mark.parametrize("kind", ["reboot", "wrap"])
def test_boot_clock_going_backwards_is_joined(tmp_path, kind):
    log = _Tlog()
    first = 0.0 if kind == "reboot" else 4294960.0     # near the uint32 ms wrap
    for k in range(100):                               # 10 s at 10 Hz
        b = first + 0.1 * k
        log.add(EPOCH_S + 0.1 * k, (1, 1), apm.MAVLink_attitude_message(
            int(round(b * 1e3)) % 2**32, 0.01 * k, 0, 0, 0, 0, 0))
    gap = 3.0 if kind == "reboot" else 0.1
    for k in range(50):
        b = 0.5 + 0.1 * k if kind == "reboot" else (first + 10.0 + 0.1 * k)
        log.add(EPOCH_S + 9.9 + gap + 0.1 * k, (1, 1), apm.MAVLink_attitude_message(
            int(round(b * 1e3)) % 2**32, 1.0 + 0.01 * k, 0, 0, 0, 0, 0))
    f = read_flight(log.write(tmp_path / f"{kind}.tlog"))
    att = f.channel("attitude")
    word = "went backwards" if kind == "reboot" else "wrapped"
    assert any(word in w for w in f.warnings), f.warnings
    assert len(att) == 150 and np.all(np.diff(att.t_s) > 0)
    np.testing.assert_allclose(att.t_s[100], att.t_s[99] + gap, atol=1e-6)
    np.testing.assert_allclose(quat_to_euler(att.values)[100:, 0], 1.0 + 0.01 * np.arange(50),
                               atol=1e-6)


# ------------------------------------------------------------------ damage


def _info(path: Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["info", str(path), "--json", "-"])
    return rc, out.getvalue(), err.getvalue()


def test_flipped_bytes_and_truncation_give_warnings_not_tracebacks(tmp_path):
    src = real_file("mavlink-logs/20211125-124019.tlog")
    data = bytearray(src.read_bytes())
    n_ref = sum(_ref(src)["counts"].values())
    rng = np.random.default_rng(7)
    flipped = bytearray(data)
    for i in rng.integers(0, len(data), 40):
        flipped[i] ^= 0xFF
    p = tmp_path / "flipped.tlog"
    p.write_bytes(flipped)
    f = read_flight(p)
    assert any(getattr(w, "code", None) == "bad-chunks" for w in f.warnings)
    assert 0.9 * n_ref < sum(t.count for t in f.topics.values()) < n_ref
    rc, out, err = _info(p)
    assert rc == 0 and "bad chunks skipped" in out and "Traceback" not in err
    for cut in (100, 5000, 77777):
        c = tmp_path / f"cut{cut}.tlog"
        c.write_bytes(data[:cut])
        rc, out, err = _info(c)
        assert rc == 0, err
        js = json.loads(out)
        assert 0 < sum(t["count"] for t in js["topics"].values()) < n_ref


@pytest.mark.parametrize("content", [b"", b"\x00" * 8, bytes(range(256)) * 40])
def test_garbage_tlog_is_a_log_format_error(tmp_path, content):
    p = tmp_path / "junk.tlog"
    p.write_bytes(content)
    with pytest.raises(LogFormatError, match="junk.tlog"):
        read_flight(p)
    rc, out, err = _info(p)
    assert rc == 2 and err.count("\n") == 1 and "junk.tlog" in err and "Traceback" not in err


def test_damaged_bin_never_tracebacks(tmp_path):
    src = real_file("methodic-configurator/backend_log_80k.bin")
    data = bytearray(src.read_bytes())
    rng = np.random.default_rng(3)
    for i in rng.integers(20000, len(data), 30):
        data[i] ^= 0x5A
    for name, blob in (("flip.bin", bytes(data)), ("cut.bin", bytes(data[:30001])),
                       ("junk.bin", b"\xa3\x95" + bytes(500))):
        p = tmp_path / name
        p.write_bytes(blob)
        try:
            f = read_flight(p)
        except HexaidError as exc:
            assert name in str(exc)
        else:
            assert f.format == "bin" and f.topics
        rc, out, err = _info(p)
        assert rc in (0, 2) and "Traceback" not in err

