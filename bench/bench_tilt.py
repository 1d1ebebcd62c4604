"""The walk's margin against tipping sideways, with and without the joint commander's roll
feedback, at five physics steps of 1 ms per tick and at three of 1/600 s: the service cores
in one process (tests.lockstep: robot core on PyBullet DIRECT, pattern generator node,
navigator node) walk the soak's random world targets (a new one every 2-6 s, seed 11) for
RAILSTEP_TILT_S robot s (default 300); printed per variant: the pelvis tilt's 99th and
99.9th percentile and maximum (rad; a fall is 0.7), whether and when it fell, and the
process CPU per 5 ms tick. Exactly repeatable: no clock, no process.

Run: ``.venv/bin/python -m bench.bench_tilt`` (``RAILSTEP_TILT_S=600`` for the docs' figures).
"""

from __future__ import annotations

import os
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SECONDS = float(os.environ.get("RAILSTEP_TILT_S", "300"))
SEED = 11
VARIANTS = {  # name: (physics steps per 5 ms tick, roll feedback gain; None: the default)
    "5 x 1 ms, no roll feedback": (5, 0.0),
    "5 x 1 ms, roll feedback": (5, None),
    "3 x 1/600 s, no roll feedback": (3, 0.0),
    "3 x 1/600 s, roll feedback": (3, None),
}


def walk(substeps: int, gain: float | None) -> str:
    """One variant's figures, as a line."""
    import numpy as np

    from robot_sim.backend import tilt_of
    from robot_sim.pybullet_backend import PyBulletBackend
    from schemas import JOINT_COMMAND_PERIOD_S, Target
    from services.pattern_generator.commander import TILT_GAIN
    from tests.lockstep import Lockstep
    from tests.test_soak import TARGET_EVERY_S, random_target

    gain = TILT_GAIN if gain is None else gain
    backend = PyBulletBackend(physics_dt=JOINT_COMMAND_PERIOD_S / substeps)
    try:
        stack = Lockstep(backend)
        assert stack.pgn is not None
        stack.pgn.tilt_gain = stack.pgn.command.tilt_gain = gain
        rng = random.Random(SEED)
        state, tilts = stack.tick(), []
        started = time.process_time()
        while stack.t < SECONDS and not state.fallen:
            stack.send_target(Target(t=stack.t, frame="world", source="bench",
                                     **random_target(rng)))  # fmt: skip
            for _ in range(round(rng.uniform(*TARGET_EVERY_S) / JOINT_COMMAND_PERIOD_S)):
                state = stack.tick()
                tilts.append(tilt_of(state.base[3], state.base[4]))
                if state.fallen:
                    break
        cpu_ms = 1e3 * (time.process_time() - started) / len(tilts)
    finally:
        backend.close()
    t = np.array(tilts)
    fall = f"fell at {state.t:.1f} s" if state.fallen else f"no fall in {stack.t:.0f} s"
    return (f"tilt p99 {np.percentile(t, 99):.4f}, p99.9 {np.percentile(t, 99.9):.4f}, "
            f"max {t.max():.4f} rad; {fall}; {cpu_ms:.3f} ms of CPU per tick")  # fmt: skip


def main() -> None:
    started = time.monotonic()
    for name, (substeps, gain) in VARIANTS.items():
        print(f"{name:30s}: {walk(substeps, gain)}", flush=True)
    print(f"(seed {SEED}, {SECONDS:g} robot s each; {time.monotonic() - started:.0f} s)")


if __name__ == "__main__":
    main()
