"""Path checks at the edges: inputs are regular files, outputs can never hit an input.

* :func:`check_input_file` -- a regular file (a FIFO, a device or a socket would block or
  never end), checked with ``stat`` *before* anything opens it.
* :func:`check_output_file` / :func:`check_output_dir` -- a usable destination (not empty,
  not a folder where a file is wanted, not a device, inside a folder that can be written).
* :func:`check_overlap` -- no output is an input, and no output folder holds an input.

Each raises :class:`~hexaid.errors.InputError` with a one-line message naming the path.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import Iterable

from hexaid.errors import InputError

__all__ = ["check_input_file", "check_not_mostly_zeros", "check_output_file", "check_output_dir",
           "check_overlap", "probe_writable"]


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISDIR(mode):
        return "a folder"
    return "not a regular file"


def check_input_file(path: str | Path, what: str = "file") -> Path:
    """``path`` as a Path when it is an existing regular file; :class:`InputError` if not.

    Only ``stat`` is called: a FIFO or a device is refused without being opened.
    """
    p = Path(path)
    if not str(path):
        raise InputError(f"empty path for the {what}")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} not found", path=p) from None
    except OSError as exc:
        raise InputError(f"cannot read the {what} ({exc.strerror})", path=p) from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"the {what} is {_kind(st.st_mode)}, not a regular file", path=p)
    return p


#: files at least this large [bytes] are sampled for zero blocks before an importer sees them
ZERO_CHECK_MIN_BYTES = 16 << 20


def check_not_mostly_zeros(path: str | Path, samples: int = 512, block: int = 4096) -> None:
    """Refuse a large file that is mostly zero bytes (pre-allocated, sparse or wiped).

    An importer that resynchronises byte by byte would spend minutes in gigabytes of
    zeros; no flight log of that size is mostly zero blocks.  Files below
    :data:`ZERO_CHECK_MIN_BYTES` are not checked.  ``samples`` blocks of ``block`` bytes
    at evenly spaced offsets are read (a few milliseconds).

    Raises
    ------
    LogFormatError
        Naming the file, its size and the share of zero blocks.
    """
    from hexaid.errors import LogFormatError

    p = Path(path)
    st = os.stat(p)
    size = st.st_size
    if size < ZERO_CHECK_MIN_BYTES:
        return
    allocated = getattr(st, "st_blocks", size // 512 + 1) * 512
    zero = 0
    first_zero = None
    with open(p, "rb") as fh:
        for k in range(samples):
            off = (size - block) * k // max(samples - 1, 1)
            fh.seek(off)
            chunk = fh.read(block)
            if not chunk.strip(b"\x00"):
                zero += 1
                if first_zero is None:
                    first_zero = off
    if zero > samples // 2 or allocated < size // 10:
        raise LogFormatError(
            f"the file ({size / 2**30:.2f} GiB) is mostly zero bytes ({zero} of {samples} "
            f"sampled blocks{'; sparse on disk' if allocated < size // 10 else ''}, from about "
            f"byte {first_zero if first_zero is not None else 0}): a pre-allocated or wiped file, "
            "not a flight log", path=p)


def _existing_ancestor(p: Path) -> Path:
    q = p.parent if str(p.parent) else Path(".")
    while not os.path.lexists(q) and q != q.parent:
        q = q.parent
    return q


def check_output_file(path: str, option: str = "output") -> Path:
    """A destination for a file: not empty, not a folder or device, in a folder.

    Raises
    ------
    InputError
        Naming ``option`` and the path.
    """
    if not str(path):
        raise InputError(f"{option}: empty path (give a file name)")
    p = Path(path)
    if os.path.lexists(p):
        try:
            st = os.stat(p)
        except OSError as exc:
            raise InputError(f"{option}: cannot write here ({exc.strerror})", path=p) from None
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"{option}: is a folder (give a file name)", path=p)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{option}: is {_kind(st.st_mode)}; hexaid writes regular files "
                             "only", path=p)
    anc = _existing_ancestor(p)
    if not anc.is_dir():
        raise InputError(f"{option}: cannot write here ({anc} is not a folder)", path=p)
    return p


def check_output_dir(path: str, option: str = "output") -> Path:
    """A destination for a folder of outputs: not empty, not a file, under a folder."""
    if not str(path):
        raise InputError(f"{option}: empty path (give a folder name)")
    p = Path(path)
    if os.path.lexists(p) and not p.is_dir():
        raise InputError(f"{option}: exists and is not a folder", path=p)
    anc = p if p.is_dir() else _existing_ancestor(p)
    if not anc.is_dir():
        raise InputError(f"{option}: cannot write here ({anc} is not a folder)", path=p)
    return p


def probe_writable(path: str, option: str, is_dir: bool) -> None:
    """Create and remove a temporary file where ``path`` would be written.

    Catches a read-only file system, /proc, /sys, or a folder without write permission
    before any work is done.
    """
    p = Path(path)
    folder = p if (is_dir and p.is_dir()) else _existing_ancestor(p)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".hexaid-probe-", dir=folder)
    except OSError as exc:
        raise InputError(f"{option}: cannot write here ({exc.strerror or exc})", path=p) from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def _identity(p: Path) -> tuple:
    try:
        st = os.stat(p)
        return (st.st_dev, st.st_ino)
    except OSError:
        return (str(p.resolve()),)


def _under(child: Path, folder: Path) -> bool:
    try:
        child.resolve().relative_to(folder.resolve())
        return True
    except ValueError:
        return False


def check_overlap(inputs: Iterable[str | Path],
                  outputs: Iterable[tuple[str, str, bool]]) -> None:
    """No output may be an input, hold an input, or be another output.

    Parameters
    ----------
    inputs : iterable of path
        Every file the command reads.
    outputs : iterable of (option, path, is_dir)
        Every destination, with the option that named it.

    Raises
    ------
    InputError
        ``--out FLIGHT: the output folder holds the input FLIGHT/flight.ulg ...``.
    """
    ins = [Path(i) for i in inputs if i is not None and str(i)]
    in_ids = {_identity(i): i for i in ins if i.exists()}
    seen: dict[tuple, str] = {}
    for option, path, is_dir in outputs:
        p = Path(path)
        pid = _identity(p)
        if pid in in_ids:
            raise InputError(f"{option} would overwrite the input {in_ids[pid]}; choose another "
                             "path", path=p)
        if is_dir:
            for i in ins:
                if _under(i, p):
                    raise InputError(f"{option}: the output folder holds the input {i}; "
                                     "choose another folder", path=p)
        if pid in seen:
            raise InputError(f"{option} and {seen[pid]} name the same file", path=p)
        seen[pid] = option
