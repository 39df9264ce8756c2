"""Write a :class:`DataFlashLog` as an ArduPilot DataFlash binary log (``.bin``).

File layout (ArduPilot's ``AP_Logger`` format, as pymavlink's ``DFReader_binary`` reads
it): every message is ``0xA3 0x95 <type id>`` followed by its fields, little-endian,
packed; the first message is the ``FMT`` of ``FMT`` itself (type 128, format ``BBnNZ``),
then one ``FMT`` per message type (type id, total length including the 3-byte header,
name ``char[4]``, format ``char[16]``, columns ``char[64]``), then the ``PARM`` records
and the data messages of all types interleaved by ``TimeUS`` (one stable sort: ties keep
the order of :attr:`DataFlashLog.messages`).

Format characters (AP_Logger's): ``b B h H i I q Q f d`` as in C, ``n N Z`` char[4/16/64],
``c C e E`` int16/uint16/int32/uint32 scaled by 100 (centi-units: given here in units,
written ×100 and rounded), ``L`` int32 ×1e7 (latitude/longitude), ``M`` uint8 mode.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexaid.errors import InputError
from hexaid.io.atomic import atomic_write_bytes
from hexaid.sim.write_ulog import _interleave

__all__ = ["DataFlashLog", "DF_HEADER", "dataflash_bytes", "write_dataflash"]

#: the two sync bytes that start every DataFlash message
DF_HEADER = b"\xa3\x95"

#: format character -> (numpy dtype, scale applied on writing)
_TYPES: dict[str, tuple[str, float]] = {
    "b": ("i1", 1.0), "B": ("u1", 1.0), "M": ("u1", 1.0), "h": ("<i2", 1.0), "H": ("<u2", 1.0),
    "i": ("<i4", 1.0), "I": ("<u4", 1.0), "q": ("<i8", 1.0), "Q": ("<u8", 1.0),
    "f": ("<f4", 1.0), "d": ("<f8", 1.0), "n": ("S4", 1.0), "N": ("S16", 1.0), "Z": ("S64", 1.0),
    "c": ("<i2", 100.0), "C": ("<u2", 100.0), "e": ("<i4", 100.0), "E": ("<u4", 100.0),
    "L": ("<i4", 1e7),
}
_FMT_TYPE = 128


@dataclass
class DataFlashLog:
    """A DataFlash log in ArduPilot's terms.

    Attributes
    ----------
    formats : dict[str, tuple[str, list[str]]]
        Message name (<= 4 characters) -> (format string, column names); the first column
        of every data message is ``TimeUS`` (format ``Q``).
    messages : dict[str, dict[str, ndarray]]
        Message name -> column -> values (first axis = message), in units (the writer
        applies the ×100 / ×1e7 of the scaled formats); ``TimeUS`` [µs since boot].
    params : dict[str, float]
        ``PARM`` records (written at the first ``TimeUS`` of the log).
    rates_hz : dict[str, float]
        Nominal rate of each message type [Hz] (documentation, ``truth.json``).
    """

    formats: dict[str, tuple[str, list[str]]]
    messages: dict[str, dict[str, np.ndarray]]
    params: dict[str, float] = field(default_factory=dict)
    rates_hz: dict[str, float] = field(default_factory=dict)


def _dtype(name: str, fmt: str, cols: list[str]) -> np.dtype:
    if len(fmt) != len(cols):
        raise InputError(f"DataFlash message {name}: format {fmt!r} has {len(fmt)} fields, "
                         f"{len(cols)} columns given")
    if len(name) > 4 or len(fmt) > 16 or len(",".join(cols)) > 64:
        raise InputError(f"DataFlash message {name}: name, format or columns too long")
    spec = [("_h0", "u1"), ("_h1", "u1"), ("_id", "u1")]
    for i, (c, col) in enumerate(zip(fmt, cols)):
        if c not in _TYPES:
            raise InputError(f"DataFlash message {name}: unknown format character {c!r}")
        # the sort key of _interleave is the field "timestamp": TimeUS, first column
        spec.append(("timestamp" if i == 0 else col, _TYPES[c][0]))
    return np.dtype(spec)


def _fmt_record(type_id: int, name: str, length: int, fmt: str, cols: list[str]) -> bytes:
    return DF_HEADER + struct.pack("<BBB4s16s64s", _FMT_TYPE, type_id, length, name.encode(),
                                   fmt.encode(), ",".join(cols).encode())


def _records(name: str, type_id: int, fmt: str, cols: list[str], data: dict) -> np.ndarray:
    dt = _dtype(name, fmt, cols)
    if fmt[0] != "Q" or cols[0] != "TimeUS":
        raise InputError(f"DataFlash message {name}: the first column must be 'Q TimeUS'")
    n = len(data["TimeUS"])
    rec = np.zeros(n, dtype=dt)
    rec["_h0"], rec["_h1"], rec["_id"] = DF_HEADER[0], DF_HEADER[1], type_id
    for i, (c, col) in enumerate(zip(fmt, cols)):
        if col not in data:
            raise InputError(f"DataFlash message {name}: column {col!r} is missing")
        v = np.asarray(data[col])
        if v.shape != (n,):
            raise InputError(f"DataFlash message {name}: column {col!r} has shape {v.shape}, "
                             f"expected ({n},)")
        kind, scale = _TYPES[c]
        key = "timestamp" if i == 0 else col
        if kind.startswith("S"):
            rec[key] = np.char.encode(v.astype(str), "ascii") if v.dtype.kind == "U" else v
        elif scale != 1.0:
            rec[key] = np.round(v.astype(np.float64) * scale)
        else:
            rec[key] = v
    if n > 1 and np.any(np.diff(rec["timestamp"].astype(np.int64)) < 0):
        raise InputError(f"DataFlash message {name}: TimeUS decreases")
    return rec


def dataflash_bytes(log: DataFlashLog) -> bytes:
    """The ``.bin`` file contents of ``log`` (module docstring for the layout).

    Raises
    ------
    InputError
        A message without a format, a missing column or one of the wrong shape, an unknown
        format character, a format or name too long.
    """
    names = list(log.messages)
    missing = [n for n in names if n not in log.formats]
    if missing:
        raise InputError(f"DataFlash messages without a format: {', '.join(missing)}")
    types = {n: 129 + i for i, n in enumerate(["PARM"] + [n for n in log.formats if n != "PARM"])}
    fmts = dict(log.formats)
    fmts.setdefault("PARM", ("QNf", ["TimeUS", "Name", "Value"]))
    head = bytearray(_fmt_record(_FMT_TYPE, "FMT", 89, "BBnNZ",
                                 ["Type", "Length", "Name", "Format", "Columns"]))
    for n, (fmt, cols) in fmts.items():
        head += _fmt_record(types[n], n, _dtype(n, fmt, cols).itemsize, fmt, cols)
    firsts = [int(np.min(d["TimeUS"])) for d in log.messages.values() if len(d["TimeUS"])]
    t0 = min(firsts) if firsts else 0
    records = []
    if log.params:
        keys = list(log.params)
        records.append(_records("PARM", types["PARM"], *fmts["PARM"], {
            "TimeUS": np.full(len(keys), t0, dtype=np.uint64), "Name": np.array(keys),
            "Value": np.array([log.params[k] for k in keys], dtype=np.float64)}))
    records += [_records(n, types[n], *fmts[n], log.messages[n]) for n in names]
    return _interleave(bytes(head), records).tobytes()


def write_dataflash(log: DataFlashLog, path: str | Path) -> Path:
    """Write ``log`` as a DataFlash ``.bin`` file, atomically; returns ``path``.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from pymavlink import DFReader
    >>> log = DataFlashLog({"ATT": ("Qff", ["TimeUS", "Roll", "Pitch"])},
    ...                    {"ATT": {"TimeUS": np.array([1000, 2000]), "Roll": np.array([1.5, 2.5]),
    ...                             "Pitch": np.array([0.0, -1.0])}}, params={"ATC_ANG_RLL_P": 4.5})
    >>> out = write_dataflash(log, pathlib.Path(tempfile.mkdtemp()) / "a.bin")
    >>> r = DFReader.DFReader_binary(str(out))
    >>> [m.Roll for m in iter(lambda: r.recv_match(type="ATT"), None)]
    [1.5, 2.5]
    """
    return atomic_write_bytes(path, dataflash_bytes(log))
