"""One exception root for hexaid, and data-quality warnings as data.

Every error that bad *input* can cause is a :class:`HexaidError`; the CLI catches it once,
prints its one-line message and exits 2.  Each subclass also inherits the matching builtin
so that library users can catch ``ValueError`` / ``KeyError`` as usual.

A data-quality warning is a :class:`Notice`: its text, a stable ``code`` (:data:`CODES`),
and where it applies (``channel``, ``seconds``).  :func:`notice` makes one and issues it
through ``warnings.warn`` as a :class:`DataQualityWarning`, so that API users can filter
or record them; the results carry the same notices in their ``warnings`` lists, and the
JSON outputs list them beside the text under ``warning_records`` (:func:`notice_records`).
Tests match the code, not the wording.
"""

from __future__ import annotations

import warnings as _warnings
from typing import Any, Iterable

__all__ = [
    "HexaidError",
    "LogFormatError",
    "MissingSignalError",
    "InputError",
    "DataQualityWarning",
    "Notice",
    "CODES",
    "notice",
    "prefixed",
    "notice_records",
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
    """The data can be used but a result may be degraded (dropouts, low rates, clipping).

    Issued by :func:`notice`; its ``notice`` is the :class:`Notice` (code, channel, seconds).
    """

    @property
    def notice(self) -> "Notice | None":
        """The :class:`Notice` this warning carries (None when issued with plain text)."""
        return self.args[0] if self.args and isinstance(self.args[0], Notice) else None


#: code -> what it means; every :class:`Notice` has one of these codes
CODES: dict[str, str] = {
    "file-truncated": "the log ends inside a message; the data before it is imported",
    "file-corrupt": "the log has unreadable bytes that were skipped",
    "reading-stopped": "reading stopped early at an unreadable message",
    "gap": "a channel (or the load cell) has gaps longer than its sampling allows",
    "time-jump": "a clock jumps; only the longest stretch without a jump is kept",
    "time-backwards": "timestamps ran backwards and were sorted",
    "samples-dropped": "samples without finite values or with repeated timestamps were dropped",
    "unit-assumed": "a unit or scale was assumed (a load-cell column without a unit: SI; "
                    "RAW_IMU: ArduPilot's)",
    "implausible-timestamps": "samples stamped far outside the flight were dropped",
    "no-attitude": "the log has no attitude or attitude setpoint: no attitude delays",
    "gains-fitted": "the vehicle file has no attitude gains: effective gains were fitted",
    "logger-dropouts": "the logger lost messages",
    "no-channel": "no canonical channel was found in the log",
    "rate-too-low": "a channel is logged too slowly to resolve its delay finely",
    "low-excitation": "the command varies too little for its delay to be well determined",
    "interval-missing": "an estimate has no 95 % interval (too few data blocks)",
    "poorly-determined": "an estimate's 95 % interval is wide",
    "negative-delay": "an identified delay is negative: the nominal model lags the response",
    "delays-disagree": "the eq. 25 and direct delays disagree beyond their intervals",
    "loops-disagree": "an axis's rate-loop delay exceeds its attitude-loop delay beyond their "
                      "intervals (the rate loop is inside the attitude loop)",
    "external-force-left-out": "parts of the flight with an external force are left out of a fit",
    "thrust-fit-poor": "the thrust model fits the measured thrust poorly",
    "thrust-gain-drift": "the thrust per unit command is not stationary during the flight",
    "torque-scaled": "the attitude model's torque per unit demand is scaled by the log's hover "
                     "thrust estimate (battery sag)",
    "thrust-gain-mismatch": "the fitted thrust gain differs from g / hover thrust",
    "tau-delay-unreliable": "no identified delay is reliable: the τ bounds come from elsewhere",
    "tau-delay-lower-bound": "the τ bounds use a rate loop's delay, a lower bound of the channel's "
                             "(the safe τ may be larger)",
    "loadcell-coverage": "the load cell covers only part of the flight",
    "bad-chunks": "damaged parts of the file (bad CRC, garbage) were skipped",
    "setpoints-inconsistent": "the acceleration setpoint disagrees with the attitude and thrust setpoints",
    "numeric-problem": "a numeric problem (overflow, division by zero) arose in a computation",
    "no-pull": "the load cell shows no pull: nothing to compare the estimates with",
    "reader-message": "the log reader (pyulog) reported a problem with the file",
    "channel-omitted": "a topic or channel holds nothing usable and is left out",
    "source-chosen": "the log has several instances or systems of a source: one was chosen",
    "no-wall-clock": "the log's clock is not wall-clock time: no start time in UTC",
    "clock-converted": "timestamps were moved from one clock onto the log's clock",
    "topic-undecodable": "a topic's messages cannot be decoded and are not imported",
    "old-log-format": "an older log format was read (e.g. ArduPilot before 3.3, TimeMS stamps)",
    "implausible-values": "sample values no sensor or controller can produce were dropped",
    "parameter-missing": "a controller parameter is not in the log: a default was assumed",
    "fit-at-bound": "a fitted parameter is at a bound of its search",
    "other-axes-motion": "the other axes' motion (a yaw error under a pitch or roll swing) moved an "
                         "axis's delay, through the autopilot's body-frame attitude loop, by more "
                         "than its interval's half-width: what is not modelled of it may bias "
                         "the delay as much (its interval is widened by it)",
    "thrust-structure": "the open-loop thrust model leaves a response to the setpoint in its "
                        "residual: the thrust PID was fitted from the data (eq. 15), or the "
                        "thrust model and its delays are not reliable",
    "thrust-scale-from-hover": "the thrust scale comes from g / hover thrust, not from the fit",
    "external-force-used": "an external force acts and could not be left out of the fit",
    "data-subset-used": "a long flight: only its most excited windows are used",
    "no-vehicle-file": "no vehicle file: the model is identified from the log",
    "identified-from-log": "a value the vehicle file lacks was identified from this log",
    "replay-channels-missing": "the log lacks a channel that the DOB replay and the report need",
    "disturbance-band-unknown": "the disturbance band could not be found from the data",
}


class Notice(str):
    """A data-quality warning: its text, with a code and where it applies.

    A :class:`str` subclass, so that it goes wherever a warning's text went (the results'
    ``warnings`` lists, DESIGN's JSON ``"warnings": [...]``, ``", ".join``) while the code
    travels with it.  Immutable, like the string it is.

    Attributes
    ----------
    code : str
        One of :data:`CODES`; stable across releases, unlike the wording.
    message : str
        The text (the string itself).
    channel : str or None
        The channel or topic it concerns (``accel``, ``load cell``, ``thrust``...).
    seconds : float or None [s]
        A time it refers to (an onset, a cut), on the log's clock unless said otherwise.
    """

    code: str
    channel: str | None
    seconds: float | None

    def __new__(cls, code: str, message: str, channel: str | None = None,
                seconds: float | None = None) -> "Notice":
        if code not in CODES:
            raise ValueError(f"unknown warning code {code!r} (known: {', '.join(CODES)})")
        self = super().__new__(cls, message)
        object.__setattr__(self, "code", code)
        object.__setattr__(self, "channel", channel)
        object.__setattr__(self, "seconds", None if seconds is None else float(seconds))
        return self

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("a Notice is immutable")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("a Notice is immutable")

    def __reduce__(self):
        return (Notice, (self.code, str(self), self.channel, self.seconds))

    def __repr__(self) -> str:
        return f"Notice({self.code!r}, {str(self)!r})"

    @property
    def message(self) -> str:
        """The text, as a plain :class:`str`."""
        return str.__str__(self)

    def to_dict(self) -> dict[str, Any]:
        """``{"code", "message", "channel", "seconds"}``."""
        return {"code": self.code, "message": self.message, "channel": self.channel,
                "seconds": self.seconds}


def notice(code: str, message: str, channel: str | None = None, seconds: float | None = None,
           stacklevel: int = 3) -> Notice:
    """A :class:`Notice`, also issued as a :class:`DataQualityWarning` (``warnings.warn``).

    Parameters
    ----------
    code : str
        One of :data:`CODES`.
    message : str
        The one-line text.
    channel : str, optional
        The channel or topic it concerns.
    seconds : float, optional [s]
        A time it refers to.
    stacklevel : int
        Passed to ``warnings.warn`` (3: the caller of the function that made the notice).

    Returns
    -------
    Notice
        To be added to the result's ``warnings`` list.
    """
    n = Notice(code, message, channel, seconds)
    _warnings.warn(DataQualityWarning(n), stacklevel=stacklevel)
    return n


def prefixed(prefix: str, warning: str) -> str:
    """``prefix + warning``, keeping a :class:`Notice`'s code, channel and seconds."""
    if isinstance(warning, Notice):
        return Notice(warning.code, prefix + warning.message, warning.channel, warning.seconds)
    return prefix + warning


def notice_records(warnings: Iterable[str]) -> list[dict[str, Any]]:
    """The JSON ``warning_records``: one ``{"code", "message", "channel", "seconds"}`` per
    warning, in the order of ``warnings`` (``code`` null for a warning not yet coded)."""
    out = []
    for w in warnings:
        if isinstance(w, Notice):
            out.append(w.to_dict())
        else:
            out.append({"code": None, "message": str(w), "channel": None, "seconds": None})
    return out
