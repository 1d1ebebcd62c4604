"""Frame arithmetic of targets: pure functions on (x m, y m, theta rad) triples."""

import math
from collections.abc import Sequence

from planar import Pose2, compose


def robot_to_world(body: Sequence[float], relative: Sequence[float]) -> Pose2:
    """The world pose of ``relative``, given in the frame of the body at world pose ``body``.

    ``relative`` is (forward m, left m, turn rad); the result's theta is wrapped to (-pi, pi].
    """
    return compose(body, relative)


def distance_from_origin(x: float, y: float) -> float:
    """Planar distance (m) of (x, y) from the world origin; inf if it overflowed."""
    return math.hypot(x, y)


def within_workspace(x: float, y: float, radius_m: float) -> bool:
    """True when the world point (x, y) m is finite and within ``radius_m`` of the origin."""
    return math.isfinite(x) and math.isfinite(y) and distance_from_origin(x, y) <= radius_m
