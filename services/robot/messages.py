"""A robot observation as the contract's messages (used by the robot service and simulate)."""

from __future__ import annotations

from planar import wrap_angle
from robot_sim import model
from robot_sim.backend import Observation
from schemas import Contacts, JointCommand, JointState, RobotState


def robot_state_message(
    obs: Observation, *, step: int = 0, walking: bool = False, holding: bool = False
) -> RobotState:
    """The MEASURED state: base pose, sole frames, contacts, centre of pressure, fall flag."""
    x, y, z, roll, pitch, yaw = (float(v) for v in obs.base)
    return RobotState(
        t=float(obs.t),
        base=(x, y, z, wrap_angle(roll), wrap_angle(pitch), wrap_angle(yaw)),
        left_foot=sole_list(obs.left_sole),
        right_foot=sole_list(obs.right_sole),
        contacts=Contacts(left=bool(obs.contacts.left), right=bool(obs.contacts.right)),
        cop=None if obs.cop is None else (float(obs.cop[0]), float(obs.cop[1])),
        fallen=bool(obs.fallen),
        step=int(step),
        walking=bool(walking),
        holding=bool(holding),
    )


def joint_state_message(obs: Observation) -> JointState:
    """The JointState (rad, rad/s, JOINT_NAMES order) of an observation, stamped with its t (s)."""
    return JointState(
        t=float(obs.t),
        names=model.JOINT_NAMES,
        positions=tuple(float(v) for v in obs.q),
        velocities=tuple(float(v) for v in obs.dq),
    )


def joint_command_message(
    t: float, positions, seq: int, *, step: int = 0, walking: bool = False
) -> JointCommand:
    """A JointCommand of 12 positions (rad, JOINT_NAMES order) at ``t`` (s), numbered ``seq``."""
    return JointCommand(
        t=float(t),
        names=model.JOINT_NAMES,
        positions=tuple(float(v) for v in positions),
        seq=seq,
        step=step,
        walking=walking,
    )


def sole_list(sole: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """[x, y, z, yaw] of a sole frame with the yaw wrapped."""
    return (float(sole[0]), float(sole[1]), float(sole[2]), wrap_angle(float(sole[3])))
