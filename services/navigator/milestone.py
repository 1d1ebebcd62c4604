"""What one navigator decision produces."""

from __future__ import annotations

from dataclasses import dataclass

from planar import Pose2, Stance


@dataclass(frozen=True)
class Milestone:
    """Terminal condition of one step: the feet and desired COM AFTER it (world frame).

    swing: the stepping foot, None when the robot stands still in the target's canonical stance.
    s: the rail parameter of the landing (self-consistent method only, None otherwise).
    feasible: the stepping foot landed inside the landing area without overlapping the other.
    escape: the step escaped a deadlock by restarting the rail at a pivot foot (23)-(26).
    """

    swing: str | None
    stance: Stance
    com: Pose2
    target: Pose2
    s: float | None
    feasible: bool
    escape: bool = False
