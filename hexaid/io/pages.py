"""Memory-mapped files read region by region without growing the resident set."""

from __future__ import annotations

import mmap

__all__ = ["release_pages", "trim_heap"]


def release_pages(mm: mmap.mmap, lo: int, hi: int) -> None:
    """Drop the mapped file pages of bytes [lo, hi) from the resident set (they stay in the
    page cache and come back on the next access); a no-op where madvise is missing."""
    page = mmap.PAGESIZE
    a, b = (lo // page) * page, (hi // page) * page
    if b > a and hasattr(mm, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        try:
            mm.madvise(mmap.MADV_DONTNEED, a, b - a)
        except (OSError, ValueError):
            pass


_LIBC: list = []


def trim_heap() -> None:
    """Give the C heap's free memory back to the system (glibc ``malloc_trim``).

    numpy's arrays of a few MB come from the heap once glibc has raised its mmap
    threshold, and freed ones stay resident between live ones: after an importer drops a
    stage's temporaries the resident set would stay at the stage's peak.  A no-op where
    glibc is missing."""
    if not _LIBC:
        try:
            import ctypes

            lib = ctypes.CDLL("libc.so.6")
            _LIBC.append(lib.malloc_trim)
        except (OSError, AttributeError):
            _LIBC.append(None)
    if _LIBC[0] is not None:
        _LIBC[0](0)
