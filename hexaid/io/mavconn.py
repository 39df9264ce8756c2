"""pymavlink's connection to a log file, opened and read without its console output.

Shared by the tlog reader (:mod:`hexaid.io.tlog`, when its fast path declines a file) and
the DataFlash reader (:mod:`hexaid.io.dataflash`).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from pathlib import Path

from hexaid.errors import InputError, LogFormatError

__all__ = ["quiet", "open_log"]


@contextlib.contextmanager
def quiet():
    """Keep pymavlink's prints off stdout (``--json -``) and stderr (one-line errors).

    Its DataFlash indexer is C code that writes "bad header" lines straight to file
    descriptor 2, so the descriptors are redirected too, not only ``sys.stdout/stderr``.
    """
    saved = []
    try:
        for fd, stream in ((1, sys.stdout), (2, sys.stderr)):
            try:
                stream.flush()
                saved.append((fd, os.dup(fd)))
            except (OSError, ValueError, AttributeError):
                continue
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            for fd, _ in saved:
                os.dup2(null, fd)
        finally:
            os.close(null)
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


def open_log(path: Path):
    """``mavutil.mavlink_connection`` on ``path`` (``ardupilotmega`` dialect, robust parsing).

    Raises
    ------
    InputError
        No such file.
    LogFormatError
        pymavlink cannot open it.
    """
    from pymavlink import mavutil

    try:
        with contextlib.redirect_stdout(io.StringIO()):
            return mavutil.mavlink_connection(str(path), dialect="ardupilotmega",
                                              robust_parsing=True)
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except Exception as exc:  # pymavlink raises anything from struct.error to IndexError
        raise LogFormatError(f"pymavlink cannot open it ({type(exc).__name__}: {exc})",
                             path=path) from None

