"""Measure the report's verdict on simulated tether flights over many seeds (docs/report.md).

For each seed: ``hexaid simulate tether`` and ``hexaid simulate ident`` (same vehicle),
``hexaid report`` with the tether folder's own vehicle file (uncalibrated: thrust model and
delays identified from the tether flight), then ``hexaid ident IDENT --vehicle
TETHER/vehicle.toml --save-vehicle CAL.toml`` and ``hexaid report --vehicle CAL.toml``
(calibrated).  Prints one Markdown table row per seed: verdict, clock offset error against
``truth.json`` (at the middle of the flight when the drift was not fitted) and the width of
the offset's interval.

Usage: python scripts/verdict_seeds.py [--seeds 1-10] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path


def _run(*args: str) -> int:
    return subprocess.run(["hexaid", *args], capture_output=True, text=True).returncode


def _offset_error_ms(rep: dict, truth: dict) -> float | None:
    lc = truth["loadcell"]
    off = rep.get("clock_offset_s")
    if off is None:
        return None
    if rep["alignment"]["drift_method"] == "fitted":
        want = lc["clock_offset_s"]
    else:   # drift fixed at 0: the best offset is the true one at the flight's middle
        want = lc["clock_offset_s"] + lc["drift_ppm"] * 1e-6 * 0.5 * truth["duration_s"]
    return 1e3 * (off - want)


def _row(rep: dict, truth: dict, rc: int) -> str:
    err = _offset_error_ms(rep, truth)
    half = rep["alignment"].get("offset_ci95_half_s")
    return (f"{rep['verdict']} (exit {rc}) | "
            + ("—" if err is None else f"{err:+.2f}") + " | "
            + ("—" if half is None else f"{1e3 * half:.2f}"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-10", help="first-last (default 1-10)")
    ap.add_argument("--work", default=None, help="folder for the flights (default: a temp folder)")
    a = ap.parse_args(argv)
    lo, hi = (int(x) for x in a.seeds.split("-"))
    work = Path(a.work or tempfile.mkdtemp(prefix="hexaid-verdict-"))
    print("| seed | own vehicle file: verdict | offset error [ms] | ±95 % [ms] | why inconclusive "
          "| calibrated: verdict | offset error [ms] | ±95 % [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    for seed in range(lo, hi + 1):
        t, i = work / f"tether{seed}", work / f"ident{seed}"
        _run("simulate", "tether", "--seed", str(seed), "--out", str(t))
        _run("simulate", "ident", "--seed", str(seed), "--out", str(i))
        truth = json.loads((t / "truth.json").read_text())
        rc_u = _run("report", str(t), "--out", str(work / f"rep_u{seed}"))
        rep_u = json.loads((work / f"rep_u{seed}" / "report.json").read_text())
        cal = work / f"cal{seed}.toml"
        _run("ident", str(i), "--vehicle", str(t / "vehicle.toml"), "--save-vehicle", str(cal))
        rc_c = _run("report", str(t), "--vehicle", str(cal), "--out", str(work / f"rep_c{seed}"))
        rep_c = json.loads((work / f"rep_c{seed}" / "report.json").read_text())
        why = "; ".join(r.split(":")[0] for r in rep_u.get("verdict_reasons", []))
        print(f"| {seed} | {_row(rep_u, truth, rc_u).replace(' | ', ' | ', 2)} | {why} | "
              f"{_row(rep_c, truth, rc_c)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
