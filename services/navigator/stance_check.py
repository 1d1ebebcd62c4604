"""Is a stance inside the feasible landing area, and do the soles keep apart?"""

from __future__ import annotations

import math

from planar import Pose2, Stance, relative_pose
from services.navigator.errors import StanceError
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams

# A foot this far outside the box still counts as inside: root finding lands on faces (m, rad).
AREA_TOL = 1e-9


def mirrored_in_support(stance: Stance, swing: str) -> Pose2:
    """The swing foot in the support foot's frame, mirrored for the right foot so that it
    compares with the left foot's box."""
    if swing == "left":
        return relative_pose(stance.left, stance.right)
    rel = relative_pose(stance.right, stance.left)
    return Pose2(rel.x, -rel.y, -rel.theta)


def step_is_feasible(
    params: NavigatorParams, stance: Stance, swing: str, overlap: FootOverlap | None
) -> bool:
    area = params.landing_area
    if area is not None and not area.contains(mirrored_in_support(stance, swing), AREA_TOL):
        return False
    return overlap is None or not overlap.overlaps(
        stance.foot(swing), stance.foot("right" if swing == "left" else "left")
    )


def check_finite_stance(stance: Stance) -> None:
    if not all(math.isfinite(v) for foot in stance for v in foot):
        raise StanceError(f"stance must be finite, got {stance}", stance)


def check_initial_stance(
    params: NavigatorParams, stance: Stance, overlap: FootOverlap | None
) -> None:
    """A planned scenario must start from a stance the robot could stand in."""
    check_finite_stance(stance)
    for swing in ("left", "right"):  # either foot may be the first to step
        if not step_is_feasible(params, stance, swing, overlap):
            seen = tuple(round(v, 6) for v in mirrored_in_support(stance, swing))
            raise StanceError(
                f"initial stance is outside the landing area or the soles overlap: the {swing} "
                f"foot seen from the other (mirrored for the right) is {seen}",
                stance,
            )
