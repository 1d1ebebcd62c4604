"""Planar pose helpers for the pattern generator (m, rad, world frame, angles in (-pi, pi]).

Poses are the navigator's `Pose2(x, y, theta)` NamedTuples; the helpers accept any
(x, y, theta) triple.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from services.navigator.geometry import Pose2, Stance, wrap_angle

__all__ = [
    "Pose2",
    "Stance",
    "compose",
    "mean_yaw",
    "midpoint",
    "relative",
    "wrap_angle",
]


def compose(frame: Sequence[float], local: Sequence[float]) -> Pose2:
    """`local` (given in `frame`) in the world."""
    c, s = math.cos(frame[2]), math.sin(frame[2])
    return Pose2(
        frame[0] + c * local[0] - s * local[1],
        frame[1] + s * local[0] + c * local[1],
        wrap_angle(frame[2] + local[2]),
    )


def relative(pose: Sequence[float], frame: Sequence[float]) -> Pose2:
    """`pose` expressed in `frame` (inverse of `compose`)."""
    c, s = math.cos(frame[2]), math.sin(frame[2])
    dx, dy = pose[0] - frame[0], pose[1] - frame[1]
    return Pose2(c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose[2] - frame[2]))


def mean_yaw(a: float, b: float) -> float:
    """Circular mean of two yaws, half way along the short arc (rad)."""
    return wrap_angle(b + 0.5 * wrap_angle(a - b))


def midpoint(a: Sequence[float], b: Sequence[float]) -> Pose2:
    """Midpoint of two poses, circular mean of their yaws."""
    return Pose2(0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), mean_yaw(a[2], b[2]))
