"""The robot process's pure core: joint commands in, backend stepped, measured messages out.

No Zenoh, no clock, no sleeping: the shell hands `RobotCore.tick` the command that arrived since
the previous tick (or None) and dt; time is the backend's simulated time (s since reset).

Watchdog: when no fresh command has been accepted for `command_timeout` s of robot time, the
robot ramps to the last command it executed in double support (both soles measured on the
ground and commanded at the same height) and holds it -- never the mid-swing posture it was
in. Before any such command it holds the standing posture it was reset into. Commands stamped
earlier than robot time minus the timeout (or earlier than the one executing) are stale and
never executed, so nothing queued during a network cut runs after it. Commands are stamped on
the robot's clock (the RobotState.t they answer); one stamped more than the timeout ahead of it
is rejected like one with wrong joint names.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from robot_sim import model
from robot_sim.backend import Observation, Pose, RobotBackend
from robot_sim.kinematics import leg_fk, standing_joint_angles
from schemas import JointCommand, JointState, RobotState
from services.robot.messages import joint_state_message, robot_state_message

logger = logging.getLogger("railstep.robot")

TICK_S = 0.005  # control period (s): one backend step per tick
COMMAND_TIMEOUT_S = 0.1
HOLD_RAMP_S = 0.2  # the watchdog blends to its hold posture over this long (s)
# Commanded soles closer than this in height (m) count as both planted (double support); a swing
# lifts its sole smoothly (0.05 mm on its first tick), servo lag keeps it in contact ~6 ticks.
DOUBLE_SUPPORT_DZ = 5e-4
LOG_EVERY_S = 1.0  # repeated rejections/stale drops: one summary line per this much robot time
_ORIGIN = np.zeros(3)
_UPRIGHT = np.eye(3)


@dataclass
class Counters:
    """accepted / stale / rejected commands, watchdog engagements (holds) and ticks in hold."""

    accepted: int = 0
    stale: int = 0
    rejected: int = 0
    holds: int = 0
    hold_ticks: int = 0
    ticks: int = 0


@dataclass(frozen=True)
class TickResult:
    robot_state: RobotState
    joint_state: JointState
    holding: bool
    targets: np.ndarray = field(repr=False)


def default_stance() -> tuple[Pose, Pose]:
    """Canonical stance with the COM at the origin: soles at +-ROBOT_P_FC, yaw 0."""
    px, py = model.ROBOT_P_FC
    return Pose(px, py, 0.0), Pose(px, -py, 0.0)


def check_command(cmd: JointCommand) -> str | None:
    """Why `cmd` cannot be executed (names/order, length, non-finite), or None if it can."""
    names = tuple(getattr(cmd, "names", ()))
    positions = tuple(getattr(cmd, "positions", ()))
    if names != model.JOINT_NAMES:
        return f"joint names {list(names)} differ from {list(model.JOINT_NAMES)}"
    if len(positions) != model.NUM_JOINTS:
        return f"{len(positions)} positions for {model.NUM_JOINTS} joints"
    if not all(isinstance(x, float | int) and math.isfinite(x) for x in positions):
        return "non-finite or non-numeric position"
    return None


class _Throttle:
    """One log line at once, then at most one summary per `period` s of robot time."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._last: float | None = None
        self._suppressed = 0

    def log(self, t: float, level: int, text: str) -> None:
        if self._last is not None and t - self._last < self.period:
            self._suppressed += 1
            return
        extra = f" ({self._suppressed} more since the last report)" if self._suppressed else ""
        logger.log(level, "%s%s", text, extra)
        self._last, self._suppressed = t, 0


class RobotCore:
    """Steps `backend` with the latest accepted joint command and builds the measured messages.

    Joint arrays are rad in `model.JOINT_NAMES` order; times are robot (simulated) seconds.
    """

    def __init__(
        self,
        backend: RobotBackend,
        stance: tuple[Pose, Pose] | None = None,
        command_timeout: float = COMMAND_TIMEOUT_S,
        hold_ramp: float = HOLD_RAMP_S,
    ) -> None:
        self.backend = backend
        self.stance = stance or default_stance()
        self.command_timeout = command_timeout
        self.hold_ramp = hold_ramp
        self.counters = Counters()
        self._rejects = _Throttle(LOG_EVERY_S)
        self._stales = _Throttle(LOG_EVERY_S)
        self.obs: Observation = self.reset()

    @property
    def t(self) -> float:
        """Robot time (s since reset)."""
        return self.obs.t

    def reset(self) -> Observation:
        """Stand on `stance`; the hold posture becomes the standing posture."""
        left, right = self.stance
        self.obs = self.backend.reset(left, right)
        self._standing = standing_joint_angles(tuple(left), tuple(right))
        self._targets = self._standing.copy()  # what the servos were last given
        self._hold = self._standing.copy()  # last double-support command
        self._last: JointCommand | None = None  # last accepted command
        self._last_fresh_t = self.obs.t  # robot time of the last accepted command
        self._holding = False
        self._ramp_from = self._targets
        self._ramp_t0 = 0.0
        return self.obs

    # --- commands ---------------------------------------------------------------------------

    def offer(self, cmd: JointCommand) -> bool:
        """Accept `cmd` as the one to execute now (True), or count it stale/rejected (False)."""
        t = self.obs.t
        reason = check_command(cmd)
        if reason is None and cmd.t > t + self.command_timeout:
            # Stamped on another clock: accepting it would make every later command look stale.
            reason = f"stamped {cmd.t:.3f} s, ahead of robot time {t:.3f} s: not the robot's clock"
        if reason is not None:
            self.counters.rejected += 1
            self._rejects.log(t, logging.WARNING, f"rejected joint command seq {cmd.seq}: {reason}")
            return False
        oldest = t - self.command_timeout
        if cmd.t < oldest or (self._last is not None and cmd.t < self._last.t):
            self.counters.stale += 1
            text = f"dropped stale joint command stamped {cmd.t:.3f} s at robot time {t:.3f} s"
            self._stales.log(t, logging.WARNING, text)
            return False
        self.counters.accepted += 1
        self._last, self._last_fresh_t = cmd, t
        if self._holding:
            logger.info("joint commands resumed at %.3f s: watchdog released", t)
            self._holding = False
        return True

    # --- one control period -----------------------------------------------------------------

    def tick(self, cmd: JointCommand | None = None, dt: float = TICK_S) -> TickResult:
        """Offer `cmd` (the one that arrived since the last tick, if any), step dt s, measure."""
        if cmd is not None:
            self.offer(cmd)
        t = self.obs.t
        # Before the first command the robot simply stands: nothing for the watchdog to do.
        stalled = self._last is not None and t - self._last_fresh_t > self.command_timeout
        if stalled and not self._holding:
            self._holding = True
            self.counters.holds += 1
            self._ramp_from, self._ramp_t0 = self._targets, t
            logger.warning(
                "no joint command for %.3f s at %.3f s: holding the last double-support posture",
                t - self._last_fresh_t,
                t,
            )
        if self._holding:
            s = min(1.0, (t - self._ramp_t0) / self.hold_ramp) if self.hold_ramp > 0 else 1.0
            s = s * s * (3.0 - 2.0 * s)  # smoothstep: no velocity jump at either end
            targets = self._ramp_from + s * (self._hold - self._ramp_from)
            self.counters.hold_ticks += 1
        else:
            targets = self._standing if self._last is None else np.array(self._last.positions)
        was_fallen = self.obs.fallen
        self.obs = self.backend.step(targets, dt)
        if self.obs.fallen and not was_fallen:
            logger.error("robot fell at %.3f s (base %s)", self.obs.t, _fmt(self.obs.base))
        self._targets = targets
        self.counters.ticks += 1
        if not self._holding and self._last is not None and self._double_support(targets):
            self._hold = targets
        return TickResult(self._robot_state(), self._joint_state(), self._holding, targets)

    def _double_support(self, targets: np.ndarray) -> bool:
        """Both soles measured on the ground and commanded at the same height, not fallen."""
        obs = self.obs
        if obs.fallen or not (obs.contacts.left and obs.contacts.right):
            return False
        # In the upright pelvis frame the whole-body IK solves in: the sole heights it meant.
        z = [
            leg_fk(_ORIGIN, _UPRIGHT, targets[6 * k : 6 * k + 6], side)[0][2]
            for k, side in enumerate(model.SIDES)
        ]
        return abs(z[0] - z[1]) < DOUBLE_SUPPORT_DZ

    # --- messages ---------------------------------------------------------------------------

    def _robot_state(self) -> RobotState:
        last = self._last
        walking = bool(getattr(last, "walking", False)) and not self._holding
        return robot_state_message(self.obs, step=int(getattr(last, "step", 0)), walking=walking)

    def _joint_state(self) -> JointState:
        return joint_state_message(self.obs)


def _fmt(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in values) + "]"
