"""Round trips of the three log writers through the reference readers.

A seeded synthetic :class:`TopicLog` (all topics, a few seconds, jittered timestamps) is
written as ULog, tlog and MCAP and read back with pyulog, pymavlink and mcap_ros2; every
value must come back as written (float32 exact; tlog ``time_boot_ms`` within 0.5 ms).
"""

from __future__ import annotations

import struct
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import pyulog
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from pymavlink import mavutil

from hexaid.core.rotations import quat_to_euler
from hexaid.errors import InputError
from hexaid.sim.px4_topics import OLD_ATTITUDE_SETPOINT, ROS2_TYPES, TOPICS, TopicLog, empty_topic
from hexaid.sim.write_mcap import ros2_msgdef, write_mcap
from hexaid.sim.write_tlog import write_tlog
from hexaid.sim.write_ulog import ULOG_FIELD_DTYPES, ULOG_MAGIC, write_ulog
from hexaid.sim.writers import LOG_EXTENSIONS, write_log

RATES_HZ = {
    "sensor_combined": 250, "vehicle_attitude": 250, "vehicle_attitude_setpoint": 250,
    "vehicle_thrust_setpoint": 250, "vehicle_local_position": 100,
    "vehicle_local_position_setpoint": 50, "trajectory_setpoint": 50,
    "hover_thrust_estimate": 10, "dob_status": 250,
}
PARAMS = {"MPC_THR_HOVER": 0.42, "SDLOG_PROFILE": 3, "MPC_XY_P": 0.95, "COM_RC_LOSS_T": -7}
INFO = {"sys_name": "PX4", "ver_sw": "8f5b2d1e", "sys_mav_type": 13, "ver_sw_release": 0x010E03FF}


def _fill(fields: dict[str, np.ndarray], rng: np.random.Generator) -> None:
    for name, value in fields.items():
        if name == "timestamp":
            continue
        if value.dtype == np.bool_:
            value[...] = rng.random(value.shape) < 0.5
        elif value.dtype.kind in "ui":
            hi = min(np.iinfo(value.dtype).max, 1_000_000)
            value[...] = rng.integers(0, hi, value.shape, endpoint=True)
        else:
            value[...] = rng.normal(0.0, 3.0, value.shape)


def make_log(duration_s: float = 3.0, seed: int = 7, old_setpoint: bool = False,
             rates_hz: dict[str, int] = RATES_HZ) -> TopicLog:
    """A synthetic log: all topics, jittered µs timestamps, random but seeded values."""
    rng = np.random.default_rng(seed)
    topics, schemas = {}, dict(TOPICS)
    if old_setpoint:
        schemas["vehicle_attitude_setpoint"] = OLD_ATTITUDE_SETPOINT
    for topic, rate in rates_hz.items():
        n = int(duration_s * rate)
        fields = empty_topic(topic, n, schemas[topic])
        _fill(fields, rng)
        period = 1_000_000 // rate
        fields["timestamp"][:] = (200_123 + np.arange(n) * period
                                  + rng.integers(0, period // 2, n))
        for quat in ("q", "q_d", "delta_q_reset"):
            if quat in fields:
                fields[quat] /= np.linalg.norm(fields[quat], axis=1, keepdims=True)
        topics[topic] = fields
    sc = topics["sensor_combined"]
    sc["accelerometer_timestamp_relative"][:] = rng.integers(-900, 900, len(sc["timestamp"]))
    sp = topics["vehicle_local_position_setpoint"]
    sp["x"][::3] = np.nan   # PX4 marks unused setpoints with NaN
    sp["yaw"][1::4] = np.nan
    if old_setpoint:
        att = topics["vehicle_attitude_setpoint"]
        att["roll_body"][:] = rng.uniform(-0.5, 0.5, len(att["roll_body"]))
        att["pitch_body"][:] = rng.uniform(-0.5, 0.5, len(att["roll_body"]))
        att["yaw_body"][:] = rng.uniform(-3.0, 3.0, len(att["roll_body"]))
        att["thrust"][:] = rng.uniform(0.2, 0.8, len(att["roll_body"]))
    return TopicLog(topics=topics, schemas=schemas, params=dict(PARAMS), info=dict(INFO),
                    start_time_utc_us=1_767_225_600_123_456, link_latency_us=23_456)


@pytest.fixture(scope="module")
def log() -> TopicLog:
    return make_log()


@pytest.fixture(scope="module")
def old_log() -> TopicLog:
    return make_log(old_setpoint=True, seed=11)


# ----------------------------------------------------------------------------- ULog


def _ulog_data_timestamps(path: Path) -> list[tuple[int, int]]:
    """(msg_id, timestamp) of every 'D' message, in file order (a minimal spec reader)."""
    raw = path.read_bytes()
    assert raw[:7] == ULOG_MAGIC and raw[7] == 1
    pos, out = 16, []
    while pos < len(raw):
        size, kind = struct.unpack_from("<HB", raw, pos)
        if kind == ord("D"):
            out.append(struct.unpack_from("<HQ", raw, pos + 3))
        pos += 3 + size
    assert pos == len(raw)
    return out


@pytest.mark.parametrize("old", [False, True], ids=["v1.14", "old_setpoint"])
def test_ulog_round_trip(tmp_path, log, old_log, old):
    src = old_log if old else log
    path = write_ulog(src, tmp_path / "flight.ulg")
    assert path == tmp_path / "flight.ulg"
    ulog = pyulog.ULog(str(path))
    assert not ulog.file_corruption
    assert sorted(d.name for d in ulog.data_list) == sorted(src.topics)
    for data in ulog.data_list:
        assert data.multi_id == 0
        schema = src.schemas[data.name]
        assert [f.field_name for f in data.field_data] == [
            f"{name}[{i}]" if n else name for name, _t, n in schema for i in range(max(n, 1))]
        for name, typ, n in schema:
            want = src.topics[data.name][name]
            got = (np.stack([data.data[f"{name}[{i}]"] for i in range(n)], axis=1) if n
                   else data.data[name])
            if typ == "float":
                assert got.dtype == np.float32
            np.testing.assert_array_equal(got, want.astype(got.dtype), err_msg=name)
    assert ulog.start_timestamp == min(int(f["timestamp"][0]) for f in src.topics.values())
    assert ulog.initial_parameters["SDLOG_PROFILE"] == 3
    assert isinstance(ulog.initial_parameters["SDLOG_PROFILE"], int)
    assert ulog.initial_parameters["COM_RC_LOSS_T"] == -7
    assert ulog.initial_parameters["MPC_THR_HOVER"] == float(np.float32(0.42))
    assert ulog.msg_info_dict["sys_name"] == "PX4"
    assert ulog.msg_info_dict["ver_sw"] == "8f5b2d1e"
    assert ulog.msg_info_dict["sys_mav_type"] == 13
    assert ulog.msg_info_dict["ver_sw_release"] == 0x010E03FF
    if old:
        ds = ulog.get_dataset("vehicle_attitude_setpoint")
        np.testing.assert_array_equal(
            ds.data["roll_body"],
            src.topics["vehicle_attitude_setpoint"]["roll_body"])
        assert "thrust_body[2]" not in ds.data


def test_ulog_data_interleaved_by_time(tmp_path, log):
    order = _ulog_data_timestamps(write_ulog(log, tmp_path / "a.ulg"))
    stamps = np.array([t for _, t in order])
    assert len(order) == sum(len(f["timestamp"]) for f in log.topics.values())
    assert np.all(np.diff(stamps.astype(np.int64)) >= 0)
    # every topic's records keep their own order
    for msg_id, topic in enumerate(log.topics):
        np.testing.assert_array_equal([t for i, t in order if i == msg_id],
                                      log.topics[topic]["timestamp"])


def test_ulog_write_speed(tmp_path):
    """Print (not assert) the ULog write speed on a 10-minute log at 250 Hz."""
    rates = dict(RATES_HZ)
    log = make_log(duration_s=1.0, rates_hz=rates)
    big = {}
    for topic, fields in log.topics.items():  # tile 1 s to 600 s
        n, rate = len(fields["timestamp"]), rates[topic]
        big[topic] = {k: np.tile(v, (600,) + (1,) * (v.ndim - 1)) for k, v in fields.items()}
        big[topic]["timestamp"] = (200_000 + np.arange(600 * n, dtype=np.uint64)
                                   * np.uint64(1_000_000 // rate))
    big_log = TopicLog(big, params=PARAMS, info=INFO)
    t0 = time.perf_counter()
    path = write_ulog(big_log, tmp_path / "big.ulg")
    dt = time.perf_counter() - t0
    size = path.stat().st_size
    n_rec = sum(len(f["timestamp"]) for f in big.values())
    print(f"\nULog write: {size / 1e6:.1f} MB, {n_rec} records in {dt:.2f} s "
          f"= {size / 1e6 / dt:.0f} MB/s")
    # 5 header bytes (size, type, msg_id) + the packed fields per record
    rec_bytes = sum(len(f["timestamp"]) * (5 + sum(
        np.dtype(ULOG_FIELD_DTYPES[t]).itemsize * max(c, 1) for _n, t, c in TOPICS[topic]))
        for topic, f in big.items())
    assert 0 < size - rec_bytes < 4096  # data section plus definitions


def test_ulog_rejects_bad_input_and_leaves_nothing(tmp_path, log):
    bad = TopicLog({"sensor_combined": {k: v for k, v in log.topics["sensor_combined"].items()
                                        if k != "gyro_rad"}})
    with pytest.raises(InputError, match="gyro_rad"):
        write_ulog(bad, tmp_path / "bad.ulg")
    with pytest.raises(InputError, match="neither int nor float"):
        write_ulog(TopicLog({}, params={"X": "a"}), tmp_path / "bad.ulg")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- tlog


def _read_tlog(path: Path) -> dict[str, list]:
    conn = mavutil.mavlink_connection(str(path))
    msgs: dict[str, list] = defaultdict(list)
    seq = []
    while (msg := conn.recv_match()) is not None:
        assert msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1
        seq.append(msg.get_seq())
        msgs[msg.get_type()].append(msg)
        msgs["_all"].append(msg)
    assert np.all(np.diff(seq) % 256 == 1)
    return msgs


def _assert_boot_ms(msgs, stamps_us):
    ms = np.array([m.time_boot_ms for m in msgs], dtype=np.int64)
    assert np.all(np.abs(ms * 1000 - stamps_us.astype(np.int64)) <= 500)


def _assert_recv_time(msgs, stamps_us, src):
    recv = np.array([m._timestamp for m in msgs])
    want = (src.start_time_utc_us + stamps_us.astype(np.int64) + src.link_latency_us) / 1e6
    np.testing.assert_allclose(recv, want, rtol=0, atol=1e-6)


def test_tlog_round_trip(tmp_path, log):
    path = write_tlog(log, tmp_path / "flight.tlog")
    raw = path.read_bytes()
    assert raw[8] == 0xFD  # MAVLink 2 frames after the 8-byte receive time
    msgs = _read_tlog(path)
    f32 = np.float32

    all_recv = np.array([m._timestamp for m in msgs["_all"]])
    assert np.all(np.diff(all_recv) >= 0)

    sc = log.topics["sensor_combined"]
    imu = msgs["HIGHRES_IMU"]
    assert len(imu) == len(sc["timestamp"])
    np.testing.assert_array_equal(
        [m.time_usec for m in imu],
        sc["timestamp"].astype(np.int64) + sc["accelerometer_timestamp_relative"])
    np.testing.assert_array_equal([[m.xacc, m.yacc, m.zacc] for m in imu],
                                  sc["accelerometer_m_s2"].astype(f32))
    np.testing.assert_array_equal([[m.xgyro, m.ygyro, m.zgyro] for m in imu],
                                  sc["gyro_rad"].astype(f32))
    assert {m.fields_updated for m in imu} == {0b111111}
    _assert_recv_time(imu, sc["timestamp"], log)

    va = log.topics["vehicle_attitude"]
    att = msgs["ATTITUDE_QUATERNION"]
    _assert_boot_ms(att, va["timestamp"])
    _assert_recv_time(att, va["timestamp"], log)
    np.testing.assert_array_equal([[m.q1, m.q2, m.q3, m.q4] for m in att], va["q"])
    k = np.searchsorted(sc["timestamp"], va["timestamp"], side="right") - 1
    rates = np.where((k >= 0)[:, None], sc["gyro_rad"][np.maximum(k, 0)], 0)
    np.testing.assert_array_equal([[m.rollspeed, m.pitchspeed, m.yawspeed] for m in att],
                                  rates.astype(f32))

    vs = log.topics["vehicle_attitude_setpoint"]
    tgt = msgs["ATTITUDE_TARGET"]
    _assert_boot_ms(tgt, vs["timestamp"])
    np.testing.assert_array_equal([m.q for m in tgt], vs["q_d"])
    np.testing.assert_array_equal([m.thrust for m in tgt], -vs["thrust_body"][:, 2])
    assert {m.type_mask for m in tgt} == {7}

    lp = log.topics["vehicle_local_position"]
    pos = msgs["LOCAL_POSITION_NED"]
    _assert_boot_ms(pos, lp["timestamp"])
    for name in ("x", "y", "z", "vx", "vy", "vz"):
        np.testing.assert_array_equal([getattr(m, name) for m in pos], lp[name], err_msg=name)

    ls = log.topics["vehicle_local_position_setpoint"]
    pt = msgs["POSITION_TARGET_LOCAL_NED"]
    _assert_boot_ms(pt, ls["timestamp"])
    assert {m.coordinate_frame for m in pt} == {mavutil.mavlink.MAV_FRAME_LOCAL_NED}
    for name, src in (("x", "x"), ("y", "y"), ("z", "z"), ("vx", "vx"), ("vy", "vy"),
                      ("vz", "vz"), ("yaw", "yaw"), ("yaw_rate", "yawspeed")):
        np.testing.assert_array_equal([getattr(m, name) for m in pt], ls[src], err_msg=name)
    np.testing.assert_array_equal([[m.afx, m.afy, m.afz] for m in pt], ls["acceleration"])
    mask = np.array([m.type_mask for m in pt])
    np.testing.assert_array_equal(mask & 1 != 0, np.isnan(ls["x"]))
    np.testing.assert_array_equal(mask & 1024 != 0, np.isnan(ls["yaw"]))
    assert not np.any(mask & (2 | 4 | 8 | 16 | 32 | 64 | 128 | 256 | 512 | 2048))

    dob = log.topics["dob_status"]
    dv = msgs["DEBUG_VECT"]
    for name, field in (("DOB_DHAT", "d_hat"), ("DOB_ACMD", "accel_sp_dob")):
        sel = [m for m in dv if m.name == name]
        np.testing.assert_array_equal([m.time_usec for m in sel], dob["timestamp"])
        np.testing.assert_array_equal([[m.x, m.y, m.z] for m in sel], dob[field])
        _assert_recv_time(sel, dob["timestamp"], log)

    hb = msgs["HEARTBEAT"]
    t0 = min(int(f["timestamp"][0]) for f in log.topics.values())
    t1 = max(int(f["timestamp"][-1]) for f in log.topics.values())
    assert len(hb) == (t1 - t0) // 1_000_000 + 1
    _assert_recv_time(hb, t0 + 1_000_000 * np.arange(len(hb)), log)
    assert {(m.type, m.autopilot) for m in hb} == {(mavutil.mavlink.MAV_TYPE_HEXAROTOR,
                                                    mavutil.mavlink.MAV_AUTOPILOT_PX4)}
    assert all(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED for m in hb)
    assert msgs["_all"][0].get_type() == "HEARTBEAT"

    pv = msgs["PARAM_VALUE"]
    assert [m.param_id for m in pv] == list(PARAMS)
    assert {m.param_count for m in pv} == {len(PARAMS)}
    assert [m.param_index for m in pv] == list(range(len(PARAMS)))
    _assert_recv_time(pv, np.full(len(pv), t0), log)
    got = {}
    for m in pv:
        if m.param_type == mavutil.mavlink.MAV_PARAM_TYPE_INT32:  # PX4 byte-wise encoding
            got[m.param_id] = struct.unpack("<i", struct.pack("<f", m.param_value))[0]
        else:
            assert m.param_type == mavutil.mavlink.MAV_PARAM_TYPE_REAL32
            got[m.param_id] = m.param_value
    assert got == {k: (float(np.float32(v)) if isinstance(v, float) else v)
                   for k, v in PARAMS.items()}


def test_tlog_old_setpoint_from_euler(tmp_path):
    old_log = make_log(old_setpoint=True, seed=5)
    att = old_log.topics["vehicle_attitude_setpoint"]
    att["q_d_valid"][:] = np.arange(len(att["q_d_valid"])) % 2 == 0  # half valid q_d
    tgt = _read_tlog(write_tlog(old_log, tmp_path / "old.tlog"))["ATTITUDE_TARGET"]
    q = np.array([m.q for m in tgt])
    valid = att["q_d_valid"]
    np.testing.assert_array_equal(q[valid], att["q_d"][valid])
    euler = np.stack([att["roll_body"], att["pitch_body"], att["yaw_body"]], axis=1)
    np.testing.assert_allclose(quat_to_euler(q[~valid]), euler[~valid], atol=2e-6)
    np.testing.assert_array_equal([m.thrust for m in tgt], att["thrust"])


# ----------------------------------------------------------------------------- MCAP


@pytest.mark.parametrize("old", [False, True], ids=["v1.14", "old_setpoint"])
def test_mcap_round_trip(tmp_path, log, old_log, old):
    src = old_log if old else log
    path = write_mcap(src, tmp_path / "flight.mcap")
    got: dict[str, list] = defaultdict(list)
    log_times = []
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        for schema, channel, message, ros_msg in reader.iter_decoded_messages(
                log_time_order=False):  # file order: must already be time order
            topic = channel.topic.removeprefix("/fmu/out/")
            assert channel.topic == "/fmu/out/" + topic
            assert channel.message_encoding == "cdr"
            assert schema.name == ROS2_TYPES[topic]
            assert schema.data.decode() == ros2_msgdef(src.schemas[topic])
            assert message.log_time == message.publish_time
            assert message.log_time == (src.start_time_utc_us + ros_msg.timestamp) * 1000
            got[topic].append(ros_msg)
            log_times.append(message.log_time)
    assert np.all(np.diff(log_times) >= 0)
    assert sorted(got) == sorted(src.topics)
    for topic, msgs in got.items():
        fields = src.topics[topic]
        assert len(msgs) == len(fields["timestamp"])
        for name, typ, _n in src.schemas[topic]:
            values = np.array([getattr(m, name) for m in msgs])
            want = fields[name]
            if typ == "float":
                want = want.astype(np.float32)
                values = values.astype(np.float32)
                assert np.array_equal(values.astype(np.float64),
                                      np.array([getattr(m, name) for m in msgs]),
                                      equal_nan=True)  # float32 exact
            np.testing.assert_array_equal(values, want, err_msg=f"{topic}.{name}")
    assert meta["px4_info"]["start_time_utc_us"] == str(src.start_time_utc_us)
    assert meta["px4_info"]["sys_name"] == "PX4"
    assert meta["px4_params"]["SDLOG_PROFILE"] == "int32 3"
    assert meta["px4_params"]["MPC_THR_HOVER"] == "float32 0.42"


def test_ros2_msgdef_types():
    text = ros2_msgdef(TOPICS["sensor_combined"])
    assert text.splitlines()[:4] == ["uint64 timestamp", "float32[3] gyro_rad",
                                     "uint32 gyro_integral_dt",
                                     "int32 accelerometer_timestamp_relative"]
    assert "bool valid" in ros2_msgdef(TOPICS["hover_thrust_estimate"])
    assert "uint8 accelerometer_clipping" in text


# ----------------------------------------------------------------------------- dispatcher


PX4_FORMATS = ("ulog", "tlog", "mcap")      # the writers of TopicLog; bin takes a DataFlashLog


@pytest.mark.parametrize("fmt", PX4_FORMATS)
def test_writers_reject_decreasing_timestamps(tmp_path, fmt):
    fields = empty_topic("dob_status", 3)
    fields["timestamp"][:] = [1000, 3000, 2000]
    with pytest.raises(InputError, match="'dob_status': timestamp decreases at message 2"):
        write_log(TopicLog({"dob_status": fields}), tmp_path / f"x{LOG_EXTENSIONS[fmt]}", fmt)
    assert list(tmp_path.iterdir()) == []


def test_dataflash_writer_rejects_bad_input_and_leaves_nothing(tmp_path):
    from hexaid.sim.write_dataflash import DataFlashLog

    t = np.array([1000, 3000, 2000], dtype=np.uint64)
    bad = DataFlashLog({"ATT": ("Qf", ["TimeUS", "Roll"])}, {"ATT": {"TimeUS": t, "Roll": np.zeros(3)}})
    with pytest.raises(InputError, match="ATT: TimeUS decreases"):
        write_log(bad, tmp_path / "x.bin", "bin")
    with pytest.raises(InputError, match="column 'Roll' is missing"):
        write_log(DataFlashLog(bad.formats, {"ATT": {"TimeUS": np.sort(t)}}), tmp_path / "x.bin", "bin")
    with pytest.raises(InputError, match="takes a DataFlashLog"):
        write_log(TopicLog({}), tmp_path / "x.bin", "bin")
    assert list(tmp_path.iterdir()) == []


def test_write_log_dispatches(tmp_path, log):
    small = TopicLog({t: log.topics[t] for t in ("sensor_combined", "dob_status")},
                     params=PARAMS, info=INFO)
    heads = {"ulog": ULOG_MAGIC, "tlog": None, "mcap": b"\x89MCAP0\r\n"}
    for fmt in PX4_FORMATS:
        ext = LOG_EXTENSIONS[fmt]
        path = write_log(small, tmp_path / f"f{ext}", fmt)
        assert path == tmp_path / f"f{ext}"
        raw = path.read_bytes()
        if heads[fmt] is not None:
            assert raw.startswith(heads[fmt])
        else:
            assert raw[8] == 0xFD
    assert LOG_EXTENSIONS == {"ulog": ".ulg", "tlog": ".tlog", "mcap": ".mcap", "bin": ".bin"}
    with pytest.raises(InputError, match="fmt='csv'"):
        write_log(small, tmp_path / "f.csv", "csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap", "f.tlog", "f.ulg"]
