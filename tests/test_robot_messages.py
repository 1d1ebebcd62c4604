"""The robot's message builders: the contract's models, and never a non-finite number out."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planar import Pose2
from robot_sim import model
from robot_sim.kinematic_backend import KinematicBackend
from schemas import JointState, RobotState
from services.robot.messages import (
    joint_command_message,
    joint_state_message,
    robot_state_message,
)

LEFT = Pose2(0.0, model.HIP_Y_OFFSET, 0.0)
RIGHT = Pose2(0.0, -model.HIP_Y_OFFSET, 0.0)


@pytest.fixture(scope="module")
def obs():
    return KinematicBackend().reset(LEFT, RIGHT)


def test_builders_give_the_models_their_fields_validate_to(obs) -> None:
    state = robot_state_message(obs, step=2, walking=True)
    assert state == RobotState.model_validate_json(state.model_dump_json())
    assert state.step == 2 and state.walking and not state.holding
    joints = joint_state_message(obs)
    assert joints == JointState.model_validate_json(joints.model_dump_json())
    assert joints.positions == tuple(obs.q.tolist())
    assert all(type(v) is float for v in (*joints.positions, *state.base, *state.left_foot))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_an_exploded_simulation_never_makes_a_message(obs, bad: float) -> None:
    base = (obs.base[0], bad, *obs.base[2:])
    with pytest.raises(ValueError):  # ValidationError, or wrap_angle's on an infinite angle
        robot_state_message(dataclasses.replace(obs, base=base))
    with pytest.raises(ValueError):  # ValidationError, or wrap_angle's on an infinite angle
        robot_state_message(dataclasses.replace(obs, cop=(0.0, bad)))
    with pytest.raises(ValueError):  # ValidationError, or wrap_angle's on an infinite angle
        robot_state_message(dataclasses.replace(obs, right_sole=(*obs.right_sole[:3], bad)))
    q = np.array(obs.q)
    q[5] = bad
    with pytest.raises(ValueError):  # ValidationError, or wrap_angle's on an infinite angle
        joint_state_message(dataclasses.replace(obs, q=q))
    with pytest.raises(ValueError):  # ValidationError, or wrap_angle's on an infinite angle
        joint_state_message(dataclasses.replace(obs, dq=q))
    with pytest.raises(ValueError):  # ValidationError, or wrap_angle's on an infinite angle
        joint_command_message(0.1, q, 0)
