"""Import and pipeline benchmarks as ratios against pyulog / pymavlink in the same run.

    python benchmarks/bench_import.py [--minutes 60] [--tlog-baseline-minutes M] [--skip ...]

On the cached long flight of :mod:`make_long_flight` (generated when missing), each
measurement runs in a fresh interpreter (``subprocess``), so that page cache, imports and
memory of one do not leak into the next; the child reports its own wall time of the
measured call and its peak RSS (``ru_maxrss``).  Targets (ratios, not absolute times):

======================  =============================================================
id                      measurement -> target
======================  =============================================================
ulog_vs_full            pyulog ``ULog(path)`` / hexaid ``read_flight`` (ULog) >= 5
ulog_vs_filtered        pyulog ``ULog(path, message_name_filter_list=NEEDED_TOPICS)``
                        / hexaid (reported, no target)
tlog_vs_pymavlink       pymavlink ``recv_match()`` loop / hexaid ``read_flight`` (tlog) >= 10
pipeline_vs_import      (ident + replay + tau + report) / hexaid ULog import <= 2
replay_cli_vs_pyulog    ``hexaid replay DIR --vehicle vehicle_calibrated.toml --out CSV``
                        (subprocess: start-up and CSV included; the vehicle file as
                        ``hexaid ident --save-vehicle`` writes it) / ``python -c
                        "ULog(path)"`` (subprocess) <= 1; ``..._uncalibrated``: the
                        folder's own vehicle.toml, so replay identifies first (no target)
memory_vs_arrays        peak RSS of the ULog import (minus the interpreter's RSS after
                        its imports) / bytes of the Flight's channel arrays <= 2
======================  =============================================================

The pymavlink baseline takes about 80 µs per message (about 7 minutes for the 60-minute
tlog's 4.9 million messages); ``--tlog-baseline-minutes M`` times it on the first ``M``
minutes' records only (a byte prefix of the same file, cut at a record boundary) and
scales the time by the message ratio (documented in the JSON as ``extrapolated``).

Results: a table on stdout and ``benchmarks/results/latest.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_long_flight import RESULTS, flight_dir, make_long_flight  # noqa: E402

__all__ = ["run_child", "main"]

_PRELUDE = """
import json, resource, sys, time
def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
def _report(**kw):
    kw.setdefault("peak_rss_mb", _rss_mb())
    sys.stdout.write("@@" + json.dumps(kw) + "\\n")
"""

_CHILD = {
    "pyulog_full": """
from pyulog import ULog
r0 = _rss_mb()
t = time.perf_counter(); u = ULog(PATH); dt = time.perf_counter() - t
_report(seconds=dt, base_rss_mb=r0, topics=len(u.data_list))
""",
    "pyulog_filtered": """
from pyulog import ULog
from hexaid.io.ulog import NEEDED_TOPICS
r0 = _rss_mb()
t = time.perf_counter(); u = ULog(PATH, message_name_filter_list=list(NEEDED_TOPICS))
dt = time.perf_counter() - t
_report(seconds=dt, base_rss_mb=r0)
""",
    "hexaid_import": """
import numpy as np
from hexaid.io import read_flight
import hexaid.io.ulog, hexaid.io.mavlink, hexaid.io.ulog_scan, hexaid.io.tlog_scan
import pyulog, pymavlink.mavutil, pymavlink.dialects.v20.ardupilotmega, hexaid.core.rotations
r0 = _rss_mb()
t = time.perf_counter(); fl = read_flight(PATH); dt = time.perf_counter() - t
nbytes = sum(c.t_s.nbytes + c.values.nbytes for c in fl.channels.values())
_report(seconds=dt, base_rss_mb=r0, array_mb=nbytes / 2**20, channels=len(fl.channels),
        samples=int(sum(c.t_s.size for c in fl.channels.values())),
        counts_from=fl.info.get("topic_counts_from"))
""",
    "hexaid_tracemalloc": """
import tracemalloc
from hexaid.io import read_flight
import hexaid.io.ulog, hexaid.io.ulog_scan, pyulog, hexaid.core.rotations
tracemalloc.start()
fl = read_flight(PATH)
cur, peak = tracemalloc.get_traced_memory()
nbytes = sum(c.t_s.nbytes + c.values.nbytes for c in fl.channels.values())
_report(traced_peak_mb=peak / 2**20, traced_end_mb=cur / 2**20, array_mb=nbytes / 2**20)
""",
    "pymavlink_iter": """
from pymavlink import mavutil
t = time.perf_counter()
conn = mavutil.mavlink_connection(PATH, dialect="ardupilotmega", robust_parsing=True)
n = 0
while True:
    m = conn.recv_match()
    if m is None:
        break
    n += 1
_report(seconds=time.perf_counter() - t, messages=n)
""",
    "pipeline": """
import tempfile
from pathlib import Path
from hexaid.io import read_flight, resolve_flight
from hexaid.io.vehicle import Vehicle
import hexaid.io.ulog, hexaid.io.ulog_scan, pyulog, hexaid.core.rotations
# the libraries the stages use, imported before timing as for every measurement here
t = time.perf_counter()
import control, matplotlib, matplotlib.pyplot, scipy.optimize, scipy.signal, pandas
from hexaid.ident import identify
from hexaid.dob import complete_vehicle, replay
from hexaid.analysis import tau_range
from hexaid.io.loadcell import read_loadcell
from hexaid.report import build_report, load_criteria
from hexaid.report.write import write_report
t_lib = time.perf_counter() - t
folder = Path(PATH)
paths = resolve_flight(folder)
vehicle = Vehicle.load(paths.vehicle)
t = time.perf_counter(); fl = read_flight(paths.log); t_import = time.perf_counter() - t
stages = {}
t = time.perf_counter(); ident = identify(fl, vehicle); stages["ident"] = time.perf_counter() - t
veh = ident.to_vehicle(vehicle)
veh.save(folder / "vehicle_calibrated.toml")   # as `hexaid ident --save-vehicle` does
T_d = max(float(c.T_d_s) for c in ident.channels.values())
t = time.perf_counter()
veh_r = complete_vehicle(fl, veh, "dob").vehicle
rep = replay(fl, veh_r, mode="dob")
stages["replay"] = time.perf_counter() - t
t = time.perf_counter()
tau = tau_range(T_d if T_d > 0 else 0.1, a=veh_r.q_a)
stages["tau"] = time.perf_counter() - t
t = time.perf_counter()
# the report reuses the replay above (the signal flow: replay -> report)
report = build_report(fl, veh, read_loadcell(paths.loadcell), load_criteria(), dob_replay=rep)
t_w = time.perf_counter()
with tempfile.TemporaryDirectory() as tmp:
    write_report(report, tmp)
stages["report"] = time.perf_counter() - t
_report(import_seconds=t_import, stages=stages, report_write_seconds=time.perf_counter() - t_w,
        library_import_seconds=t_lib, T_d=T_d, report_passed=bool(report.passed),
        report_failures=[str(getattr(r, "message", r)) for r in report.failures],
        clock_offset_s=report.alignment.clock_offset_s,
        ident={"K": ident.thrust.K, "T_th": ident.thrust.T_th_s, "zeta": ident.thrust.zeta,
               "T_d": {k: c.T_d_s for k, c in ident.channels.items()}})
""",
}


def run_child(name: str, path: Path | str, timeout_s: float = 3600.0) -> dict:
    """Run measurement ``name`` on ``path`` in a fresh interpreter; its JSON report."""
    code = _PRELUDE + f"PATH = {str(path)!r}\n" + _CHILD[name]
    env = dict(os.environ)
    env.pop("MAVLINK20", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=timeout_s, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"{name} failed: {out.stderr.strip()[-2000:]}")
    line = [x for x in out.stdout.splitlines() if x.startswith("@@")][-1]
    return json.loads(line[2:])


def time_cli(args: list[str], repeats: int = 1) -> tuple[float, str]:
    """Best wall time [s] of ``python -m hexaid ARGS`` (interpreter start included)."""
    best, err = float("inf"), ""
    for _ in range(repeats):
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "hexaid", *args], capture_output=True,
                             text=True)
        dt = time.perf_counter() - t
        if out.returncode not in (0, 1):
            raise RuntimeError(f"hexaid {' '.join(args)} failed: {out.stderr.strip()}")
        best, err = min(best, dt), out.stderr
    return best, err


def time_python(code: str, repeats: int = 1) -> float:
    """Best wall time [s] of ``python -c CODE`` (interpreter start included)."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
        best = min(best, time.perf_counter() - t)
    return best


def importtime_top(args: list[str], k: int = 12) -> list[tuple[str, float]]:
    """The ``k`` imports with the largest cumulative time [s] (``python -X importtime``)."""
    out = subprocess.run([sys.executable, "-X", "importtime", "-m", "hexaid", *args],
                         capture_output=True, text=True)
    rows = []
    for line in out.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        parts = [p.strip() for p in line[len("import time:"):].split("|")]
        try:
            rows.append((parts[2], int(parts[1]) * 1e-6))
        except ValueError:
            continue
    top = {}
    for name, cum in rows:
        if "." not in name.strip():          # top-level packages only
            top[name.strip()] = max(top.get(name.strip(), 0.0), cum)
    return sorted(top.items(), key=lambda kv: -kv[1])[:k]


def _tlog_prefix(src: Path, minutes: float) -> tuple[Path, float]:
    """A copy of the first ``minutes`` of ``src`` cut at a record boundary, and the ratio
    of the whole file's message count to the prefix's."""
    from hexaid.io.tlog_scan import scan_tlog

    fs = scan_tlog(src, {})
    if fs is None:
        raise RuntimeError(f"{src}: not a clean tlog")
    n_keep = int((fs.rx < fs.rx[0] + minutes * 60.0).sum())
    data = src.read_bytes()
    pos = 0
    for _ in range(n_keep):   # record = 8-byte stamp + frame (v2: 12 + payload [+ 13 signed])
        magic, plen = data[pos + 8], data[pos + 9]
        pos += 8 + plen + ((12 + (13 if data[pos + 10] & 1 else 0)) if magic == 0xFD else 8)
    dst = RESULTS / f"tlog_prefix_{minutes:g}min.tlog"
    dst.write_bytes(data[:pos])
    return dst, fs.rx.size / max(n_keep, 1)


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--base-min", type=float, default=5.0)
    p.add_argument("--tlog-baseline-minutes", type=float, default=None,
                   help="time pymavlink on this prefix of the tlog and scale (default: "
                        "the whole file)")
    p.add_argument("--repeats", type=int, default=3, help="best of N for the fast runs")
    p.add_argument("--skip", nargs="*", default=[],
                   choices=["ulog", "tlog", "pipeline", "cli", "memory"])
    p.add_argument("--out", default=str(RESULTS / "latest.json"))
    p.add_argument("--merge", action="store_true",
                   help="keep the results of skipped parts from an existing --out file")
    a = p.parse_args(argv)

    make_long_flight(a.minutes, min(a.base_min, a.minutes), ("ulog", "tlog"))
    udir, tdir = flight_dir(a.minutes, "ulog"), flight_dir(a.minutes, "tlog")
    ulg, tlog = udir / "flight.ulg", tdir / "flight.tlog"
    res: dict = {
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                    "cpu": _cpu(), "cores": os.cpu_count()},
        "flight": {"minutes": a.minutes, "ulog_mb": ulg.stat().st_size / 1e6,
                   "tlog_mb": tlog.stat().st_size / 1e6,
                   "made_by": "benchmarks/make_long_flight.py (3 blocks of "
                              f"{a.base_min:g} min of the tether scenario with an "
                              "identification part, tiled in an irregular order)"},
        "ratios": {}, "raw": {},
    }
    if a.merge and Path(a.out).exists():
        old = json.loads(Path(a.out).read_text())
        res["ratios"], res["raw"] = old.get("ratios", {}), old.get("raw", {})
        res["merged_from_previous_run"] = sorted(a.skip)
    R, raw = res["ratios"], res["raw"]

    def best(name, path):
        runs = [run_child(name, path) for _ in range(a.repeats)]
        return min(runs, key=lambda r: r["seconds"])

    if "ulog" not in a.skip:
        hx = best("hexaid_import", ulg)
        full = run_child("pyulog_full", ulg)
        filt = run_child("pyulog_filtered", ulg)
        raw.update(hexaid_ulog=hx, pyulog_full=full, pyulog_filtered=filt)
        R["ulog_vs_full"] = _ratio(full["seconds"], hx["seconds"], ">=", 5)
        R["ulog_vs_filtered"] = _ratio(filt["seconds"], hx["seconds"], None, None)
        if "memory" not in a.skip:
            tm = run_child("hexaid_tracemalloc", ulg)
            raw["hexaid_ulog_tracemalloc"] = tm
            rss = hx["peak_rss_mb"] - hx["base_rss_mb"]
            R["memory_vs_arrays"] = _ratio(rss, hx["array_mb"], "<=", 2)
            R["memory_traced_vs_arrays"] = _ratio(tm["traced_peak_mb"], tm["array_mb"], None,
                                                  None)
    if "tlog" not in a.skip:
        hx = best("hexaid_import", tlog)
        raw["hexaid_tlog"] = hx
        if a.tlog_baseline_minutes:
            pre, scale = _tlog_prefix(tlog, a.tlog_baseline_minutes)
            it = run_child("pymavlink_iter", pre)
            it["extrapolated"] = {"prefix_minutes": a.tlog_baseline_minutes,
                                  "prefix_seconds": it["seconds"], "message_scale": scale}
            it["seconds"] *= scale
        else:
            it = run_child("pymavlink_iter", tlog)
        raw["pymavlink_iter"] = it
        R["tlog_vs_pymavlink"] = _ratio(it["seconds"], hx["seconds"], ">=", 10)
    if "pipeline" not in a.skip:
        pl = run_child("pipeline", udir)
        raw["pipeline"] = pl
        R["pipeline_vs_import"] = _ratio(sum(pl["stages"].values()), pl["import_seconds"],
                                         "<=", 2)
    if "cli" not in a.skip:
        calib = udir / "vehicle_calibrated.toml"
        if not calib.exists():
            run_child("pipeline", udir)
        t_py = time_python(f"from pyulog import ULog; ULog({str(ulg)!r})")
        raw["pyulog_full_subprocess"] = {"seconds": t_py}
        for key, extra in (("replay_cli", ["--vehicle", str(calib)]),
                           ("replay_cli_uncalibrated", [])):
            with tempfile.TemporaryDirectory() as tmp:
                csv = Path(tmp) / "d_hat.csv"
                t_cli, _ = time_cli(["replay", str(udir), *extra, "--out", str(csv)])
                raw[key] = {"seconds": t_cli, "csv_mb": csv.stat().st_size / 1e6,
                            "vehicle": extra[1] if extra else "vehicle.toml (no T_th/zeta: "
                            "replay identifies the thrust model first)"}
            calibrated = key == "replay_cli"
            R[f"{key}_vs_pyulog"] = _ratio(t_cli, t_py, "<=" if calibrated else None,
                                           1 if calibrated else None)
        with tempfile.TemporaryDirectory() as tmp:
            raw["importtime_replay_top_s"] = importtime_top(
                ["replay", str(udir), "--vehicle", str(calib), "--out",
                 str(Path(tmp) / "x.csv")])
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2) + "\n")
    _table(res)
    if "pipeline" in raw:
        pl = raw["pipeline"]
        print("pipeline stages [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in pl["stages"].items())
              + f" (report writing {pl.get('report_write_seconds', float('nan')):.2f}); "
              f"import {pl['import_seconds']:.2f}; report passed: {pl.get('report_passed')}")
    print(f"wrote {a.out}")
    return 0


def _ratio(num: float, den: float, op: str | None, target: float | None) -> dict:
    r = num / den if den > 0 else float("inf")
    ok = None if op is None else (r >= target if op == ">=" else r <= target)
    return {"ratio": r, "num": num, "den": den, "target": None if op is None
            else f"{op} {target:g}", "met": ok}


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _table(res: dict) -> None:
    print(f"{'measurement':24s} {'ratio':>8s} {'target':>8s}  met   numerator / denominator "
          "[s or MiB]")
    for k, v in res["ratios"].items():
        met = {True: "yes", False: "NO", None: "-"}[v["met"]]
        print(f"{k:24s} {v['ratio']:8.2f} {v['target'] or '':>8s}  {met:4s}  "
              f"{v['num']:.3f} / {v['den']:.3f}")


if __name__ == "__main__":
    raise SystemExit(main())
