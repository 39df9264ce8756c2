"""The vectorised tlog scan against pymavlink, message for message, on every real tlog (in
both dialect generations), simulated and hand-made tlogs; and the tlog importer's fast
path against its pymavlink path, Flight for Flight."""

from __future__ import annotations

import contextlib
import io
import os
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_flights_equal, real_params
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

import hexaid.io.tlog_scan as ms
from hexaid.io.mavlink import read_mavlink
from hexaid.io.tlog_channels import WANTED as _WANTED
from hexaid.io.tlog_scan import crc_x25, scan_tlog

#: files on which pymavlink reports bad data (garbage, bad CRC, a broken last packet)
BAD_DATA = {"flight.tlog", "20211202-133659.tlog", "capture.mav2.battery_status.tlog"}


@pytest.fixture(params=["as-is", "MAVLINK20"])
def dialect_env(request):
    """Run with MAVLINK20 unset (pymavlink picks by the first frame) or set."""
    saved = os.environ.get("MAVLINK20")
    if request.param == "MAVLINK20":
        os.environ["MAVLINK20"] = "1"
    else:
        os.environ.pop("MAVLINK20", None)
    yield request.param
    if saved is None:
        os.environ.pop("MAVLINK20", None)
    else:
        os.environ["MAVLINK20"] = saved


def _pymavlink(path) -> tuple[list, int]:
    with contextlib.redirect_stdout(io.StringIO()):
        conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega",
                                          robust_parsing=True)
    msgs, bad = [], 0
    while True:
        m = conn.recv_msg()
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            bad += 1
        else:
            msgs.append(m)
    conn.close()
    return msgs, bad


def _check_same(path, expect_fast: bool = True):
    """scan_tlog(path) is None or holds exactly pymavlink's messages; returns it."""
    fs = scan_tlog(path, _WANTED)       # before pymavlink: it may set MAVLINK20
    msgs, bad = _pymavlink(path)
    if fs is None:
        assert not expect_fast, f"{path}: unexpected fallback"
        return None
    assert bad == 0
    assert fs.rx.size == len(msgs)
    np.testing.assert_array_equal(fs.rx, [m._timestamp for m in msgs])
    assert [fs.names[int(i)] for i in fs.msgid] == [m.get_type() for m in msgs]
    assert fs.sysid.tolist() == [m.get_srcSystem() for m in msgs]
    assert fs.compid.tolist() == [m.get_srcComponent() for m in msgs]
    assert fs.time_boot_ms.tolist() == [getattr(m, "time_boot_ms", -1) for m in msgs]
    for mtype, cols in fs.fields.items():
        sel = [m for m in msgs if m.get_type() == mtype]
        for f, col in cols.items():
            assert col.tolist() == [getattr(m, f) for m in sel], (mtype, f)
    return fs


@pytest.mark.parametrize("path", real_params("*/*.tlog"))
def test_real_tlogs_equal_pymavlink(path, dialect_env):
    if path.name in BAD_DATA:   # pymavlink's robust parser (bad-chunk counting) reads these
        assert scan_tlog(path, _WANTED) is None
    else:
        _check_same(path)



def _reference(path, monkeypatch, **kw):
    with monkeypatch.context() as m:
        m.setattr(ms, "scan_tlog", lambda *a, **k: None)
        return read_mavlink(path, **kw)


@pytest.mark.parametrize("path", [p for p in real_params("*/*.tlog")
                                  if p.values[0] is None or p.values[0].name not in BAD_DATA])
def test_importer_fast_path_equals_pymavlink_path(path, monkeypatch):
    assert scan_tlog(path, _WANTED) is not None
    assert_flights_equal(read_mavlink(path), _reference(path, monkeypatch))


def test_simulated_tlog(tmp_path, monkeypatch):
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import to_topic_log
    from hexaid.sim.scenarios import tether
    from hexaid.sim.writers import write_log

    res = simulate(tether(seed=2, duration_s=3.0).config)
    p = write_log(to_topic_log(res, 2), tmp_path / "sim.tlog", "tlog")
    fs = _check_same(p)
    assert fs.fields["DEBUG_VECT"]["name"][:2].tolist() == ["DOB_DHAT", "DOB_ACMD"]
    assert_flights_equal(read_mavlink(p), _reference(p, monkeypatch))


def test_block_by_block_reading_equals_whole_arrays(tmp_path, monkeypatch):
    """The memory-bounded paths (file regions, message blocks, key blocks, bin slices)
    give the same scan and Flight as one block would."""
    import functools

    from hexaid.io.tlog_clock import bin_minima
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import to_topic_log
    from hexaid.sim.scenarios import tether
    from hexaid.sim.writers import write_log

    res = simulate(tether(seed=1, duration_s=2.0).config)
    p = write_log(to_topic_log(res, 1), tmp_path / "sim.tlog", "tlog")
    whole, fl = scan_tlog(p, _WANTED), read_mavlink(p)
    with monkeypatch.context() as m:
        m.setattr(ms, "_CHUNK", 4099)
        m.setattr(ms, "_DECODE_BLOCK", 7)
        m.setattr(ms, "_first_order", functools.partial(ms._first_order, block=5))
        small = scan_tlog(p, _WANTED)
        assert_flights_equal(read_mavlink(p), fl)
    for a in ("rx", "msgid", "sysid", "compid", "time_boot_ms"):
        np.testing.assert_array_equal(getattr(small, a), getattr(whole, a))
    assert small.fields.keys() == whole.fields.keys()
    for name, cols in whole.fields.items():
        for f, col in cols.items():
            assert small.fields[name][f].tolist() == col.tolist(), (name, f)
    keys = np.array([3, 3, 1, 7, 1, 3, 9, 7], dtype=np.uint16)
    for block in (1, 3, 100):
        u, first = ms._first_order(keys, block=block)
        assert u.tolist() == [3, 1, 7, 9] and first.tolist() == [0, 2, 3, 6]
    rng = np.random.default_rng(0)
    rx = np.sort(np.round(rng.uniform(0, 50, 2000), 1))      # repeated stamps too
    d = rng.normal(size=rx.size)
    for nbin in (1, 7, 20):
        assert bin_minima(rx, d, nbin, True) == bin_minima(rx, d, nbin, False)


# --------------------------------------------------------------------------- hand-made


def _messages() -> list:
    out = [mav2.MAVLink_heartbeat_message(13, 12, 81, 0, 4, 3)]
    out.append(mav2.MAVLink_param_value_message(b"MPC_THR_HOVER", 0.5, 3, 9, 0))
    out.append(mav2.MAVLink_system_time_message(1_767_225_600_000_000, 1000))
    for k in range(60):
        t = 1000 + 4 * k
        out.append(mav2.MAVLink_highres_imu_message(t * 1000, 0.1 * k, 0.0, -9.8, 0.01, 0.0,
                                                    0.0, 0, 0, 0, 0, 0, 0, 0, 63, k % 2))
        out.append(mav2.MAVLink_attitude_message(t, 0.01 * k, 0.0, 0.0, 0.0, 0.0, 0.0))
        out.append(mav2.MAVLink_attitude_target_message(t, 7, [1.0, 0.0, 0.0, 0.0],
                                                        0.0, 0.0, 0.0, 0.4 + 0.001 * k))
        out.append(mav2.MAVLink_debug_vect_message(b"DOB_DHAT", t * 1000, 0.0, 0.0, 0.0))
    return out


def _tlog(kind: str = "v2", sign_every: int = 0) -> bytes:
    buf = io.BytesIO()
    mav = mav2.MAVLink(buf, srcSystem=1, srcComponent=1)
    if sign_every:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.link_id = 0
        mav.signing.timestamp = 1
    out = io.BytesIO()
    for k, msg in enumerate(_messages()):
        buf.seek(0)
        buf.truncate()
        mav.signing.sign_outgoing = bool(sign_every) and k % sign_every == 0
        v1 = kind == "v1" or (kind == "mixed" and k % 3 == 0)
        mav.send(msg, force_mavlink1=v1)
        out.write(struct.pack(">Q", 1_767_225_601_000_000 + 4000 * k))
        out.write(buf.getvalue())
    return out.getvalue()


@pytest.mark.parametrize("kind,sign", [("v2", 0), ("v1", 0), ("mixed", 0), ("v2", 3)])
def test_hand_made_tlogs(tmp_path, dialect_env, kind, sign):
    raw = _tlog(kind, sign)
    p = tmp_path / f"{kind}{sign}.tlog"
    p.write_bytes(raw)
    fs = _check_same(p, expect_fast=True)
    # v2 truncates trailing zero bytes: the payloads were zero-extended on the way in
    assert fs.fields["ATTITUDE_TARGET"]["q"].shape == (60, 4)


@pytest.mark.parametrize("cut", [1, 5, 8, 9, 10, 12, 20, 40])
def test_cut_last_record_like_pymavlink(tmp_path, dialect_env, cut):
    raw = _tlog("v2")
    p = tmp_path / f"cut{cut}.tlog"
    p.write_bytes(raw[:len(raw) - cut])
    fs = _check_same(p, expect_fast=False)
    if fs is not None:
        assert fs.cut_tail_bytes > 0


@pytest.mark.parametrize("damage", ["garbage", "crc", "unknown_id", "incompat"])
def test_unusual_content_falls_back(tmp_path, damage):
    raw = bytearray(_tlog("v2"))
    first = 8 + 12 + raw[9]         # end of the first frame (a v2 HEARTBEAT)
    if damage == "garbage":
        raw[first:first] = b"\x00\x11\x22"
    elif damage == "crc":
        raw[first - 1] ^= 0xFF
    elif damage == "unknown_id":
        raw[8 + 7:8 + 10] = (0xFFFFF0).to_bytes(3, "little")
    else:
        raw[8 + 2] = 0x04
    p = tmp_path / f"{damage}.tlog"
    p.write_bytes(bytes(raw))
    assert scan_tlog(p, _WANTED) is None
    msgs, bad = _pymavlink(p)
    assert bad >= 1 or damage == "unknown_id"


def test_crc_equals_pymavlink():
    rng = np.random.default_rng(1)
    data = rng.integers(0, 256, (20, 33)).astype(np.uint8)
    got = crc_x25(data, 93)
    for row, c in zip(data, got, strict=True):
        ref = mav2.x25crc(bytes(row))
        ref.accumulate(bytes([93]))
        assert ref.crc == int(c)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pos=st.integers(0, 20_000), byte=st.integers(0, 255), cut=st.integers(0, 200))
def test_damage_never_gives_a_different_result(tmp_path, pos, byte, cut):
    raw = bytearray(_tlog("v2"))
    raw[pos % len(raw)] = byte
    raw = bytes(raw[:len(raw) - cut])
    p = Path(tmp_path) / f"h{pos}_{byte}_{cut}.tlog"
    p.write_bytes(raw)
    _check_same(p, expect_fast=False)
