"""Seeded fuzz cases: a source flight, a mutation, a command line.

``make_case(seed, index)`` is a pure function of its arguments (``numpy`` generator seeded
by ``[seed, index]``), so a failing case is rerun by its number alone.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Case", "make_case", "sources", "REAL", "SAMPLES", "COMMANDS"]

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "data" / "samples"
REAL = Path(os.environ.get("HEXAID_REAL_DATA", ROOT.parent / "shared" / "data" / "real"))
LOG_SUFFIXES = (".ulg", ".tlog", ".bin", ".mcap")
COMMANDS = ("info", "ident", "replay", "tau", "report")
#: share of the cases per command (the expensive ones less often)
WEIGHTS = {"info": 0.34, "ident": 0.17, "replay": 0.17, "tau": 0.14, "report": 0.18}


@dataclass(frozen=True)
class Source:
    """A flight to mutate: its log and, for a sample, its load cell and vehicle file."""

    label: str
    log: Path
    loadcell: Path | None = None
    vehicle: Path | None = None


@dataclass
class Case:
    """One fuzz case.

    Attributes
    ----------
    index, seed : int
    command : str
    source : str
        Label of the source flight.
    mutation : str
        What was done to it (for the log).
    files : dict[str, bytes]
        The flight folder's files, as written into the case folder.
    argv : list of str
        The command line; ``{D}`` stands for the case folder.
    sparse : tuple or None
        ``(name, size)``: extend that file sparsely to ``size`` bytes.
    expect_refusal : bool
        An output names an input: must exit 2.
    """

    index: int
    seed: int
    command: str
    source: str
    mutation: str
    files: dict[str, bytes] = field(default_factory=dict)
    argv: list[str] = field(default_factory=list)
    sparse: tuple[str, int] | None = None
    expect_refusal: bool = False

    def materialise(self, folder: Path) -> tuple[list[str], list[Path]]:
        """Write the files into ``folder``; the argv and the input paths."""
        inputs = []
        for name, data in self.files.items():
            p = folder / name
            p.write_bytes(data)
            inputs.append(p)
        if self.sparse is not None:
            with open(folder / self.sparse[0], "r+b") as fh:
                fh.truncate(self.sparse[1])
        return [a.replace("{D}", str(folder)) for a in self.argv], inputs


def sources() -> list[Source]:
    """Every sample flight folder and every real log (when ../shared is there)."""
    out = []
    for d in sorted(p for p in SAMPLES.iterdir() if p.is_dir()) if SAMPLES.is_dir() else []:
        logs = [f for f in d.iterdir() if f.suffix in LOG_SUFFIXES]
        if logs:
            lc, vh = d / "loadcell.csv", d / "vehicle.toml"
            out.append(Source(f"samples/{d.name}", logs[0], lc if lc.exists() else None,
                              vh if vh.exists() else None))
    if REAL.is_dir():
        for f in sorted(REAL.rglob("*")):
            if f.is_file() and f.suffix.lower() in LOG_SUFFIXES:
                out.append(Source(f"real/{f.relative_to(REAL)}", f))
    return out


# --------------------------------------------------------------------------- mutations
def mutate_bytes(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """A damaged copy of ``data`` and what was done."""
    n = len(data)
    kind = rng.choice(["none", "truncate", "truncate_head", "bitflip", "bitflip_many", "zero",
                       "duplicate", "random_block", "random_file", "empty", "header_only"],
                      p=[0.08, 0.16, 0.06, 0.16, 0.08, 0.1, 0.1, 0.1, 0.06, 0.03, 0.07])
    b = bytearray(data)
    if kind == "none" or n == 0:
        return bytes(b), "none"
    if kind == "truncate":
        k = int(rng.integers(0, n))
        return bytes(b[:k]), f"truncated at byte {k}"
    if kind == "truncate_head":
        k = int(rng.integers(0, min(n, 4096)))
        return bytes(b[:k]), f"truncated at byte {k} (in the header)"
    if kind in ("bitflip", "bitflip_many"):
        m = int(rng.integers(1, 6 if kind == "bitflip" else 200))
        pos = rng.integers(0, n, m)
        for p in pos:
            b[int(p)] ^= 1 << int(rng.integers(0, 8))
        return bytes(b), f"{m} bit flips (first at byte {int(pos[0])})"
    if kind == "zero":
        a = int(rng.integers(0, n))
        ln = int(rng.integers(1, max(2, min(n - a, n // 10 + 1))))
        b[a:a + ln] = bytes(ln)
        return bytes(b), f"zeroed bytes {a}-{a + ln}"
    if kind == "duplicate":
        a = int(rng.integers(0, n))
        ln = int(rng.integers(1, max(2, min(n - a, 65536))))
        at = int(rng.integers(0, n))
        return bytes(b[:at] + b[a:a + ln] + b[at:]), f"bytes {a}-{a + ln} duplicated at {at}"
    if kind == "random_block":
        a = int(rng.integers(0, n))
        ln = int(rng.integers(1, max(2, min(n - a, 8192))))
        b[a:a + ln] = rng.integers(0, 256, ln, dtype=np.uint8).tobytes()
        return bytes(b), f"random bytes {a}-{a + ln}"
    if kind == "random_file":
        ln = int(rng.integers(0, 65536))
        return rng.integers(0, 256, ln, dtype=np.uint8).tobytes(), f"{ln} random bytes"
    if kind == "empty":
        return b"", "empty file"
    k = int(rng.integers(16, min(n, 8192) + 17))
    return bytes(b[:k]) + bytes(int(rng.integers(0, 200_000))), f"header ({k} bytes) then zeros"


def mutate_loadcell(text: str, rng: np.random.Generator) -> tuple[str, str]:
    """An odd load-cell CSV."""
    lines = text.splitlines()
    head, rows = lines[0], lines[1:]
    n = len(rows)
    kind = str(rng.choice(["jump", "gap", "nan", "text", "negative", "reverse", "dup_rows",
                           "header_only", "binary", "units_ms", "huge", "one_row", "no_header",
                           "shuffle", "semicolon"]))
    i = int(rng.integers(1, max(2, n)))

    def shift(rs, k, by):
        out = []
        for j, r in enumerate(rs):
            t, *rest = r.split(",")
            out.append(",".join([f"{float(t) + (by if j >= k else 0):.4f}", *rest]))
        return out

    if kind == "jump":
        by = float(rng.choice([3e6, -3e6, 1e3, 5e12]))
        rows = shift(rows, i, by)
    elif kind == "gap":
        rows = rows[:i] + [f"{1e9:.1f},{rows[i - 1].split(',', 1)[1]}"] + rows[i:]
    elif kind == "nan":
        rows = [("nan,nan" if rng.random() < 0.2 else r) for r in rows]
    elif kind == "text":
        rows = [("abc,def" if rng.random() < 0.05 else r) for r in rows]
    elif kind == "negative":
        rows = shift(rows, 0, -1e6)
    elif kind == "reverse":
        rows = rows[::-1]
    elif kind == "dup_rows":
        rows = [r for r in rows for _ in (0, 1)]
    elif kind == "header_only":
        rows = []
    elif kind == "binary":
        return "\x00\x01\x02" * 100, "load cell: binary"
    elif kind == "units_ms":
        head = head.replace("time_s", "time [ms]")
    elif kind == "huge":
        rows = [f"{r.split(',')[0]},1e300" for r in rows]
    elif kind == "one_row":
        rows = rows[:1]
    elif kind == "no_header":
        head = None  # type: ignore[assignment]
    elif kind == "shuffle":
        rng.shuffle(rows)
    elif kind == "semicolon":
        rows = [r.replace(",", ";") for r in rows]
    out = ([head] if head is not None else []) + rows
    return "\n".join(out) + "\n", f"load cell: {kind}"


BAD_VALUES = ["nan", "inf", "-inf", "-1.0", "0.0", "1e9", "1e-9", "true", '"x"', "[]",
              "[1.0, 2.0]", "-45.0", "1e300"]
VEHICLE_KEYS = [(None, "mass_kg"), (None, "inertia_kg_m2"), ("attitude.roll", "P"),
                ("attitude.pitch", "D"), ("thrust", "T_th"), ("thrust", "zeta"),
                ("thrust", "scale_N"), ("thrust", "P"), ("delays", "roll"), ("delays", "thrust"),
                ("dob", "tau"), ("dob", "a"), ("tether", "anchor_ned_m")]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if math.isfinite(v) else ("nan" if v != v else
                                                         ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def dump_toml(doc: dict, raw: dict[tuple[str | None, str], str] | None = None) -> str:
    """A minimal TOML writer (tables of scalars and lists), with ``raw`` values verbatim."""
    raw = dict(raw or {})
    lines = []
    top = {k: v for k, v in doc.items() if not isinstance(v, dict)}
    for k, v in top.items():
        lines.append(f"{k} = {raw.pop((None, k), None) or _toml_value(v)}")
    for (sec, k), v in list(raw.items()):
        if sec is None:
            lines.append(f"{k} = {v}")
            raw.pop((sec, k))

    def tables(prefix: str, d: dict) -> None:
        scal = {k: v for k, v in d.items() if not isinstance(v, dict)}
        extra = {k: v for (s, k), v in raw.items() if s == prefix}
        if scal or extra:
            lines.append(f"[{prefix}]")
            for k, v in scal.items():
                lines.append(f"{k} = {extra.pop(k, None) or _toml_value(v)}")
            for k, v in extra.items():
                lines.append(f"{k} = {v}")
            for k in list(extra):
                raw.pop((prefix, k), None)
            for k in scal:
                raw.pop((prefix, k), None)
        for k, v in d.items():
            if isinstance(v, dict):
                tables(f"{prefix}.{k}", v)

    for k, v in doc.items():
        if isinstance(v, dict):
            tables(k, v)
    for (sec, k), v in raw.items():
        lines += [f"[{sec}]", f"{k} = {v}"]
    return "\n".join(lines) + "\n"


def mutate_vehicle(text: str, rng: np.random.Generator) -> tuple[str, str]:
    """A vehicle file with one bad value, or broken TOML, or a key removed."""
    kind = rng.choice(["value", "value", "value", "broken", "drop_mass", "wrong_table"])
    doc = tomllib.loads(text)
    if kind == "broken":
        k = int(rng.integers(0, len(text)))
        return text[:k] + "= [", f"vehicle: broken TOML at {k}"
    if kind == "drop_mass":
        doc.pop("mass_kg", None)
        return dump_toml(doc), "vehicle: no mass_kg"
    if kind == "wrong_table":
        doc["thrust"] = 5
        return dump_toml({k: v for k, v in doc.items() if k != "thrust"},
                         {(None, "thrust"): "5"}), "vehicle: thrust = 5"
    sec, key = VEHICLE_KEYS[int(rng.integers(len(VEHICLE_KEYS)))]
    val = BAD_VALUES[int(rng.integers(len(BAD_VALUES)))]
    if sec is not None:
        d = doc
        for part in sec.split("."):
            d = d.setdefault(part, {})
        d.pop(key, None)
    else:
        doc.pop(key, None)
    return dump_toml(doc, {(sec, key): val}), f"vehicle: {sec + '.' if sec else ''}{key} = {val}"


# --------------------------------------------------------------------------- options
NUM_VALUES = ["-1e-3", "0", "nan", "inf", "-inf", "1e300", "-5", "abc", "1e-12", "", "0.25",
              "-.5E+1"]
OPTIONS = {
    "info": [("--instance", ["0", "1", "99", "-1", "x"])],
    "ident": [("--interval", ["0 5", "5 0", "0 inf", "1", "0 1e9", "-1e-3 3"])],
    "replay": [("--tau", NUM_VALUES), ("--mode", ["force", "dob", "x"]),
               ("--discretisation", ["online", "exact"])],
    "tau": [("--tau", NUM_VALUES), ("--a", ["1 2", "0 0", "1 -2", "nan 1"]),
            ("--epsilon", NUM_VALUES), ("--band-hz", NUM_VALUES)],
    "report": [("--clock-offset", NUM_VALUES), ("--drift-ppm", NUM_VALUES)],
}
#: outputs per command: (option, "file" | "dir")
OUTPUTS = {
    "info": [("--json", "file")],
    "ident": [("--json", "file"), ("--save-vehicle", "file")],
    "replay": [("--out", "file"), ("--json", "file")],
    "tau": [("--json", "file")],
    "report": [("--out", "dir"), ("--json", "file")],
}


def _output_path(kind: str, names: list[str], log: str, rng: np.random.Generator
                 ) -> tuple[str, bool]:
    """An output path and whether it overlaps an input (must be refused)."""
    choice = rng.choice(["normal", "normal", "normal", "normal", "stdout", "empty", "folder",
                         "input", "proc", "devnull", "under_file", "deep", "dot"])
    if choice == "normal":
        return ("{D}/out/rep" if kind == "dir" else "{D}/out/result.out"), False
    if choice == "stdout":
        return ("-" if kind == "file" else "{D}/out/rep"), False
    if choice == "empty":
        return "", False
    if choice == "folder":
        return "{D}", kind == "dir"
    if choice == "input":
        return "{D}/" + str(rng.choice(names)), True
    if choice == "proc":
        return "/proc/hexaid-fuzz.out", False
    if choice == "devnull":
        return "/dev/null", False
    if choice == "under_file":
        return "{D}/" + log + "/x.out", False
    if choice == "deep":
        return "{D}/new/deeper/x.out", False
    return ".", kind == "dir"


def make_case(seed: int, index: int, srcs: list[Source] | None = None,
              quick: bool = False) -> Case:
    """Case ``index`` of the campaign ``seed``.

    ``quick`` (the test suite's cases): the commands that analyse a flight get a log cut to
    its first 15 % at most (a few seconds of flight), so that a case takes well under a
    second; ``info`` cases are unchanged.
    """
    rng = np.random.default_rng([seed, index])
    srcs = srcs if srcs is not None else sources()
    src = srcs[int(rng.integers(len(srcs)))]
    cmds = list(WEIGHTS)
    command = str(rng.choice(cmds, p=[WEIGHTS[c] for c in cmds]))
    sample_folder = SAMPLES / "tether"
    log_name = "flight" + src.log.suffix.lower()
    target = str(rng.choice(["log", "log", "log", "log", "loadcell", "vehicle", "options",
                             "outputs", "extension"]))
    data, what = src.log.read_bytes(), "none"
    if quick and command != "info":
        data = data[:max(4096, int(len(data) * rng.uniform(0.02, 0.15)))]
        what = f"cut to {len(data)} bytes"
    if target == "log":
        data, what2 = mutate_bytes(data, rng)
        what = what2 if what == "none" else f"{what}, {what2}"
    elif target == "extension":
        log_name = "flight" + str(rng.choice([s for s in LOG_SUFFIXES + (".csv", "")
                                             if s != src.log.suffix.lower()]))
        what = f"renamed to {log_name}"
    files = {log_name: data}
    vehicle = src.vehicle or (sample_folder / "vehicle.toml" if rng.random() < 0.7 else None)
    loadcell = src.loadcell or (sample_folder / "loadcell.csv"
                                if command == "report" and rng.random() < 0.7 else None)
    if vehicle is not None:
        vt = vehicle.read_text()
        if target == "vehicle":
            vt, what = mutate_vehicle(vt, rng)
        files["vehicle.toml"] = vt.encode()
    if loadcell is not None:
        lt = loadcell.read_text()
        if target == "loadcell":
            lt, what = mutate_loadcell(lt, rng)
        files["loadcell.csv"] = lt.encode()
    sparse = None
    if target == "log" and rng.random() < 0.004:
        sparse, what = (log_name, 4 << 30), "valid header then zeros to 4 GiB (sparse)"
        files[log_name] = data[:4096]
    log_arg = "{D}" if (rng.random() < 0.5 and log_name.endswith(LOG_SUFFIXES)) \
        else "{D}/" + log_name
    argv = [command]
    if command == "tau" and rng.random() < 0.25:
        argv += ["--td", str(rng.choice(["0.05", "0", "-1e-3", "nan", "1e9", "0.2"]))]
    else:
        argv.append(log_arg)
    if target == "options" or rng.random() < 0.2:
        opt, values = OPTIONS[command][int(rng.integers(len(OPTIONS[command])))]
        argv += [opt, *str(rng.choice(values)).split(" ")]
        what = what if target != "options" else f"option {argv[-2]} {argv[-1]}"
    refuse = False
    for opt, kind in OUTPUTS[command]:
        if target == "outputs" or rng.random() < 0.3:
            if target == "outputs":
                path, overlap = _output_path(kind, list(files), log_name, rng)
            else:  # a usable destination: the case is about its input
                path, overlap = ("{D}/out/rep" if kind == "dir" else
                                 str(rng.choice(["-", "{D}/out/result.out"]))), False
            if opt != "--json" and path == "-":
                continue
            argv += [opt, path]
            refuse |= overlap
    if command == "report" and "--out" not in argv:
        argv += ["--out", "{D}/out/rep"]
    return Case(index=index, seed=seed, command=command, source=src.label, mutation=what,
                files=files, argv=argv, sparse=sparse, expect_refusal=refuse)
