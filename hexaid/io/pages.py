"""Memory-mapped files read region by region without growing the resident set."""

from __future__ import annotations

import mmap

__all__ = ["release_pages"]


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
