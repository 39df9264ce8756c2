#!/usr/bin/env python3
"""Replay throughput on the 60-minute flight, as a ratio to the time to import it (issue 6).

Run by hand: ``python benchmarks/bench_replay.py`` (after ``benchmarks/make_long_flight.py``,
which writes ``benchmarks/results/long_60min/ulog``).  Prints samples per second for the
``dob`` and ``force`` modes, for one τ and for three τ in one pass, each against the time of
``read_flight`` on the same file in the same run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--folder", default=str(ROOT / "benchmarks" / "results" / "long_60min" / "ulog"))
    ap.add_argument("--repeats", type=int, default=2, help="best of N")
    args = ap.parse_args(argv)

    from hexaid.dob import prepare_inputs, replay
    from hexaid.io import Vehicle, read_flight

    folder = Path(args.folder)
    if not folder.exists():
        print(f"{folder} is missing: run benchmarks/make_long_flight.py first", file=sys.stderr)
        return 2
    vfile = folder / "vehicle_calibrated.toml"
    vehicle = Vehicle.load(vfile if vfile.exists() else folder / "vehicle.toml")

    def best(fn):
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    t_import, flight = best(lambda: read_flight(folder))
    inputs = prepare_inputs(flight, vehicle)
    n = inputs.t_s.size
    rows = {}
    for label, kwargs in (("dob, 1 tau", {"tau_s": 0.25, "mode": "dob"}),
                          ("dob, 3 tau in one pass", {"tau_s": [0.1, 0.25, 0.5], "mode": "dob"}),
                          ("force, 1 tau", {"tau_s": 0.25, "mode": "force"})):
        if kwargs["mode"] == "force" and "thrust" not in vehicle.delays_s:
            continue
        t, _ = best(lambda kw=kwargs: replay(flight, vehicle, inputs=inputs, **kw))
        rows[label] = {"seconds": t, "samples_per_s": n / t, "ratio_to_import": t / t_import}
    print(f"flight: {folder} ({n} samples at {inputs.fs_hz:.0f} Hz); import {t_import:.2f} s")
    print(f"{'replay':28s} {'time [s]':>9s} {'samples/s':>12s} {'/ import':>9s}")
    for label, r in rows.items():
        print(f"{label:28s} {r['seconds']:9.2f} {r['samples_per_s']:12.0f} {r['ratio_to_import']:9.2f}")
    out = ROOT / "benchmarks" / "results" / "replay.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"import_s": t_import, "samples": n, "replay": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
