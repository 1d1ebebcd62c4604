"""Leg forward/inverse kinematics, whole-body COM and whole-body IK, pure numpy.

Frames: world (z up, ground at z = 0), pelvis (floating base, see `robot_sim.model`), each leg's
link frames as in the URDF, and the sole frame at the centre of the bottom of each foot. Poses are
(position (3,), rotation matrix (3, 3)) pairs; a rotation R maps frame vectors to world vectors.
Joint angles are in the order of `model.JOINT_NAMES` (left leg then right leg).

The leg IK is the closed form of Kajita et al., "Introduction to Humanoid Robotics", ch. 2, for a
leg whose three hip axes (z, x, y) intersect and whose two ankle axes (y, x) intersect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_sim import model
from robot_sim.model import (
    ANKLE_HEIGHT,
    FOOT_LENGTH,
    FOOT_WIDTH,
    HIP_Y_OFFSET,
    JOINT_LIMITS,
    LEG_MAX_REACH,
    NOMINAL_COM_HEIGHT,
    NOMINAL_HIP_WIDTH,
    SHANK_LENGTH,
    THIGH_LENGTH,
)

__all__ = [
    "ANKLE_HEIGHT",
    "FOOT_LENGTH",
    "FOOT_WIDTH",
    "HIP_Y_OFFSET",
    "LEG_MAX_REACH",
    "NOMINAL_COM_HEIGHT",
    "NOMINAL_HIP_WIDTH",
    "TaskSpaceTarget",
    "UnreachableError",
    "WholeBodySolution",
    "com_in_world",
    "leg_fk",
    "leg_ik",
    "leg_link_frames",
    "solve_whole_body",
    "standing_joint_angles",
    "whole_body_ik",
    "wrap_angle",
    "yaw_of",
]


@dataclass(frozen=True)
class TaskSpaceTarget:
    com: tuple[float, float, float]  # desired whole-body COM in world, m
    pelvis_yaw: float  # rad; pelvis roll = pitch = 0
    left_sole: tuple[float, float, float, float]  # x, y, z, yaw of the left sole frame in world
    right_sole: tuple[float, float, float, float]


class UnreachableError(ValueError):
    """A sole target the leg cannot reach (too far from the hip, or beyond a joint limit).

    Attributes carry the offending data: `side`, `sole_in_world` (x, y, z), `hip_in_world`,
    `distance` (hip point to ankle point, m), `max_reach` (m), and `reason`.
    """

    def __init__(
        self,
        side: str,
        reason: str,
        sole_in_world: np.ndarray,
        hip_in_world: np.ndarray,
        distance: float,
    ) -> None:
        self.side = side
        self.reason = reason
        self.sole_in_world = tuple(float(v) for v in sole_in_world)
        self.hip_in_world = tuple(float(v) for v in hip_in_world)
        self.distance = float(distance)
        self.max_reach = LEG_MAX_REACH
        sole = ", ".join(f"{v:.4f}" for v in self.sole_in_world)
        hip = ", ".join(f"{v:.4f}" for v in self.hip_in_world)
        super().__init__(
            f"{side} sole target ({sole}) unreachable from hip ({hip}): {reason} "
            f"(hip-ankle distance {self.distance:.4f} m, max reach {LEG_MAX_REACH:.4f} m)"
        )


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) to (-pi, pi]."""
    w = math.remainder(a, 2 * math.pi)
    return math.pi if w == -math.pi else w


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_ROT = {"x": rot_x, "y": rot_y, "z": rot_z}


def yaw_of(rotation: np.ndarray) -> float:
    """Yaw (rad, about world z) of a rotation matrix in the z-y-x (yaw-pitch-roll) convention."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def rpy_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad with R = Rz(yaw) Ry(pitch) Rx(roll), as PyBullet's Euler."""
    pitch = math.asin(max(-1.0, min(1.0, -rotation[2, 0])))
    return (math.atan2(rotation[2, 1], rotation[2, 2]), pitch, yaw_of(rotation))


# Link-frame offsets along each leg (parent frame), hip yaw link to sole, from the model.
_LEG_XYZ = {s: tuple(np.array(x) for x in model.leg_joint_xyz(s)) for s in model.SIDES}
_LEG_COM = {s: tuple(np.array(link.com) for link in model.leg_links(s)) for s in model.SIDES}
_LEG_MASS = {s: np.array([link.mass for link in model.leg_links(s)]) for s in model.SIDES}
_SOLE_IN_FOOT = _LEG_XYZ["left"][6]
_ANKLE_IN_SOLE = -_SOLE_IN_FOOT  # foot frame origin (= ankle point) is rigidly above the sole

# Upper body: pelvis plus everything rigidly fixed to it, lumped once.
_UPPER = (model.PELVIS, *model.UPPER_LINKS)
_UPPER_MASS = sum(link.mass for link in _UPPER)
_UPPER_COM_IN_PELVIS = (
    sum(
        link.mass * (np.array(model.UPPER_XYZ.get(link.name, (0.0, 0.0, 0.0))) + np.array(link.com))
        for link in _UPPER
    )
    / _UPPER_MASS
)
TOTAL_MASS = model.total_mass()


def leg_link_frames(
    pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, q_leg: np.ndarray, side: str
) -> list[tuple[np.ndarray, np.ndarray]]:
    """World poses of the 7 leg link frames (hip yaw link ... foot, sole), URDF link frames."""
    xyz = _LEG_XYZ[side]
    pos = pelvis_pos + pelvis_rot @ xyz[0]
    rot = pelvis_rot
    frames = []
    for i, axis in enumerate(model.LEG_AXES):
        if i:
            pos = pos + rot @ xyz[i]
        rot = rot @ _ROT[axis](q_leg[i])
        frames.append((pos, rot))
    frames.append((pos + rot @ xyz[6], rot))
    return frames


def leg_fk(
    pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, q_leg: np.ndarray, side: str
) -> tuple[np.ndarray, np.ndarray]:
    """Sole pose in world (position m, rotation) from the pelvis pose and the 6 leg angles (rad)."""
    return leg_link_frames(pelvis_pos, pelvis_rot, q_leg, side)[6]


def hip_in_world(pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, side: str) -> np.ndarray:
    return pelvis_pos + pelvis_rot @ _LEG_XYZ[side][0]


def leg_ik(
    pelvis_pos: np.ndarray,
    pelvis_rot: np.ndarray,
    sole_pos: np.ndarray,
    sole_rot: np.ndarray,
    side: str,
    check_limits: bool = True,
) -> np.ndarray:
    """Closed-form leg IK (Kajita ch. 2): 6 angles (rad) putting the sole frame at the given pose.

    Raises UnreachableError when the ankle is beyond the hip's reach, below-hip geometry is
    violated, or (with `check_limits`) an angle falls outside the URDF limits.
    """
    a, b = THIGH_LENGTH, SHANK_LENGTH
    hip = pelvis_pos + pelvis_rot @ _LEG_XYZ[side][0]
    ankle = sole_pos + sole_rot @ _ANKLE_IN_SOLE
    r = sole_rot.T @ (hip - ankle)  # hip seen from the ankle, in the foot frame
    rx, ry, rz = float(r[0]), float(r[1]), float(r[2])
    dist = math.sqrt(rx * rx + ry * ry + rz * rz)
    if dist > a + b:
        raise UnreachableError(side, "beyond leg reach", sole_pos, hip, dist)
    if rz <= 0.0:
        raise UnreachableError(
            side, "hip not above the ankle in the foot frame", sole_pos, hip, dist
        )
    c_knee = (dist * dist - a * a - b * b) / (2 * a * b)
    knee = math.acos(min(1.0, c_knee))
    ankle_roll = math.atan2(ry, rz)
    # The hip-ankle vector in the shank-ankle plane sits at angle atan2(-a sin k, b + a cos k)
    # from the foot's z axis before the ankle pitch; the pitch rotates it to where r points.
    ankle_pitch = math.atan2(-a * math.sin(knee), b + a * math.cos(knee)) - math.atan2(
        rx, math.sqrt(ry * ry + rz * rz)
    )
    # Thigh orientation relative to the pelvis = Rz(yaw) Rx(roll) Ry(pitch).
    m = pelvis_rot.T @ sole_rot @ rot_x(-ankle_roll) @ rot_y(-ankle_pitch - knee)
    hip_yaw = math.atan2(-m[0, 1], m[1, 1])
    hip_roll = math.atan2(m[2, 1], -m[0, 1] * math.sin(hip_yaw) + m[1, 1] * math.cos(hip_yaw))
    hip_pitch = math.atan2(-m[2, 0], m[2, 2])
    q = np.array([hip_yaw, hip_roll, hip_pitch, knee, wrap_angle(ankle_pitch), ankle_roll])
    if check_limits:
        offset = 0 if side == "left" else 6
        for i, v in enumerate(q):
            lo, hi = JOINT_LIMITS[offset + i]
            if not lo - 1e-9 <= v <= hi + 1e-9:
                name = model.JOINT_NAMES[offset + i]
                raise UnreachableError(
                    side, f"{name} = {v:.4f} rad outside [{lo}, {hi}]", sole_pos, hip, dist
                )
    return q


def com_in_world(pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whole-body COM in world (m) from the pelvis pose and the 12 joint angles (rad)."""
    total = _UPPER_MASS * (pelvis_pos + pelvis_rot @ _UPPER_COM_IN_PELVIS)
    for k, side in enumerate(model.SIDES):
        frames = leg_link_frames(pelvis_pos, pelvis_rot, q[6 * k : 6 * k + 6], side)
        for (pos, rot), com, mass in zip(frames, _LEG_COM[side], _LEG_MASS[side], strict=True):
            total = total + mass * (pos + rot @ com)
    return total / TOTAL_MASS


@dataclass(frozen=True)
class WholeBodySolution:
    """Result of the whole-body IK: joint angles (rad), pelvis pose in world, achieved COM (m)."""

    q: np.ndarray
    pelvis_pos: np.ndarray
    pelvis_rot: np.ndarray
    com: np.ndarray
    iterations: int


def _sole_pose(sole: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    return np.array(sole[:3], dtype=float), rot_z(sole[3])


# Initial guess of how the COM moves per metre of pelvis motion with the feet fixed: the upper
# body moves fully, each leg roughly by half. Broyden updates refine it within the first steps.
_J0 = (_UPPER_MASS + 0.5 * (TOTAL_MASS - _UPPER_MASS)) / TOTAL_MASS


def solve_whole_body(
    target: TaskSpaceTarget,
    pelvis_guess: np.ndarray | None = None,
    tol: float = 1e-7,
    max_iter: int = 20,
) -> WholeBodySolution:
    """Whole-body IK: move the pelvis (yaw fixed by the target, roll = pitch = 0) until the COM
    from the leg IK angles matches `target.com` within `tol` (m); the soles sit exactly on target.

    Raises UnreachableError if a sole target cannot be reached on the way, or ValueError if the
    iteration does not converge.
    """
    com_des = np.array(target.com, dtype=float)
    pelvis_rot = rot_z(target.pelvis_yaw)
    lpos, lrot = _sole_pose(target.left_sole)
    rpos, rrot = _sole_pose(target.right_sole)
    if pelvis_guess is None:
        pelvis_guess = com_des - pelvis_rot @ np.array([0.0, 0.0, model.COM_ABOVE_PELVIS_WALKING])
    p = np.array(pelvis_guess, dtype=float)
    jac = np.eye(3) * _J0
    err_prev: np.ndarray | None = None
    step: np.ndarray | None = None
    for it in range(1, max_iter + 1):
        q = np.concatenate(
            (leg_ik(p, pelvis_rot, lpos, lrot, "left"), leg_ik(p, pelvis_rot, rpos, rrot, "right"))
        )
        com = com_in_world(p, pelvis_rot, q)
        err = com_des - com
        if float(np.max(np.abs(err))) < tol:
            return WholeBodySolution(q, p, pelvis_rot, com, it)
        if step is not None and err_prev is not None:
            # Broyden update of d(com)/d(pelvis) from the last step.
            dcom = err_prev - err
            jac = jac + np.outer(dcom - jac @ step, step) / float(step @ step)
        step = np.linalg.solve(jac, err)
        err_prev = err
        p = p + step
    raise ValueError(f"whole-body IK did not converge: COM error {err} m after {max_iter} steps")


def whole_body_ik(
    target: TaskSpaceTarget,
    pelvis_guess: np.ndarray | None = None,
    tol: float = 1e-7,
    max_iter: int = 20,
) -> np.ndarray:
    """12 joint angles (rad, `model.JOINT_NAMES` order, wrapped to (-pi, pi]) for the target.

    See `solve_whole_body`, which also returns the pelvis pose.
    """
    return solve_whole_body(target, pelvis_guess, tol, max_iter).q


def circular_mean(a: float, b: float) -> float:
    return math.atan2(math.sin(a) + math.sin(b), math.cos(a) + math.cos(b))


def standing_target(
    left_sole: tuple[float, float, float],
    right_sole: tuple[float, float, float],
    com_height: float = NOMINAL_COM_HEIGHT,
) -> TaskSpaceTarget:
    """Both soles flat on the ground at (x, y, yaw) each, COM above their midpoint at com_height,
    pelvis yaw the mean of the two sole yaws."""
    lx, ly, lyaw = left_sole
    rx, ry, ryaw = right_sole
    return TaskSpaceTarget(
        com=((lx + rx) / 2, (ly + ry) / 2, com_height),
        pelvis_yaw=circular_mean(lyaw, ryaw),
        left_sole=(lx, ly, 0.0, lyaw),
        right_sole=(rx, ry, 0.0, ryaw),
    )


def standing_joint_angles(
    left_sole: tuple[float, float, float] = (0.0, HIP_Y_OFFSET, 0.0),
    right_sole: tuple[float, float, float] = (0.0, -HIP_Y_OFFSET, 0.0),
    com_height: float = NOMINAL_COM_HEIGHT,
) -> np.ndarray:
    """12 joint angles (rad) standing with soles at (x, y, yaw) in world; see standing_target."""
    return whole_body_ik(standing_target(left_sole, right_sole, com_height))
