"""The operator's status screen as lines of text (pure: the shell paints them).

Poses are shown as x, y (m) and theta (rad, and deg); the robot state's age is measured on
the shell's monotonic clock.
"""

from __future__ import annotations

import math

from operator_cli.keyboard.bindings import MAX_LEAD_M, STALE_STATE_S
from operator_cli.keyboard.core import OperatorCore, base_pose
from planar import Pose2
from schemas import HEARTBEAT_RATE_HZ


def mode_text(core: OperatorCore) -> str:
    """standing / walking / fallen, or unknown without a robot state."""
    if core.robot is None:
        return "unknown (no robot state yet)"
    if core.robot.fallen:
        return "FALLEN"
    # `walking` is a recent RobotState field: an older robot without it reads as standing.
    return "walking" if getattr(core.robot, "walking", False) else "standing"


def render(core: OperatorCore, now: float) -> list[str]:
    """The status screen's lines at shell time ``now`` (s), without line endings.

    Kept within 80 columns for poses under 100 m; the shell crops to the terminal.
    """
    lines = [
        "railstep operator" + "    (? help, q quit)",
        "",
        "target     " + (_pose_text(core.target) if core.target else NO_TARGET_TEXT),
        "measured   " + _measured_text(core, now),
        "mode       " + mode_text(core),
        "steps      "
        + (str(core.robot.step) if core.robot is not None else "-")
        + f"    targets sent {core.targets_sent}, stops sent {core.stops_sent}",
        f"step size  {core.linear_step_m:.2f} m / {core.angular_step_rad:.1f} rad"
        f"  ({math.degrees(core.angular_step_rad):.0f} deg)   +/- to change",
        "services   " + (", ".join(sorted(core.alive)) if core.alive else "none seen"),
        "",
        "last       " + core.notice,
        "",
        "keys       i/Up fwd  k/Down back  j/Left left  l/Right right  u/o turn",
        "           +/- step size  space stop  q quit  ? help",
    ]
    if core.help_visible:
        lines += ["", *HELP_TEXT]
    return lines


def _measured_text(core: OperatorCore, now: float) -> str:
    if core.robot is None:
        return "no robot state yet"
    text = _pose_text(base_pose(core.robot))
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
