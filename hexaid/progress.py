"""A tiny progress bar on stderr for steps that take more than a second.

:class:`Progress` is a bar for a step that knows how far it is (an import's bytes, a
batch's flights: ``k/N`` with the time left); :func:`working` an indicator for one that
does not (a simulation, a report's stages): ``hexaid report: aligning the clocks … 3.2 s``,
redrawn by a background thread.

The bar appears only when the stream is a terminal, only once the step has run for
``delay_s`` (1 s), and never inside :func:`disabled` (the CLI uses it when ``--json -``
puts the machine-readable result on stdout).  It redraws at most every 0.1 s and erases
itself when the step ends.  No dependency beyond the standard library.

Examples
--------
>>> with Progress("reading flight.tlog", total=1000) as bar:   # doctest: +SKIP
...     for k in range(1000):
...         bar.update(k + 1)
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from contextvars import ContextVar
from typing import IO, Iterator

__all__ = ["Progress", "disabled", "is_enabled", "eta_text", "Working", "working", "DELAY_S"]

_ENABLED: ContextVar[bool] = ContextVar("hexaid_progress_enabled", default=True)
#: default time [s] a step runs before its bar or indicator appears (a test sets 0)
DELAY_S = 1.0


@contextmanager
def disabled(flag: bool = True) -> Iterator[None]:
    """Within this block, progress bars stay hidden when ``flag`` is true.

    Parameters
    ----------
    flag : bool
        True hides the bars (e.g. ``args.json == "-"``); False leaves them as they are.
    """
    token = _ENABLED.set(_ENABLED.get() and not flag)
    try:
        yield
    finally:
        _ENABLED.reset(token)


def is_enabled() -> bool:
    """Whether progress bars may be shown here (see :func:`disabled`)."""
    return _ENABLED.get()


def eta_text(elapsed_s: float, done: float, total: float) -> str:
    """The estimated time left, ``"ETA 1m05s"``, from the mean time per item so far.

    Parameters
    ----------
    elapsed_s : float [s]
    done, total : float
        Items done and in all.

    Examples
    --------
    >>> eta_text(30.0, 2, 6)
    'ETA 1m00s'
    >>> eta_text(5.0, 0, 6)
    'ETA unknown'
    """
    if done <= 0:
        return "ETA unknown"
    left = max(elapsed_s / done * (total - done), 0.0)
    m, sec = divmod(int(round(left)), 60)
    return f"ETA {m}m{sec:02d}s" if m else f"ETA {sec}s"


def _redraw(stream: IO[str], line: str, last_len: int) -> int:
    """Draw ``line`` over the previous one (``last_len`` characters) at the start of the
    terminal line; returns the new line's length."""
    stream.write("\r" + line + " " * max(last_len - len(line), 0))
    stream.flush()
    return len(line)


class Progress:
    """A one-line progress bar: ``label [#####.....]  42 %``.

    Parameters
    ----------
    label : str
        What is being done (e.g. ``"reading flight.ulg"``).
    total : float
        The amount that means done (bytes, messages...); ``update`` takes the same unit.
    stream : file, optional
        Where to draw; default ``sys.stderr`` at construction time.
    delay_s : float or None [s]
        Nothing is drawn before the step has run this long (default :data:`DELAY_S`).
    width : int
        Bar width [characters].
    counter : bool
        Show ``k/N`` and the estimated time left (``ETA 1m05s``, from the mean time per
        item so far) instead of the percentage: for a count of items (a batch's flights).
    """

    def __init__(self, label: str, total: float, *, stream: IO[str] | None = None,
                 delay_s: float | None = None, width: int = 30, counter: bool = False) -> None:
        self.counter = bool(counter)
        self.label = label
        self.total = float(total) if total and total > 0 else 1.0
        self.stream = stream if stream is not None else sys.stderr
        self.delay_s = float(DELAY_S if delay_s is None else delay_s)
        self.width = int(width)
        self.shown = False
        self._t0 = time.monotonic()
        self._last_draw = -1.0
        self._last_done: float = -1.0
        self._last_len = 0
        try:
            tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            tty = False
        self.active = tty and is_enabled()

    def update(self, done: float) -> None:
        """Report progress; redraws when due (after ``delay_s``, at most every 0.1 s).

        Parameters
        ----------
        done : float
            Amount done so far, in the unit of ``total``.
        """
        if not self.active:
            return
        now = time.monotonic()
        due = now - self._last_draw >= 0.1 or (self.counter and done != self._last_done)
        if now - self._t0 < self.delay_s or not due:
            return
        self._last_draw = now
        self._last_done = done
        frac = min(max(float(done) / self.total, 0.0), 1.0)
        k = int(round(frac * self.width))
        tail = (f"{int(done)}/{int(self.total)}, {eta_text(now - self._t0, done, self.total)}"
                if self.counter else f"{100 * frac:3.0f} %")
        line = f"{self.label} [{'#' * k}{'.' * (self.width - k)}] {tail}"
        self._last_len = _redraw(self.stream, line, self._last_len)
        self.shown = True

    def close(self) -> None:
        """Erase the bar (when it was drawn)."""
        if self.shown:
            self.stream.write("\r" + " " * max(self._last_len, len(self.label) + self.width + 10)
                              + "\r")
            self.stream.flush()
            self.shown = False
        self.active = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Working:
    """An indicator for a step of unknown length: ``label: stage … 3.2 s`` on stderr.

    Drawn by a daemon thread every 0.2 s once the step has run ``delay_s``, on a terminal
    only and never inside :func:`disabled`; erased by :meth:`close`.  Use :func:`working`.

    Parameters
    ----------
    label : str
    stream : file, optional
        Default ``sys.stderr``.
    delay_s : float or None [s]
        Default :data:`DELAY_S`.
    """

    def __init__(self, label: str, *, stream: IO[str] | None = None,
                 delay_s: float | None = None):
        import threading

        self.label = label
        self.stage = ""
        self.stream = stream if stream is not None else sys.stderr
        self.delay_s = float(DELAY_S if delay_s is None else delay_s)
        self.shown = False
        self._len = 0
        self._t0 = time.monotonic()
        try:
            tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            tty = False
        self.active = tty and is_enabled()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = None
        if self.active:
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()

    def set_stage(self, stage: str) -> None:
        """Name what is being done now (shown after the label)."""
        self.stage = stage
        if self.active:
            self._draw()

    def _run(self) -> None:
        while not self._stop.wait(0.2):
            self._draw()

    def _draw(self) -> None:
        el = time.monotonic() - self._t0
        if el < self.delay_s:
            return
        with self._lock:
            if self._stop.is_set():
                return
            line = f"{self.label}{': ' + self.stage if self.stage else ''} … {el:.1f} s"
            self._len = _redraw(self.stream, line, self._len)
            self.shown = True

    def close(self) -> None:
        """Stop the thread and erase the line."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        with self._lock:
            if self.shown:
                self.stream.write("\r" + " " * self._len + "\r")
                self.stream.flush()
                self.shown = False
        self.active = False


@contextmanager
def working(label: str, **kwargs) -> Iterator[Working]:
    """A :class:`Working` indicator for the block (closed, and erased, at its end).

    Examples
    --------
    >>> with working("hexaid simulate") as w:   # doctest: +SKIP
    ...     w.set_stage("tether, 45 s")
    ...     run()
    """
    w = Working(label, **kwargs)
    try:
        yield w
    finally:
        w.close()
