"""The keyboard operator's pure core: keys -> targets and commands, step size, status screen.

No I/O and no clock: the shell passes in every byte read, every message received and every
time stamp, and publishes what the core hands back. Everything here is therefore testable
without a terminal or a bus.

Frames: a move key shifts the goal in the ROBOT's frame (x forward, y left, theta
counter-clockwise) relative to the current target pose, or to the measured base pose when no
target is set; the resulting goal is sent in the world frame.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass

from schemas import (
    HEARTBEAT_RATE_HZ,
    STOP_KEY,
    TARGET_KEY,
    Heartbeat,
    LogRecord,
    RobotState,
    StopCommand,
    Target,
    wrap_angle,
)
from schemas.messages import Message

SOURCE = "operator"
"""What the operator writes in ``source`` fields, and its liveliness service name."""

# Step size: one level scales both steps, so +/- keeps moves and turns in proportion.
LINEAR_STEP_INCREMENT_M = 0.05
ANGULAR_STEP_INCREMENT_RAD = 0.1
MIN_STEP_LEVEL = 1  # 0.05 m / 0.1 rad: finer than the robot can place a foot anyway
MAX_STEP_LEVEL = 10  # 0.5 m / 1.0 rad per key press: a repeating key must not fling the goal
DEFAULT_STEP_LEVEL = 2  # 0.1 m / 0.2 rad

# How far the target may lead the measured base (m). A held key repeats ~30 times a second
# and a terminal reports no key release: without a bound, holding `i` for a few seconds
# would send the goal metres away, and the robot would walk on after the key is let go.
MAX_LEAD_M = 1.5

# A robot state older than this is shown as stale: the robot publishes at >= 100 Hz.
STALE_STATE_S = 0.5


@dataclass(frozen=True)
class Pose:
    """A planar pose: x, y (m), theta (rad, wrapped to (-pi, pi])."""

    x: float
    y: float
    theta: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", wrap_angle(self.theta))

    def compose(self, dx: float, dy: float, dtheta: float) -> Pose:
        """This pose moved by (dx, dy) m in its own frame and turned by dtheta rad."""
        cos_t, sin_t = math.cos(self.theta), math.sin(self.theta)
        return Pose(
            self.x + cos_t * dx - sin_t * dy,
            self.y + sin_t * dx + cos_t * dy,
            self.theta + dtheta,
        )


def base_pose(state: RobotState) -> Pose:
    """The measured floating base projected on the ground: x, y (m) and yaw (rad)."""
    x, y, _z, _roll, _pitch, yaw = state.base
    return Pose(x, y, yaw)


class Command(enum.Enum):
    """What a key asks for."""

    FORWARD = "forward"
    BACK = "back"
    LEFT = "left"
    RIGHT = "right"
    TURN_LEFT = "turn left"
    TURN_RIGHT = "turn right"
    STEP_UP = "step size up"
    STEP_DOWN = "step size down"
    STOP = "stop"
    QUIT = "quit"
    HELP = "help"


# Move commands -> (forward, left, turn) in units of (linear, linear, angular) step.
MOVES: dict[Command, tuple[int, int, int]] = {
    Command.FORWARD: (1, 0, 0),
    Command.BACK: (-1, 0, 0),
    Command.LEFT: (0, 1, 0),
    Command.RIGHT: (0, -1, 0),
    Command.TURN_LEFT: (0, 0, 1),
    Command.TURN_RIGHT: (0, 0, -1),
}

# Key tokens (from KeyDecoder) -> commands. Letters are matched case-insensitively.
KEYMAP: dict[str, Command] = {
    "i": Command.FORWARD,
    "UP": Command.FORWARD,
    "k": Command.BACK,
    "DOWN": Command.BACK,
    "j": Command.LEFT,
    "LEFT": Command.LEFT,
    "l": Command.RIGHT,
    "RIGHT": Command.RIGHT,
    "u": Command.TURN_LEFT,
    "o": Command.TURN_RIGHT,
    "+": Command.STEP_UP,
    "=": Command.STEP_UP,  # the unshifted '+' key
    "-": Command.STEP_DOWN,
    "_": Command.STEP_DOWN,
    " ": Command.STOP,
    "q": Command.QUIT,
    "\x03": Command.QUIT,  # Ctrl-C, should the terminal deliver it as a byte
    "\x04": Command.QUIT,  # Ctrl-D
    "?": Command.HELP,
    "h": Command.HELP,
}


def command_for(token: str) -> Command | None:
    """The command bound to a key token, None for an unbound key."""
    return KEYMAP.get(token) or KEYMAP.get(token.lower())


_ARROWS = {"A": "UP", "B": "DOWN", "C": "RIGHT", "D": "LEFT"}
_ESC = 0x1B


class KeyDecoder:
    """Bytes from a terminal -> key tokens: one character, or UP/DOWN/LEFT/RIGHT for arrows.

    Arrows come as ``ESC [ A`` (normal cursor mode) or ``ESC O A`` (application mode), maybe
    with modifiers (``ESC [ 1 ; 2 A``); other escape sequences (function keys...) are dropped.
    A read may end inside a sequence: the tail is kept for the next ``feed``, and the shell
    calls ``flush`` when nothing followed a lone ESC for a while (the Esc key itself).
    """

    def __init__(self) -> None:
        self._buffer = b""

    @property
    def pending(self) -> bool:
        """True while an incomplete escape sequence waits for its next bytes."""
        return bool(self._buffer)

    def flush(self) -> list[str]:
        """Give up on an incomplete escape sequence (the Esc key alone): it is dropped."""
        self._buffer = b""
        return []

    def feed(self, data: bytes) -> list[str]:
        """The key tokens completed by ``data``."""
        buffer = self._buffer + data
        tokens: list[str] = []
        i = 0
        while i < len(buffer):
            if buffer[i] != _ESC:
                # One byte per key: the keys we bind are ASCII; other bytes become unbound tokens.
                tokens.append(chr(buffer[i]))
                i += 1
                continue
            end, token = _escape_sequence(buffer, i)
            if end is None:
                break  # incomplete: wait for more bytes
            if token is not None:
                tokens.append(token)
            i = end
        self._buffer = buffer[i:]
        return tokens


def _escape_sequence(buffer: bytes, start: int) -> tuple[int | None, str | None]:
    """(end, token) of the escape sequence at ``start``; end None when it is incomplete."""
    if start + 1 >= len(buffer):
        return None, None
    kind = chr(buffer[start + 1])
    if kind == "O":  # SS3: ESC O <final>
        if start + 2 >= len(buffer):
            return None, None
        return start + 3, _ARROWS.get(chr(buffer[start + 2]))
    if kind == "[":  # CSI: ESC [ <parameters and intermediates 0x20-0x3f> <final 0x40-0x7e>
        j = start + 2
        while j < len(buffer) and 0x20 <= buffer[j] <= 0x3F:
            j += 1
        if j >= len(buffer):
            return None, None
        if not 0x40 <= buffer[j] <= 0x7E:
            return j, None  # malformed: drop what came so far, decode the rest as keys
        return j + 1, _ARROWS.get(chr(buffer[j]))
    # ESC then an ordinary key: Esc pressed before it (or Alt+key). Drop the ESC only.
    return start + 1, None


@dataclass(frozen=True)
class Reaction:
    """What the shell must do after a key: publish ``messages`` in order, quit if asked."""

    messages: tuple[tuple[str, Message], ...] = ()
    quit: bool = False


def heartbeat(seq: int, t: float, source: str = SOURCE) -> Heartbeat:
    """The ``seq``-th heartbeat, stamped ``t`` (s, sender clock)."""
    return Heartbeat(t=t, source=source, seq=seq)


@dataclass
class OperatorCore:
    """The operator's state and its reaction to keys and to what the bus reports.

    ``target`` is the goal the navigator is believed to pursue: the last one this operator
    sent, or one another source (the api) sent; a stop from anyone clears it.
    """

    source: str = SOURCE
    step_level: int = DEFAULT_STEP_LEVEL
    target: Pose | None = None
    robot: RobotState | None = None
    robot_received_at: float | None = None  # shell's clock, s
    alive: frozenset[str] = frozenset()
    help_visible: bool = False
    targets_sent: int = 0
    stops_sent: int = 0
    notice: str = "ready"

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
    def press(self, token: str, t: float) -> Reaction:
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
            # Leaving must not leave the robot walking to a goal nobody watches any more.
            reaction = self._stop(t, "operator quit")
            self.notice = "stop sent, quit"
            return Reaction(reaction.messages, quit=True)
        assert command is Command.HELP
        self.help_visible = not self.help_visible
        self.notice = "help shown" if self.help_visible else "help hidden"
        return Reaction()

    def _move(self, command: Command, t: float) -> Reaction:
        reference = self.target
        if reference is None and self.robot is not None:
            reference = base_pose(self.robot)
        if reference is None:
            self.notice = "no robot state yet: nothing to move relative to"
            return Reaction()
        forward, left, turn = MOVES[command]
        goal = reference.compose(
            forward * self.linear_step_m, left * self.linear_step_m, turn * self.angular_step_rad
        )
        if self.robot is not None:
            base = base_pose(self.robot)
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
        if target.frame == "world":
            self.target = Pose(target.x, target.y, target.theta)
        elif self.robot is not None:  # 'robot' frame: relative to the base when it was sent
            self.target = base_pose(self.robot).compose(target.x, target.y, target.theta)
        else:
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

    # -- status screen --------------------------------------------------------------------
    def mode(self) -> str:
        """standing / walking / fallen, or unknown without a robot state."""
        if self.robot is None:
            return "unknown (no robot state yet)"
        if self.robot.fallen:
            return "FALLEN"
        # `walking` is a recent RobotState field: an older robot without it reads as standing.
        return "walking" if getattr(self.robot, "walking", False) else "standing"

    def screen(self, now: float) -> list[str]:
        """The status screen's lines at shell time ``now`` (s), without line endings.

        Kept within 80 columns for poses under 100 m; the shell crops to the terminal.
        """
        lines = [
            "railstep operator" + "    (? help, q quit)",
            "",
            "target     " + (_pose_text(self.target) if self.target else NO_TARGET_TEXT),
            "measured   " + self._measured_text(now),
            "mode       " + self.mode(),
            "steps      "
            + (str(self.robot.step) if self.robot is not None else "-")
            + f"    targets sent {self.targets_sent}, stops sent {self.stops_sent}",
            f"step size  {self.linear_step_m:.2f} m / {self.angular_step_rad:.1f} rad"
            f"  ({math.degrees(self.angular_step_rad):.0f} deg)   +/- to change",
            "services   " + (", ".join(sorted(self.alive)) if self.alive else "none seen"),
            "",
            "last       " + self.notice,
            "",
            "keys       i/Up fwd  k/Down back  j/Left left  l/Right right  u/o turn",
            "           +/- step size  space stop  q quit  ? help",
        ]
        if self.help_visible:
            lines += ["", *HELP_TEXT]
        return lines

    def _measured_text(self, now: float) -> str:
        if self.robot is None:
            return "no robot state yet"
        text = _pose_text(base_pose(self.robot))
        if self.robot_received_at is not None and now - self.robot_received_at > STALE_STATE_S:
            text += f"  STALE {now - self.robot_received_at:.1f} s"
        return text


NO_TARGET_TEXT = "none: moves start from the measured base"

HELP_TEXT = [
    "Moves are in the robot's frame, from the current target if one is set, else",
    "from the measured base; the goal goes out as a world-frame Target.",
    "  i / Up     forward one step          k / Down   back one step",
    "  j / Left   left one step             l / Right  right one step",
    "  u          turn left (ccw)           o          turn right (cw)",
    "  + / -      step size up / down       space      stop now (clears the target)",
    "  ?          hide this help            q          stop and quit",
    f"The target stays within {MAX_LEAD_M} m of the robot. Heartbeats go out at",
    f"{HEARTBEAT_RATE_HZ} Hz: when this program dies, the navigator stops the robot.",
]


def _pose_text(pose: Pose) -> str:
    return (
        f"x={pose.x:+.3f} m  y={pose.y:+.3f} m  theta={pose.theta:+.3f} rad "
        f"({math.degrees(pose.theta):+.1f} deg)"
    )


_SHOWN_LOG_LEVELS = frozenset({"warning", "error", "critical"})


def _distance(a: Pose, b: Pose) -> float:
    return math.hypot(a.x - b.x, a.y - b.y)


def _clamp_level(level: int) -> int:
    return max(MIN_STEP_LEVEL, min(MAX_STEP_LEVEL, int(level)))
