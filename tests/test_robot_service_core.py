"""The robot process's pure core on real backends (kinematic and PyBullet DIRECT).

The mid-swing cases replay, open loop, the joint commands of a closed-loop PyBullet walk: the
physics is deterministic, so the replay on a fresh backend repeats the walk tick for tick.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
import pytest

from planar import Pose2
from robot_sim import kinematics as k
from robot_sim import model
from robot_sim.kinematic_backend import KinematicBackend
from robot_sim.pybullet_backend import PyBulletBackend
from schemas import JointCommand, JointState, RobotState, decode, encode
from schemas.keys import JOINT_STATE_KEY, ROBOT_STATE_KEY
from services.robot.core import (
    COMMAND_TIMEOUT_S,
    LAND_S,
    SETTLE_S,
    RobotCore,
    check_command,
    default_stance,
)
from services.robot.feed import robot_tick
from services.robot.pacing import LatestSlot, Pacer
from services.simulation import plans
from services.simulation.walk import footstep_source, walk

LEFT, RIGHT = default_stance()
HAS_STEP = "step" in JointCommand.model_fields


def command(q, t: float, seq: int = 0, names=model.JOINT_NAMES, **extra) -> JointCommand:
    fields = {k: v for k, v in extra.items() if k in JointCommand.model_fields}
    build = JointCommand
    if tuple(names) != model.JOINT_NAMES:  # the schema refuses them (v2): reach the core's check
        build = JointCommand.model_construct
    return build(t=t, names=tuple(names), positions=tuple(float(x) for x in q), seq=seq, **fields)


def com_shift(dy: float) -> np.ndarray:
    """Both soles down at the default stance, COM moved sideways by dy (m)."""
    target = k.TaskSpaceTarget(
        com=(0.0, dy, model.NOMINAL_COM_HEIGHT),
        pelvis_yaw=0.0,
        left_sole=(LEFT.x, LEFT.y, 0.0, 0.0),
        right_sole=(RIGHT.x, RIGHT.y, 0.0, 0.0),
    )
    return k.whole_body_ik(target)


@pytest.fixture(params=["kinematic", "pybullet"])
def backend(request):
    b = KinematicBackend() if request.param == "kinematic" else PyBulletBackend()
    yield b
    b.close()


@pytest.fixture(scope="module")
def walk_commands() -> tuple[list[np.ndarray], int]:
    """Joint commands of a 3-step PyBullet walk, and the first tick in single support."""
    start = plans.canonical(Pose2(0.0, 0.0, 0.0))
    b = PyBulletBackend()
    try:
        result = walk(
            b, footstep_source(plans.straight(start, 3, 0.05)), start=start, max_time=10.0
        )
    finally:
        b.close()
    assert not result.fallen
    first_single = next(i for i, r in enumerate(result.records) if not all(r.obs.contacts))
    return [r.q_cmd for r in result.records], first_single


def replay(core: RobotCore, qs: list[np.ndarray], n: int) -> None:
    for i in range(n):
        core.tick(command(qs[i], core.t, seq=i, step=1, walking=True))


def test_commands_are_executed(backend) -> None:
    core = RobotCore(backend)
    q = com_shift(0.02)
    for i in range(200):  # 1 s: the PyBullet servos settle
        out = core.tick(command(q, core.t, seq=i))
    assert core.counters.accepted == 200 and core.counters.holds == 0
    assert np.array_equal(out.targets, q)
    measured = np.array(out.joint_state.positions)
    tol = 1e-12 if backend.name == "kinematic" else 0.02
    assert np.max(np.abs(measured - q)) < tol
    # The COM moved left, so the pelvis did too (it started centred between the soles).
    assert out.robot_state.base[1] > 0.01
    assert out.robot_state.t == pytest.approx(1.0)


def test_messages_validate_against_the_schema(backend) -> None:
    core = RobotCore(backend)
    out = core.tick(command(com_shift(0.01), core.t, seq=0, step=3, walking=True))
    for key, msg in ((ROBOT_STATE_KEY, out.robot_state), (JOINT_STATE_KEY, out.joint_state)):
        assert decode(key, encode(msg)) == msg
    assert isinstance(out.robot_state, RobotState) and isinstance(out.joint_state, JointState)
    assert out.joint_state.names == model.JOINT_NAMES
    rs = out.robot_state
    assert rs.contacts.left and rs.contacts.right and not rs.fallen and rs.cop is not None
    assert rs.left_foot[1] == pytest.approx(LEFT.y, abs=2e-3)
    assert rs.right_foot[1] == pytest.approx(RIGHT.y, abs=2e-3)
    if HAS_STEP:
        assert rs.step == 3
    if "walking" in RobotState.model_fields:
        assert rs.walking is True


def pelvis_frame_soles(q: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Each sole's position and yaw in the upright pelvis frame the whole-body IK solves in."""
    soles = [
        k.leg_fk(np.zeros(3), np.eye(3), q[6 * j : 6 * j + 6], s) for j, s in enumerate(model.SIDES)
    ]
    return [(p, k.yaw_of(r)) for p, r in soles]


@pytest.mark.parametrize("backend_name", ["kinematic", "pybullet"])
def test_watchdog_sets_a_lifted_sole_down_where_it_is_then_stands_on_both(
    walk_commands, backend_name
) -> None:
    qs, first_single = walk_commands
    cut = first_single + 40  # 0.2 s into the swing: the left sole is well off the ground
    b = KinematicBackend() if backend_name == "kinematic" else PyBulletBackend()
    try:
        core = RobotCore(b)
        replay(core, qs, cut)
        assert not (core.obs.contacts.left and core.obs.contacts.right)
        swing_z = core.obs.left_sole[2]
        assert swing_z > 0.01
        swing_at_cut = np.array(core.obs.left_sole[:2])
        outs = [core.tick(None) for _ in range(400)]  # 2 s without a command
    finally:
        b.close()
    assert core.counters.holds == 1 and core.counters.accepted == cut
    last = qs[cut - 1]
    (left_cut, left_yaw), (right_cut, right_yaw) = pelvis_frame_soles(last)
    first = next(i for i, o in enumerate(outs) if o.holding)
    assert abs(first - COMMAND_TIMEOUT_S / 0.005) <= 1  # the timeout, to a tick
    land_ticks = first + round(LAND_S / 0.005)
    # First the lifted (left) sole goes straight down where it is; the support leg stays.
    landed = outs[land_ticks].targets
    (left_down, yaw_down), (right_down, _) = pelvis_frame_soles(landed)
    assert np.array_equal(landed[6:], last[6:])
    assert np.allclose(left_down[:2], left_cut[:2], atol=1e-9) and yaw_down == pytest.approx(
        left_yaw
    )
    assert left_down[2] == pytest.approx(right_down[2], abs=1e-9)
    # Then the COM moves over the midpoint of the soles as they are, and the robot holds that.
    hold = outs[-1].targets
    (left_h, left_yaw_h), (right_h, right_yaw_h) = pelvis_frame_soles(hold)
    assert abs(left_h[2] - right_h[2]) < 5e-4
    assert left_yaw_h - right_yaw_h == pytest.approx(left_yaw - right_yaw, abs=1e-6)
    assert np.linalg.norm((left_h - right_h)[:2]) == pytest.approx(
        np.linalg.norm((left_cut - right_cut)[:2]), abs=1e-6
    )
    com = k.com_in_world(np.zeros(3), np.eye(3), hold)
    assert np.allclose(com[:2], ((left_h + right_h) / 2)[:2], atol=1e-4)
    # ...reached smoothly from the mid-swing command, then held without a change.
    steps = np.diff(np.array([last] + [o.targets for o in outs]), axis=0)
    assert np.max(np.abs(steps)) < 0.02
    settled = land_ticks + round(SETTLE_S / 0.005)
    assert all(np.array_equal(o.targets, hold) for o in outs[settled:])
    for o in outs[-100:]:  # standing: never fallen, both soles down for the last 0.5 s
        assert not o.robot_state.fallen and o.robot_state.holding
        assert o.robot_state.contacts.left and o.robot_state.contacts.right
    final = outs[-1].robot_state
    assert final.left_foot[2] < 2e-3 and final.right_foot[2] < 2e-3
    assert final.base[2] > 0.2 and final.walking is False
    # The swing sole came down close to where it was in the air.
    assert np.linalg.norm(np.array(final.left_foot[:2]) - swing_at_cut) < 0.01


def test_commands_wait_until_the_watchdog_has_stood_the_robot_up() -> None:
    core = RobotCore(KinematicBackend())
    a, b = com_shift(0.02), com_shift(-0.01)
    for i in range(40):
        core.tick(command(a, core.t, seq=i))
    while not core.tick(None).holding:
        pass
    hold_start = core.t
    seq = 40
    while core.t - hold_start < SETTLE_S - 0.01:  # fresh commands, but the robot is still moving
        out = core.tick(command(b, core.t, seq=seq))
        seq += 1
        assert out.holding and out.robot_state.holding and not np.array_equal(out.targets, b)
    assert core.counters.deferred == seq - 40 and core.counters.accepted == 40
    for _ in range(4):  # standing: the next fresh command takes over
        out = core.tick(command(b, core.t, seq=seq))
        seq += 1
    assert np.array_equal(out.targets, b) and not out.robot_state.holding
    assert core.counters.holds == 1


def test_watchdog_after_a_first_command_that_lifts_a_sole_stands_on_both_again() -> None:
    # A first command that lifts the left sole 2 cm: never double support.
    lifted = k.TaskSpaceTarget(
        com=(RIGHT.x, RIGHT.y, model.NOMINAL_COM_HEIGHT),
        pelvis_yaw=0.0,
        left_sole=(LEFT.x, LEFT.y, 0.02, 0.0),
        right_sole=(RIGHT.x, RIGHT.y, 0.0, 0.0),
    )
    q = k.whole_body_ik(lifted)
    core = RobotCore(KinematicBackend())
    for i in range(10):
        core.tick(command(q, core.t, seq=i))
    assert core.obs.left_sole[2] > 0.015
    for _ in range(round((COMMAND_TIMEOUT_S + LAND_S + SETTLE_S) / 0.005) + 2):
        out = core.tick(None)
    standing = k.standing_joint_angles(tuple(LEFT), tuple(RIGHT))
    assert np.allclose(out.targets, standing, atol=1e-9)
    assert out.holding and out.robot_state.contacts.left and out.robot_state.contacts.right


def test_stale_commands_are_never_executed() -> None:
    core = RobotCore(KinematicBackend())
    a, b, c = com_shift(0.01), com_shift(-0.01), com_shift(0.015)
    for i in range(40):
        core.tick(command(a, core.t, seq=i))
    # Stamped more than the timeout ago: dropped, the robot keeps doing what it did.
    out = core.tick(command(b, core.t - 0.15, seq=40))
    assert np.array_equal(out.targets, a) and core.counters.stale == 1
    # A network cut: 1.2 s of nothing (the watchdog stands the robot up), then what was queued
    # during it arrives late.
    cut_start = core.t
    for _ in range(240):
        core.tick(None)
    assert core.counters.holds == 1
    queued = [command(b, cut_start + 0.005 * j, seq=41 + j) for j in range(60)]
    for cmd in queued:
        out = core.tick(cmd)
        assert out.holding and not np.array_equal(out.targets, b)
    assert core.counters.stale == 61
    # Fresh again: executed at once, watchdog released.
    out = core.tick(command(c, core.t, seq=200))
    assert np.array_equal(out.targets, c) and not out.holding
    # Older than the command executing (reordered on the way): stale too.
    out = core.tick(command(b, core.t - 0.05, seq=199))
    assert np.array_equal(out.targets, c) and core.counters.stale == 62
    assert core.counters.accepted == 41


def test_malformed_commands_are_rejected_counted_and_logged_once(caplog) -> None:
    caplog.set_level(logging.INFO, logger="railstep.robot")
    core = RobotCore(KinematicBackend())
    q = com_shift(0.01)
    core.tick(command(q, core.t, seq=0))
    swapped = list(model.JOINT_NAMES)
    swapped[0], swapped[1] = swapped[1], swapped[0]
    caplog.clear()
    out = core.tick(command(q[::-1], core.t, seq=1, names=swapped))
    assert core.counters.rejected == 1 and np.array_equal(out.targets, q)
    lines = [r for r in caplog.records if r.name == "railstep.robot"]
    assert len(lines) == 1 and "rejected" in lines[0].getMessage()
    assert lines[0].levelno == logging.WARNING
    # Bypassing the schema's own checks: 11 positions, a NaN, an unknown joint.
    bad = [
        JointCommand.model_construct(
            t=core.t, names=model.JOINT_NAMES, positions=(0.0,) * 11, seq=2
        ),
        JointCommand.model_construct(
            t=core.t, names=model.JOINT_NAMES, positions=(float("nan"),) * 12, seq=3
        ),
        command(q, core.t, seq=4, names=[*model.JOINT_NAMES[:-1], "tail"]),
    ]
    assert all(check_command(cmd) is not None for cmd in bad)
    for cmd in bad:
        out = core.tick(cmd)
        assert np.array_equal(out.targets, q)
    assert core.counters.rejected == 4 and core.counters.accepted == 1
    # Repeats within a second of robot time are summed up, not logged one by one.
    assert len([r for r in caplog.records if r.name == "railstep.robot"]) == 1
    for _ in range(200):
        core.tick(command(q, core.t, seq=5))
    core.tick(command(q, core.t, seq=6, names=swapped))
    last = [r for r in caplog.records if r.name == "railstep.robot"][-1].getMessage()
    assert "rejected" in last and "3 more" in last
    assert check_command(command(q, 0.0)) is None
    # Stamped on another clock (here: the wall clock's epoch seconds): rejected, not executed,
    # and later commands on the robot's clock still run.
    out = core.tick(command(com_shift(0.0), 1.7e9, seq=7))
    assert core.counters.rejected == 6 and np.array_equal(out.targets, q)
    out = core.tick(command(com_shift(-0.01), core.t, seq=8))
    assert np.array_equal(out.targets, com_shift(-0.01))


def test_custom_initial_stance() -> None:
    left, right = Pose2(0.3, 0.2, 0.5), Pose2(0.34, 0.12, 0.5)
    core = RobotCore(KinematicBackend(), (left, right))
    out = core.tick(None)
    assert out.robot_state.left_foot[:2] == pytest.approx((0.3, 0.2), abs=1e-6)
    assert out.robot_state.right_foot[3] == pytest.approx(0.5, abs=1e-6)
    assert out.robot_state.base[5] == pytest.approx(0.5, abs=1e-6)


def test_non_finite_joint_measurements_never_go_out(backend) -> None:
    """A tick's joint angles and rates are validated where they leave the robot: the JointState
    and the recorder block's RobotTick of a tick measuring a NaN or an infinity raise."""
    out = RobotCore(backend).tick()
    assert robot_tick(out, 0.0).positions == out.joint_state.positions == out.positions
    for field in ("positions", "velocities"):
        for bad in (math.nan, math.inf):
            values = (bad,) + getattr(out, field)[1:]
            broken = dataclasses.replace(out, **{field: values})
            with pytest.raises(ValueError):
                robot_tick(broken, 0.0)
            with pytest.raises(ValueError):
                broken.joint_state  # noqa: B018 (the property validates)


def test_latest_slot_keeps_only_the_newest() -> None:
    slot = LatestSlot()
    assert slot.take() is None
    a, b = command(com_shift(0.0), 0.0, seq=1), command(com_shift(0.0), 0.0, seq=2)
    slot.put("k", a)
    slot.put("k", b)
    assert slot.take() is b and slot.take() is None
    assert (slot.received, slot.superseded) == (2, 1)


def test_pacer() -> None:
    pacer = Pacer(2.0)
    assert pacer.delay(0.0, 100.0) == 0.0  # anchors
    assert pacer.delay(1.0, 100.1) == pytest.approx(0.4)  # 1 s simulated = 0.5 s wall at 2x
    assert pacer.delay(1.2, 100.65) == 0.0  # late by 0.05 s: no wait, still on schedule
    assert pacer.overruns == 0
    assert pacer.delay(1.3, 101.0) == 0.0  # 0.35 s late: schedule restarts from now
    assert pacer.overruns == 1
    assert pacer.delay(1.4, 101.0) == pytest.approx(0.05)
    assert Pacer(0.0).delay(5.0, 0.0) == 0.0
    with pytest.raises(ValueError):
        Pacer(-1.0)


def test_a_fall_is_reported_once(caplog) -> None:
    caplog.set_level(logging.ERROR, logger="railstep.robot")
    core = RobotCore(PyBulletBackend())
    try:
        # Knees straight and hips pitched far forward: it topples.
        q = np.zeros(model.NUM_JOINTS)
        q[[2, 8]] = -1.5
        for i in range(400):
            out = core.tick(command(q, core.t, seq=i))
    finally:
        core.backend.close()
    assert out.robot_state.fallen
    falls = [r for r in caplog.records if "fell" in r.getMessage()]
    assert len(falls) == 1


def test_a_respawned_robot_stands_where_told_on_a_clock_that_goes_on(backend) -> None:
    """Respawned where a killed robot was: standing on those soles, its clock going on from
    the last state's, held by the watchdog (so a pattern generator starts afresh), refusing
    commands that answered the dead robot, and handing over at once to one that answers it."""
    left, right = Pose2(1.2, 0.45, 0.6), Pose2(1.25, 0.35, 0.6)  # soles walked to, world
    core = RobotCore(backend, (left, right), clock_start=42.0, respawn=True)
    assert core.t == pytest.approx(42.0)
    first = core.tick(None)
    assert first.robot_state.t == pytest.approx(42.0 + 0.005)
    assert first.robot_state.holding and not first.robot_state.fallen
    for sole, (x, y, _, yaw) in (
        (left, first.robot_state.left_foot),
        (right, first.robot_state.right_foot),
    ):
        assert (x, y, yaw) == pytest.approx(tuple(sole), abs=2e-3)
    standing = first.targets
    assert not core.offer(command(standing, t=41.99))  # answers the dead robot: stale
    assert core.counters.stale == 1
    assert core.offer(command(standing, t=first.robot_state.t))  # answers this one: at once
    after = core.tick(None)
    assert not after.robot_state.holding and core.counters.deferred == 0
