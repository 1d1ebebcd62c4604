"""Errors of the shared plumbing, under the project's one base class."""

from schemas.errors import RailstepError


class BusError(RailstepError):
    """The bus could not be opened, configured or used (wraps zenoh's ZError)."""


class ZenohConfigError(BusError, ValueError):
    """A zenoh configuration flag, key or value was refused."""


class RecordingError(RailstepError):
    """An MCAP recording could not be written or read."""
