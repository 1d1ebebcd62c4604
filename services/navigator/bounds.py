"""How many steps a held target takes: the bound the property tests hold the method to
(docs/navigator.md, "Step bound")."""

from __future__ import annotations

import math

from planar import (
    SIDES,
    Pose2,
    Stance,
    canonical_stance,
    midpoint,
    wrap_angle,
)
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams
from services.navigator.stance_check import mirrored_in_support


def canonical_margins(params: NavigatorParams) -> tuple[float, float]:
    """A stride (m) and a turn (rad) the feasible set always allows from the canonical stance.

    Seen from the support foot, the canonical place of each foot (the right one mirrored) may
    move by `stride` in position or `turn` in yaw and stay feasible: `stride` is the distance to
    the nearest x or y face of the landing area and, with soles, the clearance between the soles
    there (moving a sole by less than the gap cannot make it touch the other); `turn` is the
    distance to the nearest yaw face, and with soles the yaw change that keeps them apart
    (capped at pi). Both infinite only for the unbounded area without soles.
    """
    area = params.landing_area
    canonical = canonical_stance(Pose2(0.0, 0.0, 0.0), params.p_fc, params.theta_fb)
    seen = [mirrored_in_support(canonical, side) for side in SIDES]
    stride = turn = math.inf
    if area is not None:
        for x, y, theta in seen:
            stride = min(stride, x - area.x[0], area.x[1] - x, y - area.y[0], area.y[1] - y)
            turn = min(turn, theta - area.theta[0], area.theta[1] - theta)
    if params.foot is not None:  # soles close together step and turn less than the box allows
        stride = min(stride, FootOverlap(params.foot).gap(seen[0]))
        turn = min(_turn_clear_of_the_other_sole(params, pose, min(turn, math.pi)) for pose in seen)
    return stride, turn


def _turn_clear_of_the_other_sole(params: NavigatorParams, canonical: Pose2, turn: float) -> float:
    """The largest yaw change (rad, up to `turn`) of the canonical foot, both ways, that keeps
    the soles apart (bisected to 1e-3 rad)."""
    overlap = FootOverlap(params.foot)

    def clear(yaw: float) -> bool:
        return not any(
            overlap.overlaps_relative(Pose2(canonical.x, canonical.y, canonical.theta + sign * yaw))
            for sign in (1.0, -1.0)
        )

    if clear(turn):
        return turn
    lo, hi = 0.0, turn
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if clear(mid) else (lo, mid)
    return max(lo, 1e-3)


def steps_bound(params: NavigatorParams, stance: Stance, target: Pose2) -> int:
    """Steps to stand in the canonical stance of a held target, at most

        N = 2 + 2 * ceil(D / stride + PHI / turn)

    D (m), PHI (rad): the largest distance and yaw between the COM or a foot and its place in
    the target's canonical stance (world frame); stride, turn: `canonical_margins`, which count
    the soles' clearance for every area, the unbounded one included. Proved for the unbounded
    area without soles (N = 2); otherwise checked, not proved (docs/navigator.md, "Step bound";
    `tests/test_navigator_properties.py`).
    """
    goal = canonical_stance(target.wrapped(), params.p_fc, params.theta_fb)
    pairs = (
        (midpoint(stance.left, stance.right), target),
        (stance.left, goal.left),
        (stance.right, goal.right),
    )
    distance = max(math.hypot(a.x - b.x, a.y - b.y) for a, b in pairs)
    yaw = max(abs(wrap_angle(a.theta - b.theta)) for a, b in pairs)
    stride, turn = canonical_margins(params)
    return 2 + 2 * math.ceil(distance / stride + yaw / turn)
