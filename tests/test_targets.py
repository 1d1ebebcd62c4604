"""The one target normaliser: a Target's frame read against the measured body, the workspace."""

import math

import pytest

from planar import Pose2
from schemas import WORKSPACE_RADIUS_M, RobotState, Target
from services.common.targets import (
    TargetRefused,
    body_pose,
    within_workspace,
    world_pose,
    world_target,
)
from tests.test_operator_core import robot_state as operator_robot_state


def robot_state(x: float = 1.0, y: float = 1.0, yaw: float = math.pi / 2) -> RobotState:
    """Standing at (x, y) m facing yaw rad."""
    return operator_robot_state(x, y, yaw)


def target(x: float, y: float, theta: float = 0.0, frame: str = "world") -> Target:
    return Target(t=0.0, x=x, y=y, theta=theta, frame=frame, source="api")


def test_a_world_target_is_its_own_world_pose_with_or_without_a_robot():
    assert world_pose(target(1.0, 2.0, 0.5), None) == Pose2(1.0, 2.0, 0.5)
    assert world_pose(target(1.0, 2.0, 0.5), robot_state()) == Pose2(1.0, 2.0, 0.5)


def test_a_robot_frame_target_is_composed_with_the_measured_body_pose():
    # Body at (1, 1) facing +y: one metre forward and a half turn lands at (1, 2) facing -y.
    x, y, theta = world_pose(target(1.0, 0.0, math.pi, "robot"), robot_state())
    assert (x, y, theta) == pytest.approx((1.0, 2.0, -math.pi / 2))
    assert body_pose(robot_state(yaw=math.pi)) == Pose2(1.0, 1.0, math.pi)


def test_a_robot_frame_target_without_a_robot_state_is_refused_with_its_data():
    with pytest.raises(TargetRefused, match="needs a robot state") as refused:
        world_target(target(0.5, 0.0, 0.1, "robot"), None)
    error = refused.value
    assert (error.kind, error.target, error.frame, error.world) == (
        "no_robot_state",
        (0.5, 0.0, 0.1),
        "robot",
        None,
    )


def test_the_workspace_is_a_closed_disc_of_the_contract_radius_about_the_origin():
    assert WORKSPACE_RADIUS_M == 10.0
    assert world_target(target(WORKSPACE_RADIUS_M, 0.0), None) == Pose2(10.0, 0.0, 0.0)
    with pytest.raises(TargetRefused, match="beyond the workspace radius of 10 m") as refused:
        world_target(target(8.0, 8.0), None)
    error = refused.value
    assert error.kind == "outside_workspace"
    assert error.world == Pose2(8.0, 8.0, 0.0)
    assert error.distance_m == pytest.approx(math.hypot(8.0, 8.0))
    assert error.radius_m == WORKSPACE_RADIUS_M
    assert world_target(target(1.5, 0.0), None, radius_m=2.0) == Pose2(1.5, 0.0, 0.0)


def test_a_robot_frame_target_is_checked_where_it_lands_in_the_world():
    # 9.5 m forward of a body at (1, 1) facing +y is (1, 10.5): outside, though 9.5 < 10.
    with pytest.raises(TargetRefused) as refused:
        world_target(target(9.5, 0.0, 0.0, "robot"), robot_state())
    assert refused.value.world is not None
    assert refused.value.world[:2] == pytest.approx((1.0, 10.5))


def test_overflowing_or_non_finite_points_are_outside():
    assert not within_workspace(math.inf, 0.0)
    assert not within_workspace(math.nan, 0.0, radius_m=math.inf)
    with pytest.raises(TargetRefused):
        world_target(target(1e308, 1e308), None)
