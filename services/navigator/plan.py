"""What the navigator is about to do, as published on railstep/navigator/plan (pure).

From the decision just made for the next step: the steps after it (the same method, the
command held: a target stays, a stick is re-applied from each planned step's COM), the virtual
rail that decision ran on, and the box the swing foot had to land in. World frame, m and rad.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from planar import Pose2, Stance, canonical_com_of_pivot, midpoint, other_side
from schemas import Milestone as MilestoneMessage
from schemas import NavigatorPlan, PlannedLandingArea, PlannedRail
from services.navigator.milestone import Milestone
from services.navigator.params import NavigatorParams
from services.navigator.planner import Navigator
from services.navigator.serialize import pose_list

PLAN_AHEAD = 4  # steps planned after the next one: ~2 s of walking, what the monitor draws

EMPTY_PLAN = NavigatorPlan(t=0.0, steps=(), rail=None, landing_area=None, command=None)


@dataclass(frozen=True)
class PlanInput:
    """What a plan is made from, taken from the navigator at one decision (immutable, so the
    plan can be built off the navigator's event loop).

    i, start, decision: the step just decided, the stance it starts from, the decision;
    answer: that decision as published; walked: the answer of the step being walked, if it
    still is; target_from: the target of a stance (the target held, or the stick re-applied);
    command: what drives the walk.
    """

    i: int
    start: Stance
    decision: Milestone
    answer: MilestoneMessage
    walked: MilestoneMessage | None
    target_from: Callable[[Stance], Pose2]
    command: str | None


def build_plan(
    source: PlanInput, navigator: Navigator, params: NavigatorParams, ahead: int = PLAN_AHEAD
) -> NavigatorPlan:
    """The NavigatorPlan of `source`: the step walked, the one decided and `ahead` more with
    the command held (from the scratch `navigator`), the decided step's rail and landing box.
    Only steps with a swing foot: empty when standing with nothing to do."""
    steps = [source.walked] if source.walked is not None else []
    rail = landing_area = None
    decision, i = source.decision, source.i
    if decision.swing is not None:
        steps.append(source.answer)
        rail = rail_of(i, source.start, decision, params)
        landing_area = landing_area_of(i, source.start, decision.swing, params)
        for k, step in enumerate(plan_ahead(navigator, decision.stance, source.target_from, ahead)):
            steps.append(step_message(i + 1 + k, step, source.answer.t))
    return NavigatorPlan(
        t=source.answer.t,
        steps=tuple(steps),
        rail=rail,
        landing_area=landing_area,
        command=source.command,  # type: ignore[arg-type]
    )


def step_message(i: int, milestone: Milestone, t: float) -> MilestoneMessage:
    """A decision for step `i` as the Milestone message published for it, stamped `t`."""
    return MilestoneMessage(
        t=t,
        i=i,
        swing=milestone.swing,
        left=pose_list(milestone.stance.left),
        right=pose_list(milestone.stance.right),
        com=pose_list(milestone.com),
        target=pose_list(milestone.target),
        s=milestone.s,
        feasible=milestone.feasible,
        escape=milestone.escape,
    )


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
