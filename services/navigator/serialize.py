"""The `plan` output contract: one JSON document of steps (see the README)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from planar import Pose2
from services.navigator.milestone import Milestone


def pose_list(pose: Pose2) -> list[float]:
    """A Pose2 as the JSON list [x m, y m, theta rad]."""
    return [float(pose.x), float(pose.y), float(pose.theta)]


def step_record(i: int, milestone: Milestone) -> dict[str, Any]:
    """Step ``i`` of a plan as a JSON object (world poses as [x, y, theta] lists)."""
    return {
        "i": i,
        "swing": milestone.swing,
        "left": pose_list(milestone.stance.left),
        "right": pose_list(milestone.stance.right),
        "com": pose_list(milestone.com),
        "target": pose_list(milestone.target),
        "s": milestone.s,
        "feasible": milestone.feasible,
        "escape": milestone.escape,
    }


def plan_document(method: str, steps: Sequence[tuple[int, Milestone]]) -> dict[str, Any]:
    """A whole plan as JSON: the method's name and each step's record."""
    return {"method": method, "steps": [step_record(i, m) for i, m in steps]}
