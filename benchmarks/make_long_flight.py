"""Generate the 60-minute benchmark flight (ULog and tlog flight folders), cached.

The simulator costs about 0.12 s of CPU per simulated second, so a 60-minute flight
would take about 7 CPU-minutes. Instead, three blocks of ``--base-min`` minutes (default
5) of the ``tether`` scenario (seeds ``seed``, ``seed + 1``, ``seed + 2``: other pull
times and forces), each with the ``ident`` scenario's excitation (doublets and
multisines on roll, pitch and thrust) between its first and second pull, are simulated
at the default high-rate profile (control, IMU, attitude, setpoints and ``dob_status``
at 250 Hz; local position and its setpoints at 50 Hz; hover thrust at 10 Hz) and *tiled
in time* in an irregular order (:func:`tile_order`: each block once, then a seeded
random sequence), so that the pulls are not periodic and the load cell's clock alignment
stays unique: tile ``k`` is shifted by ``k * span`` (``span`` = block samples / 250 Hz),
so the timestamps stay strictly increasing at exactly 4 ms. The state jumps at every
tile boundary (every ``--base-min`` minutes); that is harmless for import benchmarks and
only slightly disturbs identification. The load cell reads the tether tension of the
tiled flight (each tile's own tension law at its local time).

Besides ``ulog`` and ``tlog``, the format ``ulog_minimal`` writes the same flight with
only the topics of a minimal PX4 logging profile (:data:`MINIMAL_TOPICS`: IMU, attitude
and the attitude and position-controller setpoints at 250 / 50 Hz, plus the local
position at 50 Hz, which the report needs for the tether's direction; no trajectory
setpoint, hover thrust or ``dob_status``), since pyulog's parse time depends on the
topic mix.

Output (outside the repository: ``$HEXAID_BENCH_DIR``, default ``/tmp/hexaid-bench``)::

    <root>/long_<minutes>min/ulog/{flight.ulg, loadcell.csv, vehicle.toml, truth.json}
    <root>/long_<minutes>min/ulog_minimal/{flight.ulg, ...}
    <root>/long_<minutes>min/tlog/{flight.tlog, ...}

Usage::

    nice -n 10 python benchmarks/make_long_flight.py [--minutes 60] [--base-min 5] \
        [--formats ulog ulog_minimal tlog]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import numpy as np

__all__ = ["RESULTS", "FLIGHTS", "MINIMAL_TOPICS", "flight_dir", "make_long_flight", "tile_result",
           "tile_results", "tile_order", "main"]

#: benchmark results (JSON, git-ignored)
RESULTS = Path(__file__).resolve().parent / "results"
#: the generated flights (hundreds of MB): kept outside the repository
FLIGHTS = Path(os.environ.get("HEXAID_BENCH_DIR", "/tmp/hexaid-bench"))

#: topics of the ``ulog_minimal`` flight: IMU, attitude, setpoints (a minimal PX4 profile)
#: and the local position (the tether's direction in the report)
MINIMAL_TOPICS = ("sensor_combined", "vehicle_attitude", "vehicle_attitude_setpoint",
                  "vehicle_local_position_setpoint", "vehicle_local_position")


def flight_dir(minutes: float, fmt: str) -> Path:
    """Folder of the cached ``minutes``-long flight in format ``fmt``."""
    return FLIGHTS / f"long_{minutes:g}min" / fmt


def tile_result(res, copies: int):
    """``res`` (a :class:`~hexaid.sim.core.SimResult`) repeated ``copies`` times in time
    (:func:`tile_results` with one block)."""
    return tile_results([res], [0] * copies)


def tile_results(blocks, order):
    """Simulated blocks laid end to end in time, in ``order``.

    Parameters
    ----------
    blocks : sequence of SimResult
        Flights of equal length and rate; their ``t_s`` [s] is uniformly sampled.
    order : sequence of int
        Block index of each tile.

    Returns
    -------
    SimResult
        Time-first arrays concatenated; ``t_s`` of tile ``k`` shifted by ``k * span`` [s],
        ``span = n / control_rate_hz``; the first block's configuration with
        ``duration_s`` scaled.
    """
    res = blocks[0]
    n = res.t_s.size
    if any(b.t_s.size != n for b in blocks):
        raise ValueError("blocks of different lengths")
    span = n / float(res.config.control_rate_hz)
    out = {}
    for f in dataclasses.fields(res):
        v = getattr(res, f.name)
        if f.name == "t_s":
            out[f.name] = np.concatenate([blocks[b].t_s + k * span for k, b in enumerate(order)])
        elif isinstance(v, np.ndarray) and v.shape[:1] == (n,):
            out[f.name] = np.concatenate([getattr(blocks[b], f.name) for b in order], axis=0)
        else:
            out[f.name] = v
    out["config"] = dataclasses.replace(res.config, duration_s=res.config.duration_s * len(order))
    return type(res)(**out)


#: distinct simulated blocks of the long flight
BLOCKS = 3


def tile_order(n_blocks: int, copies: int, seed: int = 0) -> list[int]:
    """Block of each tile: every block once first, then an irregular (seeded) sequence."""
    rng = np.random.default_rng(1000 + seed)
    first = list(range(min(n_blocks, copies)))
    return first + [int(b) for b in rng.integers(0, n_blocks, copies - len(first))]


def _tether_with_ident(seed: int, duration_s: float):
    """The ``tether_ident`` scenario (:func:`hexaid.sim.scenarios.tether_ident`)."""
    from hexaid.sim.scenarios import tether_ident

    return tether_ident(seed=seed, duration_s=duration_s)


def make_long_flight(minutes: float = 60.0, base_min: float = 5.0,
                     formats: tuple[str, ...] = ("ulog", "tlog"), seed: int = 0,
                     force: bool = False) -> dict[str, Path]:
    """Simulate, tile and write the long flight folders (skipped when cached).

    Parameters
    ----------
    minutes : float [min]
        Length of the tiled flight; a multiple of ``base_min``.
    base_min : float [min]
        Simulated span that is tiled.
    formats : tuple of {"ulog", "tlog", "mcap"}
        Flight folders to write.
    seed : int
        Scenario seed.
    force : bool
        Rewrite even when the folder exists.

    Returns
    -------
    dict
        format -> flight folder.
    """
    from hexaid.sim.core import simulate
    from hexaid.sim.folder import write_flight_folder

    copies = int(round(minutes / base_min))
    if abs(copies * base_min - minutes) > 1e-9:
        raise SystemExit(f"--minutes {minutes} is not a multiple of --base-min {base_min}")
    todo = {fmt: flight_dir(minutes, fmt) for fmt in formats}
    if not force:
        todo = {k: v for k, v in todo.items() if not (v / "vehicle.toml").exists()}
    if not todo:
        return {fmt: flight_dir(minutes, fmt) for fmt in formats}
    # a few distinct blocks (other pull times and forces) in an irregular order, so
    # that the load cell's pulls are not periodic (the clock alignment stays unique)
    seeds = [seed + k for k in range(min(BLOCKS, copies))]
    scens = [_tether_with_ident(s, base_min * 60.0) for s in seeds]
    t0 = time.perf_counter()
    blocks = [simulate(sc.config) for sc in scens]
    print(f"simulated {len(blocks)} x {base_min:g} min in {time.perf_counter() - t0:.1f} s")
    span = blocks[0].t_s.size / float(blocks[0].config.control_rate_hz)
    order = tile_order(len(blocks), copies, seed)
    tensions = [sc.tension_n for sc in scens]

    def tension(t, p, v):
        k = min(int(t // span), copies - 1)
        return tensions[order[k]](t - k * span, p, v)

    scen = dataclasses.replace(scens[0], tension_n=tension, extra={
        **scens[0].extra, "benchmark_blocks_seeds": seeds, "benchmark_tile_order": order,
        "benchmark_tile_span_s": span})
    long = tile_results(blocks, order)
    for fmt, out in todo.items():
        t0 = time.perf_counter()
        write_flight_folder(scen, long, "ulog" if fmt == "ulog_minimal" else fmt, out, seed)
        if fmt == "ulog_minimal":
            _keep_topics(out / "flight.ulg", long, seed, MINIMAL_TOPICS)
        log = next(p for p in out.iterdir() if p.stem == "flight")
        print(f"wrote {log} ({log.stat().st_size / 1e6:.0f} MB) in "
              f"{time.perf_counter() - t0:.1f} s")
    return {fmt: flight_dir(minutes, fmt) for fmt in formats}


def _keep_topics(path: Path, res, seed: int, topics: tuple[str, ...]) -> None:
    """Rewrite the ULog ``path`` of ``res`` with only ``topics`` (same params and info)."""
    from hexaid.sim.folder import to_topic_log
    from hexaid.sim.px4_topics import TopicLog
    from hexaid.sim.write_ulog import write_ulog

    log = to_topic_log(res, seed)
    write_ulog(TopicLog({k: v for k, v in log.topics.items() if k in topics}, params=log.params,
                        info=log.info), path)


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--base-min", type=float, default=5.0)
    p.add_argument("--formats", nargs="+", default=["ulog", "ulog_minimal", "tlog"],
                   choices=["ulog", "ulog_minimal", "tlog", "mcap"])
    p.add_argument("--force", action="store_true")
    a = p.parse_args(argv)
    make_long_flight(a.minutes, a.base_min, tuple(a.formats), force=a.force)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
