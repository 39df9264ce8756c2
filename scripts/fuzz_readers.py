"""Fuzz the log readers: corrupt real logs and compare two versions of hexaid.

For every log given (ULog, DataFlash .bin, tlog, MCAP) this writes corrupted copies to a
scratch folder (truncations mid-header / mid-definitions / mid-data, random byte flips in
the data, a zeroed 4 kB block, a duplicated 4 kB block, for ULog a message size set to
0xFFFF), reads each with ``hexaid.io.read_flight`` under the code of two ``PYTHONPATH``
roots, one subprocess at a time with a timeout, and compares the outcome class
(``ok`` / ``input-error`` / ``exception:<type>`` / ``timeout``), and when both are ``ok`` the
channels (names, ``t_s`` and ``values`` bit for bit) and the warnings.

Usage::

    nice -n 5 python scripts/fuzz_readers.py --old /work/wt/base9f --new . \\
        --out /tmp/fuzz.json [--formats ulog,bin,tlog,mcap] LOG...

Not a unit test: it takes minutes.  Uses one core (one subprocess at a time).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import struct
import subprocess
import sys
import time
from pathlib import Path

WORKER = r"""
import hashlib, json, sys, warnings
warnings.simplefilter("ignore")
from hexaid.errors import HexaidError
from hexaid.io import read_flight
import os
if os.environ.get("HEXAID_FUZZ_CHUNK"):     # small chunks: the chunked, threaded scan at work
    import hexaid.io.ulog_scan as us
    us._CHUNK = int(os.environ["HEXAID_FUZZ_CHUNK"])
import hexaid.io.ulog_scan as _us
_fast = []
_scan_ulog = _us.scan_ulog
def _traced(*a, **k):     # which way the ULog went: the fast scan, or pyulog after it
    try:
        r = _scan_ulog(*a, **k)
    except Exception as exc:
        _fast.append("raised " + type(exc).__name__ + ": " + str(exc)[:120])
        raise
    _fast.append("fast" if r is not None else "fallback")
    return r
_us.scan_ulog = _traced
try:
    f = read_flight(sys.argv[1])
except HexaidError as exc:
    msg = str(exc)
    print(json.dumps({"cls": "input-error" if "\n" not in msg else "input-error-multiline",
                      "msg": msg, "fast": _fast}))
    sys.exit(0)
except Exception as exc:  # noqa: BLE001 -- the point is to classify it
    print(json.dumps({"cls": "exception:" + type(exc).__name__, "msg": str(exc)[:300],
                      "fast": _fast}))
    sys.exit(0)
ch = {}
for name, c in sorted(f.channels.items()):
    h = hashlib.sha256()
    for a in (c.t_s, c.values):
        h.update(str(a.shape).encode()); h.update(a.tobytes())
    ch[name] = [h.hexdigest()[:16], int(len(c))]
print(json.dumps({"cls": "ok", "channels": ch, "warnings": [str(w) for w in f.warnings],
                  "duration_s": f.duration_s, "fast": _fast}))
"""


def _ulog_sections(data: bytes) -> tuple[int, int]:
    """(end of the 16-byte header, offset of the first data-section message) of a ULog."""
    pos = 16
    first_def = None
    while pos + 3 <= len(data):
        size, typ = struct.unpack_from("<HB", data, pos)
        if chr(typ) in "AD":
            return 16, pos
        if first_def is None:
            first_def = pos
        pos += 3 + size
    return 16, len(data)


def _ulog_message_at(data: bytes, start: int, target: int) -> int:
    """Offset of the first message header at or after ``target`` (walking from ``start``)."""
    pos = start
    while pos + 3 <= len(data):
        if pos >= target:
            return pos
        size, _ = struct.unpack_from("<HB", data, pos)
        pos += 3 + size
    return start


def _ulog_data_payloads(data: bytes, start: int) -> list[tuple[int, int]]:
    """(first byte after the msg_id, end) of every ``D`` message's payload from ``start``."""
    out, pos = [], start
    while pos + 3 <= len(data):
        size, typ = struct.unpack_from("<HB", data, pos)
        if typ == ord("D") and size > 2 and pos + 3 + size <= len(data):
            out.append((pos + 5, pos + 3 + size))
        pos += 3 + size
    return out


def corruptions(path: Path, fmt: str) -> dict[str, bytes]:
    """Named corrupted copies of the log at ``path``."""
    data = path.read_bytes()
    n = len(data)
    if fmt == "ulog":
        hdr, d0 = _ulog_sections(data)
    else:
        hdr, d0 = min(16, n // 4), min(n // 10, 4096)
    span = max(n - d0, 1)
    out: dict[str, bytes] = {}
    out["trunc-header"] = data[: hdr // 2 + 1]
    out["trunc-defs"] = data[: (hdr + d0) // 2]
    for frac in (0.01, 0.37, 0.5, 0.93):
        out[f"trunc-data-{int(frac * 100)}"] = data[: d0 + int(frac * span)]
    for seed in (1, 2, 3):
        rng = random.Random(seed)
        b = bytearray(data)
        for _ in range(8 * seed):
            i = d0 + rng.randrange(span)
            if i < n:
                b[i] ^= 1 << rng.randrange(8)
        out[f"flip-{seed}"] = bytes(b)
    mid = d0 + span // 2
    b = bytearray(data)
    b[mid: mid + 4096] = bytes(min(4096, n - mid))
    out["zero-4k"] = bytes(b)
    at = d0 + int(0.4 * span)
    out["dup-4k"] = data[: at + 4096] + data[at: at + 4096] + data[at + 4096:]
    if fmt == "ulog":
        for frac in (0.3, 0.6):
            b = bytearray(data)
            pos = _ulog_message_at(data, d0, d0 + int(frac * span))
            if pos + 2 <= n:
                b[pos: pos + 2] = b"\xff\xff"
            out[f"size-ffff-{int(frac * 100)}"] = bytes(b)
        b = bytearray(data)
        pos = _ulog_message_at(data, d0, d0 + span // 3)
        b[pos: pos + 2] = b"\x00\x00"
        out["size-0"] = bytes(b)
        # damage inside data payloads only (the framing intact: the fast scan's own path):
        # bit flips (timestamps included), and 4 x 0xFF (a float32 NaN) in many messages
        pay = _ulog_data_payloads(data, d0)
        if pay:
            rng = random.Random(7)
            b = bytearray(data)
            for _ in range(300):
                a, e = pay[rng.randrange(len(pay))]
                b[rng.randrange(a, e)] ^= 1 << rng.randrange(8)
            out["payload-flip"] = bytes(b)
            b = bytearray(data)
            for _ in range(300):
                a, e = pay[rng.randrange(len(pay))]
                if e - a >= 12:
                    i = rng.randrange(a + 8, e - 3)
                    b[i: i + 4] = b"\xff\xff\xff\xff"
            out["payload-nan"] = bytes(b)
    return out


def run_one(root: str, path: Path, timeout_s: float, chunk: int = 0) -> dict:
    """Read ``path`` with the hexaid under ``root`` in a subprocess (``chunk``: the ULog
    scan's chunk size [byte], 0 for the default)."""
    env = dict(os.environ, PYTHONPATH=str(Path(root).resolve()), MPLBACKEND="Agg")
    if chunk:
        env["HEXAID_FUZZ_CHUNK"] = str(chunk)
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-c", WORKER, str(path)], env=env, capture_output=True,
                           text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"cls": "timeout", "wall_s": timeout_s}
    wall = time.perf_counter() - t0
    try:
        res = json.loads(p.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        res = {"cls": f"crash:rc={p.returncode}", "msg": p.stderr[-500:]}
    res["wall_s"] = round(wall, 2)
    return res


def run_cli(root: str, path: Path, timeout_s: float, vehicle: Path | None = None) -> dict:
    """``hexaid info`` and ``hexaid replay --out`` on ``path`` with the hexaid under ``root``:
    exit codes, whether stderr holds a traceback, the output texts and the CSV's hash."""
    env = dict(os.environ, PYTHONPATH=str(Path(root).resolve()), MPLBACKEND="Agg")
    res = {}
    csv = Path("/tmp/hexaid-fuzz-cli.csv")
    for cmd, argv in (("info", ["info", str(path)]),
                      ("replay", ["replay", str(path), "--out", str(csv),
                                  *(["--vehicle", str(vehicle)] if vehicle else [])])):
        csv.unlink(missing_ok=True)
        try:
            p = subprocess.run([sys.executable, "-m", "hexaid", *argv], env=env, capture_output=True,
                               text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            res[cmd] = {"cls": "timeout"}
            continue
        err_lines = p.stderr.strip().splitlines()
        r = {"rc": p.returncode, "traceback": "Traceback" in p.stderr,
             "out": p.stdout, "err": p.stderr[-2000:]}
        r["cls"] = f"rc={p.returncode}" + (" traceback" if r["traceback"] else "")
        if p.returncode == 2:
            n_err = sum('error:' in x for x in err_lines)
            r["cls"] += f" ({n_err} error line)"
        if cmd == "replay" and csv.exists():
            r["csv"] = hashlib.sha256(csv.read_bytes()).hexdigest()[:16]
        res[cmd] = r
    return res


def compare_cli(a: dict, b: dict) -> str:
    diffs = []
    for cmd in ("info", "replay"):
        x, y = a[cmd], b[cmd]
        if x["cls"] != y["cls"]:
            diffs.append(f"{cmd} {x['cls']} -> {y['cls']}")
            continue
        for k in ("out", "err", "csv"):
            if x.get(k) != y.get(k):
                diffs.append(f"{cmd} {k}")
    return "; ".join(diffs) or "same"


def compare(a: dict, b: dict) -> str:
    """'same' or a short description of how ``b`` differs from ``a``."""
    if a["cls"] != b["cls"]:
        return f"class {a['cls']} -> {b['cls']}"
    if a.get("fast") != b.get("fast"):
        return f"path {a.get('fast')} -> {b.get('fast')}"
    if a["cls"] != "ok":
        return "same" if a.get("msg") == b.get("msg") else "message"
    diffs = []
    if sorted(a["channels"]) != sorted(b["channels"]):
        diffs.append(f"names {sorted(set(a['channels']) ^ set(b['channels']))}")
    bad = [k for k in a["channels"] if k in b["channels"] and a["channels"][k] != b["channels"][k]]
    if bad:
        diffs.append(f"values {bad}")
    if a["warnings"] != b["warnings"]:
        diffs.append("warnings")
    return "; ".join(diffs) or "same"


def sniff(path: Path) -> str | None:
    ext = path.suffix.lower()
    return {".ulg": "ulog", ".bin": "bin", ".tlog": "tlog", ".mcap": "mcap"}.get(ext)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--old", required=True)
    ap.add_argument("--new", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scratch", type=Path, default=Path("/tmp/hexaid-fuzz"))
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--formats", default="ulog,bin,tlog,mcap")
    ap.add_argument("--new-chunk", type=int, default=0,
                    help="the new code's ULog scan chunk [byte] (small: several chunks, two threads)")
    ap.add_argument("--cli", action="store_true", help="run `hexaid info` and `hexaid replay` instead")
    ap.add_argument("--kinds", default="", help="comma-separated corruption kinds (default all)")
    args = ap.parse_args(argv)
    args.scratch.mkdir(parents=True, exist_ok=True)
    formats = set(args.formats.split(","))
    rows = []
    for log in args.logs:
        fmt = sniff(log)
        if fmt not in formats:
            continue
        stem = f"{log.parent.name}-{log.stem}"
        for kind, blob in corruptions(log, fmt).items():
            if args.kinds and kind not in args.kinds.split(","):
                continue
            f = args.scratch / f"{stem}.{kind}{log.suffix}"
            f.write_bytes(blob)
            if args.cli:
                veh = log.parent / "vehicle.toml"
                veh = veh if veh.exists() else None
                old = run_cli(args.old, f, args.timeout, veh)
                new = run_cli(args.new, f, args.timeout, veh)
                diff = compare_cli(old, new)
                _keep(rows, {"log": str(log), "format": fmt, "kind": kind, "old": old,
                             "new": new, "diff": diff},
                      f"{fmt:5s} {stem:40s} {kind:14s} info {old['info']['cls']:>8s} / "
                      f"{new['info']['cls']:8s} replay {old['replay']['cls']:>8s} / "
                      f"{new['replay']['cls']:8s} {diff}", f, args.out)
                continue
            old = run_one(args.old, f, args.timeout)
            new = run_one(args.new, f, args.timeout, args.new_chunk)
            diff = compare(old, new)
            _keep(rows, {"log": str(log), "format": fmt, "kind": kind, "file": str(f),
                         "old": old, "new": new, "diff": diff},
                  f"{fmt:5s} {stem:50s} {kind:14s} {old['cls']:18s} {new['cls']:18s} "
                  f"{old['wall_s']:6.2f} {new['wall_s']:6.2f} "
                  f"{','.join(new.get('fast', []))[:20]:20s} {diff}", f, args.out)
    return 0


def _keep(rows: list, row: dict, line: str, damaged: Path, out: Path) -> None:
    """Record one comparison: print its line, delete the damaged copy, rewrite the JSON."""
    rows.append(row)
    print(line, flush=True)
    damaged.unlink()
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    sys.exit(main())
