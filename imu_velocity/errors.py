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
