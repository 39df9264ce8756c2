"""End-to-end command benchmarks against pyulog's bare parse, on both benchmark flights.

    nice -n 10 python benchmarks/make_long_flight.py       # once (under /tmp/hexaid-bench)
    python benchmarks/bench_cli.py [--repeats 3] [--flights ulog ulog_minimal] [--skip tlog]
    python benchmarks/bench_cli.py --flights     # only the tlog import's peak memory

For each flight (:mod:`make_long_flight`: ``ulog``, the high-rate benchmark flight, and
``ulog_minimal``, the same flight with only IMU, attitude, setpoints and local position)
one *round* times, one after the other, each in a fresh interpreter (wall time from
interpreter start to exit, i.e. to the last file written):

===========================  ===========================================================
row                          command
===========================  ===========================================================
pyulog                       ``python -c "from pyulog import ULog; ULog(path)"``
report                       ``python -m hexaid report DIR --out TMP`` (the folder's own
                             vehicle.toml: the report identifies the thrust model and
                             delays first), on every core (the default)
report_serial                the same with ``HEXAID_JOBS=1`` (one process)
replay                       ``python -m hexaid replay DIR --vehicle
                             vehicle_calibrated.toml --out TMP/d.csv`` (the vehicle as
                             ``hexaid ident --save-vehicle`` writes it)
replay_uncalibrated          the same with the folder's vehicle.toml (replay identifies
                             the thrust model first)
===========================  ===========================================================

Ratios are taken within a round (the same load on the machine for numerator and
denominator) and the median over ``--repeats`` rounds is reported, with every round's
values.  The CPU seconds of each command (user + system, children included) are recorded
too: on a shared machine they say how much of a wall time was waiting for a core.

``tlog``: the tlog import's peak RSS above the interpreter's after its imports, against
the bytes of the Flight's channel arrays (``bench_import.run_child("hexaid_import")``).

hexaid's bytecode is compiled first (``compileall``, into its ``__pycache__`` folders), as
a pip-installed package has it and as pyulog's is in site-packages: with
``PYTHONDONTWRITEBYTECODE=1`` in the environment (as here) and an editable checkout, every
command would otherwise compile some 60 modules from source (about 0.1 s); ``--no-compile``
measures that too.

Results: ``benchmarks/results/cli.json`` and a table on stdout, with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_import import importtime_top, run_child  # noqa: E402
from make_long_flight import RESULTS, flight_dir, make_long_flight  # noqa: E402

__all__ = ["timed", "main"]

TARGETS = {"report": 1.0, "replay": 0.5}


def timed(cmd: list[str], env: dict | None = None) -> dict:
    """Wall and CPU seconds of one subprocess (interpreter start to exit)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(cmd)} failed ({out.returncode}): {out.stderr[-2000:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "rc": out.returncode,
            "stdout_tail": out.stdout.strip().splitlines()[-1:]}


def _calibrated(folder: Path) -> Path:
    """``vehicle_calibrated.toml`` of the folder (``hexaid ident --save-vehicle``), made once."""
    out = folder / "vehicle_calibrated.toml"
    if not out.exists():
        subprocess.run([sys.executable, "-m", "hexaid", "ident", str(folder), "--save-vehicle",
                        str(out)], check=True, capture_output=True)
    return out


def _round(folder: Path, env: dict) -> dict:
    log = folder / "flight.ulg"
    calib = _calibrated(folder)
    py = [sys.executable]
    hx = [sys.executable, "-m", "hexaid"]
    row = {}
    with tempfile.TemporaryDirectory() as tmp:
        row["pyulog"] = timed(py + ["-c", f"from pyulog import ULog; ULog({str(log)!r})"], env)
        row["report"] = timed(hx + ["report", str(folder), "--out", f"{tmp}/r"], env)
        row["report_serial"] = timed(hx + ["report", str(folder), "--out", f"{tmp}/r1"],
                                     dict(env, HEXAID_JOBS="1"))
        row["replay"] = timed(hx + ["replay", str(folder), "--vehicle", str(calib), "--out",
                                    f"{tmp}/d.csv"], env)
        row["replay_csv_mb"] = Path(f"{tmp}/d.csv").stat().st_size / 1e6
        row["replay_uncalibrated"] = timed(hx + ["replay", str(folder), "--out",
                                                 f"{tmp}/d2.csv"], env)
    base = row["pyulog"]["wall_s"]
    row["ratios"] = {k: row[k]["wall_s"] / base for k in
                     ("report", "report_serial", "replay", "replay_uncalibrated")}
    return row


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--flights", nargs="*", default=["ulog", "ulog_minimal"],
                   help="flights to time (none: only the tlog memory row)")
    p.add_argument("--skip", nargs="*", default=[], choices=["tlog", "importtime"])
    p.add_argument("--out", default=str(RESULTS / "cli.json"))
    p.add_argument("--no-compile", action="store_true",
                   help="do not compile hexaid's bytecode first (see the module docstring)")
    a = p.parse_args(argv)
    if not a.no_compile:
        import compileall

        import hexaid

        compileall.compile_dir(str(Path(hexaid.__file__).parent), quiet=1)
    fmts = tuple(a.flights) + (() if "tlog" in a.skip else ("tlog",))
    make_long_flight(a.minutes, 5.0, fmts)
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("MAVLINK20", None)
    res: dict = {"load_before": os.getloadavg(), "cores": os.cpu_count(), "flights": {},
                 "bytecode_compiled": not a.no_compile}
    for fl in a.flights:
        folder = flight_dir(a.minutes, fl)
        rounds = [_round(folder, env) for _ in range(a.repeats)]
        med = {k: statistics.median(r["ratios"][k] for r in rounds) for k in rounds[0]["ratios"]}
        res["flights"][fl] = {
            "ulog_mb": (folder / "flight.ulg").stat().st_size / 1e6, "rounds": rounds,
            "median_ratios": med,
            "median_wall_s": {k: statistics.median(r[k]["wall_s"] for r in rounds)
                              for k in ("pyulog", "report", "report_serial", "replay",
                                        "replay_uncalibrated")},
            "median_cpu_s": {k: statistics.median(r[k]["cpu_s"] for r in rounds)
                             for k in ("pyulog", "report", "report_serial", "replay",
                                       "replay_uncalibrated")},
        }
        if "importtime" not in a.skip:
            with tempfile.TemporaryDirectory() as tmp:
                res["flights"][fl]["importtime_top_s"] = {
                    "report": importtime_top(["report", str(folder), "--out", f"{tmp}/r"]),
                    "replay": importtime_top(["replay", str(folder), "--vehicle",
                                              str(_calibrated(folder)), "--out",
                                              f"{tmp}/d.csv"]),
                }
    if "tlog" not in a.skip:
        tl = run_child("hexaid_import", flight_dir(a.minutes, "tlog") / "flight.tlog")
        rss = tl["peak_rss_mb"] - tl["base_rss_mb"]
        res["tlog_memory"] = {**tl, "ratio": rss / tl["array_mb"], "target": 2.0}
    res["load_after"] = os.getloadavg()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"load average before {res['load_before']}, after {res['load_after']} "
          f"({res['cores']} cores)")
    for fl, r in res["flights"].items():
        w, c = r["median_wall_s"], r["median_cpu_s"]
        print(f"{fl} ({r['ulog_mb']:.0f} MB), medians of {a.repeats} rounds:")
        for k, ratio in r["median_ratios"].items():
            tgt = TARGETS.get(k)
            met = "" if tgt is None else ("  met" if ratio <= tgt else "  NOT met")
            print(f"  {k:22s} {ratio:5.2f} x pyulog{'' if tgt is None else f' (<= {tgt:g})'}"
                  f"{met}   wall {w[k]:6.2f} s / {w['pyulog']:6.2f} s, cpu {c[k]:6.2f} s / "
                  f"{c['pyulog']:6.2f} s")
    if "tlog_memory" in res:
        t = res["tlog_memory"]
        print(f"tlog import peak memory {t['ratio']:.2f} x its channel arrays (<= 2): "
              f"{t['peak_rss_mb'] - t['base_rss_mb']:.0f} MiB / {t['array_mb']:.0f} MiB")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
