"""A robot process killed with -9 comes back where the robot was, in a real stack (`railstep
up`): the restarted robot reads the last robot state latched on the bus, respawns standing on
those soles with its clock going on, does not fall, and the walk goes on to the target posted
once. Killed mid-walk, then again standing after the walk.
"""

from __future__ import annotations

import math
import os
import signal
import threading

import pytest

from schemas import ROBOT_STATE_KEY, RobotState
from services.common.bus import ZenohBus
from tests.test_stack_e2e import Stack, pose_error, standing_still

WALK_M = 0.5  # long enough to be mid-walk at the kill, with steps left after it
NEAR_M = 0.03  # the respawned base is this close to where the robot was (m)
ARRIVED_M = 0.05

pytestmark = pytest.mark.timeout(300)


class RobotStates:
    """Every robot state the test hears, in order."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.states: list[RobotState] = []

    def __call__(self, _key: str, state: RobotState) -> None:
        with self._lock:
            self.states.append(state)

    def count(self) -> int:
        with self._lock:
            return len(self.states)

    def since(self, index: int) -> list[RobotState]:
        with self._lock:
            return self.states[index:]


def base_distance(a: RobotState, b: RobotState) -> float:
    return math.hypot(a.base[0] - b.base[0], a.base[1] - b.base[1])


def kill_robot(stack: Stack, heard: RobotStates) -> tuple[RobotState, RobotState]:
    """kill -9 the robot; (the last state of the old robot, the first of the new one)."""
    old = stack.children()["robot"]
    os.kill(old, signal.SIGKILL)
    killed_at = heard.count()  # states heard after this may still be the old robot's last
    stack.wait(lambda: stack.children().get("robot") not in (None, old))
    # The old robot's last state: the one before the first whose clock did not move on by one
    # tick; the new robot's first state: the next one. Both are on the robot's clock.
    stack.wait(lambda: any(s.holding for s in heard.since(killed_at)))
    states = heard.since(killed_at - 1)
    first = next(i for i, s in enumerate(states) if s.holding and i > 0)
    return states[first - 1], states[first]


def test_a_robot_killed_mid_walk_and_standing_comes_back_where_it_was(tmp_path):
    stack = Stack(tmp_path)
    bus = None
    try:
        stack.wait_healthy()
        bus = ZenohBus(stack.bus_config())
        heard = RobotStates()
        bus.subscribe(ROBOT_STATE_KEY, heard)
        stack.wait(lambda: heard.count() > 0)
        goal = (WALK_M, 0.0, 0.0)
        stack.post("/target", {"x": goal[0], "y": goal[1], "theta": goal[2]})
        stack.wait(lambda: stack.state()["mode"] == "walking")
        stack.wait(lambda: stack.state()["base"][0] > 0.1)  # metres from the origin

        last, first = kill_robot(stack, heard)  # mid-walk
        assert first.t > last.t  # the clock went on: no reset to 0
        assert base_distance(first, last) <= NEAR_M + 0.02, (last, first)  # a step half done
        assert not first.fallen
        # The respawned robot stands until its new pattern's first step (~0.6 s of robot time,
        # longer in wall s on a loaded machine): standing still counts once it is at the goal.
        stack.wait(lambda: pose_error(stack.state(), *goal)[0] <= ARRIVED_M)
        final = stack.wait(standing_still(stack))
        assert final["mode"] != "fallen", final
        assert pose_error(final, *goal)[0] <= ARRIVED_M, (final, goal)

        last, first = kill_robot(stack, heard)  # standing after the walk
        assert first.t > last.t
        assert base_distance(first, last) <= NEAR_M, (last, first)
        stack.wait_healthy()
        again = stack.wait(standing_still(stack))
        assert again["mode"] == "standing", again
        assert pose_error(again, *goal)[0] <= ARRIVED_M, (again, goal)  # stayed, not walked back
        assert all(not s.fallen for s in heard.since(0))
    finally:
        if bus is not None:
            bus.close()
        if stack.process.poll() is None:
            stack.stop()
