"""Write a :class:`~hexaid.sim.px4_topics.TopicLog` as an MCAP file (ROS 2 profile, CDR).

What ``ros2 bag record`` of PX4's uXRCE-DDS bridge produces: one channel per topic,
``/fmu/out/<topic>``, with the ROS 2 type of :data:`~hexaid.sim.px4_topics.ROS2_TYPES`
and a ``.msg`` definition generated from the topic's schema (so the old attitude-setpoint
generation carries its own fields).  Messages are CDR-encoded by
:mod:`mcap_ros2.writer`, in timestamp order (ties: topic order), with
``log_time = publish_time = (start_time_utc_us + timestamp) * 1000`` [ns since the Unix
epoch]; the messages keep their own ``timestamp`` field [µs since boot].

Two metadata records carry what a bag of the bridge does not: ``px4_info`` (the ULog info
and ``start_time_utc_us``) and ``px4_params`` (each parameter as ``"int32 <value>"`` or
``"float32 <value>"``).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer as Ros2Writer

from hexaid.errors import InputError
from hexaid.io.atomic import atomic_write_bytes
from hexaid.sim.px4_topics import ROS2_TYPES, TOPICS, TopicLog
from hexaid.sim.write_ulog import _check_timestamps

__all__ = ["ROS2_FIELD_TYPES", "MCAP_TOPIC_PREFIX", "ros2_msgdef", "mcap_bytes", "write_mcap"]

#: ULog field type -> ROS 2 .msg primitive type
ROS2_FIELD_TYPES: dict[str, str] = {
    "int8_t": "int8", "uint8_t": "uint8", "int16_t": "int16", "uint16_t": "uint16",
    "int32_t": "int32", "uint32_t": "uint32", "int64_t": "int64", "uint64_t": "uint64",
    "float": "float32", "double": "float64", "bool": "bool", "char": "uint8",
}

#: channel name of topic ``t``: ``MCAP_TOPIC_PREFIX + t``
MCAP_TOPIC_PREFIX = "/fmu/out/"


def ros2_msgdef(schema: list[tuple[str, str, int]]) -> str:
    """ROS 2 ``.msg`` text of a ULog field list (arrays as fixed-size ``type[n] name``).

    Parameters
    ----------
    schema : list of (name, ULog type, array length or 0)
        Fields in message order.

    Returns
    -------
    str
        One ``type name`` line per field.

    Examples
    --------
    >>> print(ros2_msgdef([("timestamp", "uint64_t", 0), ("q", "float", 4)]))
    uint64 timestamp
    float32[4] q
    <BLANKLINE>
    """
    lines = []
    for name, typ, n in schema:
        if typ not in ROS2_FIELD_TYPES:
            raise InputError(f"field {name!r}: no ROS 2 type for {typ!r}")
        ros = ROS2_FIELD_TYPES[typ]
        lines.append(f"{ros}[{n}] {name}" if n else f"{ros} {name}")
    return "\n".join(lines) + "\n"


_NP_TYPES = {"int8_t": "i1", "uint8_t": "u1", "int16_t": "i2", "uint16_t": "u2",
             "int32_t": "i4", "uint32_t": "u4", "int64_t": "i8", "uint64_t": "u8",
             "float": "f4", "double": "f8", "bool": "?", "char": "u1"}


def _rows(topic: str, schema: list[tuple[str, str, int]],
          fields: dict[str, np.ndarray]) -> list[dict]:
    """The messages of one topic as dicts of Python values (what the CDR encoder takes)."""
    n_msg = len(fields["timestamp"]) if "timestamp" in fields else 0
    columns = {}
    for name, typ, n in schema:
        if name not in fields:
            raise InputError(f"topic {topic!r}: field {name!r} is missing")
        value = np.asarray(fields[name])
        want = (n_msg, n) if n else (n_msg,)
        if value.shape != want:
            raise InputError(f"topic {topic!r}: field {name!r} has shape {value.shape}, "
                             f"expected {want}")
        columns[name] = value.astype(_NP_TYPES[typ]).tolist()
    _check_timestamps(topic, fields["timestamp"])
    names = list(columns)
    return [dict(zip(names, values, strict=True)) for values in zip(*columns.values(),
                                                                    strict=True)]


def mcap_bytes(topic_log: TopicLog) -> bytes:
    """The MCAP file contents of a simulated log.

    Parameters
    ----------
    topic_log : TopicLog
        Topics (``timestamp`` [µs since boot]), per-topic schemas, parameters, info and
        ``start_time_utc_us`` [µs since the Unix epoch].

    Returns
    -------
    bytes
        A complete MCAP file (ROS 2 profile, zstd-compressed chunks, with summary).

    Raises
    ------
    InputError
        A topic without a schema or ROS 2 type, a missing field or one of the wrong shape.
    """
    out = io.BytesIO()
    writer = Ros2Writer(out)
    channels = []
    for topic, fields in topic_log.topics.items():
        schema = topic_log.schemas.get(topic, TOPICS.get(topic))
        if schema is None or topic not in ROS2_TYPES:
            raise InputError(f"topic {topic!r} has no schema or no ROS 2 type")
        msg_schema = writer.register_msgdef(ROS2_TYPES[topic], ros2_msgdef(schema))
        channels.append((MCAP_TOPIC_PREFIX + topic, msg_schema, _rows(topic, schema, fields)))

    writer.add_metadata("px4_info", {**{k: str(v) for k, v in topic_log.info.items()},
                                     "start_time_utc_us": str(int(topic_log.start_time_utc_us))})
    writer.add_metadata("px4_params", {
        name: f"float32 {float(value)!r}" if isinstance(value, (float, np.floating))
        else f"int32 {int(value)}" for name, value in topic_log.params.items()})

    stamps = [np.asarray(fields["timestamp"], dtype=np.int64)
              for fields in topic_log.topics.values()]
    source = np.concatenate([np.full(len(s), k) for k, s in enumerate(stamps)] + [[]])
    row = np.concatenate([np.arange(len(s)) for s in stamps] + [[]])
    when = np.concatenate(stamps + [np.zeros(0, np.int64)])
    order = np.argsort(when, kind="stable")
    log_ns = (when + int(topic_log.start_time_utc_us)) * 1000
    for k, i, t_ns in zip(source[order].astype(np.int64).tolist(),
                          row[order].astype(np.int64).tolist(), log_ns[order].tolist(),
                          strict=True):
        channel, msg_schema, rows = channels[k]
        writer.write_message(channel, msg_schema, rows[i], log_time=t_ns, publish_time=t_ns,
                             sequence=i)
    writer.finish()
    return out.getvalue()


def write_mcap(topic_log: TopicLog, path: str | Path) -> Path:
    """Write a simulated log as an MCAP file (ROS 2 profile), atomically.

    Parameters
    ----------
    topic_log : TopicLog
        The log to write (see :func:`mcap_bytes`; it raises the same errors).
    path : str or Path
        Output file (conventionally ``*.mcap``); its folder is created if needed.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write_bytes(path, mcap_bytes(topic_log))
