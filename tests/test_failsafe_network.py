"""The robot's host cut off the network mid-walk (its veth link down) for 1 s and for 15 s:
on its own it sets its feet down and stands (the robot-side watchdog; zenoh's 10 s lease is no
watchdog), traffic resumes within seconds of the link returning, and the walk goes on from the
measured feet. The same cuts in every phase of a step, in lockstep: test_watchdog_takeover.py."""

from __future__ import annotations

import random
import subprocess
import time

import pytest

from schemas import Target
from tests.processes import (
    client_bus,
    publish_until_walking,
    stack_robot_states,
    stop,
    walking_stack,
)
from tests.test_bus import wait_until
from tests.test_stack_netns import robot_host  # noqa: F401 - the fixture

PATIENCE_S = 60.0
RESUME_BOUND_S = 5.0  # a safety net; the figure is printed (the goal: 2 s)


def test_cutting_the_robot_host_off_for_1_s_and_15_s_never_drops_it(robot_host, capsys):  # noqa: F811
    namespace, host_ip, _ = robot_host
    host_if = "rsh" + namespace.rsplit("-", 1)[1]
    router = f"tcp/{host_ip}:{random.randrange(20000, 40000)}"
    wrapper = ("ip", "netns", "exec", namespace)
    processes = walking_stack(router, (), wrapper=wrapper, stdout=subprocess.PIPE, text=True)
    try:
        bus = client_bus(router)
        with bus:
            states = stack_robot_states(bus, PATIENCE_S)
            goal = Target(t=0.0, x=1.5, y=0.0, theta=0.0, source="test")
            assert publish_until_walking(bus, states, goal, PATIENCE_S)
            for cut_s in (1.0, 15.0):
                time.sleep(1.0)  # mid-walk
                subprocess.run(["ip", "link", "set", host_if, "down"], check=True)
                time.sleep(cut_s)
                heard = len(states.items)
                subprocess.run(["ip", "link", "set", host_if, "up"], check=True)
                restored = time.monotonic()
                assert wait_until(lambda n=heard: len(states.items) > n + 10, PATIENCE_S)
                resumed_s = time.monotonic() - restored
                print(f"link down {cut_s:g} s: robot state back {resumed_s:.2f} s after")
                assert resumed_s < RESUME_BOUND_S
                after = states.messages()[heard:]
                fell = next((s for s in after if s.fallen), None)
                assert fell is None, (after[0].t, fell.t, fell.base, after[0].walking)
            # and the walk goes on from where the robot stands
            assert wait_until(lambda: states.messages()[-1].base[0] > 0.5, PATIENCE_S)
            assert not any(s.fallen for s in states.messages())
    finally:
        stop(processes)
    report = processes[1].stdout.read()
    assert "watchdog holds=0" not in report, report  # the robot held on its own meanwhile
    with capsys.disabled():
        print(report.strip().splitlines()[-1] if report.strip() else "(no robot report)")


pytestmark = [pytest.mark.timeout(240), pytest.mark.slow]
