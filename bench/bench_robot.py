"""Robot figures: PyBullet physics rate at 1 ms, backend step cost, whole-body IK time per call.

Run from the repository root: ``.venv/bin/python -m bench.bench_robot``. Wall-clock figures on a
shared machine: run it on an idle one for numbers to compare.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pybullet as p

from planar import Pose2, mean_yaw
from robot_sim import kinematics as k
from robot_sim import model
from robot_sim.kinematic_backend import KinematicBackend
from robot_sim.pybullet_backend import PyBulletBackend
from schemas.rates import JOINT_COMMAND_PERIOD_S

LEFT = Pose2(0.0, model.HIP_Y_OFFSET, 0.0)
RIGHT = Pose2(0.0, -model.HIP_Y_OFFSET, 0.0)


def _percentiles(samples: list[float]) -> tuple[float, float]:
    ordered = sorted(samples)
    return statistics.median(ordered), ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]


def bench_physics(n_steps: int = 5000, solver_iterations: int = 30) -> None:
    sim = PyBulletBackend(solver_iterations=solver_iterations)
    try:
        obs = sim.reset(LEFT, RIGHT)
        start = time.perf_counter()
        for _ in range(n_steps):
            p.stepSimulation(physicsClientId=sim.client)
        raw = n_steps / (time.perf_counter() - start)
        q = np.array(obs.q)
        n_ticks = n_steps // 5
        start = time.perf_counter()
        for _ in range(n_ticks):
            sim.step(q)
        wall = time.perf_counter() - start
    finally:
        sim.close()
    print(
        f"pybullet ({solver_iterations} solver iterations, standing, 8 contacts): "
        f"{raw:,.0f} physics steps/s at 1 ms = {raw / 1000:.1f}x real time; "
        f"backend.step(dt=5 ms) {wall / n_ticks * 1e6:.0f} us"
        f" = {n_ticks * JOINT_COMMAND_PERIOD_S / wall:.1f}x real time"
    )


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


def main() -> None:
    bench_physics(solver_iterations=30)
    bench_physics(solver_iterations=50)
    bench_ik()
    bench_kinematic()


if __name__ == "__main__":
    main()
