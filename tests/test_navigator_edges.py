"""The navigator at its edges (issue 17): initial stances, preconditions, huge and far inputs,
the `feasible` flag, one circular mean."""

from __future__ import annotations

import math

import pytest

from planar import (
    Pose2,
    Stance,
    canonical_stance,
    mean_yaw,
    midpoint,
    pose_distance,
    poses_close,
)
from services.navigator.baselines import neo_step
from services.navigator.errors import ConfigError, StanceError
from services.navigator.overlap import FootOverlap
from services.navigator.paper import paper_scenario
from services.navigator.params import FootShape, LandingArea, NavigatorParams
from services.navigator.planner import Navigator, plan
from services.navigator.self_consistent import self_consistent_step
from services.navigator.stance_check import (
    check_canonical_stance,
    check_initial_stance,
    mirrored_in_support,
    step_is_feasible,
)

ROBOT_AREA = NavigatorParams(
    p_fc=(0.0, 0.05),
    landing_area=LandingArea((-0.06, 0.10), (0.07, 0.16), (-0.35, 0.70)),
    foot=FootShape(0.10, 0.065),
)
SQUARE = Stance(Pose2(0.0, 0.05, 0.0), Pose2(0.0, -0.05, 0.0))


# --- initial stances: whatever a step could have produced -------------------------------------


def test_a_stance_the_navigator_produces_mid_walk_is_a_valid_initial_stance():
    fig11 = paper_scenario("fig11")
    first = plan(fig11.params, fig11.initial, fig11.targets, 1)[0][1]
    # After the first step (right foot forward and out) only that step's relation holds.
    area = fig11.params.landing_area
    assert area.contains(mirrored_in_support(first.stance, "right"))
    assert not area.contains(mirrored_in_support(first.stance, "left"))
    resumed = plan(fig11.params, first.stance, fig11.targets[1:], 5)
    whole = plan(fig11.params, fig11.initial, fig11.targets, 6)
    for a, b in zip(resumed[-1][1].stance, whole[-1][1].stance, strict=True):
        assert poses_close(a, b, 1e-12)


def test_every_stance_of_a_walk_is_accepted_as_an_initial_stance():
    fig13 = paper_scenario("fig13")
    overlap = FootOverlap(fig13.params.foot)
    for _, m in plan(fig13.params, fig13.initial, fig13.targets, fig13.steps):
        check_initial_stance(fig13.params, m.stance, overlap)


def test_a_stance_no_step_could_produce_is_refused_naming_the_relation():
    overlap = FootOverlap(ROBOT_AREA.foot)
    apart = Stance(Pose2(0.0, 0.40, 0.0), Pose2(0.0, -0.05, 0.0))
    with pytest.raises(StanceError, match=r"neither foot.*left foot.*y 0\.45 > 0\.16.*right"):
        check_initial_stance(ROBOT_AREA, apart, overlap)
    crossed = Stance(Pose2(0.0, 0.01, 0.0), Pose2(0.0, -0.01, 0.0))
    with pytest.raises(StanceError, match="soles overlap"):
        check_initial_stance(ROBOT_AREA, crossed, overlap)


# --- the precondition on the landing area and the soles ---------------------------------------


def test_an_area_without_the_canonical_yaw_is_refused_naming_the_face():
    params = NavigatorParams(
        p_fc=(0.0, 0.05), landing_area=LandingArea((-0.06, 0.10), (0.07, 0.16), (0.1, 0.5))
    )
    with pytest.raises(ConfigError, match=r"^landing_area\.theta: .*theta 0"):
        Navigator(params)


def test_the_right_foot_of_the_canonical_stance_is_checked_too():
    """With x_FC != 0 the right foot's canonical place, mirrored, is not the left foot's."""
    params = NavigatorParams(
        p_fc=(0.03, 0.05), landing_area=LandingArea((0.0, 0.10), (0.07, 0.16), (-0.3, 0.3))
    )
    with pytest.raises(ConfigError, match=r"^landing_area\.x: .*right foot.*x -0\.06"):
        check_canonical_stance(params)


def test_soles_that_touch_in_the_canonical_stance_are_refused():
    params = NavigatorParams(
        p_fc=(0.0, 0.05), landing_area=ROBOT_AREA.landing_area, foot=FootShape(0.10, 0.10)
    )
    with pytest.raises(ConfigError, match=r"^foot: .*touch"):
        Navigator(params)


def test_soles_a_rounding_error_apart_are_refused_too():
    """Found by hypothesis: feet 0.08 m apart, soles 0.08 m wide give a clearance of 1e-17 m,
    and a turn in place deadlocked."""
    p_fc = (0.0, 0.04000000000000001)
    with pytest.raises(ConfigError, match=r"^foot: .*touch.*more than 4e-10 m"):
        Navigator(NavigatorParams(p_fc=p_fc, foot=FootShape(0.125, 0.07999999999999999)))
    check_canonical_stance(NavigatorParams(p_fc=p_fc, foot=FootShape(0.125, 0.0799999)))


def test_the_sole_gap_is_the_distance_between_the_rectangles():
    overlap = FootOverlap(FootShape(0.10, 0.065))
    assert overlap.gap(Pose2(0.0, 0.10, 0.0)) == pytest.approx(0.035, abs=1e-12)
    assert overlap.gap(Pose2(0.20, 0.10, 0.0)) == pytest.approx(math.hypot(0.10, 0.035))
    assert overlap.gap(Pose2(0.0, 0.065, 0.0)) == 0.0
    assert overlap.gap(Pose2(0.0, 0.05, 0.0)) < 0.0
    # turned 90 deg: the probe's long side now reaches 0.05 m towards the support
    assert overlap.gap(Pose2(0.0, 0.10, math.pi / 2)) == pytest.approx(0.10 - 0.05 - 0.0325)


# --- huge and far inputs ----------------------------------------------------------------------


@pytest.mark.parametrize("method", ["self-consistent", "neo", "nishiwaki"])
@pytest.mark.parametrize("x", [1e155, 1e308, -1.5e9])
def test_targets_beyond_the_coordinate_limit_are_refused_as_input(method, x):
    navigator = Navigator(ROBOT_AREA, method)
    with pytest.raises(ValueError, match="target: .*within"):
        navigator.set_target(Pose2(x, 0.0, 0.0))


def test_stances_beyond_the_coordinate_limit_are_refused_as_input():
    navigator = Navigator(NavigatorParams(p_fc=(0.0, 0.05)))
    navigator.set_target(Pose2(0.0, 0.0, 0.0))
    with pytest.raises(StanceError, match="left foot: .*within"):
        navigator.next_milestone(Stance(Pose2(1e155, 0.0, 0.0), SQUARE.right))


def test_distances_between_huge_poses_do_not_overflow():
    assert pose_distance(Pose2(1e200, 0, 0), Pose2(-1e200, 0, 0), 0.05) == pytest.approx(2e200)


@pytest.mark.parametrize("method", ["self-consistent", "neo", "nishiwaki"])
def test_a_target_at_the_coordinate_limit_plans_finite_steps(method):
    steps = plan(NavigatorParams(p_fc=(0.0, 0.05)), SQUARE, [Pose2(1e9, -1e9, 3.0)], 6, method)
    assert all(math.isfinite(v) for _, m in steps for pose in (*m.stance, m.com) for v in pose)


@pytest.mark.parametrize("distance", [1e8, 1e9])
def test_a_target_far_away_is_walked_towards_with_full_strides_and_no_escape(distance):
    """The rail's zero and the root tolerances are relative to the rail's length: a rail of
    1e8 m is not a deadlock at every step, and the strides are those of a 1 m walk."""
    near = plan(ROBOT_AREA, SQUARE, [Pose2(1.0, 0.0, 0.0)], 6)
    far = plan(ROBOT_AREA, SQUARE, [Pose2(distance, 0.0, 0.0)], 6)
    assert not any(m.escape for _, m in far)
    assert all(m.feasible for _, m in far)
    for (_, a), (_, b) in zip(near[:4], far[:4], strict=True):
        assert a.swing == b.swing
        assert b.stance.left.x == pytest.approx(a.stance.left.x, abs=1e-6)
        assert b.stance.right.x == pytest.approx(a.stance.right.x, abs=1e-6)


# --- the feasible flag of the proposed method ---------------------------------------------------


def test_the_proposed_method_reports_a_landing_that_overlaps_the_other_sole():
    """Without the overlap test in the search the rail lands the foot on the other sole: the
    flag says so (it was a constant true)."""
    params = NavigatorParams(p_fc=(0.0, 0.05), foot=FootShape(0.10, 0.065))
    milestone = self_consistent_step(params, SQUARE, Pose2(0.0, 0.0, math.pi / 2))
    assert milestone.swing is not None
    assert not milestone.feasible
    assert not step_is_feasible(params, milestone.stance, milestone.swing, FootOverlap(params.foot))


def test_the_feasible_flag_of_the_proposed_method_is_the_landing_check():
    fig13 = paper_scenario("fig13")
    overlap = FootOverlap(fig13.params.foot)
    for _, m in plan(fig13.params, fig13.initial, fig13.targets, fig13.steps):
        if m.swing is not None:
            assert m.feasible == step_is_feasible(fig13.params, m.stance, m.swing, overlap)


# --- one circular mean --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("a", "b"), [(math.pi, 0.0), (0.0, -math.pi), (1.0, 1.0 - math.pi), (-2.5, 2.5), (0.3, -0.2)]
)
def test_the_circular_mean_does_not_depend_on_the_order(a, b):
    assert mean_yaw(a, b) == mean_yaw(b, a)
    mean = mean_yaw(a, b)
    assert -math.pi < mean <= math.pi
    # half way: equally far from both yaws along the circle
    assert abs(math.remainder(mean - a, math.tau)) == pytest.approx(
        abs(math.remainder(mean - b, math.tau)), abs=1e-12
    )


def test_with_feet_yaws_pi_apart_the_com_is_the_midpoint_the_next_decision_starts_from():
    params = NavigatorParams(p_fc=(0.0, 0.05))
    backwards = Stance(Pose2(0.0, 0.05, math.pi), Pose2(0.0, -0.05, 0.0))
    for _, m in plan(params, backwards, [Pose2(0.2, 0.0, 0.0)], 4):
        assert m.com == midpoint(m.stance.left, m.stance.right)
    after_left = Stance(Pose2(0.2, 0.05, 0.0), Pose2(0.0, -0.05, math.pi))
    assert midpoint(after_left.right, after_left.left) == midpoint(*after_left)


@pytest.mark.parametrize("yaw", [2.0, -2.0, 3.0, math.pi])
def test_neo_reports_the_target_as_the_desired_com_for_turns_over_half_pi(yaw):
    target = Pose2(0.0, 0.0, yaw)
    m = neo_step(NavigatorParams(p_fc=(0.0, 0.05)), SQUARE, target, "left")
    assert poses_close(m.com, target, 1e-12)  # (1)-(2), not the mean of the feet's yaws


def test_feet_a_hair_off_a_target_turned_a_hair_further_step_instead_of_deadlocking():
    """Found by hypothesis: the feet 5e-8 m and 1e-9 rad off the canonical stance of a target
    that turned by 8e-9 rad. They must step (or stand), never "no foot moves, not arrived":
    the move test and the arrival test measure alike."""
    params = NavigatorParams(
        p_fc=(0.0, 0.0625),
        landing_area=LandingArea((-0.0625, 0.0625), (0.0625, 0.1875), (-1.0, 1.0)),
        foot=FootShape(0.125, 0.0625),
    )
    stance = Stance(Pose2(0.0, 0.125, 0.0), Pose2(0.0, 0.0, 0.0))
    navigator = Navigator(params)
    for target in (Pose2(0.0, 0.0625, 3.1415917899787154), Pose2(0.0, 0.0625, 3.1415917982188466)):
        navigator.set_target(target)
        for _ in range(12):
            milestone = navigator.next_milestone(stance)
            if milestone.swing is None:
                break
            stance = milestone.stance
        assert milestone.swing is None
    goal = canonical_stance(navigator.target, params.p_fc, params.theta_fb)
    assert poses_close(stance.left, goal.left, 1e-9) and poses_close(stance.right, goal.right, 1e-9)
