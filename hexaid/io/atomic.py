"""Atomic output: a file appears complete or not at all, and nothing else is touched.

Every writer goes through a temporary file in the destination's own folder and an
:func:`os.replace` (atomic on one file system).  The temporary file, and any folder created
for it, is removed on every failure path.  An :class:`OSError` of the destination (a
read-only or full disk, /proc, a folder where a file is wanted) becomes an
:class:`~hexaid.errors.InputError` naming the path.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from hexaid.errors import InputError

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_dir", "atomic_write_files"]

TMP_PREFIX = ".hexaid-tmp-"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _make_dirs(folder: Path) -> list[Path]:
    """Create ``folder`` and missing parents; the folders created, deepest first."""
    missing = []
    p = folder
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    for d in reversed(missing):
        d.mkdir()
    return missing


def _remove_dirs(created: list[Path]) -> None:
    for d in created:  # deepest first; only when still empty
        with contextlib.suppress(OSError):
            d.rmdir()


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place.

    Raises
    ------
    InputError
        The destination cannot be written (empty path, a folder, not a regular file,
        read-only, full disk, ...); nothing is left behind.
    """
    from hexaid.io.paths import check_output_file

    check_output_file(str(path), "output")
    p = Path(path)
    return atomic_write_files(p.parent, {p.name: data})[0]


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_files(folder: str | Path, files: dict[str, bytes | str]) -> list[Path]:
    """Write ``files`` (name -> bytes or UTF-8 text) into ``folder``, each atomically.

    Every file goes to a temporary file in ``folder`` first; only when all are written
    are they renamed into place.  Other files in ``folder`` are never touched.  On any
    failure the temporary files, and the folders this call created, are removed.

    Returns
    -------
    list of Path
        The paths written, in the order of ``files``.
    """
    from hexaid.io.paths import check_output_file

    folder = Path(folder)
    targets = [folder / name for name in files]
    for t in targets:
        check_output_file(str(t), "output")
    created: list[Path] = []
    temps: list[str] = []
    done = False
    try:
        try:
            created = _make_dirs(folder)
            for t, data in zip(targets, files.values()):
                fd, tmp = tempfile.mkstemp(prefix=f"{TMP_PREFIX}{t.name}.", dir=folder)
                temps.append(tmp)
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data.encode("utf-8") if isinstance(data, str) else data)
                os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
            for t, tmp in zip(targets, temps):
                os.replace(tmp, t)
            done = True
        except OSError as exc:
            where = exc.filename if isinstance(exc.filename, str) else folder
            if where in temps:
                where = folder
            raise InputError(f"cannot write here ({_reason(exc)})", path=where) from None
    finally:
        if not done:
            for tmp in temps:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            _remove_dirs(created)
    return targets


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder inside ``path``; on success its files move into ``path``.

    Only the files written into the yielded folder replace their namesakes in ``path``
    (created when missing); other files in ``path`` are left alone.  On an exception the
    temporary folder (and ``path`` when this call created it) is removed.
    """
    from hexaid.io.paths import check_output_dir

    path = Path(path)
    check_output_dir(str(path), "output")
    created: list[Path] = []
    tmp: Path | None = None
    try:
        created = _make_dirs(path)
        tmp = Path(tempfile.mkdtemp(prefix=TMP_PREFIX, dir=path))
    except OSError as exc:
        _remove_dirs(created)
        raise InputError(f"cannot write here ({_reason(exc)})", path=path) from None
    try:
        yield tmp
        for src in sorted(tmp.rglob("*")):
            if src.is_dir():
                continue
            dest = path / src.relative_to(tmp)
            if dest.parent != path:
                dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dest)
    except OSError as exc:
        raise InputError(f"cannot write here ({_reason(exc)})", path=path) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if created and not any(path.iterdir()):
            _remove_dirs(created)
