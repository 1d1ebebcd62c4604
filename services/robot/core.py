"""The robot process's pure core: joint commands in, backend stepped, measured messages out.

No Zenoh, no clock, no sleeping: the shell hands `RobotCore.tick` the command that arrived since
the previous tick (or None) and dt; time is the robot's clock: the backend's simulated time
since reset, plus `clock_start` for a robot respawned where another left off (see RobotCore).

Watchdog: when no fresh command has been accepted for `command_timeout` s of robot time, the
robot stands on its own, never freezing mid-swing: it sets a lifted sole straight down where it
is (support leg unchanged, `land_time`), then shifts its COM over the feet midpoint
(`settle_time`) into the double-support standing posture on the soles where they now are, and
holds that. Commands that come back meanwhile wait until it stands (counted `deferred`): a
pattern must take over a robot at rest, not one still moving. Putting the foot back where it
lifted off instead (the last double-support command) dragged a sole landing late in a long step
and set the robot rocking; a pattern restarted on a rocking robot threw it. Before any command
the robot holds the standing posture it was reset into.

Commands stamped earlier than robot time minus the timeout (or earlier than the one executing)
are stale and never executed, so nothing queued during a network cut runs after it. Commands
are stamped on the robot's clock (the RobotState.t they answer); one stamped more than the
timeout ahead of it is rejected like one with wrong joint names.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np

from planar import Pose2
from robot_sim import model
from robot_sim.backend import Observation, RobotBackend
from robot_sim.kinematics import leg_fk, leg_ik, rot_z, standing_joint_angles, yaw_of
from schemas import JOINT_COMMAND_PERIOD_S, JointCommand, JointState, RobotState
from services.robot.messages import floats, robot_state_message

logger = logging.getLogger("railstep.robot")

TICK_S = JOINT_COMMAND_PERIOD_S  # control period (s): one backend step per joint command
COMMAND_TIMEOUT_S = 0.1
LAND_S = 0.15  # the watchdog sets a lifted sole down over this long (s)
# ...then moves the COM to the feet midpoint over this long (s): a smoothstep over 1 s moves the
# cart-table ZMP at most ~5 mm from the COM for a 3 cm shift, well inside the sole.
SETTLE_S = 1.0
# Commanded soles closer than this in height (m) count as both planted: no sole to set down (a
# swing lifts its sole smoothly, 0.05 mm on its first tick).
DOUBLE_SUPPORT_DZ = 5e-4
LOG_EVERY_S = 1.0  # repeated rejections/stale drops: one summary line per this much robot time
_ORIGIN = np.zeros(3)
_UPRIGHT = np.eye(3)


@dataclass
class Counters:
    """Commands accepted / stale / rejected / deferred (while the watchdog stands the robot up);
    watchdog engagements (holds) and ticks in hold; ticks that executed a pattern generator's
    command (commanded), and those of them whose command answered a state at most one tick
    old (fresh: stamped no earlier than robot time minus one tick)."""

    accepted: int = 0
    stale: int = 0
    rejected: int = 0
    deferred: int = 0
    holds: int = 0
    hold_ticks: int = 0
    ticks: int = 0
    commanded: int = 0
    fresh: int = 0

    @property
    def fresh_share(self) -> float:
        """fresh / commanded (1.0 before any command)."""
        return self.fresh / self.commanded if self.commanded else 1.0


@dataclass(frozen=True)
class TickResult:
    """What one tick produced: the measured state to publish, the measured joint angles (rad)
    and rates (rad/s) in `model.JOINT_NAMES` order as floats, whether the watchdog holds, the
    targets (rad)."""

    robot_state: RobotState
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    holding: bool
    targets: np.ndarray = field(repr=False)

    @property
    def joint_state(self) -> JointState:
        """The tick's JointState (built on demand: the robot publishes none per tick, the
        recorder's blocks carry positions and velocities, validated there).

        Raises ValueError if a joint angle or rate is not finite."""
        return JointState(
            t=self.robot_state.t, positions=self.positions, velocities=self.velocities
        )


def default_stance() -> tuple[Pose2, Pose2]:
    """Canonical stance with the COM at the origin: soles at +-ROBOT_P_FC, yaw 0."""
    px, py = model.ROBOT_P_FC
    return Pose2(px, py, 0.0), Pose2(px, -py, 0.0)


def check_command(cmd: JointCommand) -> str | None:
    """Why `cmd` cannot be executed (names/order, length, non-finite), or None if it can."""
    names = tuple(getattr(cmd, "names", ()))
    positions = tuple(getattr(cmd, "positions", ()))
    if names != model.JOINT_NAMES:
        return f"joint names {list(names)} differ from {list(model.JOINT_NAMES)}"
    if len(positions) != model.NUM_JOINTS:
        return f"{len(positions)} positions for {model.NUM_JOINTS} joints"
    # One pass: a NaN or infinity poisons the sum, a non-number makes it (or isfinite) raise.
    try:
        finite = math.isfinite(sum(positions, 0.0))
    except TypeError:
        finite = False
    if not finite:
        return "non-finite or non-numeric position"
    return None


class _Throttle:
    """One log line at once, then at most one summary per `period` s of robot time."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._last: float | None = None
        self._suppressed = 0

    def log(self, t: float, level: int, text: str) -> None:
        """Log ``message`` unless it was logged less than the period ago; the skipped ones are
        counted."""
        if self._last is not None and t - self._last < self.period:
            self._suppressed += 1
            return
        extra = f" ({self._suppressed} more since the last report)" if self._suppressed else ""
        logger.log(level, "%s%s", text, extra)
        self._last, self._suppressed = t, 0


class RobotCore:
    """Steps `backend` with the latest accepted joint command and builds the measured messages.

    Joint arrays are rad in `model.JOINT_NAMES` order; times are robot (simulated) seconds:
    `clock_start` plus the backend's time since its reset. A respawned robot (`respawn`:
    standing on the soles where the robot it replaces last was, `clock_start` that robot's last
    time) starts as the watchdog's standing hold, settled: a pattern generator that drove the
    dead robot mid-step sees `holding` and starts afresh from the measured soles, as after any
    hold, instead of commanding on the step it was in.
    """

    def __init__(
        self,
        backend: RobotBackend,
        stance: tuple[Pose2, Pose2] | None = None,
        command_timeout: float = COMMAND_TIMEOUT_S,
        land_time: float = LAND_S,
        settle_time: float = SETTLE_S,
        *,
        clock_start: float = 0.0,
        respawn: bool = False,
    ) -> None:
        self.backend = backend
        self.stance = stance or default_stance()
        self.command_timeout = command_timeout
        self.land_time = land_time
        self.settle_time = settle_time
        self.clock_start = clock_start
        self.respawn = respawn
        self.counters = Counters()
        self._rejects = _Throttle(LOG_EVERY_S)
        self._stales = _Throttle(LOG_EVERY_S)
        self.obs: Observation = self.reset()

    @property
    def t(self) -> float:
        """Robot time (s): `clock_start` plus the simulated time since reset."""
        return self.obs.t

    def reset(self) -> Observation:
        """Stand on `stance`; the hold posture becomes the standing posture (held by the
        watchdog, settled, when `respawn`)."""
        left, right = self.stance
        self.obs = self._on_clock(self.backend.reset(left, right))
        self._standing = standing_joint_angles(tuple(left), tuple(right))
        self._targets = self._standing.copy()  # what the servos were last given
        self._landed = self._standing  # hold, first: the lifted sole set down
        self._hold = self._standing  # hold, then: standing on both soles
        self._land_s = 0.0  # how long setting the sole down takes in this hold (s)
        self._last: JointCommand | None = None  # last accepted command
        self._last_targets = self._standing  # its positions as an array (rad)
        self._last_fresh_t = self.obs.t  # robot time of the last accepted command
        self._holding = False
        self._up_since: float | None = None if self.obs.fallen else self.obs.t  # not fallen since
        self._fell_t: float | None = None  # robot time of the last fall logged
        self._ramp_from = self._targets
        self._ramp_t0 = 0.0
        if self.respawn:  # standing already: a hold whose landing and settling are over
            self._holding = True
            self._ramp_t0 = self.obs.t - self.land_time - self.settle_time
        return self.obs

    def _on_clock(self, obs: Observation) -> Observation:
        """`obs` stamped on the robot's clock (the backend's time counts from its reset)."""
        return obs if self.clock_start == 0.0 else replace(obs, t=obs.t + self.clock_start)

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
        # A respawned robot never runs a command answering the robot it replaces.
        oldest = max(t - self.command_timeout, self.clock_start if self.respawn else -math.inf)
        if cmd.t < oldest or (self._last is not None and cmd.t < self._last.t):
            self.counters.stale += 1
            text = f"dropped stale joint command stamped {cmd.t:.3f} s at robot time {t:.3f} s"
            self._stales.log(t, logging.WARNING, text)
            return False
        if self._holding and not self._settled(t):
            self.counters.deferred += 1
            return False
        self.counters.accepted += 1
        self._last, self._last_fresh_t = cmd, t
        self._last_targets = np.array(cmd.positions, dtype=float)  # once, not every tick
        self._last_targets.flags.writeable = False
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
            self._plan_hold(self._targets)
            logger.warning(
                "no joint command for %.3f s at %.3f s: setting both feet down and standing",
                t - self._last_fresh_t,
                t,
            )
        if self._holding:
            targets = self._hold_targets(t - self._ramp_t0)
            self.counters.hold_ticks += 1
        elif self._last is None:
            targets = self._standing
        else:
            targets = self._last_targets
            self.counters.commanded += 1
            # Stamped with the time of the state it answers: age 0 in lockstep, 1 tick with
            # one tick of command lag.
            if t - self._last.t <= TICK_S + 1e-9:
                self.counters.fresh += 1
        self.obs = self._on_clock(self.backend.step(targets, dt))
        self._report_fall()
        self._targets = targets
        self.counters.ticks += 1
        obs = self.obs
        return TickResult(
            self._robot_state(), floats(obs.q), floats(obs.dq), self._holding, targets
        )

    def _report_fall(self) -> None:
        """Log a fall once: a toppling body can pass back under the fall thresholds for a few
        ticks on its way down, so a fall counts as new only after the robot stood up for
        LOG_EVERY_S."""
        t = self.obs.t
        if not self.obs.fallen:
            if self._up_since is None:
                self._up_since = t
            return
        if self._up_since is not None and (
            self._fell_t is None or t - self._up_since >= LOG_EVERY_S
        ):
            logger.error("robot fell at %.3f s (base %s)", t, _fmt(self.obs.base))
            self._fell_t = t
        self._up_since = None

    def _plan_hold(self, targets: np.ndarray) -> None:
        """The hold's two postures from the last executed targets, in the upright pelvis frame
        the whole-body IK solves in (joint angles do not depend on where that frame is)."""
        soles = [leg_fk(_ORIGIN, _UPRIGHT, _leg(targets, k), s) for k, s in enumerate(model.SIDES)]
        flat = [(float(p[0]), float(p[1]), yaw_of(r)) for p, r in soles]
        heights = [float(p[2]) for p, _ in soles]
        swing = int(np.argmax(heights))
        landed = targets.copy()
        self._land_s = 0.0
        try:
            if heights[swing] - min(heights) >= DOUBLE_SUPPORT_DZ:
                x, y, yaw = flat[swing]
                sole = np.array([x, y, min(heights)])
                q = leg_ik(_ORIGIN, _UPRIGHT, sole, rot_z(yaw), model.SIDES[swing], False)
                landed[6 * swing : 6 * swing + 6] = q
                self._land_s = self.land_time
            standing = standing_joint_angles(flat[0], flat[1])
        except ValueError as error:  # UnreachableError: legs cannot stand on these soles
            logger.error("cannot stand on the soles where they are (%s): holding as is", error)
            landed = standing = targets
        self._landed, self._hold = landed, standing

    def _settled(self, t: float) -> bool:
        """The hold has set the feet down and the COM over their midpoint."""
        return t - self._ramp_t0 >= self._land_s + self.settle_time

    def _hold_targets(self, elapsed: float) -> np.ndarray:
        """Joint targets `elapsed` s into the hold: sole down, then COM over the midpoint."""
        if elapsed < self._land_s:
            return _blend(self._ramp_from, self._landed, elapsed / self._land_s)
        settled = (elapsed - self._land_s) / self.settle_time if self.settle_time > 0 else 1.0
        return _blend(self._landed, self._hold, settled)

    # --- messages ---------------------------------------------------------------------------

    def _robot_state(self) -> RobotState:
        last = self._last
        walking = bool(getattr(last, "walking", False)) and not self._holding
        step = int(getattr(last, "step", 0))
        return robot_state_message(self.obs, step=step, walking=walking, holding=self._holding)


def _leg(q: np.ndarray, k: int) -> np.ndarray:
    return q[6 * k : 6 * k + 6]


def _blend(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """a to b by smoothstep: no velocity jump at either end."""
    s = min(1.0, max(0.0, s))
    return a + s * s * (3.0 - 2.0 * s) * (b - a)


def _fmt(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in values) + "]"
