"""Pattern generator benchmark: time per 5 ms tick, and the real-time factor of a PyBullet walk.

Run: .venv/bin/python bench/bench_pattern.py [--steps 20] [--stride 0.05]
Goals: pattern generator + IK p99 <= 0.5 ms per tick; 20-step PyBullet walk >= 5x real time.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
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
    before, after = bench_leg_moment()
    print(
        f"  IK leg COM moment (2 per IK evaluation): {before:.1f} us summed over the chain's "
        f"frames (before) -> {after:.1f} us in one pass ({after / before:.2f}x)"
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
