"""Damaged logs through the readers' fast paths: the results of the straightforward
definitions (the pyulog parse, the per-sample checks), bit for bit.

``scripts/fuzz_readers.py`` compares whole versions on hundreds of damaged copies of the
real logs; these tests keep the parts it found to rely on: the vectorised ULog scan on
damage that keeps the framing (it stays on its own path there), chunked and threaded,
and the shortcuts of the time-base and value checks on the arrays damage produces
(non-finite values, sums that overflow, huge gaps)."""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_flights_equal

from hexaid.io.flight import Channel, Flight, clean_time_base, find_gaps
from hexaid.io.timecheck import BREAK_FACTOR, BREAK_MIN_S, breaks
from hexaid.io.valuecheck import drop_value_outliers, value_limit

pytestmark = pytest.mark.filterwarnings("ignore::hexaid.errors.DataQualityWarning")

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "ident" / "flight.ulg"


def _payload_damaged(data: bytes, seed: int = 7) -> bytes:
    """``data`` (a ULog) with 300 bit flips and 300 float32 NaNs (4 x 0xFF) inside ``D``
    payloads (timestamps included), the message framing intact."""
    pos = 16
    while data[pos + 2] not in b"ADLC":         # the definitions section
        pos += 3 + struct.unpack_from("<H", data, pos)[0]
    pay = []
    while pos + 3 <= len(data):
        size, typ = struct.unpack_from("<HB", data, pos)
        if typ == ord("D") and size >= 14 and pos + 3 + size <= len(data):
            pay.append((pos + 5, pos + 3 + size))       # after the msg_id
        pos += 3 + size
    rng = random.Random(seed)
    b = bytearray(data)
    for _ in range(300):
        a, e = pay[rng.randrange(len(pay))]
        b[rng.randrange(a, e)] ^= 1 << rng.randrange(8)
    for _ in range(300):
        a, e = pay[rng.randrange(len(pay))]
        i = rng.randrange(a + 8, e - 3)
        b[i:i + 4] = b"\xff\xff\xff\xff"
    return bytes(b)


@pytest.fixture(scope="module")
def damaged(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("damaged") / "flight.ulg"
    p.write_bytes(_payload_damaged(SAMPLE.read_bytes()))
    return p


@pytest.mark.parametrize("chunk, jobs", [(None, "1"), (40_961, "2")], ids=["whole", "chunks-2-threads"])
def test_payload_damage_fast_scan_equals_pyulog(damaged, chunk, jobs, monkeypatch):
    """The fast scan reads the damaged sample (NaNs, flipped stamps and values) as the
    pyulog path does, in one chunk and in some 60 chunks on two threads; the damage is
    seen (non-finite samples dropped, outlying stamps, impossible values)."""
    import hexaid.io.ulog_scan as us
    from hexaid.io import read_flight

    if chunk:
        monkeypatch.setattr(us, "_CHUNK", chunk)
    monkeypatch.setenv("HEXAID_JOBS", jobs)
    fast = read_flight(damaged)
    assert fast.info["topic_counts_from"] == "vectorised scan"
    with monkeypatch.context() as m:
        m.setattr(us, "scan_ulog", lambda *a, **k: None)
        ref = read_flight(damaged)
    assert ref.info["topic_counts_from"] != "vectorised scan"
    assert_flights_equal(fast, ref, skip_info=("raw_topics", "topic_counts_from"))
    for a, b in zip(fast.channels.values(), ref.channels.values()):   # bit for bit
        assert a.t_s.tobytes() == b.t_s.tobytes() and a.values.tobytes() == b.values.tobytes()
    codes = {getattr(w, "code", None) for w in fast.warnings}
    assert {"samples-dropped", "implausible-values"} <= codes, codes


# ----------------------------------------------------------------- the checks' shortcuts

def _clean_reference(t, v):
    """clean_time_base's non-finite step by its definition (per sample)."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    ok = np.isfinite(t) & (np.isfinite(v) if v.ndim == 1 else np.all(np.isfinite(v), axis=1))
    return t[ok], v[ok], int((~ok).sum())


def _gaps_reference(t, factor=5.0):
    dt = np.diff(t)
    med = float(np.median(dt)) if dt.size else 0.0
    return int(np.count_nonzero(dt > factor * med)) if t.size >= 3 and med > 0 else 0


def _breaks_reference(t):
    dt = np.diff(np.asarray(t, float))
    if not dt.size:
        return []
    med = float(np.median(dt))
    limit = max(BREAK_MIN_S, BREAK_FACTOR * med) if math.isfinite(med) else BREAK_MIN_S
    return np.flatnonzero(~(dt <= limit)).tolist()


_BIG = 1.5e308      # finite, but two of them sum to inf


@pytest.mark.parametrize("t, v", [
    (np.arange(5.0), np.full(5, _BIG)),                              # the sum overflows
    (np.arange(5.0), np.array([1.0, np.inf, -np.inf, 2.0, 3.0])),     # inf - inf
    (np.array([0.0, np.nan, 2.0, 3.0]), np.zeros((4, 3))),
    (np.arange(4.0), np.array([[0, 0, 0], [np.nan, 1, 1], [_BIG, _BIG, 0], [1, 2, 3.0]])),
    (np.zeros(0), np.zeros(0)),
    (np.array([1.0]), np.array([np.nan])),
])
def test_clean_time_base_shortcut_equals_definition(t, v):
    w: list = []
    got_t, got_v = clean_time_base("x", t, v, w)
    ref_t, ref_v, n_bad = _clean_reference(t, v)
    assert got_t.tobytes() == ref_t.tobytes() and got_v.tobytes() == ref_v.tobytes()
    assert len(w) == (1 if n_bad else 0)
    if n_bad:
        assert f"dropped {n_bad} samples" in str(w[0])


@pytest.mark.parametrize("t", [
    np.arange(10.0),                                   # regular: no gap
    np.r_[0.0, 1.0, 2.0, 7.0, 8.0],                    # a gap of exactly 5x the shortest
    np.r_[0.0, 1.0, 2.0, 7.001, 8.0],                  # just over
    np.r_[0.0, 1.0, 1.5, 6.5, 7.0, 8.0],               # median 1: gap 5 not over 5x
    np.r_[np.arange(0, 1, 0.004), 9.2e12],             # a flipped stamp far away
    np.r_[0.0, 1e-9, 1.0, 2.0],
])
def test_find_gaps_and_breaks_shortcuts_equal_definitions(t):
    w: list = []
    find_gaps("x", t, w)
    n = _gaps_reference(t)
    assert len(w) == (1 if n else 0)
    if n:
        assert f"{n} dropouts" in str(w[0])
    assert breaks(t).tolist() == _breaks_reference(t)
    for dt in (BREAK_MIN_S, BREAK_MIN_S / BREAK_FACTOR, BREAK_MIN_S * 1.0001):
        tt = np.r_[0.0, dt, 2 * dt, 3 * dt + BREAK_MIN_S / BREAK_FACTOR]
        assert breaks(tt).tolist() == _breaks_reference(tt)
    tn = t.copy()
    if tn.size > 2:
        tn[1] = np.nan                                  # NaN gaps are breaks
        assert breaks(tn).tolist() == _breaks_reference(tn)


@pytest.mark.parametrize("rows", [
    [[0.0, 0.0, 100.0], [-100.0, 0.0, 0.0], [1.0, 2.0, 3.0]],     # at the limit: kept
    [[0.0, 0.0, 100.0], [-100.0000001, 0.0, 0.0], [1.0, 2.0, 3.0]],
    [[0.0, np.nan, 0.0], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0]],        # NaN: dropped
    [[np.inf, 0.0, 0.0], [1.0, 2.0, 3.0], [0.0, 0.0, -1e300]],
])
def test_value_check_shortcut_equals_definition(rows):
    v = np.array(rows)
    t = np.arange(len(v), dtype=float)
    fl = Flight(path=Path("x.ulg"), format="ulog", channels={"gyro": Channel("gyro", t, v, "g", "rad/s")})
    out = drop_value_outliers(fl)
    limit = value_limit("gyro", "rad/s")
    assert limit == 100.0
    keep = np.max(np.abs(v), axis=1) <= limit                       # NaN fails it
    assert out.channels["gyro"].values.tobytes() == v[keep].tobytes()
    assert out.channels["gyro"].t_s.tobytes() == t[keep].tobytes()
    assert len(out.warnings) == (0 if keep.all() else 1)
    assert (out is fl) == bool(keep.all())


def test_a_channel_cut_to_one_sample_is_named_as_such():
    """A log cut short can leave a channel with one sample: the error says so (it used to
    say 'no attitude channel' while listing 'attitude' among the channels found)."""
    from hexaid.errors import MissingSignalError

    t = np.arange(3.0)
    fl = Flight(path=Path("cut.bin"), format="bin", channels={
        "attitude": Channel("attitude", t[:1], np.array([[1.0, 0, 0, 0]]), "q", "1"),
        "accel": Channel("accel", t, np.zeros((3, 3)), "a", "m/s^2")})
    assert not fl.has("attitude") and fl.has("accel")
    with pytest.raises(MissingSignalError, match=r"cut.bin: the 'attitude' channel of this bin log "
                       r"has 1 sample \(at least 2 needed"):
        fl.channel("attitude")
    with pytest.raises(MissingSignalError, match="no 'gyro' channel.*found: accel, attitude"):
        fl.channel("gyro")
