"""Vectorised tlog scan: pymavlink's messages without a Python loop per message.

A tlog is a sequence of records, an 8-byte big-endian receive time [µs since the Unix
epoch] followed by one MAVLink frame (v1: ``0xFE len seq sys comp msgid payload crc``;
v2: ``0xFD len incompat compat seq sys comp msgid[3] payload crc``).  pymavlink reads them
one by one (about 80 µs per message).  :func:`scan_tlog` finds the frames with numpy:
candidate frame starts are the magic bytes whose length, flags and message id are
plausible for the dialect; runs of candidates whose next record starts exactly at the next
candidate are followed from the first record (offset 8) and must end exactly at the end of
the file.  Every frame's X.25 checksum (with the message's ``CRC_EXTRA``) is checked per
group of equal (id, version, length), and the wanted message types are decoded with one
``view`` of a structured dtype built from pymavlink's field definitions (wire order, i.e.
sorted by type size), v2 payloads cut short by trailing-zero truncation zero-extended
first, as pymavlink does.

The dialect is ``ardupilotmega`` in the generation pymavlink itself would use for the
file: MAVLink 2 definitions (with extension fields) when ``MAVLINK20`` is set in the
environment or the first frame is a v2 frame (pymavlink switches then, and sets
``MAVLINK20`` for the whole process), else the MAVLink 1 definitions.

Anything unusual returns ``None`` so that the caller iterates with pymavlink itself: a
record chain that does not reach the end of the file (garbage; a last record cut by the
end of file is dropped, as pymavlink drops it), a bad checksum, an unknown message id,
unknown incompat flags.  Signed v2 frames are read as pymavlink reads them without a key
(signature skipped); a payload longer than the message is cut to it and a shorter one
zero-extended, as pymavlink does.
"""

from __future__ import annotations

import mmap
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexaid.io.pages import release_pages, trim_heap
from hexaid.io.tlog_rows import Rows
from hexaid.progress import Progress

__all__ = ["TlogScan", "scan_tlog", "fill_scan", "crc_x25"]

_CHUNK = 1 << 24
_DECODE_BLOCK = 1 << 18      # messages decoded at once
_V1, _V2 = 0xFE, 0xFD
_NP = {"b": "i1", "B": "u1", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4", "q": "<i8",
       "Q": "<u8", "f": "<f4", "d": "<f8", "c": "S1"}


def _crc_table() -> np.ndarray:
    """X.25 step table: ``crc' = (crc >> 8) ^ T[(crc ^ byte) & 0xFF]`` (pymavlink's
    ``x25crc.accumulate`` depends on ``crc`` and ``byte`` only through that index)."""
    x = np.arange(256, dtype=np.uint32)
    t = (x ^ (x << 4)) & 0xFF
    return ((t << 8) ^ (t << 3) ^ (t >> 4)).astype(np.uint16)


_TABLE = _crc_table()


def crc_x25(data: np.ndarray, crc_extra: int) -> np.ndarray:
    """MAVLink X.25 checksums of the rows of ``data`` followed by ``crc_extra``.

    Parameters
    ----------
    data : ndarray of uint8, shape (n, m)
        One message per row: the frame from the byte after the magic to the payload end.
    crc_extra : int
        The message's ``CRC_EXTRA`` byte.

    Returns
    -------
    ndarray of uint16, shape (n,)
    """
    crc = np.full(data.shape[0], 0xFFFF, dtype=np.uint16)
    cols = np.ascontiguousarray(data.T)        # one contiguous row per byte position
    for j in range(cols.shape[0]):
        crc = (crc >> 8) ^ _TABLE[(crc ^ cols[j]) & 0xFF]
    crc = (crc >> 8) ^ _TABLE[(crc ^ np.uint16(crc_extra)) & 0xFF]
    return crc


@dataclass
class TlogScan:
    """Result of :func:`scan_tlog` (one entry per message, in file order).

    Attributes
    ----------
    rx : ndarray (n,) [s since the Unix epoch]
        Receive stamps (``uint64 µs * 1e-6``, as pymavlink computes ``_timestamp``).
    msgid, sysid, compid : ndarray (n,) of int (int32, uint8, uint8)
    names : dict[int, str]
        Message id -> pymavlink type name.
    fields : dict[str, dict[str, ndarray]]
        Decoded fields of the requested types (all messages of the type, in order).
    index : dict[str, ndarray]
        Type name -> indices into the per-message arrays.
    time_boot_ms : ndarray (n,) of int64
        ``time_boot_ms`` of each message that has the field, -1 elsewhere.
    wire_version : int
        1 or 2: the dialect generation used (see module docstring).
    cut_tail_bytes : int [byte]
        Length of a last record cut by the end of the file (dropped, as pymavlink does).
    """

    rx: np.ndarray
    msgid: np.ndarray
    sysid: np.ndarray
    compid: np.ndarray
    names: dict[int, str] = field(default_factory=dict)
    fields: dict[str, dict[str, Any]] = field(default_factory=dict)
    index: dict[str, np.ndarray] = field(default_factory=dict)
    time_boot_ms: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    wire_version: int = 2
    cut_tail_bytes: int = 0


class _Fallback(Exception):
    """Internal: the file needs pymavlink's own parse."""


def _dialect(first_magic: int):
    if "MAVLINK20" in os.environ or first_magic == _V2:
        from pymavlink.dialects.v20 import ardupilotmega as mod

        return mod, 2
    from pymavlink.dialects.v10 import ardupilotmega as mod

    return mod, 1


@dataclass
class _Layout:
    cls: Any
    size: int            # csize: the unpacker size (payload pymavlink decodes)
    dtype: np.dtype
    chars: tuple[str, ...]


_LAYOUTS: dict[tuple[int, int], _Layout] = {}


def _layout(cls, version: int) -> _Layout:
    key = (cls.id, version)
    if key in _LAYOUTS:
        return _LAYOUTS[key]
    fmt = cls.unpacker.format
    toks = re.findall(r"(\d*)([a-zA-Z])", fmt)
    names = list(cls.ordered_fieldnames)
    if len(toks) != len(names):
        raise _Fallback(f"{cls.msgname}: unexpected struct format {fmt}")
    dt, chars = [], []
    for (count, ch), name in zip(toks, names, strict=True):
        k = int(count) if count else 1
        if ch == "s":
            dt.append((name, f"S{k}"))
            chars.append(name)
        elif ch not in _NP:
            raise _Fallback(f"{cls.msgname}: struct code {ch}")
        else:
            dt.append((name, _NP[ch], (k,)) if k > 1 else (name, _NP[ch]))
    dtype = np.dtype(dt)
    if dtype.itemsize != cls.unpacker.size:
        raise _Fallback(f"{cls.msgname}: layout size")
    lay = _Layout(cls, dtype.itemsize, dtype, tuple(chars))
    _LAYOUTS[key] = lay
    return lay


def _strided(buf, n: int, itemsize: int) -> np.ndarray:
    count = n - itemsize + 1
    if count <= 0:
        return np.zeros((0,), dtype=np.dtype((np.void, max(itemsize, 1))))
    return np.ndarray((count,), dtype=np.dtype((np.void, itemsize)), buffer=buf, offset=0,
                      strides=(1,))


def _gather(mm, n: int, starts: np.ndarray, width: int) -> np.ndarray:
    """(len(starts), width) uint8 rows ``buf[s:s+width]``, ``starts`` ascending.

    Read a file region of about ``_CHUNK`` bytes at a time, whose pages are released after
    it, so the resident set never holds the whole file (the rows of one message type are
    spread over all of it)."""
    out = np.empty((starts.size, width), dtype=np.uint8)
    if starts.size == 0 or width == 0:
        return out
    v = _strided(mm, n, width)
    lo, hi = int(starts[0]), int(starts[-1])
    edges = np.searchsorted(starts, np.arange(lo, hi + 1, _CHUNK)[1:]).tolist()
    for a, b in zip([0] + edges, edges + [starts.size], strict=True):
        if b > a:
            out[a:b] = v[starts[a:b]].view(np.uint8).reshape(b - a, width)
            release_pages(mm, int(starts[a]), int(starts[b - 1]) + width)
    return out


def scan_tlog(path: str | Path, wanted: dict[str, tuple[str, ...]]) -> TlogScan | None:
    """Read every MAVLink message of a clean tlog, decoding the ``wanted`` types.

    Parameters
    ----------
    path : str or Path
        The ``.tlog`` file.
    wanted : dict[str, tuple[str, ...]]
        Message type -> field names to decode (a field the dialect's message lacks is
        returned as zeros, as ``getattr(msg, name, 0)`` gives).

    Returns
    -------
    TlogScan or None
        The messages; None when the file holds anything unusual (module docstring): read
        it with pymavlink then.
    """
    try:
        with open(path, "rb") as fh:
            n = fh.seek(0, 2)
            if n < 8 + 8:
                return None
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm, \
                    Progress(f"reading {Path(path).name}", n) as bar:
                try:
                    out = _scan(mm, n, wanted, bar)
                except (_Fallback, ValueError, KeyError, IndexError, TypeError,
                        OverflowError, MemoryError):
                    out = None   # leaving the handler frees the frame's views of the map
            return out
    except (OSError, ValueError, BufferError):
        return None


def _scan(mm, n: int, wanted: dict[str, tuple[str, ...]], bar: Progress) -> TlogScan:
    """The messages of the mapped tlog ``mm`` (``n`` bytes), the ``wanted`` types decoded;
    raises :class:`_Fallback` (or a numpy error) when pymavlink is needed."""
    u8 = np.frombuffer(mm, dtype=np.uint8)
    if u8[8] not in (_V1, _V2):
        raise _Fallback("no frame at offset 8")
    mod, version = _dialect(int(u8[8]))
    mmap_ = mod.mavlink_map
    max_id = max(max(mmap_) + 1, 256)
    c, is2, plen, mid, nxt = _frame_candidates(u8, mm, n, mmap_, max_id, bar)
    runs, tail = _follow_chain(u8, n, c, nxt)
    del nxt
    idx = np.concatenate([np.arange(a, b + 1) for a, b in runs])
    c, is2, plen, mid = c[idx], is2[idx], plen[idx], mid[idx]
    del idx
    trim_heap()                          # the candidates' arrays are freed
    _check_crcs(mm, n, c, is2, plen, mid, mmap_, max_id, bar)
    stamp = _gather(mm, n, c - 8, 8).view(">u8").ravel()
    rx = stamp.astype(np.float64) * 1.0e-6
    del stamp
    ids = _gather(mm, n, c + 3, 4)           # v1: sys, comp at +3, +4; v2: at +5, +6
    sysid = np.where(is2, ids[:, 2], ids[:, 0])
    compid = np.where(is2, ids[:, 3], ids[:, 1])
    del ids
    out = TlogScan(rx=rx, msgid=mid, sysid=sysid, compid=compid, wire_version=version,
                   cut_tail_bytes=tail)
    hdr = np.where(is2, 10, 6).astype(np.uint8)
    out.time_boot_ms = _decode_types(mm, n, c, hdr, plen, mid, mmap_, version, wanted, out)
    return out


def _frame_candidates(u8: np.ndarray, mm, n: int, mmap_: dict, max_id: int, bar: Progress
                      ) -> tuple[np.ndarray, ...]:
    """Plausible frame starts of the whole file, pruned of those whose successor is not a
    candidate (nor the end of file): (offset, is v2, payload length, msgid, next start)."""
    known_id = np.zeros(max_id, dtype=bool)
    known_id[list(mmap_)] = True
    parts = []
    for lo in range(8, n, _CHUNK):
        parts.append(_chunk_candidates(u8, lo, min(lo + _CHUNK, n), n, known_id))
        release_pages(mm, lo, min(lo + _CHUNK, n))
        bar.update(0.3 * min(lo + _CHUNK, n))
    c = np.concatenate([q[0] for q in parts])
    is2 = np.concatenate([q[1] for q in parts])
    plen = np.concatenate([q[2] for q in parts])
    mid = np.concatenate([q[3] for q in parts])
    flen = np.concatenate([q[4] for q in parts])
    del parts
    nxt = c + flen + 8                      # next frame start
    del flen
    for _ in range(4):
        j = np.minimum(np.searchsorted(c, nxt), c.size - 1)
        keep = (c[j] == nxt) | (nxt + 8 + 280 > n)   # successor, or near a cut end
        if keep.all():
            break
        c, is2, plen, mid, nxt = (a[keep] for a in (c, is2, plen, mid, nxt))
        del j, keep
    if c.size == 0:
        raise _Fallback("no frames")
    return c, is2, plen, mid, nxt


def _follow_chain(u8: np.ndarray, n: int, c: np.ndarray, nxt: np.ndarray
                  ) -> tuple[list[tuple[int, int]], int]:
    """Follow the record chain from the first record, jumping over runs of consecutive
    links: the runs ``(first, last)`` candidate index, and the bytes of a cut last record."""
    succ = np.searchsorted(c, nxt)
    link = succ < c.size
    link[link] = c[succ[link]] == nxt[link]
    run_break = ~link | (succ != np.arange(1, c.size + 1))
    brk = np.flatnonzero(run_break)
    run_end = brk[np.searchsorted(brk, np.arange(c.size))]   # last index of k's run
    del run_break, brk
    runs = []
    tail = 0
    k = int(np.searchsorted(c, 8))
    if k >= c.size or c[k] != 8:
        tail = _cut_tail(u8, n, 8)
    else:
        while True:
            j = int(run_end[k])
            runs.append((k, j))
            if link[j]:
                k = int(succ[j])
                continue
            pos = int(nxt[j])
            if pos != n + 8:
                tail = _cut_tail(u8, n, pos)
            break
    if not runs:
        raise _Fallback("no frames")
    return runs, tail


def _check_crcs(mm, n: int, c: np.ndarray, is2: np.ndarray, plen: np.ndarray, mid: np.ndarray,
                mmap_: dict, max_id: int, bar: Progress) -> None:
    """Check every frame's X.25 checksum, per (id, version, length); few groups: one mask
    per group, no sort.  A bad one raises :class:`_Fallback`."""
    dense = np.full(max_id, -1, dtype=np.int64)
    ids_here = np.flatnonzero(np.bincount(mid, minlength=max_id))
    dense[ids_here] = np.arange(ids_here.size)
    key = (dense[mid] << 9) | (is2.astype(np.int64) << 8) | plen
    counts = np.bincount(key)
    done = 0
    for kk in np.flatnonzero(counts).tolist():
        sel = np.flatnonzero(key == kk)
        m_id, v2, L = int(ids_here[kk >> 9]), (kk >> 8) & 1, kk & 0xFF
        h = 10 if v2 else 6
        body = _gather(mm, n, c[sel] + 1, h - 1 + L)
        crc = crc_x25(body, int(mmap_[m_id].crc_extra))
        got = _gather(mm, n, c[sel] + h + L, 2)
        got = got[:, 0].astype(np.uint16) | (got[:, 1].astype(np.uint16) << 8)
        if not np.array_equal(crc, got):
            raise _Fallback(f"bad checksum in message id {m_id}")
        done += sel.size
        bar.update(0.3 * n + 0.5 * n * done / max(key.size, 1))
        del sel, body, crc, got


def _decode_types(mm, n: int, c: np.ndarray, hdr: np.ndarray, plen: np.ndarray, mid: np.ndarray,
                  mmap_: dict, version: int, wanted: dict[str, tuple[str, ...]], out: TlogScan
                  ) -> np.ndarray:
    """Fill ``out.names``, ``out.index`` and ``out.fields`` (the wanted types, HEARTBEAT and
    SYSTEM_TIME); returns every message's ``time_boot_ms`` (-1 where it has none)."""
    tbm = np.full(c.size, -1, dtype=np.int64)
    by_name = {}
    for m_id in np.unique(mid).tolist():
        cls = mmap_[m_id]
        name = cls.msgname
        out.names[m_id] = name
        sel = np.flatnonzero(mid == m_id)
        out.index[name] = sel
        by_name[name] = (cls, sel)
    for name, (cls, sel) in by_name.items():
        has_tb = "time_boot_ms" in cls.fieldnames
        need = name in wanted or name in ("HEARTBEAT", "SYSTEM_TIME")
        if not (has_tb or need):
            continue
        lay = _layout(cls, version)
        names_here = set(wanted.get(name, ())) | {"type", "autopilot", "time_unix_usec",
                                                  "time_boot_ms"}
        keep = [f for f in lay.dtype.names if f in names_here] if need else []
        cols: dict[str, Any] = {f: np.empty(sel.size, dtype=lay.dtype[f]) for f in keep}
        # a block of messages at a time: the records' temporaries stay small
        for a in range(0, sel.size, _DECODE_BLOCK):
            s_ = sel[a:a + _DECODE_BLOCK]
            rec = _decode(mm, n, c[s_], hdr[s_], plen[s_], lay)
            if has_tb:
                tbm[s_] = rec["time_boot_ms"]
            for f in keep:
                cols[f][a:a + s_.size] = rec[f]
            del rec, s_
        if need:
            out.fields[name] = {f: (_strings(v) if f in lay.chars else v)
                                for f, v in cols.items()}
        del cols
    return tbm


def _chunk_candidates(u8: np.ndarray, lo: int, hi: int, n: int, known_id: np.ndarray):
    """Plausible frame starts in [lo, hi): (offset, is v2, payload length, msgid, frame
    length) arrays; the frame must end inside the file."""
    i = np.flatnonzero((u8[lo:hi] == _V2) | (u8[lo:hi] == _V1)).astype(np.int64) + lo
    is2 = u8[i] == _V2
    i = i[np.where(is2, i + 10 <= n, i + 6 <= n)]
    is2 = u8[i] == _V2
    last = n - 1
    b = [u8[np.minimum(i + d, last)].astype(np.int64) for d in (1, 2, 5, 7, 8, 9)]
    plen, flags = b[0], np.where(is2, b[1], 0)
    mid = np.where(is2, b[3] | (b[4] << 8) | (b[5] << 16), b[2])
    known = mid < known_id.size
    good = known & known_id[np.where(known, mid, 0)] & (flags <= 1)
    # any length: pymavlink zero-extends a short payload and cuts a long one
    flen = np.where(is2, plen + 12 + 13 * (flags == 1), plen + 8)   # signed: + signature
    good &= i + flen <= n
    return (i[good], is2[good], plen[good].astype(np.uint8), mid[good].astype(np.int32),
            flen[good])


def _cut_tail(u8: np.ndarray, n: int, pos: int) -> int:
    """Bytes of a last record cut by the end of file, which pymavlink drops silently (its
    stamp, then a frame whose header says it is longer than what is left); else fallback."""
    rem = n - (pos - 8)
    if rem <= 8:
        return rem                        # a stamp alone: pre_message reads it, no frame
    magic = int(u8[pos])
    if magic == _V2:
        if pos + 3 > n:
            return rem
        flen = int(u8[pos + 1]) + 12 + (13 if int(u8[pos + 2]) & 1 else 0)
    elif magic == _V1:
        if pos + 2 > n:
            return rem
        flen = int(u8[pos + 1]) + 8
    else:
        raise _Fallback(f"no valid frame at {pos}")
    if pos + flen <= n:
        raise _Fallback(f"no valid frame at {pos}")
    return rem


def _decode(mm, n: int, starts: np.ndarray, hdr: np.ndarray, plen: np.ndarray,
            lay: _Layout) -> np.ndarray:
    """Structured records of one message type (payloads zero-extended to the layout)."""
    pstart = starts + hdr
    if plen.size and int(plen.min()) >= lay.size:       # no short payload: one gather
        return _gather(mm, n, pstart, lay.size).view(lay.dtype).ravel()
    out = np.zeros((starts.size, lay.size), dtype=np.uint8)
    for L in np.unique(plen).tolist():
        sel = np.flatnonzero(plen == L)
        w = min(L, lay.size)
        if w:
            out[sel, :w] = _gather(mm, n, pstart[sel], w)
    return out.view(lay.dtype).ravel()


def _strings(raw: np.ndarray) -> np.ndarray:
    """pymavlink's char-field strings: up to the first NUL, ASCII with replacement."""
    uniq, inv = np.unique(raw, return_inverse=True)
    dec = [bytes(u).split(b"\x00", 1)[0].decode("ascii", errors="replace") for u in uniq]
    if not dec:
        return np.zeros(0, dtype=str)
    # an object array of the few distinct str objects: 8 bytes a message, where a str
    # array would take 4 bytes per character of the longest name
    labels = np.empty(len(dec), dtype=object)
    labels[:] = dec
    return labels[inv.ravel()]


def _first_order(keys: np.ndarray, block: int = 1 << 20) -> tuple[np.ndarray, np.ndarray]:
    """Unique ``keys`` in order of first appearance, and each one's first index (a block
    of ``block`` keys at a time: the sort's temporaries stay small on millions of keys)."""
    first: dict = {}
    for a in range(0, keys.size, block):
        u, i = np.unique(keys[a:a + block], return_index=True)
        for v, j in zip(u.tolist(), i.tolist(), strict=True):
            if v not in first:
                first[v] = a + j
    order = sorted(first, key=first.__getitem__)
    return (np.array(order, dtype=keys.dtype),
            np.array([first[v] for v in order], dtype=np.int64))


def fill_scan(fs: TlogScan, sc: Any, wanted: dict[str, tuple[str, ...]]) -> None:
    """Fill the tlog importer's scan record ``sc`` from ``fs`` as its pymavlink loop would.

    Parameters
    ----------
    fs : TlogScan
        The vectorised scan; consumed: its ``rx`` and ``time_boot_ms`` are emptied (the
        importer's peak memory), the rest is left as it was.
    sc : hexaid.io.tlog._Scan
        An empty scan record: ``counts``, ``rx``, ``heartbeats``, ``per_src``, ``data``
        (:class:`Rows`), ``boot`` (``(rx [s], time_boot_ms)`` arrays), ``system_time``,
        ``first_rx``, ``n_messages`` are filled with the same values and the same dict
        insertion orders (first appearance) as the message loop gives.
    wanted : dict[str, tuple[str, ...]]
        Message type -> fields, as passed to :func:`scan_tlog`.
    """
    n = int(fs.rx.size)
    sc.n_messages = n
    sc.first_rx = float(fs.rx[0]) if n else None
    # (sysid << 8) | compid in 16 bits: the per-message arrays are the scan's bulk
    src_key = (fs.sysid.astype(np.uint16) << 8) | fs.compid
    names = {m: fs.names[m] for m in fs.names}
    _fill_counts(fs, sc, src_key, names)
    _fill_sources(fs, sc, src_key)
    # consumed: sc holds what the importer needs of them (the scan's bulk)
    fs.time_boot_ms, fs.rx = np.zeros(0, np.int64), np.zeros(0)
    found = _wanted_blocks(fs, src_key, names, wanted)
    del src_key
    for _, k, name, pos in found:
        src = (k >> 8, k & 0xFF)
        dec = fs.fields.get(name, {})
        size = fs.index[name].size if pos is None else pos.size
        cols = [(dec[f] if pos is None else dec[f][pos]) if f in dec
                else np.zeros(size, dtype=np.int64) for f in wanted[name]]
        rx = sc.rx[name] if pos is None else sc.rx[name][pos]     # shared when all rows
        sc.data[src][name] = Rows(rx, cols)


def _fill_counts(fs: TlogScan, sc: Any, src_key: np.ndarray, names: dict[int, str]) -> None:
    """``sc.counts`` and ``sc.rx`` per type and ``sc.per_src``, in first-appearance order."""
    from collections import Counter

    type_order, _ = _first_order(fs.msgid)
    for m_id in type_order.tolist():
        name = names[m_id]
        sel = fs.index[name]
        keys = src_key[sel]
        vals, cnts = np.unique(keys, return_counts=True)
        count_of = dict(zip(vals.tolist(), cnts.tolist(), strict=True))
        sc.counts[name] = Counter({f"{k >> 8}:{k & 0xFF}": count_of[k]
                                   for k in _first_order(keys)[0].tolist()})
        sc.rx[name] = fs.rx[sel]
        del keys
    vals, cnts = np.unique(src_key, return_counts=True)
    tot = dict(zip(vals.tolist(), cnts.tolist(), strict=True))
    for k in _first_order(src_key)[0].tolist():
        sc.per_src[(k >> 8, k & 0xFF)] = tot[k]


def _fill_sources(fs: TlogScan, sc: Any, src_key: np.ndarray) -> None:
    """``sc.heartbeats`` (last type and autopilot per source), ``sc.system_time`` and
    ``sc.boot`` (receive times and ``time_boot_ms`` per system)."""
    hb = fs.index.get("HEARTBEAT")
    if hb is not None and hb.size:
        f = fs.fields["HEARTBEAT"]
        for k in _first_order(src_key[hb])[0].tolist():
            last = np.flatnonzero(src_key[hb] == k)[-1]
            sc.heartbeats[(k >> 8, k & 0xFF)] = (int(f["type"][last]), int(f["autopilot"][last]))
    st = fs.index.get("SYSTEM_TIME")
    if st is not None and st.size:
        f = fs.fields["SYSTEM_TIME"]
        for j, s in enumerate(fs.sysid[st].tolist()):
            sc.system_time[s].append((int(f["time_unix_usec"][j]), int(f["time_boot_ms"][j])))
    has_tb = fs.time_boot_ms >= 0
    for s in _first_order(fs.sysid[has_tb])[0].tolist():
        sel = np.flatnonzero(has_tb & (fs.sysid == s))
        sc.boot[s] = (fs.rx[sel], fs.time_boot_ms[sel])
        del sel


def _wanted_blocks(fs: TlogScan, src_key: np.ndarray, names: dict[int, str],
                   wanted: dict[str, tuple[str, ...]]) -> list[tuple]:
    """The wanted types per source: ``(first file index, source key, name, positions or
    None)``, sources in order of their first wanted message, types within a source in order
    of their first message from it (the message loop's dict orders)."""
    found = []
    for name in names.values():
        if name not in wanted:
            continue
        sel = fs.index[name]
        keys = src_key[sel]
        u, first = _first_order(keys)
        for k, j in zip(u.tolist(), first.tolist(), strict=True):
            pos = None if u.size == 1 else np.flatnonzero(keys == k)
            found.append((int(sel[j]), k, name, pos))
        del keys
    src_first: dict[int, int] = {}
    for g, k, _, _ in found:
        src_first[k] = min(g, src_first.get(k, g))
    found.sort(key=lambda x: (src_first[x[1]], x[0]))
    return found
