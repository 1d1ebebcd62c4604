"""Leg IK against FK, whole-body IK, reach and the landing area (pure numpy, no simulator)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planar import mean_yaw
from robot_sim import kinematics as k
from robot_sim import model

# Joint ranges for random poses: inside the URDF limits and away from the straight-knee
# singularity, where the IK is exact but ill-conditioned.
_RANGES = ((-0.9, 0.9), (-0.6, 0.6), (-1.6, 0.9), (0.15, 2.3), (-1.2, 0.9), (-0.6, 0.6))
angles = st.tuples(*(st.floats(lo, hi) for lo, hi in _RANGES))
small = st.floats(-0.3, 0.3)


def _rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return k.rot_z(yaw) @ k.rot_y(pitch) @ k.rot_x(roll)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    q=angles,
    side=st.sampled_from(model.SIDES),
    xyz=st.tuples(small, small, small),
    rpy=st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(-3.1, 3.1)),
)
def test_leg_ik_inverts_fk(q, side, xyz, rpy) -> None:
    pelvis_pos, pelvis_rot = np.array(xyz), _rot(*rpy)
    q = np.array(q)
    frames = k.leg_link_frames(pelvis_pos, pelvis_rot, q, side)
    sole_pos, sole_rot = frames[6]
    foot_pos, foot_rot = frames[5]
    hip = k.hip_in_world(pelvis_pos, pelvis_rot, side)
    # The closed form picks the branch with the hip above the ankle in the foot frame.
    assume((foot_rot.T @ (hip - foot_pos))[2] > 1e-3)
    q_ik = k.leg_ik(pelvis_pos, pelvis_rot, sole_pos, sole_rot, side)
    pos_ik, rot_ik = k.leg_fk(pelvis_pos, pelvis_rot, q_ik, side)
    np.testing.assert_allclose(pos_ik, sole_pos, atol=1e-9)
    np.testing.assert_allclose(rot_ik, sole_rot, atol=1e-9)
    np.testing.assert_allclose(q_ik, q, atol=1e-9)


def test_fk_zero_pose_is_straight_leg() -> None:
    pos, rot = k.leg_fk(np.zeros(3), np.eye(3), np.zeros(6), "right")
    expected_z = -(model.HIP_Z_OFFSET + model.LEG_MAX_REACH + model.ANKLE_HEIGHT)
    np.testing.assert_allclose(pos, [model.FOOT_X_OFFSET, -model.HIP_Y_OFFSET, expected_z])
    np.testing.assert_allclose(rot, np.eye(3))


def test_positive_knee_moves_the_foot_backwards() -> None:
    q = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    pos, _ = k.leg_fk(np.zeros(3), np.eye(3), q, "left")
    assert pos[0] < -0.05


def test_unreachable_sole_raises_with_data() -> None:
    far = np.array([0.0, model.HIP_Y_OFFSET, -0.4])
    with pytest.raises(k.UnreachableError) as info:
        k.leg_ik(np.zeros(3), np.eye(3), far, np.eye(3), "left")
    err = info.value
    assert isinstance(err, ValueError)
    assert err.side == "left"
    assert err.sole_in_world == pytest.approx(tuple(far))
    assert err.distance > err.max_reach == pytest.approx(model.LEG_MAX_REACH)
    assert "left" in str(err)


def test_joint_limit_violation_is_unreachable() -> None:
    # A sole yawed by 1.5 rad under the hip needs hip yaw beyond its 1.0 rad limit.
    sole = np.array([0.0, model.HIP_Y_OFFSET, -0.25])
    with pytest.raises(k.UnreachableError, match="hip_yaw"):
        k.leg_ik(np.zeros(3), np.eye(3), sole, k.rot_z(1.5), "left")


def test_whole_body_ik_hits_com_and_soles() -> None:
    target = k.TaskSpaceTarget(
        com=(0.03, 0.02, 0.255),
        pelvis_yaw=0.2,
        left_sole=(0.05, 0.07, 0.02, 0.3),
        right_sole=(-0.01, -0.03, 0.0, 0.1),
    )
    sol = k.solve_whole_body(target)
    np.testing.assert_allclose(
        k.com_in_world(sol.pelvis_pos, sol.pelvis_rot, sol.q), target.com, atol=1e-7
    )
    roll, pitch, yaw = k.rpy_of(sol.pelvis_rot)
    assert (roll, pitch, yaw) == pytest.approx((0.0, 0.0, 0.2), abs=1e-12)
    for i, (side, sole) in enumerate((("left", target.left_sole), ("right", target.right_sole))):
        pos, rot = k.leg_fk(sol.pelvis_pos, sol.pelvis_rot, sol.q[6 * i : 6 * i + 6], side)
        np.testing.assert_allclose(pos, sole[:3], atol=1e-9)
        np.testing.assert_allclose(rot, k.rot_z(sole[3]), atol=1e-9)
    q = k.whole_body_ik(target)
    assert q.shape == (12,)
    np.testing.assert_array_equal(q, sol.q)
    assert np.all(np.abs(q) <= math.pi)


def test_whole_body_ik_unreachable_com_raises() -> None:
    target = k.standing_target((0.0, 0.044, 0.0), (0.0, -0.044, 0.0), com_height=0.40)
    with pytest.raises(k.UnreachableError):
        k.whole_body_ik(target)


def test_standing_angles_bend_the_knees_symmetrically() -> None:
    q = k.standing_joint_angles()
    left, right = q[:6], q[6:]
    np.testing.assert_allclose(left, right, atol=1e-9)
    assert left[3] > 0.8  # knees clearly bent at the walking height
    assert left[2] < 0 and left[4] < 0


def test_com_above_pelvis_constant_matches_model() -> None:
    sol = k.solve_whole_body(k.standing_target((0.0, 0.044, 0.0), (0.0, -0.044, 0.0)))
    assert sol.com[2] - sol.pelvis_pos[2] == pytest.approx(model.COM_ABOVE_PELVIS_WALKING, abs=1e-3)


def test_wrap_angle() -> None:
    assert k.wrap_angle(math.pi) == math.pi
    assert k.wrap_angle(-math.pi) == math.pi
    assert k.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def _corners() -> list[tuple[float, float, float]]:
    area = model.robot_landing_area()
    return list(itertools.product(area["x"], area["y"], area["theta"]))


@pytest.mark.parametrize("corner", _corners())
def test_landing_area_corners_reachable_at_walking_height(corner) -> None:
    """Left sole at each corner, right sole at the origin, COM between them at walking height."""
    x, y, theta = corner
    for frac in (0.25, 0.5, 0.75):
        target = k.TaskSpaceTarget(
            com=(frac * x, frac * y, model.NOMINAL_COM_HEIGHT),
            pelvis_yaw=mean_yaw(theta, 0.0),
            left_sole=(x, y, 0.0, theta),
            right_sole=(0.0, 0.0, 0.0, 0.0),
        )
        sol = k.solve_whole_body(target)
        for side in model.SIDES:
            hip = k.hip_in_world(sol.pelvis_pos, sol.pelvis_rot, side)
            sole = target.left_sole if side == "left" else target.right_sole
            ankle = np.array(sole[:3]) + [0.0, 0.0, model.ANKLE_HEIGHT]
            assert np.linalg.norm(hip - ankle) < 0.97 * model.LEG_MAX_REACH


def test_soles_overlap_detects_overlap() -> None:
    assert model.soles_overlap(0.0, 0.02, 0.0)
    assert model.soles_overlap(0.0, 0.06, 0.3)
    assert not model.soles_overlap(0.0, 0.07, 0.0)
    assert not model.soles_overlap(0.12, 0.0, 0.7)


def test_landing_area_soles_never_overlap_up_to_moderate_yaw() -> None:
    """Within |theta| <= 0.25 rad the box never makes the soles overlap; beyond, see
    model.soles_overlap."""
    area = model.robot_landing_area()
    for x in np.linspace(*area["x"], 9):
        for y in np.linspace(*area["y"], 5):
            for theta in np.linspace(max(area["theta"][0], -0.25), 0.25, 7):
                assert not model.soles_overlap(x, y, theta), (x, y, theta)


def test_landing_area_shape_and_p_fc() -> None:
    area = model.robot_landing_area()
    assert set(area) == {"x", "y", "theta"}
    for lo, hi in area.values():
        assert lo < hi
    # The nominal stance (soles under the hips) is inside.
    assert area["y"][0] < 2 * model.HIP_Y_OFFSET < area["y"][1]
    assert area["x"][0] < 0.0 < area["x"][1]
    assert model.ROBOT_P_FC == (0.0, model.HIP_Y_OFFSET)


def chain_moment(pelvis_pos, pelvis_rot, q, side) -> tuple[float, float, float]:
    """Sum of mass x world COM over the links of `leg_chain.chain`'s frames: what
    `leg_chain.moment` computes in one pass (the reference it must equal to the bit)."""
    from robot_sim import leg_chain as lc

    mx = my = mz = 0.0
    frames = lc.chain(pelvis_pos, pelvis_rot, q, side)
    for (p, r), c, m in zip(frames, lc.LEG_COM[side], lc.LEG_MASS[side], strict=True):
        cx, cy, cz = lc.apply(r, c)
        mx += m * (p[0] + cx)
        my += m * (p[1] + cy)
        mz += m * (p[2] + cz)
    return (mx, my, mz)


@settings(max_examples=200, deadline=None)
@given(
    q=st.tuples(*[st.floats(-1.5, 1.5) for _ in range(6)]),
    side=st.sampled_from(model.SIDES),
    xyz=st.tuples(*[st.floats(-1.0, 1.0) for _ in range(3)]),
    yaw=st.floats(-math.pi, math.pi),
)
def test_leg_moment_equals_the_sum_over_the_chain_to_the_bit(q, side, xyz, yaw) -> None:
    from robot_sim import leg_chain as lc

    rot = lc.mul(lc.rz(yaw), lc.rot_axis(lc.IDENTITY, "x", 0.1))
    assert lc.moment(xyz, rot, q, side) == chain_moment(xyz, rot, q, side)
