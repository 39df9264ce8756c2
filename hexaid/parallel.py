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
import weakref
from typing import Any, Callable, Sequence

__all__ = ["Earlier", "Pending", "Worker", "beside", "by_rows", "default_jobs", "deferred", "in_child",
           "in_thread", "reuse_freed_memory", "run_tasks", "single_threaded_blas"]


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
        return deferred(task)
    child = _spawn(task)

    def wait() -> Any:
        unwaited.detach()
        ok, value = _collect(child)
        return value if ok else task()

    # never waited for (the caller raised first, or dropped it): stopped and reaped when
    # ``wait`` goes, not left blocked on its pipe for the life of a notebook's process
    unwaited = weakref.finalize(wait, _kill_own, child, os.getpid())
    return wait


def _kill_own(child: tuple[int, int] | None, parent: int) -> None:
    """:func:`_kill` of ``child`` when called in the ``parent`` that forked it (a process
    forked from that one since holds the same finalizer, but the child is not its own)."""
    if os.getpid() == parent:
        _kill(child)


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


class Earlier:
    """The result of a :class:`Worker`'s earlier task (submitted with ``keep``), or an object
    given to :meth:`Worker.keep`, as an argument of a later task: in the worker that task
    gets the worker's own copy (nothing is sent again), here (without a worker, or when the
    task is run again here) the value here.

    Parameters
    ----------
    task : int
        The number of the earlier task in its worker.
    """

    __slots__ = ("task",)

    def __init__(self, task: int):
        self.task = task

    def __reduce__(self):
        return Earlier, (self.task,)


class Pending:
    """A task given to a :class:`Worker`: calling it waits for the task's result and returns
    it (or raises its exception); :attr:`earlier` is that result as an argument of later
    tasks (an :class:`Earlier`; None unless the task was submitted with ``keep``);
    :meth:`ready` says whether calling it would wait."""

    __slots__ = ("_wait", "earlier", "_ready")

    def __init__(self, wait: Callable[[], Any], earlier: Earlier | None = None,
                 ready: Callable[[], bool] | None = None):
        self._wait, self.earlier, self._ready = wait, earlier, ready

    def __call__(self) -> Any:
        return self._wait()

    def ready(self) -> bool:
        """Whether calling it now would not wait for the worker: its result (or the news
        that it will not come, and the task runs here) has arrived, or there is no worker."""
        return self._ready is None or self._ready()


class Worker:
    """One forked process beside this one that runs tasks in the order they are given.

    Unlike :func:`in_child`, which forks when a task is ready, a worker is forked early
    (before the inputs are read) and kept: it can spend this process's slow start (the log's
    read) on what its tasks will need (reading the load cell, importing scipy and
    matplotlib), and its imports are paid once for all its tasks (issue 18).

    Parameters
    ----------
    first : sequence of callables without arguments
        Run in the worker at once, in order, from the memory it was forked with (closures
        are fine: nothing is pickled).
    jobs : int, optional
        With 1 (default :func:`default_jobs`), or without ``fork``, there is no worker: each
        task runs here when it is given, and its result (or exception, and its warnings) is
        given by its wait.
    idle : sequence of callables without arguments
        Work for the worker's idle time, after ``first`` (imports its later tasks would
        otherwise make): the pieces run in order, each only when no task is waiting, so a
        task waits at most for the piece under way; their results and exceptions are
        dropped.  Not run without a worker.

    Notes
    -----
    :meth:`submit` sends a task and its arguments to the worker pickled (their large arrays
    through shared memory), by a thread here (this process does not wait for the worker to
    read them); the results come back pickled and are read by another thread here as they
    arrive.  A task runs on the same
    data in the worker as here (the arrays' copies hold the same values), so its result is
    the one this process would compute.  As in :func:`run_tasks`, a task the worker did not
    complete in any way (an exception, a result or argument that cannot be pickled, a
    crash) is not trusted: it is run again here when waited for, so the caller sees the
    serial behaviour.  The task's warnings are issued here when it is waited for, and the
    worker shows no progress bar.  A task may take the result of an earlier one
    (:class:`Earlier`) without that result coming back and going out again: the worker
    keeps it (the identification's vehicle for the replays after it, issue 18).  Use it as
    a context manager: on leaving, the worker is told to end (stopped at once after an
    exception) and the threads are joined.
    """

    def __init__(self, first: Sequence[Callable[[], Any]] = (), jobs: int | None = None,
                 idle: Sequence[Callable[[], Any]] = ()):
        jobs = default_jobs() if jobs is None else max(1, int(jobs))
        self._serial = jobs <= 1 or not _can_fork()
        self._closed = False
        self._tasks: list[Callable[[], Any]] = list(first)  # by number, to run here on failure
        self._local: set[int] = set()       # tasks whose value here is an object kept (keep)
        self._got: dict[int, Any] = {}      # the results waited for, by task
        self._ran: dict[int, tuple] = {}    # without a worker: (result box, recorded) by task
        #: the tasks run again here because the worker did not complete them
        self.reruns = 0
        self.first: list[Callable[[], Any]] = []
        if self._serial:
            self.first = [deferred(t) for t in first]
            return
        import queue
        import threading

        self._results: dict[int, tuple] = {}
        self._shared: dict[int, tuple] = {}     # task -> (fd, layout) of its arrays
        self._done = threading.Condition()
        self._ended = False                   # the worker will deliver nothing more
        self._outbox: queue.SimpleQueue = queue.SimpleQueue()
        self._sent = len(first)                 # the tasks the worker will answer ...
        self._received = 0                      # ... and the answers read
        self._pid = self._fork(list(first), list(idle))
        self.first = [self._waiter(i) for i in range(len(first))]
        if self._pid is None:
            self._ended = True
            return
        self._reader = threading.Thread(target=self._read, name="hexaid-worker-read", daemon=True)
        self._writer = threading.Thread(target=self._write, name="hexaid-worker-send", daemon=True)
        self._reader.start()
        self._writer.start()

    # ------------------------------------------------------------------ this process
    @property
    def elsewhere(self) -> bool:
        """Whether the tasks run in another process (False: each runs here when given)."""
        return not self._serial and self._pid is not None

    def submit(self, fn: Callable[..., Any], *args: Any, keep: bool = False) -> Pending:
        """Run ``fn(*args)`` in the worker (after the tasks given before); returns a
        :class:`Pending` that waits for its result and returns it (or raises its exception).

        ``fn`` must be picklable (a module's function, not a closure), as must ``args``
        and the result; otherwise the task runs here when waited for (a function or
        arguments that cannot be pickled are not sent: the worker goes on with the others).
        The large arrays of ``args`` are written here into shared memory at once
        (:func:`_to_shared`; 0.1 s for an hour's flight, without the GIL), which the worker
        maps as soon as it reads the task.  An :class:`Earlier` among ``args`` is the
        result of that earlier task (or the object kept, :meth:`keep`): the worker's copy
        there, the value here (the earlier task's wait, which issues its warnings if it was
        not waited for yet) when the task runs here.  With ``keep`` the worker keeps the
        result (until it ends) for later tasks: the Pending's ``earlier``.
        """
        i = len(self._tasks)
        self._tasks.append(lambda: fn(*self._here(args)))
        if self._serial:
            box: list = [None]
            self._ran[i] = (box, _run_recorded(self._tasks[i], box, 0))
        else:
            self._post(i, fn, args, keep, True)
        return Pending(self._waiter(i), Earlier(i) if keep else None,
                       None if self._serial else lambda: self._arrived(i))

    def _arrived(self, i: int) -> bool:
        """Whether task ``i``'s wait would return without waiting for the worker."""
        with self._done:
            return i in self._got or i in self._results or self._ended

    def keep(self, obj: Any) -> Earlier:
        """Send ``obj`` to the worker, which keeps it (until it ends) for later tasks: returns
        it as their argument (:class:`Earlier`).  Its large arrays go through shared memory
        once (:meth:`submit`), however many tasks take it."""
        i = len(self._tasks)
        self._tasks.append(lambda: obj)
        self._local.add(i)
        if not self._serial:
            self._post(i, _same, (obj,), True, False)
        return Earlier(i)

    def _post(self, i: int, fn: Callable[..., Any], args: tuple, keep: bool, reply: bool) -> None:
        """Task ``i`` to the worker (by the sender thread), its large arrays in shared memory;
        one that cannot be pickled is marked as failed (it runs here when waited for)."""
        if self._pid is None:
            return
        try:
            shared, blob = _to_shared((fn, args))
        except Exception:       # noqa: BLE001 - a closure, an open file: run here when waited for
            with self._done:
                self._results[i] = (False, None, [])
            return
        fd, layout = shared or (None, None)
        with self._done:
            if shared is not None:
                self._shared[i] = shared
            self._sent += 1
        self._outbox.put((i, os.getpid(), fd, layout, blob, keep, reply))

    def _here(self, args: tuple) -> tuple:
        """``args`` with each :class:`Earlier` replaced by its value here."""
        return tuple(self._value(a.task) if isinstance(a, Earlier) else a for a in args)

    def _value(self, i: int) -> Any:
        """The value here of task ``i`` as a later task's argument: the object kept, the
        result of the task run here without a worker (its warnings left to its own wait),
        else its wait."""
        if i in self._local:
            return self._tasks[i]()
        if self._serial:
            box, (_found, exc) = self._ran[i]
            if exc is not None:
                raise exc
            return box[0]
        return self._waiter(i)()

    def _waiter(self, i: int) -> Callable[[], Any]:
        """The wait for task ``i``: its result (a second wait gives the same), its warnings
        issued at the first."""
        def wait() -> Any:
            if i in self._got:
                return self._got[i]
            if self._serial:
                box, recorded = self._ran[i]
                self._ran[i] = (box, ([], recorded[1]))     # the warnings issued once
                _issue(recorded)
                value = box[0]
            else:
                value = self._delivered(i)
            self._got[i] = value
            return value

        return wait

    def _delivered(self, i: int) -> Any:
        """Task ``i``'s result from the worker (its warnings issued here), or the task run
        here when the worker did not deliver it."""
        with self._done:
            while i not in self._results and not self._ended:
                self._done.wait()
            got = self._results.pop(i, None)
        if got is None or not got[0]:
            self.reruns += 1
            return self._tasks[i]()        # not delivered, or failed there: run here
        _reissue(got[2])
        return got[1]

    def _read(self) -> None:
        """The reader thread: each ``(number, ok, result, warnings)`` as it arrives, the
        result's large arrays on the worker's shared memory (:func:`_from_shared`; a result
        that cannot be read is not trusted: its task runs here when waited for)."""
        try:
            with os.fdopen(self._from_worker, "rb") as fh:
                while True:
                    i, ok, payload, found = pickle.load(fh)
                    self._release(i)
                    value = None
                    if ok and payload is not None:
                        try:
                            value = _from_shared(*payload)
                        except Exception:     # noqa: BLE001 - the task runs here
                            ok = False
                    with self._done:
                        self._results[i] = (ok, value, found)
                        self._received += 1
                        self._done.notify_all()
        except Exception:                 # noqa: BLE001 - the end of the pipe, or a broken worker
            pass
        finally:
            with self._done:
                self._ended = True
                self._done.notify_all()

    def _write(self) -> None:
        """The sender thread: each submitted task's pickle to the worker (its length first,
        :func:`_send`), then the end."""
        try:
            with os.fdopen(self._to_worker, "wb", buffering=0) as fh:
                while True:
                    item = self._outbox.get()
                    _send(fh.fileno(), pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL))
                    if item is None:
                        return
        except Exception:                 # noqa: BLE001 - a task that cannot be pickled, a dead worker
            self._kill()                  # half-sent: the worker ends, its tasks run here

    def _release(self, i: int | None = None) -> None:
        """Close the shared memory of task ``i`` (of every task when None): the worker has
        mapped it (its result came) or will not (it ended)."""
        with self._done:
            keys = list(self._shared) if i is None else [i] if i in self._shared else []
            gone = [self._shared.pop(k) for k in keys]
        for fd, _layout in gone:
            os.close(fd)

    def close(self, stop: bool = False) -> None:
        """Tell the worker to end after its tasks (at once with ``stop``), and reap it."""
        if self._serial or self._closed:
            return
        self._closed = True
        if self._pid is None:
            return
        if stop:
            self._kill()
        else:   # every answer read before the worker ends (its shared memory goes with it)
            with self._done:
                while self._received < self._sent and not self._ended:
                    self._done.wait()
        self._outbox.put(None)
        self._writer.join()
        if stop:
            self._kill()
        self._reader.join()
        os.waitpid(self._pid, 0)
        self._release()

    def _kill(self) -> None:
        import signal

        try:
            os.kill(self._pid, signal.SIGKILL)
        except OSError:
            pass

    def __enter__(self) -> "Worker":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(stop=exc_type is not None)

    # ------------------------------------------------------------------ the worker
    def _fork(self, first: list[Callable[[], Any]], idle: list[Callable[[], Any]]) -> int | None:
        tasks_r, tasks_w = os.pipe()
        res_r, res_w = os.pipe()

        def body() -> None:
            os.close(tasks_w)
            os.close(res_r)
            _serve(first, tasks_r, res_w, idle)

        pid = _fork_running(body, (tasks_r, tasks_w, res_r, res_w))
        if pid is None:
            return None
        os.close(tasks_r)
        os.close(res_w)
        self._to_worker, self._from_worker = tasks_w, res_r
        return pid


def _send(fd: int, data: bytes) -> None:
    """Write ``data`` to ``fd`` after its length (8 bytes), for :func:`_receive`."""
    for part in (len(data).to_bytes(8, "little"), memoryview(data)):
        done = 0
        while done < len(part):
            done += os.write(fd, part[done:])


def _receive(fd: int) -> bytes | None:
    """The next ``data`` :func:`_send` wrote to ``fd``, or None at its end: read to its last
    byte and no further, so that whether another is waiting is what ``select`` says."""
    def exactly(n: int) -> bytes | None:
        parts, got = [], 0
        while got < n:
            part = os.read(fd, min(n - got, 1 << 24))
            if not part:
                return None
            parts.append(part)
            got += len(part)
        return b"".join(parts)

    head = exactly(8)
    return None if head is None else exactly(int.from_bytes(head, "little"))


def _serve(first: list[Callable[[], Any]], tasks_fd: int, results_fd: int,
           idle: list[Callable[[], Any]] = ()) -> None:
    """The worker's loop: run ``first``, then each task read from ``tasks_fd`` until the end
    (None); each result written to ``results_fd`` as ``(number, ok, result, warnings)``
    (the result None when the task does not reply), kept for later tasks when the task
    says so (:class:`Earlier`).
    The ``idle`` work runs, one piece at a time, while no task is waiting."""
    import functools
    import select

    idle = list(idle)

    kept: dict[int, Any] = {}             # results and objects kept for later tasks

    def run(i: int, task: Callable[[], Any], out, keep: bool = False, reply: bool = True) -> None:
        try:
            (value, found), ok = _captured(task), True
        except BaseException:             # noqa: BLE001 - re-run where it is waited for
            ok, value, found = False, None, []
        if ok and keep:
            kept[i] = value
        payload = None
        if ok and reply:
            try:
                payload = _shared_here(value)
            except Exception:             # noqa: BLE001 - a result that cannot be pickled
                ok, found = False, []
        try:
            pickle.dump((i, ok, payload, found), out, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:                 # noqa: BLE001 - a result that cannot be pickled
            raise SystemExit(1) from None  # half-written: the pipe cannot be trusted
        out.flush()

    with os.fdopen(results_fd, "wb") as out:
        for i, task in enumerate(first):
            run(i, task, out)
        try:
            while True:
                while idle and not select.select([tasks_fd], [], [], 0)[0]:
                    try:
                        idle.pop(0)()
                    except Exception:     # noqa: BLE001 - the tasks that need it say what is wrong
                        pass
                data = _receive(tasks_fd)
                item = None if data is None else pickle.loads(data)
                if item is None:
                    return
                i, parent, fd, layout, blob, keep, reply = item
                try:
                    fn, args = _from_shared(parent, fd, layout, blob)
                except Exception:         # noqa: BLE001 - not received: run where it is waited for
                    run(i, _unreceived, out)
                    continue
                run(i, functools.partial(_with_kept, fn, args, kept), out, keep, reply)
                del fn, args              # the shared memory unmapped with the last array
        finally:
            os.close(tasks_fd)


#: arrays of at least this many bytes are handed to a :class:`Worker` through shared memory
SHARED_MIN_BYTES = 1 << 20
#: the offsets of the arrays in the shared memory are multiples of this [bytes]
_SHARED_ALIGN = 64


def _to_shared(obj: Any) -> tuple[tuple | None, bytes]:
    """``obj`` pickled (protocol 5) with its large contiguous buffers (numpy arrays of at
    least :data:`SHARED_MIN_BYTES`) written into one shared memory file (``memfd``) instead
    of the pickle: ``((fd, layout), pickle bytes)``, with ``layout`` the ``(offset, size)``
    of each buffer in it, or ``(None, pickle bytes)`` when there is none (or no
    ``memfd_create`` or ``/proc``).

    The worker maps the file (:func:`_from_shared`) and unpickles the arrays onto it: one
    copy here (by the kernel, without the GIL) instead of the pipe's two and the worker's
    allocation of every array (the 60-minute flight's 173 MB: about 0.3 s of the worker's
    CPU before it could start identifying, issue 18).  The arrays hold the same bytes.
    """
    big: list[memoryview] = []

    def out_of_band(buf: pickle.PickleBuffer) -> bool:
        try:
            raw = buf.raw()
        except BufferError:               # not contiguous: pickled in-band
            return True
        if raw.nbytes < SHARED_MIN_BYTES:
            return True
        big.append(raw)
        return False

    blob = pickle.dumps(obj, protocol=5, buffer_callback=out_of_band)
    # the worker opens the file by this process's /proc entry (no /proc: all through the pipe)
    if not big or not hasattr(os, "memfd_create") or not os.path.isdir(f"/proc/{os.getpid()}/fd"):
        return None, blob if not big else pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    layout, end = [], 0
    for raw in big:
        layout.append((end, raw.nbytes))
        end += -(-raw.nbytes // _SHARED_ALIGN) * _SHARED_ALIGN
    fd = os.memfd_create("hexaid-task", os.MFD_CLOEXEC)
    try:
        os.ftruncate(fd, end)
        for (off, n), raw in zip(layout, big):
            # written by the kernel straight into the file's pages (no page faults here,
            # the GIL released): 0.08 CPU-s for 173 MB against 0.18 s through a mapping
            done = 0
            while done < n:
                done += os.pwrite(fd, raw[done:], off + done)
    except OSError:
        os.close(fd)
        return None, pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return (fd, tuple(layout)), blob


def _from_shared(parent: int, fd: int | None, layout: tuple | None, blob: bytes) -> Any:
    """The object :func:`_to_shared` pickled in process ``parent``, its arrays on a private
    (copy-on-write) mapping of the shared memory file ``fd`` there (what the worker writes
    stays its own)."""
    if fd is None:
        return pickle.loads(blob)
    import mmap

    with open(f"/proc/{parent}/fd/{fd}", "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        mm = mmap.mmap(fh.fileno(), size, flags=mmap.MAP_PRIVATE,
                       prot=mmap.PROT_READ | mmap.PROT_WRITE)
    view = memoryview(mm)
    return pickle.loads(blob, buffers=[view[off:off + n] for off, n in layout])


def _shared_here(obj: Any) -> tuple:
    """``obj`` for :func:`_from_shared` in another process: ``(this process, fd, layout,
    pickle bytes)`` (:func:`_to_shared`).  The shared memory file stays open until this
    process ends: the other one maps it when it reads the result (a worker's result of an
    hour's replays, 65 MB, which through the pipe cost the report's process one switch of
    the GIL per 64 kB while it computed the clock alignment, issue 18)."""
    shared, blob = _to_shared(obj)
    fd, layout = shared or (None, None)
    return os.getpid(), fd, layout, blob


def _with_kept(fn: Callable[..., Any], args: tuple, kept: dict[int, Any]) -> Any:
    """``fn(*args)`` with each :class:`Earlier` the worker's value ``kept`` (a KeyError when
    that task failed there: this one then runs where it is waited for)."""
    return fn(*(kept[a.task] if isinstance(a, Earlier) else a for a in args))


def _same(obj: Any) -> Any:
    """``obj`` (the task :meth:`Worker.keep` sends)."""
    return obj


def _unreceived() -> Any:
    raise RuntimeError("the task did not reach the worker")


def beside(task: Callable[[], Any], elsewhere: Callable[[], Any]) -> tuple[Any, Any]:
    """``(elsewhere(), task())`` as the serial loop gives them: ``task`` runs here first
    while the work ``elsewhere`` waits for (a :class:`Worker`'s task) runs in another
    process; then ``elsewhere()`` is waited for.  Warnings and an exception come in the
    serial order: ``elsewhere``'s first, then ``task``'s (none of ``task``'s when
    ``elsewhere`` raises: the serial loop would have stopped there)."""
    here = deferred(task)
    first = elsewhere()      # when it raises, the serial loop would not have run ``task``
    return first, here()


def deferred(task: Callable[[], Any]) -> Callable[[], Any]:
    """Run ``task()`` here at once, its warnings (and exception) held back: returns a
    callable that issues them and returns its result (or raises its exception).

    For a task moved earlier than the serial code runs it (to balance the shares of
    :func:`run_tasks`): calling the result where the task stood gives the serial order of
    warnings and exceptions.  It is also what a wait for a child's task gives where no
    child is forked (:func:`in_child`, :class:`Worker` with one job).
    """
    box: list = [None]
    recorded = _run_recorded(task, box, 0)

    def done() -> Any:
        _issue(recorded)
        return box[0]

    return done


def _run_recorded(task: Callable[[], Any], results: list, i: int) -> tuple:
    """Run ``task`` here into ``results[i]`` with its warnings recorded (issued later, in
    the serial order, by :func:`_issue`): ``(warnings, exception or None)``."""
    exc = None
    with warnings.catch_warnings(record=True) as caught:   # the filters stay (as in a child)
        try:
            results[i] = task()
        except BaseException as e:          # noqa: BLE001 - raised in the serial order
            exc = e
    return _records(caught), exc


def _issue(recorded: tuple) -> None:
    """Issue the warnings :func:`_run_recorded` recorded, then raise its exception."""
    found, exc = recorded
    _reissue(found)
    if exc is not None:
        raise exc


def _records(caught: list) -> list[tuple]:
    """The caught warnings as ``(message, category, filename, lineno)``: what a process
    sends back, and :func:`_reissue` issues again."""
    return [(str(w.message), w.category, w.filename, w.lineno) for w in caught]


def _reissue(found: list[tuple]) -> None:
    """Issue again, in their order, the warnings :func:`_records` made."""
    for message, category, filename, lineno in found:
        warnings.warn_explicit(message, category, filename, lineno)


def _captured(task: Callable[[], Any]) -> tuple[Any, list[tuple]]:
    """``(task(), its warnings)`` in a forked process: without a progress bar (one is
    shown, the parent's), the warnings recorded as ``(message, category, filename,
    lineno)`` for the parent, which re-issues them: the same warnings as the serial run.
    The task's exception propagates."""
    from hexaid.progress import disabled

    with disabled(), warnings.catch_warnings(record=True) as caught:
        result = task()
    return result, _records(caught)


def _fork_running(body: Callable[[], None], fds: tuple[int, ...]) -> int | None:
    """Fork a child that runs ``body()`` and ends (exit status 0, or 1 when it raised);
    returns its pid, or None when ``fork`` failed (``fds``, the pipes made for it, are then
    closed)."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        pid = os.fork()
    except OSError:
        for fd in fds:
            os.close(fd)
        return None
    if pid == 0:                          # the child: never returns
        code = 1
        try:
            body()
            code = 0
        except BaseException:             # noqa: BLE001 - the parent re-runs the task
            pass
        finally:
            os._exit(code)
    return pid


def _spawn(task: Callable[[], Any]) -> tuple[int, int] | None:
    """Fork a child that runs ``task`` and writes ``pickle((True, result, warnings))`` to a
    pipe (``warnings``: the task's ``(message, category, filename, lineno)``)."""
    r, w = os.pipe()

    def body() -> None:
        os.close(r)
        result, found = _captured(task)
        # pickled straight into the pipe: the arrays' bytes are written from their own
        # memory (protocol 5), not first copied into one bytes object (issue 18)
        with os.fdopen(w, "wb") as fh:
            pickle.dump((True, result, found), fh, protocol=pickle.HIGHEST_PROTOCOL)

    pid = _fork_running(body, (r, w))
    if pid is None:
        return None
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
    _reissue(found)
    return bool(ok), value
