"""The vectorised ULog scan against pyulog, value for value, on real, simulated and
hand-damaged logs: either the very same parse (``ULog.__eq__``, dtypes, counts) or a
fallback (None), never a different result."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_flights_equal, real_params
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pyulog import ULog

from hexaid.io.ulog import NEEDED_TOPICS
from hexaid.io.ulog_scan import scan_ulog

FILTERS = [pytest.param(list(NEEDED_TOPICS), id="needed"), pytest.param(None, id="all")]


def _reference_stats(path) -> dict:
    full = ULog(str(path), disable_str_exceptions=True)
    out = {}
    for d in full.data_list:
        ts = d.data["timestamp"]
        out[(d.name, int(d.multi_id))] = (int(ts.size), int(ts.min()), int(ts.max()))
    return out


def _check_same(path, names, expect_fast: bool = True):
    """scan_ulog(path) is None or equals pyulog's parse; returns the scan."""
    ref = ULog(str(path), message_name_filter_list=names, disable_str_exceptions=True)
    res = scan_ulog(path, names)
    if res is None:
        assert not expect_fast, f"{path}: unexpected fallback"
        return None
    assert res.ulog == ref
    assert [(d.name, d.multi_id) for d in res.ulog.data_list] == \
        [(d.name, d.multi_id) for d in ref.data_list]
    for a, b in zip(res.ulog.data_list, ref.data_list, strict=True):
        assert list(a.data) == list(b.data)
        for k in b.data:
            assert a.data[k].dtype == b.data[k].dtype, (a.name, k)
            np.testing.assert_array_equal(a.data[k], b.data[k])
        arr = res.arrays[(a.name, int(a.multi_id))]
        np.testing.assert_array_equal(arr["timestamp"], b.data["timestamp"])
    assert res.ulog._last_timestamp == ref._last_timestamp
    assert res.ulog.changed_parameters == ref.changed_parameters
    assert res.ulog.dropouts == ref.dropouts
    assert res.stats == _reference_stats(path)
    return res


@pytest.mark.parametrize("names", FILTERS)
@pytest.mark.parametrize("path", real_params("*/*.ulg"))
def test_real_logs_equal_pyulog(path, names):
    fast = "appended" not in path.name
    res = _check_same(path, names, expect_fast=fast)
    if not fast:
        assert res is None  # appended data sections: pyulog parses them


# --------------------------------------------------------------------------- hand-made


def _msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def _fmt(name: str, fields: str) -> bytes:
    return _msg(b"F", f"{name}:{fields}".encode())


def _add(multi: int, msg_id: int, name: str) -> bytes:
    return _msg(b"A", struct.pack("<BH", multi, msg_id) + name.encode())


def _data(msg_id: int, ts: int, *vals: float) -> bytes:
    return _msg(b"D", struct.pack("<HQ", msg_id, ts) + struct.pack(f"<{len(vals)}f", *vals))


def _info(key: str, value: str) -> bytes:
    k = f"char[{len(value)}] {key}".encode()
    return _msg(b"I", bytes([len(k)]) + k + value.encode())


def _param(key: str, value: float) -> bytes:
    k = f"float {key}".encode()
    return _msg(b"P", bytes([len(k)]) + k + struct.pack("<f", value))


HEADER = b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 1_000_000)
FLAGS = _msg(b"B", bytes(40))
DEFS = (FLAGS + _info("sys_name", "hand") + _fmt("vehicle_attitude", "uint64_t timestamp;float[4] q;")
        + _fmt("sensor_combined", "uint64_t timestamp;float[3] gyro_rad;float x;")
        + _param("MPC_THR_HOVER", 0.5))


def _body(n: int = 200, extra: dict[int, bytes] | None = None) -> bytes:
    """Data section: A, A, then n rows of each topic; ``extra[k]`` goes after row k."""
    out = [_add(0, 3, "vehicle_attitude"), _add(0, 7, "sensor_combined")]
    for k in range(n):
        t = 2_000_000 + 4000 * k
        out.append(_data(3, t, 1.0, 0.01 * k, -0.02, 0.003))
        out.append(_data(7, t + 100, 0.1, -0.2, 0.3 + k, 7.0))
        if extra and k in extra:
            out.append(extra[k])
    return b"".join(out)


def _write(tmp_path: Path, body: bytes, name: str = "x.ulg") -> Path:
    p = tmp_path / name
    p.write_bytes(HEADER + DEFS + body)
    return p


@pytest.mark.parametrize("names", FILTERS)
def test_other_messages_in_data_section(tmp_path, names):
    log = struct.pack("<BQ", ord("6"), 2_100_000) + b"hello"
    extra = {
        0: _msg(b"L", log),
        5: _msg(b"S", bytes([0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12])),
        10: _msg(b"O", struct.pack("<H", 35)),
        50: _param("MPC_THR_HOVER", 0.45),
        60: _info("ver_sw", "abc"),
        70: _msg(b"C", struct.pack("<BHQ", ord("4"), 9, 2_300_000) + b"tagged"),
        120: _add(1, 9, "vehicle_attitude") + _data(9, 2_500_000, 0.0, 1.0, 0.0, 0.0),
        199: _msg(b"O", struct.pack("<H", 12)),
    }
    p = _write(tmp_path, _body(200, extra))
    res = _check_same(p, names)
    assert len(res.ulog.dropouts) == 2 and res.ulog.dropouts[0].timestamp == 2_040_100
    assert res.ulog.changed_parameters[0][0] == 2_200_100
    assert res.stats[("vehicle_attitude", 1)] == (1, 2_500_000, 2_500_000)
    assert res.stats[("sensor_combined", 0)] == (200, 2_000_100, 2_000_100 + 4000 * 199)


def test_payload_bytes_that_look_like_headers(tmp_path):
    """Float payloads crafted to contain a 'D' header of a valid size and id: the chain
    walk from the section start ignores them."""
    fake = struct.unpack("<f", struct.pack("<HBB", 2 + 24, ord("D"), 3))[0]   # size 26, 'D', id 3
    fake2 = struct.unpack("<f", struct.pack("<BHB", 0, 2 + 28, ord("D")))[0]
    out = [_add(0, 3, "vehicle_attitude"), _add(0, 7, "sensor_combined")]
    for k in range(100):
        t = 2_000_000 + 4000 * k
        out.append(_data(3, t, fake, fake2, fake, float(k)))
        out.append(_data(7, t + 1, fake2, fake, fake2, fake))
    p = _write(tmp_path, b"".join(out))
    res = _check_same(p, list(NEEDED_TOPICS))
    assert res.stats[("vehicle_attitude", 0)][0] == 100


@pytest.mark.parametrize("cut", [1, 2, 3, 10, 25, 27, 28, 29, 31, 500])
def test_truncated_like_pyulog(tmp_path, cut):
    body = _body(60)
    p = _write(tmp_path, body[:len(body) - cut])
    res = _check_same(p, None)
    size = p.stat().st_size
    # the message cut by the end of file is reported where a header was complete
    if res.truncated_at is not None:
        assert res.truncated_at + 3 <= size


@pytest.mark.parametrize("what", ["remove", "unknown_id", "reused_id", "odd_size",
                                  "appended_flag", "before_add"])
def test_unusual_content_falls_back(tmp_path, what):
    if what == "remove":
        body = _body(20, {5: _msg(b"R", struct.pack("<H", 3))})
    elif what == "unknown_id":
        body = _body(20, {5: _data(11, 2_100_000, 1, 2, 3, 4)})
    elif what == "reused_id":
        body = _body(20, {5: _add(1, 3, "vehicle_attitude")})
    elif what == "odd_size":
        body = _body(20, {5: _msg(b"D", struct.pack("<HQ", 3, 2_100_000) + bytes(3))})
    elif what == "before_add":
        full = _body(20)   # A 3, A 7, rows: put a sensor_combined row before its A
        a3 = len(_add(0, 3, "vehicle_attitude"))
        body = full[:a3] + _data(7, 1_900_000, 1, 0, 0, 0) + full[a3:]
    else:
        body = _body(20)
    p = _write(tmp_path, body)
    if what == "appended_flag":
        raw = bytearray(p.read_bytes())
        off = len(HEADER) + 3 + 8  # incompat_flags[0] of the flag bits message
        raw[off] = 1
        raw[len(HEADER) + 3 + 16:len(HEADER) + 3 + 24] = struct.pack("<Q", len(raw) - 40)
        p.write_bytes(bytes(raw))
    assert scan_ulog(p, list(NEEDED_TOPICS)) is None


def test_simulated_log_equal_pyulog(tmp_path):
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import to_topic_log
    from hexaid.sim.scenarios import tether
    from hexaid.sim.writers import write_log

    res = simulate(tether(seed=3, duration_s=3.0).config)
    p = write_log(to_topic_log(res, 3), tmp_path / "sim.ulg", "ulog")
    for names in (list(NEEDED_TOPICS), None, ["sensor_combined"]):
        out = _check_same(p, names)
        assert ("vehicle_attitude", 0) in out.stats


def test_chunks_on_two_threads_equal_pyulog(tmp_path, monkeypatch):
    """The candidate search and the gather run chunk by chunk, half the chunks in a
    thread: with chunks of 1 kB (some 190 of them) the parse is still pyulog's, on two
    threads and on one."""
    from hexaid.io import ulog_scan
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import to_topic_log
    from hexaid.sim.scenarios import tether
    from hexaid.sim.writers import write_log

    res = simulate(tether(seed=4, duration_s=3.0).config)
    p = write_log(to_topic_log(res, 4), tmp_path / "sim.ulg", "ulog")
    monkeypatch.setattr(ulog_scan, "_CHUNK", 1024)
    assert p.stat().st_size > 100 * 1024
    for jobs in ("2", "1"):
        monkeypatch.setenv("HEXAID_JOBS", jobs)
        _check_same(p, list(NEEDED_TOPICS))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pos=st.integers(min_value=0, max_value=10_000), byte=st.integers(0, 255),
       cut=st.integers(min_value=0, max_value=300))
def test_damage_never_gives_a_different_result(tmp_path, pos, byte, cut):
    """A flipped byte anywhere in the data section, and a cut end: the scan either equals
    pyulog or falls back."""
    body = bytearray(_body(120, {30: _msg(b"O", struct.pack("<H", 5))}))
    body[pos % len(body)] = byte
    body = bytes(body[:len(body) - cut])
    p = _write(tmp_path, body, f"d{pos}_{byte}_{cut}.ulg")
    try:
        ref = ULog(str(p), message_name_filter_list=list(NEEDED_TOPICS),
                   disable_str_exceptions=True)
    except Exception:   # pyulog itself fails: the scan must not succeed then
        try:
            res = scan_ulog(p, list(NEEDED_TOPICS))
        except Exception:   # the same failure, from pyulog's header parse
            return
        assert res is None
        return
    res = scan_ulog(p, list(NEEDED_TOPICS))
    if res is not None:
        assert not ref.file_corruption
        assert res.ulog == ref


# --------------------------------------------------------------------------- importer



@pytest.mark.parametrize("all_topics", [False, True])
@pytest.mark.parametrize("path", real_params("*/*.ulg"))
def test_importer_fast_path_equals_pyulog_path(path, all_topics, monkeypatch):
    import hexaid.io.ulog_scan as us
    from hexaid.io.ulog import read_ulog

    fast = read_ulog(path, all_topics=all_topics)
    with monkeypatch.context() as m:
        m.setattr(us, "scan_ulog", lambda *a, **k: None)
        ref = read_ulog(path, all_topics=all_topics)
    assert_flights_equal(fast, ref, skip_info=("raw_topics", "topic_counts_from"))
    # the path taken is named (the scan falls back to pyulog on appended data, etc.)
    assert ref.info["topic_counts_from"] in ("header scan", "pyulog")
    assert fast.info["topic_counts_from"] in (
        ("pyulog",) if all_topics else ("vectorised scan", ref.info["topic_counts_from"]))


def test_two_threads_waits_for_its_thread_when_the_first_half_fails():
    """A failure in this thread's half must not leave the other half reading the file's
    map after the scan has returned (the map is closed then)."""
    import threading
    import time

    from hexaid.io.ulog_scan import _two_threads

    finished = threading.Event()

    def work(x):
        if x == 0:
            raise ValueError("damaged chunk")
        time.sleep(0.2)
        finished.set()
        return x

    with pytest.raises(ValueError, match="damaged chunk"):
        _two_threads([0, 1], work)
    assert finished.is_set()
