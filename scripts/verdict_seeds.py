"""Measure the report's verdict on simulated tether flights over many seeds (docs/report.md).

For each seed: ``hexaid simulate tether`` and ``hexaid simulate ident`` (same vehicle),
the report (:func:`hexaid.report.build_report`, what ``hexaid report`` computes, without
drawing the HTML) with the tether folder's own vehicle file (uncalibrated: thrust model and
delays identified from the tether flight), then ``hexaid ident IDENT --vehicle
TETHER/vehicle.toml --save-vehicle CAL.toml`` and the report with ``CAL.toml``
(calibrated).  Everything runs in this process (no interpreter start-ups).
Prints one Markdown table row per seed: verdict, clock offset error against
``truth.json`` (at the middle of the flight when the drift was not fitted) and the width of
the offset's interval.

Usage: python scripts/verdict_seeds.py [--seeds 1-10] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


def _run(*args: str) -> int:
    import contextlib
    import io

    from hexaid.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main(list(args))


def _report(folder: Path, vehicle: Path) -> tuple[dict, int]:
    from hexaid.io import Vehicle, read_flight
    from hexaid.io.loadcell import read_loadcell
    from hexaid.report import build_report

    rep = build_report(read_flight(folder / "flight.ulg"), Vehicle.load(vehicle),
                       read_loadcell(folder / "loadcell.csv"), vehicle_path=vehicle)
    return rep.to_dict(), 0 if rep.passed else 1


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


def _short(reason: str) -> str:
    """``thrust model``, ``roll T_d``, ``alignment...`` from a verdict reason."""
    if reason.startswith("the thrust model"):
        return "thrust model"
    if reason.startswith("the ") and "channel's delay" in reason:
        return reason.split()[1] + " T_d"
    return reason.split(" = ")[0]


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
        rep_u, rc_u = _report(t, t / "vehicle.toml")
        cal = work / f"cal{seed}.toml"
        _run("ident", str(i), "--vehicle", str(t / "vehicle.toml"), "--save-vehicle", str(cal))
        rep_c, rc_c = _report(t, cal)
        why = "; ".join(_short(r) for r in rep_u.get("verdict_reasons", []))
        print(f"| {seed} | {_row(rep_u, truth, rc_u)} | {why} | "
              f"{_row(rep_c, truth, rc_c)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
