"""Robot, pattern generator and navigator as real processes (PyBullet DIRECT, zenoh on loopback,
scouting off), the robot <-> pattern generator hot path on the control link.

Secured (a router with the dictionary and the ACL, credentials in the state directory): the
pattern generator drives over the link in lockstep while foreign peers -- a wrong credential,
the right one while the driver is connected, a raw client skipping the handshake -- are
refused and never drive. Open (--insecure) with one tick of command lag: it walks on the
link too, each tick executing the answer to the state one tick back (>= 99% of the ticks,
none superseded), and a pattern generator killed mid-walk leaves the robot standing on its
watchdog until a new one takes over and walks on. With the robot's link off: the pattern
generator falls back to zenoh, as before.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from schemas import ROBOT_VIEW_KEY, Target
from schemas import control_link as wire
from services.common.bus import ZenohBus
from services.common.control_link import LinkClient, driver_credential, link_path
from services.common.credentials import ensure_credentials
from services.common.zenoh_config import (
    CREDENTIALS_FILE,
    build_zenoh_config,
    credentials_dir,
    with_credentials,
)
from tests.processes import client_flags, publish_until_walking, start, stop
from tests.test_bus import Inbox, free_tcp_endpoint, wait_until

PATIENCE_S = 60.0
GOAL = (0.3, 0.0)
ARRIVED_M = 0.05
# Commands that may come over zenoh before the pattern generator finds the robot's new socket
# (it tries every RECONNECT_S of wall time): one second of ticks.
ZENOH_AT_START = 200
REPORT = re.compile(r"commands accepted=(\d+) .*control link: (\d+) commands")
PIPELINE = re.compile(
    r"lag (\d+): answer to the state \d+ tick\(s\) back on (\d+)/(\d+) ticks .* "
    r"(\d+) superseded"
)
ON_TIME_SHARE = 0.99  # issue 16: ticks executing the answer to the state `lag` ticks back

pytestmark = pytest.mark.timeout(240)


class Stack:
    """Router, robot, pattern generator, navigator; the robot's report and each log kept."""

    def __init__(self, tmp: Path, *, secure: bool, robot=(), pattern_generator=()) -> None:
        # The state (the link's socket in it) under a short path: a unix socket's path holds
        # at most 107 bytes, and pytest-xdist's tmp_path alone came to ~90 (the robot then says
        # "cannot listen on ...: AF_UNIX path too long" and drives over zenoh).
        self.state = Path(tempfile.mkdtemp(prefix="rs-"))
        self.tmp, self.router = tmp, free_tcp_endpoint()
        router = ["--listen", self.router]
        flags = [*client_flags(self.router), "--state-dir", str(self.state)]
        if secure:
            ensure_credentials(self.state)
            router += ["--dictionary", str(credentials_dir(self.state) / CREDENTIALS_FILE)]
        else:
            flags.append("--insecure")
        self.args = argparse.Namespace(
            control_link="auto", connect=[self.router], state_dir=str(self.state), insecure=False
        )
        self.secure = secure

        def log(name: str):
            return (tmp / f"{name}.log").open("w")

        self.flags, self.log_file = flags, log
        self.processes = [
            start("services.router", *router, stderr=log("router")),
            start("services.robot", *robot, *flags, stdout=subprocess.PIPE, stderr=log("robot"),
                  text=True),
            start("services.pattern_generator", *pattern_generator, *flags,
                  stderr=log("pattern-generator")),
            start("services.navigator", *flags, stderr=log("navigator")),
        ]  # fmt: skip
        self.report = ""

    @property
    def socket_path(self) -> Path:
        return link_path(self.args)

    def bus(self) -> ZenohBus:
        """A test client of the router: the operator (it may post targets), when secured."""
        config = build_zenoh_config(mode="client", connect=[self.router], multicast_scouting=False)
        if self.secure:
            with_credentials(config, "operator", self.state)
        return ZenohBus(config)

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def stop(self) -> None:
        # The services first, the router once they are gone: their last blocks for the
        # recorder go out reliably, and a put that waits on a router going down with them held
        # the robot past the kill (no exit line) in 1 of ~15 runs.
        stop(self.processes[1:])
        stop(self.processes[:1])
        self.report = self.processes[1].stdout.read()
        shutil.rmtree(self.state, ignore_errors=True)

    def restart_pattern_generator(self, *extra: str) -> None:
        """Kill the pattern generator (-9, mid-whatever) and start a new one."""
        old = self.processes[2]
        old.kill()
        old.wait(timeout=15)
        self.processes[2] = start(
            "services.pattern_generator", *extra, *self.flags,
            stderr=self.log_file("pattern-generator-2"),
        )  # fmt: skip

    def pipeline(self) -> tuple[int, float, int]:
        """(the lag, the share of ticks that executed the answer to the state that many
        ticks back, answers superseded) from the robot's exit line."""
        match = PIPELINE.search(self.report)
        assert match, self.report
        lag, on_time, expected, superseded = (int(g) for g in match.groups())
        assert expected > 0, self.report
        return lag, on_time / expected, superseded

    def link_figures(self) -> tuple[int, int]:
        """(commands the robot accepted, commands that came over the link)."""
        match = REPORT.search(self.report)
        assert match, self.report
        return int(match[1]), int(match[2])


def walk_to_goal(stack: Stack, during_walk=lambda: None) -> list:
    """Post GOAL, call ``during_walk`` once walking, wait until the robot stands at the goal;
    the view states heard."""
    with stack.bus() as bus:
        assert bus.wait_for_services(["robot", "pattern-generator", "navigator"], PATIENCE_S)
        states = Inbox()
        bus.subscribe(ROBOT_VIEW_KEY, states)
        goal = Target(t=0.0, x=GOAL[0], y=GOAL[1], theta=0.0, source="test")
        assert publish_until_walking(bus, states, goal, PATIENCE_S)
        during_walk()

        def arrived() -> bool:
            last = states.messages()[-1]
            dx, dy = last.base[0] - GOAL[0], last.base[1] - GOAL[1]
            return not last.walking and math.hypot(dx, dy) <= ARRIVED_M

        assert wait_until(arrived, PATIENCE_S), states.messages()[-1]
        return states.messages()


def refused(client: LinkClient) -> str:
    """Why one connection attempt of ``client`` failed (it must)."""
    assert not client.connect()
    return client._last_failure or ""


def test_secured_the_pattern_generator_walks_the_robot_on_the_link_and_strangers_are_refused(
    tmp_path,
):
    stack = Stack(tmp_path, secure=True)
    strangers: list[str] = []

    def knock() -> None:
        path = stack.socket_path
        strangers.append(refused(LinkClient(path, b"a guessed password")))
        strangers.append(refused(LinkClient(path, driver_credential(stack.args))))
        raw = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        raw.settimeout(10.0)
        raw.connect(os.fspath(path))
        raw.send(wire.encode_idle(0.0))  # no hello: straight to a frame
        assert wire.frame_kind(raw.recv(wire.MAX_FRAME)) == wire.CHALLENGE
        strangers.append(raw.recv(wire.MAX_FRAME).decode(errors="replace") or "closed")
        raw.close()

    try:
        states = walk_to_goal(stack, knock)
    finally:
        stack.stop()
    assert not any(s.fallen for s in states)
    assert "wrong credential" in strangers[0], strangers
    assert "already driven" in strangers[1], strangers
    assert strangers[2] == "closed", strangers
    robot_log = stack.log("robot")
    assert robot_log.count("control link: refused a peer") == 3, robot_log
    assert "control link to the robot up" in stack.log("pattern-generator")
    accepted, over_link = stack.link_figures()
    assert over_link >= accepted - ZENOH_AT_START, stack.report
    assert "rejected=0" in stack.report and "0 peers refused" not in stack.report
    print(stack.report.strip().splitlines()[-1])


def test_open_bus_with_one_tick_of_lag_walks_on_the_link(tmp_path):
    stack = Stack(tmp_path, secure=False, robot=("--command-lag", "1"))
    try:
        states = walk_to_goal(stack)
    finally:
        stack.stop()
    assert not any(s.fallen for s in states)
    assert "no credential: --insecure" in stack.log("robot")
    accepted, over_link = stack.link_figures()
    assert over_link >= accepted - ZENOH_AT_START, stack.report
    lag, share, superseded = stack.pipeline()
    assert lag == 1 and share >= ON_TIME_SHARE and superseded == 0, stack.report
    print(stack.report.strip().splitlines()[-1])


def test_at_one_tick_of_lag_a_pattern_generator_killed_mid_walk_leaves_the_robot_standing(
    tmp_path,
):
    """Killed once walking: the robot's watchdog stands it (holding, never fallen), the new
    pattern generator takes over on the link and walks on to the goal."""
    stack = Stack(tmp_path, secure=False, robot=("--command-lag", "1"))
    held: list[bool] = []

    def kill() -> None:
        stack.restart_pattern_generator()
        with stack.bus() as bus:
            views = Inbox()
            bus.subscribe(ROBOT_VIEW_KEY, views)
            held.append(wait_until(lambda: any(v.holding for v in views.messages()), PATIENCE_S))

    try:
        states = walk_to_goal(stack, kill)
    finally:
        stack.stop()
    assert held == [True]
    assert not any(s.fallen for s in states)
    assert "watchdog holds=0" not in stack.report, stack.report
    assert "control link to the robot up" in stack.log("pattern-generator-2")
    lag, share, superseded = stack.pipeline()
    assert lag == 1 and share >= ON_TIME_SHARE and superseded == 0, stack.report
    print(stack.report.strip().splitlines()[-1])


STALL_S = 0.3  # a pattern generator descheduled this long mid-walk (a loaded machine)
MISSED = re.compile(r"(\d+) missed")


def test_at_one_tick_of_lag_a_stalled_pattern_generator_is_waited_for_not_missed(tmp_path):
    """The pattern generator stopped (SIGSTOP) for STALL_S mid-walk: the robot's tick waits
    for the answer it is due (simulated time pauses) instead of going on without it, so no
    command is missed and the watchdog never holds; the pattern generator was told the lag."""
    stack = Stack(tmp_path, secure=False, robot=("--command-lag", "1"))

    def stall() -> None:
        time.sleep(0.5)  # mid-step
        pattern_generator = stack.processes[2]
        pattern_generator.send_signal(signal.SIGSTOP)
        time.sleep(STALL_S)
        pattern_generator.send_signal(signal.SIGCONT)

    try:
        states = walk_to_goal(stack, stall)
    finally:
        stack.stop()
    assert not any(s.fallen or s.holding for s in states)
    assert "watchdog holds=0" in stack.report, stack.report
    assert int(MISSED.search(stack.report)[1]) == 0, stack.report
    assert "(command lag 1 ticks)" in stack.log("pattern-generator")
    lag, share, superseded = stack.pipeline()
    assert lag == 1 and share >= ON_TIME_SHARE and superseded == 0, stack.report
    print(stack.report.strip().splitlines()[-1])


def test_with_the_robots_link_off_the_pattern_generator_drives_over_zenoh(tmp_path):
    stack = Stack(tmp_path, secure=False, robot=("--control-link", "off"))
    try:
        states = walk_to_goal(stack)
    finally:
        stack.stop()
    assert not any(s.fallen for s in states)
    assert "control link off" in stack.report, stack.report
    assert "commands accepted=0" not in stack.report
    assert "control link not up (no robot listens" in stack.log("pattern-generator")
    assert not stack.socket_path.exists()
