"""Message models: what travels on each key, field by field, with units.

Every message carries ``t``: seconds on the sender's clock (simulated time when the robot
runs faster than real time). Numbers are strict: no strings, no bools, no NaN or infinity.
Angles are radians, lengths metres, all in the world frame unless a field says otherwise.
"""

from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from planar import wrap_angle
from schemas.rates import ROBOT_TICKS_PER_BLOCK

# Strict scalar types: a JSON string, bool or non-finite value is a malformed message.
Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Int = Annotated[int, Field(strict=True)]
Bool = Annotated[bool, Field(strict=True)]
Stamp = Annotated[
    float,
    Field(strict=True, allow_inf_nan=False, ge=0.0, description="sender clock, s"),
]

# Fixed-size vectors, sent as JSON arrays.
Pose2 = tuple[Finite, Finite, Finite]
"""[x (m), y (m), theta (rad)]"""
Point2 = tuple[Finite, Finite]
"""[x (m), y (m)]"""
Pose6 = tuple[Finite, Finite, Finite, Finite, Finite, Finite]
"""[x, y, z (m), roll, pitch, yaw (rad)]"""
SolePose = tuple[Finite, Finite, Finite, Finite]
"""[x, y, z (m), yaw (rad)] of the sole frame"""

Side = Literal["left", "right"]
Frame = Literal["world", "robot"]
LogLevel = Literal["debug", "info", "warning", "error", "critical"]

JOINT_COUNT = 12
"""Joints actuated by the pattern generator: 6 per leg."""

WORKSPACE_RADIUS_M = 10.0
"""Default workspace (m): a target whose world position lies farther from the world origin is
refused (by the api and the navigator; each may be configured smaller or larger)."""

SCHEMA_NAMESPACE = "railstep"


class Message(BaseModel):
    """Base of every message: frozen, unknown fields refused, stamped."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    t: Stamp


class Target(Message):
    """Where the operator wants the robot to go: a pose goal."""

    x: Finite = Field(description="m")
    y: Finite = Field(description="m")
    theta: Annotated[Finite, AfterValidator(wrap_angle)] = Field(
        default=0.0, description="rad, wrapped to (-pi, pi]"
    )
    frame: Frame = Field(default="world", description="'robot' is relative to the base now")
    source: str = Field(min_length=1, description="who sent it: 'api', 'operator', 'replay'...")


StickAxis = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-1.0, le=1.0)]
"""One stick axis, a fraction in [-1, 1]."""


class Steer(Message):
    """A stick: the operator's streamed steering command (the paper's Fig. 7 joystick).

    Each axis is the fraction of the largest displacement per step that the robot's landing
    area allows at the canonical stance: ``x`` forward and ``y`` left COM displacement, ``yaw``
    counter-clockwise body turn, all in the body frame. All zeros means stop where you are;
    so does no Steer for STEER_TIMEOUT_S.
    """

    x: StickAxis = Field(description="forward COM displacement, fraction of the largest")
    y: StickAxis = Field(description="leftward COM displacement, fraction of the largest")
    yaw: StickAxis = Field(description="counter-clockwise body turn, fraction of the largest")
    source: str = Field(min_length=1, description="who sent it: 'api', 'operator', 'foxglove'...")

    @property
    def centred(self) -> bool:
        """True when every axis is zero: the stick is released."""
        return self.x == 0.0 and self.y == 0.0 and self.yaw == 0.0


class Heartbeat(Message):
    """Operator dead-man signal; silence for HEARTBEAT_TIMEOUT_S means stop."""

    source: str = Field(min_length=1, description="the operator client sending it")
    seq: Int = Field(ge=0, description="increments by one per beat")


class StopCommand(Message):
    """Stop walking now: the navigator drops its target and the robot stands still."""

    source: str = Field(min_length=1)
    reason: str = ""


class Milestone(Message):
    """One planner step: the footstep the navigator committed to."""

    i: Int = Field(ge=0, description="step index")
    swing: Side | None = Field(description="swinging foot; null for a double-support step")
    left: Pose2 = Field(description="left sole [x, y, theta]")
    right: Pose2 = Field(description="right sole [x, y, theta]")
    com: Pose2 = Field(description="centre of mass [x, y, heading]")
    target: Pose2 = Field(description="goal the step aims at [x, y, theta]")
    s: Finite | None = Field(default=None, description="path parameter, null if not on a path")
    feasible: Bool
    escape: Bool = Field(description="true when the step escapes a local minimum")


Range = tuple[Finite, Finite]
"""[lower, upper], lower <= upper"""


class PlannedRail(BaseModel):
    """The virtual rail of a step (eq. 14-19): a straight nominal COM path from ``start`` to
    ``goal``, parametrised by s in [0, 1]; the feet follow the canonical stance along it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    i: Int = Field(ge=0, description="index of the step this rail is for")
    start: Pose2 = Field(
        description="COM [x, y, heading] at s = 0: the step's start, or the canonical COM of "
        "the pivot foot after a deadlock (eq. 23-26)"
    )
    goal: Pose2 = Field(description="COM [x, y, heading] at s = 1: the target")
    s: Finite | None = Field(description="rail parameter of the landing, null when standing")
    p_fc: Point2 = Field(description="COM-to-left-foot offset in the body frame [x, y], m")
    theta_fb: Finite = Field(description="body-to-left-foot yaw offset, rad")


class PlannedLandingArea(BaseModel):
    """Where the swing foot of a step may land: a box in the support sole's frame (x forward,
    y left, m; yaw relative to the support sole, rad), already mirrored for a right swing."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    i: Int = Field(ge=0, description="index of the step")
    swing: Side = Field(description="the foot that lands")
    support: Pose2 = Field(description="support sole [x, y, theta], world frame")
    x: Range = Field(description="swing sole x in the support frame, m")
    y: Range = Field(description="swing sole y in the support frame, m")
    theta: Range = Field(description="swing sole yaw relative to the support sole, rad")


class NavigatorPlan(Message):
    """What the navigator is about to do, published with every decision: the step being walked
    and the steps planned after it (each as its Milestone would be, ``t`` the stamp of the
    step request it answers), the rail and landing area of the next step. Later steps assume
    the current command holds (the target, or the stick held). Empty when standing with no
    command."""

    steps: tuple[Milestone, ...] = Field(description="the step walked, then the planned ones")
    rail: PlannedRail | None = Field(description="virtual rail of the next step")
    landing_area: PlannedLandingArea | None = Field(description="landing box of the next step")
    command: Literal["target", "steer", "stop"] | None = Field(
        description="what drives the plan: a pose target, a stick, a stop; null: nothing yet"
    )


# -- the navigator's goal memory (railstep/navigator/goal, latched) -----------------------


class HeldStick(BaseModel):
    """The stick a navigator was walking by: its axes (fractions in [-1, 1], body frame, as
    `Steer`) and who sent it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    x: StickAxis = Field(description="forward COM displacement, fraction of the largest")
    y: StickAxis = Field(description="leftward COM displacement, fraction of the largest")
    yaw: StickAxis = Field(description="counter-clockwise body turn, fraction of the largest")
    source: str = Field(min_length=1, description="the stick's sender")


class NavigatorGoal(Message):
    """The navigator's goal memory: what it steers to and whether an operator's dead-man is
    armed. Published whenever either changes (not with every stick or heartbeat), then again
    unchanged every NAVIGATOR_GOAL_REFRESH_S, and latched (`schemas.keys.LATCHED_KEYS`): a
    navigator that (re)starts reads it and goes on with it. ``t`` is the sender's wall clock
    (s since the epoch) when the memory last changed, from which the next navigator tells its
    age: a stick held since longer than STEER_TIMEOUT_S is a stop."""

    command: Literal["target", "steer", "stop"] | None = Field(
        description="a pose target, a held stick, a stop; null: nothing commanded yet"
    )
    target: Pose2 | None = Field(
        default=None,
        description="the target [x, y, theta], world frame (a robot-frame target resolved when "
        "it was received); set exactly when command is 'target'",
    )
    stick: HeldStick | None = Field(
        default=None, description="the stick walked by; set exactly when command is 'steer'"
    )
    deadman_armed: Bool = Field(
        description="an operator's heartbeats were being heard: the next navigator waits for "
        "one (up to HEARTBEAT_TIMEOUT_S) before it walks, and stops if none comes"
    )

    @model_validator(mode="after")
    def _one_command(self) -> "NavigatorGoal":
        if (self.target is not None) != (self.command == "target"):
            raise ValueError("target is set exactly when command is 'target'")
        if (self.stick is not None) != (self.command == "steer"):
            raise ValueError("stick is set exactly when command is 'steer'")
        return self


# -- end of the navigator's goal memory ---------------------------------------------------


class StepRequest(Message):
    """The pattern generator asks the navigator for step ``i``, to start from ``left``/``right``:
    the feet after the step in progress (its support foot as MEASURED, its swing foot at its
    landing target). The navigator answers with a Milestone of the same ``i``, and answers again
    whenever the target changes before step ``i`` starts."""

    i: Int = Field(ge=0, description="index of the step asked for")
    left: Pose2 = Field(description="left sole [x, y, theta] the step starts from")
    right: Pose2 = Field(description="right sole [x, y, theta] the step starts from")


class Contacts(BaseModel):
    """Which soles touch the ground."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    left: Bool
    right: Bool


class RobotState(Message):
    """The simulated robot's measured state, published at >= ROBOT_STATE_RATE_HZ."""

    base: Pose6 = Field(description="floating base [x, y, z, roll, pitch, yaw]")
    left_foot: SolePose = Field(description="left sole [x, y, z, yaw]")
    right_foot: SolePose = Field(description="right sole [x, y, z, yaw]")
    contacts: Contacts
    cop: Point2 | None = Field(description="centre of pressure [x, y]; null when airborne")
    fallen: Bool
    step: Int = Field(ge=0, description="index of the step being walked")
    walking: Bool = Field(default=False, description="a step is in progress (from the command)")
    holding: Bool = Field(
        default=False,
        description="the robot's watchdog is in control: joint commands stopped coming, so it "
        "sets its feet down and stands; it takes commands again only once it stands",
    )


# --- joints: names once (contract v2, issue 16) ------------------------------------------------

CONTRACT_VERSION = 2
"""Version of this message contract, recorded in every MCAP file's run metadata. v2: joint
names are schemas.JOINT_NAMES and no longer travel with each joint message; the recorder's
copy of the 200 Hz streams travels in blocks (RobotTicks, JointCommands)."""

LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
"""The joints of one leg, hip to sole."""
JOINT_NAMES: tuple[str, ...] = tuple(f"{s}_{j}" for s in ("left", "right") for j in LEG_JOINTS)
"""The one joint order of every joint vector (q, dq, targets): left leg then right leg."""
assert len(JOINT_NAMES) == JOINT_COUNT


def _joint_names(names: tuple[str, ...]) -> tuple[str, ...]:
    if names != JOINT_NAMES:
        raise ValueError(
            f"joint names must be schemas.JOINT_NAMES {list(JOINT_NAMES)} in that order "
            f"(or be left out), got {list(names)}"
        )
    return JOINT_NAMES


JointNames = Annotated[
    tuple[str, ...],
    AfterValidator(_joint_names),
    Field(
        default=JOINT_NAMES,
        exclude=True,  # never sent (v2): a v1 message that has them still decodes
        description="optional (v1 sent them): must be schemas.JOINT_NAMES, the order of the "
        "vectors",
    ),
]
JointVector = Annotated[tuple[Finite, ...], Field(min_length=JOINT_COUNT, max_length=JOINT_COUNT)]
"""One value per joint, in schemas.JOINT_NAMES order."""


class JointCommand(Message):
    """Joint position targets from the pattern generator, at JOINT_COMMAND_RATE_HZ."""

    names: JointNames
    positions: JointVector = Field(description="rad, schemas.JOINT_NAMES order")
    seq: Int = Field(ge=0, description="increments by one per command")
    step: Int = Field(default=0, ge=0, description="index of the step being walked")
    walking: Bool = Field(default=False, description="a step is in progress")


class JointState(Message):
    """Measured joint positions and velocities from the robot."""

    names: JointNames
    positions: JointVector = Field(description="rad, schemas.JOINT_NAMES order")
    velocities: JointVector = Field(description="rad/s, schemas.JOINT_NAMES order")


# --- blocks of ticks for the recorder (contract v2, issue 16) -------------------------------

WallAge = Annotated[
    float,
    Field(
        strict=True,
        allow_inf_nan=False,
        ge=0.0,
        description="wall-clock s from this tick to the block's publication (the recorder "
        "logs the tick that long before it received the block)",
    ),
]


class RobotTick(BaseModel):
    """One robot tick in a RobotTicks block: the state and the joint measurements of that
    tick (the JointState of time ``state.t``), without names."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    state: RobotState
    positions: JointVector = Field(description="rad, schemas.JOINT_NAMES order")
    velocities: JointVector = Field(description="rad/s, schemas.JOINT_NAMES order")
    age_s: WallAge

    def joint_state(self) -> JointState:
        """This tick's joint measurements as the JointState the robot measured at state.t."""
        return JointState(t=self.state.t, positions=self.positions, velocities=self.velocities)


def _check_block(t: float, last_t: float, order: list[float], what: str) -> None:
    """Ticks in strictly increasing ``order`` (their ``what``); the block stamped ``t`` with its
    last tick's ``last_t``."""
    for before, after in zip(order, order[1:], strict=False):
        if not after > before:
            raise ValueError(f"{what} must increase from tick to tick: {after!r} after {before!r}")
    if t != last_t:
        raise ValueError(f"a block is stamped with its last tick's t ({last_t!r}), not {t!r}")


class RobotTicks(Message):
    """Consecutive robot ticks, for the recorder: every ROBOT_TICKS_PER_BLOCK ticks (and the
    ticks left at shutdown) the robot publishes the ticks since its last block, oldest first,
    reliably. ``t`` is the last tick's state.t (robot clock, s)."""

    ticks: tuple[RobotTick, ...] = Field(
        min_length=1,
        max_length=ROBOT_TICKS_PER_BLOCK,
        description=f"1 to {ROBOT_TICKS_PER_BLOCK} ticks, oldest first, t increasing",
    )

    @model_validator(mode="after")
    def _consecutive(self) -> "RobotTicks":
        stamps = [tick.state.t for tick in self.ticks]
        _check_block(self.t, stamps[-1], stamps, "state.t")
        return self


class CommandTick(BaseModel):
    """One joint command in a JointCommands block, as it was sent to the robot."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    command: JointCommand
    age_s: WallAge


class JointCommands(Message):
    """The pattern generator's joint commands, for the recorder: every ROBOT_TICKS_PER_BLOCK
    commands (and those left at shutdown) in one block, oldest first, reliably. ``t`` is the
    last command's t (robot clock, s)."""

    ticks: tuple[CommandTick, ...] = Field(
        min_length=1,
        max_length=ROBOT_TICKS_PER_BLOCK,
        description=f"1 to {ROBOT_TICKS_PER_BLOCK} commands, oldest first, seq increasing",
    )

    @model_validator(mode="after")
    def _consecutive(self) -> "JointCommands":
        seqs = [tick.command.seq for tick in self.ticks]
        _check_block(self.t, self.ticks[-1].command.t, seqs, "command.seq")
        return self


class LogRecord(Message):
    """One log line a service publishes on railstep/log/<service>."""

    level: LogLevel
    service: str = Field(min_length=1)
    message: str
