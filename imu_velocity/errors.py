"""Error classes; each message names the file, topic or field at fault."""

from __future__ import annotations

__all__ = [
    'BagError',
    'ConfigError',
    'DeviceError',
    'ImuVelocityError',
    'InputFormatError',
    'IntegrationInputError',
    'TimestampError',
    'interruption',
]


class ImuVelocityError(Exception):
    """Base class of every error this package raises on purpose."""


class IntegrationInputError(ImuVelocityError, ValueError):
    """Arrays handed to an integration routine are unusable."""


class TimestampError(ImuVelocityError, ValueError):
    """Timestamps are not strictly increasing."""


class InputFormatError(ImuVelocityError, ValueError):
    """A text log or CSV file has a malformed line."""


class BagError(ImuVelocityError):
    """A bag is unreadable, empty, or lacks the expected topic or type."""


class ConfigError(ImuVelocityError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class DeviceError(ImuVelocityError, OSError):
    """The IMU on the bus did not answer as an MPU-6050 should."""


def interruption(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C (or SIGTERM raised as one) behind ``exc``, if that is what it is: a signal handler's
    exception raised while compiled code (numba) returns surfaces as a SystemError caused by it, and one
    raised in a compiled call that another returns through as a SystemError caused by that SystemError."""
    seen: set[int] = set()
    while isinstance(exc, SystemError) and id(exc) not in seen:
        seen.add(id(exc))
        exc = exc.__cause__ if exc.__cause__ is not None else exc.__context__
        if isinstance(exc, KeyboardInterrupt):
            return exc
    return None
