"""Errors of the shared plumbing, under the project's one base class."""

from schemas.errors import RailstepError


class BusError(RailstepError):
    """The bus could not be opened, configured or used (wraps zenoh's ZError)."""


class OpenCancelled(BusError):
    """A stop was asked while the zenoh session was still opening (a client waiting for its
    router): the session is abandoned, closed if it opens later."""


class ZenohConfigError(BusError, ValueError):
    """A zenoh configuration flag, key or value was refused."""


class ControlLinkError(RailstepError):
    """The robot <-> pattern generator control link cannot be opened here (its path, its
    permissions, a live robot already listening there)."""


class RecordingError(RailstepError):
    """An MCAP recording could not be written or read."""
