"""A robot observation as the contract's messages (used by the robot service and simulate).

Every message is built through its validating constructor, so a non-finite number (a
simulation that blew up) raises a ValueError here (pydantic's ValidationError, or wrap_angle's
for an infinite angle) and never goes out (tests/test_robot_messages.py). Skipping that
validation does not pay: `model_construct` took 9.8 us for a RobotState where validating the
same fields took 6.1 us (pydantic 2.14); what cost was building the fields, now done with
`tolist()` and without per-value generators (bench/bench_robot.py prints both).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from planar import wrap_angle
from robot_sim.backend import Observation
from schemas import Contacts, JointCommand, JointState, RobotState


def robot_state_message(
    obs: Observation, *, step: int = 0, walking: bool = False, holding: bool = False
) -> RobotState:
    """The MEASURED state: base pose, sole frames, contacts, centre of pressure, fall flag.

    Raises ValueError if the observation holds a non-finite number.
    """
    x, y, z, roll, pitch, yaw = obs.base
    return RobotState(
        t=float(obs.t),
        base=(float(x), float(y), float(z), wrap_angle(roll), wrap_angle(pitch), wrap_angle(yaw)),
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
    """The JointState (rad, rad/s, JOINT_NAMES order) of an observation, stamped with its t (s).

    Raises ValueError (pydantic's ValidationError) if a joint angle or rate is not finite.
    """
    return JointState(
        t=float(obs.t),
        positions=floats(obs.q),
        velocities=floats(obs.dq),
    )


def joint_command_message(
    t: float, positions, seq: int, *, step: int = 0, walking: bool = False
) -> JointCommand:
    """A JointCommand of 12 positions (rad, JOINT_NAMES order) at ``t`` (s), numbered ``seq``."""
    return JointCommand(
        t=float(t),
        positions=floats(positions),
        seq=seq,
        step=step,
        walking=walking,
    )


def floats(values: np.ndarray | Iterable[float]) -> tuple[float, ...]:
    """`values` as a tuple of Python floats (an array's tolist() is the fast way there); no
    check of their values."""
    if isinstance(values, np.ndarray):
        return tuple(values.astype(float, copy=False).tolist())
    return tuple(float(v) for v in values)


def sole_list(sole: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """[x, y, z, yaw] of a sole frame with the yaw wrapped."""
    x, y, z, yaw = sole
    return (float(x), float(y), float(z), wrap_angle(yaw))
