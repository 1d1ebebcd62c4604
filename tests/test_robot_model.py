"""The URDF, its masses and inertias, and our COM against PyBullet's."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest

from robot_sim import kinematics as k
from robot_sim import model
from robot_sim.pybullet_backend import _quat_of_rot


def test_committed_urdf_is_the_generated_one() -> None:
    assert model.URDF_PATH.read_text() == model.urdf_text(), "run: python -m robot_sim.model"


def test_total_mass_about_5_5_kg() -> None:
    assert 5.2 < model.total_mass() < 5.8
    root = ET.fromstring(model.URDF_PATH.read_text())
    masses = [float(m.get("value")) for m in root.iter("mass")]
    assert sum(masses) == pytest.approx(model.total_mass())


def test_urdf_has_only_primitives_and_12_revolute_joints_in_order() -> None:
    root = ET.fromstring(model.URDF_PATH.read_text())
    kinds = {child.tag for g in root.iter("geometry") for child in g}
    assert kinds <= {"box", "cylinder", "sphere"}
    revolute = [j.get("name") for j in root.iter("joint") if j.get("type") == "revolute"]
    assert sorted(revolute) == sorted(model.JOINT_NAMES)
    assert model.JOINT_NAMES[:6] == tuple(f"left_{j}" for j in model.LEG_JOINTS)
    assert model.LEG_JOINTS == (
        "hip_yaw",
        "hip_roll",
        "hip_pitch",
        "knee",
        "ankle_pitch",
        "ankle_roll",
    )


def test_box_inertia_formula() -> None:
    ixx, iyy, izz = model.Shape("box", (0.1, 0.2, 0.3)).inertia(12.0)
    assert (ixx, iyy, izz) == pytest.approx((0.13, 0.10, 0.05))
    ixx, _, izz = model.Shape("cylinder", (0.1, 0.3)).inertia(12.0)
    assert (ixx, izz) == pytest.approx((12 * (0.03 + 0.09) / 12, 0.06))


def test_inertias_satisfy_triangle_inequality() -> None:
    for link in model.all_links():
        a, b, c = link.inertia
        assert min(a, b, c) > 0
        assert a + b >= c and b + c >= a and a + c >= b, link.name


def test_geometry_matches_the_issue() -> None:
    assert (model.FOOT_LENGTH, model.FOOT_WIDTH) == (0.10, 0.065)
    assert 0.24 <= model.NOMINAL_COM_HEIGHT <= 0.28
    # Standing straight, the head top is about half a metre above the sole.
    head = next(link for link in model.UPPER_LINKS if link.name == "head")
    top = (
        model.ANKLE_HEIGHT
        + model.LEG_MAX_REACH
        + model.HIP_Z_OFFSET
        + head.shape.xyz[2]
        + head.shape.size[0]
    )
    assert 0.45 < top < 0.6


@pytest.fixture(scope="module")
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(physicsClientId=cid)


def _load(cid: int) -> tuple[int, dict[str, int]]:
    rid = p.loadURDF(str(model.URDF_PATH), flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
    names = {}
    for i in range(p.getNumJoints(rid, physicsClientId=cid)):
        names[p.getJointInfo(rid, i, physicsClientId=cid)[1].decode()] = i
    return rid, names


def test_pybullet_masses_and_inertias_are_ours(client) -> None:
    rid, _ = _load(client)
    by_name = {link.name: link for link in model.all_links()}
    base = p.getDynamicsInfo(rid, -1, physicsClientId=client)
    assert base[0] == pytest.approx(model.PELVIS.mass)
    # The base's inertial frame must be the pelvis frame: PyBullet reports base poses there.
    assert base[3] == pytest.approx((0.0, 0.0, 0.0))
    for i in range(p.getNumJoints(rid, physicsClientId=client)):
        link_name = p.getJointInfo(rid, i, physicsClientId=client)[12].decode()
        info = p.getDynamicsInfo(rid, i, physicsClientId=client)
        assert info[0] == pytest.approx(by_name[link_name].mass)
        assert info[2] == pytest.approx(by_name[link_name].inertia, rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_com_matches_pybullet_mass_weighted_links(client, seed) -> None:
    rng = np.random.default_rng(seed)
    rid, names = _load(client)
    q = np.array([rng.uniform(lo, hi) for lo, hi in model.JOINT_LIMITS])
    pelvis_pos = rng.uniform(-0.5, 0.5, 3)
    pelvis_rot = k.rot_z(rng.uniform(-3, 3)) @ k.rot_y(rng.uniform(-1, 1)) @ k.rot_x(0.3)
    p.resetBasePositionAndOrientation(
        rid, pelvis_pos.tolist(), _quat_of_rot(pelvis_rot), physicsClientId=client
    )
    for name, angle in zip(model.JOINT_NAMES, q, strict=True):
        p.resetJointState(rid, names[name], float(angle), physicsClientId=client)
    total = model.PELVIS.mass * np.array(
        p.getBasePositionAndOrientation(rid, physicsClientId=client)[0]
    )
    mass = model.PELVIS.mass
    for i in range(p.getNumJoints(rid, physicsClientId=client)):
        m = p.getDynamicsInfo(rid, i, physicsClientId=client)[0]
        com = p.getLinkState(rid, i, computeForwardKinematics=1, physicsClientId=client)[0]
        total += m * np.array(com)
        mass += m
    pybullet_com = total / mass
    ours = k.com_in_world(pelvis_pos, pelvis_rot, q)
    assert mass == pytest.approx(model.total_mass())
    np.testing.assert_allclose(ours, pybullet_com, atol=1e-6)
    assert not math.isclose(ours[2], pelvis_pos[2], abs_tol=1e-3)  # not trivially the pelvis
