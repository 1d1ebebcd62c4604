"""The navigator service's core: targets, sticks, stops and the operator's dead-man in;
milestones and the stops it decides itself out.

No Zenoh and no clock: every event carries `now` (s, the service's monotonic clock). The
pattern generator asks for step i from the feet it will stand on (measured support foot, the
swing foot's committed landing); the node answers, and answers again whenever the target
changes before that step starts, so a new target changes the next step that has not started.

Three commands drive it, the newest winning: a pose target, a stick (`Steer`, re-turned into
a target at every decision: the desired COM the step starts from displaced by the stick,
`services.navigator.steering`) and a stop. A centred stick, a stick stream silent for
`steer_timeout` s and the operator's dead-man stop the robot; the node publishes those stops
(`StopCommand`, source "navigator") so that every stop is on railstep/stop. After a stop by
anyone but the stick's own sender (another client, the dead-man), that stick is ignored until
it is released (centred) or its stream pauses for `steer_timeout`: such a stop must not be
undone by the next frame of a stream already running.

Its goal memory (`goal`, a NavigatorGoal: the target, stick or stop it steers by and whether
an operator's dead-man is armed) is latched on the bus; a navigator that (re)starts takes it
over with `resume`: a target is walked on (once an operator's heartbeat is heard, if the
dead-man was armed: none within its timeout is a stop), a stop stays a stop, and a stick is
a stop once older than `steer_timeout`, as a stick stream gone silent always is.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Literal

from planar import Pose2, Stance, midpoint
from schemas import (
    HEARTBEAT_TIMEOUT_S,
    STEER_TIMEOUT_S,
    WORKSPACE_RADIUS_M,
    Heartbeat,
    HeldStick,
    Message,
    NavigatorGoal,
    NavigatorPlan,
    RobotState,
    Steer,
    StepRequest,
    StopCommand,
    Target,
)
from schemas import Milestone as MilestoneMessage
from schemas.keys import NAVIGATOR_SERVICE
from services.common.targets import TargetRefused, world_target
from services.navigator.errors import TargetRejected
from services.navigator.milestone import Milestone
from services.navigator.params import NavigatorParams
from services.navigator.plan import EMPTY_PLAN, PlanInput, build_plan, step_message
from services.navigator.planner import Navigator
from services.navigator.steering import StickScale, steer_target, stick_scale


@dataclass
class DeadMan:
    """Armed by the first operator heartbeat; fires once when they stop for `timeout` s."""

    timeout: float
    last_beat: float | None = None

    @property
    def armed(self) -> bool:
        """An operator's heartbeats are being heard: their silence will stop the robot."""
        return self.last_beat is not None

    def beat(self, now: float) -> None:
        """An operator heartbeat at ``now`` (s, monotonic): armed, and the silence restarts."""
        self.last_beat = now

    def expired(self, now: float) -> bool:
        """True once when armed and silent for over ``timeout`` s at ``now``; then disarmed."""
        if self.last_beat is None or now - self.last_beat <= self.timeout:
            return False
        self.last_beat = None  # disarmed until the operator is back
        return True


# Measured feet never sit exactly in the canonical stance: closer than this (m, rad) is there.
MEASURED_ARRIVAL_TOL = 3e-3


# Stops the node publishes and may hear back on railstep/stop: the last few are remembered.
OWN_STOPS_KEPT = 8
ANSWERS_KEPT = 4  # answered steps remembered: the plan starts with the one being walked

Command = Literal["target", "steer", "stop"]


@dataclass
class NavigatorNode:
    """The navigator's event handling; each `on_*` returns the messages to publish
    (Milestones, and the StopCommands the node decides itself)."""

    params: NavigatorParams
    workspace_radius: float = WORKSPACE_RADIUS_M
    deadman: DeadMan = field(default_factory=lambda: DeadMan(timeout=HEARTBEAT_TIMEOUT_S))
    arrival_tol: float = MEASURED_ARRIVAL_TOL
    steer_timeout: float = STEER_TIMEOUT_S
    navigator: Navigator = field(init=False)
    pending: StepRequest | None = field(default=None, init=False)
    robot: RobotState | None = field(default=None, init=False)
    steer: Steer | None = field(default=None, init=False)  # the stick driving the walk
    _answered_swing: str | None = field(default=None, init=False)
    _steer_at: float | None = field(default=None, init=False)  # last stick heard (now, s)
    _stick_latched: bool = field(default=False, init=False)  # a stop holds the stick off
    _own_stops: deque[StopCommand] = field(
        default_factory=lambda: deque(maxlen=OWN_STOPS_KEPT), init=False
    )
    command: Command | None = field(default=None, init=False)  # what drives the walk
    _answers: dict[int, MilestoneMessage] = field(default_factory=dict, init=False)
    # a resumed target held back until the operator's first heartbeat (`resume`)
    _until_beat: Target | None = field(default=None, init=False)
    # the last decision: its step, the stance it started from, what it decided
    _decision: tuple[int, Stance, Milestone] | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.navigator = Navigator(self.params, arrival_tol=self.arrival_tol)
        # computed now (tens of ms), not on the first stick, whose answer must be quick
        bounded = self.params.landing_area is not None
        self._scale: StickScale | None = stick_scale(self.params) if bounded else None

    @property
    def stick_scale(self) -> StickScale:
        """What a full stick means for these parameters (`steering.stick_scale`); ConfigError
        for an unbounded landing area."""
        if self._scale is None:
            return stick_scale(self.params)  # raises: there is no scale to be had
        return self._scale

    def on_robot_state(self, state: RobotState) -> None:
        """The newest measured robot state (for robot-frame targets and stops between steps)."""
        self.robot = state

    def on_target(self, target: Target) -> list[Message]:
        """Steer to ``target`` (read in the world frame, within the workspace), or refuse it
        with TargetRejected; the answer to a pending step request, if any."""
        goal = self._world_goal(target)
        self._until_beat = None
        self.steer = None  # the newest command wins
        self.command = "target"
        self.navigator.set_target(goal)
        return self._answer_pending()

    def _world_goal(self, target: Target) -> Pose2:
        """``target`` in the world frame, within the workspace; TargetRejected otherwise."""
        try:
            return world_target(target, self.robot, self.workspace_radius)
        except TargetRefused as refused:
            raise TargetRejected(_refusal_text(refused), refused.target, refused.frame) from refused

    def on_steer(self, steer: Steer, now: float) -> list[Message]:
        """A stick: walk where it points, from the next step that has not started; a centred
        stick stops a walk it drives (and is nothing otherwise)."""
        resumed = self._steer_at is None or now - self._steer_at > self.steer_timeout
        self._steer_at = now
        if steer.centred:
            stopped = (
                []
                if self.steer is None
                else self._stop_here(now, f"stick released ({steer.source})")
            )
            self._stick_latched = False  # released: the next stick walks again
            return stopped
        if self._stick_latched and not resumed:
            return []  # held through a stop: it must come back to centre first
        self._stick_latched = False
        if self.steer is not None and _same_stick(self.steer, steer):
            self.steer = steer  # the same stick again: nothing to replan
            return []
        if self._scale is None:
            reason = "steering needs a bounded landing area: the stick scales with it"
            raise TargetRejected(reason, (steer.x, steer.y, steer.yaw), "robot")
        self._until_beat = None
        self.steer = steer
        self.command = "steer"
        if not self._target_from_stick():
            return []  # no feet known yet: the first step request will use the stick
        return self._answer_pending()

    def on_stop(self, stop: StopCommand | None = None) -> list[Message]:
        """Finish the step in progress, then stand in the canonical stance where it ends."""
        if stop is not None and stop in self._own_stops:
            return []  # our own stop heard back: already done
        # A stop from anyone but the stick's own sender (another client, the dead-man) holds
        # that stick off; its sender stopping means its next stick is a new command.
        if self.steer is not None and (stop is None or stop.source != self.steer.source):
            self._stick_latched = True
        self._until_beat = None
        self.steer = None
        self.command = "stop"
        stance = self._stance_after_current_step()
        if stance is None:
            return []
        self.navigator.set_target(midpoint(stance.left, stance.right))
        return self._answer_pending()

    def on_heartbeat(self, _: Heartbeat, now: float) -> list[Message]:
        """An operator heartbeat at ``now`` (s, monotonic): feeds the dead-man, and sets off a
        resumed target that waited for the operator (`resume`)."""
        self.deadman.beat(now)
        if self._until_beat is None:
            return []
        return self.on_target(self._until_beat)

    def resume(self, goal: NavigatorGoal | None, age: float, now: float) -> list[Message]:
        """Take over the goal memory of the navigator before this one: ``goal`` as latched
        (None: there was none), published ``age`` s ago (wall clock), at ``now`` (s,
        monotonic). A target is walked on (a robot-frame one was stored resolved to world);
        a stop stays a stop; a stick is given the age it has, so one older than
        `steer_timeout` stops here as a lost stick stream does. If the dead-man was armed,
        it is armed anew from ``now``: a target waits for the operator's next heartbeat, and
        `on_tick` stops the robot if none comes within the dead-man's timeout. TargetRejected
        for a target outside this navigator's workspace (nothing resumed)."""
        if goal is None:
            return []
        if goal.deadman_armed:
            self.deadman.beat(now)  # the old one's last beat is unknown: the silence starts now
        if goal.command == "target" and goal.target is not None:
            x, y, theta = goal.target
            target = Target(t=0.0, x=x, y=y, theta=theta, frame="world", source=NAVIGATOR_SERVICE)
            if not goal.deadman_armed:
                return self.on_target(target)
            self._world_goal(target)  # refused now if outside the workspace, not after the wait
            self._until_beat = target  # nothing to walk to until the operator beats
            self.command = "target"
            return []
        if goal.command == "steer" and goal.stick is not None:
            stick = goal.stick
            self.steer = Steer(t=0.0, x=stick.x, y=stick.y, yaw=stick.yaw, source=stick.source)
            self.command = "steer"
            self._steer_at = now - max(0.0, age)
            return self.on_tick(now)
        if goal.command == "stop":
            return self.on_stop()
        return []

    def goal(self, t: float) -> NavigatorGoal:
        """The goal memory now, stamped ``t`` (s, wall clock): the world target (also one
        waiting for the operator's heartbeat), the stick or the stop steered by, and whether
        the dead-man is armed."""
        armed = self.deadman.armed
        if self._until_beat is not None:
            target = self._until_beat
            pose = (target.x, target.y, target.theta)
            return NavigatorGoal(t=t, command="target", target=pose, deadman_armed=armed)
        if self.command == "target" and self.navigator.target is not None:
            goal = self.navigator.target
            pose = (goal.x, goal.y, goal.theta)
            return NavigatorGoal(t=t, command="target", target=pose, deadman_armed=armed)
        if self.command == "steer" and self.steer is not None:
            steer = self.steer
            stick = HeldStick(x=steer.x, y=steer.y, yaw=steer.yaw, source=steer.source)
            return NavigatorGoal(t=t, command="steer", stick=stick, deadman_armed=armed)
        command = "stop" if self.command == "stop" else None
        return NavigatorGoal(t=t, command=command, deadman_armed=armed)

    def on_tick(self, now: float) -> list[Message]:
        """Periodic checks: the operator's dead-man, and a stick stream gone silent."""
        if self.deadman.expired(now):
            return self._stop_here(now, "operator heartbeat lost")
        if self.steer is not None and now - (self._steer_at or now) > self.steer_timeout:
            return self._stop_here(now, f"stick stream lost ({self.steer.source})")
        return []

    def on_step_request(self, request: StepRequest) -> list[Message]:
        """The pattern generator asks for step ``request.i`` from its stance: the answer, if a
        target is set."""
        if self.pending is None or request.i != self.pending.i:
            self._answered_swing = None  # a new step: free to choose its foot
        self.pending = request
        if self.steer is not None:
            self._target_from_stick()
        elif self.command == "stop" and self.navigator.target is None:
            self.on_stop()  # a stop heard before any feet were known: stand where they are
        return self._answer_pending()

    def _stop_here(self, now: float, reason: str) -> list[Message]:
        """A stop the node decides: announced on railstep/stop (stamped with the service's
        monotonic clock, the `now` of its events), then done as any stop."""
        stop = StopCommand(t=max(0.0, now), source=NAVIGATOR_SERVICE, reason=reason)
        self._own_stops.append(stop)
        return [stop, *self.on_stop()]

    def _target_from_stick(self) -> bool:
        """The stick's target from the desired COM the next step starts from; False (target
        left as it was) when no feet are known yet."""
        stance = self._stance_after_current_step()
        if stance is None or self.steer is None:
            return False
        com = midpoint(stance.left, stance.right)
        self.navigator.set_target(
            steer_target(com, self.stick_scale, self.steer.x, self.steer.y, self.steer.yaw)
        )
        return True

    def _answer_pending(self) -> list[Message]:
        if self.pending is None or self.navigator.target is None:
            return []
        stance = Stance(Pose2(*self.pending.left), Pose2(*self.pending.right))
        # A replan keeps the announced foot: the pattern generator may already lean on it.
        milestone = self.navigator.next_milestone(stance, keep_swing=self._answered_swing)
        self._answered_swing = milestone.swing or self._answered_swing
        i = self.pending.i
        answer = milestone_message(i, milestone, self.pending.t)
        self._decision = (i, stance, milestone)
        self._answers[i] = answer
        for old in [k for k in self._answers if k <= i - ANSWERS_KEPT or k > i]:
            del self._answers[old]
        return [answer]

    def plan_input(self) -> PlanInput | None:
        """What the plan of the last decision is made from (None before any): cheap, so the
        service can build the plan itself (`plan.build_plan`) off its event loop."""
        if self._decision is None:
            return None
        i, start, decision = self._decision
        walked = self._answers.get(i - 1)
        # standing (the robot says no step is in progress): the last one walked is over
        over = decision.swing is None and self.robot is not None and not self.robot.walking
        if walked is None or walked.swing is None or over:
            walked = None
        steer, scale, target = self.steer, self._scale, decision.target

        def target_from(stance: Stance) -> Pose2:
            if steer is None or scale is None:
                return target
            com = midpoint(stance.left, stance.right)
            return steer_target(com, scale, steer.x, steer.y, steer.yaw)

        return PlanInput(i, start, decision, self._answers[i], walked, target_from, self.command)

    def plan(self) -> NavigatorPlan:
        """What the robot is about to do (`plan.build_plan` of `plan_input`)."""
        source = self.plan_input()
        if source is None:
            return EMPTY_PLAN
        return build_plan(source, Navigator(self.params, arrival_tol=self.arrival_tol), self.params)

    def _stance_after_current_step(self) -> Stance | None:
        if self.pending is not None:
            return Stance(Pose2(*self.pending.left), Pose2(*self.pending.right))
        if self.robot is not None:
            left, right = self.robot.left_foot, self.robot.right_foot
            return Stance(Pose2(left[0], left[1], left[3]), Pose2(right[0], right[1], right[3]))
        return None


def _refusal_text(refused: TargetRefused) -> str:
    """The navigator's wording of a refused target (what the operator's status line shows)."""
    if refused.world is None:
        return refused.reason
    return (
        f"target ({refused.world.x:.3f}, {refused.world.y:.3f}) m is outside the workspace of "
        f"radius {refused.radius_m} m"
    )


def _same_stick(a: Steer, b: Steer) -> bool:
    return (a.x, a.y, a.yaw) == (b.x, b.y, b.yaw)


milestone_message = step_message  # a decision as the Milestone message published for it
