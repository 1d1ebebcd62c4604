"""The joint commander's roll feedback: the legs on the ground are solved for a pelvis rolled
back by TILT_GAIN x the measured (filtered) roll, the swing leg as planned; the filter keeps
the loop stable on a robot whose body follows its joints exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_sim import kinematics as k
from robot_sim import model
from services.pattern_generator.commander import TILT_FILTER, TILT_GAIN, JointCommander
from services.pattern_generator.config import PatternSample

PX, PY = model.ROBOT_P_FC


def sample(phase: str, support: str | None, yaw: float = 0.3) -> PatternSample:
    """A pattern sample turned by `yaw` (rad): the right sole lifted 3 cm in single support."""
    c, s = math.cos(yaw), math.sin(yaw)
    lift = 0.03 if phase == "single" else 0.0
    left = (-s * PY, c * PY, 0.0, yaw)
    right = (0.05 * c + s * PY, 0.05 * s - c * PY, lift, yaw)
    com = (0.01 * c - 0.02 * s, 0.01 * s + 0.02 * c, k.NOMINAL_COM_HEIGHT)
    return PatternSample(
        tick=10, t=0.055, phase=phase, support=support, step_index=0, com=com,
        com_vel=(0.0, 0.0), zmp_ref=com[:2], zmp=com[:2], pelvis_yaw=yaw,
        left_sole=left, right_sole=right,
    )  # fmt: skip


def base(roll: float) -> tuple[float, ...]:
    return (0.0, 0.0, 0.4, roll, 0.01, 0.3)


def commanders(gain: float = TILT_GAIN) -> tuple[JointCommander, JointCommander]:
    """(with roll feedback, its filter passing each measurement whole; without)."""
    return JointCommander(tilt_gain=gain, tilt_filter=1.0), JointCommander()


def pelvis_roll_from(sole: tuple[float, ...], q_leg: tuple[float, ...], side: str) -> float:
    """The pelvis roll (rad) at which leg angles `q_leg` hold the `side` sole flat with yaw
    sole[3]: the pelvis rotation is the sole's times the leg's pelvis-to-sole one inverted."""
    _, relative = k.leg_fk(np.zeros(3), np.eye(3), np.array(q_leg), side)
    return k.rpy_of(k.rot_z(sole[3]) @ relative.T)[0]


@pytest.mark.parametrize("roll", [0.02, -0.035])
def test_in_single_support_the_support_leg_rolls_the_pelvis_back_and_the_swing_leg_is_as_planned(
    roll: float,
) -> None:
    fed, plain = commanders()
    s = sample("single", "left")
    q_fed = fed.joint_targets(s, base(roll))
    q_plain = plain.joint_targets(s, base(roll))
    assert q_fed[6:] == q_plain[6:]  # the swing leg
    assert q_fed[:6] != q_plain[:6]
    assert pelvis_roll_from(s.left_sole, q_fed[:6], "left") == pytest.approx(-TILT_GAIN * roll)
    assert pelvis_roll_from(s.left_sole, q_plain[:6], "left") == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("phase", ["double", "stand"])
def test_with_both_feet_down_both_legs_roll_the_pelvis_back(phase: str) -> None:
    fed, _ = commanders()
    s = sample(phase, None if phase == "stand" else "left")
    q = fed.joint_targets(s, base(0.02))
    for i, (side, sole) in enumerate(zip(model.SIDES, (s.left_sole, s.right_sole), strict=True)):
        got = pelvis_roll_from(sole, q[6 * i : 6 * i + 6], side)
        assert got == pytest.approx(-TILT_GAIN * 0.02)


def test_no_roll_no_measurement_or_no_gain_changes_nothing() -> None:
    s = sample("single", "left")
    plain = JointCommander().joint_targets(s, base(0.02))
    assert JointCommander(tilt_gain=TILT_GAIN).joint_targets(s, base(0.0)) == plain
    assert JointCommander(tilt_gain=TILT_GAIN).joint_targets(s, None) == plain
    assert JointCommander(tilt_gain=0.0).joint_targets(s, base(0.02)) == plain


def test_the_filter_keeps_the_loop_stable_where_the_body_follows_the_joints() -> None:
    """On a body that follows its joints exactly, the counter-roll commanded at one tick is
    the roll measured at the next: with the default gain and filter a 0.05 rad roll dies
    out (unfiltered, that loop has gain TILT_GAIN > 1 and grows)."""
    fed = JointCommander(tilt_gain=TILT_GAIN)
    s = sample("double", "left")
    measured, history = 0.05, []
    for _ in range(60):
        q = fed.joint_targets(s, base(measured))
        measured = pelvis_roll_from(s.left_sole, q[:6], "left")
        history.append(abs(measured))
    assert max(history[-10:]) < 1e-4
    assert abs(1.0 - TILT_FILTER * (1.0 + TILT_GAIN)) < 1.0


@pytest.mark.parametrize("roll", [0.0, 0.04, -0.04])
def test_leg_angles_floats_are_the_leg_ik_angles(roll: float) -> None:
    from robot_sim import leg_chain as lc

    s = sample("single", "left")
    target = k.TaskSpaceTarget(s.com, s.pelvis_yaw, s.left_sole, s.right_sole)
    pelvis = k.solve_whole_body_floats(target)[1]
    rot = lc.rot_axis(lc.rz(s.pelvis_yaw), "x", roll)
    for side, sole in zip(model.SIDES, (s.left_sole, s.right_sole), strict=True):
        expected = lc.ik(pelvis, rot, tuple(sole[:3]), lc.rz(sole[3]), side)
        assert k.leg_angles_floats(pelvis, rot, sole, side) == expected
    with pytest.raises(k.UnreachableError):
        k.leg_angles_floats(pelvis, rot, (1.0, 0.0, 0.0, 0.0), "left")
