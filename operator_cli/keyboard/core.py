"""The keyboard operator's state: what it believes of the robot and reacts with to keys.

``OperatorCore`` is the goal-nudging operator (keys shift a pose target); the hold-to-walk
operator (hold.py) builds on it. The key bindings are in services/common/key_bindings.py (the
web monitor offers them too), the byte decoding in decoding.py, the status screen in screen.py.

No I/O and no clock: the shell passes in every byte read, every message received and every
time stamp, and publishes what the core hands back. Everything here is therefore testable
without a terminal or a bus.

Frames: a move key shifts the goal in the ROBOT's frame (x forward, y left, theta
counter-clockwise) relative to the current target pose, or to the measured base pose when no
target is set; the resulting goal is sent in the world frame.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass

from planar import Pose2, compose
from schemas import (
    STOP_KEY,
    TARGET_KEY,
    LogRecord,
    RobotState,
    StopCommand,
    Target,
)
from schemas.messages import Message
from services.common.key_bindings import (
    ANGULAR_STEP_INCREMENT_RAD,
    DEFAULT_STEP_LEVEL,
    LINEAR_STEP_INCREMENT_M,
    MAX_LEAD_M,
    MAX_STEP_LEVEL,
    MIN_STEP_LEVEL,
    MOVES,
    Command,
    command_for,
)
from services.common.targets import TargetRefused, body_pose, world_pose

SOURCE = "operator"
"""What the operator writes in ``source`` fields, and its liveliness service name."""


@dataclass(frozen=True)
class Reaction:
    """What the shell must do after a key: publish ``messages`` in order, quit if asked."""

    messages: tuple[tuple[str, Message], ...] = ()
    quit: bool = False


@dataclass
class OperatorView(ABC):
    """What a keyboard operator knows of the bus, and how it stops and quits (abstract: a
    mode says what a key does, ``press``).

    ``target`` is the goal the navigator is believed to pursue: the last one this operator
    sent, or one another source (the api) sent; a stop from anyone clears it. The modes
    (OperatorCore nudges a goal, hold.HoldCore streams a stick) add their keys on top.
    """

    source: str = SOURCE
    target: Pose2 | None = None
    robot: RobotState | None = None
    robot_received_at: float | None = None  # shell's clock, s
    alive: frozenset[str] = frozenset()
    help_visible: bool = False
    stops_sent: int = 0
    notice: str = "ready"

    @abstractmethod
    def press(self, token: str, t: float, now: float) -> Reaction:
        """React to one key token: ``t`` (s, wall clock) is stamped on what is published,
        ``now`` (s, the shell's monotonic clock) times held keys."""

    def tick(self, t: float, now: float) -> Reaction:
        """What is due at ``now`` without a key (a released key, a repeat): nothing here."""
        return Reaction()

    def due_at(self) -> float | None:
        """When ``tick`` next has something to do (monotonic s); None: not by itself."""
        return None

    def quit(self, t: float, reason: str = "operator quit") -> Reaction:
        """Stop the robot and ask the shell to quit."""
        # Leaving must not leave the robot walking to a goal nobody watches any more.
        reaction = self._stop(t, reason)
        self.notice = "stop sent, quit"
        return Reaction(reaction.messages, quit=True)

    def toggle_help(self) -> Reaction:
        """Show or hide the help text."""
        self.help_visible = not self.help_visible
        self.notice = "help shown" if self.help_visible else "help hidden"
        return Reaction()

    def _stop(self, t: float, reason: str) -> Reaction:
        # The navigator drops its target on a stop: the next move starts from the measured base.
        self.target = None
        self.stops_sent += 1
        self.notice = "sent stop"
        return Reaction(((STOP_KEY, StopCommand(t=t, source=self.source, reason=reason)),))

    # -- what the bus reports -------------------------------------------------------------
    def on_robot_state(self, state: RobotState, received_at: float) -> None:
        """The robot's latest measured state, received at ``received_at`` (s, shell clock)."""
        self.robot = state
        self.robot_received_at = received_at

    def on_alive(self, services: Iterable[str]) -> None:
        """The services whose liveliness token is up now."""
        self.alive = frozenset(services)

    def on_target(self, target: Target) -> None:
        """A Target seen on the bus; another source's goal becomes the one moves start from.

        Our own targets come back too (zenoh delivers to local subscribers), possibly after
        a later key press: adopting them would undo that press, so they are ignored.
        """
        if target.source == self.source:
            return
        try:  # a 'robot'-frame target is relative to the base when it was sent
            self.target = world_pose(target, self.robot)
        except TargetRefused:
            self.notice = f"ignored a robot-frame target from {target.source}: no robot state"
            return
        self.notice = f"target set by {target.source}"

    def on_log(self, record: LogRecord) -> None:
        """Another service's warning (the navigator refusing a target...) on the status line."""
        if record.service != self.source and record.level in _SHOWN_LOG_LEVELS:
            self.notice = f"{record.service} {record.level}: {record.message}"

    def on_stop(self, stop: StopCommand) -> None:
        """A StopCommand seen on the bus: whoever sent it, the navigator has no target now."""
        if stop.source == self.source:
            return
        self.target = None
        self.notice = f"stopped by {stop.source}" + (f": {stop.reason}" if stop.reason else "")


@dataclass
class OperatorCore(OperatorView):
    """The goal-nudging operator: a move key shifts the pose target by one step.

    Frames: a move shifts the goal in the ROBOT's frame (x forward, y left, theta
    counter-clockwise) from the current target, or from the measured base when there is
    none; the goal is sent as a world-frame Target, at most MAX_LEAD_M ahead of the robot.
    """

    step_level: int = DEFAULT_STEP_LEVEL
    targets_sent: int = 0

    def __post_init__(self) -> None:
        self.step_level = _clamp_level(self.step_level)

    # -- step size ------------------------------------------------------------------------
    @property
    def linear_step_m(self) -> float:
        """Distance of one move key press (m)."""
        return self.step_level * LINEAR_STEP_INCREMENT_M

    @property
    def angular_step_rad(self) -> float:
        """Angle of one turn key press (rad)."""
        return self.step_level * ANGULAR_STEP_INCREMENT_RAD

    # -- keys -----------------------------------------------------------------------------
    def press(self, token: str, t: float, now: float | None = None) -> Reaction:
        """React to one key token at time ``t`` (s, stamped on what is published)."""
        command = command_for(token)
        if command is None:
            self.notice = f"unbound key {token!r}: ? for help"
            return Reaction()
        return self.execute(command, t)

    def execute(self, command: Command, t: float) -> Reaction:
        """React to ``command`` at time ``t`` (s)."""
        if command in MOVES:
            return self._move(command, t)
        if command is Command.STEP_UP or command is Command.STEP_DOWN:
            level = _clamp_level(self.step_level + (1 if command is Command.STEP_UP else -1))
            bound = "" if level != self.step_level else " (limit)"
            self.step_level = level
            self.notice = f"step size {self.linear_step_m:.2f} m / {self.angular_step_rad:.1f} rad"
            self.notice += bound
            return Reaction()
        if command is Command.STOP:
            return self._stop(t, "operator stop key")
        if command is Command.QUIT:
            return self.quit(t)
        assert command is Command.HELP
        return self.toggle_help()

    def _move(self, command: Command, t: float) -> Reaction:
        reference = self.target
        if reference is None and self.robot is not None:
            reference = body_pose(self.robot)
        if reference is None:
            self.notice = "no robot state yet: nothing to move relative to"
            return Reaction()
        forward, left, turn = MOVES[command]
        goal = compose(
            reference,
            (forward * self.linear_step_m, left * self.linear_step_m, turn * self.angular_step_rad),
        )
        if self.robot is not None:
            base = body_pose(self.robot)
            lead = _distance(goal, base)
            # Moves that bring the goal back towards the robot are always allowed.
            if lead > MAX_LEAD_M + 1e-9 and lead > _distance(reference, base) + 1e-9:
                self.notice = f"not sent: {lead:.2f} m ahead of the robot (limit {MAX_LEAD_M} m)"
                return Reaction()
        self.target = goal
        self.targets_sent += 1
        self.notice = f"sent target: {command.value}"
        message = Target(
            t=t, x=goal.x, y=goal.y, theta=goal.theta, frame="world", source=self.source
        )
        return Reaction(((TARGET_KEY, message),))


_SHOWN_LOG_LEVELS = frozenset({"warning", "error", "critical"})


def _distance(a: Pose2, b: Pose2) -> float:
    return math.hypot(a.x - b.x, a.y - b.y)


def _clamp_level(level: int) -> int:
    return max(MIN_STEP_LEVEL, min(MAX_STEP_LEVEL, int(level)))
