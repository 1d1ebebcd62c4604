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
        _check_limits(q, side, h, dist)
    return q


def _check_limits(q: tuple[float, ...], side: str, hip_point: Vec, dist: float) -> None:
    """Raise Unreachable for the first of the 6 leg angles `q` (rad) outside its URDF limits
    (1e-9 rad of slack); hip_point (m, world) and dist (hip to ankle, m) go with the error."""
    for i, (v, (lo, hi)) in enumerate(zip(q, LIMITS[side], strict=True)):
        if not lo - 1e-9 <= v <= hi + 1e-9:
            name = f"{side}_{model.LEG_JOINTS[i]}"
            raise Unreachable(f"{name} = {v:.4f} rad outside [{lo}, {hi}]", hip_point, dist)


# -- the whole-body IK's evaluation: IK angles and COM moment of a leg in one pass ----------

# `leg_ik_moment` leans on what the closed-form IK already assumes: the three hip axes meet
# at the hip point and the two ankle axes at the ankle point (no offsets between them).
if AXES != ("z", "x", "y", "y", "y", "x") or any(
    LEG_XYZ[s][i] != (0.0, 0.0, 0.0) for s in model.SIDES for i in (1, 2, 5)
):
    raise RuntimeError("leg_chain's closed form needs intersecting hip and ankle axes")


def _scaled(m: float, v: Vec) -> Vec:
    return (m * v[0], m * v[1], m * v[2])


def _leg_constants(side: str) -> tuple[float, ...]:
    """Per side, flat for one unpacking: hip offset (m), the mass of the links moving with the
    hip point and the knee, link mass x COM offsets (kg m, link frames), the joint limits."""
    xyz, c, m = LEG_XYZ[side], LEG_COM[side], LEG_MASS[side]
    thigh_knee = tuple(m[2] * c[2][i] + m[3] * xyz[3][i] for i in range(3))  # thigh frame
    limits = tuple(v for lo, hi in LIMITS[side] for v in (lo - 1e-9, hi + 1e-9))
    return (
        *xyz[0], m[0] + m[1] + m[2] + m[3], m[4],
        *_scaled(m[0], c[0]), *_scaled(m[1], c[1]), *thigh_knee,
        *_scaled(m[3], c[3]), *_scaled(m[4], c[4]), *limits,
    )  # fmt: skip


_LEG_CONSTANTS = {s: _leg_constants(s) for s in model.SIDES}


def sole_target(sole_pos: Vec, sole_rot: Mat, side: str) -> tuple[object, ...]:
    """What `leg_ik_moment` needs of a sole target, computed once per whole-body solve.

    sole_pos (m) and sole_rot: the sole frame in world. Returns the side, the sole rotation,
    the ankle point (m, world) and the COM moment (kg m, world) of the links rigidly fixed to
    the sole (foot and sole frame), which do not depend on the pelvis.
    """
    o = apply(sole_rot, ANKLE_IN_SOLE)
    ax, ay, az = sole_pos[0] + o[0], sole_pos[1] + o[1], sole_pos[2] + o[2]
    masses, coms = LEG_MASS[side], LEG_COM[side]
    fx, fy, fz = apply(sole_rot, coms[5])
    sx, sy, sz = apply(sole_rot, coms[6])
    m5, m6 = masses[5], masses[6]
    moment_fixed = (
        m5 * (ax + fx) + m6 * (sole_pos[0] + sx),
        m5 * (ay + fy) + m6 * (sole_pos[1] + sy),
        m5 * (az + fz) + m6 * (sole_pos[2] + sz),
    )
    return (side, tuple(sole_rot), (ax, ay, az), moment_fixed)


# `ik`'s constants and math functions, bound once for `leg_ik_moment` (the same values).
_A2, _B2, _2AB, _MINUS_A = THIGH * THIGH, SHANK * SHANK, 2 * THIGH * SHANK, -THIGH
_TWO_PI = 2 * math.pi
_acos, _atan2, _cos, _sin, _sqrt = math.acos, math.atan2, math.cos, math.sin, math.sqrt
_remainder = math.remainder


def leg_ik_moment(
    pelvis_pos: Vec, pelvis_rot: Mat, target: tuple[object, ...]
) -> tuple[tuple[float, ...], float, float, float]:
    """`ik` (joint limits checked) and `moment` of the leg at its solution, in one pass.

    pelvis_pos (m) and pelvis_rot: the pelvis in world; target: from `sole_target`. Returns
    the 6 angles (rad; equal to the bit to `ik`'s) and the leg's sum of mass x world COM
    (kg m; equal to `moment(..., ik(...), ...)` up to rounding, ~1e-17). Raises Unreachable
    as `ik` does.

    Cheaper than the two calls because the IK has already built the rotations below the hip.
    With R the pelvis and S the sole rotation, the chain R Rz(q0) Rx(q1) Ry(q2) Ry(q3) Ry(q4)
    Rx(q5) ends at S, so the ankle pitch link is U = S Rx(-q5), the shank U Ry(-q4) and the
    thigh T = U Ry(-q4-q3) (the IK's); the links below the ankle point sit on the target
    (`sole_target`'s fixed moment). Grouping the links by frame, with h the hip point, a the
    ankle point, k the knee offset in the thigh frame and m_i c_i the link mass x COM offset:

        moment = fixed + (m0 + m1 + m2 + m3) h + m4 a
                 + R Rz(q0) (m0 c0 + Rx(q1) m1 c1)
                 + U (Ry(-q4-q3) (m2 c2 + m3 k) + Ry(-q4) m3 c3 + m4 c4)
    """
    side, s_rot, ankle, moment_fixed = target
    (ox, oy, oz, m_hip, m_ankle, y0, y1, y2, l0, l1, l2, t0_, t1_, t2_, k0, k1, k2, a0, a1, a2,
     lo0, hi0, lo1, hi1, lo2, hi2, lo3, hi3, lo4, hi4, lo5, hi5) = _LEG_CONSTANTS[side]  # fmt: skip
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = pelvis_rot
    # Hip point: the pelvis origin plus the rotated hip offset (as `hip`).
    hx = pelvis_pos[0] + (r0 * ox + r1 * oy + r2 * oz)
    hy = pelvis_pos[1] + (r3 * ox + r4 * oy + r5 * oz)
    hz = pelvis_pos[2] + (r6 * ox + r7 * oy + r8 * oz)
    ax, ay, az = ankle
    # Hip seen from the ankle, in the foot frame (S^T (h - a)), then the angles as in `ik`.
    s0, s1, s2, s3, s4, s5, s6, s7, s8 = s_rot
    dx, dy, dz = hx - ax, hy - ay, hz - az
    rx = s0 * dx + s3 * dy + s6 * dz
    ry = s1 * dx + s4 * dy + s7 * dz
    rz_ = s2 * dx + s5 * dy + s8 * dz
    dist = _sqrt(rx * rx + ry * ry + rz_ * rz_)
    if dist > MAX_REACH:
        raise Unreachable("beyond leg reach", (hx, hy, hz), dist)
    if rz_ <= 0.0:
        raise Unreachable("hip not above the ankle in the foot frame", (hx, hy, hz), dist)
    knee = _acos(min(1.0, (dist * dist - _A2 - _B2) / _2AB))
    ankle_roll = _atan2(ry, rz_)
    ankle_pitch = _atan2(_MINUS_A * _sin(knee), SHANK + THIGH * _cos(knee)) - _atan2(
        rx, _sqrt(ry * ry + rz_ * rz_)
    )
    ankle_pitch = _remainder(ankle_pitch, _TWO_PI)
    # U = S Rx(-q5), then the thigh T = U Ry(-q4-q3) (as `_rot_x`, `_rot_y`).
    c, s = _cos(-ankle_roll), _sin(-ankle_roll)
    u1, u2 = s1 * c + s2 * s, s2 * c - s1 * s
    u4, u5 = s4 * c + s5 * s, s5 * c - s4 * s
    u7, u8 = s7 * c + s8 * s, s8 * c - s7 * s
    thigh_angle = -ankle_pitch - knee
    ct, st = _cos(thigh_angle), _sin(thigh_angle)
    t0, t2 = s0 * ct - u2 * st, s0 * st + u2 * ct
    t3, t5 = s3 * ct - u5 * st, s3 * st + u5 * ct
    t6, t8 = s6 * ct - u8 * st, s6 * st + u8 * ct
    # The entries of m = R^T T that the hip angles need (the same sums as `mul_t`).
    m1 = r0 * u1 + r3 * u4 + r6 * u7
    m4 = r1 * u1 + r4 * u4 + r7 * u7
    m6 = r2 * t0 + r5 * t3 + r8 * t6
    m7 = r2 * u1 + r5 * u4 + r8 * u7
    m8 = r2 * t2 + r5 * t5 + r8 * t8
    hip_yaw = _atan2(-m1, m4)
    cy, sy = _cos(hip_yaw), _sin(hip_yaw)
    hip_roll = _atan2(m7, -m1 * sy + m4 * cy)
    hip_pitch = _atan2(-m6, m8)
    if not (
        lo0 <= hip_yaw <= hi0 and lo1 <= hip_roll <= hi1 and lo2 <= hip_pitch <= hi2
        and lo3 <= knee <= hi3 and lo4 <= ankle_pitch <= hi4 and lo5 <= ankle_roll <= hi5
    ):  # fmt: skip
        q = (hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll)
        _check_limits(q, side, (hx, hy, hz), dist)
    # Hip links: R Rz(q0) (m0 c0 + Rx(q1) m1 c1).
    cr, sr = _cos(hip_roll), _sin(hip_roll)
    wx, wy, wz = y0 + l0, y1 + (cr * l1 - sr * l2), y2 + (sr * l1 + cr * l2)
    wx, wy = cy * wx - sy * wy, sy * wx + cy * wy
    # Thigh, shank, ankle pitch link: U (Ry(-q4-q3) (m2 c2 + m3 k) + Ry(-q4) m3 c3 + m4 c4).
    cp, sp = _cos(-ankle_pitch), _sin(-ankle_pitch)
    vx = (ct * t0_ + st * t2_) + (cp * k0 + sp * k2) + a0
    vy = t1_ + k1 + a1
    vz = (ct * t2_ - st * t0_) + (cp * k2 - sp * k0) + a2
    fx, fy, fz = moment_fixed
    return (
        (hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll),
        fx + m_hip * hx + m_ankle * ax + (r0 * wx + r1 * wy + r2 * wz)
        + (s0 * vx + u1 * vy + u2 * vz),
        fy + m_hip * hy + m_ankle * ay + (r3 * wx + r4 * wy + r5 * wz)
        + (s3 * vx + u4 * vy + u5 * vz),
        fz + m_hip * hz + m_ankle * az + (r6 * wx + r7 * wy + r8 * wz)
        + (s6 * vx + u7 * vy + u8 * vz),
    )  # fmt: skip
