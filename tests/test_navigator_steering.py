"""Steering: the stick -> target mapping (pure) and the navigator node driven by a stick."""

from __future__ import annotations

import math

import pytest

from planar import (
    Pose2,
    Stance,
    canonical_stance,
    midpoint,
    poses_close,
    relative_pose,
    wrap_angle,
)
from schemas import Heartbeat, Milestone, Steer, StepRequest, StopCommand, Target
from services.navigator.errors import ConfigError
from services.navigator.node import DeadMan, NavigatorNode
from services.navigator.overlap import FootOverlap
from services.navigator.params import LandingArea, NavigatorParams
from services.navigator.plan import PLAN_AHEAD
from services.navigator.robot_params import robot_navigator_params
from services.navigator.stance_check import step_is_feasible
from services.navigator.steering import steer_target, stick_displacement, stick_scale

PARAMS = robot_navigator_params()
AREA = PARAMS.landing_area
SCALE = stick_scale(PARAMS)
START = canonical_stance(Pose2(0.0, 0.0, 0.0), PARAMS.p_fc, PARAMS.theta_fb)
OVERLAP = FootOverlap(PARAMS.foot)


def stick(x=0.0, y=0.0, yaw=0.0, t=1.0) -> Steer:
    return Steer(t=t, x=x, y=y, yaw=yaw, source="test")


def request(i: int, stance: Stance) -> StepRequest:
    return StepRequest(t=0.5 * i, i=i, left=tuple(stance.left), right=tuple(stance.right))


def stance_of(milestone: Milestone) -> Stance:
    return Stance(Pose2(*milestone.left), Pose2(*milestone.right))


def milestones(replies) -> list[Milestone]:
    return [m for m in replies if isinstance(m, Milestone)]


def stops(replies) -> list[StopCommand]:
    return [m for m in replies if isinstance(m, StopCommand)]


def walk(node: NavigatorNode, stance: Stance, first: int, steps: int) -> tuple[Stance, list]:
    """Answer `steps` step requests as the pattern generator would, each from the last plan."""
    walked = []
    for i in range(first, first + steps):
        [milestone] = milestones(node.on_step_request(request(i, stance)))
        if milestone.swing is not None:
            assert step_is_feasible(PARAMS, stance_of(milestone), milestone.swing, OVERLAP), i
        walked.append(milestone)
        stance = stance_of(milestone)
    return stance, walked


# -- the mapping -------------------------------------------------------------------------------


def test_a_full_stick_is_the_landing_area_at_the_canonical_stance():
    p_fc_y = PARAMS.p_fc[1]
    assert SCALE.forward == pytest.approx(AREA.x[1], abs=1e-6)
    assert SCALE.backward == pytest.approx(-AREA.x[0], abs=1e-6)
    assert SCALE.left == pytest.approx(AREA.y[1] - 2 * p_fc_y, abs=1e-6)
    assert SCALE.right == pytest.approx(SCALE.left, abs=1e-9)  # the area is mirrored
    assert SCALE.cw == pytest.approx(SCALE.ccw, abs=1e-9)
    # the turn: the box allows 0.70 rad of toe-out, the feet coming together (y_lo) less,
    # the soles' clearance less still
    without_soles = stick_scale(NavigatorParams(PARAMS.p_fc, 0.0, AREA))
    assert without_soles.ccw == pytest.approx(math.acos(AREA.y[0] / p_fc_y - 1.0), abs=1e-6)
    assert 0.1 < SCALE.ccw < without_soles.ccw < AREA.theta[1]


@pytest.mark.parametrize("axis", ["forward", "backward", "left", "right", "ccw", "cw"])
def test_at_the_maximum_a_foot_can_lead_into_the_displaced_stance_and_beyond_none_can(axis):
    def displaced(a: float) -> Pose2:
        return {
            "forward": Pose2(a, 0, 0),
            "backward": Pose2(-a, 0, 0),
            "left": Pose2(0, a, 0),
            "right": Pose2(0, -a, 0),
            "ccw": Pose2(0, 0, a),
            "cw": Pose2(0, 0, -a),
        }[axis]

    def leads(a: float) -> bool:
        there = canonical_stance(displaced(a), PARAMS.p_fc, PARAMS.theta_fb)
        return any(
            step_is_feasible(PARAMS, START.with_foot(side, there.foot(side)), side, OVERLAP)
            for side in ("left", "right")
        )

    top = getattr(SCALE, axis)
    assert all(leads(top * k / 50) for k in range(51))
    assert not leads(top + 1e-4)


def test_the_stick_displaces_the_com_in_its_body_frame():
    assert stick_displacement(SCALE, 1.0, -0.5, 0.25) == pytest.approx(
        (SCALE.forward, -0.5 * SCALE.right, 0.25 * SCALE.ccw)
    )
    assert stick_displacement(SCALE, -1.0, 0.0, -1.0) == pytest.approx(
        (-SCALE.backward, 0.0, -SCALE.cw)
    )
    facing_left = Pose2(1.0, 2.0, math.pi / 2)
    target = steer_target(facing_left, SCALE, 1.0, 0.0, 0.0)  # forward is +y in the world
    assert target == pytest.approx((1.0, 2.0 + SCALE.forward, math.pi / 2))
    turned = steer_target(Pose2(0.0, 0.0, 3.0), SCALE, 0.0, 0.0, 1.0)
    assert -math.pi < turned.theta <= math.pi  # wrapped


def test_an_unbounded_landing_area_has_no_stick_scale():
    with pytest.raises(ConfigError, match="bounded landing area"):
        stick_scale(NavigatorParams(PARAMS.p_fc))


# -- the node ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "axes",
    [
        (1.0, 0.0, 0.0),
        (-1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, -1.0),
        (1.0, 1.0, 1.0),
        (0.5, -1.0, 0.3),
    ],  # fmt: skip
)
def test_a_held_stick_walks_on_step_after_step_every_landing_feasible(axes):
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    [first] = milestones(node.on_steer(stick(*axes), now=0.0))
    assert first.i == 1 and first.swing is not None
    stance, walked = walk(node, stance_of(first), 2, 16)
    assert all(m.swing is not None and m.feasible for m in walked)  # never stands, never stuck
    assert walked[-1].swing != walked[-2].swing  # alternating feet, not shuffling one
    moved = relative_pose(midpoint(stance.left, stance.right), Pose2(0.0, 0.0, 0.0))
    x, y, yaw = axes
    if x:
        assert math.copysign(1.0, moved.x if not yaw else x) == math.copysign(1.0, x)
    coms = [Pose2(0.0, 0.0, 0.0), *(Pose2(*m.com) for m in walked)]
    turned = sum(wrap_angle(b.theta - a.theta) for a, b in zip(coms, coms[1:], strict=False))
    if yaw and not x and not y:
        assert abs(turned) > 2.0 and math.copysign(1.0, turned) == yaw
    assert math.hypot(moved.x, moved.y) + abs(turned) > 0.3


def test_a_full_forward_stick_walks_two_thirds_of_its_reach_per_step():
    """Re-targeting from each step's COM, the stride settles where the rail is not clipped."""
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    stance, walked = walk(node, START, 1, 20)
    advance = walked[-1].com[0] - walked[-3].com[0]
    assert advance / 2 == pytest.approx(2 * SCALE.forward / 3, rel=0.02)
    assert walked[-1].s == pytest.approx(1.0)


def test_releasing_the_stick_stops_in_the_canonical_stance_and_says_so():
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0, 0.3), now=0.0)
    stance, _ = walk(node, START, 1, 6)
    node.on_step_request(request(7, stance))
    released = node.on_steer(stick(), now=0.1)
    [stop] = stops(released)
    assert stop.source == "navigator" and "released" in stop.reason
    [standing] = milestones(released)
    here = midpoint(stance.left, stance.right)
    assert standing.target == pytest.approx(tuple(here))
    final, after = walk(node, stance, 7, 4)
    assert after[-1].swing is None
    goal = canonical_stance(here, PARAMS.p_fc, PARAMS.theta_fb)
    assert poses_close(final.left, goal.left, 1e-6) and poses_close(final.right, goal.right, 1e-6)
    assert node.on_steer(stick(), now=0.2) == []  # released twice: nothing more to stop


def test_a_stick_stream_silent_for_half_a_second_stops_the_robot():
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    node.on_steer(stick(1.0), now=0.3)
    assert node.on_tick(0.7) == []
    replies = node.on_tick(0.81)
    [stop] = stops(replies)
    assert "stream lost" in stop.reason
    assert milestones(replies)[0].target[:2] == pytest.approx((0.0, 0.0))
    assert node.on_tick(2.0) == []  # once


def test_a_stick_change_reshapes_the_step_not_started_and_a_repeat_is_silent():
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(4, START))
    [ahead] = milestones(node.on_steer(stick(1.0), now=0.0))
    assert node.on_steer(stick(1.0, t=1.02), now=0.02) == []  # same stick: nothing to replan
    [left] = milestones(node.on_steer(stick(0.0, 1.0), now=0.04))
    assert left.i == ahead.i == 4
    assert left.target[1] == pytest.approx(SCALE.left) and ahead.target[0] > 0.08


def test_the_newest_of_target_stick_and_stop_wins():
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    [to_target] = milestones(node.on_target(Target(t=1.0, x=-0.3, y=0.2, source="test")))
    assert to_target.target == pytest.approx((-0.3, 0.2, 0.0))
    assert node.steer is None
    assert node.on_tick(5.0) == []  # a target needs no stick stream
    [steered] = milestones(node.on_steer(stick(0.0, 0.0, 1.0), now=5.0))
    assert steered.target == pytest.approx((0.0, 0.0, SCALE.ccw))
    [stopped] = milestones(node.on_stop(StopCommand(t=1.0, source="api")))
    assert stopped.target == pytest.approx((0.0, 0.0, 0.0))
    # the stick still held after the stop is ignored: the stop must stand
    assert node.on_steer(stick(0.0, 0.0, 0.9), now=5.1) == []
    assert node.on_steer(stick(), now=5.2) == []  # released (nothing to stop)
    [again] = milestones(node.on_steer(stick(0.0, 0.0, 0.9), now=5.3))
    assert again.target[2] == pytest.approx(0.9 * SCALE.ccw)


def test_a_stick_stream_that_paused_walks_again_after_a_stop():
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    node.on_stop(StopCommand(t=1.0, source="operator"))
    assert node.on_steer(stick(1.0), now=0.2) == []
    assert milestones(node.on_steer(stick(1.0), now=0.8))  # a new stream: a new command


def test_the_operators_deadman_stops_a_stick_and_holds_it_off():
    node = NavigatorNode(PARAMS, deadman=DeadMan(timeout=0.5))
    node.on_heartbeat(Heartbeat(t=0.0, source="op", seq=0), now=0.0)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    for k in range(1, 10):  # the stick keeps streaming, the heartbeats stopped
        now = 0.1 * k
        replies = node.on_steer(stick(1.0), now=now) + node.on_tick(now)
        if now <= 0.5:
            assert replies == []
        elif now < 0.65:
            [stop] = stops(replies)
            assert "heartbeat" in stop.reason
        else:
            assert replies == []  # held off until the stick comes back to centre


def test_the_nodes_own_stop_heard_back_changes_nothing():
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    [stop, _] = node.on_steer(stick(), now=0.1)
    [walking] = milestones(node.on_steer(stick(0.5), now=0.2))
    assert node.on_stop(stop) == []  # the echo of the release must not stop the new stick
    assert node.steer is not None and walking.swing is not None


def test_a_stick_before_any_feet_waits_for_the_first_step_request():
    node = NavigatorNode(PARAMS)
    assert node.on_steer(stick(1.0), now=0.0) == []
    [first] = milestones(node.on_step_request(request(1, START)))
    assert first.target == pytest.approx((SCALE.forward, 0.0, 0.0))


def test_with_an_unbounded_area_a_stick_is_refused_not_walked():
    from services.navigator.node import TargetRejected

    node = NavigatorNode(
        NavigatorParams(PARAMS.p_fc, 0.0, LandingArea((-1, 1), (0.05, 1), (-1, 1)))
    )
    node.on_step_request(request(1, START))
    assert milestones(node.on_steer(stick(1.0), now=0.0))
    unbounded = NavigatorNode(NavigatorParams(PARAMS.p_fc))
    with pytest.raises(TargetRejected, match="bounded"):
        unbounded.on_steer(stick(1.0), now=0.0)


def test_the_sticks_own_sender_stopping_does_not_hold_its_next_stick_off():
    """The keyboard operator's k then i: its stop, then a new press, walks at once."""
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    node.on_stop(StopCommand(t=1.0, source="test", reason="stop key"))
    [walking] = milestones(node.on_steer(stick(1.0), now=0.1))
    assert walking.target[0] == pytest.approx(SCALE.forward)


# -- the plan ----------------------------------------------------------------------------------


def test_the_plan_is_the_step_walked_the_one_decided_and_those_after_it():
    node = NavigatorNode(PARAMS)
    assert node.plan().steps == () and node.plan().rail is None  # nothing to do yet
    node.on_step_request(request(1, START))
    node.on_steer(stick(1.0), now=0.0)
    stance, _ = walk(node, START, 1, 3)  # answered 1..3; the robot walks 3, asks for 4
    [decided] = milestones(node.on_step_request(request(4, stance)))
    plan = node.plan()
    assert plan.command == "steer"
    assert [m.i for m in plan.steps][:2] == [3, 4] and plan.steps[1] == decided
    assert len(plan.steps) == 2 + PLAN_AHEAD  # a held stick never arrives: the whole horizon
    assert all(m.swing is not None and m.feasible for m in plan.steps)
    assert plan.steps[2].target[0] > decided.target[0]  # the stick re-applied ahead
    assert plan.rail.i == 4 and plan.rail.start == pytest.approx(tuple(midpoint(*stance)))
    assert plan.rail.goal == decided.target and plan.rail.s == decided.s
    assert plan.rail.p_fc == PARAMS.p_fc
    area = plan.landing_area
    assert area.i == 4 and area.swing == decided.swing
    landed = Pose2(*(decided.left if decided.swing == "left" else decided.right))
    seen = relative_pose(landed, Pose2(*area.support))
    assert area.x[0] <= seen.x <= area.x[1] and area.y[0] <= seen.y <= area.y[1]
    assert area.theta[0] - 1e-9 <= seen.theta <= area.theta[1] + 1e-9


def test_a_target_plan_ends_in_its_canonical_stance_and_a_stop_empties_it():
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(1, START))
    node.on_target(Target(t=1.0, x=0.12, y=0.02, theta=0.2, source="test"))
    plan = node.plan()
    assert plan.command == "target" and 2 <= len(plan.steps) <= 1 + PLAN_AHEAD
    last = plan.steps[-1]
    goal = canonical_stance(Pose2(0.12, 0.02, 0.2), PARAMS.p_fc, PARAMS.theta_fb)
    assert poses_close(Pose2(*last.left), goal.left, 3e-3)
    assert poses_close(Pose2(*last.right), goal.right, 3e-3)
    node.on_stop(StopCommand(t=2.0, source="api"))
    stopped = node.plan()
    assert stopped.command == "stop" and stopped.steps == () and stopped.rail is None
