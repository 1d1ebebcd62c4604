"""The navigator's own exceptions."""


class NavigatorError(Exception):
    """Base of every error the navigator raises."""


class ConfigError(NavigatorError, ValueError):
    """Parameters that cannot define a navigator (empty area, canonical stance outside it, ...)."""


class StanceError(NavigatorError, ValueError):
    """A stance the navigator cannot start from (non-finite, or feet outside the landing area)."""

    def __init__(self, message: str, stance: object) -> None:
        super().__init__(message)
        self.stance = stance


class DeadlockError(NavigatorError, RuntimeError):
    """No escape from a deadlock: only possible with an area that violates the config checks."""
