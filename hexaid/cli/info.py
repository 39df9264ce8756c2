"""``hexaid info LOG``: what a log holds (topics, canonical channels, warnings).

LOG may also be a load-cell ``.csv`` (then its columns, units, rate and ranges are shown),
and a flight folder's ``loadcell.csv`` is summarised under ``"loadcell"``.

JSON (DESIGN.md): ``{"format", "duration_s", "topics": {NAME: {"count", "rate_hz",
"instances"}}, "channels": {CHANNEL: {"source", "count", "rate_hz"}}, "warnings"}``
(:meth:`Flight.summary`, plus the rate check of :func:`hexaid.io.rates.rate_warnings`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from hexaid.cli.common import add_json_option, emit_json, is_quiet
from hexaid.errors import notice

__all__ = ["register", "run", "format_table", "format_loadcell"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "info", help="list the topics, canonical channels and data-quality warnings of a log",
        description="List every topic/message of a flight log with its count and rate, the "
        "canonical channels hexaid reads from it, and data-quality warnings (dropouts, "
        "truncation, rates too low for delay identification).")
    p.add_argument("log", metavar="LOG", help="flight log (.ulg, .tlog, .bin, .mcap) or folder")
    p.add_argument("--instance", type=int, default=None, metavar="N",
                   help="ULog multi-instance index for multi-instance topics (default 0)")
    g = p.add_argument_group("load-cell CSV (LOG may also be a .csv)")
    g.add_argument("--time-col", default=None, help="time column (default: detected)")
    g.add_argument("--force-col", action="append", default=None, metavar="COL",
                   help="tension column, or three times for Fx, Fy, Fz (default: detected)")
    g.add_argument("--time-unit", default=None, help="s, ms, us, ns (default: from the header)")
    g.add_argument("--force-unit", default=None,
                   help="N, kN, kgf, kg, gf, g, lbf (default: from the header)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from hexaid.errors import HexaidError, InputError
    from hexaid.io.folder import resolve_flight
    from hexaid.io.rates import rate_warnings
    from hexaid.io.read import read_flight, sniff_format

    if Path(args.log).suffix.lower() == ".csv" and not Path(args.log).is_dir():
        lc = _read_loadcell(args.log, args)
        summary = lc.summary()
        emit_json(summary, args.json)
        if not is_quiet(args):
            sys.stdout.write(format_loadcell(summary))
        return 0
    paths = resolve_flight(args.log)
    log = paths.log
    options = {}
    if args.instance is not None:
        if sniff_format(log) != "ulog":
            raise InputError("--instance applies to ULog multi-instance topics only", path=log)
        options["instance"] = args.instance
    flight = read_flight(log, **options)
    summary = flight.summary()
    summary["warnings"] = list(flight.warnings) + rate_warnings(flight) + usable_warnings(flight)
    if paths.loadcell is not None and Path(args.log).is_dir():
        try:
            summary["loadcell"] = _read_loadcell(paths.loadcell, args).summary()
        except HexaidError as exc:
            summary["warnings"].append(f"load cell: {exc.one_line()}")
    emit_json(summary, args.json)
    if not is_quiet(args):
        from hexaid.jsonable import to_jsonable

        # the table shows the same rounded figures as the JSON
        sys.stdout.write(format_table(to_jsonable(summary)))
        if "loadcell" in summary:
            sys.stdout.write("\n" + format_loadcell(summary["loadcell"]))
    return 0


def _read_loadcell(path, args):
    from hexaid.io.loadcell import read_loadcell

    force = args.force_col
    return read_loadcell(path, time_col=args.time_col,
                         force_cols=force[0] if force and len(force) == 1 else force,
                         time_unit=args.time_unit, force_unit=args.force_unit)




def usable_warnings(flight) -> list[str]:
    """A warning when the log holds no channel hexaid can use, or not those a replay needs.

    Parameters
    ----------
    flight : Flight

    Returns
    -------
    list of str
        Empty when every channel of :data:`hexaid.dob.setup.REPLAY_CHANNELS` is there.
    """
    from hexaid.dob.setup import REPLAY_CHANNELS

    present = [n for n in flight.channels if flight.has(n) and len(flight.channel(n)) > 0]
    if not present:
        return [notice("no-channel",
                       f"no usable channel: hexaid found none of its signals (IMU, attitude, setpoints, "
                       f"position) in this {flight.format} log's {len(flight.topics)} topics; ident, "
                       "replay and report cannot run on it")]
    lack = [n for n in REPLAY_CHANNELS if n not in present]
    if lack:
        return [notice("replay-channels-missing",
                       f"no {', '.join(lack)} channel: the DOB replay and the report need "
                       f"{', '.join(REPLAY_CHANNELS)}")]
    return []


def format_loadcell(summary: dict) -> str:
    """The load-cell summary as readable text."""
    cols = summary["columns"]
    lines = [f"{summary['path']}  (load cell, {summary['count']} samples, "
             f"{summary['duration_s']:.2f} s, {summary['rate_hz']:.1f} Hz)",
             f"  time: column '{cols['time']}' [{summary['units']['time']}]"]
    force = [v for k, v in cols.items() if k != "time"]
    lines.append(f"  force: column(s) {', '.join(repr(c) for c in force)} "
                 f"[{summary['units']['force']}] -> N")
    for key in ("tension_n", "force_ned_n"):
        if key in summary:
            r = summary[key]
            lines.append(f"  {key}: min {r['min']}, max {r['max']}, mean {r['mean']}")
    lines.append(f"Warnings ({len(summary['warnings'])})")
    lines.extend(f"  - {w}" for w in summary["warnings"])
    return "\n".join(lines) + "\n"


def format_table(summary: dict) -> str:
    """The ``info`` summary as a readable text table."""
    lines = []
    start = summary.get("start_time_utc")
    head = f"{summary.get('path', '')}  ({summary['format']}, {summary['duration_s']:.1f} s"
    lines.append(head + (f", start {start}" if start else "") + ")")
    topics = summary["topics"]
    w = max([len(n) for n in topics] + [5])
    lines.append("")
    lines.append(f"Topics ({len(topics)})")
    lines.append(f"  {'name':<{w}}  {'count':>8}  {'rate [Hz]':>9}  instances")
    for name, t in topics.items():
        inst = t["instances"]
        inst_s = " ".join(f"{k}:{v}" for k, v in inst.items()) if len(inst) > 1 else ""
        lines.append(f"  {name:<{w}}  {t['count']:>8d}  {t['rate_hz']:>9.1f}  {inst_s}")
    chans = summary["channels"]
    lines.append("")
    lines.append(f"Channels ({len(chans)})")
    if chans:
        lines.append(f"  {'name':<13}  {'samples':>8}  {'rate [Hz]':>9}  source")
        for name, c in chans.items():
            lines.append(f"  {name:<13}  {c['count']:>8d}  {c['rate_hz']:>9.1f}  {c['source']}")
    else:
        lines.append("  none")
    warns = summary["warnings"]
    lines.append("")
    lines.append(f"Warnings ({len(warns)})")
    lines.extend(f"  - {w_}" for w_ in warns)
    return "\n".join(lines) + "\n"
