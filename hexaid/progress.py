"""A tiny progress bar on stderr for steps that take more than a second (log imports).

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

__all__ = ["Progress", "disabled", "is_enabled"]

_ENABLED: ContextVar[bool] = ContextVar("hexaid_progress_enabled", default=True)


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
    delay_s : float [s]
        Nothing is drawn before the step has run this long.
    width : int
        Bar width [characters].
    """

    def __init__(self, label: str, total: float, *, stream: IO[str] | None = None,
                 delay_s: float = 1.0, width: int = 30) -> None:
        self.label = label
        self.total = float(total) if total and total > 0 else 1.0
        self.stream = stream if stream is not None else sys.stderr
        self.delay_s = float(delay_s)
        self.width = int(width)
        self.shown = False
        self._t0 = time.monotonic()
        self._last_draw = -1.0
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
        if now - self._t0 < self.delay_s or now - self._last_draw < 0.1:
            return
        self._last_draw = now
        frac = min(max(float(done) / self.total, 0.0), 1.0)
        k = int(round(frac * self.width))
        self.stream.write(f"\r{self.label} [{'#' * k}{'.' * (self.width - k)}] "
                          f"{100 * frac:3.0f} %")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        """Erase the bar (when it was drawn)."""
        if self.shown:
            self.stream.write("\r" + " " * (len(self.label) + self.width + 10) + "\r")
            self.stream.flush()
            self.shown = False
        self.active = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
