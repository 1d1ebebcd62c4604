"""The api's view of the robot: the latest messages off the bus, and pure functions of them.

Bus callbacks write from the bus's delivery threads while HTTP handlers read: every access
holds one lock, and readers get an immutable ``Snapshot``.
"""

import threading
from collections.abc import Callable
from dataclasses import dataclass, replace

from schemas import (
    HEARTBEAT_KEY,
    HEARTBEAT_TIMEOUT_S,
    MILESTONE_KEY,
    ROBOT_STATE_KEY,
    STEER_KEY,
    STOP_KEY,
    TARGET_KEY,
    Heartbeat,
    Message,
    Milestone,
    RobotState,
    Steer,
    StopCommand,
    Target,
)
from services.api.models import Mode
from services.common.targets import world_pose

WATCHED_KEYS: tuple[str, ...] = (
    ROBOT_STATE_KEY, MILESTONE_KEY, TARGET_KEY, STOP_KEY, STEER_KEY, HEARTBEAT_KEY
)  # fmt: skip


@dataclass(frozen=True)
class Snapshot:
    """The latest of each message, with when it arrived (s, monotonic clock)."""

    robot_state: RobotState | None = None
    robot_state_at: float | None = None
    milestone: Milestone | None = None
    milestone_at: float | None = None
    target: Target | None = None
    target_at: float | None = None
    stopped_at: float | None = None
    heartbeat_at: float | None = None  # the operator's last dead-man beat
    steered_at: float | None = None  # the last stick off centre: it overrides any target


def to_world(target: Target, state: RobotState | None) -> Target | None:
    """``target`` in the world frame; None for a robot-frame target with no robot state."""
    if target.frame == "world":
        return target
    if state is None:
        return None
    x, y, theta = world_pose(target, state)
    return target.model_copy(update={"x": x, "y": y, "theta": theta, "frame": "world"})


def mode_of(snapshot: Snapshot, now: float, walking_window_s: float) -> Mode:
    """'fallen', 'walking' or 'standing' at monotonic time ``now`` (s).

    The robot state decides when it says (fallen, and walking when the field exists); with no
    robot state, a milestone with a swing foot younger than ``walking_window_s`` means walking.
    """
    state = snapshot.robot_state
    if state is not None and state.fallen:
        return "fallen"
    walking = getattr(state, "walking", None) if state is not None else None
    if isinstance(walking, bool):
        return "walking" if walking else "standing"
    milestone, received = snapshot.milestone, snapshot.milestone_at
    if milestone is not None and milestone.swing is not None and received is not None:
        return "walking" if now - received <= walking_window_s else "standing"
    return "standing"


class StateCache:
    """Latest robot state, milestone and target, fed by bus callbacks (``on_message``)."""

    def __init__(self, monotonic: Callable[[], float]) -> None:
        self._monotonic = monotonic
        self._lock = threading.Lock()
        self._snapshot = Snapshot()
        # The last target this api published: its echo off the bus may come after a stop
        # that followed it, and must not bring it back.
        self._own_target: Target | None = None

    def snapshot(self) -> Snapshot:
        with self._lock:
            return self._snapshot

    def accept_target(self, target: Target) -> None:
        """Record a world-frame target this api published; its echo is then ignored."""
        now = self._monotonic()
        with self._lock:
            self._own_target = target
            self._snapshot = replace(self._snapshot, target=target, target_at=now)

    def clear_target(self) -> None:
        now = self._monotonic()
        with self._lock:
            self._snapshot = replace(self._snapshot, target=None, stopped_at=now)

    def on_message(self, key: str, message: Message) -> None:
        """Bus callback for every key of ``WATCHED_KEYS``."""
        now = self._monotonic()
        with self._lock:
            current = self._snapshot
            if isinstance(message, RobotState):
                self._snapshot = replace(current, robot_state=message, robot_state_at=now)
            elif isinstance(message, Milestone):
                self._snapshot = replace(current, milestone=message, milestone_at=now)
            elif isinstance(message, Target) and message != self._own_target:
                # Targets of other senders too (operator, replay); a robot-frame one is
                # resolved against the pose measured now, as the navigator does on receipt.
                world = to_world(message, current.robot_state)
                if world is not None:
                    self._snapshot = replace(current, target=world, target_at=now)
            elif isinstance(message, StopCommand):
                # The navigator drops its target on a stop: so does the report.
                self._snapshot = replace(current, target=None, stopped_at=now)
            elif isinstance(message, Heartbeat):
                self._snapshot = replace(current, heartbeat_at=now)
            elif isinstance(message, Steer) and not message.centred:
                # The navigator walks where the stick points, not to the last target.
                self._snapshot = replace(current, target=None, steered_at=now)


def command_to_resume(
    snapshot: Snapshot,
    stamp: float,
    now: float,
    deadman_timeout: float = HEARTBEAT_TIMEOUT_S,
) -> Target | StopCommand | None:
    """What to tell a navigator that has just (re)started at monotonic ``now``, so the walk goes
    on where the old one left it: the newest of what was last heard, stamped ``stamp``.

    - a target heard after the last milestone: the old navigator may never have seen it;
    - a stop heard after it: stop (stand in the canonical stance where the feet are);
    - else the last milestone's own goal (its ``target``): what the navigator was steering to,
      including a stop it decided itself (the operator's dead-man) or a robot-frame target it
      resolved. None when nothing was heard: the new navigator waits for an operator.

    Except when the operator's heartbeats stopped after all of that, while no navigator was
    there to see it: the old one's dead-man would have fired, so stop. (A command heard after
    that moment stands: the dead-man fires once, then waits for the operator, as the
    navigator's ``DeadMan`` does.)
    """
    fired_at = None  # when the dead-man would have fired, if it has by now
    if snapshot.heartbeat_at is not None and snapshot.heartbeat_at + deadman_timeout < now:
        fired_at = snapshot.heartbeat_at + deadman_timeout
    heard = [
        (at, kind)
        for at, kind in (
            (snapshot.target_at, "target"),
            (snapshot.stopped_at, "stop"),
            (snapshot.milestone_at, "milestone"),
            (fired_at, "dead-man"),
        )
        if at is not None
    ]
    if not heard:
        return None
    _, newest = max(heard)
    if newest == "target" and snapshot.target is not None:
        return snapshot.target.model_copy(update={"t": stamp})
    if newest in ("stop", "dead-man"):
        why = "a stop" if newest == "stop" else "the operator's heartbeats stopped"
        return StopCommand(t=stamp, source="api", reason=f"navigator restarted after {why}")
    if snapshot.milestone is None:
        return None
    x, y, theta = snapshot.milestone.target
    return Target(t=stamp, x=x, y=y, theta=theta, frame="world", source="api")
