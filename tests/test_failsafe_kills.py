"""Each of navigator, pattern generator, api, recorder and the zenoh router killed with -9
mid-walk, 20 times in turn (slow suite; RAILSTEP_KILLS sets the count): the robot never falls,
`railstep up` restarts the service, and the walk resumes from the measured robot state.

A dead pattern generator or router stops the joint commands: the robot's watchdog sets its
feet down and stands, and the pattern that takes over once it stands walks on."""

from __future__ import annotations

import os
import signal
import time

import pytest

from tests.test_stack_e2e import Stack, pose_error, standing_still

KILLS = int(os.environ.get("RAILSTEP_KILLS", "20"))
RESTART_BOUND_S = 10.0  # a safety net; each restart time is printed (the goal: 3 s)

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("victim", ["navigator", "pattern-generator", "api", "recorder", "router"])
def test_a_service_killed_mid_walk_is_restarted_and_the_robot_never_falls(victim, tmp_path):
    stack = Stack(tmp_path)
    try:
        stack.wait_healthy()
        restarts = []
        for k in range(KILLS):
            base = stack.state()["base"]
            goal = (base[0] + (0.3 if k % 2 == 0 else -0.3), base[1], 0.0)
            stack.post("/target", {"x": goal[0], "y": goal[1], "theta": goal[2]})
            stack.wait(lambda: stack.state()["mode"] == "walking")
            old = stack.children()[victim]
            os.kill(old, signal.SIGKILL)
            killed = time.monotonic()
            stack.wait(lambda o=old: stack.children().get(victim) not in (None, o))
            stack.wait_healthy()
            restarts.append(time.monotonic() - killed)
            stack.post("/target", {"x": goal[0], "y": goal[1], "theta": goal[2]})
            final = stack.wait(standing_still(stack))
            assert final["mode"] != "fallen", final
            assert pose_error(final, *goal)[0] <= 0.05, (final, goal)
        print(f"{victim}: {KILLS} kills, restarted after {min(restarts):.2f}-{max(restarts):.2f} s")
        assert max(restarts) < RESTART_BOUND_S
    finally:
        if stack.process.poll() is None:
            stack.stop()
