"""Robot figures: the robot's tick before issue 16 and now, broken down; message build cost;
whole-body IK time per call; the kinematic backend's step. With --sweep instead: each solver
setting of SWEEP on the walking tests' 16 walks (falls, touchdown accuracy, step cost), the
table behind robot_sim/pybullet_backend.py's choice.

Run from the repository root: ``.venv/bin/python -m bench.bench_robot``. Wall-clock figures on a
shared machine: run it on an idle one for numbers to compare.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from typing import Any

import numpy as np
import pybullet as p

from planar import Pose2, mean_yaw
from robot_sim import kinematics as k
from robot_sim import model
from robot_sim.kinematic_backend import KinematicBackend
from robot_sim.pybullet_backend import LEGACY_SOLVER, PyBulletBackend
from schemas.rates import JOINT_COMMAND_PERIOD_S
from services.robot.core import RobotCore
from services.robot.messages import joint_command_message, joint_state_message, robot_state_message
from services.simulation import plans
from services.simulation.walk import footstep_source, walk

LEFT = Pose2(0.0, model.HIP_Y_OFFSET, 0.0)
RIGHT = Pose2(0.0, -model.HIP_Y_OFFSET, 0.0)


def _percentiles(samples: list[float]) -> tuple[float, float]:
    ordered = sorted(samples)
    return statistics.median(ordered), ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]


class _PerJointCommand(PyBulletBackend):
    """The command path before issue 16: twelve setJointMotorControl2 calls per tick."""

    def _command(self, joint_targets: np.ndarray) -> None:
        targets = np.asarray(joint_targets, dtype=float)
        self._targets = targets.copy()
        for j, target in zip(self.joint_indices, targets.tolist(), strict=True):
            p.setJointMotorControl2(
                self.robot_id,
                j,
                p.POSITION_CONTROL,
                targetPosition=target,
                positionGain=self.position_gain,
                velocityGain=self.velocity_gain,
                force=self.force,
                maxVelocity=self.max_velocity,
                physicsClientId=self.client,
            )


class _TimedCore:
    """A RobotCore on one backend, each part of its tick timed (s of this thread's CPU, summed
    over ticks: CPU time, so that other processes taking the cores do not count)."""

    PARTS = ("physics", "measure", "command", "messages", "rest")

    def __init__(self, backend: PyBulletBackend, joint_state_per_tick: bool = False) -> None:
        self.backend = backend
        self.core = RobotCore(backend)
        self.spent = dict.fromkeys(self.PARTS, 0.0)
        self.ticks = 0
        self.fallen = False
        for name, part in (("_measure", "measure"), ("_command", "command")):
            setattr(backend, name, self._timed(getattr(backend, name), part))
        messages = self.core._robot_state
        if joint_state_per_tick:  # as before: a JointState validated every tick

            def messages():  # type: ignore[no-untyped-def]
                joint_state_message(self.core.obs)
                return robot_state()

            robot_state = self.core._robot_state
        self.core._robot_state = self._timed(messages, "messages")  # type: ignore[method-assign]
        self._step = backend.step
        backend.step = self._timed_step  # type: ignore[method-assign]

    def _timed(self, fn, part: str):  # type: ignore[no-untyped-def]
        def timed(*args):  # type: ignore[no-untyped-def]
            t0 = time.thread_time()
            out = fn(*args)
            self.spent[part] += time.thread_time() - t0
            return out

        return timed

    def _timed_step(self, targets, dt=JOINT_COMMAND_PERIOD_S):  # type: ignore[no-untyped-def]
        before = self.spent["measure"] + self.spent["command"]
        t0 = time.thread_time()
        obs = self._step(targets, dt)
        inner = self.spent["measure"] + self.spent["command"] - before
        self.spent["physics"] += time.thread_time() - t0 - inner
        return obs

    def run(self, commands: list[np.ndarray], seq0: int) -> None:
        """One tick per joint-target vector, each a fresh command stamped on robot time."""
        for i, q in enumerate(commands):
            cmd = joint_command_message(self.core.t, q, seq0 + i)
            t0 = time.thread_time()
            parts = sum(self.spent.values())
            result = self.core.tick(cmd)
            self.spent["rest"] += time.thread_time() - t0 - (sum(self.spent.values()) - parts)
            self.ticks += 1
            self.fallen |= result.robot_state.fallen

    def per_tick_us(self) -> dict[str, float]:
        """Microseconds per tick, by part and in total."""
        out = {k: v / max(1, self.ticks) * 1e6 for k, v in self.spent.items()}
        out["total"] = sum(out.values())
        return out


def _walk_targets(steps: int = 8) -> list[np.ndarray]:
    """The joint targets of a straight walk (kinematic backend: exact and cheap)."""
    start = plans.canonical(Pose2(0.0, 0.0, 0.0))
    result = walk(
        KinematicBackend(), footstep_source(plans.straight(start, steps, 0.05)), start=start
    )
    return [r.q_cmd for r in result.records]


def _run_interleaved(cores: dict[str, _TimedCore], targets: list[np.ndarray], chunk: int) -> None:
    """Run `targets` on every core, `chunk` ticks at a time in turn (so all see the same machine
    load), then close their backends."""
    try:
        for start in range(0, len(targets), chunk):
            for timed in cores.values():
                timed.run(targets[start : start + chunk], start)
    finally:
        for timed in cores.values():
            timed.backend.close()


def bench_robot_tick(chunk: int = 50) -> None:
    """RobotCore ticks of a walk on the settings before issue 16, on five physics calls per tick
    with a JointState per tick (as before the last two changes) and on today's, interleaved in
    chunks so all see the same machine load: the tick's CPU broken down, physics (the
    stepSimulation calls) and Python (state reads and Observation: measure; motor command;
    messages; the core's own: rest) apart."""
    targets = _walk_targets()
    cores = {
        "before issue 16 (18 links, per-joint commands, JointState per tick)": _TimedCore(
            _PerJointCommand(**LEGACY_SOLVER), joint_state_per_tick=True
        ),
        "five physics calls per tick, JointState per tick": _TimedCore(
            PyBulletBackend(batch_steps=False), joint_state_per_tick=True
        ),
        "now (defaults: one call per tick)": _TimedCore(PyBulletBackend()),
    }
    load = os.getloadavg()[0]
    _run_interleaved(cores, targets, chunk)
    rates = {}
    print(
        f"robot tick of a {len(targets)}-tick walk (RobotCore + PyBullet, in-process, no zenoh), "
        f"CPU us per tick; load average {load:.2f} -> {os.getloadavg()[0]:.2f} on "
        f"{os.cpu_count()} cores:"
    )
    for name, timed in cores.items():
        us = timed.per_tick_us()
        rates[name] = 1e6 / us["total"]
        python = us["total"] - us["physics"]
        parts = ", ".join(f"{k} {us[k]:.0f}" for k in _TimedCore.PARTS[1:])
        print(
            f"  {name}: {us['total']:.0f} us = physics {us['physics']:.0f} + Python {python:.0f} "
            f"({parts}) = {rates[name] * JOINT_COMMAND_PERIOD_S:.1f}x real time alone; "
            f"fell: {timed.fallen}"
        )
    before, five, now = rates.values()
    print(
        f"  robot alone: {now / before:.2f}x the ticks/s of before issue 16, "
        f"{now / five:.2f}x those of five calls"
    )


PHYSICS_STEPS: dict[str, dict[str, Any]] = {
    "now: three steps of 1/600 s, 40 iterations": {},
    "four of 1.25 ms, 30 iterations (before)": {
        "physics_dt": JOINT_COMMAND_PERIOD_S / 4,
        "solver_iterations": 30,
    },
    "five of 1 ms, 30 iterations": {"physics_dt": 0.001, "solver_iterations": 30},
    "three of 1/600 s, 30 iterations": {"solver_iterations": 30},
}


def bench_physics_steps(chunk: int = 50) -> None:
    """The physics of a walk's ticks (stepSimulation CPU per tick) on each setting of
    PHYSICS_STEPS, interleaved in chunks in one process: what fewer, longer steps save.
    Bullet's solver stops before its iteration count once its residual is below the
    threshold, so a step's cost is not fixed per iteration."""
    targets = _walk_targets()
    cores = {name: _TimedCore(PyBulletBackend(**opts)) for name, opts in PHYSICS_STEPS.items()}
    load = os.getloadavg()[0]
    _run_interleaved(cores, targets, chunk)
    physics = {name: timed.per_tick_us()["physics"] for name, timed in cores.items()}
    now = physics[next(iter(physics))]
    print(f"physics per tick of a {len(targets)}-tick walk, by step setting (load {load:.2f}):")
    for name, us in physics.items():
        print(f"  {name}: {us:.0f} us ({us / now:.2f}x now); fell: {cores[name].fallen}")


def bench_messages(n: int = 3000) -> None:
    """Build cost of the two state messages (us each)."""
    obs = KinematicBackend().reset(LEFT, RIGHT)
    for name, build in (("RobotState", robot_state_message), ("JointState", joint_state_message)):
        t0 = time.perf_counter()
        for _ in range(n):
            build(obs)
        print(f"{name} from an observation: {(time.perf_counter() - t0) / n * 1e6:.1f} us")


def _targets(n: int, seed: int = 0) -> list[k.TaskSpaceTarget]:
    """Targets like a walk's: left sole inside the landing area, COM between the soles."""
    rng = np.random.default_rng(seed)
    area = model.robot_landing_area()
    out = []
    for _ in range(n):
        x, y, th = (rng.uniform(*area[key]) for key in ("x", "y", "theta"))
        frac = rng.uniform(0.3, 0.7)
        lift = rng.uniform(0.0, 0.03)
        out.append(
            k.TaskSpaceTarget(
                com=(frac * x, frac * y, model.NOMINAL_COM_HEIGHT),
                pelvis_yaw=mean_yaw(th, 0.0),
                left_sole=(x, y, lift, th),
                right_sole=(0.0, 0.0, 0.0, 0.0),
            )
        )
    return out


def bench_ik(n: int = 2000) -> None:
    targets = _targets(n)
    cold, iters = [], []
    for target in targets:
        start = time.perf_counter()
        sol = k.solve_whole_body(target)
        cold.append(time.perf_counter() - start)
        iters.append(sol.iterations)
    med, p99 = _percentiles(cold)
    print(
        f"whole_body_ik, cold start (random walking-like targets, tol 1e-7 m): "
        f"median {med * 1e6:.0f} us, p99 {p99 * 1e6:.0f} us, "
        f"{statistics.mean(iters):.1f} evaluations on average"
    )
    # Warm start as in a 5 ms loop: consecutive targets of a slow COM motion, previous pelvis.
    warm, pelvis = [], None
    for i in range(n):
        s = 0.5 - 0.5 * math.cos(2 * math.pi * i / 400)
        target = k.TaskSpaceTarget(
            com=(0.0, 0.03 * s, model.NOMINAL_COM_HEIGHT),
            pelvis_yaw=0.0,
            left_sole=(0.0, model.HIP_Y_OFFSET, 0.0, 0.0),
            right_sole=(0.0, -model.HIP_Y_OFFSET, 0.0, 0.0),
        )
        start = time.perf_counter()
        sol = k.solve_whole_body(target, pelvis_guess=pelvis, tol=1e-4)
        warm.append(time.perf_counter() - start)
        pelvis = sol.pelvis_pos
    med, p99 = _percentiles(warm)
    print(
        f"whole_body_ik, warm start (previous pelvis, tol 0.1 mm): "
        f"median {med * 1e6:.0f} us, p99 {p99 * 1e6:.0f} us"
    )
    eye = np.eye(3)
    sole = np.array([0.02, model.HIP_Y_OFFSET, 0.0])
    pelvis_pos = np.array([0.0, 0.0, model.NOMINAL_COM_HEIGHT - model.COM_ABOVE_PELVIS_WALKING])
    times = []
    for _ in range(n):
        start = time.perf_counter()
        k.leg_ik(pelvis_pos, eye, sole, eye, "left")
        times.append(time.perf_counter() - start)
    med, p99 = _percentiles(times)
    print(f"leg_ik (NumPy API): median {med * 1e6:.1f} us, p99 {p99 * 1e6:.1f} us")


def bench_kinematic(n: int = 2000) -> None:
    kin = KinematicBackend()
    q = np.array(kin.reset(LEFT, RIGHT).q)
    start = time.perf_counter()
    for _ in range(n):
        kin.step(q)
    print(f"kinematic backend step: {(time.perf_counter() - start) / n * 1e6:.0f} us")


#: The solver settings of the module docstring of robot_sim/pybullet_backend.py, for `--sweep`.
SWEEP: dict[str, dict[str, Any]] = {
    "before (LEGACY_SOLVER)": dict(LEGACY_SOLVER),
    "merged links, 1 ms": {"physics_dt": 0.001, "solver_iterations": 30},
    "merged, 1 ms, 20 iterations": {"physics_dt": 0.001, "solver_iterations": 20},
    "merged, 1 ms, 10 iterations": {"physics_dt": 0.001, "solver_iterations": 10},
    "four of 1.25 ms, 30 iterations (before)": {
        "physics_dt": JOINT_COMMAND_PERIOD_S / 4,
        "solver_iterations": 30,
    },
    "now (defaults: three of 1/600 s, 40 iterations)": {},
    "three of 1/600 s, 30 iterations": {"solver_iterations": 30},
    "now, 20 iterations": {"solver_iterations": 20},
    "now, residual 1e-3": {"solver_residual_threshold": 1e-3},
    "merged, 2.5 ms steps": {"physics_dt": 0.0025, "solver_iterations": 30},
}


def walk_accuracy(options: dict[str, Any]) -> str:
    """The walking tests' 16 walks on PyBulletBackend(**options): falls, failed walks (their
    pass criteria), worst touchdown error step to step, and the backend step time."""
    from services.simulation.run import simulate
    from tests.test_walk_pybullet import PLANS, START, check_walk
    from tests.test_walk_scenarios import WALKS

    falls, failed, worst_mm, worst_deg, step_s, ticks = 0, [], 0.0, 0.0, 0.0, 0
    for name, steps in PLANS.items():
        backend = _StepTimer(PyBulletBackend(**options))
        try:
            result = walk(backend, footstep_source(steps), start=START, max_time=40.0)
        finally:
            backend.close()
        step_s, ticks = step_s + backend.step_s, ticks + backend.ticks
        falls += result.fallen
        worst_mm = max([worst_mm] + [td.position_error * 1e3 for td in result.touchdowns])
        worst_deg = max([worst_deg] + [abs(math.degrees(td.error[2])) for td in result.touchdowns])
        try:
            check_walk(result, steps)
        except AssertionError:
            failed.append(name)
    for name, scenario in WALKS.items():
        backend = _StepTimer(PyBulletBackend(**options))
        try:
            s = simulate(scenario, backend)
        finally:
            backend.close()
        step_s, ticks = step_s + backend.step_s, ticks + backend.ticks
        falls += s["falls"]
        worst_mm = max(worst_mm, s["touchdown_error_step_mm"])
        worst_deg = max(worst_deg, s["touchdown_error_step_deg"])
        if not (s["falls"] == 0 and s["ticks_without_contact"] == 0
                and s["touchdown_error_step_mm"] <= 5 and s["touchdown_error_step_deg"] <= 2
                and s["final_stance_error_mm"] <= 15):  # fmt: skip
            failed.append(name)
    step_us = step_s / max(1, ticks) * 1e6
    return (
        f"{falls} falls, {len(failed)} of 16 walks failing {failed or ''}, worst touchdown "
        f"{worst_mm:.2f} mm / {worst_deg:.2f} deg, backend step {step_us:.0f} us"
    )


class _StepTimer:
    """A backend whose `step` wall time is summed (s) and counted."""

    def __init__(self, inner: PyBulletBackend) -> None:
        self.inner, self.step_s, self.ticks = inner, 0.0, 0

    def reset(self, left_sole: Pose2, right_sole: Pose2):  # type: ignore[no-untyped-def]
        return self.inner.reset(left_sole, right_sole)

    def step(self, joint_targets, dt=JOINT_COMMAND_PERIOD_S):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        obs = self.inner.step(joint_targets, dt)
        self.step_s, self.ticks = self.step_s + time.perf_counter() - t0, self.ticks + 1
        return obs

    def observation(self):  # type: ignore[no-untyped-def]
        return self.inner.observation()

    def close(self) -> None:
        self.inner.close()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_robot", description=__doc__)
    ap.add_argument(
        "--sweep",
        action="store_true",
        help="instead: the walking tests' 16 walks on each solver setting of SWEEP (~2 min each)",
    )
    args = ap.parse_args(argv if argv is not None else [])
    if args.sweep:
        for name, options in SWEEP.items():
            print(f"{name}: {walk_accuracy(options)}", flush=True)
        return
    bench_robot_tick()
    bench_physics_steps()
    bench_messages()
    bench_ik()
    bench_kinematic()


if __name__ == "__main__":
    main(sys.argv[1:])
