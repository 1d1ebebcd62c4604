"""Frame arithmetic of targets: pure functions on (x m, y m, theta rad) triples."""

import math

from schemas import wrap_angle

Pose = tuple[float, float, float]
"""[x (m), y (m), theta (rad)] in the plane."""


def robot_to_world(body: Pose, relative: Pose) -> Pose:
    """The world pose of ``relative``, given in the frame of the body at world pose ``body``.

    ``relative`` is (forward m, left m, turn rad); the result's theta is wrapped to (-pi, pi].
    """
    bx, by, yaw = body
    dx, dy, dtheta = relative
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    return (
        bx + cos_yaw * dx - sin_yaw * dy,
        by + sin_yaw * dx + cos_yaw * dy,
        wrap_angle(yaw + dtheta),
    )


def distance_from_origin(x: float, y: float) -> float:
    """Planar distance (m) of (x, y) from the world origin; inf if it overflowed."""
    return math.hypot(x, y)


def within_workspace(x: float, y: float, radius_m: float) -> bool:
    """True when the world point (x, y) m is finite and within ``radius_m`` of the origin."""
    return math.isfinite(x) and math.isfinite(y) and distance_from_origin(x, y) <= radius_m
