"""Is a stance inside the feasible landing area, and do the soles keep apart? (world frame, m, rad)

Also the navigator's preconditions on its parameters (the canonical stance lies inside the area,
soles apart) and on its inputs (finite, within `COORDINATE_LIMIT`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence

from planar import SIDES, Pose2, Stance, canonical_stance, relative_pose
from schemas.scenario import COORDINATE_LIMIT
from services.navigator.errors import ConfigError, StanceError
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams

# A foot this far outside the box still counts as inside: root finding lands on faces (m, rad).
AREA_TOL = 1e-9
# Relative rounding of a world coordinate after the few operations of one decision: a position
# of magnitude M is known to about this times M (m per m; 16 ulps).
COORDINATE_ROUNDING = 16.0 * sys.float_info.epsilon
# Feet the navigator plans from inputs within COORDINATE_LIMIT stay within this: Neo's mirrored
# foot 2 t - s (3) reaches 3 times the limit. Planned and measured stances are checked against it.
STANCE_LIMIT = 4.0 * COORDINATE_LIMIT


def coordinate_rounding(poses: Iterable[Sequence[float]]) -> float:
    """Rounding (m) of positions and of their differences at the magnitude of these poses."""
    magnitude = max((max(abs(p[0]), abs(p[1])) for p in poses), default=0.0)
    return COORDINATE_ROUNDING * magnitude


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
    """The `swing` foot of `stance` lies in the landing area seen from the other foot (within
    AREA_TOL, or the rounding of coordinates this large) and the soles do not overlap."""
    area = params.landing_area
    tol = max(AREA_TOL, coordinate_rounding(stance))
    if area is not None and not area.contains(mirrored_in_support(stance, swing), tol):
        return False
    return overlap is None or not overlap.overlaps(
        stance.foot(swing), stance.foot("right" if swing == "left" else "left")
    )


def check_pose_values(pose: Sequence[float], what: str, limit: float = COORDINATE_LIMIT) -> None:
    """Raise ValueError unless x, y (m) and theta (rad) are finite and within +-limit."""
    if not all(math.isfinite(v) and abs(v) <= limit for v in pose):
        raise ValueError(
            f"{what}: every coordinate must be finite and within +-{limit:g} (m, rad), "
            f"got {tuple(pose)}"
        )


def check_stance_values(stance: Stance, limit: float = COORDINATE_LIMIT) -> None:
    """Raise StanceError unless both feet are finite and within +-limit (m, rad)."""
    for side in SIDES:
        try:
            check_pose_values(stance.foot(side), f"{side} foot", limit)
        except ValueError as error:
            raise StanceError(f"stance: {error}", stance) from None


def check_initial_stance(
    params: NavigatorParams, stance: Stance, overlap: FootOverlap | None
) -> None:
    """A planned scenario starts from a stance some step could have produced: the soles apart,
    and at least one foot (the one that stepped last) inside the landing area seen from the
    other. After a step only that step's relation holds, so the other one is not asked for."""
    check_stance_values(stance)
    if overlap is not None:
        depth = overlap.penetration(relative_pose(stance.left, stance.right))
        if depth > 0.0:
            raise StanceError(
                f"initial stance: the soles overlap (by at least {depth:.3g} m), no step lands so",
                stance,
            )
    area = params.landing_area
    if area is None:
        return
    tol = max(AREA_TOL, coordinate_rounding(stance))
    faults = []
    for swing in SIDES:
        seen = mirrored_in_support(stance, swing)
        outside = area.outside(seen, tol)
        if not outside:
            return
        mirrored = " (mirrored)" if swing == "right" else ""
        pose = ", ".join(f"{v:.6g}" for v in seen)
        faults.append(f"the {swing} foot seen from the other{mirrored} is ({pose}): "
                      f"{', '.join(outside)}")  # fmt: skip
    raise StanceError(
        "initial stance: no step could have produced it, neither foot lies in the landing area "
        f"seen from the other: {'; '.join(faults)}",
        stance,
    )


def check_canonical_stance(params: NavigatorParams, overlap: FootOverlap | None = None) -> None:
    """The precondition of the method (Sec. III: "it has to include the left foot configuration
    at the canonical stance"): each foot of the canonical stance lies strictly inside the landing
    area seen from the other (mirrored for the right foot), and the soles there are apart with a
    clearance. Otherwise the deadlock escape is not guaranteed: the walk starts, then stalls.
    "Strictly" and "apart" mean by more than `params.length_tol` (1e-8 of the step's scale):
    soles 1e-17 m apart deadlock on a turn. Raises ConfigError naming the field
    (landing_area.x / .y / .theta, or foot). overlap: the sole test of `params.foot`, if the
    caller has one already."""
    stance = canonical_stance(Pose2(0.0, 0.0, 0.0), params.p_fc, params.theta_fb)
    area = params.landing_area
    clearance = params.length_tol  # less than this is no room at all: no step could move
    if area is not None:
        for swing in SIDES:
            seen = mirrored_in_support(stance, swing)
            for name, value in zip(("x", "y", "theta"), seen, strict=True):
                lo, hi = getattr(area, name)
                if not lo + clearance < value < hi - clearance:
                    mirrored = ", mirrored," if swing == "right" else ""
                    raise ConfigError(
                        f"landing_area.{name}: must hold the canonical stance inside, but the "
                        f"{swing} foot seen from the other{mirrored} has {name} {value:.6g}, "
                        f"not strictly within [{lo:.6g}, {hi:.6g}]"
                    )
    if params.foot is not None:
        if overlap is None:
            overlap = FootOverlap(params.foot)
        gap = overlap.gap(relative_pose(stance.left, stance.right))
        if gap <= clearance:
            contact = "overlap" if gap < 0.0 else "touch"
            raise ConfigError(
                f"foot: the soles ({params.foot.length:g} x {params.foot.width:g} m) {contact} in "
                f"the canonical stance (clearance {gap:.3g} m); they need a gap of more than "
                f"{clearance:.3g} m to step and turn"
            )
