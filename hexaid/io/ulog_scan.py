"""Vectorised ULog data-section scan: pyulog's result without a Python loop per message.

pyulog walks the data section one message at a time in Python (a few µs per message).
:func:`scan_ulog` finds the same messages with numpy and decodes each subscribed topic
with one gather of fixed-size records, then builds a real :class:`pyulog.ULog` whose state
equals ``ULog(path, message_name_filter_list=topics)`` (``ULog.__eq__`` holds; the tests
check it on every real log and on simulated ones).

How the messages are found.  A ULog message is ``u16 size, u8 type, payload``; the
message after the one at offset ``i`` starts at ``next(i) = i + 3 + size(i)``, so the
chain is intrinsic to the bytes.  Candidates are the offsets ``i`` with
``byte[i+2] == 'D'`` whose size is the record size of some format (plus 2 for the
``msg_id``).  Runs of candidates with ``next(c[k]) == c[k+1]`` are followed from the data
section's start: a run entered at a true message boundary contains only true messages,
whatever false candidates (payload bytes that happen to look like a header) exist, because
each link is checked.  Between runs the few other messages (``A L C I M P Q O S``) are
read one by one in Python with pyulog's own message classes, so their results are
pyulog's.  The walk must reach the end of the file (a message cut by the end of file is
dropped, as pyulog does); the scan then checks what pyulog would have checked per ``D``
message (known ``msg_id`` subscribed before use, size within the format's limits).

Anything unusual returns ``None`` so that the caller uses pyulog itself: a file that
pyulog's header parse marks corrupt, appended data sections (flag bits), unknown message
types in the data section (``R``, ``B``, garbage), ``D`` messages of unknown ids or odd
sizes, a reused ``msg_id``, formats without a ``timestamp``, an exception from a pyulog
message class.

Beside it, for the files it declines: :func:`count_topics`, a walk of the message headers
that only counts the messages of every topic (pyulog then decodes the needed ones), and
:func:`stats_from_ulog` / :func:`topic_infos`, the per-topic counts and rates of
``Flight.topics``.  The format sizes of both come from one table and one layout function.
"""

from __future__ import annotations

import contextlib
import mmap
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from hexaid.io.flight import TopicInfo
from hexaid.io.pages import release_pages
from hexaid.progress import Progress

__all__ = ["ULogScan", "scan_ulog", "TopicCounts", "count_topics", "stats_from_ulog", "topic_infos"]

_TYPE_SIZES = {
    "int8_t": 1, "uint8_t": 1, "int16_t": 2, "uint16_t": 2, "int32_t": 4, "uint32_t": 4,
    "int64_t": 8, "uint64_t": 8, "float": 4, "double": 8, "bool": 1, "char": 1,
}
_DEF_TYPES = frozenset(b"BFIMPQ")               # definitions section
_DATA_START = frozenset(b"ALC")                 # first message of the data section
_DATA_TYPES_SKIP = frozenset(b"IMPQLCSOR")      # data-section messages count_topics skips
_CHUNK = 1 << 23               # bytes per chunk (bounds temporary memory; two at a time)
_D = 0x44


#: ``(topic, multi_id)`` -> ``(count, first_us, last_us)``: ``D`` messages and the smallest /
#: largest ``timestamp`` [µs since boot]
Stats = dict[tuple[str, int], tuple[int, int, int]]


@dataclass
class ULogScan:
    """Result of :func:`scan_ulog`.

    Attributes
    ----------
    ulog : pyulog.ULog
        Equal to ``ULog(path, message_name_filter_list=topics, disable_str_exceptions=True)``.
    arrays : dict[(str, int), ndarray]
        ``(topic, multi_id)`` -> structured array of the subscribed topic's records, with
        pyulog's dtype (``ulog.data_list[k].data[field]`` are views of it).
    stats : dict[(str, int), (int, int, int)]
        Every topic instance of the log with data: ``(count, first_us, last_us)``, message
        count and smallest / largest ``timestamp`` [µs since boot] (:data:`Stats`).
    truncated_at : int or None [byte]
        Offset of a last message that runs past the end of the file (dropped).
    file_size : int [byte]
    """

    ulog: Any
    arrays: dict[tuple[str, int], np.ndarray] = field(default_factory=dict)
    stats: dict[tuple[str, int], tuple[int, int, int]] = field(default_factory=dict)
    truncated_at: int | None = None
    file_size: int = 0


class _Fallback(Exception):
    """Internal: the file needs pyulog's own parse."""


_ERRORS = (_Fallback, ValueError, KeyError, IndexError, TypeError, struct.error,
           OverflowError, UnicodeDecodeError, MemoryError)


def _layout(name: str, formats: dict, top: bool, depth: int = 0) -> tuple[int, int]:
    """(payload size [byte], offset of the top-level ``timestamp`` or -1) of a flattened ULog
    format; ``top``: drop trailing padding fields, as pyulog does for a topic's format."""
    if depth > 16:
        raise _Fallback("format nesting too deep")
    fields = list(formats[name].fields)
    if top:  # pyulog drops trailing top-level padding fields
        while fields and fields[-1][2].startswith("_padding"):
            fields.pop()
    size, ts_off = 0, -1
    for type_name, array_size, field_name in fields:
        if field_name == "timestamp" and ts_off < 0:
            ts_off = size
        n = max(int(array_size), 1)
        if type_name in _TYPE_SIZES:
            size += _TYPE_SIZES[type_name] * n
        else:
            size += _layout(type_name, formats, False, depth + 1)[0] * n
    return size, ts_off


def _candidate_sizes(formats: dict) -> np.ndarray:
    """Boolean lookup table over u16 sizes: plausible ``D`` message sizes."""
    lut = np.zeros(1 << 16, dtype=bool)
    for name in formats:
        for top in (True, False):
            with contextlib.suppress(KeyError, _Fallback):
                s = _layout(name, formats, top)[0] + 2
                if s < (1 << 16):
                    lut[s] = True
    return lut


def _candidates(u8: np.ndarray, start: int, end: int, lut: np.ndarray, bar=None,
                mm=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offsets ``i`` in [start, end) with ``u8[i+2] == 'D'``, a plausible size, and the
    whole message inside the buffer (sorted, int64), with the message size and the
    ``msg_id`` read there (uint16 each): read while the chunk is resident, so that the
    file is not paged in again for them."""
    # little-endian u16 at every byte offset (a view): the size at i, the msg_id at i + 3
    u16 = np.ndarray((max(u8.size - 1, 0),), dtype="<u2", buffer=u8, strides=(1,))

    def chunk(lo: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        hi = min(lo + _CHUNK, end)
        seg = u8[lo + 2:min(hi + 2, u8.size)]
        i = np.flatnonzero(seg == _D).astype(np.int64, copy=False) + lo
        if hi + 4 >= u8.size:                  # (else every i < hi has its 5 header bytes)
            i = i[i + 5 <= u8.size]
        size = u16[i]
        keep = lut[size]
        if hi + 3 + 0xFFFF > u8.size:          # (else every message fits in the file)
            keep &= i + 3 + size.astype(np.int64) <= u8.size
        i = i[keep]
        mid = u16[i + 3]
        if mm is not None:
            release_pages(mm, lo, hi)
        return i, size[keep], mid

    los = list(range(start, end, _CHUNK))
    parts = _two_threads(los, chunk, bar, lambda lo: 0.6 * min(lo + _CHUNK, end))
    if not parts:
        return np.zeros(0, np.int64), np.zeros(0, np.uint16), np.zeros(0, np.uint16)
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))


def _two_threads(items: list, work, bar=None, done=None) -> list:
    """``[work(x) for x in items]``, the second half in a thread
    (:func:`hexaid.parallel.in_two_halves`: numpy's loops release the GIL; each item's work
    is independent); the progress bar follows the first half."""
    from hexaid.parallel import in_two_halves

    each = None if bar is None else (lambda x: bar.update(done(x) / 2))
    out = in_two_halves(items, work, each=each)
    if bar is not None and items:
        bar.update(done(items[-1]))
    return out


def _data_start(buf, n: int) -> int:
    """Offset of the first data-section message (or ``n``), walking the definitions the
    way pyulog does for a file its header parse did not mark corrupt."""
    pos = 16
    unpack = struct.Struct("<HB").unpack_from
    while pos < n:
        if pos + 3 > n:
            raise _Fallback("cut inside a header")
        size, typ = unpack(buf, pos)
        if typ in _DATA_START:
            if pos + 3 + size > n:  # pyulog seeks back by more than it read: its own mess
                raise _Fallback("first data message cut by the end of file")
            return pos
        if pos + 3 + size > n:
            raise _Fallback("definitions cut by the end of file")
        pos += 3 + size
    return n


def _strided(buf, n: int, dtype: np.dtype) -> np.ndarray:
    """An (overlapping) array with an element of ``dtype`` at every byte offset."""
    dtype = np.dtype(dtype)
    count = n - dtype.itemsize + 1
    if count <= 0:
        return np.zeros(0, dtype=dtype)
    return np.ndarray((count,), dtype=dtype, buffer=buf, offset=0, strides=(1,))


def scan_ulog(path: str | Path, topics: Iterable[str] | None = None) -> ULogScan | None:
    """Parse a ULog file like ``pyulog.ULog(path, message_name_filter_list=topics)``, fast.

    Parameters
    ----------
    path : str or Path
        The ``.ulg`` file.
    topics : iterable of str, optional
        Topics to decode (pyulog's ``message_name_filter_list``); None decodes all.

    Returns
    -------
    ULogScan or None
        The parsed log, the structured arrays of the decoded topics and the message
        counts of every topic; None when the file holds anything the vectorised scan does
        not reproduce exactly (module docstring): parse it with pyulog then.

    Raises
    ------
    pyulog.core.ULogException
        From pyulog's own header parse (not a ULog file, incompatible flags), as pyulog.
    """
    from pyulog import ULog

    names = None if topics is None else list(topics)
    path = str(path)
    from hexaid.io.ulog_guard import BoundedFile

    with BoundedFile(path) as fh:
        ulog = ULog(fh, message_name_filter_list=names, disable_str_exceptions=True,
                    parse_header_only=True)
    if ulog.file_corruption or ulog.has_data_appended or ulog._appended_offsets:
        return None
    try:
        with open(path, "rb") as fh:
            n = fh.seek(0, 2)
            if n < 16:
                return None
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm, \
                    Progress(f"reading {Path(path).name}", n) as bar:
                try:
                    out = _scan(ulog, mm, n, names, bar)
                except _ERRORS:
                    out = None   # leaving the handler frees the frame's views of the map
            return out
    except (OSError, ValueError, BufferError):
        return None


@dataclass
class _Walk:
    """Internal: what the walk of the data section found besides the ``D`` runs."""

    runs: list[tuple[int, int]] = field(default_factory=list)   # (first, last) candidate index
    subs: dict[int, Any] = field(default_factory=dict)          # msg_id -> _MessageAddLogged
    filtered: set[int] = field(default_factory=set)
    added_at: dict[int, int] = field(default_factory=dict)      # msg_id -> offset of its 'A'
    layouts: dict[int, Any] = field(default_factory=dict)       # msg_id -> _MessageAddLogged (all)
    timed: list[tuple[int, str, Any]] = field(default_factory=list)  # (offset, 'P'|'O', payload)


def _scan(ulog, mm, n: int, names: list[str] | None, bar: Progress) -> ULogScan:
    """The data section of the mapped file ``mm`` (``n`` bytes) decoded into ``ulog``
    (pyulog's header-only parse, filled in here) and into the arrays of the topics in
    ``names`` (None: all); raises :class:`_Fallback` (or one of ``_ERRORS``) when pyulog
    is needed."""
    start = _data_start(mm, n)
    u8 = np.frombuffer(mm, dtype=np.uint8)
    cand, size, mid_all = _candidates(u8, start, n, _candidate_sizes(ulog.message_formats), bar, mm)
    del u8
    res = ULogScan(ulog=ulog, file_size=n)
    walk = _walk(ulog, mm, n, start, cand, size, names, res)
    if walk.runs:
        idx = np.concatenate([np.arange(a, b + 1) for a, b in walk.runs])
    else:
        idx = np.zeros(0, np.int64)
    pos_d, size_d, mid = cand[idx], size[idx].astype(np.int32), mid_all[idx]
    del idx, cand, size, mid_all
    pos_of, ts_of = _check_data(pos_d, size_d, mid, walk)
    del pos_d, size_d, mid
    _gather(mm, n, start, pos_of, ts_of, walk, bar)
    for msg_id, ts in ts_of.items():
        sub = walk.layouts[msg_id]
        res.stats[(sub.message_name, int(sub.multi_id))] = (int(ts.size), int(ts.min()),
                                                             int(ts.max()))
    ulog._last_timestamp = _replay_timed(ulog, walk, pos_of, ts_of)
    ulog._filtered_message_ids = walk.filtered
    _attach_data(ulog, res, walk.subs, ts_of)
    return res


def _walk(ulog, mm, n: int, start: int, cand: np.ndarray, size: np.ndarray,
          names: list[str] | None, res: ULogScan) -> _Walk:
    """Follow the message chain from ``start``: runs of ``D`` candidates are skipped whole,
    the other messages are read one by one with pyulog's classes (into ``ulog``).

    Sets ``res.truncated_at`` when the last message runs past the end of the file.
    """
    from pyulog import ULog

    formats = ulog.message_formats
    nxt = cand + 3 + size
    breaks = np.flatnonzero(nxt[:-1] != cand[1:])     # run k ends at index breaks[...]
    last = cand.size - 1
    n_breaks = breaks.size
    unpack = struct.Struct("<HB").unpack_from
    w = _Walk()
    runs, subs, filtered, added_at, layouts, timed = (w.runs, w.subs, w.filtered, w.added_at,
                                                      w.layouts, w.timed)
    hdr = ULog._MessageHeader()
    pos = start
    while pos < n:
        k = int(np.searchsorted(cand, pos))
        if k <= last and cand[k] == pos:
            b = int(np.searchsorted(breaks, k))
            j = int(breaks[b]) if b < n_breaks else last
            runs.append((k, j))
            pos = int(nxt[j])
            continue
        if pos + 3 > n:
            break                                      # pyulog: short header read, stop
        size_p, typ = unpack(mm, pos)
        end = pos + 3 + size_p
        if end > n:
            res.truncated_at = pos                     # pyulog: short payload read, stop
            break
        data = mm[pos + 3:end]
        hdr.msg_size, hdr.msg_type = size_p, typ
        if typ == 0x41:    # 'A'
            msg = ULog._MessageAddLogged(data, hdr, formats)
            if msg.msg_id in added_at:
                raise _Fallback("msg_id reused")
            added_at[msg.msg_id] = pos
            layouts[msg.msg_id] = msg
            if names is None or msg.message_name in names:
                subs[msg.msg_id] = msg
            else:
                filtered.add(msg.msg_id)
        elif typ == 0x49:  # 'I'
            m = ULog._MessageInfo(data, hdr)
            ulog._msg_info_dict[m.key] = m.value
            ulog._msg_info_dict_types[m.key] = m.type
        elif typ == 0x4D:  # 'M'
            ulog._add_message_info_multiple(ULog._MessageInfo(data, hdr, is_info_multiple=True))
        elif typ == 0x51:  # 'Q'
            ulog._add_parameter_default(ULog._MessageParameterDefault(data, hdr))
        elif typ == 0x4C:  # 'L'
            ulog._logged_messages.append(ULog.MessageLogging(data, hdr))
        elif typ == 0x43:  # 'C'
            m = ULog.MessageLoggingTagged(data, hdr)
            ulog._logged_messages_tagged.setdefault(m.tag, []).append(m)
        elif typ == 0x53:  # 'S'
            ulog._sync_seq_cnt += 1
        elif typ in (0x50, 0x4F):  # 'P', 'O': need the running last timestamp
            timed.append((pos, chr(typ), data))
        else:              # 'D' of an odd size, 'R', 'B', unknown: pyulog's own handling
            raise _Fallback(f"message type {typ} at {pos}")
        pos = end
    return w


def _check_data(pos_d: np.ndarray, size_d: np.ndarray, mid: np.ndarray, walk: _Walk
                ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """Check the ``D`` messages as pyulog's ``_MessageData.initialize`` would, per msg_id;
    returns msg_id -> sorted offsets [byte] and msg_id -> an empty uint64 array for the
    timestamps [µs]; the subscribed topics get an empty record buffer of that length."""
    order = np.argsort(mid, kind="stable")   # radix sort on uint16
    counts = np.bincount(mid)                # the ids in order, and where each one's run ends
    ids = np.flatnonzero(counts)
    bounds = np.concatenate([[0], np.cumsum(counts[ids])])
    ts_of: dict[int, np.ndarray] = {}
    pos_of: dict[int, np.ndarray] = {}
    for q, msg_id in enumerate(ids.tolist()):
        sel = order[bounds[q]:bounds[q + 1]]
        p = pos_d[sel]
        if msg_id not in walk.added_at or int(p[0]) < walk.added_at[msg_id]:
            raise _Fallback(f"D message of unknown msg_id {msg_id}")
        sub = walk.layouts[msg_id]   # filtered topics too: their layout gives the timestamp
        lo, hi = sub.dtype.itemsize, sub.max_data_size
        sz = size_d[sel] - 2
        if sz.min() < lo or sz.max() > hi:
            raise _Fallback(f"msg_id {msg_id}: size outside the format's limits")
        if sub.timestamp_idx < 0 or sub.timestamp_offset + 8 > lo:
            raise _Fallback(f"msg_id {msg_id}: no timestamp")
        pos_of[msg_id] = p
        ts_of[msg_id] = np.empty(p.size, dtype="<u8")
        if msg_id in walk.subs:
            sub.buffer = np.empty(p.size, dtype=np.dtype((np.void, lo)))
    return pos_of, ts_of


def _gather(mm, n: int, start: int, pos_of: dict, ts_of: dict, walk: _Walk, bar: Progress) -> None:
    """Fill ``ts_of`` and the subscribed buffers, region by region, releasing each region's
    file pages once read (keeps the resident set near the size of the arrays rather than
    arrays + file)."""
    subs, layouts = walk.subs, walk.layouts
    u64 = _strided(mm, n, np.dtype("<u8"))
    recs = {m: _strided(mm, n, np.dtype((np.void, subs[m].dtype.itemsize)))
            for m in pos_of if m in subs}
    def region(r0: int) -> None:       # the messages starting in [r0, r1): disjoint slices
        r1 = min(r0 + _CHUNK, n)
        for msg_id, p in pos_of.items():
            k0, k1 = np.searchsorted(p, (r0, r1))
            if k1 > k0:
                pk = p[k0:k1] + 5
                ts_of[msg_id][k0:k1] = u64[pk + layouts[msg_id].timestamp_offset]
                if msg_id in recs:
                    subs[msg_id].buffer[k0:k1] = recs[msg_id][pk]
        release_pages(mm, r0, r1)

    bar.update(0.6 * n)
    _two_threads(list(range(start, n, _CHUNK)), region, _Offset(bar, 0.6 * n, 0.4),
                 lambda r0: min(r0 + _CHUNK, n))


class _Offset:
    """A progress bar seen through ``offset + scale * done``."""

    def __init__(self, bar: Progress, offset: float, scale: float):
        self.bar, self.offset, self.scale = bar, offset, scale

    def update(self, done: float) -> None:
        self.bar.update(self.offset + self.scale * done)


def _replay_timed(ulog, walk: _Walk, pos_of: dict, ts_of: dict) -> int:
    """Apply the 'P' and 'O' messages with pyulog's running last timestamp (of the
    subscribed topics only); returns the final last timestamp [µs]."""
    last_ts = int(ulog._start_timestamp)
    sub_ids = [m for m in ts_of if m in walk.subs]
    if not sub_ids:
        for _p0, kind, data in walk.timed:
            _timed_message(ulog, kind, data, last_ts)
        return last_ts
    all_ts = np.concatenate([ts_of[m] for m in sub_ids])
    final = int(all_ts.max())
    if walk.timed:
        all_pos = np.concatenate([pos_of[m] for m in sub_ids])
        o = np.argsort(all_pos, kind="stable")
        run_max = np.maximum.accumulate(all_ts[o])
        sorted_pos = all_pos[o]
        for p0, kind, data in walk.timed:
            k = int(np.searchsorted(sorted_pos, p0))
            t = max(last_ts, int(run_max[k - 1])) if k else last_ts
            _timed_message(ulog, kind, data, t)
    return max(last_ts, final)


def _attach_data(ulog, res: ULogScan, subs: dict, ts_of: dict) -> None:
    """``ulog.data_list`` and ``res.arrays`` from the filled buffers (sorted as pyulog)."""
    from pyulog import ULog

    data_list = []
    for msg_id, sub in subs.items():
        if msg_id in ts_of:
            d = ULog.Data(sub)
            data_list.append(d)
            res.arrays[(sub.message_name, int(sub.multi_id))] = sub.buffer.view(sub.dtype)
        sub.buffer = bytearray()
    data_list.sort(key=lambda ds: (ds.name, ds.multi_id))
    ulog._data_list = data_list


def _timed_message(ulog, kind: str, data: bytes, t: int) -> None:
    from pyulog import ULog

    h = ULog._MessageHeader()
    h.msg_size = len(data)
    if kind == "P":
        m = ULog._MessageInfo(data, h)
        ulog._changed_parameters.append((t, m.key, m.value))
    else:
        ulog._dropouts.append(ULog.MessageDropout(data, h, t))


# --------------------------------------------------------------------------- header walk


@dataclass
class TopicCounts:
    """Message counts of every topic instance (:data:`Stats`), and where the file is cut.

    Attributes
    ----------
    stats : Stats
    truncated_at : int or None [byte]
        Offset of a last message that runs past the end of the file.
    file_size : int [byte]
    """

    stats: Stats = field(default_factory=dict)
    truncated_at: int | None = None
    file_size: int = 0


def count_topics(path: str | Path, formats: dict) -> TopicCounts | None:
    """Count the data messages of every topic instance by walking the message headers.

    The slow path beside :func:`scan_ulog`, for a file it declines (pyulog then parses the
    needed topics): ``A`` (add-logged) messages map ``msg_id`` to the topic and instance,
    ``D`` messages are counted and their ``timestamp`` read at the offset the topic's
    format gives.

    Parameters
    ----------
    path : str or Path
        The ULog file.
    formats : dict
        ``pyulog.ULog.message_formats`` of the same file.

    Returns
    -------
    TopicCounts or None
        None when the file holds anything a clean-file walk cannot interpret like pyulog
        does (unknown message types, unknown ids, size mismatches, reused ids, appended
        data): the caller then takes the counts from a full pyulog parse.
    """
    try:
        with open(path, "rb") as fh:
            size = fh.seek(0, 2)
            if size < 16:
                return None
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                return _walk_headers(buf, size, formats)
    except (OSError, *_ERRORS):
        return None


def _walk_headers(buf, n: int, formats: dict) -> TopicCounts | None:
    unpack_hdr = struct.Struct("<HB").unpack_from
    unpack_h = struct.Struct("<H").unpack_from
    unpack_q = struct.Struct("<Q").unpack_from
    res = TopicCounts(file_size=n)
    pos = 16
    while pos + 3 <= n:  # definitions
        size, typ = unpack_hdr(buf, pos)
        if typ in _DATA_START:
            break
        if typ not in _DEF_TYPES:
            return None
        if typ == 0x42 and pos + 3 + 24 <= n:  # flag bits: appended data -> full parse
            appended = struct.unpack_from("<3Q", buf, pos + 3 + 16)
            if any(appended):
                return None
        if pos + 3 + size > n:
            res.truncated_at = pos
            return res
        pos += 3 + size
    subs: dict[int, list] = {}          # msg_id -> [name, multi_id, size, ts_off, count, lo, hi]
    seen_ids: set[int] = set()
    while pos + 3 <= n:
        size, typ = unpack_hdr(buf, pos)
        end = pos + 3 + size
        if end > n:
            res.truncated_at = pos
            break
        if typ == _D:
            if size < 2:
                return None
            sub = subs.get(unpack_h(buf, pos + 3)[0])
            if sub is None or size - 2 != sub[2] or sub[3] < 0:
                return None
            ts = unpack_q(buf, pos + 5 + sub[3])[0]
            sub[4] += 1
            if ts < sub[5]:
                sub[5] = ts
            if ts > sub[6]:
                sub[6] = ts
        elif typ == 0x41:  # 'A'
            if size < 4:
                return None
            multi_id = buf[pos + 3]
            msg_id = unpack_h(buf, pos + 4)[0]
            if msg_id in seen_ids:
                return None
            seen_ids.add(msg_id)
            name = bytes(buf[pos + 6:end]).decode("utf-8", errors="strict")
            psize, ts_off = _layout(name, formats, True)
            subs[msg_id] = [name, multi_id, psize, ts_off, 0, 1 << 64, -1]
        elif typ not in _DATA_TYPES_SKIP:
            return None
        pos = end
    for name, multi_id, _s, _o, count, lo, hi in subs.values():
        if count:
            res.stats[(name, int(multi_id))] = (count, int(lo), int(hi))
    return res


# --------------------------------------------------------------------------- statistics


def stats_from_ulog(ulog) -> Stats:
    """:data:`Stats` of a parsed :class:`pyulog.ULog` (every topic it decoded)."""
    out = {}
    for d in ulog.data_list:
        ts = d.data.get("timestamp")
        if ts is None:  # a damaged format without a timestamp field: count, no rate
            n = len(next(iter(d.data.values()))) if d.data else 0
            if n:
                start = int(ulog.start_timestamp)
                out[(d.name, int(d.multi_id))] = (n, start, start)
        elif ts.size:
            out[(d.name, int(d.multi_id))] = (int(ts.size), int(ts.min()), int(ts.max()))
    return out


def topic_infos(stats: Stats) -> dict[str, TopicInfo]:
    """``Flight.topics``: per topic the message count over its instances, the rate [Hz]
    over the span its instances cover and each instance's count."""
    by_name: dict[str, dict[int, tuple[int, int, int]]] = {}
    for (name, mid), s in stats.items():
        by_name.setdefault(name, {})[mid] = s
    out = {}
    for name in sorted(by_name):
        inst = by_name[name]
        count = sum(s[0] for s in inst.values())
        span_us = max(s[2] for s in inst.values()) - min(s[1] for s in inst.values())
        rate = (count - 1) / (span_us * 1e-6) if count > 1 and span_us > 0 else 0.0
        out[name] = TopicInfo(count=count, rate_hz=float(rate),
                              instances={str(k): inst[k][0] for k in sorted(inst)})
    return out
