"""The operator's status screen as lines of text (pure: the shell paints them).

Poses are shown as x, y (m) and theta (rad, and deg); the robot state's age is measured on
the shell's monotonic clock.
"""

from __future__ import annotations

import math

from operator_cli.keyboard.core import OperatorCore, OperatorView
from operator_cli.keyboard.hold import HoldCore
from planar import Pose2
from schemas import HEARTBEAT_RATE_HZ
from services.common.key_bindings import MAX_LEAD_M, STALE_STATE_S
from services.common.targets import body_pose


def mode_text(core: OperatorView) -> str:
    """standing / walking / fallen, or unknown without a robot state."""
    if core.robot is None:
        return "unknown (no robot state yet)"
    if core.robot.fallen:
        return "FALLEN"
    # `walking` is a recent RobotState field: an older robot without it reads as standing.
    return "walking" if getattr(core.robot, "walking", False) else "standing"


def render(core: OperatorView, now: float) -> list[str]:
    """The status screen's lines at shell time ``now`` (s), without line endings.

    Kept within 80 columns for poses under 100 m; the shell crops to the terminal.
    """
    if isinstance(core, HoldCore):
        return _render_hold(core, now)
    assert isinstance(core, OperatorCore)
    return _layout(
        core,
        "railstep operator",
        [
            "target     " + (_pose_text(core.target) if core.target else NO_TARGET_TEXT),
            *_robot_lines(core, now, f"targets sent {core.targets_sent}"),
            f"step size  {core.linear_step_m:.2f} m / {core.angular_step_rad:.1f} rad"
            f"  ({math.degrees(core.angular_step_rad):.0f} deg)   +/- to change",
        ],
        [
            "keys       i/Up fwd  k/Down back  j/Left left  l/Right right  u/o turn",
            "           +/- step size  space stop  q quit  ? help",
        ],
        HELP_TEXT,
    )


def _layout(
    core: OperatorView, title: str, body: list[str], keys: list[str], help_text: list[str]
) -> list[str]:
    """Title, the mode's lines, the services, the last notice, the keys, and the help."""
    lines = [
        title + "    (? help, q quit)",
        "",
        *body,
        "services   " + (", ".join(sorted(core.alive)) if core.alive else "none seen"),
        "",
        "last       " + core.notice,
        "",
        *keys,
    ]
    if core.help_visible:
        lines += ["", *help_text]
    return lines


def _robot_lines(core: OperatorView, now: float, sent: str) -> list[str]:
    """The measured pose, the mode, the step count and what was sent."""
    steps = str(core.robot.step) if core.robot is not None else "-"
    return [
        "measured   " + _measured_text(core, now),
        "mode       " + mode_text(core),
        f"steps      {steps}    {sent}, stops sent {core.stops_sent}",
    ]


def _measured_text(core: OperatorView, now: float) -> str:
    if core.robot is None:
        return "no robot state yet"
    text = _pose_text(body_pose(core.robot))
    if core.robot_received_at is not None and now - core.robot_received_at > STALE_STATE_S:
        text += f"  STALE {now - core.robot_received_at:.1f} s"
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


def _pose_text(pose: Pose2) -> str:
    return (
        f"x={pose.x:+.3f} m  y={pose.y:+.3f} m  theta={pose.theta:+.3f} rad "
        f"({math.degrees(pose.theta):+.1f} deg)"
    )


def _render_hold(core: HoldCore, now: float) -> list[str]:
    stick = core.stick
    held = f"   ({core.held!r} held)" if core.held is not None else "   (centred)"
    return _layout(
        core,
        "railstep operator  hold to walk",
        [
            f"stick      x={stick.x:+.2f}  y={stick.y:+.2f}  yaw={stick.yaw:+.2f}{held}",
            f"speed      {core.speed:.1f} of the largest step   +/- to change",
            "target     " + (_pose_text(core.target) if core.target else "none"),
            *_robot_lines(core, now, f"steers sent {core.steers_sent}"),
        ],
        [
            "keys       u i o / j k l / m , .  hold to walk, let go to stop",
            "           shift sideways  k/space stop  +/- speed  q quit  ? help",
        ],
        HOLD_HELP_TEXT,
    )


HOLD_HELP_TEXT = [
    "Hold a key to walk, as teleop_twist_keyboard: the robot walks on while the key's",
    "repeats arrive and stops in its canonical stance when they stop.",
    "  u i o    forward, turning left / straight / turning right",
    "  j   l    turn on the spot left / right        k, space   stop now",
    "  m , .    back, turning right / straight / turning left",
    "  U I O / J L / M < >   the same, stepping sideways instead of turning",
    "  + / -    speed (fraction of the largest step)  any other key stops",
    f"Heartbeats go out at {HEARTBEAT_RATE_HZ} Hz: when this program dies, the robot stops.",
]
