"""hexaid.batch: identification, replay and acceptance report over a fleet of flight logs.

:func:`discover_flights` finds the flights of a folder or glob; :func:`run_batch` runs
:func:`process_flight` on each, in this process, in a process pool or on a Dask cluster,
and returns a :class:`BatchResult` whose rows equal the single commands' numbers;
:func:`summary_table`, :func:`trends`, :func:`plot_trends` and :func:`write_summary` make
the summary across flights (CSV, HTML, JUnit XML).  A flight that cannot be read or
processed is a row with its one-line error, never the end of the batch.

Examples
--------
>>> from hexaid.batch import discover_flights, run_batch, write_summary  # doctest: +SKIP
>>> res = run_batch(discover_flights("fleet/"), jobs=2)                  # doctest: +SKIP
>>> res.to_pandas()[["flight", "status", "T_th_s", "T_d_roll_s"]]       # doctest: +SKIP
>>> write_summary(res, "batch-out")                                      # doctest: +SKIP
"""

from hexaid.batch.discover import FlightSpec, discover_flights, has_glob
from hexaid.batch.flight import (
    STATUSES,
    BatchOptions,
    FlightResult,
    d_hat_rms,
    ident_values,
    one_line_error,
    process_flight,
    report_values,
    tau_values,
)
from hexaid.batch.runner import EXIT_CODES, BatchResult, default_jobs, run_batch
from hexaid.batch.summary import (
    MIN_FIT_PERCENT,
    TREND_COLUMNS,
    fleet_junit_xml,
    plot_trends,
    render_html,
    trends,
    write_summary,
)
from hexaid.batch.table import COLUMNS, summary_table

__all__ = [
    "FlightSpec", "discover_flights", "has_glob",
    "STATUSES", "BatchOptions", "FlightResult", "process_flight", "one_line_error",
    "ident_values", "tau_values", "d_hat_rms", "report_values",
    "EXIT_CODES", "BatchResult", "default_jobs", "run_batch",
    "COLUMNS", "TREND_COLUMNS", "MIN_FIT_PERCENT", "summary_table", "trends", "plot_trends", "render_html",
    "fleet_junit_xml", "write_summary",
]
