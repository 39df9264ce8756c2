"""hexaid: offline analysis of multirotor flight logs with the acceleration DOB method.

The signal flow is ``io -> ident -> dob -> analysis -> report``, with ``sim`` beside it
(see ``DESIGN.md`` in the shared folder and ``docs/method.md``).
"""

from hexaid.errors import (
    DataQualityWarning,
    HexaidError,
    InputError,
    LogFormatError,
    MissingSignalError,
)

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "HexaidError",
    "LogFormatError",
    "MissingSignalError",
    "InputError",
    "DataQualityWarning",
]
