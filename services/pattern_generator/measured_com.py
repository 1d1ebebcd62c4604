"""The COM a robot state implies: where a pattern started from it must begin.

A restarted pattern generator finds the robot wherever its watchdog left it, often with the
COM centimetres from the feet midpoint; starting the plan at the midpoint would yank the body
there in one tick.
"""

from __future__ import annotations

import numpy as np

from robot_sim import model
from robot_sim.kinematics import UnreachableError, com_in_world, leg_ik, rot_x, rot_y, rot_z
from schemas import RobotState


def measured_com_xy(state: RobotState) -> tuple[float, float] | None:
    """Horizontal COM (m, world) from the measured pelvis and soles by the legs' IK (flat soles,
    as a standing robot's are); None when the legs cannot reach them."""
    x, y, z, roll, pitch, yaw = state.base
    pelvis = np.array([x, y, z])
    rotation = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    legs = []
    for side, sole in zip(model.SIDES, (state.left_foot, state.right_foot), strict=True):
        try:
            legs.append(leg_ik(pelvis, rotation, np.array(sole[:3]), rot_z(sole[3]), side, False))
        except UnreachableError:
            return None
    com = com_in_world(pelvis, rotation, np.concatenate(legs))
    return float(com[0]), float(com[1])
