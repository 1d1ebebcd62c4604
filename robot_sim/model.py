"""Geometry, masses and joint layout of the railstep humanoid; generates its URDF.

Everything the rest of the project needs to know about the robot's body lives here as plain
constants (SI units: m, kg, rad). `humanoid.urdf` next to this file is generated from them by
`urdf_text()`; a test checks the committed file equals the generated one, so edit the constants
and run `python -m robot_sim.model` to regenerate.

Frames: the pelvis frame is the floating base (x forward, y left, z up), its origin at the pelvis
box centre. At zero joint angles the legs hang straight down. Each leg is hip yaw (z), hip roll
(x), hip pitch (y) with intersecting axes at the hip point, knee pitch (y) `THIGH_LENGTH` below,
ankle pitch (y) and ankle roll (x) intersecting `SHANK_LENGTH` below the knee, and the sole frame
`ANKLE_HEIGHT` below the ankle point, at the centre of the bottom face of the foot box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import schemas.messages

# --- leg geometry (m) --------------------------------------------------------------------------
HIP_Y_OFFSET = 0.044  # lateral offset of each hip point from the pelvis origin (+left, -right)
HIP_Z_OFFSET = 0.030  # hip point is this far below the pelvis origin
THIGH_LENGTH = 0.105  # hip point to knee axis
SHANK_LENGTH = 0.105  # knee axis to ankle point
ANKLE_HEIGHT = 0.035  # ankle point above the sole
FOOT_LENGTH = 0.100  # sole box along x
FOOT_WIDTH = 0.065  # sole box along y
FOOT_THICKNESS = 0.012
FOOT_X_OFFSET = 0.0  # sole centre ahead of the ankle point

#: The issue calls the per-hip lateral offset the "nominal hip width"; same number.
NOMINAL_HIP_WIDTH = HIP_Y_OFFSET
#: Hip point to ankle point, legs straight (m).
LEG_MAX_REACH = THIGH_LENGTH + SHANK_LENGTH
#: Nominal whole-body COM height above the ground while walking (knees bent), m.
NOMINAL_COM_HEIGHT = 0.26
GRAVITY = 9.81

# --- joints ---------------------------------------------------------------------------------
#: The one joint order used everywhere (q, dq, targets): left leg then right leg. Defined once,
#: in the message contract (schemas.JOINT_NAMES); the URDF's joints are named from it.
LEG_JOINTS = schemas.messages.LEG_JOINTS
JOINT_NAMES: tuple[str, ...] = schemas.messages.JOINT_NAMES
NUM_JOINTS = len(JOINT_NAMES)
LEG_AXES = ("z", "x", "y", "y", "y", "x")
#: (lower, upper) limits in rad, same for both legs (axes are not mirrored).
LEG_LIMITS = (
    (-1.0, 1.0),  # hip yaw
    (-0.7, 0.7),  # hip roll
    (-1.8, 1.0),  # hip pitch (negative swings the thigh forward)
    (0.0, 2.5),  # knee (positive bends: foot moves backwards)
    (-1.3, 1.0),  # ankle pitch
    (-0.7, 0.7),  # ankle roll
)
JOINT_LIMITS: tuple[tuple[float, float], ...] = LEG_LIMITS + LEG_LIMITS
JOINT_EFFORT = 6.0  # N m, also what the PyBullet backend passes as motor force
JOINT_VELOCITY = 8.0  # rad/s

SIDES = ("left", "right")
SIDE_SIGN = {"left": 1.0, "right": -1.0}

# --- bodies -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shape:
    """A primitive solid: box size (x, y, z), cylinder (radius, length along z), sphere (radius,).

    `xyz` is the shape centre in its link frame; the shape carries the whole link mass, uniformly.
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def inertia(self, mass: float) -> tuple[float, float, float]:
        """Principal moments (ixx, iyy, izz) about the shape centre, kg m^2."""
        if self.kind == "box":
            a, b, c = self.size
            return (
                mass * (b * b + c * c) / 12,
                mass * (a * a + c * c) / 12,
                mass * (a * a + b * b) / 12,
            )
        if self.kind == "cylinder":
            r, h = self.size
            side = mass * (3 * r * r + h * h) / 12
            return (side, side, mass * r * r / 2)
        if self.kind == "sphere":
            (r,) = self.size
            i = 2 * mass * r * r / 5
            return (i, i, i)
        raise ValueError(f"unknown shape kind {self.kind!r}")


@dataclass(frozen=True)
class Link:
    """A rigid link: its mass sits in `shape` (COM = shape centre); `collide` adds a collision."""

    name: str
    mass: float
    shape: Shape
    collide: bool = True
    rgba: str = "0.7 0.7 0.75 1"

    @property
    def com(self) -> tuple[float, float, float]:
        """Centre of mass in the link's own frame (m): the shape centre."""
        return self.shape.xyz

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Principal moments of inertia (ixx, iyy, izz) about the COM, kg m^2."""
        return self.shape.inertia(self.mass)


@dataclass(frozen=True)
class Joint:
    """A URDF joint: ``kind`` revolute or fixed, origin ``xyz`` in the parent link frame (m),
    rotation ``axis`` (x, y or z of the child frame) and ``limits`` (lower, upper) in rad."""

    name: str
    kind: str  # "revolute" | "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: str = "x"
    limits: tuple[float, float] = (0.0, 0.0)


# Upper body, all rigid with the pelvis (fixed arms keep the robot at 12 DOF).
PELVIS = Link("pelvis", 0.60, Shape("box", (0.07, 0.12, 0.05)), rgba="0.3 0.3 0.35 1")
UPPER_LINKS = (
    Link("torso", 2.00, Shape("box", (0.09, 0.13, 0.17), (0.0, 0.0, 0.11)), rgba="0.2 0.4 0.8 1"),
    Link("head", 0.40, Shape("sphere", (0.045,), (0.0, 0.0, 0.25)), rgba="0.9 0.9 0.9 1"),
    Link("left_arm", 0.30, Shape("box", (0.04, 0.04, 0.16), (0.0, 0.0, 0.0))),
    Link("right_arm", 0.30, Shape("box", (0.04, 0.04, 0.16), (0.0, 0.0, 0.0))),
)
#: Fixed-joint origins of the upper links in the pelvis frame.
UPPER_XYZ = {
    "torso": (0.0, 0.0, 0.0),
    "head": (0.0, 0.0, 0.0),
    "left_arm": (0.0, 0.090, 0.12),
    "right_arm": (0.0, -0.090, 0.12),
}

SOLE_MASS = 1e-3  # PyBullet needs a mass on the sole frame link; counted in the COM like any other


def leg_links(side: str) -> tuple[Link, ...]:
    """The seven moving-or-fixed links of one leg, hip to sole, in chain order."""
    foot_z = -ANKLE_HEIGHT + FOOT_THICKNESS / 2
    thigh, shank = THIGH_LENGTH, SHANK_LENGTH  # boxes leave 1 cm clear at each joint
    return (
        Link(
            f"{side}_hip_yaw_link",
            0.06,
            Shape("cylinder", (0.02, 0.03), (0.0, 0.0, 0.015)),
            collide=False,
        ),
        Link(f"{side}_hip_roll_link", 0.10, Shape("box", (0.04, 0.04, 0.04)), collide=False),
        Link(
            f"{side}_thigh", 0.30, Shape("box", (0.04, 0.045, thigh - 0.02), (0.0, 0.0, -thigh / 2))
        ),
        Link(
            f"{side}_shank", 0.25, Shape("box", (0.035, 0.04, shank - 0.02), (0.0, 0.0, -shank / 2))
        ),
        Link(f"{side}_ankle_link", 0.05, Shape("box", (0.03, 0.03, 0.03)), collide=False),
        Link(
            f"{side}_foot",
            0.19,
            Shape("box", (FOOT_LENGTH, FOOT_WIDTH, FOOT_THICKNESS), (FOOT_X_OFFSET, 0.0, foot_z)),
            rgba="0.2 0.2 0.2 1",
        ),
        Link(f"{side}_sole", SOLE_MASS, Shape("sphere", (0.005,)), collide=False),
    )


def leg_joint_xyz(side: str) -> tuple[tuple[float, float, float], ...]:
    """Origins of the six leg joints and the sole fixed joint, each in its parent link frame."""
    return (
        (0.0, SIDE_SIGN[side] * HIP_Y_OFFSET, -HIP_Z_OFFSET),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, -THIGH_LENGTH),
        (0.0, 0.0, -SHANK_LENGTH),
        (0.0, 0.0, 0.0),
        (FOOT_X_OFFSET, 0.0, -ANKLE_HEIGHT),
    )


def all_links() -> tuple[Link, ...]:
    """Every link of the robot: pelvis, upper body, then the left and right legs hip to sole."""
    return (PELVIS, *UPPER_LINKS, *leg_links("left"), *leg_links("right"))


def all_joints() -> tuple[Joint, ...]:
    """Every joint: the upper body's fixed joints, then per side the six leg joints hip to ankle
    and the sole's fixed joint, each parent before child."""
    joints = [
        Joint(f"{u.name}_fixed", "fixed", "pelvis", u.name, UPPER_XYZ[u.name]) for u in UPPER_LINKS
    ]
    for side in SIDES:
        links = leg_links(side)
        xyz = leg_joint_xyz(side)
        parent = "pelvis"
        for i, jname in enumerate(LEG_JOINTS):
            joints.append(
                Joint(
                    f"{side}_{jname}",
                    "revolute",
                    parent,
                    links[i].name,
                    xyz[i],
                    LEG_AXES[i],
                    LEG_LIMITS[i],
                )
            )
            parent = links[i].name
        joints.append(Joint(f"{side}_sole_fixed", "fixed", parent, links[6].name, xyz[6]))
    return tuple(joints)


def total_mass() -> float:
    """The robot's whole mass, kg (the sole frame links included)."""
    return sum(link.mass for link in all_links())


def sole_link_name(side: str) -> str:
    """Name of the link carrying the sole frame of ``side`` ("left" or "right")."""
    return f"{side}_sole"


def foot_link_name(side: str) -> str:
    """Name of the foot box link (the colliding one) of ``side`` ("left" or "right")."""
    return f"{side}_foot"


# --- landing area for the navigator -------------------------------------------------------------

#: Canonical COM-to-left-sole offset p_fc (x, y) the navigator uses, m (right is the mirror).
ROBOT_P_FC = (0.0, HIP_Y_OFFSET)


def robot_landing_area() -> dict[str, tuple[float, float]]:
    """Allowed pose of the LEFT sole in the RIGHT sole's frame: {"x", "y", "theta"} (m, m, rad).

    The right sole's area in the left sole's frame is the mirror (y and theta negated).
    Derived from the leg reach at `NOMINAL_COM_HEIGHT`: each sole may sit `horizontal` from its
    hip (hip-to-ankle distance at 93 % of `LEG_MAX_REACH`). Only part of that budget goes to the
    stride because the pelvis yaws by half the sole yaw difference and the COM need not be midway;
    tests check that the whole-body IK reaches every corner with the COM anywhere from a quarter
    to three quarters of the way between the soles, and that the soles do not overlap for
    |theta| <= 0.25 rad (a box cannot exclude overlap of a strongly toed-out sole at small y).
    """
    # Vertical hip-to-ankle drop at the walking height (pelvis sits about this far below the COM).
    drop = NOMINAL_COM_HEIGHT - COM_ABOVE_PELVIS_WALKING - HIP_Z_OFFSET - ANKLE_HEIGHT
    horizontal = math.sqrt((0.93 * LEG_MAX_REACH) ** 2 - drop**2)
    x_hi = round(2 * horizontal * 0.42, 3)
    y_hi = round(2 * HIP_Y_OFFSET + 0.55 * horizontal, 3)
    # Feet side by side with 1.5 cm between their edges; toe-in limited to 0.25 rad so the inner
    # front corner still clears the other sole by a few mm (larger toe-out near y_lo does not:
    # see soles_overlap). Toe-out up to 0.7 rad as in the navigator's example area.
    y_lo = round(FOOT_WIDTH + 0.015, 3)
    return {"x": (round(-0.6 * x_hi, 3), x_hi), "y": (y_lo, y_hi), "theta": (-0.25, 0.70)}


def sole_corners(x: float, y: float, yaw: float) -> list[tuple[float, float]]:
    """Corners (x, y) of a sole rectangle centred at (x, y) with the given yaw, m."""
    hl, hw = FOOT_LENGTH / 2, FOOT_WIDTH / 2
    c, s = math.cos(yaw), math.sin(yaw)
    return [
        (x + c * a - s * b, y + s * a + c * b)
        for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))
    ]


def soles_overlap(x: float, y: float, theta: float) -> bool:
    """Whether the left sole at (x, y, theta) in the right sole's frame overlaps the right sole.

    The landing box bounds reach; it cannot exclude overlap at small y with a large toe-out
    (theta > 0.25 rad near y_lo), so a planner that cares checks this too (separating axes).
    """
    a, b = sole_corners(0.0, 0.0, 0.0), sole_corners(x, y, theta)
    for poly in (a, b):
        for i in range(4):
            (x0, y0), (x1, y1) = poly[i], poly[(i + 1) % 4]
            ax, ay = y0 - y1, x1 - x0  # edge normal
            pa = [px * ax + py * ay for px, py in a]
            pb = [px * ax + py * ay for px, py in b]
            if max(pa) < min(pb) or max(pb) < min(pa):
                return False
    return True


#: Whole-body COM height above the pelvis origin in the walking posture (m); computed by
#: `kinematics` and checked by a test, kept here as a constant so this module stays numpy-free.
COM_ABOVE_PELVIS_WALKING = 0.029


# --- URDF ---------------------------------------------------------------------------------------


def _f(x: float) -> str:
    return f"{x:.9g}" if x != 0 else "0"


def _v(xs: tuple[float, ...]) -> str:
    return " ".join(_f(x) for x in xs)


def _geometry(shape: Shape) -> str:
    if shape.kind == "box":
        return f'<box size="{_v(shape.size)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{_f(shape.size[0])}" length="{_f(shape.size[1])}"/>'
    return f'<sphere radius="{_f(shape.size[0])}"/>'


AXIS_VEC = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def urdf_text() -> str:
    """The robot's URDF, deterministic text (what `humanoid.urdf` must contain)."""
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by robot_sim/model.py; do not edit by hand. -->",
        '<robot name="railstep_humanoid">',
    ]
    for link in all_links():
        ixx, iyy, izz = link.inertia
        geom = _geometry(link.shape)
        origin = f'<origin xyz="{_v(link.shape.xyz)}" rpy="0 0 0"/>'
        out += [
            f'  <link name="{link.name}">',
            "    <inertial>",
            f"      {origin}",
            f'      <mass value="{_f(link.mass)}"/>',
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0"'
            f' izz="{_f(izz)}"/>',
            "    </inertial>",
            f"    <visual>{origin}<geometry>{geom}</geometry>"
            f'<material name="{link.name}_mat"><color rgba="{link.rgba}"/></material></visual>',
        ]
        if link.collide:
            out.append(f"    <collision>{origin}<geometry>{geom}</geometry></collision>")
        out.append("  </link>")
    for j in all_joints():
        out += [
            f'  <joint name="{j.name}" type="{j.kind}">',
            f'    <parent link="{j.parent}"/>',
            f'    <child link="{j.child}"/>',
            f'    <origin xyz="{_v(j.xyz)}" rpy="0 0 0"/>',
        ]
        if j.kind == "revolute":
            out += [
                f'    <axis xyz="{_v(AXIS_VEC[j.axis])}"/>',
                f'    <limit lower="{_f(j.limits[0])}" upper="{_f(j.limits[1])}"'
                f' effort="{_f(JOINT_EFFORT)}" velocity="{_f(JOINT_VELOCITY)}"/>',
            ]
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


URDF_PATH = Path(__file__).with_name("humanoid.urdf")


def write_urdf(path: Path = URDF_PATH) -> Path:
    """Write the URDF generated from this module's constants to ``path``; returns ``path``."""
    path.write_text(urdf_text())
    return path


if __name__ == "__main__":
    print(write_urdf())
