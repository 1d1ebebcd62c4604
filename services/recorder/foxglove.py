"""Railstep messages as Foxglove's well-known messages (plain dicts, ready for JSON): pure.

- ``frame_transforms``: ``foxglove.FrameTransforms`` of every URDF link, from the measured base
  pose and joint angles through the project's FK (``robot_sim.kinematics.leg_link_frames``):
  world -> pelvis, pelvis -> upper links (fixed), and each leg's chain link to link, so frame ids
  are the URDF's link names and a URDF layer would line up with them.
- ``robot_body``: a ``foxglove.SceneUpdate`` drawing each link's shape in its own frame
  (frame-locked), so the 3D panel shows the robot without loading the URDF.
- ``scene``: a ``foxglove.SceneUpdate`` in the world frame with the measured feet rectangles
  (green when in contact), planned footsteps, measured and planned COM, the target and the
  virtual rail (the straight COM path from the COM where the current target was first planned
  for to that target) with outlines of the canonical stance along it.
- ``log``: a ``foxglove.Log`` from a LogRecord.

Every Foxglove timestamp is the recorder's receive time (the MCAP ``log_time``), not the
sender's stamp: Foxglove looks transforms and entities up at playback time, which is log time,
and the robot's own stamps are simulated time (see ``services.recorder.core``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from robot_sim import kinematics, model
from robot_sim import leg_chain as lc
from schemas.messages import JointState, LogRecord, Milestone, RobotState, Target
from services.recorder.foxglove_schemas import LINE_TYPE, LOG_LEVEL

WORLD_FRAME = "world"
PELVIS_FRAME = model.PELVIS.name
SOLE_DRAW_THICKNESS = 0.004  # m: planned footsteps are drawn as thin plates on the ground
RAIL_STANCE_SPACING_M = 0.1  # canonical stance outlines drawn this far apart along the rail
RAIL_STANCES_MAX = 60
FOOT_COLOURS = {"left": (0.2, 0.45, 0.95), "right": (0.9, 0.3, 0.25)}

Json = dict[str, Any]

_LEVELS = {
    "debug": LOG_LEVEL["DEBUG"],
    "info": LOG_LEVEL["INFO"],
    "warning": LOG_LEVEL["WARNING"],
    "error": LOG_LEVEL["ERROR"],
    "critical": LOG_LEVEL["FATAL"],
}


def stamp(time_ns: int) -> Json:
    """Foxglove's ``time``: ``{"sec", "nsec"}`` from integer nanoseconds (>= 0)."""
    sec, nsec = divmod(max(0, int(time_ns)), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def vector3(v: Sequence[float]) -> Json:
    """Foxglove's ``Vector3`` {x, y, z} from the first three components of ``v`` (m)."""
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def colour(r: float, g: float, b: float, a: float = 1.0) -> Json:
    """Foxglove's ``Color`` {r, g, b, a}, each component in [0, 1]."""
    return {"r": r, "g": g, "b": b, "a": a}


def quaternion(rotation: np.ndarray) -> Json:
    """Unit quaternion {x, y, z, w} of a proper rotation matrix (Shepperd's method)."""
    return quaternion_of(tuple(float(v) for v in np.asarray(rotation, dtype=float).ravel()))


def quaternion_of(m: lc.Mat) -> Json:
    """Unit quaternion {x, y, z, w} of a proper rotation given as a row-major 9-tuple."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    trace = m00 + m11 + m22
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x = 0.25 * s, (m21 - m12) / s
        y, z = (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x = (m21 - m12) / s, 0.25 * s
        y, z = (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x = (m02 - m20) / s, (m01 + m10) / s
        y, z = 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x = (m10 - m01) / s, (m02 + m20) / s
        y, z = (m12 + m21) / s, 0.25 * s
    if w < 0:  # one canonical sign: easier to compare
        w, x, y, z = -w, -x, -y, -z
    return {"x": x, "y": y, "z": z, "w": w}


def yaw_quaternion(yaw: float) -> Json:
    """Unit quaternion {x, y, z, w} of a rotation by ``yaw`` (rad) about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def pose(position: Sequence[float], orientation: Json | None = None) -> Json:
    """Foxglove's ``Pose``: ``position`` (m) in the entity's frame, ``orientation`` a quaternion
    (identity when None)."""
    return {
        "position": vector3(position),
        "orientation": orientation or {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


def base_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the base pose convention of RobotState."""
    return kinematics.rot_z(yaw) @ kinematics.rot_y(pitch) @ kinematics.rot_x(roll)


def joint_vector(joints: JointState) -> np.ndarray:
    """The 12 joint angles (rad) in ``model.JOINT_NAMES`` order; a name not sent counts as 0."""
    by_name = dict(zip(joints.names, joints.positions, strict=True))
    return np.array([by_name.get(name, 0.0) for name in model.JOINT_NAMES])


def _transform(parent: str, child: str, position: lc.Vec, rotation: lc.Mat, time: Json) -> Json:
    return {
        "timestamp": time,
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": {"x": position[0], "y": position[1], "z": position[2]},
        "rotation": quaternion_of(rotation),
    }


_LEG_LINK_NAMES = {side: tuple(link.name for link in model.leg_links(side)) for side in model.SIDES}


def frame_transforms(state: RobotState, joints: JointState, time_ns: int) -> Json:
    """``foxglove.FrameTransforms`` of every link: world -> pelvis -> ... -> each sole.

    On plain floats (leg_chain's 9-tuples): at 50 Hz the NumPy version's small-array overhead
    was most of the recorder's Foxglove cost."""
    x, y, z, roll, pitch, yaw = state.base
    pelvis_pos = (float(x), float(y), float(z))
    pelvis_rot = lc.rot_axis(lc.rot_axis(lc.rz(yaw), "y", pitch), "x", roll)  # Rz Ry Rx
    by_name = dict(zip(joints.names, joints.positions, strict=True))
    q = tuple(float(by_name.get(name, 0.0)) for name in model.JOINT_NAMES)
    time = stamp(time_ns)
    transforms = [_transform(WORLD_FRAME, PELVIS_FRAME, pelvis_pos, pelvis_rot, time)]
    for link in model.UPPER_LINKS:
        xyz = tuple(float(v) for v in model.UPPER_XYZ[link.name])
        transforms.append(_transform(PELVIS_FRAME, link.name, xyz, lc.IDENTITY, time))
    for offset, side in ((0, "left"), (6, "right")):
        frames = lc.chain(pelvis_pos, pelvis_rot, q[offset : offset + 6], side)
        parent, parent_pos, parent_rot = PELVIS_FRAME, pelvis_pos, pelvis_rot
        for name, (position, rotation) in zip(_LEG_LINK_NAMES[side], frames, strict=True):
            offset_in_world = (
                position[0] - parent_pos[0],
                position[1] - parent_pos[1],
                position[2] - parent_pos[2],
            )
            relative_pos = lc.apply_t(parent_rot, offset_in_world)
            relative_rot = lc.mul_t(parent_rot, rotation)
            transforms.append(_transform(parent, name, relative_pos, relative_rot, time))
            parent, parent_pos, parent_rot = name, position, rotation
    return {"transforms": transforms}


def measured_com(state: RobotState, joints: JointState | None) -> tuple[float, float, float]:
    """Whole-body COM (m, world) from the base pose and joints; the base point without joints."""
    x, y, z, roll, pitch, yaw = state.base
    if joints is None:
        return (x, y, z)
    com = kinematics.com_in_world(
        np.array([x, y, z]), base_rotation(roll, pitch, yaw), joint_vector(joints)
    )
    return (float(com[0]), float(com[1]), float(com[2]))


def _rgba(text: str) -> Json:
    r, g, b, a = (float(v) for v in text.split())
    return colour(r, g, b, a)


def _shape_primitive(link: model.Link) -> tuple[str, Json]:
    shape = link.shape
    if shape.kind == "box":
        return "cubes", {
            "pose": pose(shape.xyz),
            "size": vector3(shape.size),
            "color": _rgba(link.rgba),
        }
    if shape.kind == "sphere":
        d = 2 * shape.size[0]
        return "spheres", {
            "pose": pose(shape.xyz),
            "size": vector3((d, d, d)),
            "color": _rgba(link.rgba),
        }
    radius, length = shape.size
    return "cylinders", {
        "pose": pose(shape.xyz),
        "size": vector3((2 * radius, 2 * radius, length)),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": _rgba(link.rgba),
    }


def _entity(entity_id: str, frame_id: str, time_ns: int, *, frame_locked: bool = False) -> Json:
    return {
        "timestamp": stamp(time_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
    }


def robot_body(time_ns: int) -> Json:
    """``foxglove.SceneUpdate`` with one frame-locked entity per visible link, in its frame."""
    entities = []
    for link in model.all_links():
        if link.name.endswith("_sole"):
            continue  # a 5 mm marker sphere, only there for PyBullet
        field, primitive = _shape_primitive(link)
        entity = _entity(f"body/{link.name}", link.name, time_ns, frame_locked=True)
        entity[field] = [primitive]
        entities.append(entity)
    return {"deletions": [], "entities": entities}


def _sole_cube(x: float, y: float, z: float, yaw: float, thickness: float, rgba: Json) -> Json:
    return {
        "pose": pose((x, y, z + thickness / 2), yaw_quaternion(yaw)),
        "size": vector3((model.FOOT_LENGTH, model.FOOT_WIDTH, thickness)),
        "color": rgba,
    }


Rail = tuple[tuple[float, float], tuple[float, float]]
"""A rail's two ends (x, y) in m, world frame."""


def scene(
    time_ns: int,
    *,
    state: RobotState | None = None,
    joints: JointState | None = None,
    milestones: Iterable[Milestone] = (),
    target: tuple[float, float, float] | None = None,
    rail: Rail | None = None,
) -> Json:
    """``foxglove.SceneUpdate`` of the walk, world frame; entities absent from the input are
    left out (a missing one keeps what an earlier update showed)."""
    entities: list[Json] = []
    milestones = list(milestones)
    if state is not None:
        entities += [_measured_feet(state, time_ns), _measured_com(state, joints, time_ns)]
    if milestones:
        entities += [_planned_footsteps(milestones, time_ns), _planned_com(milestones[-1], time_ns)]
    if target is not None:
        entities.append(_target_arrow(target, time_ns))
    if rail is not None:
        entities.append(_rail_lines(rail, time_ns))
    return {"deletions": [], "entities": entities}


def _world_entity(entity_id: str, time_ns: int, field: str, primitives: list[Json]) -> Json:
    """An entity of the world frame holding ``primitives`` under ``field`` (cubes, lines...)."""
    entity = _entity(entity_id, WORLD_FRAME, time_ns)
    entity[field] = primitives
    return entity


def _sphere(position: Sequence[float], diameter: float, rgba: Json) -> Json:
    """A sphere primitive of ``diameter`` (m) centred at ``position`` (m)."""
    return {"pose": pose(position), "size": vector3((diameter, diameter, diameter)), "color": rgba}


def _line(kind: str, points: Iterable[Sequence[float]], thickness: float, rgba: Json) -> Json:
    """A line primitive (``kind``: LINE_STRIP or LINE_LIST) through ``points`` (m, world),
    ``thickness`` m wide."""
    return {
        "type": LINE_TYPE[kind],
        "pose": pose((0.0, 0.0, 0.0)),
        "thickness": thickness,
        "scale_invariant": False,
        "points": [vector3(point) for point in points],
        "color": rgba,
        "colors": [],
        "indices": [],
    }


def _measured_feet(state: RobotState, time_ns: int) -> Json:
    """The measured soles: green where in contact, grey where not."""
    cubes = []
    for sole, touching in (
        (state.left_foot, state.contacts.left),
        (state.right_foot, state.contacts.right),
    ):
        rgba = colour(0.1, 0.75, 0.2, 0.9) if touching else colour(0.6, 0.6, 0.6, 0.6)
        cubes.append(_sole_cube(*sole, model.FOOT_THICKNESS, rgba))
    return _world_entity("feet/measured", time_ns, "cubes", cubes)


def _measured_com(state: RobotState, joints: JointState | None, time_ns: int) -> Json:
    """The measured centre of mass, a 3 cm sphere."""
    sphere = _sphere(measured_com(state, joints), 0.03, colour(1.0, 0.85, 0.1))
    return _world_entity("com/measured", time_ns, "spheres", [sphere])


def _planned_footsteps(milestones: list[Milestone], time_ns: int) -> Json:
    """The planned soles, tinted by side, and the planned COM path on the ground."""
    planned_colour = {side: colour(*rgb, 0.35) for side, rgb in FOOT_COLOURS.items()}
    steps = _world_entity(
        "footsteps/planned",
        time_ns,
        "cubes",
        [
            _sole_cube(sole[0], sole[1], 0.0, sole[2], SOLE_DRAW_THICKNESS, planned_colour[side])
            for milestone in milestones
            for side, sole in (("left", milestone.left), ("right", milestone.right))
        ],
    )
    com_path = [(m.com[0], m.com[1], 0.01) for m in milestones]
    steps["lines"] = [_line("LINE_STRIP", com_path, 0.006, colour(1.0, 0.55, 0.0, 0.9))]
    return steps


def _planned_com(last: Milestone, time_ns: int) -> Json:
    """Where the last milestone puts the COM, at the nominal COM height."""
    position = (last.com[0], last.com[1], model.NOMINAL_COM_HEIGHT)
    sphere = _sphere(position, 0.025, colour(1.0, 0.55, 0.0, 0.8))
    return _world_entity("com/planned", time_ns, "spheres", [sphere])


def _target_arrow(target: tuple[float, float, float], time_ns: int) -> Json:
    """The goal (x, y in m, theta in rad, world frame) as an arrow along its heading."""
    arrow = {
        "pose": pose((target[0], target[1], 0.01), yaw_quaternion(target[2])),
        "shaft_length": 0.12,
        "shaft_diameter": 0.015,
        "head_length": 0.05,
        "head_diameter": 0.04,
        "color": colour(0.85, 0.1, 0.85),
    }
    return _world_entity("target", time_ns, "arrows", [arrow])


def _rail_lines(rail: Rail, time_ns: int) -> Json:
    """The rail as a line and the canonical stances along it as thin outlines."""
    (x0, y0), (x1, y1) = rail
    outlines = [(x, y, 0.003) for x, y in rail_stance_edges(rail)]
    lines = [
        _line("LINE_STRIP", [(x0, y0, 0.002), (x1, y1, 0.002)], 0.01, colour(0.55, 0.1, 0.9, 0.8)),
        _line("LINE_LIST", outlines, 0.003, colour(0.55, 0.1, 0.9, 0.45)),
    ]
    return _world_entity("rail", time_ns, "lines", lines)


def rail_stance_edges(rail: Rail) -> list[tuple[float, float]]:
    """Sole outlines of the canonical stance (soles at +-p_fc from the COM, facing along the
    rail) every RAIL_STANCE_SPACING_M along the rail, as LINE_LIST point pairs (m, world)."""
    (x0, y0), (x1, y1) = rail
    length = math.hypot(x1 - x0, y1 - y0)
    heading = math.atan2(y1 - y0, x1 - x0) if length > 0 else 0.0
    c, s = math.cos(heading), math.sin(heading)
    px, py = model.ROBOT_P_FC
    count = min(RAIL_STANCES_MAX, int(length / RAIL_STANCE_SPACING_M) + 1)
    points: list[tuple[float, float]] = []
    for k in range(count):
        fraction = 0.0 if count == 1 else k / (count - 1)
        cx, cy = x0 + fraction * (x1 - x0), y0 + fraction * (y1 - y0)
        for side_y in (py, -py):
            sole_x, sole_y = cx + c * px - s * side_y, cy + s * px + c * side_y
            corners = model.sole_corners(sole_x, sole_y, heading)
            for index in range(4):
                points += [corners[index], corners[(index + 1) % 4]]
    return points


def log(record: LogRecord, time_ns: int) -> Json:
    """``foxglove.Log`` of a service's LogRecord (``name`` = the service)."""
    return {
        "timestamp": stamp(time_ns),
        "level": _LEVELS.get(record.level, LOG_LEVEL["UNKNOWN"]),
        "message": record.message,
        "name": record.service,
        "file": "",
        "line": 0,
    }


def target_in_world(target: Target, state: RobotState | None) -> tuple[float, float, float] | None:
    """A Target's (x, y, theta) in the world; a robot-frame one needs the base pose (else None)."""
    if target.frame == "world":
        return (target.x, target.y, target.theta)
    if state is None:
        return None
    bx, by, _, _, _, byaw = state.base
    c, s = math.cos(byaw), math.sin(byaw)
    return (bx + c * target.x - s * target.y, by + s * target.x + c * target.y, byaw + target.theta)
