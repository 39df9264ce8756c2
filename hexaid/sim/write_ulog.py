"""Write a :class:`~hexaid.sim.px4_topics.TopicLog` as a PX4 ULog file (``.ulg``).

A small writer that follows the ULog file-format specification
(https://docs.px4.io/main/en/dev_log/ulog_file_format.html) rather than pyulog's
``ULog.write_ulog``: that one needs a ULog object built through private attributes and
packs every field of every sample with :mod:`struct`, far too slow for a 60-minute
high-rate log.  Here each topic's records are one numpy structured array (message header
and fields, little-endian, packed in the declared field order with no implicit padding)
and the records of all topics are interleaved by timestamp with one stable sort.

File layout::

    header      "ULog" 0x01 0x12 0x35, version 1, uint64 start timestamp [µs]
    'B'         flag bits (no compat / incompat flags, no appended data)
    'F' ...     one format per topic: "name:type field;type[n] field;..."
    'I' ...     info (``TopicLog.info``: str -> char[len], int -> int32_t, float -> float)
    'P' ...     parameters (int -> int32_t, float -> float)
    'A' ...     one subscription per topic, multi_id 0, msg_id = topic index
    'D' ...     data records of all topics in timestamp order (ties: topic order)
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import as_strided

from hexaid.errors import InputError
from hexaid.io.atomic import atomic_write_bytes
from hexaid.sim.px4_topics import TOPICS, TopicLog

__all__ = ["ULOG_MAGIC", "ULOG_FIELD_DTYPES", "ulog_bytes", "write_ulog"]

#: the 7 magic bytes every ULog file starts with (followed by the version byte)
ULOG_MAGIC = b"ULog\x01\x12\x35"

#: ULog field type -> little-endian numpy dtype as stored in the file
ULOG_FIELD_DTYPES: dict[str, str] = {
    "int8_t": "i1", "uint8_t": "u1", "int16_t": "<i2", "uint16_t": "<u2",
    "int32_t": "<i4", "uint32_t": "<u4", "int64_t": "<i8", "uint64_t": "<u8",
    "float": "<f4", "double": "<f8", "bool": "u1", "char": "u1",
}

# info keys PX4 logs as uint32_t (version numbers)
_UINT32_INFO_KEYS = {"ver_sw_release", "ver_os_release"}
_MAX_MSG_SIZE = 0xFFFF


def _message(msg_type: bytes, payload: bytes) -> bytes:
    """One ULog message: uint16 size of payload, uint8 type, payload."""
    if len(payload) > _MAX_MSG_SIZE:
        raise InputError(f"ULog message of type {msg_type!r} is too long ({len(payload)} B)")
    return struct.pack("<HB", len(payload), msg_type[0]) + payload


def _key_value(key: str, value_type: str, value: bytes) -> bytes:
    """Payload of an info or parameter message: uint8 key length, "type name", value."""
    key_bytes = f"{value_type} {key}".encode("ascii")
    if len(key_bytes) > 255:
        raise InputError(f"ULog key {key!r} is too long")
    return struct.pack("<B", len(key_bytes)) + key_bytes + value


def _info_payload(key: str, value: object) -> bytes:
    if isinstance(value, bytes):
        return _key_value(key, f"char[{len(value)}]", value)
    if isinstance(value, str):
        raw = value.encode("utf-8")
        return _key_value(key, f"char[{len(raw)}]", raw)
    if isinstance(value, (bool, int, np.integer)):
        if key in _UINT32_INFO_KEYS:
            return _key_value(key, "uint32_t", struct.pack("<I", int(value) & 0xFFFFFFFF))
        return _key_value(key, "int32_t", struct.pack("<i", int(value)))
    if isinstance(value, (float, np.floating)):
        return _key_value(key, "float", struct.pack("<f", float(value)))
    raise InputError(f"ULog info {key!r}: unsupported value type {type(value).__name__}")


def _param_payload(name: str, value: object) -> bytes:
    if isinstance(value, (bool, int, np.integer)):
        return _key_value(name, "int32_t", struct.pack("<i", int(value)))
    if isinstance(value, (float, np.floating)):
        return _key_value(name, "float", struct.pack("<f", float(value)))
    raise InputError(f"parameter {name!r}: value {value!r} is neither int nor float")


def _format_payload(topic: str, schema: list[tuple[str, str, int]]) -> bytes:
    parts = [f"{typ}[{n}] {name};" if n else f"{typ} {name};" for name, typ, n in schema]
    return f"{topic}:{''.join(parts)}".encode("ascii")


def _check_timestamps(topic: str, timestamp: np.ndarray) -> None:
    """Raise unless a topic's ``timestamp`` [µs] never decreases (records are time-sorted)."""
    stamp = np.asarray(timestamp)
    if stamp.ndim != 1:
        raise InputError(f"topic {topic!r}: timestamp must be one-dimensional")
    if len(stamp) > 1 and np.any(stamp[1:] < stamp[:-1]):
        k = int(np.argmax(stamp[1:] < stamp[:-1])) + 1
        raise InputError(f"topic {topic!r}: timestamp decreases at message {k} "
                         f"({int(stamp[k - 1])} -> {int(stamp[k])} us)")


def _records(topic: str, msg_id: int, schema: list[tuple[str, str, int]],
             fields: dict[str, np.ndarray]) -> np.ndarray:
    """All 'D' records of one topic as a structured array (header + fields, packed)."""
    if schema[0][0] != "timestamp" or schema[0][1] != "uint64_t":
        raise InputError(f"topic {topic!r}: the first field must be 'uint64_t timestamp'")
    spec = [("_size", "<u2"), ("_type", "u1"), ("_id", "<u2")]
    for name, typ, n in schema:
        if typ not in ULOG_FIELD_DTYPES:
            raise InputError(f"topic {topic!r}: field {name!r} has unknown type {typ!r}")
        spec.append((name, ULOG_FIELD_DTYPES[typ], (n,)) if n else (name, ULOG_FIELD_DTYPES[typ]))
    dtype = np.dtype(spec)  # packed: offsets follow the declared order, no padding
    if dtype.itemsize - 3 > _MAX_MSG_SIZE:
        raise InputError(f"topic {topic!r}: record of {dtype.itemsize} B is too long for ULog")
    n_msg = len(fields["timestamp"]) if "timestamp" in fields else 0
    rec = np.empty(n_msg, dtype=dtype)
    rec["_size"] = dtype.itemsize - 3
    rec["_type"] = ord("D")
    rec["_id"] = msg_id
    for name, _typ, n in schema:
        if name not in fields:
            raise InputError(f"topic {topic!r}: field {name!r} is missing")
        value = np.asarray(fields[name])
        want = (n_msg, n) if n else (n_msg,)
        if value.shape != want:
            raise InputError(f"topic {topic!r}: field {name!r} has shape {value.shape}, "
                             f"expected {want}")
        rec[name] = value
    _check_timestamps(topic, rec["timestamp"])
    return rec


def _interleave(head: bytes, records: list[np.ndarray]) -> np.ndarray:
    """``head`` followed by the records of all topics, sorted by timestamp (stable)."""
    sizes = np.array([r.dtype.itemsize for r in records], dtype=np.int64)
    counts = np.array([len(r) for r in records], dtype=np.int64)
    total_records = int(counts.sum())
    out = np.empty(len(head) + int((sizes * counts).sum()), dtype=np.uint8)
    out[:len(head)] = np.frombuffer(head, dtype=np.uint8)
    if total_records == 0:
        return out
    stamps = np.concatenate([r["timestamp"] for r in records])
    order = np.argsort(stamps, kind="stable")  # ties keep topic order, then row order
    rec_size = np.repeat(sizes, counts)[order]
    offset_sorted = np.full(total_records, len(head), dtype=np.int64)
    offset_sorted[1:] += np.cumsum(rec_size[:-1])
    offset = np.empty(total_records, dtype=np.int64)
    offset[order] = offset_sorted  # output offset of every record, in input order
    first = 0
    for rec, size in zip(records, sizes, strict=True):
        n_rec, size = len(rec), int(size)
        if n_rec == 0:
            continue
        # a (bytes, size) view of ``out`` whose row k starts at byte k: row-indexed
        # assignment then copies each record as one block, without per-byte indices
        rows = as_strided(out, shape=(len(out) - size + 1, size), strides=(1, 1))
        rows[offset[first:first + n_rec]] = rec.view(np.uint8).reshape(n_rec, size)
        first += n_rec
    return out


def ulog_bytes(topic_log: TopicLog) -> bytes:
    """The ULog file contents of a simulated log.

    Parameters
    ----------
    topic_log : TopicLog
        Topics (``timestamp`` [µs since boot]), per-topic schemas (default
        :data:`~hexaid.sim.px4_topics.TOPICS`), parameters and info.

    Returns
    -------
    bytes
        The complete file: header, definitions and data section.

    Raises
    ------
    InputError
        A topic without a schema, a missing field or a field of the wrong shape, a
        parameter that is neither int nor float.
    """
    return _ulog_buffer(topic_log).tobytes()


def _ulog_buffer(topic_log: TopicLog) -> np.ndarray:
    """:func:`ulog_bytes` as one uint8 array (saves a copy of a large file)."""
    schemas = []
    for topic in topic_log.topics:
        schema = topic_log.schemas.get(topic, TOPICS.get(topic))
        if schema is None:
            raise InputError(f"topic {topic!r} has no schema")
        schemas.append((topic, schema))

    records = [_records(topic, i, schema, topic_log.topics[topic])
               for i, (topic, schema) in enumerate(schemas)]
    firsts = [int(r["timestamp"][0]) for r in records if len(r)]
    start_us = min(firsts) if firsts else 0

    head = bytearray(ULOG_MAGIC + struct.pack("<BQ", 1, start_us))
    head += _message(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for topic, schema in schemas:
        head += _message(b"F", _format_payload(topic, schema))
    for key, value in topic_log.info.items():
        head += _message(b"I", _info_payload(key, value))
    for name, value in topic_log.params.items():
        head += _message(b"P", _param_payload(name, value))
    for i, (topic, _schema) in enumerate(schemas):
        head += _message(b"A", struct.pack("<BH", 0, i) + topic.encode("ascii"))
    return _interleave(bytes(head), records)


def write_ulog(topic_log: TopicLog, path: str | Path) -> Path:
    """Write a simulated log as a ULog file, atomically.

    Parameters
    ----------
    topic_log : TopicLog
        The log to write (see :func:`ulog_bytes`; it raises the same errors).
    path : str or Path
        Output file (conventionally ``*.ulg``); its folder is created if needed.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np, pyulog
    >>> from hexaid.sim.px4_topics import TopicLog, empty_topic
    >>> hover = empty_topic("hover_thrust_estimate", 3)
    >>> hover["timestamp"][:] = [1000, 2000, 3000]
    >>> hover["hover_thrust"][:] = 0.42
    >>> log = TopicLog({"hover_thrust_estimate": hover}, params={"MPC_THR_HOVER": 0.4})
    >>> out = write_ulog(log, pathlib.Path(tempfile.mkdtemp()) / "a.ulg")
    >>> ulog = pyulog.ULog(str(out))
    >>> ulog.data_list[0].data["hover_thrust"].tolist() == [np.float32(0.42)] * 3
    True
    """
    return atomic_write_bytes(path, memoryview(_ulog_buffer(topic_log)))  # type: ignore[arg-type]
