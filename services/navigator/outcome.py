"""What a plan achieved, in the words of the paper's Section IV (for the figures' table)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planar import Pose2, canonical_stance, poses_close
from services.navigator.milestone import Milestone
from services.navigator.params import NavigatorParams

REACHED_TOL = 1e-6


@dataclass(frozen=True)
class Outcome:
    """How a plan ended: the first step indices of the events below (None: never)."""

    canonical_at: int | None  # first step from which the feet stand in the final canonical stance
    com_at_target_at: int | None  # first step whose COM equals the target of that step
    left_area_at: int | None  # first step that left the landing area

    def describe(self, steps: int) -> str:
        """One line for a plan of ``steps`` steps: when it reached the canonical stance, left the
        area."""
        parts = []
        if self.left_area_at is not None:
            parts.append(f"leaves area at i={self.left_area_at}")
        if self.canonical_at is not None:
            parts.append(f"canonical stance at i={self.canonical_at}")
        elif self.com_at_target_at is not None:
            parts.append(f"COM on target at i={self.com_at_target_at}, stance not canonical")
        else:
            parts.append(f"target not reached in {steps} steps")
        return "; ".join(parts)


def plan_outcome(
    params: NavigatorParams, targets: Sequence[Pose2], steps: Sequence[tuple[int, Milestone]]
) -> Outcome:
    """The Outcome of ``steps`` planned towards ``targets`` (world, m, rad; the last is final)."""
    final = targets[-1].wrapped()
    goal = canonical_stance(final, params.p_fc, params.theta_fb)
    canonical_at = com_at = left_at = None
    for i, m in steps:
        if left_at is None and not m.feasible:
            left_at = i
        if com_at is None and poses_close(m.com, m.target, REACHED_TOL):
            com_at = i
        in_goal = (
            i >= len(targets)
            and poses_close(m.stance.left, goal.left, REACHED_TOL)
            and poses_close(m.stance.right, goal.right, REACHED_TOL)
        )
        if in_goal and canonical_at is None:
            canonical_at = i
        elif not in_goal:
            canonical_at = None
    return Outcome(canonical_at, com_at, left_at)
