"""Footsteps as the pattern generator takes them, and the adapter from navigator milestones."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from planar import Pose2, Stance, wrap_angle

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")


def other_side(side: str) -> Side:
    """The other foot."""
    return "right" if side == "left" else "left"


def stance_from_soles(left: Sequence[float], right: Sequence[float]) -> Stance:
    """Stance from two sole poses (x, y, z, yaw; world, m and rad), e.g. an Observation's or a
    RobotState's; yaw wrapped."""
    return Stance(
        Pose2(float(left[0]), float(left[1]), wrap_angle(float(left[3]))),
        Pose2(float(right[0]), float(right[1]), wrap_angle(float(right[3]))),
    )


@dataclass(frozen=True)
class Footstep:
    """One step: which foot swings and both sole poses AFTER the step (world, m and rad)."""

    swing: Side
    left: Pose2
    right: Pose2

    def __post_init__(self) -> None:
        if self.swing not in SIDES:
            raise ValueError(f"swing must be 'left' or 'right', got {self.swing!r}")
        for side in SIDES:  # poses as floats, yaw wrapped to (-pi, pi]
            x, y, theta = (float(v) for v in getattr(self, side))
            if not all(math.isfinite(v) for v in (x, y, theta)):
                raise ValueError(f"{side}: non-finite pose {(x, y, theta)}")
            object.__setattr__(self, side, Pose2(x, y, wrap_angle(theta)))

    @property
    def support(self) -> Side:
        """The foot that stays on the ground during the step."""
        return other_side(self.swing)

    @property
    def landing(self) -> Pose2:
        """Landing pose of the swing foot."""
        return self.foot(self.swing)

    def foot(self, side: str) -> Pose2:
        """The `side` sole after the step."""
        return self.left if side == "left" else self.right

    @property
    def stance(self) -> Stance:
        """Both soles after the step."""
        return Stance(self.left, self.right)


def _pose(p: Any) -> Pose2:
    """A Pose2 from anything with x, y, theta (or an (x, y, theta) sequence)."""
    if hasattr(p, "theta"):
        return Pose2(float(p.x), float(p.y), float(p.theta))
    x, y, theta = p
    return Pose2(float(x), float(y), float(theta))


def footstep_from_milestone(milestone: Any) -> Footstep | None:
    """Navigator milestone -> Footstep; None for a standing milestone (swing None).

    Duck-typed: needs `swing` and the feet after the step as `left`/`right`, or as a
    `stance`/`feet` Stance.
    """
    if milestone is None:
        return None
    if isinstance(milestone, Footstep):
        return milestone
    swing = getattr(milestone, "swing", None)
    if swing is None:
        return None
    feet = getattr(milestone, "stance", None) or getattr(milestone, "feet", None)
    left = milestone.left if feet is None else feet.left
    right = milestone.right if feet is None else feet.right
    return Footstep(str(swing), _pose(left), _pose(right))  # type: ignore[arg-type]
