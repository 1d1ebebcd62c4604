"""The compose topology without Docker: the robot alone on its own host (a network namespace
with its own address, joined by a veth pair), reached only through the router; the other
services as separate client processes of that router."""

from __future__ import annotations

import os
import random
import shutil
import subprocess
from collections.abc import Iterator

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

PATIENCE_S = 60.0


def can_make_namespaces() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "iproute2's `ip` is not installed"
    probe = f"rs-probe-{os.getpid()}"
    if subprocess.run(["ip", "netns", "add", probe], capture_output=True).returncode != 0:
        return "`ip netns add` is not permitted here"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


@pytest.fixture
def robot_host() -> Iterator[tuple[str, str, str]]:
    """(namespace, host-side address, robot-side address) of a fresh veth link."""
    if (reason := can_make_namespaces()) is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI runs as root with iproute2: {reason}")
        pytest.skip(reason)
    tag = f"{os.getpid() % 10000}"
    namespace, host_if, robot_if = f"rs-robot-{tag}", f"rsh{tag}", f"rsr{tag}"
    subnet = f"10.203.{random.randrange(1, 250)}"
    host_ip, robot_ip = f"{subnet}.1", f"{subnet}.2"
    ip("netns", "add", namespace)
    try:
        ip("link", "add", host_if, "type", "veth", "peer", "name", robot_if)
        ip("link", "set", robot_if, "netns", namespace)
        ip("addr", "add", f"{host_ip}/30", "dev", host_if)
        ip("link", "set", host_if, "up")
        ip("netns", "exec", namespace, "ip", "addr", "add", f"{robot_ip}/30", "dev", robot_if)
        ip("netns", "exec", namespace, "ip", "link", "set", robot_if, "up")
        ip("netns", "exec", namespace, "ip", "link", "set", "lo", "up")
        yield namespace, host_ip, robot_ip
    finally:
        subprocess.run(["ip", "link", "del", host_if], capture_output=True)
        subprocess.run(["ip", "netns", "del", namespace], capture_output=True)


def test_the_robot_on_its_own_host_walks_through_the_router(robot_host):
    namespace, host_ip, robot_ip = robot_host
    router = f"tcp/{host_ip}:{random.randrange(20000, 40000)}"
    robot = ("--backend", "kinematic", "--speed", "2")
    processes = walking_stack(router, robot, wrapper=("ip", "netns", "exec", namespace))
    try:
        bus = client_bus(router)
        with bus:
            states = stack_robot_states(bus, PATIENCE_S)
            assert states.wait_count(5)
            # the robot's own host cannot see this one's loopback: only the router links them
            probe = subprocess.run(
                ["ip", "netns", "exec", namespace, "ip", "route"], capture_output=True, text=True
            )
            assert host_ip.rsplit(".", 1)[0] in probe.stdout and "default" not in probe.stdout
            goal = Target(t=0.0, x=0.3, y=0.1, theta=0.5, source="test")
            assert publish_until_walking(bus, states, goal, PATIENCE_S)

            def arrived() -> bool:
                last = states.messages()[-1]
                return (
                    abs(last.base[0] - 0.3) < 0.03
                    and abs(last.base[1] - 0.1) < 0.03
                    and not last.walking
                )

            assert wait_until(arrived, PATIENCE_S), states.messages()[-1]
            assert not any(s.fallen for s in states.messages())
    finally:
        stop(processes)
