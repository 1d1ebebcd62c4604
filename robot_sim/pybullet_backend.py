"""The humanoid in PyBullet: 1/600 s physics, joint position servos, measured observations.

Settings that made a robot of this size walk open loop (measured): POSITION_CONTROL with a servo
of 100 1/s (positionGain = 100/s x the physics step: PyBullet's servo asks for a joint velocity
of positionGain x error / step), velocityGain 1.0, force 6 N m, friction 1.0, commands every
5 ms. POSITION_CONTROL ignores the URDF effort and velocity limits, so both are passed
explicitly (the velocity limit once per joint: it stays, and the per-tick command is one
setJointMotorControlArray call, which cannot pass it). Every call passes this backend's own
physicsClientId, so several backends can coexist in one process.

Cost (issue 16): physics is ~80% of the robot's tick, so the step count and the step cost are
the levers. Measured on the walking tests' 16 walks (tests/test_walk_pybullet.py's plans and
tests/test_walk_scenarios.py's scenarios, their pass criteria: no fall, every touchdown within
5 mm and 2 deg step to step) and with standing drift (bench/bench_standing_drift.py):
- Fixed links merged at load (URDF_MERGE_FIXED_LINKS: torso, head and arms into the pelvis,
  each 1 g sole frame link into its foot; 18 links -> 12): 0.79x the step cost standing,
  0.81x walking, worst touchdown 0.88 mm / 0.36 deg (1.03 mm / 0.48 deg before). PyBullet
  then reports the base by its COM, 2 cm above the pelvis origin, and the soles exist only as
  an offset of the feet: `_measure` and `set_base_pose` convert.
- Physics steps of 1/600 s, three per 5 ms tick, at 40 solver iterations (2026-12-17 night;
  four of 1.25 ms at 30 before): 0.86x the physics of four (bench/bench_robot.py). With the
  navigator's answers on robot time (the pattern generator's AnswerWait), which is what made
  the soaks below fall, the hour soak of `railstep up --speed 5` ran at 5.00x without a fall
  on three steps at 30 iterations and on three at 40; but at 30 iterations a walk of the
  walking tests at one tick of command lag (the default) landed 11 mm off its milestone and
  a twelve-tick command freeze in lockstep fell (tests/test_control_link_lag.py); at 40 every
  walking test passes, lag 1 included.
- Physics steps of 1.25 ms, four per 5 ms tick (2026-12-17; five of 1 ms before), with the
  contact ERP as a rate (below): every walk of the walking tests passed (worst 0.99 mm / 0.29
  deg; 1 ms: 0.66 mm / 0.39 deg), the standing drift held at 0.0000 deg/min and mm/min, and
  three 900 s soaks of `railstep up --speed 5` ran without a fall (they fell at 424.6 s and
  394.2 s with PyBullet's per-step ERP). 0.8x the physics of five steps.
- Three steps of 1/600 s (servo rate kept) passed every
  walk of the walking tests (worst 1.21 mm / 0.49 deg), held the standing drift at 0.0000
  deg/min and cost 0.68x per tick, but in `railstep up --speed 5`'s soak (tests/test_soak.py,
  random targets every 2-6 s) the robot fell twice, at 176 s and 226 s of robot time, while
  the same soak on 1 ms steps ran its 900 s without a fall, side by side: too little margin.
  With the same-foot deferral of the walking fix it still fell there, at 300 s: the pelvis
  roll swung wider each step of a diagonal walk (0.05, 0.18, 0.38, then 0.7 rad). The walk,
  not the stack, is the likelier cause: a later soak's targets, replayed in one process at the
  robot times they reached its stack (the soak's timing, not walk_random_targets'), fell there
  too without the roll feedback (at 225 s). The pattern generator's roll feedback took that
  (0 falls in five such replays; bench/bench_tilt.py), but that soak, on it, fell at 302 s
  another way: at a touchdown the whole robot turned 0.1 rad in yaw in 75 ms with both
  feet down, then left the ground; with the pelvis yaw no longer stepping against the soles
  at touchdowns two soaks fell at 550 s and at 20 s, in turns in place, both feet off the
  ground at a touchdown. With the contact ERP as a rate, one soak in three lasted its 900 s
  (falls at 325.7 s and 237.5 s: a turn in place, the feet bouncing off the ground, then a
  pitch swinging +-0.2 rad). Not landed.
  Before the merge, steps of 2 ms (with the servo gain unscaled) made it fall; steps of
  2.5 ms fall even merged (2 of 16 walks), 5 ms (13 of 16).
- Solver iterations: 40 (on three steps, above; 30 on four and five before). With 20 steps of
  1/600 s fell in 4 walks, with 10 even at 1 ms
  (2 walks), with 5 in 7; 20 at 1 ms merged passed but did not cost measurably less walking.
- solverResidualThreshold 1e-3 (the solver stops early): every walk passed, 0.77x standing,
  but no measurable gain walking (0.97-1.02x, within the noise); left at PyBullet's 1e-7.
  deterministicOverlappingPairs cost 1.23x; filtering the collisions of every link but the
  feet against the floor, split impulse off, a larger minimum solver island: no gain (these
  also must not go: a kneeling robot is fallen by its shanks' contact).
- One stepSimulation call per tick: PyBullet's numSubSteps runs a tick's steps in one call
  (fixedTimeStep 5 ms), which spared four calls into the physics server per tick: 0.90x the
  physics CPU of a walk (bench/bench_robot.py), with the same dynamics bit for bit
  (tests/test_robot_pybullet.py compares every observation of a walk). The catch: the server
  turns a motor's force into the impulse it may apply per step with the call's time step (5
  ms), not the substep's (1 ms), so the force limit a command passes is divided by the substep
  count; a step() of a time that is no whole number of ticks takes its remainder in single
  steps (the engine switched back, and the command re-sent with its force unscaled). Contact
  forces come back divided the same way (only the centre of pressure, a ratio, uses them).
The settings before are `LEGACY_SOLVER`; bench/bench_robot.py runs both side by side.

Solver: pyramid friction (cone friction made the standing robot creep in yaw).

Contact and friction-anchor error reduction as rates: PyBullet's contactERP (0.08) and
frictionERP (0.2) are fractions of the penetration and of the anchor's drift removed per physics
step, so a longer step corrects them more slowly per second (0.08 per 1/600 s step is 48/s
instead of 80/s). They are passed as `CONTACT_ERP_RATE` and `FRICTION_ERP_RATE` times the step:
at 1 ms the defaults exactly (tests/test_robot_pybullet.py checks the walk is bit for bit the
same). Measured on the soak's random targets in one process (`RAILSTEP_TILT_S=300 python -m
bench.bench_tilt`: seed 11, pelvis tilt p99.9 over 300 s): three steps of 1/600 s 0.0087 ->
0.0057 rad, four of 1.25 ms 0.0529 -> 0.0046 (five of 1 ms: 0.0031); in `railstep up
--speed 5`'s 900 s soak four steps with the per-step defaults fell at 424.6 s and 394.2 s,
three with the rates still at 325.7 s and 237.5 s (one run in three lasted).

Friction anchors on the feet: Bullet's friction constraints are velocity-only, and the iterative
solver never quite converges on the closed chain of two planted feet and twelve compliant servos,
so a standing robot's feet kept a small tangential velocity every step that nothing pulled back:
with constant joint targets, after a walk to -50 deg the soles turned 0.2-1.1 deg/min and slid
0.7-1.7 mm/min (its sign and size changed with the iteration count: 50 less, 70 more). A
friction anchor keeps each contact point where it touched down and corrects the position error
too (static friction), which held the same robot to < 0.001 deg/min and 0.02 mm/min
(bench/bench_standing_drift.py). PyBullet's spinning friction had no effect on it.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pybullet as p

from planar import Pose2, wrap_angle
from robot_sim import model
from robot_sim.backend import Contacts, MeasuringBackend, Observation, _frozen, is_fallen
from robot_sim.kinematics import solve_whole_body, standing_target
from schemas.rates import JOINT_COMMAND_PERIOD_S

#: Physics step (s): three per 5 ms tick; see the module docstring.
PHYSICS_DT = JOINT_COMMAND_PERIOD_S / 3
#: Servo stiffness (1/s): PyBullet's positionGain is this times the physics step, since its
#: position servo asks for a joint velocity of positionGain * error / step.
SERVO_RATE = 100.0
#: Contact and friction-anchor error reduction per second (1/s): PyBullet's defaults (contactERP
#: 0.08 and frictionERP 0.2, fractions of the error removed per physics step) at 1 ms steps.
#: Passed as these rates times the step, so a longer step corrects penetration and anchor drift
#: as fast per second, not slower; see the module docstring.
CONTACT_ERP_RATE = 80.0
FRICTION_ERP_RATE = 200.0
#: Solver iterations per physics step (PyBullet's default is 50); see the module docstring.
SOLVER_ITERATIONS = 40
#: The solver stops iterating once no constraint row changes by more than this (m/s).
SOLVER_RESIDUAL_THRESHOLD = 1e-7
#: Weld the fixed-joint links (torso, head, arms, soles) into their parents at load.
MERGE_FIXED_LINKS = True
#: Run a tick's physics steps in one stepSimulation call (PyBullet's numSubSteps).
BATCH_STEPS = True
#: The settings before issue 16, for side-by-side benchmarks.
LEGACY_SOLVER = {
    "physics_dt": 0.001,
    "solver_iterations": 30,
    "solver_residual_threshold": 1e-7,
    "merge_fixed_links": False,
    "batch_steps": False,
}
_NO_ROTATION = (0.0, 0.0, 0.0, 1.0)


_Transform = tuple[tuple[float, ...], tuple[float, ...]]  # (position, quaternion x y z w)


def _rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """Vector v rotated by the unit quaternion q (x, y, z, w), in double precision (PyBullet's
    multiplyTransforms rounds to float32: 3e-8 m)."""
    qx, qy, qz, qw = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u the vector part of q
    tx, ty, tz = 2.0 * (qy * vz - qz * vy), 2.0 * (qz * vx - qx * vz), 2.0 * (qx * vy - qy * vx)
    return (
        vx + qw * tx + (qy * tz - qz * ty),
        vy + qw * ty + (qz * tx - qx * tz),
        vz + qw * tz + (qx * ty - qy * tx),
    )


def _quat_mul(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float, float]:
    """Hamilton product a b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _compose(a: _Transform, b: _Transform) -> _Transform:
    """The transform a b (b expressed in a's frame, then a), each (position, quaternion)."""
    (px, py, pz), qa = a
    ox, oy, oz = _rotate(qa, b[0])
    return (px + ox, py + oy, pz + oz), _quat_mul(qa, b[1])


def _inverse(a: _Transform) -> _Transform:
    """The inverse of a rigid transform (position, unit quaternion)."""
    qx, qy, qz, qw = a[1]
    conj = (-qx, -qy, -qz, qw)
    x, y, z = _rotate(conj, a[0])
    return (-x, -y, -z), conj


@contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """File descriptor 1 on /dev/null meanwhile (PyBullet's C code prints there)."""
    sys.stdout.flush()
    libc = ctypes.CDLL(None)
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


def _yaw_of_quat(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _quat_of_rot(r: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) quaternion of a rotation matrix (Shepperd's method, w >= 0 branch first)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2
        return ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4)
    i = int(np.argmax([r[0, 0], r[1, 1], r[2, 2]]))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2
    q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
    q[i] = s / 4
    q[j] = (r[j, i] + r[i, j]) / s
    q[k] = (r[k, i] + r[i, k]) / s
    return (q[0], q[1], q[2], q[3])


class PyBulletBackend(MeasuringBackend):
    """PyBullet simulation of the humanoid on a flat floor. DIRECT unless gui=True.

    For tests and tools: `client` (physicsClientId), `robot_id`, `plane_id`, `joint_indices`
    (PyBullet joint index of each of `model.JOINT_NAMES`), `foot_links` (left, right). `t` is
    simulated time (s) since the last reset. friction_anchor: positional friction correction at
    the feet's contacts (True; False lets a standing robot creep, for comparison).
    solver_iterations, solver_residual_threshold (the solver stops early once every constraint
    row changes by less than this, m/s) and merge_fixed_links (the torso, head, arms and sole
    frames welded into their parent links) are the cost levers of the module docstring; their
    defaults are the measured choice, `LEGACY_SOLVER` today's-before settings for comparison.
    """

    name = "pybullet"

    def __init__(
        self,
        gui: bool = False,
        physics_dt: float = PHYSICS_DT,
        position_gain: float | None = None,
        velocity_gain: float = 1.0,
        force: float = model.JOINT_EFFORT,
        max_velocity: float = model.JOINT_VELOCITY,
        friction: float = 1.0,
        settle_time: float = 0.5,
        solver_iterations: int = SOLVER_ITERATIONS,
        solver_residual_threshold: float = SOLVER_RESIDUAL_THRESHOLD,
        merge_fixed_links: bool = MERGE_FIXED_LINKS,
        batch_steps: bool = BATCH_STEPS,
        friction_anchor: bool = True,
        contact_erp_rate: float = CONTACT_ERP_RATE,
        friction_erp_rate: float = FRICTION_ERP_RATE,
        urdf_path: Path = model.URDF_PATH,
    ) -> None:
        if position_gain is None:
            position_gain = SERVO_RATE * physics_dt
        self.physics_dt = physics_dt
        self.position_gain = position_gain
        self.velocity_gain = velocity_gain
        self.force = force
        self.max_velocity = max_velocity
        self.settle_time = settle_time
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        cid = self.client
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, -model.GRAVITY, physicsClientId=cid)
        p.setTimeStep(physics_dt, physicsClientId=cid)
        # Cone friction made the standing robot creep in yaw (~0.01 rad in 10 s, measured); the
        # pyramid approximation holds it to ~2e-4 rad at the same cost.
        p.setPhysicsEngineParameter(
            enableConeFriction=0,
            numSolverIterations=solver_iterations,
            solverResidualThreshold=solver_residual_threshold,
            # Fractions per step (80/s x 1 ms is 0.08 exactly, PyBullet's default).
            contactERP=contact_erp_rate * physics_dt,
            frictionERP=friction_erp_rate * physics_dt,
            physicsClientId=cid,
        )
        plane_shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        self.plane_id = p.createMultiBody(0.0, plane_shape, physicsClientId=cid)
        p.changeDynamics(self.plane_id, -1, lateralFriction=friction, physicsClientId=cid)
        # Inertias from the file: otherwise PyBullet recomputes them from the collision shapes.
        flags = p.URDF_USE_INERTIA_FROM_FILE
        if merge_fixed_links:
            flags |= p.URDF_MERGE_FIXED_LINKS
        with _c_stdout_silenced():  # the merge prints a line per merged link on stdout
            self.robot_id = p.loadURDF(
                str(urdf_path), basePosition=(0.0, 0.0, 0.3), flags=flags, physicsClientId=cid
            )
        index = {}
        link_index = {}
        for i in range(p.getNumJoints(self.robot_id, physicsClientId=cid)):
            info = p.getJointInfo(self.robot_id, i, physicsClientId=cid)
            index[info[1].decode()] = i
            link_index[info[12].decode()] = i
        self.joint_indices = [index[n] for n in model.JOINT_NAMES]
        self.foot_links = [link_index[model.foot_link_name(s)] for s in model.SIDES]
        # The sole frame rides on the foot link (a fixed joint without rotation): measured as
        # the foot's URDF frame times this offset, whether or not the sole link was merged.
        self._sole_in_foot = [model.leg_joint_xyz(s)[6] for s in model.SIDES]
        # PyBullet reports and resets the base by its inertial frame; a merged base has its COM
        # above the pelvis origin, so the pelvis frame is that frame times this transform.
        info = p.getDynamicsInfo(self.robot_id, -1, physicsClientId=cid)
        self._inertial_in_base: _Transform = (tuple(info[3]), tuple(info[4]))
        self._base_in_inertial = _inverse(self._inertial_in_base)
        self._base_offset = self._inertial_in_base != ((0.0, 0.0, 0.0), _NO_ROTATION)
        # friction_anchor False only to measure the creep it prevents (see the module docstring).
        for link in self.foot_links:
            p.changeDynamics(
                self.robot_id,
                link,
                lateralFriction=friction,
                frictionAnchor=int(friction_anchor),
                physicsClientId=cid,
            )
        # The default velocity motors would fight the position servos: switch them off.
        p.setJointMotorControlArray(
            self.robot_id,
            self.joint_indices,
            p.VELOCITY_CONTROL,
            forces=[0.0] * model.NUM_JOINTS,
            physicsClientId=cid,
        )
        # POSITION_CONTROL ignores the URDF velocity limit; setJointMotorControlArray cannot
        # pass one, but a maxVelocity given once per joint stays until set again, so each joint
        # gets it here and every later command is one array call (tests/test_robot_pybullet.py
        # checks the limit holds).
        for j in self.joint_indices:
            p.setJointMotorControl2(
                self.robot_id,
                j,
                p.POSITION_CONTROL,
                targetPosition=0.0,
                positionGain=position_gain,
                velocityGain=velocity_gain,
                force=force,
                maxVelocity=max_velocity,
                physicsClientId=cid,
            )
        self._position_gains = [float(position_gain)] * model.NUM_JOINTS
        self._velocity_gains = [float(velocity_gain)] * model.NUM_JOINTS
        self._forces = [float(force)] * model.NUM_JOINTS
        self.t = 0.0
        self._targets = np.zeros(model.NUM_JOINTS)
        # Physics steps per stepSimulation call (`batch`): a tick's worth when batching, if the
        # server's substep (the call's time step / batch) is physics_dt exactly and Bullet's
        # accumulator then counts exactly `batch` substeps in each call; else 1.
        batch = max(1, round(JOINT_COMMAND_PERIOD_S / physics_dt))
        call_dt = batch * physics_dt
        exact = call_dt / batch == physics_dt and int(call_dt / physics_dt) == batch
        self.batch = batch if batch_steps and exact else 1
        self._substeps = 1  # the engine's setting now
        self._call_forces = self._forces  # force limits (N m) as sent for `_substeps` per call

    # --- interface --------------------------------------------------------------------------

    def reset(self, left_sole: Pose2, right_sole: Pose2) -> Observation:
        """Stand at the walking COM height above the soles' midpoint, settle, restart t at 0."""
        cid = self.client
        sol = solve_whole_body(standing_target(tuple(left_sole), tuple(right_sole)))
        self.set_base_pose(sol.pelvis_pos.tolist(), _quat_of_rot(sol.pelvis_rot))
        p.resetBaseVelocity(self.robot_id, [0.0] * 3, [0.0] * 3, physicsClientId=cid)
        for j, angle in zip(self.joint_indices, sol.q, strict=True):
            p.resetJointState(self.robot_id, j, float(angle), 0.0, physicsClientId=cid)
        self._command(sol.q)
        self._advance(round(self.settle_time / self.physics_dt))
        self.t = 0.0
        return self._observe()

    def step(self, joint_targets: np.ndarray, dt: float = JOINT_COMMAND_PERIOD_S) -> Observation:
        """Hold the 12 position targets (rad) for dt (s), in physics steps of `physics_dt`."""
        n = max(1, round(dt / self.physics_dt))
        self._command(joint_targets)
        self._advance(n)
        self.t += n * self.physics_dt
        return self._observe()

    def set_base_pose(
        self, position: Sequence[float], quaternion: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
    ) -> None:
        """Teleport the pelvis frame to `position` (m, world) and `quaternion` (x, y, z, w)."""
        pos, orn = tuple(position), tuple(quaternion)
        if self._base_offset:
            pos, orn = _compose((pos, orn), self._inertial_in_base)
        p.resetBasePositionAndOrientation(self.robot_id, pos, orn, physicsClientId=self.client)

    def close(self) -> None:
        """Disconnect from the PyBullet server."""
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> PyBulletBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- internals --------------------------------------------------------------------------

    def _advance(self, n: int) -> None:
        """Simulate n physics steps of physics_dt under the current command: whole batches in
        one call each, the rest one by one."""
        cid = self.client
        batches, rest = divmod(n, self.batch)
        for substeps, calls in ((self.batch, batches), (1, rest)):
            if calls:
                self._use_substeps(substeps)
                for _ in range(calls):
                    p.stepSimulation(physicsClientId=cid)

    def _use_substeps(self, substeps: int) -> None:
        """Make each stepSimulation call run `substeps` steps of physics_dt, and re-send the
        command: its force limit becomes an impulse per step with the call's time step."""
        if substeps == self._substeps:
            return
        p.setPhysicsEngineParameter(
            fixedTimeStep=substeps * self.physics_dt,
            numSubSteps=substeps if substeps > 1 else 0,
            physicsClientId=self.client,
        )
        self._substeps = substeps
        self._call_forces = [f / substeps for f in self._forces]
        self._send_command()

    def _command(self, joint_targets: np.ndarray) -> None:
        targets = np.asarray(joint_targets, dtype=float)
        if targets.shape != (model.NUM_JOINTS,):
            raise ValueError(f"expected {model.NUM_JOINTS} joint targets, got {targets.shape}")
        self._targets = targets.copy()
        self._send_command()

    def _send_command(self) -> None:
        """The position servos on `_targets`, their force limits scaled for `_substeps`."""
        p.setJointMotorControlArray(
            self.robot_id,
            self.joint_indices,
            p.POSITION_CONTROL,
            targetPositions=self._targets.tolist(),
            positionGains=self._position_gains,
            velocityGains=self._velocity_gains,
            forces=self._call_forces,
            physicsClientId=self.client,
        )

    def _measure(self) -> Observation:
        cid, rid = self.client, self.robot_id
        pos, quat = p.getBasePositionAndOrientation(rid, physicsClientId=cid)
        if self._base_offset:
            pos, quat = _compose((pos, quat), self._base_in_inertial)
        roll, pitch, yaw = p.getEulerFromQuaternion(quat, physicsClientId=cid)
        base = (pos[0], pos[1], pos[2], wrap_angle(roll), pitch, wrap_angle(yaw))
        states = p.getJointStates(rid, self.joint_indices, physicsClientId=cid)
        # Forward kinematics of the joint states now: without it PyBullet answers with the
        # collision shapes' transforms, which differ by ~2e-5 m after a step.
        feet = p.getLinkStates(
            rid, self.foot_links, computeForwardKinematics=1, physicsClientId=cid
        )
        soles = []
        for ls, offset in zip(feet, self._sole_in_foot, strict=True):
            # ls[4], ls[5]: the foot's URDF link frame (not its COM).
            ox, oy, oz = _rotate(ls[5], offset)
            x, y, z = ls[4][0] + ox, ls[4][1] + oy, ls[4][2] + oz
            soles.append((x, y, z, wrap_angle(_yaw_of_quat(*ls[5]))))
        left_link, right_link = self.foot_links
        in_contact = [False, False]
        non_foot = False
        fsum = fx = fy = 0.0
        for c in p.getContactPoints(bodyA=rid, bodyB=self.plane_id, physicsClientId=cid):
            link, point, fn = c[3], c[6], c[9]
            if link == left_link:
                in_contact[0] = True
            elif link == right_link:
                in_contact[1] = True
            else:
                non_foot = True
            if fn > 0.0:
                fsum += fn
                fx += fn * point[0]
                fy += fn * point[1]
        # fn is the contact impulse over the call's time step: a fifth of the force when batched;
        # the centre of pressure, a ratio of them, does not care.
        cop = (fx / fsum, fy / fsum) if fsum > 0.0 else None
        return Observation(
            t=self.t,
            base=base,
            left_sole=soles[0],
            right_sole=soles[1],
            contacts=Contacts(*in_contact),
            cop=cop,
            q=_frozen([s[0] for s in states]),
            dq=_frozen([s[1] for s in states]),
            fallen=is_fallen(base, non_foot),
        )
