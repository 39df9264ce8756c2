"""``hexaid info LOG``: what a log holds (topics, canonical channels, warnings).

JSON (DESIGN.md): ``{"format", "duration_s", "topics": {NAME: {"count", "rate_hz",
"instances"}}, "channels": {CHANNEL: {"source", "count", "rate_hz"}}, "warnings"}``
(:meth:`Flight.summary`, plus the rate check of :func:`hexaid.io.rates.rate_warnings`).
"""

from __future__ import annotations

import sys

from hexaid.cli.common import add_json_option, emit_json, is_quiet

__all__ = ["register", "run", "format_table"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "info", help="list the topics, canonical channels and data-quality warnings of a log",
        description="List every topic/message of a flight log with its count and rate, the "
        "canonical channels hexaid reads from it, and data-quality warnings (dropouts, "
        "truncation, rates too low for delay identification).")
    p.add_argument("log", metavar="LOG", help="flight log (.ulg, .tlog, .bin, .mcap) or folder")
    p.add_argument("--instance", type=int, default=None, metavar="N",
                   help="ULog multi-instance index for multi-instance topics (default 0)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from hexaid.errors import InputError
    from hexaid.io.folder import resolve_flight
    from hexaid.io.rates import rate_warnings
    from hexaid.io.read import read_flight, sniff_format

    log = resolve_flight(args.log).log
    options = {}
    if args.instance is not None:
        if sniff_format(log) != "ulog":
            raise InputError("--instance applies to ULog multi-instance topics only", path=log)
        options["instance"] = args.instance
    flight = read_flight(log, **options)
    summary = flight.summary()
    summary["warnings"] = list(flight.warnings) + rate_warnings(flight)
    emit_json(summary, args.json)
    if not is_quiet(args):
        sys.stdout.write(format_table(summary))
    return 0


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
