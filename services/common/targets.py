"""Targets in the world frame: the one reading of a Target's ``frame``, and the workspace check.

A target in the ``"world"`` frame is (x m, y m, theta rad) in the world. One in the ``"robot"``
frame is (forward m, left m, turn rad) relative to the measured body pose at the time it is
read: the robot's floating base projected on the ground. The api, the navigator and the
operator all read targets through here, so they agree on where a relative target is.

Pure functions of messages: no bus, no clock.
"""

from __future__ import annotations

import math
from typing import Literal, Protocol

from planar import Pose2, compose, wrap_angle
from schemas import WORKSPACE_RADIUS_M, RobotState
from schemas.errors import RailstepError

RefusalKind = Literal["no_robot_state", "outside_workspace"]


class TargetLike(Protocol):
    """What a target is read from: a ``schemas.Target`` or the api's request body."""

    x: float
    y: float
    theta: float
    frame: str


class TargetRefused(RailstepError, ValueError):
    """A target that cannot be read as a world goal.

    ``kind``: "no_robot_state" (robot frame, no robot state yet) or "outside_workspace".
    ``target``: (x, y, theta) as asked, m and rad, in its own ``frame`` ("world" or "robot").
    ``world``: the world pose (m, rad) when it could be computed, else None.
    ``distance_m``: its distance from the world origin (m; inf when it overflowed), else None.
    ``radius_m``: the workspace radius checked against (m), else None.
    """

    def __init__(
        self,
        kind: RefusalKind,
        reason: str,
        target: tuple[float, float, float],
        frame: str,
        world: Pose2 | None = None,
        distance_m: float | None = None,
        radius_m: float | None = None,
    ) -> None:
        super().__init__(reason)
        self.kind, self.reason, self.target, self.frame = kind, reason, target, frame
        self.world, self.distance_m, self.radius_m = world, distance_m, radius_m


def body_pose(state: RobotState) -> Pose2:
    """The measured body pose: the floating base's x, y (m) and yaw (rad, wrapped), world."""
    x, y, _z, _roll, _pitch, yaw = state.base
    return Pose2(x, y, wrap_angle(yaw))


def world_pose(target: TargetLike, state: RobotState | None) -> Pose2:
    """``target`` as a world pose (x m, y m, theta rad wrapped to (-pi, pi]).

    A robot-frame target is composed with the body pose of ``state``; without a state it is
    refused (TargetRefused, kind "no_robot_state"). No workspace check: see `world_target`.
    """
    asked = (target.x, target.y, target.theta)
    if target.frame == "world":
        return Pose2(target.x, target.y, wrap_angle(target.theta))
    if state is None:
        raise TargetRefused(
            "no_robot_state",
            "a target in the robot frame needs a robot state: none yet",
            asked,
            target.frame,
        )
    return compose(body_pose(state), asked)


def distance_from_origin(x: float, y: float) -> float:
    """Planar distance (m) of the world point (x, y) from the world origin; inf on overflow."""
    return math.hypot(x, y)


def within_workspace(x: float, y: float, radius_m: float = WORKSPACE_RADIUS_M) -> bool:
    """True when the world point (x, y) m is finite and within ``radius_m`` of the origin."""
    return math.isfinite(x) and math.isfinite(y) and distance_from_origin(x, y) <= radius_m


def world_target(
    target: TargetLike, state: RobotState | None, radius_m: float = WORKSPACE_RADIUS_M
) -> Pose2:
    """``target`` as a world goal (m, rad), refused (TargetRefused) when it has no world pose
    yet or lies outside the workspace of ``radius_m`` (m) around the world origin."""
    world = world_pose(target, state)
    if not within_workspace(world.x, world.y, radius_m):
        distance = distance_from_origin(world.x, world.y)
        raise TargetRefused(
            "outside_workspace",
            f"target ({world.x:.6g}, {world.y:.6g}) m in the world frame is {distance:.6g} m "
            f"from the origin, beyond the workspace radius of {radius_m:g} m",
            (target.x, target.y, target.theta),
            target.frame,
            world,
            distance,
            radius_m,
        )
    return world
