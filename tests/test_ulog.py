"""ULog importer: values equal pyulog's, every topic counted, robust to damaged files."""

from __future__ import annotations

import contextlib
import io
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import real_file, real_params
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pyulog import ULog

from hexaid.cli import main
from hexaid.core.rotations import euler_to_quat
from hexaid.errors import LogFormatError
from hexaid.io.read import read_flight
from hexaid.io.ulog import read_ulog

ULOGS = real_params("*/*.ulg")

# ------------------------------------------------------------------ a minimal ULog writer
# (independent of hexaid.sim: fields as (type, array length or 0, name), multi-instance)

_FMT = {"uint64_t": "<u8", "int32_t": "<i4", "uint32_t": "<u4", "int16_t": "<i2",
        "float": "<f4", "uint8_t": "u1", "bool": "u1"}


def _msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def write_test_ulog(path: Path, topics: list, start_us: int = 1_000_000,
                    params: dict | None = None) -> Path:
    """topics: [(name, multi_id, [(type, n, field)], {field: array (rows[, n])})]."""
    out = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", start_us))
    out += _msg(b"B", bytes(16) + bytes(24))
    key = b"char[3] sys_name"
    out += _msg(b"I", bytes([len(key)]) + key + b"PX4")
    done = set()
    for name, _mid, fields, _rows in topics:
        if name not in done:
            spec = "".join(f"{t}{f'[{n}]' if n else ''} {f};" for t, n, f in fields)
            out += _msg(b"F", f"{name}:{spec}".encode())
            done.add(name)
    for key, val in (params or {}).items():
        k = f"int32_t {key}".encode()
        out += _msg(b"P", bytes([len(k)]) + k + struct.pack("<i", val))
    records = []
    for msg_id, (name, mid, fields, rows) in enumerate(topics):
        out += _msg(b"A", struct.pack("<BH", mid, msg_id) + name.encode())
        dt = np.dtype([(f, _FMT[t], (n,)) if n else (f, _FMT[t]) for t, n, f in fields])
        stamps = rows.get("timestamp", np.zeros(len(next(iter(rows.values())))))
        arr = np.zeros(len(stamps), dtype=dt)
        for f, v in rows.items():
            arr[f] = v
        for i, rec in enumerate(arr):
            records.append((int(stamps[i]), msg_id,
                            _msg(b"D", struct.pack("<H", msg_id) + rec.tobytes())))
    for _t, _i, rec in sorted(records, key=lambda r: (r[0], r[1])):
        out += rec
    path.write_bytes(bytes(out))
    return path


TS = [("uint64_t", 0, "timestamp")]
TS_S = TS + [("uint64_t", 0, "timestamp_sample")]


def _stamps(n: int, rate_hz: float, t0_us: int = 2_000_000) -> np.ndarray:
    return (t0_us + np.arange(n) * (1e6 / rate_hz)).astype(np.uint64)


# ------------------------------------------------------------------ helpers on pyulog data


@pytest.fixture(scope="module")
def cache():
    return {}


def _full(cache, path) -> ULog:
    key = ("pyulog", path)
    if key not in cache:
        with contextlib.redirect_stdout(io.StringIO()):
            cache[key] = ULog(str(path))
    return cache[key]


def _flight(cache, path):
    key = ("hexaid", path)
    if key not in cache:
        cache[key] = read_ulog(path)
    return cache[key]


def _ds(ulog: ULog, name: str) -> dict:
    return ulog.get_dataset(name, 0).data


def _t(d: dict, start: int, sample: bool) -> np.ndarray:
    ts = d["timestamp"].astype(np.int64)
    if sample and "timestamp_sample" in d:
        s = d["timestamp_sample"].astype(np.int64)
        ts = np.where(s > 0, s, ts)
    return (ts - start) * 1e-6


def _stack(d: dict, names: list[str]) -> np.ndarray:
    return np.stack([d[n].astype(np.float64) for n in names], axis=1)


def _expected(ulog: ULog, channel: str, source: str):
    """(t_s, values) of a channel straight from pyulog's arrays, from its source string."""
    start = ulog.start_timestamp
    topic = source.lstrip("-").split(".")[0]
    d = _ds(ulog, topic)
    sign = -1.0 if source.startswith("-") else 1.0
    if "sub-samples" in source:
        n = d["int_count"].astype(int)
        ts, dt = d["timestamp"].astype(np.int64) - start, d["integral_dt"].astype(np.float64)
        t, v = [], []
        for i in range(len(n)):
            for k in range(n[i]):
                t.append((ts[i] - (n[i] - 1 - k) * dt[i] / n[i]) * 1e-6)
                v.append([float(d[f"{c}_in[{k}]"][i]) for c in "xyz"])
        return np.array(t), np.array(v)
    if topic == "sensor_combined" and channel == "accel":
        rel = d["accelerometer_timestamp_relative"].astype(np.int64)
        ok = rel != 2147483647
        return (_t(d, start, False) + rel * 1e-6)[ok], \
            _stack(d, [f"accelerometer_m_s2[{i}]" for i in range(3)])[ok]
    field = source.lstrip("-").split(".", 1)[1].split(" ")[0]
    if field.endswith("[0..2]") or field.endswith("[0..3]"):
        k = int(field[-2]) + 1
        names = [f"{field[:-6]}[{i}]" for i in range(k)]
    elif "/" in field:
        names = field.split("/")
    else:
        names = [field]
    v = sign * _stack(d, names)
    if v.shape[1] == 1:
        v = v[:, 0]
    measured = channel in ("accel", "gyro", "attitude", "position", "velocity", "hover_thrust")
    t = _t(d, start, measured and topic != "sensor_combined")
    ok = np.isfinite(v) if v.ndim == 1 else np.all(np.isfinite(v), axis=1)
    if channel in ("attitude",):
        ok &= np.abs(np.linalg.norm(v, axis=1) - 1) < 0.1
    return t[ok], v[ok]


# ------------------------------------------------------------------ real logs


@pytest.mark.parametrize("path", ULOGS)
def test_channels_equal_pyulog_values(path, cache):
    ulog, fl = _full(cache, path), _flight(cache, path)
    assert fl.format == "ulog" and fl.channels
    for name, ch in fl.channels.items():
        t, v = _expected(ulog, name, ch.source)
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
        keep = np.concatenate([[True], np.diff(t) > 0])
        t, v = t[keep], v[keep]
        assert ch.values.dtype == np.float64
        np.testing.assert_array_equal(ch.t_s, t, err_msg=f"{path.name} {name} time")
        np.testing.assert_array_equal(ch.values, v, err_msg=f"{path.name} {name} values")


@pytest.mark.parametrize("path", ULOGS)
def test_topics_match_pyulog_full_parse(path, cache):
    ulog, fl = _full(cache, path), _flight(cache, path)
    want: dict[str, dict[str, int]] = {}
    for d in ulog.data_list:
        want.setdefault(d.name, {})[str(d.multi_id)] = len(d.data["timestamp"])
    assert set(fl.topics) == set(want)
    for name, inst in want.items():
        info = fl.topics[name]
        assert info.instances == inst, name
        assert info.count == sum(inst.values())
        ts = np.concatenate([d.data["timestamp"].astype(np.int64) for d in ulog.data_list
                             if d.name == name])
        span = (ts.max() - ts.min()) * 1e-6
        rate = (ts.size - 1) / span if ts.size > 1 and span > 0 else 0.0
        assert info.rate_hz == pytest.approx(rate, rel=1e-12, abs=1e-12), name
    assert fl.duration_s == pytest.approx((ulog.last_timestamp - ulog.start_timestamp) * 1e-6)
    assert fl.params == ulog.initial_parameters
    # the header scan and a full parse agree
    full = read_ulog(path, all_topics=True)
    assert full.topics == fl.topics
    assert set(full.info["raw_topics"]) == set(want)


def test_old_schema_attitude_and_thrust_setpoint(cache):
    path = real_file("pyulog/sample.ulg")
    fl, ulog = _flight(cache, path), _full(cache, path)
    d = _ds(ulog, "vehicle_attitude_setpoint")
    assert "thrust_body[2]" not in d
    sp, th = fl.channel("attitude_sp"), fl.channel("thrust_sp")
    assert th.source == "vehicle_attitude_setpoint.thrust"
    np.testing.assert_array_equal(th.values, d["thrust"].astype(np.float64))
    q_e = euler_to_quat(_stack(d, ["roll_body", "pitch_body", "yaw_body"]))
    dots = np.abs(np.einsum("ij,ij->i", sp.values, q_e))
    assert dots.min() > 1 - 1e-6
    assert len(sp) == 3272 and sp.rate_hz == pytest.approx(50, rel=0.01)


def test_new_schema_attitude_and_thrust_setpoint(cache):
    path = real_file("pyulog/sample_px4_events.ulg")
    fl, ulog = _flight(cache, path), _full(cache, path)
    d = _ds(ulog, "vehicle_attitude_setpoint")
    assert "thrust" not in d
    th = fl.channel("thrust_sp")
    assert th.source == "-vehicle_attitude_setpoint.thrust_body[2]"
    np.testing.assert_array_equal(th.values, -d["thrust_body[2]"].astype(np.float64))
    assert fl.channel("attitude_sp").source == "vehicle_attitude_setpoint.q_d[0..3]"
    # SITL hover: thrust setpoint and hover estimate near the documented 0.475
    assert 0.4 < np.median(fl.channel("hover_thrust").values) < 0.55
    assert fl.channel("thrust_cmd").source == "-vehicle_thrust_setpoint.xyz[2]"
    assert fl.start_time_utc is not None and fl.start_time_utc.year == 2024


def test_subsampled_imu_of_log1(cache):
    fl = _flight(cache, real_file("impulse-response/log1.ulg"))
    d = _ds(_full(cache, real_file("impulse-response/log1.ulg")), "sensor_accel")
    acc = fl.channel("accel")
    assert len(acc) == int(d["int_count"].astype(int).sum())
    assert np.all(np.diff(acc.t_s) > 0)
    assert np.median(np.diff(acc.t_s)) == pytest.approx(0.96e-3, rel=0.05)  # ~1 kHz
    assert abs(np.median(acc.values[:, 2]) + 9.8) < 0.5
    assert fl.channel("gyro").rate_hz > 900
    assert "attitude" not in fl.channels  # the log has no attitude estimate


def test_sample_log_small_outlying_timestamp_is_reported(cache):
    fl = _flight(cache, real_file("pyulog/sample_log_small.ulg"))
    assert fl.duration_s > 1000
    assert any("outlying timestamps in: mission" in w for w in fl.warnings)


# ------------------------------------------------------------------ damaged files


def _one_line_error(rc: int, err: str) -> None:
    assert rc == 2
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("hexaid: error:")
    assert "Traceback" not in err and "unexpected failure" not in err


def test_truncated_at_ten_offsets(tmp_path, cache):
    src = real_file("pyulog/sample_px4_events.ulg")
    data = src.read_bytes()
    full = _flight(cache, src)
    rng = np.random.default_rng(7)
    offsets = sorted(rng.integers(0, len(data), 10))
    n_partial = 0
    for off in offsets:
        cut = tmp_path / f"cut_{off}.ulg"
        cut.write_bytes(data[:off])
        try:
            fl = read_ulog(cut)
        except LogFormatError as exc:
            assert str(cut) in str(exc) and "\n" not in str(exc)
            continue
        n_partial += 1
        assert any(getattr(w, "code", None) == "file-truncated" for w in fl.warnings)
        for name, info in fl.topics.items():
            assert info.count <= full.topics[name].count
        for name, ch in fl.channels.items():  # a prefix of the full file's samples
            ref = full.channels[name]
            k = len(ch)
            assert k <= len(ref)
            np.testing.assert_array_equal(ch.values[: max(k - 1, 0)], ref.values[: max(k - 1, 0)])
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["info", str(cut), "--json", "-"])
        assert rc == 0 and err.getvalue() == ""
        assert "file-truncated" in [r["code"] for r in json.loads(out.getvalue())["warning_records"]]
    assert n_partial >= 7  # offsets past the ~50 kB header give partial data


def test_not_a_ulog(tmp_path):
    bad = tmp_path / "notes.ulg"
    bad.write_text("this is not a flight log\n" * 20)
    with pytest.raises(LogFormatError, match="notes.ulg"):
        read_flight(bad)
    # right magic, garbage body
    bad2 = tmp_path / "garbage.ulg"
    bad2.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(8) + bytes(range(256)) * 4)
    with pytest.raises(LogFormatError, match="garbage.ulg"):
        read_ulog(bad2)
    for p in (bad, bad2, tmp_path / "missing.ulg"):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["info", str(p)])
        _one_line_error(rc, err.getvalue())
        assert p.name in err.getvalue()


@pytest.fixture(scope="module")
def small_log_bytes() -> bytes:
    return real_file("robologs-px4-actions/test.ulg").read_bytes()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0), flips=st.lists(
    st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=0, max_size=8))
def test_hypothesis_damage_never_tracebacks(tmp_path, small_log_bytes, cut, flips):
    data = bytearray(small_log_bytes[: int(cut * len(small_log_bytes))])
    for where, value in flips:
        if data:
            data[min(int(where * len(data)), len(data) - 1)] = value
    path = tmp_path / "damaged.ulg"
    path.write_bytes(bytes(data))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["info", str(path), "--json", "-"])
    if rc == 0:
        assert err.getvalue() == ""
        doc = json.loads(out.getvalue())  # stdout holds nothing but the JSON
        assert doc["format"] == "ulog" and doc["topics"]
    else:
        _one_line_error(rc, err.getvalue())


# ------------------------------------------------------------------ hand-made logs: known truth


def test_dob_status_euler_fallback_and_time_bases(tmp_path):
    n = 50
    ts = _stamps(n, 100.0)
    rel = np.full(n, -1500, dtype=np.int32)
    rel[3] = 2147483647  # no accelerometer sample in this row
    d_hat = np.stack([np.linspace(0, 1, n), np.full(n, -0.5), np.zeros(n)], 1)
    roll = np.full(n, 0.2)
    topics = [
        ("sensor_combined", 0, TS + [("float", 3, "gyro_rad"),
                                     ("int32_t", 0, "accelerometer_timestamp_relative"),
                                     ("float", 3, "accelerometer_m_s2")],
         {"timestamp": ts, "gyro_rad": np.ones((n, 3)) * 0.25,
          "accelerometer_timestamp_relative": rel, "accelerometer_m_s2": [[0, 0, -9.75]] * n}),
        ("vehicle_attitude_setpoint", 0, TS + [
            ("float", 0, "roll_body"), ("float", 0, "pitch_body"), ("float", 0, "yaw_body"),
            ("float", 4, "q_d"), ("bool", 0, "q_d_valid"), ("float", 0, "thrust")],
         {"timestamp": ts, "roll_body": roll, "q_d": [[0.5, 0.5, 0.5, 0.5]] * n,
          "q_d_valid": np.zeros(n), "thrust": np.full(n, 0.625)}),
        ("vehicle_attitude", 0, TS_S + [("float", 4, "q")],
         {"timestamp": ts, "timestamp_sample": ts - 4000, "q": [[1, 0, 0, 0]] * n}),
        ("dob_status", 0, TS + [("float", 3, "d_hat"), ("float", 3, "accel_sp"),
                                ("float", 3, "accel_sp_dob"), ("float", 0, "tau")],
         {"timestamp": ts, "d_hat": d_hat, "accel_sp_dob": -d_hat, "tau": np.full(n, 0.25)}),
    ]
    path = write_test_ulog(tmp_path / "hand.ulg", topics, start_us=1_000_000)
    fl = read_ulog(path)
    t = (ts.astype(np.int64) - 1_000_000) * 1e-6
    acc = fl.channel("accel")
    np.testing.assert_allclose(acc.t_s, np.delete(t - 1.5e-3, 3), rtol=0, atol=1e-12)
    np.testing.assert_allclose(acc.values[:, 2], -9.75, rtol=1e-7)
    assert any("without an accelerometer sample" in w for w in fl.warnings)
    np.testing.assert_allclose(fl.channel("gyro").t_s, t, atol=1e-12)
    np.testing.assert_allclose(fl.channel("attitude").t_s, t - 4e-3, atol=1e-12)
    sp = fl.channel("attitude_sp")
    assert "ZYX Euler" in sp.source
    np.testing.assert_allclose(sp.values, [[np.cos(0.1), np.sin(0.1), 0, 0]] * n, atol=1e-7)
    assert fl.channel("thrust_sp").values == pytest.approx(np.full(n, 0.625))
    np.testing.assert_allclose(fl.channel("dob_d_hat").values, d_hat.astype(np.float32))
    np.testing.assert_allclose(fl.channel("accel_sp_dob").values, -d_hat.astype(np.float32))
    assert fl.channel("dob_d_hat").source == "dob_status.d_hat[0..2]"
    assert fl.topics["dob_status"].count == n
    assert fl.topics["sensor_combined"].rate_hz == pytest.approx(100.0)
    assert fl.info["sys_name"] == "PX4"
    # 100 Hz attitude, setpoints and IMU: no low-rate warning; 50 Hz: one
    from hexaid.io.rates import rate_warnings
    assert rate_warnings(fl) == []
    (w,) = rate_warnings(fl, min_rate_hz=150.0)
    assert "attitude 100.0 Hz" in w and "SDLOG_PROFILE bit 3" in w


def test_multi_instance_selection_and_fallback_sources(tmp_path):
    n0, n1 = 40, 30
    va = ("vehicle_acceleration", 0, TS_S + [("float", 3, "xyz")],
          {"timestamp": _stamps(80, 200), "timestamp_sample": _stamps(80, 200) - 100,
           "xyz": [[0.5, 0.0, -9.8]] * 80})
    th0 = ("vehicle_thrust_setpoint", 0, TS_S + [("float", 3, "xyz")],
           {"timestamp": _stamps(n0, 50), "xyz": [[0, 0, -0.4]] * n0})
    th1 = ("vehicle_thrust_setpoint", 1, TS_S + [("float", 3, "xyz")],
           {"timestamp": _stamps(n1, 50, 2_010_000), "xyz": [[0, 0, -0.9]] * n1})
    gps = ("vehicle_gps_position", 0, TS + [("uint64_t", 0, "time_utc_usec")],
           {"timestamp": _stamps(5, 5), "time_utc_usec":
            1_767_225_600_000_000 + (_stamps(5, 5).astype(np.int64) - 500_000)})
    path = write_test_ulog(tmp_path / "multi.ulg", [va, th0, th1, gps], start_us=500_000,
                           params={"SDLOG_PROFILE": 1})
    f0 = read_ulog(path)
    assert f0.channel("thrust_cmd").values == pytest.approx(np.full(n0, 0.4))
    assert any("vehicle_thrust_setpoint: used instance 0" in w and "instance(s) 1" in w
               for w in f0.warnings)
    f1 = read_ulog(path, instance=1)
    assert f1.channel("thrust_cmd").values == pytest.approx(np.full(n1, 0.9))
    assert f0.topics["vehicle_thrust_setpoint"].instances == {"0": n0, "1": n1}
    assert f0.topics["vehicle_thrust_setpoint"].count == n0 + n1
    acc = f0.channel("accel")
    assert acc.source == "vehicle_acceleration.xyz[0..2]" and len(acc) == 80
    assert acc.t_s[0] == pytest.approx((2_000_000 - 100 - 500_000) * 1e-6)
    assert f0.start_time_utc.isoformat() == "2026-01-01T00:00:00+00:00"
    assert f0.params["SDLOG_PROFILE"] == 1
    # CLI --instance goes through to the importer
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["info", str(path), "--instance", "1", "--json", "-"]) == 0
    doc = json.loads(out.getvalue())
    assert doc["channels"]["thrust_cmd"]["count"] == n1
    assert doc["topics"]["vehicle_thrust_setpoint"]["instances"] == {"0": n0, "1": n1}


def test_topic_without_timestamp_field_is_counted_not_used(tmp_path):
    ts = _stamps(20, 100.0)
    topics = [
        ("vehicle_attitude", 0, [("float", 4, "q")], {"q": [[1, 0, 0, 0]] * 20}),
        ("sensor_combined", 0, TS + [("float", 3, "gyro_rad"), ("float", 3, "accelerometer_m_s2")],
         {"timestamp": ts, "gyro_rad": np.zeros((20, 3)), "accelerometer_m_s2": np.ones((20, 3))}),
    ]
    path = write_test_ulog(tmp_path / "no_ts.ulg", topics)
    fl = read_ulog(path)
    with contextlib.redirect_stdout(io.StringIO()):  # pyulog stops at such a message
        ref = {(d.name, len(d.data["q[0]" if d.name == "vehicle_attitude" else "timestamp"]))
               for d in ULog(str(path)).data_list}
    assert {(k, v.count) for k, v in fl.topics.items()} == ref
    assert fl.topics["vehicle_attitude"].rate_hz == 0.0
    assert "attitude" not in fl.channels
    assert any("vehicle_attitude: its format has no timestamp" in w for w in fl.warnings)
    assert fl.info["topic_counts_from"] == "pyulog"
