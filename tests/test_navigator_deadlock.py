"""Sec. III's deadlock (Fig. 6) and its escape by the pivot foot's canonical COM (23)-(26)."""

from __future__ import annotations

from planar import Pose2, Stance, canonical_com_of_pivot, midpoint
from services.navigator.bounds import steps_bound
from services.navigator.feasible import largest_feasible_s
from services.navigator.overlap import FootOverlap
from services.navigator.params import FootShape, LandingArea, NavigatorParams
from services.navigator.planner import Navigator
from services.navigator.rail import VirtualRail
from services.navigator.self_consistent import S_EPS
from services.navigator.stance_check import mirrored_in_support

ROBOT_AREA = NavigatorParams(
    p_fc=(0.0, 0.05),
    landing_area=LandingArea((-0.06, 0.10), (0.07, 0.16), (-0.35, 0.70)),
    foot=FootShape(0.10, 0.065),
)
# The left foot slipped behind and turned out of the area; the operator asks for a right turn.
SLIPPED = Stance(Pose2(-0.10, 0.07, -0.70), Pose2(0.0, 0.0, 0.0))
TURN_RIGHT = Pose2(0.0, 0.0, -1.5)


def test_fig6a_the_virtual_rail_misses_the_landing_area_of_both_feet():
    overlap = FootOverlap(ROBOT_AREA.foot)
    rail = VirtualRail(midpoint(SLIPPED.left, SLIPPED.right), TURN_RIGHT)
    for side, support in (("left", SLIPPED.right), ("right", SLIPPED.left)):
        s = largest_feasible_s(rail, side, support, ROBOT_AREA, overlap)
        assert s is None or s <= S_EPS


def test_fig6b_c_the_rail_from_the_pivot_foot_canonical_com_meets_the_area():
    navigator = Navigator(ROBOT_AREA)
    navigator.set_target(TURN_RIGHT)
    escape = navigator.next_milestone(SLIPPED)
    assert escape.escape and escape.feasible
    pivot = "left" if escape.swing == "right" else "right"
    assert escape.stance.foot(pivot) == SLIPPED.foot(pivot)
    start = canonical_com_of_pivot(SLIPPED.foot(pivot), pivot, ROBOT_AREA.p_fc, 0.0)
    rail = VirtualRail(start, TURN_RIGHT)
    assert escape.stance.foot(escape.swing) == rail.foot(escape.swing, escape.s, (0.0, 0.05), 0.0)
    assert ROBOT_AREA.landing_area.contains(mirrored_in_support(escape.stance, escape.swing))


def test_after_the_escape_the_held_target_is_reached_within_the_bound():
    navigator = Navigator(ROBOT_AREA)
    navigator.set_target(TURN_RIGHT)
    stance = SLIPPED
    for _ in range(steps_bound(ROBOT_AREA, SLIPPED, TURN_RIGHT)):
        milestone = navigator.next_milestone(stance)
        if milestone.swing is None:
            break
        assert milestone.feasible
        stance = milestone.stance
    assert milestone.swing is None
    assert midpoint(stance.left, stance.right) == milestone.com
