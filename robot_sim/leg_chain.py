"""Scalar core of the leg kinematics: FK chain, COM moment and Kajita's closed-form IK.

Plain Python floats on tuples, because for 3x3 matrices NumPy's per-call overhead dominates: this
runs the whole-body IK about 5x faster than the same code on arrays. `robot_sim.kinematics` wraps
it with the NumPy API. Vectors are 3-tuples, rotations 9-tuples in row-major order (R maps frame
vectors to world vectors). SI units; frames as in `robot_sim.model`.
"""

from __future__ import annotations

import math

from robot_sim import model
from schemas.errors import RailstepError

Vec = tuple[float, ...]  # 3 floats
Mat = tuple[float, ...]  # 9 floats, row-major

IDENTITY: Mat = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def rz(a: float) -> Mat:
    """Rotation by ``a`` (rad) about z, as a row-major 9-tuple."""
    c, s = math.cos(a), math.sin(a)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def mul(a: Mat, b: Mat) -> Mat:
    """Matrix product a b of two row-major 3x3 rotations."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (
        a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
        a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
        a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8,
    )  # fmt: skip


def mul_t(a: Mat, b: Mat) -> Mat:
    """a^T b."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    return mul((a0, a3, a6, a1, a4, a7, a2, a5, a8), b)


def _rot_x(r: Mat, c: float, s: float) -> Mat:
    """r @ R_x for the rotation of cosine c and sine s (only columns 1, 2 change)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
    return (r0, r1 * c + r2 * s, r2 * c - r1 * s,
            r3, r4 * c + r5 * s, r5 * c - r4 * s,
            r6, r7 * c + r8 * s, r8 * c - r7 * s)  # fmt: skip


def _rot_y(r: Mat, c: float, s: float) -> Mat:
    """r @ R_y for the rotation of cosine c and sine s (only columns 0, 2 change)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
    return (r0 * c - r2 * s, r1, r0 * s + r2 * c,
            r3 * c - r5 * s, r4, r3 * s + r5 * c,
            r6 * c - r8 * s, r7, r6 * s + r8 * c)  # fmt: skip


def _rot_z(r: Mat, c: float, s: float) -> Mat:
    """r @ R_z for the rotation of cosine c and sine s (only columns 0, 1 change)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
    return (r0 * c + r1 * s, r1 * c - r0 * s, r2,
            r3 * c + r4 * s, r4 * c - r3 * s, r5,
            r6 * c + r7 * s, r7 * c - r6 * s, r8)  # fmt: skip


_ROT = {"x": _rot_x, "y": _rot_y, "z": _rot_z}


def rot_axis(r: Mat, axis: str, a: float) -> Mat:
    """r @ R_axis(a) for an elementary rotation about x, y or z (only two columns change)."""
    return _ROT[axis](r, math.cos(a), math.sin(a))


def apply(r: Mat, v: Vec) -> Vec:
    """r v: vector ``v`` rotated by ``r`` (frame to world, for a link rotation)."""
    x, y, z = v
    return (r[0] * x + r[1] * y + r[2] * z, r[3] * x + r[4] * y + r[5] * z,
            r[6] * x + r[7] * y + r[8] * z)  # fmt: skip


def apply_t(r: Mat, v: Vec) -> Vec:
    """r^T v."""
    x, y, z = v
    return (r[0] * x + r[3] * y + r[6] * z, r[1] * x + r[4] * y + r[7] * z,
            r[2] * x + r[5] * y + r[8] * z)  # fmt: skip


def _vec(v: tuple[float, ...]) -> Vec:
    return (float(v[0]), float(v[1]), float(v[2]))


# Per side: joint origins in the parent frames (hip yaw ... ankle roll, then sole), link COMs in
# their own frames, link masses (hip yaw link ... foot, sole).
LEG_XYZ: dict[str, tuple[Vec, ...]] = {
    s: tuple(_vec(x) for x in model.leg_joint_xyz(s)) for s in model.SIDES
}
LEG_COM: dict[str, tuple[Vec, ...]] = {
    s: tuple(_vec(link.com) for link in model.leg_links(s)) for s in model.SIDES
}
LEG_MASS: dict[str, tuple[float, ...]] = {
    s: tuple(link.mass for link in model.leg_links(s)) for s in model.SIDES
}
AXES = model.LEG_AXES
_LEG_ROT = tuple(_ROT[axis] for axis in AXES)  # the rotation of each leg joint, hip yaw first
ANKLE_IN_SOLE: Vec = tuple(-c for c in LEG_XYZ["left"][6])
LIMITS = {"left": model.JOINT_LIMITS[:6], "right": model.JOINT_LIMITS[6:]}
THIGH, SHANK = model.THIGH_LENGTH, model.SHANK_LENGTH
MAX_REACH = THIGH + SHANK


class Unreachable(RailstepError, ValueError):
    """Raised by `ik`; kinematics turns it into the public UnreachableError.

    Attributes: `reason` (text), `hip` (hip point x, y, z in world, m), `distance` (hip point
    to ankle point, m).
    """

    def __init__(self, reason: str, hip: Vec, distance: float) -> None:
        super().__init__(reason)
        self.reason, self.hip, self.distance = reason, hip, distance


def hip(pelvis_pos: Vec, pelvis_rot: Mat, side: str) -> Vec:
    """World position (m) of the ``side`` leg's hip point, given the pelvis pose in world."""
    o = apply(pelvis_rot, LEG_XYZ[side][0])
    return (pelvis_pos[0] + o[0], pelvis_pos[1] + o[1], pelvis_pos[2] + o[2])


def chain(
    pelvis_pos: Vec, pelvis_rot: Mat, q: tuple[float, ...], side: str
) -> list[tuple[Vec, Mat]]:
    """World poses of the 7 leg link frames (hip yaw link ... foot, sole)."""
    xyz = LEG_XYZ[side]
    px, py, pz = hip(pelvis_pos, pelvis_rot, side)
    rot = pelvis_rot
    frames: list[tuple[Vec, Mat]] = []
    for i in range(6):
        if i:
            ox, oy, oz = apply(rot, xyz[i])
            px, py, pz = px + ox, py + oy, pz + oz
        rot = _LEG_ROT[i](rot, math.cos(q[i]), math.sin(q[i]))
        frames.append(((px, py, pz), rot))
    ox, oy, oz = apply(rot, xyz[6])
    frames.append(((px + ox, py + oy, pz + oz), rot))
    return frames


def moment(pelvis_pos: Vec, pelvis_rot: Mat, q: tuple[float, ...], side: str) -> Vec:
    """Sum of mass * world COM over the leg's links (kg m).

    `chain` and the sum in one pass, with no frame list: the whole-body IK calls this twice per
    evaluation. The same operations in the same order as summing over `chain`'s frames, so the
    result is the same to the bit (tests/test_ik.py).
    """
    xyz, coms, masses = LEG_XYZ[side], LEG_COM[side], LEG_MASS[side]
    px, py, pz = hip(pelvis_pos, pelvis_rot, side)
    r = pelvis_rot
    mx = my = mz = 0.0
    for i in range(7):
        if i:
            x, y, z = xyz[i]
            px, py, pz = (px + (r[0] * x + r[1] * y + r[2] * z),
                          py + (r[3] * x + r[4] * y + r[5] * z),
                          pz + (r[6] * x + r[7] * y + r[8] * z))  # fmt: skip
        if i < 6:
            r = _LEG_ROT[i](r, math.cos(q[i]), math.sin(q[i]))
        x, y, z = coms[i]
        m = masses[i]
        mx += m * (px + (r[0] * x + r[1] * y + r[2] * z))
        my += m * (py + (r[3] * x + r[4] * y + r[5] * z))
        mz += m * (pz + (r[6] * x + r[7] * y + r[8] * z))
    return (mx, my, mz)


def ik(pelvis_pos: Vec, pelvis_rot: Mat, sole_pos: Vec, sole_rot: Mat, side: str,
       check_limits: bool = True) -> tuple[float, ...]:  # fmt: skip
    """Closed-form leg IK (Kajita ch. 2): the 6 angles putting the sole frame at the pose.

    Knee >= 0, and the branch with the hip above the ankle in the foot frame. Raises Unreachable.
    """
    a, b = THIGH, SHANK
    h = hip(pelvis_pos, pelvis_rot, side)
    o = apply(sole_rot, ANKLE_IN_SOLE)
    ankle = (sole_pos[0] + o[0], sole_pos[1] + o[1], sole_pos[2] + o[2])
    # Hip seen from the ankle, in the foot frame.
    rx, ry, rz_ = apply_t(sole_rot, (h[0] - ankle[0], h[1] - ankle[1], h[2] - ankle[2]))
    dist = math.sqrt(rx * rx + ry * ry + rz_ * rz_)
    if dist > MAX_REACH:
        raise Unreachable("beyond leg reach", h, dist)
    if rz_ <= 0.0:
        raise Unreachable("hip not above the ankle in the foot frame", h, dist)
    knee = math.acos(min(1.0, (dist * dist - a * a - b * b) / (2 * a * b)))
    ankle_roll = math.atan2(ry, rz_)
    # Before the ankle pitch, the ankle-to-hip vector sits at atan2(-a sin k, b + a cos k) from the
    # foot's z axis in its x-z plane; the pitch turns it to where r points.
    ankle_pitch = math.atan2(-a * math.sin(knee), b + a * math.cos(knee)) - math.atan2(
        rx, math.sqrt(ry * ry + rz_ * rz_)
    )
    ankle_pitch = math.remainder(ankle_pitch, 2 * math.pi)
    # Thigh orientation relative to the pelvis, m = Rz(yaw) Rx(roll) Ry(pitch).
    m = mul_t(pelvis_rot, rot_axis(rot_axis(sole_rot, "x", -ankle_roll), "y", -ankle_pitch - knee))
    hip_yaw = math.atan2(-m[1], m[4])
    hip_roll = math.atan2(m[7], -m[1] * math.sin(hip_yaw) + m[4] * math.cos(hip_yaw))
    hip_pitch = math.atan2(-m[6], m[8])
    q = (hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll)
    if check_limits:
        for i, (v, (lo, hi)) in enumerate(zip(q, LIMITS[side], strict=True)):
            if not lo - 1e-9 <= v <= hi + 1e-9:
                name = f"{side}_{model.LEG_JOINTS[i]}"
                raise Unreachable(f"{name} = {v:.4f} rad outside [{lo}, {hi}]", h, dist)
    return q
