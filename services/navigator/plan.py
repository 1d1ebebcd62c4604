"""What the navigator is about to do, as published on railstep/navigator/plan (pure).

From the decision just made for the next step: the steps after it (the same method, the
command held: a target stays, a stick is re-applied from each planned step's COM), the virtual
rail that decision ran on, and the box the swing foot had to land in. World frame, m and rad.
"""

from __future__ import annotations

from collections.abc import Callable

from planar import Pose2, Stance, canonical_com_of_pivot, midpoint, other_side
from schemas import PlannedLandingArea, PlannedRail
from services.navigator.milestone import Milestone
from services.navigator.params import NavigatorParams
from services.navigator.planner import Navigator
from services.navigator.serialize import pose_list

PLAN_AHEAD = 8  # steps planned after the next one: ~4 s of walking, beyond any replan


def plan_ahead(
    navigator: Navigator,
    stance: Stance,
    target_from: Callable[[Stance], Pose2],
    steps: int = PLAN_AHEAD,
) -> list[Milestone]:
    """Up to `steps` decisions after `stance` (the feet after the next step), each from the
    previous one's feet and the target `target_from` gives for them; ends once the robot
    stands in the target's canonical stance. `navigator` is a scratch one: its state changes."""
    planned: list[Milestone] = []
    for _ in range(steps):
        navigator.set_target(target_from(stance))
        milestone = navigator.next_milestone(stance)
        if milestone.swing is None:
            break
        planned.append(milestone)
        stance = milestone.stance
    return planned


def rail_of(i: int, start: Stance, milestone: Milestone, params: NavigatorParams) -> PlannedRail:
    """The rail step `i` was decided on from `start`: from the stance's COM (eq. 14-15), or
    after a deadlock from the canonical COM of the pivot foot (eq. 23-26), to the target."""
    origin = midpoint(start.left, start.right)
    if milestone.escape and milestone.swing is not None:
        pivot = other_side(milestone.swing)
        origin = canonical_com_of_pivot(start.foot(pivot), pivot, params.p_fc, params.theta_fb)
    return PlannedRail(
        i=i,
        start=pose_list(origin),
        goal=pose_list(milestone.target),
        s=milestone.s,
        p_fc=(float(params.p_fc[0]), float(params.p_fc[1])),
        theta_fb=float(params.theta_fb),
    )


def landing_area_of(
    i: int, start: Stance, swing: str, params: NavigatorParams
) -> PlannedLandingArea | None:
    """The box the `swing` foot of step `i` lands in, in the support sole's frame (mirrored
    for a right swing foot); None for an unbounded landing area."""
    area = params.landing_area
    if area is None:
        return None
    support = start.foot(other_side(swing))
    if swing == "left":
        y, theta = area.y, area.theta
    else:  # the right foot's box in the left foot's frame is the mirror (x, -y, -theta)
        y, theta = (-area.y[1], -area.y[0]), (-area.theta[1], -area.theta[0])
    return PlannedLandingArea(
        i=i, swing=swing, support=pose_list(support), x=area.x, y=y, theta=theta
    )
