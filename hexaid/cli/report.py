"""``hexaid report [LOG|FOLDER] [--loadcell CSV] [--vehicle FILE] [--criteria FILE.toml]
[--clock-offset S] [--drift-ppm P] [--out DIR] [--json PATH|-]``: the acceptance report.

Replays the DOB over the log, aligns the load cell's clock on the tension the measured
acceleration implies, compares the ``dob`` d̂ (and the ``force`` estimate) with Q·d of the
load cell and writes ``report.html``, ``report.json`` and ``junit.xml`` into ``--out``.
The verdict is ``pass``, ``fail`` or ``inconclusive`` (the models behind d̂ were identified
from this log and are unreliable, or the clock alignment cannot be trusted): its reasons
come first, on the console and at the top of the HTML.  Exit 0
when the verdict is pass, 1 when it is fail or inconclusive (the JSON's ``verdict`` and
``pass`` agree), 2 on bad input.  With no LOG it runs on the bundled sample flight ``data/samples/tether``.
"""

from __future__ import annotations

import sys

from hexaid.cli.common import add_json_option, add_vehicle_option, is_quiet

__all__ = ["register", "run", "console_summary"]

DEFAULT_OUT = "hexaid-report"


def register(sub) -> None:
    p = sub.add_parser("report", help="acceptance report: d̂ against the load cell "
                       "(HTML + JSON + JUnit)", description=__doc__)
    p.add_argument("log", metavar="LOG", nargs="?", default=None,
                   help="flight log or flight folder (default: the bundled sample "
                   "data/samples/tether)")
    p.add_argument("--loadcell", metavar="CSV", default=None,
                   help="load-cell CSV (default: loadcell.csv in the flight folder)")
    add_vehicle_option(p)
    p.add_argument("--criteria", metavar="FILE.toml", default=None,
                   help="acceptance thresholds overriding the defaults (docs/report.md)")
    p.add_argument("--clock-offset", type=float, default=None, metavar="S",
                   help="load-cell time minus log time at log time 0 [s] (default: found by "
                   "cross-correlation)")
    p.add_argument("--drift-ppm", type=float, default=None, metavar="P",
                   help="load-cell clock drift [ppm] (default: fitted on long flights, else 0)")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output folder (default ./{DEFAULT_OUT}); replaced atomically")
    add_json_option(p)
    p.set_defaults(func=run)


def _read_inputs(paths, read_flight, read_loadcell, first=None):
    """The log and the load cell, read on two processes; the load cell's error first, as
    when they are read one after the other.  ``first`` (no arguments; its result is
    returned first) is called here before the log is read, while the load cell is read in
    the other process: the report's own imports (about 0.6 s, issue 18), which the second
    core would otherwise wait through before the load cell's read began.  Its exception
    is raised before any reading's."""
    from hexaid.errors import HexaidError
    from hexaid.parallel import run_tasks

    def log():
        before = None if first is None else first()
        try:
            return before, read_flight(paths.log), None
        except HexaidError as exc:
            return before, None, exc

    (before, flight, err), loadcell = run_tasks([log, lambda: read_loadcell(paths.loadcell)])
    if err is not None:
        raise err
    return before, flight, loadcell


def _import_identification_modules() -> None:
    """Import what the identification needs (scipy.signal and scipy.stats, about 0.6 CPU-s),
    in its own process (:class:`hexaid.parallel.Worker`) while this one reads the log."""
    import hexaid.dob.setup  # noqa: F401
    import hexaid.ident.identification  # noqa: F401
    import hexaid.ident.result  # noqa: F401


#: the figures' modules (:func:`hexaid.report.write.import_figure_modules`) in pieces of at most about 0.1 s
#: (matplotlib's own dependencies first), which the worker imports while it waits
#: (:class:`hexaid.parallel.Worker`'s ``idle``): for the log, after the identification's
#: modules, and for the figures' data while this process replays.  Imported after the
#: identification instead, matplotlib (0.45 CPU-s) took a core from the replays, on the
#: report's critical path; imported whole before the log has come, it could keep the
#: identification waiting (issue 18)
FIGURE_IMPORTS = ("pyparsing", "PIL.PngImagePlugin", "matplotlib", "matplotlib.patches",
                  "matplotlib.dviread", "matplotlib.text", "matplotlib.backend_bases",
                  "matplotlib.backends.backend_agg", "matplotlib.axes", "matplotlib.figure",
                  "hexaid.report.figures", "hexaid.report.html")


def _figure_imports() -> list:
    """:data:`FIGURE_IMPORTS`, each an import without arguments."""
    import functools
    import importlib

    return [functools.partial(importlib.import_module, name) for name in FIGURE_IMPORTS]


def _while_identifying(worker) -> None:
    """What this process does while ``worker`` identifies: nothing when ``worker`` is a
    process, which imports the figures' modules while it waits (:data:`FIGURE_IMPORTS`) and draws
    the figures (:func:`hexaid.report.write.early_figures`: this process then never imports
    matplotlib, about 0.4 CPU-s, issue 18); here the figures' imports otherwise."""
    if worker is None or not worker.elsewhere:
        from hexaid.report.write import import_figure_modules

        import_figure_modules()


def _with_numeric_warnings(report):
    """The report with the numeric and library warnings the command caught so far (numpy,
    scipy; :func:`hexaid.cli.common.numeric_warnings`) added to its ``warnings``, so
    report.json, the HTML and the console say what stderr says."""
    import dataclasses

    from hexaid.cli.common import with_caught_warnings

    merged = with_caught_warnings(list(report.warnings))
    return report if len(merged) == len(report.warnings) else dataclasses.replace(report, warnings=merged)


def run(args) -> int:
    from hexaid.cli.common import load_vehicle
    from hexaid.errors import InputError
    from hexaid.io import read_flight, resolve_flight
    from hexaid.io.airframe import require_multirotor
    from hexaid.io.loadcell import read_loadcell
    from hexaid.progress import working

    if args.log is not None:
        log = args.log
    else:
        from hexaid.report.sample import find_sample

        log = find_sample()
    paths = resolve_flight(log, loadcell=args.loadcell, vehicle=args.vehicle)
    if paths.loadcell is None:
        raise InputError("no load cell: pass --loadcell CSV or put loadcell.csv in the flight "
                         "folder", path=paths.log)
    if getattr(args, "mass_kg", None) is not None:
        from hexaid.cli.common import vehicle_or_default

        # the mass is what comparing with a load cell in newtons needs; the models
        # come from the log when no vehicle file gives them
        vehicle = vehicle_or_default(paths.vehicle, args.mass_kg)
    else:
        vehicle = load_vehicle(paths.vehicle, required=True)

    import contextlib

    from hexaid.parallel import Worker

    with contextlib.ExitStack() as stack:
        def criteria_first():
            # hexaid.report (scipy) imported while the other process reads the load cell;
            # then the worker is forked with it: it imports the identification's modules
            # (scipy.signal, scipy.stats) while this one reads the log, when the vehicle
            # file lacks what the report identifies, and the figures' (matplotlib) while
            # it waits, which this process then never imports (issue 18)
            from hexaid.report import load_criteria
            from hexaid.report.build import needs_identification

            criteria = load_criteria(args.criteria)
            first = [_import_identification_modules] if needs_identification(vehicle) else []
            return criteria, stack.enter_context(Worker(first, idle=_figure_imports()))

        (criteria, worker), flight, loadcell = _read_inputs(paths, read_flight, read_loadcell,
                                                            criteria_first)
        from hexaid.report import build_report
        from hexaid.report.write import early_figures, report_json_text, write_report

        require_multirotor(flight)
        drawn = []      # the figures, drawn as their data is known (issue 18)
        with working("hexaid report") as w:
            report = build_report(flight, vehicle, loadcell, criteria,
                                  clock_offset_s=args.clock_offset, drift_ppm=args.drift_ppm,
                                  vehicle_path=paths.vehicle, on_stage=w.set_stage,
                                  while_identifying=lambda: _while_identifying(worker),
                                  worker=worker, on_figures=lambda draft, keys: drawn.append(
                                      early_figures(draft, keys, worker=worker)),
                                  release_log=True)   # read for this report alone
            report = _with_numeric_warnings(report)
            w.set_stage("writing the figures and files")
            out = write_report(report, args.out,
                               drawn=(lambda: {k: v for d in drawn for k, v in d().items()})
                               if drawn else None)
    if args.json is not None:
        if args.json == "-":
            sys.stdout.write(report_json_text(report))
            sys.stdout.flush()
        else:
            from hexaid.io.atomic import atomic_write_text

            atomic_write_text(args.json, report_json_text(report))
    if not is_quiet(args):
        print(console_summary(report, out))
    return 0 if report.passed else 1


def console_summary(report, out) -> str:
    """The console summary: the verdict and its reasons first, then the criteria table."""
    from hexaid.report.criteria import format_value

    al = report.alignment
    lines = [f"verdict: {report.verdict.upper()}"]
    if report.reasons:
        lines.append("  inconclusive because:")
        lines += [f"  - {r}" for r in report.reasons]
    half = al.offset_ci95_half_s
    off = ("not found" if al.clock_offset_s is None else f"{al.clock_offset_s:.4f} s"
           + ("" if half is None else f" ± {half * 1e3:.1f} ms"))
    lines.append(f"clock offset {off}, drift {al.drift_ppm:.1f} ppm ({al.drift_method})")
    if report.dob is not None:
        d = report.dob
        lines.append(f"dob d̂ vs Q·d: RMSE {d.rmse_mps2:.3f} m/s² ({d.rmse_n:.2f} N), correlation "
                     f"{d.correlation:.3f}, gain {d.gain:.3f}, lag {d.lag_s * 1e3:.0f} ms")
    rows = [(r.name, format_value(r.value), r.criterion.describe(),
             "skipped" if r.skipped else ("pass" if r.passed else "FAIL")) for r in report.results]
    w = [max(len(x[k]) for x in rows + [("criterion", "value", "requirement", "result")])
         for k in range(4)]
    for row in [("criterion", "value", "requirement", "result"), *rows]:
        lines.append("  ".join(c.ljust(w[k]) for k, c in enumerate(row)).rstrip())
    lines.append(f"{report.verdict.upper()}: wrote {out}/report.html, report.json, junit.xml")
    return "\n".join(lines)
