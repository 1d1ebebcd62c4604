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

from planar import Pose2, Stance  # noqa: E402
from schemas.rates import JOINT_COMMAND_PERIOD_S  # noqa: E402
from services.pattern_generator.commander import JointCommander, default_config  # noqa: E402
from services.pattern_generator.generator import PatternGenerator  # noqa: E402
from services.simulation import plans  # noqa: E402
from services.simulation.walk import footstep_source, walk  # noqa: E402


def _percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(math.ceil(q * len(s))) - 1)]


def bench_ticks(steps: int, stride: float, repeats: int = 3) -> dict[str, float]:
    """Per-tick wall time (ms) of the pattern generator alone and with the whole-body IK."""
    start = plans.canonical(Pose2(0.0, 0.0, 0.0))
    footsteps = plans.straight(start, steps, stride)
    pg_times: list[float] = []
    all_times: list[float] = []
    for _ in range(repeats):
        pg = PatternGenerator(start, default_config())
        ik = JointCommander()
        it = iter(footsteps)
        n = (len(footsteps) + 3) * pg.config.n_step
        for _ in range(n):
            # Closed loop as in the walk: the (here: planned) soles as the measurement.
            measured = Stance(pg.feet["left"], pg.feet["right"])
            t0 = time.perf_counter()
            sample = pg.tick(measured)
            if sample.wants_milestone:
                pg.submit(next(it, None))
            t1 = time.perf_counter()
            ik(sample)
            t2 = time.perf_counter()
            pg_times.append((t1 - t0) * 1e3)
            all_times.append((t2 - t0) * 1e3)
    return {
        "ticks": len(all_times),
        "pg_median_ms": statistics.median(pg_times),
        "pg_p99_ms": _percentile(pg_times, 0.99),
        "pg_ik_median_ms": statistics.median(all_times),
        "pg_ik_p99_ms": _percentile(all_times, 0.99),
        "ik_iterations_per_tick": ik.iterations / max(1, n),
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--stride", type=float, default=0.05)
    args = ap.parse_args(argv)
    t = bench_ticks(args.steps, args.stride)
    print(f"pattern generator per 5 ms tick over {t['ticks']} ticks:")
    print(f"  PG alone : median {t['pg_median_ms']:.3f} ms  p99 {t['pg_p99_ms']:.3f} ms")
    print(
        f"  PG + IK  : median {t['pg_ik_median_ms']:.3f} ms  p99 {t['pg_ik_p99_ms']:.3f} ms"
        f"  (goal p99 <= 0.5 ms; {t['ik_iterations_per_tick']:.2f} IK iterations/tick)"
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
