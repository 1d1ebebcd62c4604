"""The navigator service's core: targets, stops and the operator's dead-man in; milestones out.

No Zenoh and no clock: every event carries `now` (s, the service's monotonic clock). The
pattern generator asks for step i from the feet it will stand on (measured support foot, the
swing foot's committed landing); the node answers, and answers again whenever the target
changes before that step starts, so a new target changes the next step that has not started.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from planar import Pose2, Stance, compose, midpoint
from schemas import Heartbeat, RobotState, StepRequest, StopCommand, Target
from schemas import Milestone as MilestoneMessage
from services.navigator.errors import TargetRejected
from services.navigator.milestone import Milestone
from services.navigator.params import NavigatorParams
from services.navigator.planner import Navigator
from services.navigator.serialize import pose_list


@dataclass
class DeadMan:
    """Armed by the first operator heartbeat; fires once when they stop for `timeout` s."""

    timeout: float
    last_beat: float | None = None

    def beat(self, now: float) -> None:
        self.last_beat = now

    def expired(self, now: float) -> bool:
        if self.last_beat is None or now - self.last_beat <= self.timeout:
            return False
        self.last_beat = None  # disarmed until the operator is back
        return True


# Measured feet never sit exactly in the canonical stance: closer than this (m, rad) is there.
MEASURED_ARRIVAL_TOL = 3e-3


@dataclass
class NavigatorNode:
    params: NavigatorParams
    workspace_radius: float = 10.0
    deadman: DeadMan = field(default_factory=lambda: DeadMan(timeout=0.5))
    arrival_tol: float = MEASURED_ARRIVAL_TOL
    navigator: Navigator = field(init=False)
    pending: StepRequest | None = field(default=None, init=False)
    robot: RobotState | None = field(default=None, init=False)
    _answered_swing: str | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.navigator = Navigator(self.params, arrival_tol=self.arrival_tol)

    def on_robot_state(self, state: RobotState) -> None:
        self.robot = state

    def on_target(self, target: Target) -> list[MilestoneMessage]:
        goal = self._world_target(target)
        if math.hypot(goal.x, goal.y) > self.workspace_radius:
            raise TargetRejected(
                f"target ({goal.x:.3f}, {goal.y:.3f}) m is outside the workspace of radius "
                f"{self.workspace_radius} m",
                (target.x, target.y, target.theta),
                target.frame,
            )
        self.navigator.set_target(goal)
        return self._answer_pending()

    def on_stop(self, _: StopCommand | None = None) -> list[MilestoneMessage]:
        """Finish the step in progress, then stand in the canonical stance where it ends."""
        stance = self._stance_after_current_step()
        if stance is None:
            return []
        self.navigator.set_target(midpoint(stance.left, stance.right))
        return self._answer_pending()

    def on_heartbeat(self, _: Heartbeat, now: float) -> None:
        self.deadman.beat(now)

    def on_tick(self, now: float) -> list[MilestoneMessage]:
        """Periodic check of the operator's dead-man."""
        return self.on_stop() if self.deadman.expired(now) else []

    def on_step_request(self, request: StepRequest) -> list[MilestoneMessage]:
        if self.pending is None or request.i != self.pending.i:
            self._answered_swing = None  # a new step: free to choose its foot
        self.pending = request
        return self._answer_pending()

    def _answer_pending(self) -> list[MilestoneMessage]:
        if self.pending is None or self.navigator.target is None:
            return []
        stance = Stance(Pose2(*self.pending.left), Pose2(*self.pending.right))
        # A replan keeps the announced foot: the pattern generator may already lean on it.
        milestone = self.navigator.next_milestone(stance, keep_swing=self._answered_swing)
        self._answered_swing = milestone.swing or self._answered_swing
        return [milestone_message(self.pending.i, milestone, self.pending.t)]

    def _stance_after_current_step(self) -> Stance | None:
        if self.pending is not None:
            return Stance(Pose2(*self.pending.left), Pose2(*self.pending.right))
        if self.robot is not None:
            left, right = self.robot.left_foot, self.robot.right_foot
            return Stance(Pose2(left[0], left[1], left[3]), Pose2(right[0], right[1], right[3]))
        return None

    def _world_target(self, target: Target) -> Pose2:
        local = Pose2(target.x, target.y, target.theta)
        if target.frame == "world":
            return local
        if self.robot is None:
            raise TargetRejected(
                "a target in the robot frame needs a robot state: none yet",
                (target.x, target.y, target.theta),
                target.frame,
            )
        x, y, _, _, _, yaw = self.robot.base
        return compose(Pose2(x, y, yaw), local)


def milestone_message(i: int, milestone: Milestone, t: float) -> MilestoneMessage:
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
