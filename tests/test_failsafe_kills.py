"""Each of navigator, pattern generator, api, recorder and the zenoh router killed with -9
mid-walk, 20 times in turn (slow suite; RAILSTEP_KILLS sets the count): the robot never falls,
`railstep up` restarts the service, and the walk goes on to the target posted once, from the
measured robot state.

A dead pattern generator or router stops the joint commands: the robot's watchdog sets its
feet down and stands, and the pattern that takes over once it stands walks on. A dead
navigator reads the goal memory its predecessor latched when it is back.

Each victim has run `RestartPolicy.healthy_after` (10 s) before it is killed: the supervisor's
back-off (0.2 s doubling to 5 s, as compose's) is for crash loops, and a service killed every
few seconds would be measured in one.
"""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import pytest

from services.supervisor.policy import RestartPolicy
from tests.test_stack_e2e import Stack, pose_error, standing_still

KILLS = int(os.environ.get("RAILSTEP_KILLS", "20"))
RESTART_BOUND_S = 10.0  # a safety net; each time is printed (the goal: 3 s)
WALK_M = 0.5  # each walk: long enough to be mid-walk at the kill, with steps left after it
PROGRESS_M = 0.02  # closer to the goal by this: the walk has resumed
ARRIVED_M = 0.05

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120 + 40 * KILLS)]


def process_age_s(pid: int) -> float:
    """How long process ``pid`` has run (s), from /proc."""
    start_ticks = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    uptime_s = float(Path("/proc/uptime").read_text().split()[0])
    return uptime_s - start_ticks / os.sysconf("SC_CLK_TCK")


def distance_to(stack: Stack, goal: tuple[float, float, float]) -> float:
    return pose_error(stack.state(), *goal)[0]


def walking_on(stack: Stack, goal: tuple[float, float, float], left_m: float) -> bool:
    """Closer to ``goal`` than ``left_m`` by PROGRESS_M, or there."""
    distance = distance_to(stack, goal)
    return distance <= left_m - PROGRESS_M or distance <= ARRIVED_M


@pytest.mark.parametrize("victim", ["navigator", "pattern-generator", "api", "recorder", "router"])
def test_a_service_killed_mid_walk_is_restarted_and_the_robot_never_falls(victim, tmp_path):
    stack = Stack(tmp_path)
    settle_s = RestartPolicy().healthy_after + 0.5
    try:
        stack.wait_healthy()
        restarts, resumes = [], []
        for k in range(KILLS):
            old = stack.children()[victim]
            stack.wait(lambda o=old: process_age_s(o) >= settle_s)
            x, y, _, _, _, yaw = stack.state()["base"]
            sign = 1.0 if k % 2 == 0 else -1.0
            goal = (x + sign * WALK_M * math.cos(yaw), y + sign * WALK_M * math.sin(yaw), yaw)
            stack.post("/target", {"x": goal[0], "y": goal[1], "theta": goal[2]})
            stack.wait(lambda: stack.state()["mode"] == "walking")
            os.kill(old, signal.SIGKILL)
            killed = time.monotonic()
            stack.wait(lambda o=old: stack.children().get(victim) not in (None, o))
            stack.wait_healthy()
            restarts.append(time.monotonic() - killed)
            left = distance_to(stack, goal)
            stack.wait(lambda g=goal, d=left: walking_on(stack, g, d))
            resumes.append(time.monotonic() - killed)
            final = stack.wait(standing_still(stack))
            assert final["mode"] != "fallen", final
            assert pose_error(final, *goal)[0] <= ARRIVED_M, (final, goal)
        print(
            f"{victim}: {KILLS} kills; back (health) after {min(restarts):.2f}-"
            f"{max(restarts):.2f} s, walking on after {min(resumes):.2f}-{max(resumes):.2f} s"
        )
        assert max(restarts) < RESTART_BOUND_S
    finally:
        if stack.process.poll() is None:
            stack.stop()
