"""One exception root for hexaid, and the data-quality warning category.

Every error that bad *input* can cause is a :class:`HexaidError`; the CLI catches it once,
prints its one-line message and exits 2.  Each subclass also inherits the matching builtin
so that library users can catch ``ValueError`` / ``KeyError`` as usual.
"""

from __future__ import annotations

__all__ = [
    "HexaidError",
    "LogFormatError",
    "MissingSignalError",
    "InputError",
    "DataQualityWarning",
]


class HexaidError(Exception):
    """Root of all hexaid errors caused by input (files, options, data)."""

    def __init__(self, message: str, path: str | None = None) -> None:
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)

    def one_line(self) -> str:
        """The message as a single line (newlines folded), for the CLI."""
        return " ".join(str(self).split())


class LogFormatError(HexaidError, ValueError):
    """A file is not a readable flight log or load-cell file (corrupt, truncated, wrong format)."""


class MissingSignalError(HexaidError, KeyError):
    """A topic, channel or column needed for a computation is not present."""

    def __str__(self) -> str:  # KeyError would quote the message
        return Exception.__str__(self)


class InputError(HexaidError, ValueError):
    """An option, vehicle file or criteria file has a bad or inconsistent value."""


class DataQualityWarning(UserWarning):
    """The data can be used but a result may be degraded (dropouts, low rates, clipping)."""
