"""A file handle for pyulog that cannot loop forever over a corrupt file.

pyulog resynchronises on a corrupt message by seeking back ``2 + msg_size`` bytes; when
the message was cut by the end of the file its short read makes that seek land *before*
where it started, and the parse oscillates forever (a fuzzed 16 kB ULog hung every
command).  :class:`BoundedFile` counts the reads and seeks since the furthest position
reached; past :data:`NO_PROGRESS_CALLS` of them without getting further it raises
:class:`ParseStalled`, which the importer reports as a corrupt file.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["BoundedFile", "ParseStalled", "NO_PROGRESS_CALLS"]

#: reads/seeks allowed without reaching a new furthest position in the file
NO_PROGRESS_CALLS = 200_000


class ParseStalled(RuntimeError):
    """The parser stopped making progress through the file (corrupt message sizes)."""


class BoundedFile:
    """A read-only binary file that raises :class:`ParseStalled` when a parser loops."""

    def __init__(self, path: str | Path) -> None:
        self._fh = open(path, "rb")  # noqa: SIM115 - closed by its user (pyulog) or close()
        self._size = os.fstat(self._fh.fileno()).st_size
        self._furthest = 0
        self._idle = 0

    def _tick(self) -> None:
        pos = self._fh.tell()
        if pos > self._furthest:
            self._furthest, self._idle = pos, 0
            return
        self._idle += 1
        if self._idle > NO_PROGRESS_CALLS:
            raise ParseStalled(f"the parse stopped advancing at byte {self._furthest} of "
                               f"{self._size} (corrupt message sizes)")

    def read(self, n: int = -1) -> bytes:
        data = self._fh.read(n)
        self._tick()
        return data

    def seek(self, offset: int, whence: int = 0) -> int:
        pos = self._fh.seek(offset, whence)
        self._tick()
        return pos

    def tell(self) -> int:
        return self._fh.tell()

    def close(self) -> None:
        self._fh.close()

    def __getattr__(self, name: str):
        return getattr(self._fh, name)

    def __enter__(self) -> "BoundedFile":
        return self

    def __exit__(self, *exc) -> None:
        self._fh.close()
