"""Independent stages on several cores: :func:`run_tasks` (forked children, results by pipe).

The report's stages that do not depend on each other (the ``dob`` and ``force`` replays,
the load cell beside the log, the figures) run in forked child processes while this
process runs the first one.  A forked child starts with this process's memory (no inputs
are copied or pickled) and runs the same code on the same data, so its result is the one
this process would compute, bit for bit; only the result comes back (pickled through a
pipe).  Threads would not help there: the stages are Python-heavy and hold the GIL.

Whole-array numpy work (the replay's resampling and FFTs over an hour's 900 000 samples)
releases the GIL in its loops: :func:`in_thread` runs such a task in a thread beside this
one, on the same arrays (nothing copied), with the same result as the serial call.

Where ``fork`` is unavailable (not Linux), with ``jobs=1``, or with ``HEXAID_JOBS=1`` in
the environment, the tasks run one after the other here.  A child that fails in any way
(an exception, a result that cannot be pickled, a crash) is not trusted: its task is run
again here, so the caller sees the serial behaviour (the same result or the same
exception).
"""

from __future__ import annotations

import os
import pickle
import sys
import warnings
from typing import Any, Callable, Sequence

__all__ = ["by_rows", "default_jobs", "in_child", "in_thread", "reuse_freed_memory", "run_tasks",
           "single_threaded_blas"]


#: the variables that set the BLAS libraries' threads (one set by the user is left alone)
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS")


def single_threaded_blas() -> bool:
    """Make numpy's and scipy's BLAS (OpenBLAS) run on one thread, in this process and
    the processes it starts, unless the user chose a number (:data:`BLAS_THREAD_VARS`) or
    numpy is imported already (the setting is read when the library loads); returns
    whether it did.

    hexaid uses the cores by processes (:func:`run_tasks`); its linear algebra is on long
    thin arrays (dot products of 10⁵-10⁶ samples, n × 5 Jacobians), which OpenBLAS splits
    over threads that cost far more to start and wait for than the work: on the 2-core
    benchmark machine ``r @ r`` of 76 000 samples took 7.7 ms of CPU on its threads
    against 0.025 ms on one, and the identification of the 60-minute benchmark flight 10.5
    against 3.4 CPU-s.  The command line calls it first (:func:`hexaid.cli.main`).
    """
    if "numpy" in sys.modules or any(os.environ.get(v) for v in BLAS_THREAD_VARS):
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    return True


#: the environment variables of glibc's malloc settings (one set by the user is left alone)
MALLOC_VARS = ("GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_",
               "MALLOC_MMAP_MAX_")
#: ``mallopt`` parameters (glibc's malloc.h) and the values :func:`reuse_freed_memory` sets:
#: blocks up to 32 MiB (glibc's largest mmap threshold) from the heap, which keeps up to 1 GiB
#: of freed memory
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES, _TRIM_THRESHOLD_BYTES = 32 << 20, 1 << 30


def reuse_freed_memory() -> bool:
    """Make glibc's malloc keep freed blocks for reuse instead of returning them to the
    system, unless the user set its variables (:data:`MALLOC_VARS`); returns whether it did
    (False off glibc).

    By default glibc gives each block of more than 128 KiB its own fresh ``mmap`` and
    returns it on ``free`` (raising that threshold only as large blocks are freed): every
    new array of an hour's flight (900 000 samples, 7 MB a column) then costs one page fault
    per 4 KiB page touched, and the report's arrays are made and freed many times over.
    Blocks up to 32 MiB from the heap, kept after ``free``, are reused without faults: on
    the 60-minute benchmark flight the serial report's page faults fell from 302 000 to
    159 000 and its system time from 2.0 to 0.9 CPU-s.  The results are the same (only
    where the memory comes from changes).  The command line calls it first
    (:func:`hexaid.cli.main`).
    """
    if not sys.platform.startswith("linux") or any(os.environ.get(v) for v in MALLOC_VARS):
        return False
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES))


def default_jobs() -> int:
    """Processes to use: ``HEXAID_JOBS`` if set; 1 inside a worker process of a pool
    (``hexaid batch`` already runs a flight per core); else the cores this process may run
    on."""
    env = os.environ.get("HEXAID_JOBS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    # a process that multiprocessing started has it imported (a fork inherits it, a spawned
    # child's bootstrap imports it): no need to import it (6 ms) to ask
    mp = sys.modules.get("multiprocessing")
    if mp is not None and mp.parent_process() is not None:
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _can_fork() -> bool:
    return sys.platform.startswith("linux") and hasattr(os, "fork")


def in_thread(task: Callable[[], Any], jobs: int | None = None) -> Callable[[], Any]:
    """Start ``task()`` in a thread; returns a callable that waits for it and returns its
    result (or raises its exception).

    For whole-array numpy work, which releases the GIL in its loops (module docstring):
    the task must not depend on what this thread does meanwhile, and should issue no
    warnings (their filters are the process's).  With ``jobs`` (default
    :func:`default_jobs`) 1 the task runs here at once, and the callable returns its result.
    """
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    box: list = []

    def run() -> None:
        try:
            box.append((True, task()))
        except BaseException as exc:        # noqa: BLE001 - raised by the caller's wait
            box.append((False, exc))

    if jobs <= 1:
        run()
        thread = None
    else:
        import threading

        thread = threading.Thread(target=run, name="hexaid-array-task", daemon=True)
        thread.start()

    def wait() -> Any:
        if thread is not None:
            thread.join()
        ok, value = box[0]
        if not ok:
            raise value
        return value

    return wait


def in_two_halves(items: Sequence[Any], work: Callable[[Any], Any], jobs: int | None = None,
                  each: Callable[[Any], None] | None = None) -> list[Any]:
    """``[work(x) for x in items]``, the second half of ``items`` in a thread
    (:func:`in_thread`) while this one works through the first.

    Each item's work must be independent of the others' (whole-array numpy work on
    disjoint slices): the list is then the serial one, in order.  ``each(x)`` is called
    after each item done here (a progress bar).  When this half fails, the thread is waited
    for before the failure is passed on, so that it never outlives the caller's resources
    (a file's memory map).
    """
    half = (len(items) + 1) // 2
    wait = in_thread(lambda: [work(x) for x in items[half:]], jobs)
    first = []
    try:
        for x in items[:half]:
            first.append(work(x))
            if each is not None:
                each(x)
    except BaseException:
        try:
            wait()
        except BaseException:       # noqa: BLE001 - this half's failure is the one raised
            pass
        raise
    return first + wait()


def in_child(task: Callable[[], Any], jobs: int | None = None) -> Callable[[], Any]:
    """Start ``task()`` in a forked child; returns a callable that waits for it and returns
    its result (or raises its exception).

    :func:`run_tasks` for one task that may run while this process goes on with other work
    (the report draws figures that need only the series while the metrics and τ are
    computed here).  The task must not depend on what this process does meanwhile.  As in
    :func:`run_tasks`, a child that fails in any way is not trusted: the task is run again
    here when waited for, and the task's warnings are issued here when it is waited for.
    With ``jobs`` (default :func:`default_jobs`) 1, or without ``fork``, the task runs here
    at once and the callable returns its result.
    """
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    if jobs <= 1 or not _can_fork():
        box: list = [None]
        recorded = _run_recorded(task, box, 0)

        def done() -> Any:
            _issue(recorded)
            return box[0]

        return done
    child = _spawn(task)

    def wait() -> Any:
        ok, value = _collect(child)
        return value if ok else task()

    return wait


def by_rows(fn: Callable[..., Any], *rows: Any, jobs: int | None = None,
            block: int = 65_536) -> Any:
    """``fn(*rows)`` of row-wise array work, in blocks of rows, the second half's blocks in
    a thread.

    ``fn`` must compute each row of its result (axis 0) from the same row of each of
    ``rows`` alone (elementwise numpy work): the blocks' results joined are then
    ``fn(*rows)`` bit for bit.  Blocks of some 65 000 rows keep a long chain of elementwise
    operations in the cache (3-5x faster than on whole 900 000-sample arrays); with one
    job (:func:`default_jobs`) every block runs here.
    """
    n = len(rows[0])
    if n <= block:
        return fn(*rows)
    import numpy as np

    return np.concatenate(in_two_halves(range(0, n, block),
                                        lambda a: fn(*(r[a:a + block] for r in rows)), jobs))


def run_tasks(tasks: Sequence[Callable[[], Any]], jobs: int | None = None,
              here: int = 0) -> list[Any]:
    """Call every task and return their results in order.

    Parameters
    ----------
    tasks : sequence of callables without arguments
        Independent of each other (none may need another's side effects).  The task
        ``here`` runs in this process, the others in forked children, at most ``jobs - 1``
        at a time.
    jobs : int, optional
        Processes at once, this one included (default :func:`default_jobs`).
    here : int
        The task this process runs (default the first): a short one whose process then
        stays free for other work (the report imports its figure modules there), or one
        whose side effects in this process are wanted.

    Returns
    -------
    list
        ``[task() for task in tasks]``; an exception of a task is raised here as the
        serial loop would raise it, and the tasks' warnings are issued here in the serial
        loop's order.
    """
    tasks = list(tasks)
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    if not 0 <= here < max(len(tasks), 1):
        raise ValueError(f"here={here} is not the index of a task (of {len(tasks)})")
    if len(tasks) <= 1 or jobs <= 1 or not _can_fork():
        return [t() for t in tasks]
    results: list[Any] = [None] * len(tasks)
    rest = [i for i in range(len(tasks)) if i != here]
    mine: tuple | None = None       # (warnings, exception) of task ``here`` not yet issued
    first = True
    while rest:
        batch, rest = rest[:jobs - 1], rest[jobs - 1:]
        children = [_spawn(tasks[i]) for i in batch]
        if first:
            first = False
            if here == 0:
                try:
                    results[0] = tasks[0]()  # this process's share, while the children run
                except BaseException:
                    for child in children:
                        _kill(child)
                    raise
            else:
                mine = _run_recorded(tasks[here], results, here)
        for n, (i, child) in enumerate(zip(batch, children)):
            if mine is not None and i > here:
                if mine[1] is not None:     # the serial loop stops at task ``here``
                    for later in children[n:]:
                        _kill(later)
                _issue(mine)
                mine = None
            ok, value = _collect(child)
            results[i] = value if ok else tasks[i]()
        if mine is not None and not rest:
            _issue(mine)
            mine = None
    return results


def _run_recorded(task: Callable[[], Any], results: list, i: int) -> tuple:
    """Run ``task`` here into ``results[i]`` with its warnings recorded (issued later, in
    the serial order, by :func:`_issue`): ``(warnings, exception or None)``."""
    exc = None
    with warnings.catch_warnings(record=True) as caught:   # the filters stay (as in a child)
        try:
            results[i] = task()
        except BaseException as e:          # noqa: BLE001 - raised in the serial order
            exc = e
    return [(str(w.message), w.category, w.filename, w.lineno) for w in caught], exc


def _issue(recorded: tuple) -> None:
    """Issue the warnings :func:`_run_recorded` recorded, then raise its exception."""
    found, exc = recorded
    for message, category, filename, lineno in found:
        warnings.warn_explicit(message, category, filename, lineno)
    if exc is not None:
        raise exc


def _spawn(task: Callable[[], Any]) -> tuple[int, int] | None:
    """Fork a child that runs ``task`` and writes ``pickle((True, result, warnings))`` to a
    pipe (``warnings``: the task's ``(message, category, filename, lineno)``)."""
    sys.stdout.flush()
    sys.stderr.flush()
    r, w = os.pipe()
    try:
        pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        return None
    if pid == 0:                          # the child: never returns
        code = 1
        try:
            os.close(r)
            from hexaid.progress import disabled

            with disabled(), warnings.catch_warnings(record=True) as caught:
                # one progress bar (the parent's); the task's warnings go back to the
                # parent, which re-issues them: the same warnings as the serial run
                result = task()
            found = [(str(w.message), w.category, w.filename, w.lineno) for w in caught]
            # pickled straight into the pipe: the arrays' bytes are written from their own
            # memory (protocol 5), not first copied into one bytes object (issue 18)
            with os.fdopen(w, "wb") as fh:
                pickle.dump((True, result, found), fh, protocol=pickle.HIGHEST_PROTOCOL)
            code = 0
        except BaseException:             # noqa: BLE001 - the parent re-runs the task
            pass
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def _kill(child: tuple[int, int] | None) -> None:
    """Stop a child whose result is no longer wanted, and reap it."""
    if child is None:
        return
    pid, r = child
    import signal

    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:
        pass
    os.close(r)
    os.waitpid(pid, 0)


def _collect(child: tuple[int, int] | None) -> tuple[bool, Any]:
    """The child's result, or ``(False, None)`` when it did not deliver one; the warnings
    the child's task issued are issued again here, in their order."""
    if child is None:
        return False, None
    pid, r = child
    with os.fdopen(r, "rb") as fh:
        # unpickled as it arrives: each array read once, into its own memory (issue 18)
        try:
            ok, value, found = pickle.load(fh)
            loaded = True
        except Exception:                 # noqa: BLE001 - a child that failed, half-written
            loaded = False
        while fh.read(1 << 22):           # the rest (none after a whole pickle): the child
            pass                          # may be blocked writing it
    _, status = os.waitpid(pid, 0)
    if not (loaded and os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0):
        return False, None
    for message, category, filename, lineno in found:
        warnings.warn_explicit(message, category, filename, lineno)
    return bool(ok), value
