"""The PyBullet backend, in DIRECT mode: standing, observations, falls, COM shifts."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from planar import Pose2
from robot_sim import kinematics as k
from robot_sim import model, registry
from robot_sim.backend import FALL_BASE_HEIGHT, Observation, RobotBackend
from robot_sim.kinematic_backend import KinematicBackend
from robot_sim.pybullet_backend import (
    CONTACT_ERP_RATE,
    FRICTION_ERP_RATE,
    PHYSICS_DT,
    PyBulletBackend,
    _quat_of_rot,
)
from robot_sim.registry import BackendNotFound, available_backends, make_backend, register_backend

LEFT = Pose2(0.0, model.HIP_Y_OFFSET, 0.0)
RIGHT = Pose2(0.0, -model.HIP_Y_OFFSET, 0.0)


@pytest.fixture
def sim():
    backend = PyBulletBackend()
    yield backend
    backend.close()


def _base_in_world(obs: Observation) -> tuple[np.ndarray, np.ndarray]:
    x, y, z, roll, pitch, yaw = obs.base
    return np.array([x, y, z]), k.rot_z(yaw) @ k.rot_y(pitch) @ k.rot_x(roll)


def _com_shift_targets(dy: float, ramp_steps: int, hold_steps: int) -> list[np.ndarray]:
    """Joint targets moving the COM sideways by dy (m) with both soles down, then holding."""
    out = []
    for i in range(ramp_steps + hold_steps):
        s = min(1.0, (i + 1) / ramp_steps)
        smooth = s * s * (3 - 2 * s)
        target = k.TaskSpaceTarget(
            com=(0.0, dy * smooth, model.NOMINAL_COM_HEIGHT),
            pelvis_yaw=0.0,
            left_sole=(LEFT.x, LEFT.y, 0.0, 0.0),
            right_sole=(RIGHT.x, RIGHT.y, 0.0, 0.0),
        )
        out.append(k.whole_body_ik(target))
    return out


def test_is_a_robot_backend(sim) -> None:
    assert isinstance(sim, RobotBackend)
    assert isinstance(KinematicBackend(), RobotBackend)


def test_stands_ten_seconds_without_falling_or_drifting(sim) -> None:
    start = sim.reset(LEFT, RIGHT)
    assert start.t == 0.0 and start.contacts == (True, True) and not start.fallen
    q = k.standing_joint_angles(tuple(LEFT), tuple(RIGHT))
    obs = start
    for _ in range(2000):
        obs = sim.step(q)
        assert not obs.fallen, obs
    assert obs.t == pytest.approx(10.0)
    assert obs.contacts == (True, True)
    for before, after in (
        (start.left_sole, obs.left_sole),
        (start.right_sole, obs.right_sole),
        (start.base, obs.base),
    ):
        assert math.dist(before[:2], after[:2]) < 0.002
    assert abs(obs.base[5] - start.base[5]) < 0.005
    # Standing at the walking COM height (COM from our FK of what was measured).
    pos, rot = _base_in_world(obs)
    assert k.com_in_world(pos, rot, obs.q)[2] == pytest.approx(model.NOMINAL_COM_HEIGHT, abs=0.003)
    np.testing.assert_allclose(obs.q, q, atol=0.01)
    assert obs.cop is not None and math.dist(obs.cop, (0.0, 0.0)) < 0.01
    assert sim.observation() is obs


def test_observed_soles_match_fk_of_measured_joints(sim) -> None:
    sim.reset(Pose2(0.1, 0.3, 0.4), Pose2(0.12, 0.21, 0.2))
    obs = sim.observation()
    rng = np.random.default_rng(3)
    q0 = np.array(obs.q)
    for _ in range(40):  # wiggle the legs so the joints are not at a special pose
        obs = sim.step(q0 + rng.uniform(-0.05, 0.05, 12))
    pos, rot = _base_in_world(obs)
    for i, (side, sole) in enumerate((("left", obs.left_sole), ("right", obs.right_sole))):
        sole_pos, sole_rot = k.leg_fk(pos, rot, obs.q[6 * i : 6 * i + 6], side)
        np.testing.assert_allclose(sole[:3], sole_pos, atol=1e-6)
        assert sole[3] == pytest.approx(k.yaw_of(sole_rot), abs=1e-6)


def test_reset_puts_soles_where_asked(sim) -> None:
    obs = sim.reset(Pose2(0.1, 0.3, 0.4), Pose2(0.12, 0.21, 0.2))
    assert obs.left_sole == pytest.approx((0.1, 0.3, 0.0, 0.4), abs=2e-3)
    assert obs.right_sole == pytest.approx((0.12, 0.21, 0.0, 0.2), abs=2e-3)
    assert obs.base[5] == pytest.approx(0.3, abs=2e-3)


def test_push_makes_it_fall(sim) -> None:
    obs = sim.reset(LEFT, RIGHT)
    q = np.array(obs.q)
    p.resetBaseVelocity(sim.robot_id, [0.0, 1.5, 0.0], [0.0, 0.0, 0.0], physicsClientId=sim.client)
    for _ in range(400):
        obs = sim.step(q)
        if obs.fallen:
            break
    assert obs.fallen


def test_non_foot_contact_counts_as_fallen(sim) -> None:
    """Kneeling: pelvis upright and high enough, but the shanks touch the ground."""
    sim.reset(LEFT, RIGHT)
    kneel = np.zeros(12)
    kneel[[3, 9]] = math.pi / 2  # knees bent 90 degrees, shanks horizontal behind
    sim.set_base_pose([0.0, 0.0, 0.148])
    for j, angle in zip(sim.joint_indices, kneel, strict=True):
        p.resetJointState(sim.robot_id, j, float(angle), 0.0, physicsClientId=sim.client)
    obs = sim.step(kneel, dt=0.001)
    assert obs.base[2] > FALL_BASE_HEIGHT
    assert abs(obs.base[3]) < 0.1 and abs(obs.base[4]) < 0.1
    assert obs.fallen


def test_com_shift_over_one_foot_keeps_standing(sim) -> None:
    sim.reset(LEFT, RIGHT)
    obs = sim.observation()
    for q in _com_shift_targets(0.035, ramp_steps=200, hold_steps=200):
        obs = sim.step(q)
        assert not obs.fallen
    assert obs.contacts == (True, True)
    pos, rot = _base_in_world(obs)
    assert k.com_in_world(pos, rot, obs.q)[1] == pytest.approx(0.035, abs=0.003)
    assert obs.cop is not None and obs.cop[1] > 0.025  # the weight is on the left foot
    assert math.dist(obs.left_sole[:2], LEFT[:2]) < 0.002
    assert math.dist(obs.right_sole[:2], RIGHT[:2]) < 0.002


def test_kinematic_backend_agrees_with_pybullet(sim) -> None:
    kin = KinematicBackend()
    obs_pb, obs_kin = sim.reset(LEFT, RIGHT), kin.reset(LEFT, RIGHT)
    for q in _com_shift_targets(-0.03, ramp_steps=100, hold_steps=100):
        obs_pb, obs_kin = sim.step(q), kin.step(q)
    for a, b in (
        (obs_pb.left_sole, obs_kin.left_sole),
        (obs_pb.right_sole, obs_kin.right_sole),
        (obs_pb.base, obs_kin.base),
    ):
        assert math.dist(a[:3], b[:3]) < 0.003
    assert obs_pb.contacts == obs_kin.contacts == (True, True)


def test_several_backends_coexist() -> None:
    a, b = PyBulletBackend(), PyBulletBackend()
    try:
        assert a.client != b.client
        oa, ob = a.reset(LEFT, RIGHT), b.reset(Pose2(1.0, 0.044, 0.0), Pose2(1.0, -0.044, 0.0))
        a.close()
        ob = b.step(np.array(ob.q))
        assert ob.left_sole[0] == pytest.approx(1.0, abs=2e-3) and not ob.fallen
        assert oa.left_sole[0] == pytest.approx(0.0, abs=2e-3)
    finally:
        a.close()
        b.close()


def test_quaternion_roundtrip() -> None:
    rot = k.rot_z(2.9) @ k.rot_y(-1.2) @ k.rot_x(3.0)
    quat = _quat_of_rot(rot)
    back = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    np.testing.assert_allclose(back, rot, atol=1e-12)


def test_make_backend() -> None:
    kin = make_backend("kinematic")
    assert isinstance(kin, KinematicBackend)
    sim = make_backend("pybullet")
    try:
        assert isinstance(sim, PyBulletBackend)
    finally:
        sim.close()
    with pytest.raises(BackendNotFound, match="'mujoco': unknown; installed: pybullet, kinematic"):
        make_backend("mujoco")


def test_a_backend_that_does_not_import_is_not_registered(monkeypatch) -> None:
    """qpsolvers' pattern: a backend whose simulator is missing is left out, and asking for it
    says what is installed and why this one is not."""
    monkeypatch.setitem(registry.BUILTIN_BACKENDS, "mujoco", "railstep_no_such_sim:Backend")
    monkeypatch.setattr(registry, "_unavailable", {})
    assert "mujoco" in registry.backend_names()
    assert available_backends() == ("pybullet", "kinematic")
    with pytest.raises(BackendNotFound) as raised:
        make_backend("mujoco")
    error = raised.value
    assert (error.name, error.available) == ("mujoco", ("pybullet", "kinematic"))
    assert "railstep_no_such_sim" in error.unavailable["mujoco"]
    assert "not installed" in str(error) and "installed: pybullet, kinematic" in str(error)


def test_a_registered_backend_is_built_by_name(monkeypatch) -> None:
    monkeypatch.setattr(registry, "_registered", dict(registry._registered))
    register_backend("exact", KinematicBackend)
    assert "exact" in available_backends()
    assert isinstance(make_backend("exact", contact_tolerance=2e-3), KinematicBackend)


def test_wrong_target_shape_rejected(sim) -> None:
    sim.reset(LEFT, RIGHT)
    with pytest.raises(ValueError, match="12"):
        sim.step(np.zeros(6))


def test_stands_on_one_foot(sim) -> None:
    """COM over the left sole, right foot lifted 2 cm and held: single support in the sim."""
    sim.reset(LEFT, RIGHT)
    y = model.HIP_Y_OFFSET
    n_shift, n_lift, n_hold = 200, 100, 200
    obs = sim.observation()
    for i in range(n_shift + n_lift + n_hold):
        s = min(1.0, (i + 1) / n_shift)
        lift = 0.02 * min(1.0, max(0.0, (i + 1 - n_shift) / n_lift))
        target = k.TaskSpaceTarget(
            com=(0.0, y * (s * s * (3 - 2 * s)), model.NOMINAL_COM_HEIGHT),
            pelvis_yaw=0.0,
            left_sole=(LEFT.x, LEFT.y, 0.0, 0.0),
            right_sole=(RIGHT.x, RIGHT.y, lift, 0.0),
        )
        obs = sim.step(k.whole_body_ik(target))
        assert not obs.fallen
    assert obs.contacts == (True, False)
    assert obs.right_sole[2] == pytest.approx(0.02, abs=0.003)
    assert math.dist(obs.left_sole[:2], LEFT[:2]) < 0.002
    # The centre of pressure is under the left sole.
    assert obs.cop is not None
    assert abs(obs.cop[0] - LEFT.x) < model.FOOT_LENGTH / 2
    assert abs(obs.cop[1] - LEFT.y) < model.FOOT_WIDTH / 2


def test_airborne_has_no_contact_and_no_cop(sim) -> None:
    obs = sim.reset(LEFT, RIGHT)
    x, y, z = obs.base[:3]
    sim.set_base_pose([x, y, z + 0.05])
    obs = sim.step(np.array(obs.q), dt=0.001)
    assert obs.contacts == (False, False)
    assert obs.cop is None
    assert not obs.fallen


def test_set_base_pose_places_the_pelvis_frame(sim) -> None:
    sim.reset(LEFT, RIGHT)
    quat = p.getQuaternionFromEuler([0.0, 0.0, 0.3])
    sim.set_base_pose([0.2, -0.1, 0.5], quat)
    base = sim._measure().base
    assert base[:3] == pytest.approx((0.2, -0.1, 0.5), abs=1e-9)
    assert base[3:] == pytest.approx((0.0, 0.0, 0.3), abs=1e-9)


def test_joint_speed_limit_holds_under_array_commands() -> None:
    """The per-joint maxVelocity set once at construction still caps every later command (they
    go out as one setJointMotorControlArray call, which cannot pass it)."""
    backend = PyBulletBackend(max_velocity=1.5)
    try:
        obs = backend.reset(LEFT, RIGHT)
        backend.set_base_pose([obs.base[0], obs.base[1], obs.base[2] + 0.1])  # feet in the air
        targets = np.array(obs.q)
        targets[0] += 0.8  # left hip yaw: a step the servo alone would take at > 10 rad/s
        top = 0.0
        for _ in range(20):
            top = max(top, abs(backend.step(targets, dt=0.001).dq[0]))
        assert 1.0 < top <= 1.5 * 1.001  # unclamped it passes 10 rad/s
    finally:
        backend.close()


def test_batched_steps_simulate_the_same_robot_bit_for_bit() -> None:
    """A tick's physics steps in one stepSimulation call (numSubSteps, the default) give the
    very observations of one call each: over a COM shift in ticks, and across the switch to
    single steps and back (a step of one physics step, one of 7 ms: a batch and the rest)."""
    batched, single = PyBulletBackend(), PyBulletBackend(batch_steps=False)
    try:
        assert (batched.batch, single.batch) == (round(0.005 / PHYSICS_DT), 1)
        for backend in (batched, single):
            backend.reset(LEFT, RIGHT)
        plan = [(q, 0.005) for q in _com_shift_targets(0.03, 150, 30)]
        plan[60:60] = [(plan[59][0], PHYSICS_DT), (plan[59][0], 0.007)]
        for q, dt in plan:
            a, b = batched.step(q, dt), single.step(q, dt)
            assert a.t == b.t
            assert a.base == b.base and a.left_sole == b.left_sole
            # The server reports contact forces as impulse / call time step, a fifth when
            # batched: the centre of pressure, a ratio of them, differs by rounding only.
            assert a.cop == pytest.approx(b.cop, abs=1e-12)
            assert np.array_equal(a.q, b.q) and np.array_equal(a.dq, b.dq)
        assert not a.fallen and a.base[1] == pytest.approx(0.03, abs=0.01)
    finally:
        batched.close()
        single.close()


def test_contact_error_reduction_is_a_rate_so_one_ms_steps_keep_pybullets_defaults(
    monkeypatch,
) -> None:
    """Contact and friction-anchor ERP are passed as rates (1/s) times the physics step: at 1 ms
    steps that is PyBullet's own defaults (contactERP 0.08, frictionERP 0.2), so the robot
    stands and shifts its COM bit for bit as with nothing passed; at 1/600 s steps each step
    corrects 5/3 as much, the same per second."""
    assert CONTACT_ERP_RATE * 0.001 == 0.08
    assert FRICTION_ERP_RATE * 0.001 == 0.2
    assert pytest.approx(0.08 * 5 / 3) == CONTACT_ERP_RATE * (0.005 / 3)
    ours = PyBulletBackend(physics_dt=0.001)
    set_parameters = p.setPhysicsEngineParameter

    def without_erp(**kwargs):  # type: ignore[no-untyped-def]
        kwargs.pop("contactERP", None)
        kwargs.pop("frictionERP", None)
        return set_parameters(**kwargs)

    monkeypatch.setattr(p, "setPhysicsEngineParameter", without_erp)
    pybullets = PyBulletBackend(physics_dt=0.001)
    try:
        a, b = ours.reset(LEFT, RIGHT), pybullets.reset(LEFT, RIGHT)
        for q in _com_shift_targets(0.03, 150, 30):
            a, b = ours.step(q), pybullets.step(q)
            assert a.base == b.base and np.array_equal(a.q, b.q)
        assert not a.fallen
    finally:
        ours.close()
        pybullets.close()
