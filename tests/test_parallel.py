"""Stages on several processes (:mod:`hexaid.parallel`) give the serial results, bit for bit
(issue 18): the helper itself, and the acceptance report of a sample flight."""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import numpy as np
import pytest

import hexaid.parallel
from hexaid.errors import InputError
from hexaid.parallel import Worker, beside, by_rows, in_child, in_thread, in_two_halves, run_tasks

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "tether"


def test_tasks_run_in_other_processes_in_order():
    me = os.getpid()
    got = run_tasks([os.getpid, os.getpid, lambda: np.arange(5) ** 2], jobs=2)
    assert got[0] == me and got[1] != me            # the second one ran in a child
    np.testing.assert_array_equal(got[2], [0, 1, 4, 9, 16])
    assert run_tasks([os.getpid, os.getpid], jobs=1) == [me, me]


def test_a_task_in_a_thread_returns_its_result_or_raises_its_error():
    import threading

    me = threading.get_ident()
    x = np.arange(10.0)
    for jobs in (1, 2):
        wait = in_thread(lambda: (threading.get_ident(), x * 2.0), jobs=jobs)
        ident, y = wait()
        assert (ident == me) == (jobs == 1)        # one job: run here at once
        np.testing.assert_array_equal(y, 2.0 * x)
        wait = in_thread(lambda: 1 / 0, jobs=jobs)
        with pytest.raises(ZeroDivisionError):
            wait()


def test_a_task_in_a_child_returns_its_result_or_raises_its_error():
    me = os.getpid()
    for jobs in (1, 2):
        wait = in_child(lambda: (os.getpid(), np.arange(4) * 3), jobs=jobs)
        pid, y = wait()
        assert (pid == me) == (jobs == 1)          # one job: run here at once
        np.testing.assert_array_equal(y, [0, 3, 6, 9])
        wait = in_child(lambda: 1 / 0, jobs=jobs)   # the child fails: run again here, raised
        with pytest.raises(ZeroDivisionError):
            wait()


def test_a_child_never_waited_for_is_stopped_and_reaped(monkeypatch):
    """A caller that raises before waiting (the report's figures in a child, then an error)
    leaves no child behind: it is killed and reaped when the waiting callable goes."""
    import gc
    import time

    from hexaid import parallel

    stopped = []
    kill = parallel._kill
    monkeypatch.setattr(parallel, "_kill", lambda child: stopped.append(child[0]) or kill(child))
    wait = in_child(lambda: time.sleep(60), jobs=2)
    del wait
    gc.collect()
    assert len(stopped) == 1
    with pytest.raises(ProcessLookupError):    # killed and reaped: the pid is gone
        os.kill(stopped[0], 0)
    wait = in_child(lambda: 7, jobs=2)
    assert wait() == 7
    del wait
    gc.collect()
    assert len(stopped) == 1                   # a child that delivered is not killed


def test_row_wise_work_by_rows_is_the_whole_call_bit_for_bit():
    from hexaid.core.rotations import quat_to_euler, rotate_body_to_earth

    rng = np.random.default_rng(8)
    q, v = rng.normal(size=(1001, 4)), rng.normal(size=(1001, 3))
    for jobs in (1, 2):
        got = by_rows(rotate_body_to_earth, q, v, jobs=jobs, block=100)
        assert np.array_equal(got, rotate_body_to_earth(q, v))
        assert np.array_equal(by_rows(quat_to_euler, q, jobs=jobs, block=100), quat_to_euler(q))


def test_a_failing_child_task_fails_as_in_the_serial_loop():
    def bad():
        raise InputError("no such file", path="x.ulg")

    with pytest.raises(InputError, match="no such file"):
        run_tasks([lambda: 1, bad], jobs=2)
    # a result that cannot come back through the pipe is computed here instead
    assert run_tasks([lambda: 1, lambda: (lambda: 2)], jobs=2)[1]() == 2
    # ... also when it fails half-way, with 8 MB of it in the pipe already
    big = run_tasks([lambda: 1, lambda: (np.arange(10**6.0), lambda: 3)], jobs=2)[1]
    assert np.array_equal(big[0], np.arange(10**6.0)) and big[1]() == 3
    # the parent's own task failing stops and reaps the child
    with pytest.raises(ZeroDivisionError):
        run_tasks([lambda: 1 / 0, lambda: np.zeros(10**6)], jobs=2)


def _warns(value):
    def task():
        np.log(np.array([value]))            # RuntimeWarning: divide by zero / invalid
        import warnings

        warnings.warn(f"task {value}", UserWarning, stacklevel=1)
        return value
    return task


def test_warnings_of_child_tasks_are_the_serial_run_warnings():
    import warnings

    def run(jobs):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = run_tasks([_warns(0.0), _warns(-1.0), _warns(0.0)], jobs=jobs)
        return got, [(w.category, str(w.message), Path(w.filename).name, w.lineno) for w in caught]

    serial, parallel = run(1), run(2)
    assert serial[0] == parallel[0] == [0.0, -1.0, 0.0]
    assert [w[1] for w in serial[1]] == ["divide by zero encountered in log", "task 0.0",
                                          "invalid value encountered in log", "task -1.0",
                                          "divide by zero encountered in log", "task 0.0"]
    assert parallel[1] == serial[1]          # same texts, categories, places and order


def test_the_task_run_here_may_be_any_keeping_the_serial_order():
    """``here=1``: the second task in this process, the others in children; results,
    warnings and the first exception as in the serial loop."""
    import warnings

    me = os.getpid()
    got = run_tasks([os.getpid, os.getpid, os.getpid], jobs=2, here=1)
    assert got[1] == me and got[0] != me and got[2] != me

    def run(jobs, tasks):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = run_tasks(tasks, jobs=jobs, here=1 if jobs > 1 else 0)
        return got, [(w.category, str(w.message), Path(w.filename).name, w.lineno) for w in caught]

    tasks = [_warns(0.0), _warns(-1.0), _warns(0.0)]
    serial, parallel = run(1, tasks), run(2, tasks)
    assert serial[0] == parallel[0] == [0.0, -1.0, 0.0]
    assert parallel[1] == serial[1]
    with pytest.raises(ValueError, match="here=3"):
        run_tasks(tasks, jobs=2, here=3)

    def bad(exc):
        def task():
            raise exc
        return task

    # the exception the serial loop meets first: task 0's, although task 1 runs here
    with pytest.raises(InputError, match="first"):
        run_tasks([bad(InputError("first")), bad(ZeroDivisionError()), lambda: 3], jobs=2, here=1)
    with pytest.raises(ZeroDivisionError):
        run_tasks([lambda: 1, bad(ZeroDivisionError()), bad(InputError("later"))], jobs=2, here=1)
    with pytest.raises(ZeroDivisionError):
        run_tasks([lambda: 1, bad(ZeroDivisionError()), bad(InputError("later"))], jobs=3, here=1)


def test_large_results_come_back_whole():
    x = np.random.default_rng(0).normal(size=(300_000, 3))    # 7 MB: many pipe buffers
    a, b = run_tasks([lambda: x.sum(), lambda: x * 2.0], jobs=2)
    assert a == x.sum()
    np.testing.assert_array_equal(b, x * 2.0)


def _pid() -> int:
    return os.getpid()


def _scaled(x: np.ndarray, k: float) -> np.ndarray:
    return x * k


def _fails(message: str):
    import warnings

    warnings.warn(f"about to fail: {message}", UserWarning, stacklevel=2)
    raise InputError(message)


def test_a_worker_runs_its_tasks_elsewhere_in_order_with_the_serial_results():
    """The worker's first tasks (closures, from its fork's memory) and the tasks sent to it
    (a 7 MB array there and back) give the serial results; a task that fails there is run
    again here (the same exception, its warning once); an unpicklable task runs here."""
    x = np.random.default_rng(1).normal(size=(300_000, 3))
    for jobs in (1, 2):
        with Worker([_pid, lambda: float(x.sum())], jobs=jobs) as w:
            doubled = w.submit(_scaled, x, 2.0)
            failing = w.submit(_fails, "bad cell")
            local = w.submit(lambda: 5)            # a closure cannot be sent: run here
            assert (w.first[0]() != os.getpid()) == (jobs == 2)
            assert w.first[1]() == float(x.sum()) and w.first[1]() == float(x.sum())
            np.testing.assert_array_equal(doubled(), x * 2.0)
            with pytest.warns(UserWarning, match="about to fail") as caught:
                with pytest.raises(InputError, match="bad cell"):
                    failing()
            assert len([c for c in caught if "about to fail" in str(c.message)]) == 1
            assert local() == 5
            assert w.reruns == (2 if jobs == 2 else 0)      # the failed and the unsent task


def _summed(x: np.ndarray, k: float) -> float:
    import warnings

    warnings.warn("summed", UserWarning, stacklevel=2)
    return float(x.sum()) * k


def _pid_and(x: np.ndarray, earlier: float) -> tuple:
    return os.getpid(), earlier + float(x[0, 0])


def _only_in(pid: int, value: float) -> float:
    if os.getpid() != pid:
        raise RuntimeError("not in this process")
    return value


def test_a_worker_keeps_results_and_objects_for_later_tasks():
    """An object kept in the worker (sent once) and an earlier task's result kept there are
    a later task's arguments there, with the serial result; the earlier task's warning comes
    with its own wait, not the later one's.  When the earlier task fails there, the later
    one is run again here on the earlier one's result here (the earlier run here too)."""
    import warnings

    x = np.random.default_rng(3).normal(size=(300_000, 3))           # 7 MB: shared memory
    want = float(x.sum()) * 2.0 + float(x[0, 0])
    for jobs in (1, 2):
        with warnings.catch_warnings(record=True) as caught, Worker([], jobs=jobs) as w:
            warnings.simplefilter("always")
            there = w.keep(x)
            total = w.submit(_summed, there, 2.0, keep=True)
            later = w.submit(_pid_and, there, total.earlier)
            pid, value = later()
            assert value == want and (pid != os.getpid()) == (jobs == 2)
            assert [str(c.message) for c in caught] == []
            assert total() == float(x.sum()) * 2.0 and total() == total()
            assert [str(c.message) for c in caught] == ["summed"] and w.reruns == 0
            failed = w.submit(_only_in, os.getpid(), 1.5, keep=True)     # fails there
            after = w.submit(_pid_and, there, failed.earlier)
            assert after() == (os.getpid(), 1.5 + float(x[0, 0]))
            assert failed() == 1.5 and w.reruns == (2 if jobs == 2 else 0)


def _doubled_in_place(x: np.ndarray, ro: np.ndarray, strided: np.ndarray) -> tuple:
    x *= 2.0                    # the worker's copy: a private mapping of the shared memory
    return float(x.sum()), ro.flags.writeable, bool(np.array_equal(strided, np.arange(0, 600_000, 2.0)))


#: the idle work the worker has done (in the worker's memory)
_IDLE_DONE: list[int] = []


def _idle_done() -> int:
    return len(_IDLE_DONE)


def test_a_worker_gets_large_arrays_through_shared_memory_and_idles_between_tasks():
    """Arrays of over 1 MB reach the worker through shared memory with their values (a
    write there stays there; a read-only and a strided array as they were), every shared
    file is closed once its result is in, and the idle work runs only while no task is
    waiting: a task sent at once does not wait for 20 pieces of 0.1 s."""
    import time

    x = np.random.default_rng(2).normal(size=(200_000, 3))          # 4.8 MB
    ro = np.arange(300_000.0)
    ro.flags.writeable = False
    strided = np.arange(600_000.0)[::2]                              # not contiguous: in-band
    before = x.copy()

    def piece():
        time.sleep(0.1)
        _IDLE_DONE.append(1)

    with Worker([], jobs=2, idle=[piece] * 20) as w:
        got = w.submit(_doubled_in_place, x, ro, strided)
        done = w.submit(_idle_done)
        assert got() == (float((before * 2.0).sum()), False, True)   # read-only, as pickled
        assert done() < 20 and w.reruns == 0
        assert not w._shared                    # the shared file closed with its result
    np.testing.assert_array_equal(x, before)    # this process's array untouched
    assert _IDLE_DONE == []


def _sleeps(seconds: float) -> float:
    import time

    time.sleep(seconds)
    return seconds


def test_a_pending_task_says_whether_its_wait_would_wait():
    """``Pending.ready``: False while the worker still runs the task, True once its result
    has come (before and after the wait); always True without a worker (it ran when given)."""
    import time

    with Worker([], jobs=2) as w:
        slow = w.submit(_sleeps, 0.5)
        assert w.elsewhere and not slow.ready()
        deadline = time.monotonic() + 30
        while not slow.ready() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert slow.ready() and slow() == 0.5 and slow.ready()
    with Worker([], jobs=1) as w:
        assert w.submit(_sleeps, 0.0).ready()


def test_beside_gives_the_serial_order_of_results_and_warnings():
    import warnings

    def here():
        warnings.warn("here", UserWarning, stacklevel=2)
        return "mine"

    def elsewhere():
        warnings.warn("elsewhere", UserWarning, stacklevel=2)
        return "theirs"

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert beside(here, elsewhere) == ("theirs", "mine")
    assert [str(c.message) for c in caught] == ["elsewhere", "here"]
    with warnings.catch_warnings(record=True) as caught:    # the serial loop stops there
        warnings.simplefilter("always")
        with pytest.raises(InputError):
            beside(here, lambda: _fails("first"))
    assert [str(c.message) for c in caught] == ["about to fail: first"]


@pytest.fixture(scope="module")
def sample_inputs():
    from hexaid.io import Vehicle, read_flight
    from hexaid.io.loadcell import read_loadcell

    return (read_flight(SAMPLE / "flight.ulg"), Vehicle.load(SAMPLE / "vehicle.toml"),
            read_loadcell(SAMPLE / "loadcell.csv"))


def test_report_on_two_processes_equals_the_serial_report(sample_inputs, tmp_path):
    from hexaid.report import build_report
    from hexaid.report.write import REPORT_FILES, report_json_text, write_report

    fl, veh, lc = sample_inputs
    # no dob_replay given: the report runs its two replays on two processes
    serial = build_report(fl, veh, lc, jobs=1)
    par = build_report(fl, veh, lc, jobs=2)
    assert report_json_text(par) == report_json_text(serial)
    for f in dataclasses.fields(serial.series):
        a, b = getattr(serial.series, f.name), getattr(par.series, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f.name
        else:
            assert a == b, f.name
    # as the command line does: the figures that need no metrics drawn in a child beside them
    import hexaid.parallel as hp
    from hexaid.report.write import early_figures

    drawn, sent, delivered, collect0, batches = [], [], [], hp._collect, []

    def early_and_sent(draft, keys):
        batches.append(keys)
        drawn.append(early_figures(draft, keys, jobs=2))             # a child forked now
        sent.append(early_figures(draft, keys, worker=worker))       # the worker's, as the CLI

    with pytest.MonkeyPatch.context() as m, Worker([], jobs=2) as worker:
        m.setattr(hp, "_collect", lambda child: delivered.append(collect0(child)) or delivered[-1])
        early = build_report(fl, veh, lc, jobs=2, on_figures=early_and_sent)
        for name, got in (("early", drawn), ("sent", sent)):
            write_report(early, tmp_path / name, jobs=2,
                         drawn=lambda got=got: {k: v for d in got for k, v in d().items()})
    # the replays made before the alignment (a vehicle with its models): no force replay
    # after it, so every figure goes in one batch, drawn on two processes
    assert batches == [("alignment", "commands", "disturbance", "tau")]
    assert len(drawn) == len(sent) == 1 and delivered and all(ok for ok, _ in delivered)
    assert worker.elsewhere and worker.reruns == 0
    write_report(serial, tmp_path / "serial", jobs=1)
    write_report(par, tmp_path / "par", jobs=2)
    for name in REPORT_FILES:     # the same bytes, figures included (not the JUnit time stamp)
        a, b, c, e = ((tmp_path / d / name).read_bytes() for d in ("par", "serial", "early", "sent"))
        if name == "junit.xml":
            a, b, c, e = (re.sub(rb'timestamp="[^"]*"', b"", x) for x in (a, b, c, e))
        assert a == b == c == e, name
    assert serial.passed


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_report_that_releases_the_log_equals_one_that_does_not(sample_inputs, jobs):
    """build_report(release_log=True), as the command line calls it, removes from the
    flight the channels it no longer reads after its replays (all but the position): the
    report is the one that keeps the flight whole, bit for bit, with the vehicle's models and
    with the models identified in the worker (or here with one job)."""
    from hexaid.report import build_report
    from hexaid.report.build import KEPT_AFTER_REPLAYS
    from hexaid.report.write import report_json_text

    fl, veh, lc = sample_inputs
    bare = veh.replace(T_th_s=None, zeta=None, thrust_scale_n=None, delays_s={})
    for v in (veh, bare):
        whole = build_report(fl, v, lc, jobs=jobs)
        mine = dataclasses.replace(fl, channels=dict(fl.channels))     # the module's flight kept
        released = build_report(mine, v, lc, jobs=jobs, release_log=True)
        assert sorted(mine.channels) == sorted(KEPT_AFTER_REPLAYS) and len(fl.channels) > 5
        assert report_json_text(released) == report_json_text(whole)
        for f in dataclasses.fields(whole.series):
            a, b = getattr(whole.series, f.name), getattr(released.series, f.name)
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f.name
        assert whole.identification is None or whole.identification["identified"]


def test_report_cli_reads_the_load_cell_error_first(tmp_path):
    """Log and load cell are read on two processes; a broken load cell is still reported as
    when they are read one after the other."""
    from hexaid.cli import main

    bad = tmp_path / "lc.csv"
    bad.write_text("time_s,tension_N\n")
    assert main(["report", str(SAMPLE), "--loadcell", str(bad), "--out",
                 str(tmp_path / "r")]) == 2


def test_alignment_beside_the_identification_equals_the_one_after_it(sample_inputs, monkeypatch):
    """With a vehicle file lacking the thrust model and delays, the model-free clock
    alignment (and the load cell through Q at it) runs beside the identification; the
    report is the one it gives when the alignment is made after the replays (the serial
    run, alignment after, against the parallel one, alignment beside)."""
    import hexaid.report.build as rb
    from hexaid.report import build_report
    from hexaid.report.write import report_json_text

    fl, veh, lc = sample_inputs
    bare = dataclasses.replace(veh, T_th_s=None, zeta=None, delays_s={})
    early = rb._early_alignment(fl, bare, lc, rb.tether_geometry(bare, lc.is_3axis),
                                rb.load_criteria(), None, None)
    assert early is not None and early[1][0].clock_offset_s is not None
    import pickle

    parent, identify0 = os.getpid(), rb._identify

    def only_in_the_child(flight, vehicle):
        assert os.getpid() != parent, "the identification was run again here"
        got = identify0(flight, vehicle)
        # it comes back in plain types: reading it imports none of hexaid.ident
        assert b"hexaid.ident" not in pickle.dumps(got) and got[2].channels["roll"].T_d_s > 0
        return got

    # sent to the worker by name (the worker forked with it in place of the real one)
    only_in_the_child.__module__, only_in_the_child.__qualname__ = rb.__name__, "_identify"
    with monkeypatch.context() as m:     # the worker delivers (no serial re-run here)
        m.setattr(rb, "_identify", only_in_the_child)
        idle = []
        par = build_report(fl, bare, lc, jobs=2, while_identifying=lambda: idle.append(os.getpid()))
    assert idle == [os.getpid()]
    # as the command line does: a worker forked before, the log sent to it (pickled); the
    # replays after the identification there, which fail there: run again here
    replayed0 = rb._replayed

    def fails_there(*args):
        if os.getpid() != parent:
            raise RuntimeError("the worker failed")
        return replayed0(*args)

    fails_there.__module__, fails_there.__qualname__ = rb.__name__, "_replayed"
    with monkeypatch.context() as m:
        m.setattr(rb, "_replayed", fails_there)
        with Worker([], jobs=2) as w:     # w has the real _identify and the failing _replayed

            def not_here(*_args):
                raise AssertionError("the identification was run again here")

            not_here.__module__, not_here.__qualname__ = rb.__name__, "_identify"  # sent by name
            m.setattr(rb, "_identify", not_here)
            sent = build_report(fl, bare, lc, worker=w)
    assert report_json_text(sent) == report_json_text(par) and w.reruns == 1
    with monkeypatch.context() as m:
        m.setattr(rb, "_early_alignment", lambda *a: None)
        after = build_report(fl, bare, lc, jobs=1)
    assert report_json_text(par) == report_json_text(after)
    assert par.identification is not None and par.alignment.clock_offset_s is not None
    # the load cell through Q was made beside the identification too, and is the one used
    ld, q_d, _ = early[3]
    assert np.array_equal(par.series.q_d_mps2, q_d, equal_nan=True)
    assert np.array_equal(after.series.q_d_mps2, q_d, equal_nan=True)
    assert 0.9 < np.mean(ld.covered) <= 1.0


@pytest.mark.parametrize("dob_replay_come", [True, False])
def test_force_replayed_here_while_the_worker_draws_survives_the_worker_dying(
        sample_inputs, monkeypatch, tmp_path, dob_replay_come):
    """With a vehicle lacking its models the worker identifies and replays ``dob``.  When
    the ``dob`` replay has come by the time the identification has, this process sends the
    worker the first figures, then replays ``force`` itself while the worker draws them;
    when it has not (forced here by ``Pending.ready``), this process replays ``force`` while
    it would wait, then sends all four figures at once.  The worker dies in its first figure:
    the figure tasks are drawn here and every file is the serial run's (junit but its time
    stamp)."""
    import hexaid.report.build as rb
    import hexaid.report.write as rw
    from hexaid.report import build_report
    from hexaid.report.write import REPORT_FILES, early_figures, write_report

    fl, veh, lc = sample_inputs
    bare = dataclasses.replace(veh, T_th_s=None, zeta=None, delays_s={})
    parent, force0, draw0 = os.getpid(), rb._force_replay, rw._draw_data
    order = []

    def force_here(*args, **kw):
        order.append(("force", os.getpid()))
        return force0(*args, **kw)

    def dies_there(data, jobs=1):
        if os.getpid() != parent:
            os._exit(1)
        return draw0(data, jobs)

    dies_there.__module__, dies_there.__qualname__ = rw.__name__, "_draw_data"  # sent by name
    serial = build_report(fl, bare, lc, jobs=1)
    write_report(serial, tmp_path / "serial", jobs=1)
    with monkeypatch.context() as m:
        m.setattr(rb, "_force_replay", force_here)
        m.setattr(rw, "_draw_data", dies_there)
        m.setattr(hexaid.parallel.Pending, "ready", lambda self: dob_replay_come)
        drawn = []

        def send(draft, keys):
            order.append(("figures", keys))
            drawn.append(early_figures(draft, keys, worker=w))

        with Worker([], jobs=2) as w:
            got = build_report(fl, bare, lc, worker=w, on_figures=send)
            write_report(got, tmp_path / "worker died", jobs=2,
                         drawn=lambda: {k: v for d in drawn for k, v in d().items()})
    assert order == ([("figures", ("alignment", "commands")), ("force", parent),
                      ("figures", ("disturbance", "tau"))] if dob_replay_come
                     else [("force", parent), ("figures", ("alignment", "commands", "disturbance", "tau"))])
    assert w.reruns == (2 if dob_replay_come else 1)   # the figures; the identification and
    # the dob replay came back
    assert got.identification is not None and got.alignment.clock_offset_s is not None
    for name in REPORT_FILES:
        a, b = ((tmp_path / d / name).read_bytes() for d in ("serial", "worker died"))
        if name == "junit.xml":
            a, b = (re.sub(rb'timestamp="[^"]*"', b"", x) for x in (a, b))
        assert a == b, name


def test_identification_on_two_processes_equals_the_serial_one(sample_inputs, monkeypatch):
    """The roll axis here, the pitch axis and the thrust delays in a child: the same
    identification (every value, trace and warning) as one after the other, and the child
    delivered it (no serial re-run)."""
    import json

    import hexaid.parallel as par
    from hexaid.ident import identify
    from hexaid.jsonable import to_jsonable

    fl, veh, _ = sample_inputs
    bare = dataclasses.replace(veh, T_th_s=None, zeta=None, delays_s={})
    monkeypatch.setenv("HEXAID_JOBS", "1")
    serial = identify(fl, bare)
    delivered = []

    def collect(child):
        ok, value = collect0(child)
        delivered.append(ok)
        return ok, value

    collect0 = par._collect
    monkeypatch.setattr(par, "_collect", collect)
    monkeypatch.setenv("HEXAID_JOBS", "2")
    both = identify(fl, bare)
    assert delivered == [True]
    assert json.dumps(to_jsonable(both.to_dict())) == json.dumps(to_jsonable(serial.to_dict()))
    assert list(both.traces) == list(serial.traces) == ["roll", "pitch", "thrust"]
    for k, tr in serial.traces.items():
        for f in ("command", "nominal", "predicted", "measured"):
            np.testing.assert_array_equal(getattr(both.traces[k], f), getattr(tr, f))
    a, b = both.attitude_model, serial.attitude_model
    assert (a.sources, a.details, a.fitted, a.source) == (b.sources, b.details, b.fitted, b.source)
    assert both.warnings == serial.warnings


def test_the_command_line_runs_blas_on_one_thread_unless_told():
    # issue 18: OpenBLAS's threads cost more than hexaid's thin linear algebra; a user's
    # own setting is kept, and so is a numpy already loaded
    import subprocess
    import sys

    code = ("import os, sys; from hexaid.parallel import single_threaded_blas as s; "
            "print(s(), os.environ.get('OPENBLAS_NUM_THREADS'), 'numpy' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                              "GOTO_NUM_THREADS", "MKL_NUM_THREADS",
                                                              "BLIS_NUM_THREADS")}
    run = lambda c, **e: subprocess.run([sys.executable, "-c", c], capture_output=True, text=True,  # noqa: E731
                                        env=dict(env, **e), check=True).stdout.split()
    assert run(code) == ["True", "1", "False"]
    assert run(code, OMP_NUM_THREADS="2") == ["False", "None", "False"]
    assert run("import numpy; " + code) == ["False", "None", "True"]


def test_the_command_line_reuses_freed_memory_unless_told(monkeypatch):
    # issue 18: glibc returned freed arrays to the system (8 arrays of 8 MB freed together
    # exceed its trim threshold), and the next ones faulted their pages in again; with
    # reuse_freed_memory three more rounds of them fault in no page (2048 pages an array)
    import subprocess
    import sys

    from hexaid.parallel import reuse_freed_memory

    code = ("import sys, resource, numpy as np; from hexaid.parallel import reuse_freed_memory "
            "as r; ok = r() if sys.argv[1] == '1' else False\n"
            "def work(): return sum(float(a.sum()) for a in [np.ones(1 << 20) for _ in range(8)])\n"
            "work(); f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
            "for _ in range(3): work()\n"
            "print(ok, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "GLIBC_TUNABLES"))}
    env["NUMPY_MADVISE_HUGEPAGE"] = "0"     # 4 KiB pages: the fault count is the pages touched

    def run(arg):
        out = subprocess.run([sys.executable, "-c", code, arg], capture_output=True, text=True,
                             env=env, check=True).stdout.split()
        return out[0] == "True", int(out[1])

    kept, faults_kept = run("1")
    assert kept and faults_kept < 2048           # the first round's pages, reused
    assert run("0")[1] > 2 * 8 * 2048            # glibc's default: most rounds fault anew
    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "131072")
    assert reuse_freed_memory() is False         # the user's setting stays (mallopt not called)


@pytest.mark.parametrize("jobs", [1, 2])
@pytest.mark.parametrize("n", [0, 1, 2, 7])
def test_in_two_halves_is_the_serial_list_in_order(jobs, n):
    done_here = []
    got = in_two_halves(range(n), lambda x: x * x, jobs, each=done_here.append)
    assert got == [x * x for x in range(n)]
    assert done_here == list(range((n + 1) // 2))       # the first half, done here


def test_figures_are_drawn_in_balanced_groups_each_once():
    """``write._draw_groups``: one figure a process for two figures (either batch of two), the
    drawing-time groups of ``FIGURE_GROUPS`` for all four, every key exactly once."""
    from hexaid.report.figdata import FIGURE_KEYS
    from hexaid.report.write import FIGURE_GROUPS, _draw_groups

    assert _draw_groups(["alignment", "commands"]) == [("alignment",), ("commands",)]
    assert _draw_groups(["disturbance"]) == [("disturbance",)]
    four = _draw_groups(list(FIGURE_KEYS))
    assert four == [tuple(g) for g in FIGURE_GROUPS]
    assert sorted(k for g in four for k in g) == sorted(FIGURE_KEYS)
    three = _draw_groups(["disturbance", "alignment", "tau"])
    assert three == [("disturbance",), ("alignment", "tau")]
