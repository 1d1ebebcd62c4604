"""The one planar geometry of railstep: poses on the ground, stances, angle wrapping, frames.

Units: metres and radians; angles wrapped to (-pi, pi]. A pose is (x, y, theta): a position
and a yaw about z, in the world frame unless a function says which frame. Every function takes
any (x, y, theta) sequence and returns `Pose2`.

Pure math and the lowest layer: it imports nothing from railstep, and `schemas`, `robot_sim`,
`services` and `operator_cli` all import it (never the other way round).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

TAU = 2.0 * math.pi
"""One full turn (rad)."""


def wrap_angle(angle: float) -> float:
    """Angle in (-pi, pi]; every angle difference in the navigator goes through it."""
    wrapped = math.remainder(angle, TAU)
    return math.pi if wrapped <= -math.pi else wrapped


class Pose2(NamedTuple):
    """A pose on the ground: position (m) and yaw about z (rad) in the world frame."""

    x: float
    y: float
    theta: float

    def wrapped(self) -> Pose2:
        """The same pose with theta wrapped to (-pi, pi]."""
        return Pose2(self.x, self.y, wrap_angle(self.theta))


class Stance(NamedTuple):
    """Both feet on the ground: the left and right sole poses, world frame."""

    left: Pose2
    right: Pose2

    def foot(self, side: str) -> Pose2:
        """The pose of the ``side`` ('left' or 'right') foot."""
        return self.left if side == "left" else self.right

    def with_foot(self, side: str, pose: Pose2) -> Stance:
        """This stance with the ``side`` foot moved to ``pose``."""
        return Stance(pose, self.right) if side == "left" else Stance(self.left, pose)


SIDES = ("left", "right")
"""The two feet, left first (the order of `Stance`)."""


def other_side(side: str) -> str:
    """'right' for 'left' and 'left' for 'right'."""
    return "right" if side == "left" else "left"


def side_sign(side: str) -> float:
    """+1 for the left foot, -1 for the right: the sign of p_FC in eq. (9)-(10)."""
    return 1.0 if side == "left" else -1.0


def rotate(theta: float, x: float, y: float) -> tuple[float, float]:
    """R(theta) [x y]^T, eq. (11): the vector (x, y) rotated by theta (rad) counter-clockwise."""
    c, s = math.cos(theta), math.sin(theta)
    return c * x - s * y, s * x + c * y


def mean_yaw(a: float, b: float) -> float:
    """Circular mean of two yaws (rad, in (-pi, pi]): half way along the short arc between them.

    The one mean of the project, eq. (13) included. Symmetric, mean_yaw(a, b) == mean_yaw(b, a)
    bit for bit: the desired COM of a step (stepping foot, support foot) is then the very
    midpoint the next decision starts from (left, right). Yaws exactly pi apart have no short
    arc; their mean is then (a + b) / 2 of the wrapped yaws, the same whichever comes first.
    """
    a, b = wrap_angle(a), wrap_angle(b)
    half_sum = 0.5 * (a + b)
    if abs(a - b) > math.pi:  # the short arc crosses +-pi: the mean lies opposite half_sum
        half_sum += math.pi
    return wrap_angle(half_sum)


def midpoint(a: Sequence[float], b: Sequence[float]) -> Pose2:
    """Midpoint of two (x, y, theta) poses; the yaw is their circular mean."""
    return Pose2(0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), mean_yaw(a[2], b[2]))


def relative_pose(pose: Sequence[float], frame: Sequence[float]) -> Pose2:
    """`pose` (world) expressed in the frame whose world pose is `frame` (yaw wrapped).

    The inverse of `compose`: ``compose(frame, relative_pose(pose, frame))`` is ``pose``.
    """
    x, y = rotate(-frame[2], pose[0] - frame[0], pose[1] - frame[1])
    return Pose2(x, y, wrap_angle(pose[2] - frame[2]))


def compose(frame: Sequence[float], local: Sequence[float]) -> Pose2:
    """`local`, a pose given in the frame whose world pose is `frame`, in the world.

    Robot frame to world: with `frame` the measured body pose and `local` (forward m, left m,
    turn rad), this is the world goal. The yaw is wrapped; the inverse of `relative_pose`.
    """
    x, y = rotate(frame[2], local[0], local[1])
    return Pose2(frame[0] + x, frame[1] + y, wrap_angle(frame[2] + local[2]))


def canonical_foot(com: Pose2, side: str, p_fc: tuple[float, float], theta_fb: float) -> Pose2:
    """Foot of the canonical stance of a COM configuration, eq. (9)-(10) (NOTES.md signs)."""
    sign = side_sign(side)
    dx, dy = rotate(com.theta, p_fc[0], p_fc[1])
    return Pose2(com.x + sign * dx, com.y + sign * dy, wrap_angle(com.theta + sign * theta_fb))


def canonical_stance(com: Pose2, p_fc: tuple[float, float], theta_fb: float) -> Stance:
    """Both feet of the canonical stance of a COM configuration, eq. (9)-(10).

    ``p_fc`` (m) is the left foot's offset from the COM in the COM frame, ``theta_fb`` (rad) its
    yaw from the body; the right foot mirrors them.
    """
    return Stance(
        canonical_foot(com, "left", p_fc, theta_fb), canonical_foot(com, "right", p_fc, theta_fb)
    )


def canonical_com_of_pivot(
    pivot: Pose2, side: str, p_fc: tuple[float, float], theta_fb: float
) -> Pose2:
    """COM configuration whose canonical stance holds the pivot foot, eq. (25)-(26)."""
    sign = side_sign(side)
    theta_b = wrap_angle(pivot.theta - sign * theta_fb)  # (26)
    dx, dy = rotate(theta_b, p_fc[0], p_fc[1])
    return Pose2(pivot.x - sign * dx, pivot.y - sign * dy, theta_b)  # (25)


def pose_distance(a: Pose2, b: Pose2, yaw_radius: float) -> float:
    """One measure for position and yaw: a yaw change counts as the arc it sweeps at
    `yaw_radius` metres (the foot-to-COM lever |p_FC|)."""
    dtheta = wrap_angle(a.theta - b.theta)
    return math.hypot(a.x - b.x, a.y - b.y, yaw_radius * dtheta)  # hypot: no overflow


def poses_close(a: Pose2, b: Pose2, tol: float) -> bool:
    """True when x and y differ by at most ``tol`` m and the wrapped yaw by ``tol`` rad."""
    return (
        abs(a.x - b.x) <= tol
        and abs(a.y - b.y) <= tol
        and abs(wrap_angle(a.theta - b.theta)) <= tol
    )
