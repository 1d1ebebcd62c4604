"""How many steps a held target takes: the bound the property tests hold the method to."""

from __future__ import annotations

import math

from planar import (
    Pose2,
    Stance,
    canonical_stance,
    midpoint,
    relative_pose,
    wrap_angle,
)
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams


def canonical_margins(params: NavigatorParams) -> tuple[float, float]:
    """Distance (m) and yaw (rad) from the canonical left-in-right pose to the nearest faces of
    the landing area: a stride and a turn the area always allows from the canonical stance."""
    area = params.landing_area
    if area is None:
        return math.inf, math.inf
    canonical = canonical_stance(Pose2(0.0, 0.0, 0.0), params.p_fc, params.theta_fb)
    x, y, theta = relative_pose(canonical.left, canonical.right)
    stride = min(x - area.x[0], area.x[1] - x, y - area.y[0], area.y[1] - y)
    turn = min(theta - area.theta[0], area.theta[1] - theta)
    if params.foot is not None:  # soles close together turn less than the box allows
        turn = _turn_clear_of_the_other_sole(params, Pose2(x, y, theta), turn)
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

    D, PHI: the largest distance and yaw between the COM or a foot and its place in the target's
    canonical stance; stride, turn: `canonical_margins` (the turn also limited by the soles'
    clearance at the canonical stance). Two steps per stride or turn, plus two
    to square up. Not proven: it held on 20,000 random cases of the property tests (worst: 75% of
    the allowance; `tests/test_navigator_properties.py`).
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
