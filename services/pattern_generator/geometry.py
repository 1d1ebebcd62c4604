"""Planar pose helpers for the pattern generator (m, rad, world frame, angles in (-pi, pi]).

The navigator's: one planar geometry for the whole project. They accept any (x, y, theta)
sequence and return the navigator's `Pose2`.
"""

from __future__ import annotations

from services.navigator.geometry import (
    Pose2,
    Stance,
    compose,
    mean_yaw,
    midpoint,
    wrap_angle,
)
from services.navigator.geometry import relative_pose as relative

__all__ = [
    "Pose2",
    "Stance",
    "compose",
    "mean_yaw",
    "midpoint",
    "relative",
    "wrap_angle",
]
