"""The navigator's own exceptions, under the project's one base class."""

from schemas.errors import RailstepError


class NavigatorError(RailstepError):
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


class TargetRejected(NavigatorError, ValueError):
    """A target the navigator refuses: outside the workspace, or in the robot frame with no
    robot state yet.

    Attributes: `reason` (text), `target` (x, y, theta as asked, m and rad, in its own frame)
    and `frame` ("world" or "robot").
    """

    def __init__(self, reason: str, target: tuple[float, float, float], frame: str) -> None:
        super().__init__(reason)
        self.reason, self.target, self.frame = reason, target, frame
