"""Run :func:`~hexaid.batch.flight.process_flight` over many flights: in-process, in a
process pool, or on a Dask cluster.

The three give the same :class:`~hexaid.batch.flight.FlightResult` for a flight (the same
function on the same data); only where it runs differs.  A worker process that dies (a
crash in a reader, the memory limit) breaks a process pool: the flights it left unfinished
are run again one at a time, each in a fresh process, so that the one that kills its worker
is named in its row and the others complete.
"""

from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from hexaid.batch.discover import FlightSpec
from hexaid.batch.flight import BatchOptions, FlightResult, empty_row, process_flight, summary_row
from hexaid.errors import InputError

__all__ = ["BatchResult", "run_batch", "default_jobs", "failed_result", "EXIT_CODES"]

#: exit codes of ``hexaid batch``
EXIT_CODES = {"ok": 0, "report failed or inconclusive": 1, "flight not processed": 2}

OnResult = Callable[[FlightResult], None]


def default_jobs() -> int:
    """The number of CPUs this process may use.

    Returns
    -------
    int
        At least 1.
    """
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return max(os.cpu_count() or 1, 1)


def failed_result(spec: FlightSpec, stage: str, message: str) -> FlightResult:
    """A result for a flight whose processing itself failed (e.g. its worker died).

    Parameters
    ----------
    spec : FlightSpec
    stage : str
        Where it failed (``"worker"``).
    message : str
        One line.

    Returns
    -------
    FlightResult
        Status ``"error"``, nothing computed.
    """
    res = FlightResult(spec=spec, status="error", errors={stage: message}, row=empty_row(spec))
    return FlightResult(spec=spec, status="error", errors=res.errors, row=summary_row(res))


@dataclass(frozen=True)
class BatchResult:
    """The results of a batch, in the order of the flights given.

    Attributes
    ----------
    results : tuple of FlightResult
    executor : str
        Where the flights ran (``"in-process"``, ``"processes (N)"``, ``"dask (ADDRESS)"``).
    elapsed_s : float [s]
    """

    results: tuple[FlightResult, ...]
    executor: str
    elapsed_s: float

    @property
    def counts(self) -> dict[str, int]:
        """Number of flights per status (``pass``, ``fail``, ``inconclusive``, ``ok``,
        ``error``)."""
        out = {"pass": 0, "fail": 0, "inconclusive": 0, "ok": 0, "error": 0}
        for r in self.results:
            out[r.status] = out.get(r.status, 0) + 1
        return out

    @property
    def exit_code(self) -> int:
        """2 when a flight could not be processed (any stage error), else 1 when a report
        failed or was inconclusive, else 0."""
        c = self.counts
        if c["error"]:
            return 2
        if c["fail"] or c["inconclusive"]:
            return 1
        return 0

    def to_pandas(self):
        """The summary table (:func:`hexaid.batch.table.summary_table`)."""
        from hexaid.batch.table import summary_table

        return summary_table(self.results)

    def to_dict(self) -> dict[str, Any]:
        """Counts, exit code and one dict per flight (the summary row), JSON-ready."""
        return {"flights": len(self.results), "counts": self.counts,
                "exit_code": self.exit_code, "executor": self.executor,
                "elapsed_s": self.elapsed_s,
                "results": [dict(r.row, warnings=list(r.warnings)) for r in self.results]}


def run_batch(flights: Sequence[FlightSpec], options: BatchOptions | None = None, *,
              jobs: int | None = None, dask: Any = None,
              on_result: OnResult | None = None,
              process: Callable[[FlightSpec, BatchOptions], FlightResult] = process_flight
              ) -> BatchResult:
    """Process every flight; a bad flight is a result with its error, never an exception.

    Parameters
    ----------
    flights : sequence of FlightSpec
        From :func:`hexaid.batch.discover.discover_flights`.
    options : BatchOptions, optional
    jobs : int, optional
        Worker processes (default: the CPUs available); 1 runs in this process.
        Ignored with ``dask``.
    dask : str or dask.distributed.Client, optional
        A scheduler address (``"tcp://host:8786"``) or a connected client: run the flights
        as Dask tasks (the workers need hexaid installed and the files at the same paths;
        one thread per worker: a flight's warnings are collected per process).
    on_result : callable, optional
        Called in this process with each :class:`FlightResult` as it completes (progress).
    process : callable, optional
        ``(spec, options) -> FlightResult`` run for each flight, default
        :func:`process_flight`; an importable top-level function (it is pickled to the
        workers).

    Returns
    -------
    BatchResult

    Raises
    ------
    InputError
        ``jobs`` is below 1, Dask is not installed, or the scheduler cannot be reached.
    """
    opts = options or BatchOptions()
    t0 = time.monotonic()
    got: dict[int, FlightResult] = {}

    def done(r: FlightResult) -> None:
        got[r.spec.index] = r
        if on_result is not None:
            on_result(r)

    specs = list(flights)
    if dask is not None:
        executor = _run_dask(specs, opts, dask, done, process)
    else:
        n = default_jobs() if jobs is None else int(jobs)
        if n < 1:
            raise InputError(f"--jobs {n} must be at least 1")
        n = min(n, max(len(specs), 1))
        if n == 1:
            for s in specs:
                done(process(s, opts))
            executor = "in-process"
        else:
            _run_pool(specs, opts, n, done, process)
            executor = f"processes ({n})"
    results = tuple(got[s.index] for s in specs)
    return BatchResult(results=results, executor=executor, elapsed_s=time.monotonic() - t0)


def _run_pool(specs: list[FlightSpec], opts: BatchOptions, n: int, done: OnResult,
              process) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # spawn: workers start clean (no inherited threads or locks), the same on every OS
    ctx = multiprocessing.get_context("spawn")
    retry: list[FlightSpec] = []
    ex = ProcessPoolExecutor(max_workers=n, mp_context=ctx)
    try:
        futs = {ex.submit(process, s, opts): s for s in specs}
        for fut in as_completed(futs):
            s = futs[fut]
            try:
                r = fut.result()
            except BrokenProcessPool:
                retry.append(s)
                continue
            except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be pickled
                from hexaid.batch.flight import one_line_error

                r = failed_result(s, "worker", one_line_error(exc))
            done(r)
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
    for s in sorted(retry, key=lambda x: x.index):
        # one process per flight: a flight that kills its worker is named, the rest complete
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as one:
            try:
                r = one.submit(process, s, opts).result()
            except BrokenProcessPool:
                r = failed_result(s, "worker", "the worker process died while processing this "
                                  "flight (a crash or the memory limit)")
        done(r)


def _run_dask(specs: list[FlightSpec], opts: BatchOptions, dask: Any, done: OnResult,
              process) -> str:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise InputError("--dask needs dask.distributed: pip install 'hexaid[dask]'") from None
    from hexaid.batch.flight import one_line_error

    own = isinstance(dask, str)
    if own:
        try:
            client = Client(dask, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"cannot connect to the Dask scheduler at {dask} "
                             f"({one_line_error(exc)})") from None
    else:
        client = dask
    address = getattr(client, "scheduler", None)
    address = getattr(address, "address", None) or str(dask)
    token = uuid.uuid4().hex[:8]
    try:
        futs = {}
        for s in specs:
            f = client.submit(process, s, opts, pure=False,
                              key=f"hexaid-batch-{token}-{s.index}")
            futs[f.key] = (f, s)
        for fut in as_completed([f for f, _ in futs.values()]):
            s = futs[fut.key][1]
            try:
                r = fut.result()
            except Exception as exc:  # noqa: BLE001 - a killed worker, a lost task
                r = failed_result(s, "worker", f"the Dask task failed ({one_line_error(exc)})")
            done(r)
            fut.release()
    finally:
        if own:
            client.close()
    return f"dask ({address})"
