"""The walk's margin against tipping sideways, with and without the joint commander's roll
feedback, at five physics steps of 1 ms per tick, four of 1.25 ms and three of 1/600 s (the
longer steps also with contact ERP as PyBullet's per-step fractions, as before it was passed
as a rate, robot_sim/pybullet_backend.py): the service cores
in one process (tests.lockstep: robot core on PyBullet DIRECT, pattern generator node,
navigator node) walk the soak's random world targets (a new one every 2-6 s, seed 11) for
RAILSTEP_TILT_S robot s (default 300); printed per variant: the pelvis tilt's 99th and
99.9th percentile and maximum (rad; a fall is 0.7), whether and when it fell, and the
process CPU per 5 ms tick. Exactly repeatable: no clock, no process.

Run: ``.venv/bin/python -m bench.bench_tilt`` (``RAILSTEP_TILT_S=600`` for the docs' figures).

``--recording FILE.mcap`` replays instead the targets a `railstep up` recording heard, each at
the robot time of the first robot view recorded after it (and again SHIFTS later), at three
physics steps with and without the roll feedback: whether a fall in a soak is the walk's or
the stack's.
"""

from __future__ import annotations

import argparse
import bisect
import os
import random
import sys
import time
from collections.abc import Iterator
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SECONDS = float(os.environ.get("RAILSTEP_TILT_S", "300"))
SEED = 11
VARIANTS = {  # name: (physics steps per 5 ms tick, roll feedback gain (None: the default),
    # contact and friction-anchor ERP as PyBullet's per-step fractions instead of rates)
    "5 x 1 ms, no roll feedback": (5, 0.0, False),
    "5 x 1 ms, roll feedback": (5, None, False),
    "4 x 1.25 ms, per-step ERP": (4, None, True),
    "4 x 1.25 ms, roll feedback": (4, None, False),
    "3 x 1/600 s, no roll feedback": (3, 0.0, False),
    "3 x 1/600 s, per-step ERP": (3, None, True),
    "3 x 1/600 s, roll feedback": (3, None, False),
}


SHIFTS = (0.0, 0.02, 0.05, 0.1, 0.2)  # s added to a recording's target times


def soak_targets(seconds: float) -> Iterator[tuple[float, dict]]:
    """(robot s, target) of the soak's random stream in one process, as
    tests.test_soak.walk_random_targets sends it: one after the first tick, the next 2-6 s
    (whole ticks) after each (seed SEED), up to ``seconds``."""
    from schemas import JOINT_COMMAND_PERIOD_S as TICK
    from tests.test_soak import TARGET_EVERY_S, random_target

    rng, t = random.Random(SEED), TICK
    while t < seconds:
        yield t, random_target(rng)
        t += round(rng.uniform(*TARGET_EVERY_S) / TICK) * TICK


def recorded_targets(path: str, shift: float) -> list[tuple[float, dict]]:
    """(robot s, target) of each world target in the recording at ``path``: the robot time
    of the first robot view logged after it, plus ``shift`` s."""
    from schemas import ROBOT_VIEW_KEY, TARGET_KEY
    from services.common.mcap_read import iter_recording

    views: list[tuple[int, float]] = []
    targets = []
    for record in iter_recording(path, keys=[ROBOT_VIEW_KEY, TARGET_KEY]):
        if record.key == TARGET_KEY:
            m = record.message
            targets.append((record.log_time_ns, {"x": m.x, "y": m.y, "theta": m.theta}))
        else:
            views.append((record.log_time_ns, record.message.t))
    times = [log_time for log_time, _ in views]
    out = []
    for log_time, target in targets:
        i = min(bisect.bisect_left(times, log_time), len(views) - 1)
        out.append((views[i][1] + shift, target))
    return out


def walk(  # type: ignore[no-untyped-def]
    substeps: int, gain: float | None, targets, seconds: float, per_step_erp: bool = False
) -> str:
    """One variant's figures, as a line: ``targets`` (robot s, world target) sent in order,
    for ``seconds`` of robot time."""
    import numpy as np

    from robot_sim.backend import tilt_of
    from robot_sim.pybullet_backend import CONTACT_ERP_RATE, FRICTION_ERP_RATE, PyBulletBackend
    from schemas import JOINT_COMMAND_PERIOD_S, Target
    from services.pattern_generator.commander import TILT_GAIN
    from tests.lockstep import Lockstep

    gain = TILT_GAIN if gain is None else gain
    dt = JOINT_COMMAND_PERIOD_S / substeps
    # 1 ms's fractions (PyBullet's defaults) held per step, as a longer step had them before
    held = 0.001 / dt if per_step_erp else 1.0
    backend = PyBulletBackend(
        physics_dt=dt,
        contact_erp_rate=CONTACT_ERP_RATE * held,
        friction_erp_rate=FRICTION_ERP_RATE * held,
    )
    pending = list(targets)[::-1]
    try:
        stack = Lockstep(backend, tilt_gain=gain)
        state, tilts = stack.tick(), []
        started = time.process_time()
        while stack.t < seconds and not state.fallen:
            while pending and stack.t >= pending[-1][0] - 1e-9:
                stack.send_target(Target(t=stack.t, frame="world", source="bench",
                                         **pending.pop()[1]))  # fmt: skip
            state = stack.tick()
            tilts.append(tilt_of(state.base[3], state.base[4]))
        cpu_ms = 1e3 * (time.process_time() - started) / len(tilts)
    finally:
        backend.close()
    t = np.array(tilts)
    fall = f"fell at {state.t:.1f} s" if state.fallen else f"no fall in {stack.t:.0f} s"
    return (f"tilt p99 {np.percentile(t, 99):.4f}, p99.9 {np.percentile(t, 99.9):.4f}, "
            f"max {t.max():.4f} rad; {fall}; {cpu_ms:.3f} ms of CPU per tick")  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--recording", help="replay the targets of this railstep up MCAP")
    args = parser.parse_args([] if argv is None else argv)
    started = time.monotonic()
    if args.recording is None:
        for name, (substeps, gain, per_step_erp) in VARIANTS.items():
            line = walk(substeps, gain, soak_targets(SECONDS), SECONDS, per_step_erp)
            print(f"{name:30s}: {line}", flush=True)
        print(f"(seed {SEED}, {SECONDS:g} robot s each; {time.monotonic() - started:.0f} s)")
        return
    for shift in SHIFTS:
        targets = recorded_targets(args.recording, shift)
        seconds = min(SECONDS, targets[-1][0] + 20.0)
        for name, (substeps, gain, per_step_erp) in VARIANTS.items():
            if substeps == 3:
                line = walk(substeps, gain, targets, seconds, per_step_erp)
                print(f"{name:30s} +{shift:g} s: {line}", flush=True)
    print(f"({args.recording}; {time.monotonic() - started:.0f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
