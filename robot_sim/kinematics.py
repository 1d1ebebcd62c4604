"""Leg forward/inverse kinematics, whole-body COM and whole-body IK (NumPy API, no simulator).

Frames: world (z up, ground at z = 0), pelvis (floating base, see `robot_sim.model`), each leg's
link frames as in the URDF, and the sole frame at the centre of the bottom of each foot. Poses are
(position (3,), rotation matrix (3, 3)) pairs; a rotation R maps frame vectors to world vectors.
Joint angles are in the order of `model.JOINT_NAMES` (left leg then right leg).

The leg IK is the closed form of Kajita et al., "Introduction to Humanoid Robotics", ch. 2, for a
leg whose three hip axes (z, x, y) intersect and whose two ankle axes (y, x) intersect. The scalar
core lives in `robot_sim.leg_chain` (plain floats: much faster than NumPy on 3x3 matrices).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from planar import mean_yaw, wrap_angle
from robot_sim import leg_chain as lc
from robot_sim import model
from robot_sim.model import (
    ANKLE_HEIGHT,
    FOOT_LENGTH,
    FOOT_WIDTH,
    HIP_Y_OFFSET,
    LEG_MAX_REACH,
    NOMINAL_COM_HEIGHT,
    NOMINAL_HIP_WIDTH,
)
from schemas.errors import RailstepError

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
    "solve_whole_body_floats",
    "standing_joint_angles",
    "whole_body_ik",
    "yaw_of",
]


class TaskSpaceTarget(NamedTuple):
    """What the pattern generator asks of the whole body at one instant (world frame, SI).

    A NamedTuple (immutable): the pattern generator builds one or two every 5 ms tick.
    """

    com: tuple[float, float, float]  # desired whole-body COM in world, m
    pelvis_yaw: float  # rad; pelvis roll = pitch = 0
    left_sole: tuple[float, float, float, float]  # x, y, z, yaw of the left sole frame in world
    right_sole: tuple[float, float, float, float]


class UnreachableError(RailstepError, ValueError):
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


def rot_x(a: float) -> np.ndarray:
    """Rotation matrix (3x3) about x by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation matrix (3x3) about y by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation matrix (3x3) about z by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(rotation: np.ndarray) -> float:
    """Yaw (rad, about world z) of a rotation matrix in the z-y-x (yaw-pitch-roll) convention."""
    return wrap_angle(math.atan2(rotation[1, 0], rotation[0, 0]))


def rpy_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad with R = Rz(yaw) Ry(pitch) Rx(roll), as PyBullet's Euler."""
    pitch = math.asin(max(-1.0, min(1.0, -rotation[2, 0])))
    return (wrap_angle(math.atan2(rotation[2, 1], rotation[2, 2])), pitch, yaw_of(rotation))


# Upper body: pelvis plus everything rigidly fixed to it, lumped once.
_UPPER = (model.PELVIS, *model.UPPER_LINKS)
_UPPER_MASS = sum(link.mass for link in _UPPER)
_UPPER_COM_IN_PELVIS: lc.Vec = tuple(
    sum(
        link.mass * (model.UPPER_XYZ.get(link.name, (0.0, 0.0, 0.0))[i] + link.com[i])
        for link in _UPPER
    )
    / _UPPER_MASS
    for i in range(3)
)
TOTAL_MASS = model.total_mass()


def _v(a: np.ndarray | tuple[float, ...]) -> lc.Vec:
    return (float(a[0]), float(a[1]), float(a[2]))


def _m(r: np.ndarray) -> lc.Mat:
    return tuple(float(x) for x in np.asarray(r).ravel())


def _np_m(r: lc.Mat) -> np.ndarray:
    return np.array(r).reshape(3, 3)


def leg_link_frames(
    pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, q_leg: np.ndarray, side: str
) -> list[tuple[np.ndarray, np.ndarray]]:
    """World poses of the 7 leg link frames (hip yaw link ... foot, sole), URDF link frames."""
    frames = lc.chain(_v(pelvis_pos), _m(pelvis_rot), tuple(float(a) for a in q_leg), side)
    return [(np.array(p), _np_m(r)) for p, r in frames]


def leg_fk(
    pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, q_leg: np.ndarray, side: str
) -> tuple[np.ndarray, np.ndarray]:
    """Sole pose in world (position m, rotation) from the pelvis pose and the 6 leg angles (rad)."""
    p, r = lc.chain(_v(pelvis_pos), _m(pelvis_rot), tuple(float(a) for a in q_leg), side)[6]
    return np.array(p), _np_m(r)


def hip_in_world(pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, side: str) -> np.ndarray:
    """Hip point (intersection of the three hip axes) in world, m."""
    return np.array(lc.hip(_v(pelvis_pos), _m(pelvis_rot), side))


def _ik(
    pelvis_pos: lc.Vec,
    pelvis_rot: lc.Mat,
    sole_pos: lc.Vec,
    sole_rot: lc.Mat,
    side: str,
    check_limits: bool = True,
) -> tuple[float, ...]:
    try:
        return lc.ik(pelvis_pos, pelvis_rot, sole_pos, sole_rot, side, check_limits)
    except lc.Unreachable as e:
        raise _unreachable(side, sole_pos, e) from None


def _unreachable(side: str, sole_pos: tuple[float, ...], e: lc.Unreachable) -> UnreachableError:
    """The public error for leg_chain's: the `side` sole target at sole_pos (m, world)."""
    return UnreachableError(side, e.reason, np.array(sole_pos), np.array(e.hip), e.distance)


def leg_ik(
    pelvis_pos: np.ndarray,
    pelvis_rot: np.ndarray,
    sole_pos: np.ndarray,
    sole_rot: np.ndarray,
    side: str,
    check_limits: bool = True,
) -> np.ndarray:
    """Closed-form leg IK (Kajita ch. 2): 6 angles (rad) putting the sole frame at the given pose.

    Picks knee >= 0 and the hip above the ankle in the foot frame. Raises UnreachableError when
    the ankle is beyond the hip's reach, the hip is not above the ankle, or (with
    `check_limits`) an angle falls outside the URDF limits.
    """
    q = _ik(_v(pelvis_pos), _m(pelvis_rot), _v(sole_pos), _m(sole_rot), side, check_limits)
    return np.array(q)


def _com(pelvis_pos: lc.Vec, pelvis_rot: lc.Mat, q: tuple[float, ...]) -> lc.Vec:
    ux, uy, uz = lc.apply(pelvis_rot, _UPPER_COM_IN_PELVIS)
    lx, ly, lz = lc.moment(pelvis_pos, pelvis_rot, q[:6], "left")
    rx, ry, rz = lc.moment(pelvis_pos, pelvis_rot, q[6:], "right")
    mu = _UPPER_MASS
    return (
        (mu * (pelvis_pos[0] + ux) + lx + rx) / TOTAL_MASS,
        (mu * (pelvis_pos[1] + uy) + ly + ry) / TOTAL_MASS,
        (mu * (pelvis_pos[2] + uz) + lz + rz) / TOTAL_MASS,
    )


def com_in_world(pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whole-body COM in world (m) from the pelvis pose and the 12 joint angles (rad)."""
    return np.array(_com(_v(pelvis_pos), _m(pelvis_rot), tuple(float(a) for a in q)))


@dataclass(frozen=True)
class WholeBodySolution:
    """Result of the whole-body IK: joint angles (rad), pelvis pose in world, achieved COM (m)."""

    q: np.ndarray
    pelvis_pos: np.ndarray
    pelvis_rot: np.ndarray
    com: np.ndarray
    iterations: int


def _solve3(a: tuple[float, ...], b: lc.Vec) -> lc.Vec:
    """Solve the 3x3 system a x = b (a row-major) by Cramer's rule."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    c0, c3, c6 = a4 * a8 - a5 * a7, a5 * a6 - a3 * a8, a3 * a7 - a4 * a6
    det = a0 * c0 + a1 * c3 + a2 * c6
    x, y, z = b
    return (
        (x * c0 + a1 * (a5 * z - y * a8) + a2 * (y * a7 - a4 * z)) / det,
        (a0 * (y * a8 - a5 * z) + x * (a5 * a6 - a3 * a8) + a2 * (a3 * z - y * a6)) / det,
        (a0 * (a4 * z - y * a7) + a1 * (y * a6 - a3 * z) + x * c6) / det,
    )


@functools.cache
def _nominal_linearisation() -> tuple[lc.Vec, lc.Mat]:
    """(pelvis - COM offset, d COM / d pelvis) at the nominal stance, in the pelvis yaw frame.

    Computed once (deterministic); starts each whole-body IK close to the answer with a good
    Jacobian so it converges in a few steps.
    """
    eye = lc.IDENTITY
    left, right = (0.0, HIP_Y_OFFSET, 0.0), (0.0, -HIP_Y_OFFSET, 0.0)

    def com_of(p: lc.Vec) -> lc.Vec:
        return _com(p, eye, _ik(p, eye, left, eye, "left") + _ik(p, eye, right, eye, "right"))

    # Fixed-point iteration from the pelvis under the COM (the Jacobian is about 0.8 I).
    p = (0.0, 0.0, NOMINAL_COM_HEIGHT - model.COM_ABOVE_PELVIS_WALKING)
    for _ in range(60):
        c = com_of(p)
        p = (p[0] - c[0] / 0.8, p[1] - c[1] / 0.8, p[2] + (NOMINAL_COM_HEIGHT - c[2]) / 0.8)
    c0 = com_of(p)
    h = 1e-6
    cols = []
    for i in range(3):
        plus = tuple(p[j] + (h if j == i else 0.0) for j in range(3))
        minus = tuple(p[j] - (h if j == i else 0.0) for j in range(3))
        cp, cm = com_of(plus), com_of(minus)
        cols.append([(cp[j] - cm[j]) / (2 * h) for j in range(3)])
    jac = tuple(cols[j][i] for i in range(3) for j in range(3))
    return (p[0] - c0[0], p[1] - c0[1], p[2] - c0[2]), jac


@functools.lru_cache(maxsize=4)
def _yaw_frame(yaw: float, sign: float) -> tuple[lc.Mat, lc.Mat, lc.Vec]:
    """Pelvis rotation for `yaw` (rad), the nominal COM Jacobian turned into world, R J R^T,
    and the upper body's COM from the pelvis origin (m, world).

    Cached: the pelvis yaw stays the same tick after tick through single support and standing.
    `sign` (of the yaw) keys 0.0 and -0.0 apart, which compare equal but rotate to zeros of
    different sign.
    """
    rot = lc.rz(yaw)
    _, jac_local = _nominal_linearisation()
    jac = lc.mul(rot, lc.mul(jac_local, lc.mul_t(rot, lc.IDENTITY)))
    return rot, jac, lc.apply(rot, _UPPER_COM_IN_PELVIS)


@functools.lru_cache(maxsize=8)
def _sole_target(
    x: float, y: float, z: float, yaw: float, sign: float, side: str
) -> tuple[object, ...]:
    """`leg_chain.sole_target` of the `side` sole at (x, y, z) m and `yaw` rad (world).

    Cached: the support sole stays put through a step, and standing both do. `sign` (of the
    yaw) keys 0.0 and -0.0 apart, as in `_yaw_frame`.
    """
    return lc.sole_target((float(x), float(y), float(z)), lc.rz(yaw), side)


def solve_whole_body(
    target: TaskSpaceTarget,
    pelvis_guess: np.ndarray | None = None,
    tol: float = 1e-7,
    max_iter: int = 20,
) -> WholeBodySolution:
    """Whole-body IK: move the pelvis (yaw fixed by the target, roll = pitch = 0) until the COM
    from the leg IK angles matches `target.com` within `tol` (m); the soles sit exactly on target.

    Newton-Broyden on the pelvis position, started from the nominal posture's COM offset and
    Jacobian. Raises UnreachableError if a sole target cannot be reached on the way, or
    ValueError if the iteration does not converge. See `solve_whole_body_floats` for the
    same on plain floats.
    """
    guess = None if pelvis_guess is None else _v(pelvis_guess)
    q, pelvis, com, iterations = solve_whole_body_floats(target, guess, tol, max_iter)
    rot = _yaw_frame(float(target.pelvis_yaw), math.copysign(1.0, target.pelvis_yaw))[0]
    return WholeBodySolution(np.array(q), np.array(pelvis), _np_m(rot), np.array(com), iterations)


def solve_whole_body_floats(
    target: TaskSpaceTarget,
    pelvis_guess: lc.Vec | None = None,
    tol: float = 1e-7,
    max_iter: int = 20,
) -> tuple[tuple[float, ...], lc.Vec, lc.Vec, int]:
    """`solve_whole_body` on plain floats, for a caller ticking every 5 ms: returns the 12 joint
    angles (rad), the pelvis position (m, world), the COM reached (m, world) and the number
    of evaluations. pelvis_guess: (x, y, z) m, world.

    Each evaluation is `leg_chain.leg_ik_moment` per leg: the same angles as the leg IK and
    the COM to rounding of summing over the leg chains' links.
    """
    c = target.com
    cx, cy, cz = float(c[0]), float(c[1]), float(c[2])
    yaw = float(target.pelvis_yaw)
    rot, jac, (ux, uy, uz) = _yaw_frame(yaw, math.copysign(1.0, yaw))
    ls, rs = target.left_sole, target.right_sole
    left = _sole_target(ls[0], ls[1], ls[2], ls[3], math.copysign(1.0, ls[3]), "left")
    right = _sole_target(rs[0], rs[1], rs[2], rs[3], math.copysign(1.0, rs[3]), "right")
    if pelvis_guess is None:
        ox, oy, oz = lc.apply(rot, _nominal_linearisation()[0])
        p = (cx + ox, cy + oy, cz + oz)
    else:
        p = (float(pelvis_guess[0]), float(pelvis_guess[1]), float(pelvis_guess[2]))
    mu, total = _UPPER_MASS, TOTAL_MASS
    err_prev: lc.Vec | None = None
    step: lc.Vec | None = None
    err: lc.Vec = (math.inf, math.inf, math.inf)
    for it in range(1, max_iter + 1):
        try:
            ql, lx, ly, lz = lc.leg_ik_moment(p, rot, left)
        except lc.Unreachable as e:
            raise _unreachable("left", ls[:3], e) from None
        try:
            qr, rx, ry, rz = lc.leg_ik_moment(p, rot, right)
        except lc.Unreachable as e:
            raise _unreachable("right", rs[:3], e) from None
        # The whole-body COM as `_com` sums it: upper body, left leg, right leg.
        com = (
            (mu * (p[0] + ux) + lx + rx) / total,
            (mu * (p[1] + uy) + ly + ry) / total,
            (mu * (p[2] + uz) + lz + rz) / total,
        )
        err = (cx - com[0], cy - com[1], cz - com[2])
        if abs(err[0]) < tol and abs(err[1]) < tol and abs(err[2]) < tol:
            return ql + qr, p, com, it
        if step is not None and err_prev is not None:
            # Broyden update of d(com)/d(pelvis) from the last step: J += (dc - J s) s^T / s.s
            dc = (err_prev[0] - err[0], err_prev[1] - err[1], err_prev[2] - err[2])
            js = lc.apply(jac, step)
            ss = step[0] * step[0] + step[1] * step[1] + step[2] * step[2]
            u = ((dc[0] - js[0]) / ss, (dc[1] - js[1]) / ss, (dc[2] - js[2]) / ss)
            jac = tuple(jac[3 * i + j] + u[i] * step[j] for i in range(3) for j in range(3))
        step = _solve3(jac, err)
        err_prev = err
        p = (p[0] + step[0], p[1] + step[1], p[2] + step[2])
    raise ValueError(f"whole-body IK did not converge: COM error {err} m after {max_iter} steps")


def leg_angles_floats(
    pelvis_pos: lc.Vec, pelvis_rot: lc.Mat, sole: tuple[float, ...], side: str
) -> tuple[float, ...]:
    """The 6 angles (rad) of the `side` leg putting its sole flat at `sole` (x, y, z m, yaw
    rad; world) from the pelvis at `pelvis_pos` (m, world) turned by `pelvis_rot` (a
    `leg_chain` row-major rotation), on plain floats: `leg_chain.leg_ik_moment` on the sole
    target the whole-body solve caches (the same angles as `leg_chain.ik`, for a third less).

    Raises UnreachableError if the sole cannot be reached or a joint limit is passed.
    """
    x, y, z, yaw = (float(v) for v in sole[:4])
    target = _sole_target(x, y, z, yaw, math.copysign(1.0, yaw), side)
    try:
        return lc.leg_ik_moment(pelvis_pos, pelvis_rot, target)[0]
    except lc.Unreachable as e:
        raise _unreachable(side, (x, y, z), e) from None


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
        pelvis_yaw=mean_yaw(lyaw, ryaw),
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
