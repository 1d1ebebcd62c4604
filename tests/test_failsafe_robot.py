"""The robot process killed: the others see it gone through liveliness and stop commanding;
on its return the stack resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from schemas import JOINT_COMMAND_KEY
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from tests.test_bus import Inbox, free_tcp_endpoint, wait_until

PATIENCE_S = 60.0


def start(module: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", module, *args], env={**os.environ, "PYTHONUNBUFFERED": "1"}
    )


def test_a_killed_robot_is_seen_gone_commands_stop_and_resume_on_its_return(record_property):
    router = free_tcp_endpoint()
    client = ["--mode", "client", "--connect", router, "--no-multicast-scouting"]
    robot_args = ("services.robot", "--backend", "kinematic", *client)
    processes = [start("services.router", "--listen", router)]
    processes += [start(*robot_args), start("services.pattern_generator", *client)]
    try:
        bus = ZenohBus(
            build_zenoh_config(mode="client", connect=[router], multicast_scouting=False)
        )
        with bus:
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
        for process in reversed(processes):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
