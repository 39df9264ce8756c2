"""Time ``hexaid.ident.identify`` on a 30-minute simulated flight (run by hand).

    python benchmarks/bench_ident.py [--minutes 30] [--cache DIR]

The flight (the ``ident`` scenario, 250 Hz logs, physics at the control rate to keep the
simulation to a few minutes) is simulated once and cached as a ULog flight folder; the
script then prints the time of a cold ``import hexaid.ident`` (in a fresh interpreter),
of reading the log, of ``identify`` and the ratio of the identification to the import.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def import_time_s(repeats: int = 3) -> float:
    """Best wall time [s] of ``import hexaid.ident`` in a fresh interpreter."""
    code = "import time; t = time.perf_counter(); import hexaid.ident; print(time.perf_counter() - t)"
    best = float("inf")
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        best = min(best, float(out.stdout.strip()))
    return best


def flight_folder(minutes: float, cache: Path) -> Path:
    """The cached flight folder, simulating it when absent."""
    folder = cache / f"ident_{minutes:g}min"
    if (folder / "flight.ulg").exists():
        return folder
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder
    from hexaid.sim.scenarios import ident

    t = time.perf_counter()
    scen = ident(seed=0, duration_s=60.0 * minutes, physics_rate_hz=250.0)
    res = simulate(scen.config)
    write_flight_folder(scen, res, "ulog", folder, 0)
    print(f"simulated {minutes:g} min in {time.perf_counter() - t:.1f} s -> {folder}")
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "hexaid-bench")
    args = ap.parse_args(argv)
    folder = flight_folder(args.minutes, args.cache)
    t_import = import_time_s()

    from hexaid.ident import identify
    from hexaid.io import Vehicle, read_flight

    t = time.perf_counter()
    flight = read_flight(folder / "flight.ulg")
    t_read = time.perf_counter() - t
    vehicle = Vehicle.load(folder / "vehicle.toml")
    t = time.perf_counter()
    res = identify(flight, vehicle)
    t_ident = time.perf_counter() - t
    n = sum(len(c) for c in flight.channels.values())
    print(f"flight: {flight.duration_s / 60:.1f} min, {n} samples over {len(flight.channels)} channels")
    print(f"import hexaid.ident (cold): {t_import:.3f} s")
    print(f"read_flight:                {t_read:.2f} s")
    print(f"identify:                   {t_ident:.2f} s   ({t_ident / t_import:.1f} x the import time)")
    th = res.thrust
    print(f"  K = {th.K:.3f} N, T_th = {th.T_th_s * 1e3:.2f} ms, zeta = {th.zeta:.4f}; "
          + ", ".join(f"T_d[{k}] = {c.T_d_s * 1e3:.2f} ms" for k, c in res.channels.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
