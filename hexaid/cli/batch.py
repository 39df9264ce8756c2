"""``hexaid batch DIR|GLOB [--jobs N] [--dask ADDRESS] [--out DIR] [--criteria FILE.toml]
[--vehicle FILE] [--mass-kg KG] [--html-reports] [--json PATH|-]``: ident, replay and report
for every flight found.

Flights are the logs (``*.ulg``, ``*.tlog``, ``*.bin``, ``*.mcap``) under DIR, or the
matches of GLOB (quote it), each with the ``loadcell.csv`` and ``vehicle.toml`` beside it.
They run in parallel processes (``--jobs N``, default: the CPUs; ``--jobs 1`` runs in this
process) or as tasks on a Dask cluster (``--dask tcp://HOST:8786``; the workers need hexaid
installed and the files at the same paths).  Writes ``summary.csv``, ``summary.html``
(table, trends of T_th, ζ, T_d per vehicle) and ``junit.xml`` into ``--out``, each flight's
``ident.json``, ``report.json``, ``junit.xml`` under ``--out/flights/``.

A flight that cannot be read or processed is a row with its one-line error.  Exit code:
0 when every flight was processed and every report passed, 1 when a report failed or was
inconclusive (and every flight was processed), 2 when a flight could not be processed (some stage has an
error) or nothing was found.
"""

from __future__ import annotations

import sys

from hexaid.cli.common import add_json_option, emit_json, is_quiet

__all__ = ["register", "run", "format_text"]

DEFAULT_OUT = "hexaid-batch"


def register(sub) -> None:
    p = sub.add_parser("batch", help="ident, replay and report over many flights (processes or "
                       "Dask); one summary table", description=__doc__)
    p.add_argument("target", metavar="DIR|GLOB",
                   help="folder searched recursively for logs, or a quoted glob pattern "
                   "(e.g. 'fleet/*/flight.ulg'; ** recurses)")
    p.add_argument("--jobs", "-j", type=int, default=None, metavar="N",
                   help="worker processes (default: the CPUs available; 1: in this process)")
    p.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run on the Dask scheduler at ADDRESS (e.g. tcp://127.0.0.1:8786) "
                   "instead of local processes")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output folder (default ./{DEFAULT_OUT}); files in it are replaced "
                   "atomically, other files are left alone")
    p.add_argument("--criteria", metavar="FILE.toml", default=None,
                   help="acceptance thresholds for every report (as hexaid report --criteria)")
    p.add_argument("--vehicle", metavar="FILE", default=None,
                   help="vehicle file for every flight (default: the vehicle.toml beside each "
                   "log)")
    p.add_argument("--mass-kg", type=float, default=None, metavar="KG",
                   help="vehicle mass for every flight [kg] (default: the vehicle file's)")
    p.add_argument("--html-reports", action="store_true",
                   help="also render each flight's report.html with figures (a few seconds "
                   "per flight)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from hexaid.batch import BatchOptions, discover_flights, run_batch, write_summary
    from hexaid.errors import InputError
    from hexaid.progress import Progress, disabled

    if args.criteria is not None:
        from hexaid.report import load_criteria

        load_criteria(args.criteria)          # a bad criteria file is bad input, once
        args.criteria = str(Path(args.criteria).resolve())
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs} must be at least 1")
    if args.mass_kg is not None and not args.mass_kg > 0:
        raise InputError(f"--mass-kg {args.mass_kg} must be positive")
    vehicle = None
    if args.vehicle is not None:
        from hexaid.io.vehicle import Vehicle

        Vehicle.load(args.vehicle)            # a bad vehicle file is bad input, once
        vehicle = str(Path(args.vehicle).resolve())
    flights = discover_flights(args.target, exclude=[args.out])
    opts = BatchOptions(criteria=args.criteria, html_reports=args.html_reports,
                        vehicle=vehicle, mass_kg=args.mass_kg)
    quiet = is_quiet(args)
    with disabled(quiet):
        bar = Progress("hexaid batch: flights", total=len(flights), delay_s=0.0, counter=True)
        bar.update(0)
        done = [0]

        def tick(_result) -> None:
            done[0] += 1
            bar.update(done[0])

        try:
            result = run_batch(flights, opts, jobs=args.jobs, dask=args.dask, on_result=tick)
        finally:
            bar.close()
    from hexaid.progress import working

    with disabled(quiet), working("hexaid batch") as w:
        w.set_stage(f"writing the summary into {args.out}")
        paths = write_summary(result, args.out)
    out = result.to_dict()
    out["out"] = {k: str(v) for k, v in paths.items()}
    emit_json(out, args.json)
    if not quiet:
        sys.stdout.write(format_text(result, paths))
    return result.exit_code


def format_text(result, paths: dict) -> str:
    """One line per flight, the counts and where the summary is."""
    lines = []
    width = max((len(r.spec.id) for r in result.results), default=6)
    for r in result.results:
        row = r.row
        extra = ""
        if r.status == "error":
            extra = r.error
        elif r.status == "fail":
            extra = f"failed: {row.get('failures')}"
        elif r.status == "inconclusive":
            extra = f"inconclusive: {row.get('verdict_reasons')}"
        lines.append(f"{r.status.upper():<12} {r.spec.id:<{width}}  {extra}".rstrip())
    c = result.counts
    lines.append(f"{len(result.results)} flights ({result.executor}, {result.elapsed_s:.1f} s): "
                 + ", ".join(f"{v} {k}" for k, v in c.items()))
    lines.append(f"wrote {paths['csv']}, {paths['html']}, {paths['junit']}")
    return "\n".join(lines) + "\n"
