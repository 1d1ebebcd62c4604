"""The kinematic backend: exact joints, support sole held in place, same Observation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planar import Pose2
from robot_sim import kinematics as k
from robot_sim import model
from robot_sim.kinematic_backend import KinematicBackend

LEFT = Pose2(0.0, model.HIP_Y_OFFSET, 0.0)
RIGHT = Pose2(0.0, -model.HIP_Y_OFFSET, 0.0)


def _targets(com_y: float, left_z: float = 0.0, right_z: float = 0.0) -> np.ndarray:
    return k.whole_body_ik(
        k.TaskSpaceTarget(
            com=(0.0, com_y, model.NOMINAL_COM_HEIGHT),
            pelvis_yaw=0.0,
            left_sole=(LEFT.x, LEFT.y, left_z, 0.0),
            right_sole=(RIGHT.x, RIGHT.y, right_z, 0.0),
        )
    )


def test_reset_stands_on_the_given_soles() -> None:
    kin = KinematicBackend()
    obs = kin.reset(Pose2(0.3, 0.2, 0.5), Pose2(0.25, 0.12, 0.3))
    assert obs.left_sole == pytest.approx((0.3, 0.2, 0.0, 0.5), abs=1e-9)
    assert obs.right_sole == pytest.approx((0.25, 0.12, 0.0, 0.3), abs=1e-9)
    assert obs.contacts == (True, True) and not obs.fallen and obs.t == 0.0
    assert obs.base[3:5] == pytest.approx((0.0, 0.0), abs=1e-12)
    np.testing.assert_array_equal(obs.dq, np.zeros(12))


def test_single_support_then_support_switch() -> None:
    kin = KinematicBackend()
    kin.reset(LEFT, RIGHT)
    # Weight onto the right foot, lift the left one.
    obs = kin.step(_targets(-model.HIP_Y_OFFSET, left_z=0.03))
    assert obs.left_sole[2] == pytest.approx(0.03, abs=1e-9)
    assert obs.right_sole == pytest.approx((*RIGHT[:2], 0.0, 0.0), abs=1e-9)
    assert obs.contacts == (False, True)
    assert obs.cop == pytest.approx((0.0, -model.HIP_Y_OFFSET), abs=1e-6)
    # Put it down, then lift the right one: the left becomes the support and stays put.
    kin.step(_targets(0.0))
    obs = kin.step(_targets(model.HIP_Y_OFFSET, right_z=0.02))
    assert obs.left_sole == pytest.approx((*LEFT[:2], 0.0, 0.0), abs=1e-9)
    assert obs.right_sole[2] == pytest.approx(0.02, abs=1e-9)
    assert obs.contacts == (True, False)


def test_dq_is_the_finite_difference() -> None:
    kin = KinematicBackend()
    q0 = np.array(kin.reset(LEFT, RIGHT).q)
    q1 = _targets(0.01)
    obs = kin.step(q1, dt=0.005)
    np.testing.assert_allclose(obs.dq, (q1 - q0) / 0.005)
    np.testing.assert_array_equal(obs.q, q1)
    assert obs.t == pytest.approx(0.005)


def test_cop_clamped_to_the_support_sole() -> None:
    kin = KinematicBackend()
    kin.reset(LEFT, RIGHT)
    # COM well outside the right sole while the left foot is up: the COP sits on its edge.
    obs = kin.step(_targets(0.0, left_z=0.02))
    assert obs.contacts == (False, True)
    assert obs.cop[1] == pytest.approx(-model.HIP_Y_OFFSET + model.FOOT_WIDTH / 2, abs=1e-9)


def test_tilting_ankles_makes_it_fall() -> None:
    kin = KinematicBackend()
    q = np.array(kin.reset(LEFT, RIGHT).q)
    q[[4, 10]] += 0.9  # both ankles pitched: the whole body leans forward ~50 degrees
    obs = kin.step(q)
    assert math.hypot(obs.base[3], obs.base[4]) > 0.7
    assert obs.fallen
