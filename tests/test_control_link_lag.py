"""Walking with the control link's pipelining lag, on the real PyBullet robot (DIRECT), exactly
repeatable: the backend behind a delay line of ``lag`` ticks executes each tick the targets
computed from the state ``lag`` ticks older than lockstep would (what the robot does at
``--command-lag 1``: the tick after state k executes the answer to state k - 1); the service
cores' pattern generator then runs that many ticks ahead (its lookahead, which the control
link's welcome tells it).

At one tick of lag the walks of test_walk_pybullet keep their accuracy (no fall, every
touchdown within 5 mm and 2 deg of its milestone, the final stance within 1.5 cm and 3 deg),
and the service cores in one process stand up under the soak's random world targets.
Commands that stop for 12 ticks mid-walk (the robot holds its last command, then jumps to
the fresh one) at 2.45 s or 3.3 s of this walk are ridden out in lockstep. Which instants
fall moves with the physics: on three physics steps per tick (the code) lockstep falls at
4.1 s, on four at 2.9 s, on five at 4.1 s; lag 1 with the pattern generator's lookahead rides
out all six instants of bench/bench_command_freeze.py on three steps and on four (4.1 s fell
on five), without the lookahead three fall on three steps, two on four. Since the robot
waits up to 0.5 s for a live pattern generator, such a freeze takes a dead or hung one.
"""

from __future__ import annotations

import os
from collections import deque

import numpy as np
import pytest

from robot_sim.backend import Observation
from schemas import JOINT_COMMAND_PERIOD_S

pybullet_backend = pytest.importorskip("robot_sim.pybullet_backend")

LAG_TICKS = 1
# Simulated s of the soak's target stream at lag 1 (in one process); 600 ran 0 falls on seeds
# 11, 12 and 13 (2026-12-17).
SOAK_LAG_S = float(os.environ.get("RAILSTEP_LAG_SOAK_S", "120"))


class DelayedBackend:
    """``backend`` whose `step` executes the targets given ``lag`` steps before (the first
    ``lag`` steps hold the targets it was standing on); everything else is ``backend``'s."""

    def __init__(self, backend, lag: int) -> None:  # type: ignore[no-untyped-def]
        self.backend, self.lag = backend, lag
        self._line: deque[np.ndarray] = deque()

    def reset(self, left_sole, right_sole) -> Observation:  # type: ignore[no-untyped-def]
        """Reset the robot; the delay line starts empty."""
        self._line.clear()
        return self.backend.reset(left_sole, right_sole)

    def step(self, joint_targets: np.ndarray, dt: float = JOINT_COMMAND_PERIOD_S) -> Observation:
        """Step ``dt`` s on the targets ``lag`` steps old (until there are some: these)."""
        self._line.append(np.array(joint_targets, dtype=float))
        targets = self._line.popleft() if len(self._line) > self.lag else self._line[0]
        return self.backend.step(targets, dt)

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        return getattr(self.backend, name)


def test_the_delay_line_executes_the_targets_lag_steps_back() -> None:
    class Recorder:
        def __init__(self) -> None:
            self.stepped: list[float] = []

        def step(self, targets, dt):  # type: ignore[no-untyped-def]
            self.stepped.append(float(targets[0]))

    recorder = Recorder()
    delayed = DelayedBackend(recorder, 2)
    for k in range(5):
        delayed.step(np.full(12, float(k)))
    assert recorder.stepped == [0.0, 0.0, 0.0, 1.0, 2.0]


@pytest.mark.parametrize(
    "name", ["straight_20", "turn_180_in_place", "pivot_turns", "random_landing_area"]
)
def test_at_one_tick_of_lag_the_walks_land_within_5_mm_and_2_deg(name: str) -> None:
    from services.simulation.walk import footstep_source, walk
    from tests.test_walk_pybullet import PLANS, START, check_walk

    backend = pybullet_backend.PyBulletBackend()
    try:
        result = walk(
            DelayedBackend(backend, LAG_TICKS), footstep_source(PLANS[name]), start=START,
            max_time=40.0,
        )  # fmt: skip
    finally:
        backend.close()
    check_walk(result, PLANS[name])


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_at_one_tick_of_lag_the_soak_targets_never_fell(seed: int) -> None:
    """The soak's random world targets every 2-6 s through the service cores, lag 1 (slow
    suite: ~4 min on a loaded 2-core machine)."""
    from tests.lockstep import Lockstep
    from tests.test_soak import walk_random_targets

    backend = pybullet_backend.PyBulletBackend()
    try:
        stack, state = walk_random_targets(
            Lockstep(DelayedBackend(backend, LAG_TICKS), lookahead=LAG_TICKS), seed, SOAK_LAG_S
        )
    finally:
        backend.close()
    assert not state.fallen, f"fell at {state.t:.2f} s"
    assert stack.core.counters.holds == 0


FREEZE_TICKS = 12  # commands missed in a row mid-walk (~0.5 s wall of a descheduled PG at 5x)


def walk_with_a_freeze(  # type: ignore[no-untyped-def]
    lag: int, lookahead: int, freeze_at: float, walk_s: float = 12.0, tilt_gain=None
):
    """The service cores in one process at ``lag`` ticks of command lag (the pattern generator
    ``lookahead`` ticks ahead) walk to a world target for ``walk_s`` robot s, the commands
    stopping for FREEZE_TICKS ticks at ``freeze_at`` (robot s): (the stack, its last state).
    tilt_gain: the joint commander's roll feedback gain (None: the default)."""
    from schemas import Target
    from tests.lockstep import Lockstep

    backend = pybullet_backend.PyBulletBackend()
    try:
        robot = DelayedBackend(backend, lag) if lag else backend
        gain = {} if tilt_gain is None else {"tilt_gain": tilt_gain}
        stack = Lockstep(robot, lookahead=lookahead, **gain)
        stack.tick()
        goal = Target(t=stack.t, frame="world", source="test", x=0.6, y=-0.3, theta=2.5)
        stack.send_target(goal)
        stack.run(freeze_at)
        stack.link_up = False
        stack.run(FREEZE_TICKS * JOINT_COMMAND_PERIOD_S)
        stack.link_up = True
        return stack, stack.run(walk_s - stack.t)
    finally:
        backend.close()


@pytest.mark.parametrize("freeze_at", [2.45, 3.3])
def test_in_lockstep_a_twelve_tick_freeze_of_the_commands_mid_walk_is_ridden_out(
    freeze_at: float,
) -> None:
    """Walking to a world target, the commands stop for FREEZE_TICKS ticks at ``freeze_at``
    (robot s): the robot holds its last command, then takes the fresh one; it never falls."""
    stack, state = walk_with_a_freeze(0, 0, freeze_at)
    assert not state.fallen, f"fell at {state.t:.2f} s"
    assert stack.core.counters.holds == 0
