"""The robot process killed: the others see it gone through liveliness and stop commanding;
on its return the stack resumes."""

from __future__ import annotations

import signal
import time

from schemas import JOINT_COMMAND_KEY
from tests.processes import client_bus, client_flags, start, stop
from tests.test_bus import Inbox, free_tcp_endpoint, wait_until

PATIENCE_S = 60.0


def test_a_killed_robot_is_seen_gone_commands_stop_and_resume_on_its_return(record_property):
    router = free_tcp_endpoint()
    client = client_flags(router)
    robot_args = ("services.robot", "--backend", "kinematic", *client)
    processes = [start("services.router", "--listen", router)]
    processes += [start(*robot_args), start("services.pattern_generator", *client)]
    try:
        with client_bus(router) as bus:
            commands = Inbox()
            bus.subscribe(JOINT_COMMAND_KEY, commands)
            assert bus.wait_for_services(["robot", "pattern-generator"], PATIENCE_S)
            assert commands.wait_count(20)
            killed = time.monotonic()
            processes[1].send_signal(signal.SIGKILL)
            assert bus.wait_for_services_gone(["robot"], PATIENCE_S)
            seen_gone_s = time.monotonic() - killed
            record_property("robot_seen_gone_s", seen_gone_s)
            print(f"robot killed: seen gone after {1e3 * seen_gone_s:.1f} ms")
            time.sleep(0.2)  # anything still in flight lands
            after_gone = len(commands.items)
            time.sleep(1.0)
            assert len(commands.items) == after_gone  # no robot state, no command
            processes[1] = start(*robot_args)
            assert bus.wait_for_services(["robot"], PATIENCE_S)
            assert wait_until(lambda: len(commands.items) > after_gone + 20, PATIENCE_S)
            assert seen_gone_s < 5.0  # a safety net; the figure is printed (ms on loopback)
    finally:
        stop(processes)
