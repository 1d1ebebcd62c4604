"""The api's view of the robot: the latest messages off the bus, and pure functions of them.

Bus callbacks write from the bus's delivery threads while HTTP handlers read: every access
holds one lock, and readers get an immutable ``Snapshot``.
"""

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace

from planar import Pose2, canonical_stance, wrap_angle
from schemas import (
    MILESTONE_KEY,
    PLAN_KEY,
    ROBOT_VIEW_KEY,
    STEER_KEY,
    STOP_KEY,
    TARGET_KEY,
    Message,
    Milestone,
    NavigatorPlan,
    RobotState,
    Steer,
    StopCommand,
    Target,
)
from services.api.models import Mode
from services.common.targets import world_pose

WATCHED_KEYS: tuple[str, ...] = (
    ROBOT_VIEW_KEY, MILESTONE_KEY, PLAN_KEY, TARGET_KEY, STOP_KEY, STEER_KEY
)  # fmt: skip


@dataclass(frozen=True)
class Snapshot:
    """The latest of each message, with when it arrived (s, monotonic clock)."""

    robot_state: RobotState | None = None
    robot_state_at: float | None = None
    milestone: Milestone | None = None
    milestone_at: float | None = None
    target: Target | None = None  # world frame; None after a stop or a stick off centre
    plan: NavigatorPlan | None = None
    plan_at: float | None = None
    base_speed: float | None = None  # m/s, smoothed, from consecutive robot states' stamps
    # the navigator's canonical offsets (p_fc m, theta_fb rad), from the last rail it published
    canonical_offsets: tuple[tuple[float, float], float] | None = None


def to_world(target: Target, state: RobotState | None) -> Target | None:
    """``target`` in the world frame; None for a robot-frame target with no robot state."""
    if target.frame == "world":
        return target
    if state is None:
        return None
    x, y, theta = world_pose(target, state)
    return target.model_copy(update={"x": x, "y": y, "theta": theta, "frame": "world"})


# Settled: the base (the COM's stand-in) this close above the feet's midpoint (m), moving
# slower than this (m/s). A standing robot sways by millimetres; the last step's COM shift
# after touchdown is centimetres at a few cm/s.
SETTLED_OFFSET_M = 0.015
SETTLED_SPEED_M_S = 0.02
SPEED_SMOOTHING = 0.2  # weight of the newest base speed in its running average
# Arrived: the measured soles this close to the target's canonical stance (m, rad).
ARRIVED_POSITION_M = 0.01
ARRIVED_YAW_RAD = math.radians(2.0)


def settled(state: RobotState, base_speed: float | None) -> bool:
    """The robot has come to rest: its base over the midpoint of its soles and (if known)
    slower than SETTLED_SPEED_M_S."""
    mid_x = 0.5 * (state.left_foot[0] + state.right_foot[0])
    mid_y = 0.5 * (state.left_foot[1] + state.right_foot[1])
    over = math.hypot(state.base[0] - mid_x, state.base[1] - mid_y) <= SETTLED_OFFSET_M
    return over and (base_speed is None or base_speed <= SETTLED_SPEED_M_S)


def arrived(
    state: RobotState | None, target: Target | None, p_fc: tuple[float, float], theta_fb: float
) -> bool:
    """True when both measured soles are within ARRIVED_POSITION_M and ARRIVED_YAW_RAD of the
    canonical stance of the (world-frame) ``target`` (eq. 9-10 with ``p_fc``, ``theta_fb``)."""
    if state is None or target is None:
        return False
    goal = canonical_stance(Pose2(target.x, target.y, target.theta), p_fc, theta_fb)
    for sole, foot in ((state.left_foot, goal.left), (state.right_foot, goal.right)):
        if math.hypot(sole[0] - foot.x, sole[1] - foot.y) > ARRIVED_POSITION_M:
            return False
        if abs(wrap_angle(sole[3] - foot.theta)) > ARRIVED_YAW_RAD:
            return False
    return True


def mode_of(snapshot: Snapshot, now: float, walking_window_s: float) -> Mode:
    """'fallen', 'walking' or 'standing' at monotonic time ``now`` (s); 'unknown' while
    neither a robot state nor a milestone has been heard.

    The robot state decides when it says (fallen; walking while a step is in progress or the
    robot has not yet settled after it, see ``settled``); with no robot state, a milestone
    with a swing foot younger than ``walking_window_s`` means walking.
    """
    state = snapshot.robot_state
    if state is not None and state.fallen:
        return "fallen"
    walking = getattr(state, "walking", None) if state is not None else None
    if isinstance(walking, bool):
        assert state is not None
        return "standing" if not walking and settled(state, snapshot.base_speed) else "walking"
    milestone, received = snapshot.milestone, snapshot.milestone_at
    if state is None and (milestone is None or received is None):
        return "unknown"  # nothing heard of the robot: "standing" would be a guess
    if milestone is not None and milestone.swing is not None and received is not None:
        return "walking" if now - received <= walking_window_s else "standing"
    return "standing"


def base_speed(
    previous: RobotState | None, state: RobotState, smoothed: float | None
) -> float | None:
    """The base's planar speed (m/s) between two robot states by their stamps (robot time),
    averaged with the running value ``smoothed``; unchanged when time did not advance, and
    restarted when it went back (a robot reset)."""
    if previous is None or state.t < previous.t:
        return None
    dt = state.t - previous.t
    if dt <= 0.0:
        return smoothed
    speed = math.hypot(state.base[0] - previous.base[0], state.base[1] - previous.base[1]) / dt
    return speed if smoothed is None else smoothed + SPEED_SMOOTHING * (speed - smoothed)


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
        """The latest messages, an immutable Snapshot (taken under the lock)."""
        with self._lock:
            return self._snapshot

    def accept_target(self, target: Target) -> None:
        """Record a world-frame target this api published; its echo is then ignored."""
        with self._lock:
            self._own_target = target
            self._snapshot = replace(self._snapshot, target=target)

    def clear_target(self) -> None:
        """Record that a stop was sent: no target any more."""
        with self._lock:
            self._snapshot = replace(self._snapshot, target=None)

    def on_message(self, key: str, message: Message) -> None:
        """Bus callback for every key of ``WATCHED_KEYS``."""
        now = self._monotonic()
        with self._lock:
            current = self._snapshot
            if isinstance(message, RobotState):
                speed = base_speed(current.robot_state, message, current.base_speed)
                self._snapshot = replace(
                    current, robot_state=message, robot_state_at=now, base_speed=speed
                )
            elif isinstance(message, Milestone):
                self._snapshot = replace(current, milestone=message, milestone_at=now)
            elif isinstance(message, NavigatorPlan):
                offsets = current.canonical_offsets
                if message.rail is not None:
                    offsets = (message.rail.p_fc, message.rail.theta_fb)
                self._snapshot = replace(
                    current, plan=message, plan_at=now, canonical_offsets=offsets
                )
            elif isinstance(message, Target) and message != self._own_target:
                # Targets of other senders too (operator, replay); a robot-frame one is
                # resolved against the pose measured now, as the navigator does on receipt.
                world = to_world(message, current.robot_state)
                if world is not None:
                    self._snapshot = replace(current, target=world)
            elif isinstance(message, StopCommand):
                # The navigator drops its target on a stop: so does the report.
                self._snapshot = replace(current, target=None)
            elif isinstance(message, Steer) and not message.centred:
                # The navigator walks where the stick points, not to the last target.
                self._snapshot = replace(current, target=None)
