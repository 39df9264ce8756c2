#!/usr/bin/env python3
"""Regenerate data/samples/ (byte-for-byte deterministic): ``python scripts/make_samples.py``.

1. ``ident``: an identification flight (doublets + multisines, DOB off), seed 1, 40 s.
2. ``hexaid ident data/samples/ident --save-vehicle``: the calibrated vehicle file.
3. ``tether``: the paper's experiment (elastic tether pulled 3 times, DOB on, tau 0.25 s),
   seed 2, 40 s, load cell 100 Hz with clock offset 12.345 s and drift 20 ppm; its
   vehicle.toml is the calibrated one from step 2 plus the tether anchor.
4. ``circle``: the paper's simulation (3 m circle at 5 m, disturbance up to 5.5 m/s²),
   seed 3, 30 s, DOB on; vehicle.toml calibrated as in step 2.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hexaid.io import Vehicle, read_flight  # noqa: E402
from hexaid.sim.core import simulate  # noqa: E402
from hexaid.sim.folder import write_flight_folder  # noqa: E402
from hexaid.sim.scenarios import circle, ident, tether  # noqa: E402

SAMPLES = ROOT / "data" / "samples"


def main() -> int:
    SAMPLES.mkdir(parents=True, exist_ok=True)
    scen = ident(seed=1, duration_s=40.0)
    folder = write_flight_folder(scen, simulate(scen.config), "ulog", SAMPLES / "ident", seed=1)
    from hexaid.ident import identify

    base = Vehicle.load(folder / "vehicle.toml")
    calibrated = identify(read_flight(folder / "flight.ulg"), base).to_vehicle(base)
    for name, scen, seed in (("tether", tether(seed=2, duration_s=40.0), 2),
                             ("circle", circle(seed=3, duration_s=30.0), 3)):
        res = simulate(scen.config)
        veh = calibrated.replace(tether_anchor_ned_m=scen.anchor_ned_m, source=None)
        write_flight_folder(scen, res, "ulog", SAMPLES / name, seed=seed, vehicle=veh)
    for stale in SAMPLES.glob(".*.tmp"):
        shutil.rmtree(stale, ignore_errors=True)
    print(f"wrote {', '.join(sorted(p.name for p in SAMPLES.iterdir() if p.is_dir()))} in {SAMPLES}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
