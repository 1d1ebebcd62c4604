"""Pattern generator benchmark: time per 5 ms tick, and the real-time factor of a PyBullet walk.

Run: .venv/bin/python bench/bench_pattern.py [--steps 20] [--stride 0.05]
Goals: pattern generator + IK p99 <= 0.5 ms per tick; 20-step PyBullet walk >= 5x real time.

Issue 16, old code path against new in one run: the pattern generator node's CPU per 5 ms tick
(`PatternGeneratorNode.on_robot_state`, the service's whole tick core: pattern, IK, messages)
on the same walk, once with the code of a baseline commit (extracted into a temporary
directory, run in its own interpreter) and once with this tree's, alternately, three times
each; printed with the load average, the ratio, and how far the two walks' joint commands
differ. RAILSTEP_PG_BASELINE (a commit, default 2527022: before the issue 16 work on the
pattern generator) chooses the old path.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from planar import Pose2  # noqa: E402
from robot_sim.kinematic_backend import KinematicBackend  # noqa: E402
from schemas.rates import JOINT_COMMAND_PERIOD_S  # noqa: E402
from services.pattern_generator.acceptance import MIN_STEP, StepAcceptance  # noqa: E402
from services.pattern_generator.commander import (  # noqa: E402
    PELVIS_GAIN,
    JointCommander,
    default_config,
)
from services.pattern_generator.config import PatternSample  # noqa: E402
from services.pattern_generator.generator import PatternGenerator  # noqa: E402
from services.simulation import plans  # noqa: E402
from services.simulation.walk import footstep_source, measured_stance, walk  # noqa: E402


def _percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(math.ceil(q * len(s))) - 1)]


def drive(steps: int, stride: float, on_tick=None) -> list[tuple[PatternSample, np.ndarray]]:  # type: ignore[no-untyped-def]
    """A straight walk as `walk()` runs it, on the kinematic backend (exact, no dynamics): the
    measured soles close the loop, steps go through StepAcceptance at each milestone request,
    the commander has its pelvis feedback. Returns every tick's sample and joint targets.

    on_tick(seconds in PatternGenerator.tick, seconds in the commander) per tick, for timing.
    """
    start = plans.canonical(Pose2(0.0, 0.0, 0.0))
    footsteps = iter(plans.straight(start, steps, stride))
    backend = KinematicBackend()
    obs = backend.reset(Pose2(*start.left), Pose2(*start.right))
    pg = PatternGenerator(measured_stance(obs), default_config())
    commander = JointCommander(pelvis_gain=PELVIS_GAIN)
    accept = StepAcceptance(MIN_STEP)
    out = []
    for _ in range((steps + 3) * pg.config.n_step):
        measured = measured_stance(obs)
        t0 = time.perf_counter()
        sample = pg.tick(measured)
        if sample.wants_milestone:
            accept.offer(pg, next(footsteps, None))
        t1 = time.perf_counter()
        q = commander(sample, obs.base)
        t2 = time.perf_counter()
        if on_tick is not None:
            on_tick(t1 - t0, t2 - t1)
        out.append((sample, q))
        obs = backend.step(q)
    if commander.failures:
        raise RuntimeError(f"{commander.failures} IK failures: the benchmark walk is not a walk")
    return out


def bench_ticks(steps: int, stride: float, repeats: int = 3) -> dict[str, float]:
    """Per-tick wall time (ms) of the pattern generator alone and with the whole-body IK."""
    pg_times: list[float] = []
    all_times: list[float] = []

    def timed(pg_s: float, ik_s: float) -> None:
        pg_times.append(pg_s * 1e3)
        all_times.append((pg_s + ik_s) * 1e3)

    for _ in range(repeats):
        drive(steps, stride, timed)
    return {
        "ticks": len(all_times),
        "pg_median_ms": statistics.median(pg_times),
        "pg_mean_ms": statistics.fmean(pg_times),
        "pg_p99_ms": _percentile(pg_times, 0.99),
        "pg_ik_median_ms": statistics.median(all_times),
        "pg_ik_mean_ms": statistics.fmean(all_times),
        "pg_ik_p99_ms": _percentile(all_times, 0.99),
    }


class _TimedBackend:
    """Wraps a backend and adds up the wall time its `step` takes (physics + servo calls)."""

    def __init__(self, inner: object) -> None:
        self.inner = inner
        self.step_s = 0.0

    def reset(self, left_sole, right_sole):  # type: ignore[no-untyped-def]
        return self.inner.reset(left_sole, right_sole)

    def step(self, joint_targets, dt=JOINT_COMMAND_PERIOD_S):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        obs = self.inner.step(joint_targets, dt)
        self.step_s += time.perf_counter() - t0
        return obs

    def observation(self):  # type: ignore[no-untyped-def]
        return self.inner.observation()

    def close(self) -> None:
        self.inner.close()


def bench_walk(steps: int, stride: float) -> dict[str, float]:
    """Real-time factor of a straight PyBullet walk (sim time / wall time)."""
    from robot_sim.pybullet_backend import PyBulletBackend

    start = plans.canonical(Pose2(0.0, 0.0, 0.0))
    footsteps = plans.straight(start, steps, stride)
    backend = _TimedBackend(PyBulletBackend())
    try:
        t0 = time.perf_counter()
        result = walk(backend, footstep_source(footsteps), start=start)  # type: ignore[arg-type]
        wall = time.perf_counter() - t0
    finally:
        backend.close()
    errs = [td.position_error for td in result.touchdowns]
    yaws = [abs(td.error[2]) for td in result.touchdowns]
    return {
        "sim_s": result.sim_time,
        "wall_s": wall,
        "rtf": result.sim_time / wall,
        "backend_rtf": result.sim_time / backend.step_s,
        "ours_ms_per_tick": 1e3 * (wall - backend.step_s) / max(1, len(result.records)),
        "fallen": float(result.fallen),
        "touchdowns": len(result.touchdowns),
        "max_touchdown_mm": 1e3 * max(errs) if errs else float("nan"),
        "max_touchdown_deg": math.degrees(max(yaws)) if yaws else float("nan"),
    }


def bench_leg_evaluation(n: int = 20000) -> tuple[float, float]:
    """us per evaluation of one leg in the whole-body IK: `leg_chain.ik` then `moment` (before
    issue 16's pattern generator work) and `leg_chain.leg_ik_moment` (the angles to the bit)."""
    from robot_sim import leg_chain as lc

    pelvis, rot = (0.01, 0.0, 0.2), lc.rz(0.3)
    sole, sole_rot = (0.02, 0.05, 0.0), lc.rz(0.4)
    target = lc.sole_target(sole, sole_rot, "left")
    t0 = time.process_time()
    for _ in range(n):
        lc.moment(pelvis, rot, lc.ik(pelvis, rot, sole, sole_rot, "left"), "left")
    t1 = time.process_time()
    for _ in range(n):
        lc.leg_ik_moment(pelvis, rot, target)
    t2 = time.process_time()
    return (t1 - t0) / n * 1e6, (t2 - t1) / n * 1e6


def bench_leg_moment(n: int = 20000) -> tuple[float, float]:
    """us per call of the whole-body IK's COM moment of one leg: summed over `leg_chain.chain`'s
    frame list (before issue 16) and in one pass (`leg_chain.moment`, equal to the bit)."""
    from robot_sim import leg_chain as lc
    from tests.test_ik import chain_moment

    q = (0.05, 0.02, -0.4, 0.8, -0.4, -0.02)
    pelvis = (0.0, 0.0, 0.2)
    rot = lc.rz(0.3)
    out = []
    for fn in (chain_moment, lc.moment):
        t0 = time.perf_counter()
        for _ in range(n):
            fn(pelvis, rot, q, "left")
        out.append((time.perf_counter() - t0) / n * 1e6)
    return out[0], out[1]


REPO = Path(__file__).resolve().parents[1]
BASELINE = os.environ.get("RAILSTEP_PG_BASELINE", "2527022")

# Runs in the interpreter of one code tree (its root first on sys.path): a walk of the robot
# core, the navigator node and the pattern generator node in lockstep (tests/lockstep.py) to
# a target that takes straight, turning and sideways steps; the pattern generator node's
# calls are timed in process CPU. Prints {"cpu_s", "ticks", "q"} as JSON.
_NODE_HARNESS = """
import json, sys, time
from robot_sim.kinematic_backend import KinematicBackend
from schemas import JointCommand, Target
from tests.lockstep import Lockstep

stack = Lockstep(KinematicBackend())
stack.send_target(Target(t=0.0, x=0.6, y=0.2, theta=0.8, source="bench"))
node, spent, commands = stack.pgn, [0.0, 0], []
on_robot_state = node.on_robot_state

def timed(state):
    t0 = time.process_time()
    out = on_robot_state(state)
    spent[0] += time.process_time() - t0
    spent[1] += 1
    commands.extend(m.positions for m in out if isinstance(m, JointCommand))
    return out

node.on_robot_state = timed
stack.run(float(sys.argv[1]))
print(json.dumps({"cpu_s": spent[0], "ticks": spent[1], "q": commands}))
"""


def _node_run(tree: Path, seconds: float) -> dict:  # type: ignore[type-arg]
    """One timed walk (`_NODE_HARNESS`) with the code of `tree`."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [sys.executable, "-c", _NODE_HARNESS, str(seconds)],
        cwd=tree, env=env, capture_output=True, text=True, check=True, timeout=600,
    )  # fmt: skip
    return json.loads(out.stdout.splitlines()[-1])


def bench_node_old_vs_new(
    baseline: str = BASELINE, seconds: float = 12.0, rounds: int = 3
) -> dict[str, float]:
    """CPU per tick (s) of the pattern generator node with the baseline's code and this tree's,
    the same walk alternately `rounds` times each (median), the load average around it, and
    the largest difference (rad) between the two walks' joint commands."""
    with tempfile.TemporaryDirectory(prefix="railstep-pg-baseline-") as tmp:
        archive = subprocess.run(
            ["git", "-C", str(REPO), "archive", "--format=tar", baseline],
            capture_output=True, check=True,
        )  # fmt: skip
        tar_path = Path(tmp) / "baseline.tar"
        tar_path.write_bytes(archive.stdout)
        old_tree = Path(tmp) / "tree"
        with tarfile.open(tar_path) as tar:
            tar.extractall(old_tree, filter="data")
        load_before = os.getloadavg()[0]
        old: list[float] = []
        new: list[float] = []
        q_old = q_new = None
        for _ in range(rounds):
            for tree, times in ((old_tree, old), (REPO, new)):
                run = _node_run(tree, seconds)
                times.append(run["cpu_s"] / run["ticks"])
                if tree == REPO:
                    q_new = np.array(run["q"])
                else:
                    q_old = np.array(run["q"])
        load_after = os.getloadavg()[0]
    assert q_old is not None and q_new is not None
    same_shape = q_old.shape == q_new.shape
    return {
        "old_s": statistics.median(old),
        "new_s": statistics.median(new),
        "ratio": statistics.median(old) / statistics.median(new),
        "load_before": load_before,
        "load_after": load_after,
        "ticks": float(len(q_new)),
        "max_dq": float(np.max(np.abs(q_old - q_new))) if same_shape else math.inf,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--stride", type=float, default=0.05)
    args = ap.parse_args(argv)
    t = bench_ticks(args.steps, args.stride)
    print(f"pattern generator per 5 ms tick over {t['ticks']} ticks:")
    print(
        f"  PG alone : median {t['pg_median_ms']:.3f} ms  mean {t['pg_mean_ms']:.3f} ms"
        f"  p99 {t['pg_p99_ms']:.3f} ms"
    )
    print(
        f"  PG + IK  : median {t['pg_ik_median_ms']:.3f} ms  mean {t['pg_ik_mean_ms']:.3f} ms"
        f"  p99 {t['pg_ik_p99_ms']:.3f} ms  (goal p99 <= 0.5 ms)"
    )
    ab = bench_node_old_vs_new()
    print(
        f"pattern generator node CPU per 5 ms tick (on_robot_state: pattern, IK, messages), "
        f"old code ({BASELINE}) vs this tree, same walk, median of 3 each, load average "
        f"{ab['load_before']:.2f} -> {ab['load_after']:.2f}:"
    )
    print(
        f"  old {1e3 * ab['old_s']:.3f} ms  new {1e3 * ab['new_s']:.3f} ms  "
        f"-> {ab['ratio']:.2f}x cheaper (goal >= 2x, new <= 0.25 ms); joint commands of the "
        f"{ab['ticks']:.0f} ticks differ by at most {ab['max_dq']:.1e} rad"
    )
    before, after = bench_leg_moment()
    print(
        f"  IK leg COM moment (2 per IK evaluation): {before:.1f} us summed over the chain's "
        f"frames (before) -> {after:.1f} us in one pass ({after / before:.2f}x)"
    )
    before, after = bench_leg_evaluation()
    print(
        f"  IK evaluation of one leg (2 per whole-body IK evaluation): ik + moment {before:.1f} us "
        f"-> leg_ik_moment {after:.1f} us ({before / after:.2f}x cheaper)"
    )
    w = bench_walk(args.steps, args.stride)
    print(f"PyBullet {args.steps}-step walk, stride {args.stride} m:")
    print(
        f"  sim {w['sim_s']:.2f} s in {w['wall_s']:.2f} s wall: real-time factor "
        f"{w['rtf']:.1f}x (goal >= 5x); fallen={bool(w['fallen'])}"
    )
    print(
        f"  backend.step alone would run {w['backend_rtf']:.1f}x; the loop (PG + IK + records) "
        f"adds {w['ours_ms_per_tick']:.3f} ms per tick"
    )
    print(
        f"  {w['touchdowns']:.0f} touchdowns, worst {w['max_touchdown_mm']:.2f} mm, "
        f"{w['max_touchdown_deg']:.2f} deg"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
