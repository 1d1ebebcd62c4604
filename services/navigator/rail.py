"""The virtual rail: the canonical stance along a nominal COM path, eq. (14)-(19), (23)-(24)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

from planar import Pose2, canonical_foot, wrap_angle


@dataclass(frozen=True)
class VirtualRail:
    """Straight nominal COM path from `start` to `goal`, parametrised by s in [0, 1].

    `start` is the desired COM of the previous step (14)-(15), or the canonical COM of a pivot
    foot after a deadlock (23)-(24); the COM does not have to follow the path, the feet do.
    """

    start: Pose2
    goal: Pose2

    @cached_property
    def turn(self) -> float:
        """Yaw swept from start to goal, the short way (rad)."""
        return wrap_angle(self.goal.theta - self.start.theta)

    def length(self, yaw_radius: float) -> float:
        """Length (m) of the nominal path, a yaw change counted as its arc at `yaw_radius` m."""
        return math.hypot(
            self.goal.x - self.start.x, self.goal.y - self.start.y, yaw_radius * self.turn
        )

    def com(self, s: float) -> Pose2:
        """Nominal COM configuration at s in [0, 1] (world frame); exactly `goal` at s = 1."""
        if s == 1.0:  # the rail ends ON the target: its canonical stance compares exactly
            return self.goal
        x = self.start.x + s * (self.goal.x - self.start.x)  # (14) / (23)
        y = self.start.y + s * (self.goal.y - self.start.y)
        # (15) / (24) with the offset NOTES.md restores; the ratio of norms there equals s.
        return Pose2(x, y, wrap_angle(self.start.theta + s * self.turn))

    def foot(self, side: str, s: float, p_fc: tuple[float, float], theta_fb: float) -> Pose2:
        """Rail foot: the canonical foot of the rail COM, (16)-(19) with the signs of (9)-(10)."""
        return canonical_foot(self.com(s), side, p_fc, theta_fb)
